"""The box, the resolution and the step of a PI job chosen from the physics of the job.

Stationary PDF (``stationary_choice``)
    First guess of the support: the exact ε = 0 density p ∝ exp(−(2δ/λ²)(Φ²/2 + V(Θ))),
    V(Θ) = κ·max(|Θ| − β, 0)² − 4πδΘ (``model.exact_stationary_pdf``). Its Φ marginal is N(0, σΦ²),
    σΦ = λ/√(2δ); its Θ marginal ∝ exp(−(2δ/λ²) V(Θ)) is evaluated on a fine 1-D grid and the box is the
    interval where it exceeds exp(−TAIL_LOG) of its maximum (a Gaussian tail of z = √(2·TAIL_LOG) σ).
    For ε > 0 the box is widened on each side by the linear forced response of the contact oscillator
    (Θ amplitude ε/|ω² − (2π)²|, Φ amplitude 2π times that) and of the free flight (ε/(2π)², ε/(2π)),
    times FORCED_MARGIN, and to hold the paths of the stable periodic orbits (``stable_orbit_hull``) with
    ORBIT_PAD_SIGMAS of noise around them; ``density.checked`` then grows it where coarse pilot solves lose mass
    through an edge and narrows it where they hold none (``refit_box``).
    Cells: ``n_sigma_rule(δ, Δt)`` cells per σ on each axis (σΘ = σΦ/ω, ω = √(2κ), the contact spread of
    eq. (11) at ε = 0): N_SIGMA at the paper's δΔt, fewer at large δΔt; reduced uniformly when the nodes would exceed MAX_NODES_STATIONARY (the error estimate then says what
    that costs). Step (``stationary_dt``): 0.25 or the nearest candidate 1/K whose contact rotation per step is
    away from a multiple of π: the exact flow map allows long steps, and fewer interpolations per relaxation time
    are more accurate (measured: ``scripts/accuracy_eps0.py``, ``scripts/param_study_eps0.py``).

Time stepping (``transient_choice``)
    The region the initial PDF reaches over the requested horizon: PILOT_SAMPLES samples of the initial PDF
    are moved by the PI step's own stochastic counterpart y ← F(y) + (0, ξ), ξ ~ N(0, λ²Δt) (exact flow,
    ``reference.flow.flow_exact``), and the box is the hull of every position they take (plus the initial
    PDF's ±Z_INIT σ box), widened on each side by PILOT_MARGIN times the spread of the cloud at that side
    (asymmetric boxes allowed). It is joined with the stationary box when the horizon is longer than a few
    relaxation time 1/δ. Cells: ``n_sigma_rule(δ, Δt)`` per σ of the stationary PDF and N_INIT per σ of the
    (smooth) initial PDF in both orientations a contact rotation gives it (σΘ and σΦ/ω along Θ, σΦ and ωσΘ along
    Φ, ω = √(2κ)), whichever is finer, bounded by MAX_NODES_TRANSIENT. ``density.transient.run_pi_checked`` refines
    that grid while its error estimate asks: ``transient_refinement`` gives the next grid within the node budget
    of the memory (``transient_node_budget``) and the work budget TRANSIENT_WORK_BUDGET.

Every choice returns a ``Choice``: the Grid, Δt and a ``why`` dict that goes into meta.json.
"""
from __future__ import annotations

import functools
import math
import warnings
from dataclasses import dataclass, field

import numpy as np

from taichi_gear import backend
from taichi_gear.dynamics.orbits import find_orbits, orbit_path
from taichi_gear.grid import MIN_CELLS, Grid, default_ranges
from taichi_gear.params import GearParams

__all__ = ["Choice", "stationary_choice", "stationary_dt", "stationary_sigmas", "transient_choice",
           "exact_theta_support", "refit_box", "stable_orbit_hull",
           "coarse_of", "refine_of", "refine_within", "converging", "record_refinement", "transient_node_budget", "transient_refinement", "contact_aligned", "N_SIGMA", "STATIONARY_DT", "MAX_NODES_STATIONARY", "REFINE_HEADROOM", "TAIL_LOG", "COARSE_FACTOR",
           "REFIT_PAD_CELLS"]

TAIL_LOG = 10.0            # box edge where the density is exp(-10) of its peak (z = 4.5 for a Gaussian)
REFIT_PAD_CELLS = 2.0      # refit_box pads the support by this many cells (beyond the half cell of the outer node)
N_SIGMA = 16.0             # cells per σ of the stationary PDF at δΔt <= REF_DELTA_DT (measured: L1 0.0003-0.013)
N_SIGMA_MIN_RULE = 8.0     # fewest cells per σ the δΔt rule gives (δ = 3e-2: L1 0.0006 in the marginals at 6-8)
REF_DELTA_DT = 3e-4 * 0.25  # δΔt of Table 1 at Δt = 0.25: interpolations per relaxation time 1/(δΔt)
MIN_N_SIGMA = 6.0          # below this many cells per σ the node cap is exceeded rather than resolution lost
STATIONARY_DT = 0.25       # Δt of stationary solves (exact flow; fewer, longer steps are more accurate)
MAX_NODES_STATIONARY = 160_000   # node cap of a stationary solve (2 cores: a few minutes)
FORCED_MARGIN = 3.0        # multiples of the linear forced response added to the ε = 0 box
ORBIT_MAX_PERIOD = 2       # the box of a forced solve holds the stable periodic orbits up to this period m ...
ORBIT_PAD_SIGMAS = 3.0     # ... and this many σ of noise around their paths
ORBIT_SAMPLES = 200        # points per period of an orbit's path
COARSE_FACTOR = 0.75       # the error-estimate solve uses this fraction of the cells per axis
PILOT_SAMPLES = 1000       # samples of the initial PDF moved by the flow to find the transient's region
PILOT_MARGIN = 1.0         # box margin beyond the pilot's hull, in spreads of the cloud at that side
PILOT_MIN_SPREAD_SIGMAS = 4.0   # ... at least this many σ of the stationary PDF / of the initial PDF
Z_INIT = 5.0               # the initial PDF is kept to ±Z_INIT σ
N_INIT = 6.0               # cells per σ of the (smooth, Gaussian) initial PDF for time stepping, in both of its
#                            orientations in contact (σΘ, σΦ/ω and σΦ, ωσΘ). Table 1 with λ = 1e-4, 40 periods from the
#                            Fig. 6 start: 4 per σΦ and σΘ only (245x171) gave the L1 estimate 0.018 (warning), 6 per
#                            σΦ/ω in Θ (368x256) 0.006 (ok)
MAX_NODES_TRANSIENT = 160_000   # node cap of the FIRST automatic time-stepping grid (Table 1, 40 periods: 688x232,
#                                  about a minute on 2 cores); transient.run_pi_checked refines it past this cap while its
#                                  error estimate asks, within transient_node_budget and TRANSIENT_WORK_BUDGET
TRANSIENT_WORK_BUDGET = 1.0e10  # node-steps that all the runs of one refined time stepping may take (first grid, its
#                                  coarse rerun, the refinements; without the periodic cache a node-step counts
#                                  UNCACHED_COST): 2 cores at 20-60 ns per node update, 3-10 minutes
UNCACHED_COST = 2.5             # a node update without the periodic cache costs this many cached ones (139 ns / 58 ns)
TRANSIENT_MEMORY_SHARE = 0.5    # of the available memory (backend.available_memory) a refined grid may plan on: the
#                                  PI arrays and the periodic cache of the run, the previous grid's PDFs beside them
PILOT_SEED = 20240


@dataclass(frozen=True)
class Choice:
    """A chosen grid and step, with the reasons (``why``, JSON-able) recorded in meta.json."""

    grid: Grid
    dt: float
    why: dict = field(default_factory=dict)

    def line(self) -> str:
        g = self.grid
        w = self.why
        return (f"grid {g.n_theta}x{g.n_phi} on theta [{g.theta_min:.4g}, {g.theta_max:.4g}], "
                f"phi [{g.phi_min:.4g}, {g.phi_max:.4g}], dt {self.dt:g}: {w.get('reason', '')}")


def n_sigma_rule(delta: float, dt: float) -> float:
    """Cells per σ needed for a stationary solve: the interpolation error accumulates over the 1/(δΔt) steps of a
    relaxation time, so fewer cells do at large δΔt: N_SIGMA·(REF_DELTA_DT/(δΔt))^(1/6), clipped to
    [N_SIGMA_MIN_RULE, N_SIGMA] (the exponent from the measured L1 ∝ h^~6-7 of the cubic B-spline scheme)."""
    if not delta > 0:
        return N_SIGMA
    return float(min(N_SIGMA, max(N_SIGMA_MIN_RULE, N_SIGMA * (REF_DELTA_DT / (delta * dt)) ** (1.0 / 6.0))))


DT_CANDIDATES = (4, 5, 3, 6, 8)   # steps per period tried for a stationary solve, in order of preference
RESONANCE_BAND = 0.15             # avoid ωΔt within this fraction of π of a multiple of π


def stationary_dt(p: GearParams) -> tuple:
    """Δt of a stationary solve and why: the first of 1/K, K in DT_CANDIDATES (0.25 first: long steps, the flow is
    exact) whose contact rotation per step ωΔt (ω = √(2κ)) is not within RESONANCE_BAND·π of a multiple of π.
    Near ωΔt = mπ the step maps the contact ellipse onto itself (turned by mπ) and the interpolation errors add up
    instead of averaging over the rotation (measured at κ = 110: Δt = 0.2, ωΔt = 0.94π, gave 6x the L1 error of
    Δt = 0.1 on the same grid; Δt = 0.25, ωΔt = 1.18π, L1 0.0003 at 16 cells per σ)."""
    for K in DT_CANDIDATES:
        f = (p.omega / K / math.pi) % 1.0
        if RESONANCE_BAND <= f <= 1.0 - RESONANCE_BAND:
            return 1.0 / K, f"dt = 1/{K}: contact rotation per step {p.omega / K / math.pi:.2f} pi, away from a multiple of pi"
    return STATIONARY_DT, "dt = 0.25 (no candidate avoids a multiple of pi)"


def stationary_sigmas(p: GearParams):
    """(σΘ, σΦ) of the exact ε = 0 PDF; λ = 0 or δ = 0 have none (None)."""
    if p.lam <= 0 or p.delta <= 0:
        return None, None
    sp = p.lam / math.sqrt(2.0 * p.delta)
    return sp / p.omega, sp


def exact_theta_support(p: GearParams, tail_log: float = TAIL_LOG):
    """Interval of Θ where the ε = 0 marginal exp(−(2δ/λ²)V(Θ)) exceeds exp(−tail_log) of its maximum.

    V(Θ) = κ·max(|Θ| − β, 0)² − 4πδΘ. Evaluated on a fine grid around both contacts (2·10⁵ points, refined
    once around the edges). Returns (lo, hi, contact_mass_upper).
    """
    st, sp = stationary_sigmas(p)
    a = 2.0 * p.delta / p.lam**2
    z = math.sqrt(2.0 * tail_log)
    span = p.beta + p.contact_offset + (z + 2.0) * st
    lo, hi = -span, span
    for _ in range(2):
        th = np.linspace(lo, hi, 200_001)
        pen = np.maximum(np.abs(th) - p.beta, 0.0)
        lv = -a * (p.kappa * pen**2 - 4.0 * math.pi * p.delta * th)
        lv -= lv.max()
        keep = np.nonzero(lv > -tail_log)[0]
        h = th[1] - th[0]
        lo, hi = th[keep[0]] - h, th[keep[-1]] + h
    w = np.exp(lv)
    up = float(w[th > p.beta].sum() / w.sum())
    return float(lo), float(hi), up


def _forced_amplitudes(p: GearParams):
    """Linear forced response to ε cos 2πt: (Θ amplitude, Φ amplitude), the larger of contact and free flight."""
    if p.eps == 0:
        return 0.0, 0.0
    w2 = 2.0 * math.pi
    den = math.hypot(p.omega**2 - w2**2, p.delta * w2)
    free = math.hypot(w2**2, p.delta * w2)
    ath = max(p.eps / den, p.eps / free)
    return ath, w2 * ath


def _cells(length, h, lo=MIN_CELLS):
    return max(int(lo), int(math.ceil(length / h)))


def _fit_cells(tr, pr, hth, hph, max_nodes):
    """Cells for the box at spacing (hθ, hΦ), both coarsened by the same factor to stay under max_nodes."""
    nth, nph = _cells(tr[1] - tr[0], hth), _cells(pr[1] - pr[0], hph)
    f = 1.0
    if nth * nph > max_nodes:
        f = math.sqrt(max_nodes / (nth * nph))
        nth, nph = max(MIN_CELLS, int(nth * f)), max(MIN_CELLS, int(nph * f))
    return nth, nph, f


@functools.lru_cache(maxsize=64)
def stable_orbit_hull(p: GearParams):
    """((θmin, θmax), Φmax, labels) of the paths of the stable periodic orbits P(m, n+, n−), m <= ORBIT_MAX_PERIOD,
    of the deterministic forced system (``dynamics.orbits.find_orbits``); None when there is none.

    With ε > 0 several stable orbits coexist (Table 1: P(1,0,0) in contact, P(1,1,0), P(1,2,0), and P(1,1,1)
    across the whole free play); noise moves probability between them, so a stationary PDF can hold mass on an
    orbit far from the contact blob, and a box without it cannot."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            found = find_orbits(p, max_period=ORBIT_MAX_PERIOD).stable
        except (ArithmeticError, ValueError, RuntimeError) as e:     # the box then rests on the pilots alone
            warnings.warn(f"autogrid: the periodic-orbit search failed ({e}); the box is grown by the pilots only",
                          RuntimeWarning, stacklevel=2)
            return None
    if not found:
        return None
    lo, hi, pm, labels = math.inf, -math.inf, 0.0, []
    for o in found:
        _, th, ph = orbit_path(p, o, ORBIT_SAMPLES)
        lo, hi, pm = min(lo, float(th.min())), max(hi, float(th.max())), max(pm, float(np.abs(ph).max()))
        labels.append(f"P({o.m},{o.n_plus},{o.n_minus})")
    return (lo, hi), pm, tuple(labels)


def _orbit_support(p: GearParams, lo, hi, phm):
    """Widen (lo, hi, ±phm) to hold the stable orbits' paths with ORBIT_PAD_SIGMAS of noise spread around them
    (Φ: σΦ; Θ: σΦ/2π, the drift of a speed spread over a radian of the forcing, or σΘ where larger)."""
    hull = stable_orbit_hull(p) if p.eps > 0 else None
    if hull is None:
        return lo, hi, phm, ""
    st, sp = stationary_sigmas(p)
    pt, pp = ORBIT_PAD_SIGMAS * max(st, sp / (2.0 * math.pi)), ORBIT_PAD_SIGMAS * sp
    (olo, ohi), opm, labels = hull
    return (min(lo, olo - pt), max(hi, ohi + pt), max(phm, opm + pp),
            f"; widened to hold the stable orbits {', '.join(labels)} (+-{ORBIT_PAD_SIGMAS:g} sigma)")


def stationary_box(p: GearParams):
    """(theta_range, phi_range, why) of the stationary PDF's support (ε = 0 closed form, widened for ε > 0 by the
    linear forced response and the stable periodic orbits)."""
    st, sp = stationary_sigmas(p)
    z = math.sqrt(2.0 * TAIL_LOG)
    lo, hi, up = exact_theta_support(p.replace(kappa_amp=0.0))
    ath, aph = _forced_amplitudes(p)
    lo -= FORCED_MARGIN * ath
    hi += FORCED_MARGIN * ath
    phm = z * sp + FORCED_MARGIN * aph
    kt_rule = ""
    if p.time_varying:
        lo, hi, phm, kt_rule = _time_varying_support(p, lo, hi, phm, z)
    lo, hi, phm, orbit_rule = _orbit_support(p, lo, hi, phm)
    kt_rule += orbit_rule
    why = dict(sigma_theta=st, sigma_phi=sp, tail_log=TAIL_LOG, z=z, forced_theta=ath, forced_phi=aph,
               exact_upper_contact_mass=up,
               box_rule=(f"theta: where the eps=0 marginal exp(-(2 delta/lam^2) V) > exp(-{TAIL_LOG:g}) of its peak; "
                         f"phi: +-{z:.2f} sigma_phi" + (f"; widened by {FORCED_MARGIN:g}x the linear forced response"
                                                        if p.eps > 0 else "")
                         + kt_rule))
    return (lo, hi), (-phm, phm), why


def _time_varying_support(p: GearParams, lo, hi, phm, z):
    """Widen the box for κ(t) = κ(1 + a cos(2πt + ψ)): the static deflection 2πδ/κ is modulated too, so the contact
    blob travels along the periodic mean orbit of permanent contact (at a = 0.3, δ = 3e-2 by 6 σΘ and 1.6 σΦ) and
    its covariance breathes. The box takes in mean ± z σ at 64 phases of the exact periodic Gaussian of permanent
    contact (``linear.periodic_gaussian``); when that contact is unstable (a Mathieu tongue) there is
    none, and the box is widened by 1/sqrt(1 − a) (the softest stiffness) instead."""
    from taichi_gear.linear import periodic_gaussian  # lazy: linear imports scipy.special (~0.07 s)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        g = periodic_gaussian(p)
    sd = np.sqrt(np.stack([g.cov[:, 0, 0], g.cov[:, 1, 1]], axis=1))
    if np.all(np.isfinite(g.mean)) and np.all(np.isfinite(sd)):     # NaN when the contact is unstable
        lo = min(lo, float(np.min(g.mean[:, 0] - z * sd[:, 0])))
        hi = max(hi, float(np.max(g.mean[:, 0] + z * sd[:, 0])))
        phm = max(phm, float(np.max(np.abs(g.mean[:, 1]) + z * sd[:, 1])))
        return lo, hi, phm, "; widened to hold mean +- z sigma of the periodic contact Gaussian at 64 phases"
    wide = 1.0 / math.sqrt(1.0 - p.kappa_amp)
    mid = 0.5 * (lo + hi)
    return (mid - wide * (mid - lo), mid + wide * (hi - mid), wide * phm,
            "; widened by 1/sqrt(1 - kappa_amp): the contact is parametrically unstable (no periodic Gaussian)")


def stationary_choice(p: GearParams, *, n_sigma: float | None = None, dt: float | None = None,
                      max_nodes: int = MAX_NODES_STATIONARY, theta_range=None, phi_range=None, shape=None) -> Choice:
    """Grid and Δt of a stationary solve of ``p`` (see the module docstring); explicit ranges/shape override.

    Needs λ > 0 and δ > 0 (otherwise there is no stationary PDF to size the box by: the caller reports the
    run unreliable and falls back to the ranges of ``grid.default_ranges``).
    """
    st, sp = stationary_sigmas(p)
    dt_rule = f"dt = {dt:g} (given)" if dt is not None else None
    if dt is None:
        dt, dt_rule = stationary_dt(p)
    if st is None:
        tr0, pr0 = default_ranges(p)
        tr, pr = theta_range or tr0, phi_range or pr0
        n = shape or (256, 128)
        g = Grid(theta_min=tr[0], theta_max=tr[1], n_theta=n[0], phi_min=pr[0], phi_max=pr[1], n_phi=n[1])
        return Choice(g, dt, dict(reason="no stationary spread (lam = 0 or delta = 0): default box and grid",
                                  auto_box=False, auto_cells=False))
    if n_sigma is None:
        n_sigma = n_sigma_rule(p.delta, dt)
    tr_a, pr_a, why = stationary_box(p)
    tr = tuple(theta_range) if theta_range else tr_a
    pr = tuple(phi_range) if phi_range else pr_a
    if shape:
        nth, nph = shape
        f = None
    else:
        nth, nph, f = _fit_cells(tr, pr, st / n_sigma, sp / n_sigma, max_nodes)
        tr, nth = _aligned_within(tr, nth, nph, p.beta, max_nodes)
    g = Grid(theta_min=float(tr[0]), theta_max=float(tr[1]), n_theta=int(nth),
             phi_min=float(pr[0]), phi_max=float(pr[1]), n_phi=int(nph))
    cth, cph = st / g.dtheta, sp / g.dphi
    why.update(auto_box=not (theta_range or phi_range), auto_cells=shape is None, n_sigma_target=n_sigma,
               cells_per_sigma_theta=cth, cells_per_sigma_phi=cph, max_nodes=max_nodes,
               node_cap_factor=f, dt_rule=dt_rule)
    reason = (f"box on the stationary support ({'auto' if why['auto_box'] else 'given'}), "
              f"{cth:.1f} cells per sigma_theta, {cph:.1f} per sigma_phi"
              + (" (capped by the node limit)" if f is not None and f < 1 else "") + f"; {dt_rule}")
    why["reason"] = reason
    return Choice(g, dt, why)


ALIGN_BLOCK = 12           # contact_aligned: cell counts and offsets in multiples of this (3/4 and 4/3 of them too)


def contact_aligned(theta_range, n: int, beta: float):
    """(theta_range, n) of a Θ axis with about ``n`` cells on about ``theta_range`` whose cell edges fall on Θ = β
    and, where the cells fit 2β, on Θ = −β: and so do the edges of its ``coarse_of`` (3/4 of the cells) and its
    ``refine_of`` (4/3), the grids its error estimate compares it with.

    The stiffness switches at ±β, so the PDF's second derivative jumps there, and the interpolation error near a
    contact depends on where ±β falls in a cell. On two grids that place it differently the estimate measures that
    placement rather than the convergence: Table 1 at 684x233 (16 cells per σ), L1 estimate 0.0162 with β at 0.63 of
    a cell, 0.0031 with β on an edge of both grids, for the same P(Θ > β) within 0.0003. The cell size moves by
    at most 1/(2J) (J ≈ 2β/(ALIGN_BLOCK h)) and the box grows by less than ALIGN_BLOCK cells on each side."""
    lo, hi = float(theta_range[0]), float(theta_range[1])
    h = (hi - lo) / n
    b = ALIGN_BLOCK
    j = round(2.0 * beta / (b * h))
    if j >= 1:
        h = 2.0 * beta / (b * j)
    k = math.ceil((beta - lo) / (b * h) - 1e-9)
    lo2 = beta - k * b * h
    m = max(1, math.ceil((hi - lo2) / (b * h) - 1e-9))
    return (lo2, lo2 + m * b * h), m * b


def _aligned_within(tr, nth, nph, beta, max_nodes):
    """``contact_aligned`` with at most ``max_nodes`` nodes (a little coarser if need be); the unaligned axis when
    no aligned one fits."""
    n = nth
    while n >= MIN_CELLS:
        tr2, n2 = contact_aligned(tr, n, beta)
        if n2 * nph <= max_nodes and n2 >= MIN_CELLS:
            return tr2, n2
        n -= max(1, ALIGN_BLOCK // 2)
    return tr, nth


def coarse_of(grid: Grid, factor: float = COARSE_FACTOR) -> Grid:
    """The same box with ``factor`` times the cells per axis (the error-estimate solve)."""
    return Grid(theta_min=grid.theta_min, theta_max=grid.theta_max, n_theta=max(MIN_CELLS, int(round(grid.n_theta * factor))),
                phi_min=grid.phi_min, phi_max=grid.phi_max, n_phi=max(MIN_CELLS, int(round(grid.n_phi * factor))))


def refine_of(grid: Grid, factor: float = COARSE_FACTOR) -> Grid:
    """The same box with 1/``factor`` times the cells per axis: the grid whose ``coarse_of`` is about ``grid``."""
    return Grid(theta_min=grid.theta_min, theta_max=grid.theta_max, n_theta=int(round(grid.n_theta / factor)),
                phi_min=grid.phi_min, phi_max=grid.phi_max, n_phi=int(round(grid.n_phi / factor)))


REFINE_MIN_GAIN = 1.1      # a refinement capped by the node limit is made only if it adds this factor of cells per axis
REFINE_HEADROOM = 4.0      # a stationary refinement may take this many times the first grid's node cap (two
#                            refinements of 1/COARSE_FACTOR per axis from a capped first grid): only where the
#                            error estimate asks, so the default first grid stays a solve of a few minutes


def refine_within(grid: Grid, max_nodes: int, factor: float = COARSE_FACTOR, beta: float | None = None):
    """``refine_of(grid)``, or as fine as ``max_nodes`` allows when that has more nodes (the same factor on both
    axes, the Θ axis then ``contact_aligned`` anew when ``beta`` is given); None when the cap leaves less than
    REFINE_MIN_GAIN more cells per axis."""
    nxt = refine_of(grid, factor)
    nodes = nxt.n_theta * nxt.n_phi
    if nodes <= max_nodes:
        return nxt
    f = math.sqrt(max_nodes / (grid.n_theta * grid.n_phi))
    if f < REFINE_MIN_GAIN:
        return None
    tr, nth, nph = (grid.theta_min, grid.theta_max), int(grid.n_theta * f), int(grid.n_phi * f)
    if beta is not None:
        tr, nth = _aligned_within(tr, nth, nph, beta, max_nodes)
    return Grid(theta_min=tr[0], theta_max=tr[1], n_theta=nth, phi_min=grid.phi_min, phi_max=grid.phi_max, n_phi=nph)


BEST_SHRINK = 6.0          # the largest fall of the error estimate over one refinement measured on the map's points
#                            (0.0704 -> 0.0124 at δ 3e-4, ε 3.16e-4: 5.7x; docs/numerics.md)


def refinements_within(grid: Grid, max_nodes: int, most: int, beta: float | None = None) -> int:
    """How many successive ``refine_within`` steps from ``grid`` fit ``max_nodes`` (at most ``most``)."""
    n = 0
    while n < most:
        grid = refine_within(grid, max_nodes, beta=beta)
        if grid is None:
            break
        n += 1
    return n


def within_reach(l1: float, target: float, refinements: int) -> bool:
    """True where ``refinements`` refinements, each shrinking the estimate by BEST_SHRINK at the most, could bring
    ``l1`` down to ``target``."""
    return l1 <= target * BEST_SHRINK ** refinements


def out_of_reach(grid: Grid, l1: float, target: float, max_nodes: int, most: int, beta: float) -> str:
    """Why the refinements of ``grid`` that fit REFINE_HEADROOM x ``max_nodes`` (at most ``most``) cannot bring the
    estimate ``l1`` to ``target`` (``within_reach``), or '' where they could."""
    n = refinements_within(grid, int(REFINE_HEADROOM * max_nodes), most, beta=beta)
    if within_reach(l1, target, n):
        return ""
    return (f"error estimate L1 {l1:.3g}: the {n} refinements within the node budget, {BEST_SHRINK:g}x each at the "
            f"most, cannot bring it to {target:g}")


def converging(l1_before: float, l1: float, target: float) -> bool:
    """True where the estimates of two successive grids (``l1_before`` on the coarser, ``l1`` after the
    refinement) fall at least as the cells per axis grow (first order: by ``COARSE_FACTOR``) and fast
    enough that one more refinement at the same rate, l1² / l1_before, reaches ``target``."""
    return l1 <= COARSE_FACTOR * l1_before and l1 * l1 / l1_before <= target


def _times(n: int) -> str:
    return {1: "once", 2: "twice"}.get(n, f"{n} times")


def record_refinement(params, grid, choice, refined) -> None:
    """Record a refinement in ``choice.why``: the grids it went through and the cells per σ of the final grid, and
    say so in the reason."""
    st, sp = stationary_sigmas(params)
    cth, cph = st / grid.dtheta, sp / grid.dphi
    was = (f"{choice.why['cells_per_sigma_theta']:.1f} cells per sigma_theta, "
           f"{choice.why['cells_per_sigma_phi']:.1f} per sigma_phi")
    choice.why.update(refined=refined, cells_per_sigma_theta=cth, cells_per_sigma_phi=cph)
    whose = "pilot's " if "rule" in refined[0] else ""
    choice.why["reason"] = (choice.why.get("reason", "").replace(was, f"{cth:.1f} cells per sigma_theta, "
                                                                      f"{cph:.1f} per sigma_phi")
                            + f"; refined {_times(len(refined))}: the {whose}error estimate on "
                            + ", ".join(f"{r['grid']['n_theta']}x{r['grid']['n_phi']}" for r in refined) + " was L1 "
                            + ", ".join(f"{r['l1']:.3g}" for r in refined))


def refit_box(pdf, grid: Grid, tail_log: float = TAIL_LOG, pad_cells: float = REFIT_PAD_CELLS):
    """Support of a (coarse) PDF: per axis the interval where its marginal exceeds exp(−tail_log) of its peak,
    padded by ``pad_cells`` cells. Returns (theta_range, phi_range)."""
    q = np.clip(np.asarray(pdf, dtype=float), 0, None)

    def supp(m, x, h):
        m = m / m.max()
        k = np.nonzero(m > math.exp(-tail_log))[0]
        return float(x[k[0]] - (0.5 + pad_cells) * h), float(x[k[-1]] + (0.5 + pad_cells) * h)
    return supp(q.sum(1), grid.theta, grid.dtheta), supp(q.sum(0), grid.phi, grid.dphi)


# ---- time stepping ---------------------------------------------------------------------------------
def _pilot_hull(p: GearParams, init, periods: int, dt: float, n: int, seed: int, max_steps: int):
    """Move n samples of ``init`` by y ← F(y) + (0, ξ) (exact flow, Taichi ``kernels.flow.flow_kernel``) for
    periods·K steps of dt (beyond max_steps the later steps are longer: the flow map is exact for any step);
    return the hull of all positions, the cloud's final spreads and the step stride used."""
    from taichi_gear.kernels import flow as kf  # lazy: kernels/ imports Taichi (~0.4 s)
    backend.ensure()
    rng = np.random.default_rng(seed)
    th, ph = (np.ascontiguousarray(a, dtype=np.float64) for a in init.sample(n, rng))
    K = int(round(1.0 / dt))
    total = int(periods) * K
    fine = min(total, max_steps // 2)          # the first steps (impacts of the transient) at the PI step
    stride = max(1, int(math.ceil((total - fine) / max(max_steps - fine, 1))))
    lo_t, hi_t, lo_p, hi_p = th.min(), th.max(), ph.min(), ph.max()
    t, steps = 0.0, 0
    while steps < total:
        s = 1 if steps < fine else min(stride, total - steps)
        h = s * dt
        kf.flow_kernel(th, ph, t, h, *p.kernel_args, kf.SCHEME_EXACT)
        if p.lam > 0:
            ph += p.lam * math.sqrt(h) * rng.standard_normal(n)
        t += h
        steps += s
        lo_t, hi_t = min(lo_t, th.min()), max(hi_t, th.max())
        lo_p, hi_p = min(lo_p, ph.min()), max(hi_p, ph.max())
    return (float(lo_t), float(hi_t), float(lo_p), float(hi_p)), (float(th.std()), float(ph.std())), stride


def transient_choice(p: GearParams, init, periods: int, dt: float, *, n_sigma: float | None = None,
                     max_nodes: int = MAX_NODES_TRANSIENT, theta_range=None, phi_range=None, shape=None,
                     samples: int = PILOT_SAMPLES, seed: int = PILOT_SEED, max_pilot_steps: int = 1200) -> Choice:
    """Grid for time stepping ``init`` (a GaussInit) over ``periods`` periods at step ``dt``; see the module docstring."""
    st, sp = stationary_sigmas(p)
    (lt, ht, lp, hp), (sdt_end, sdp_end), stride = _pilot_hull(p, init, periods, dt, samples, seed, max_pilot_steps)
    # the initial PDF itself
    lt, ht = min(lt, init.mt - Z_INIT * init.st), max(ht, init.mt + Z_INIT * init.st)
    lp, hp = min(lp, init.mp - Z_INIT * init.sp), max(hp, init.mp + Z_INIT * init.sp)
    # margins: the cloud's own end spread, the stationary spread, the initial spread
    mt = PILOT_MARGIN * max(sdt_end * 0.5, PILOT_MIN_SPREAD_SIGMAS * (st or 0.0), 0.0)
    mp = PILOT_MARGIN * max(sdp_end * 0.5, PILOT_MIN_SPREAD_SIGMAS * (sp or 0.0), 0.0)
    mt = max(mt, 2.0 * init.st)
    mp = max(mp, 2.0 * init.sp)
    tr_a, pr_a = [lt - mt, ht + mt], [lp - mp, hp + mp]
    relax = (periods * p.delta) if p.delta > 0 else 0.0
    joined = False
    if st is not None and relax > 1.0:
        (slo, shi), (splo, sphi), _ = stationary_box(p)
        tr_a = [min(tr_a[0], slo), max(tr_a[1], shi)]
        pr_a = [min(pr_a[0], splo), max(pr_a[1], sphi)]
        joined = True
    tr = tuple(theta_range) if theta_range else tuple(tr_a)
    pr = tuple(phi_range) if phi_range else tuple(pr_a)
    # resolution: n_sigma_rule(δ, Δt) cells per σ of the stationary PDF, N_INIT per σ of the initial PDF
    if n_sigma is None:
        n_sigma = n_sigma_rule(p.delta, dt)
    # In contact the motion is a rotation at ω = √(2κ) (eq. 11): a Φ-spread σ becomes a Θ-spread σ/ω a quarter
    # turn later and a Θ-spread σ a Φ-spread ωσ, so the initial PDF is resolved in both of its orientations.
    w = math.sqrt(2.0 * p.kappa) if p.kappa > 0 else math.inf
    init_t = min(init.st, init.sp / w)
    init_p = min(init.sp, init.st * w) if math.isfinite(w) else init.sp
    hth = min(st / n_sigma if st else math.inf, init_t / N_INIT)
    hph = min(sp / n_sigma if sp else math.inf, init_p / N_INIT)
    res_t = min(init_t, st) if st else init_t
    res_p = min(init_p, sp) if sp else init_p
    if shape:
        nth, nph = shape
        f = None
    else:
        nth, nph, f = _fit_cells(tr, pr, hth, hph, max_nodes)
    g = Grid(theta_min=float(tr[0]), theta_max=float(tr[1]), n_theta=int(nth),
             phi_min=float(pr[0]), phi_max=float(pr[1]), n_phi=int(nph))
    why = dict(auto_box=not (theta_range or phi_range), auto_cells=shape is None, pilot_samples=samples,
               pilot_seed=seed, pilot_stride_steps=stride, pilot_hull=[lt, ht, lp, hp], margins=[mt, mp],
               joined_stationary_box=joined, resolve_sigma_theta=res_t, resolve_sigma_phi=res_p,
               cells_per_sigma_theta=res_t / g.dtheta, cells_per_sigma_phi=res_p / g.dphi,
               n_sigma_target=n_sigma, max_nodes=max_nodes, node_cap_factor=f)
    why["reason"] = (f"box holds {samples} samples of the initial PDF moved by the flow + noise over {periods} periods"
                     + (" joined with the stationary support" if joined else "")
                     + f"; {why['cells_per_sigma_theta']:.1f} cells per sigma_theta, "
                       f"{why['cells_per_sigma_phi']:.1f} per sigma_phi of the narrowest PDF"
                     + (" (capped by the node limit)" if f is not None and f < 1 else ""))
    return Choice(g, dt, why)


def transient_node_budget(K: int, snapshots: int = 0, *, share: float = TRANSIENT_MEMORY_SHARE,
                          avail: int | None = None) -> int:
    """Most nodes a refined time-stepping grid at K steps per period may have: ``share`` of the available memory
    (``backend.available_memory``, or ``avail`` bytes) over the PI arrays of a run (``pathint.FIELD_ARRAYS`` f64 per
    node, and its ``snapshots``, those of the grid before, 1/COARSE_FACTOR² fewer nodes, beside them) plus its
    periodic cache (``pathint.cache_bytes``: 17 B per node and phase) while the cache fits under
    ``pathint.CACHE_LIMIT_BYTES``; a larger grid runs without the cache (UNCACHED_COST), on the arrays alone."""
    from taichi_gear.density.pathint import CACHE_LIMIT_BYTES, FIELD_ARRAYS, cache_bytes   # lazy: the grid rules stay light
    mem = share * (backend.available_memory() if avail is None else avail)
    arrays, cache = 8 * (FIELD_ARRAYS + snapshots * (1.0 + COARSE_FACTOR**2)), cache_bytes(1, K, "bspline")
    cached = min(mem / (arrays + cache), CACHE_LIMIT_BYTES / cache)
    return int(max(cached, mem / arrays))


def transient_refinement(grid: Grid, cap: int, work: float, steps: int, K: int, budget: float | None, cache="auto"):
    """(next grid, its work in node-steps, whether ``grid`` is its coarse grid, '') of a time stepping refined past
    ``grid`` (``refine_within`` the node cap ``cap``), or (None, 0, False, why not): no finer grid within ``cap``, or
    the work so far plus the next grid's (and its own coarse rerun's where ``grid`` is not that) above ``budget``
    node-steps; a node-step without the periodic cache (``pathint.cache_bytes`` above ``CACHE_LIMIT_BYTES``, or
    ``cache`` False) counts UNCACHED_COST."""
    from taichi_gear.density.pathint import CACHE_LIMIT_BYTES, cache_bytes   # lazy: the grid rules stay light
    nxt = refine_within(grid, cap)
    if nxt is None:
        return None, 0.0, False, f"the node budget {cap:.3g} allows no finer grid than {grid.n_theta}x{grid.n_phi}"
    cg = coarse_of(nxt)
    reuse = (cg.n_theta, cg.n_phi, cg.theta_min, cg.phi_min) == (grid.n_theta, grid.n_phi, grid.theta_min, grid.phi_min)
    cost = 0.0
    for n in [nxt.n_theta * nxt.n_phi] + ([] if reuse else [cg.n_theta * cg.n_phi]):
        cached = cache is not False and cache_bytes(n, K, "bspline") <= CACHE_LIMIT_BYTES
        cost += n * steps * (1.0 if cached else UNCACHED_COST)
    if budget is not None and work + cost > budget:
        return None, 0.0, False, (f"the next grid {nxt.n_theta}x{nxt.n_phi} would bring the work to "
                                  f"{work + cost:.3g} node-steps, above the budget {budget:.3g} "
                                  f"(autogrid.TRANSIENT_WORK_BUDGET; --max-nodes sets the cap instead)")
    return nxt, cost, reuse, ""
