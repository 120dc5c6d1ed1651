"""Runs that choose their own box, grid and step and say how far they can be trusted.

``run_stationary_checked`` (``taichi-gear pi --stationary``): the stationary periodic PDF (dominant eigenvector of
the one-period PI operator of eqs. (12)-(18), ``stationary.run_stationary``) on the grid that
``autogrid.stationary_choice`` picks from the physics, plus a second solve on the same box with
``autogrid.COARSE_FACTOR`` times the cells per axis (``coarse_dt``: the same step). The difference of the two is the error estimate: per metric
(``P(Θ > β) = 0.563 ± 0.004``) and as the L1 distance of the PDFs (the coarse one interpolated onto the fine grid
by cubic B-splines). The status comes from ``trust.assess``.

``run_pi_checked`` (``taichi-gear pi``): time stepping on the box that ``autogrid.transient_choice`` finds for the
initial PDF and the horizon, with the same status rules (mass that left the grid, negative mass, r) and, when
affordable, the same coarse-resolution error estimate of the final PDF. The negative mass that counts is the final
PDF's: a narrow start can dip below zero at an early step (Table 1 from gauss:0,0,2e-4,1e-3: 0.018 at some step,
7e-7 at the end, true L1 error 0.014 against twice the cells), and the estimate measures what that step left; the
worst step's negative mass is then a warning, and it counts in full only when no estimate was made. On a grid with
fewer than MIN_SPREAD_CELLS cells per noise spread λ√t the estimate compares two under-resolved grids and counts
PRE_ASYMPTOTIC_FACTOR times. Both rules come from the true errors of ``scripts/calibrate_transient.py``.
"""
from __future__ import annotations

import math
import time
import warnings
from pathlib import Path

import numpy as np

from taichi_gear import trust
from taichi_gear.density import autogrid
from taichi_gear.density.aggregation import averaging_model
from taichi_gear.density.diagnostics import SIDES, side_leaks
from taichi_gear.density.direct import check_size
from taichi_gear.density.direct import fits as direct_fits
from taichi_gear.density.pathint import PIOperator, steps_per_period
from taichi_gear.density.physics import stationary_physics
from taichi_gear.density.stationary import DEFAULT_METHOD, negative_fraction, run_stationary
from taichi_gear.grid import Grid
from taichi_gear.initial import GaussInit, default_init
from taichi_gear.io import RunResult, save_result
from taichi_gear.metrics import (gear_errors, gear_metrics, l1_distance, landscape_metrics, marginals,
                                 metric_errors, region_masses)
from taichi_gear.model import exact_stationary_pdf
from taichi_gear.params import ParamError
from taichi_gear.progress import stage_reporter
from taichi_gear.runs import GEAR_PHASES  # gear metrics: phases per period
from taichi_gear.stencils import prolong

__all__ = ["run_stationary_checked", "prolong", "metric_errors", "reaches_edges", "box_term", "BOX_LEAK_TARGET",
           "half_noise_correction", "coarse_dt", "REFINE_ABOVE"]

SPLITTING_FACTOR = 1.0    # bound δΔt·this on the L1 error the transport/noise splitting leaves (measured <= 0.92 δΔt
#                          at δ = 8.6e-3..3e-2 after the half-noise correction; invisible to the coarse solve)
LEAK_UNRELIABLE = 0.05   # stationary: mass carried out of the box per period x 1/δ above this: unreliable ...
LEAK_WARN = 0.01         # ... above this: warning
CHECKPOINT_DIR = "stationary_state"   # run_stationary_checked: the solver states of its solves, while they run
PILOT_TOL = dict(arnoldi=1e-8, twolevel=1e-6, direct=1e-10)   # solver tolerance of the pilot solve (it only places
                                                             # the box; direct: exact anyway)
BOX_GROWTH = 0.5         # a side of the automatic box where the pilot's PDF reaches the edge grows by this fraction
#                          of the box's width, and the pilot is solved again (the ε = 0 box cut Table 1's resonant
#                          free-flight layer at u = 2δ(H − min H)/λ² = 10: P(Θ > β) 0.5920 against the Monte Carlo
#                          0.5831 ± 0.0031; with Θ from −1e-4, 0.5862; scripts/slow_mode.py shows the layer)
REFINE_ABOVE = 0.5       # an automatic grid whose error estimate exceeds this x tol (status warning or worse) is
#                          refined by 1/COARSE_FACTOR per axis on the same box (Table 1 with the grown box: L1
#                          0.031 at 16 cells per σ, 0.0086 at 22: the resonant layer needs the finer grid); the
#                          pilot's estimate (``_pilot_proxy``) refines before the error-estimate solve where it is above
MAX_REFINES = 3          # refinements of one solve: the first wherever the estimate asks; each later one only where
#                          the refinement before it shrank the estimate by a factor that, once more, brings it to
#                          REFINE_ABOVE x tol (``autogrid.converging``; the margin because the measured estimates fell
#                          1.5-3x slower than that prediction): a grid-to-grid L1 that does not fall that way (erratic
#                          numerical diffusion, a box term) is left to the Monte Carlo stand-in, not to more solves
# Off: with both on, δ = 1e-3, ε = 1e-3 (ok before) ended unreliable: its fine solve, deflated by a chained pilot's
# slow error, did not converge, the pilot proxy then refined and the estimate reused that solve (L1 0.593)
CHAIN_PILOTS = False     # a later pilot starts from the last pilot's fixed point (fewer periods; see above)
PILOT_PROXY = False      # the half-cells pilot may trigger the refinement without the first estimate solve
PROXY_SCALE = ((4.0 / 3.0) ** 4 - 1.0) / (2.0 ** 4 - 1.0)   # fine − coarse (COARSE_FACTOR) L1 per fine − pilot (½) L1
#                          at convergence order 4, the smallest of orders 1-4 (0.33 at order 1, 0.26 at 2): the
#                          pilot refines a grid early only where the error-estimate solve would have refined it
MAX_BOX_GROWTHS = 3      # at most this many growths; a pilot still at the edge after them gives a warning
REFIT_MASS_CUT = 1e-3    # the refit keeps a side whose cut-off strip holds more of the pilot's mass at any phase
BOX_LEAK_TARGET = 1e-3   # a side whose box term (mass removed per period x slowest transient, ``box_term``) exceeds
#                          this grows ...
BOX_LEAK_GROWTH = 0.25   # ... by this fraction of the box's width (δ = 7e-4, λ = 3e-5, ε = 2.5e-4: the refit box cut
#                          the free play at Θ = 2.6e-5, box term 0.012, and P(Θ > β) was 0.0073 above a box that holds
#                          the free play)
EDGE_CELLS = 3           # the pilot's support within this many cells of a side "reaches the edge" ...
EDGE_SIGMAS = 0.6875     # ... or, for a pilot finer than the default, within this many σ (before refit_box's pad of
#                          2.5 cells; 5.5 pilot cells at the default 8 cells per σ): a band of the same width. Table 1
#                          with 26.7 cells per σ (scripts/table1_confirm.py): 3 cells of its 13-cells-per-σ pilot
#                          missed the resonant layer at Θ_lo, the box cut it and P(Θ > β) at phase 0 was 0.594
#                          against the Monte Carlo 0.583; this band grew the box and gave 0.584
#                          estimate compares two under-resolved grids (``scripts/calibrate_transient.py``: at 1.05
#                          cells it was 1/4.9 and 1/5.8 of the true error, at 1.66 and above 0.17-0.81 of it) ...


def pdf_l1(pa, pb, grid):
    """Σ|pa − pb| hθhΦ of the two PDFs normalised on ``grid`` (``metrics.l1_distance``, joint)."""
    return l1_distance(pa, pb, grid.theta, grid.phi)["joint"]


def reaches_edges(tr2, pr2, pg, params, free_theta=True, free_phi=True) -> dict:
    """Which sides of the pilot grid ``pg`` its refit support (``autogrid.refit_box``: tr2, pr2, padded by
    REFIT_PAD_CELLS + ½ cells) reaches: within EDGE_CELLS cells of the side, or within EDGE_SIGMAS σ of it before the pad, whichever
    band is wider (the σ of the ε = 0 PDF, ``autogrid.stationary_sigmas``), so that a finer pilot tests the same band as
    the default one. Sides the user fixed (free_theta / free_phi False) never grow."""
    sth, sph = autogrid.stationary_sigmas(params)
    pad = autogrid.REFIT_PAD_CELLS + 0.5        # refit_box's pad beyond the outer node's half cell
    bt, bp = EDGE_CELLS * pg.dtheta, EDGE_CELLS * pg.dphi
    if sth is not None:
        bt = max(bt, EDGE_SIGMAS * sth - pad * pg.dtheta)
        bp = max(bp, EDGE_SIGMAS * sph - pad * pg.dphi)
    return dict(theta_lo=bool(free_theta and tr2[0] <= pg.theta_min + bt),
                theta_hi=bool(free_theta and tr2[1] >= pg.theta_max - bt),
                phi=bool(free_phi and max(-pr2[0], pr2[1]) >= pg.phi_max - bp))


def _start_vector(params, grid):
    """Arnoldi start: the ε = 0 Boltzmann density on the grid (a good first guess also for small ε)."""
    if params.lam > 0 and params.delta > 0:
        return exact_stationary_pdf(grid.theta, grid.phi, params.replace(eps=0.0, kappa_amp=0.0))
    return None


DIFFUSION_L1_FACTOR = 2.0 / math.e   # L1 distance per unit relative temperature error of an exponential energy law


def _diffusion_bound(meta) -> float:
    """L1 error the interpolation's numerical diffusion leaves in a stationary PDF: the ratio r of the energy one
    transport step adds to the energy the noise adds (``diagnostics.numerical_diffusion``) is the relative error
    of the stationary temperature (energy in = energy out: the numerical part adds to λ²), and for the energy law
    exp(−H/T) of the lightly damped oscillator a relative temperature error r moves the PDF by L1 ≈ (2/e)|r|.
    The coarse second solve does not see it where r hardly changes with the cells. Measured at δ = 1.2e-4,
    λ = 1.5e-4 (171x144, 16 cells per σ): r = −0.018, Φ variance −2.1 %, L1 0.0166-0.0186 against the exact PDF,
    where the coarse solve differed by only 0.0048."""
    r = trust._num(meta.get("diagnostics", {}).get("r"))
    return DIFFUSION_L1_FACTOR * abs(r) if r is not None and math.isfinite(r) else 0.0


def _solver_bound(meta, delta: float) -> float:
    """Bound on the L1 error a solve leaves by stopping early: residual ‖Pp − p‖₁/‖p‖₁ per period times the
    relaxation time (1/gap, in periods) of the slowest transient (1/δ where the solver did not measure it).
    Negligible for Arnoldi (residual ~1e-13), about 2e-4 for the two-level default at Table 1 (residual 3e-8,
    relaxation max(coarse energy transient, 2/δ) = 6 667 periods)."""
    r, t = float(meta.get("residual", 0.0)), float(meta.get("relaxation_periods", float("nan")))
    if not (math.isfinite(t) and t > 0):
        t = 1.0 / delta
    return r * t if math.isfinite(r) else float("inf")


def warm_start(p, src: Grid, dst: Grid):
    """Start vector on ``dst`` from a fixed point ``p`` on ``src`` (B-spline prolongation, negative values cut,
    renormalised); None when it holds no mass. Only the solver's starting point: the fixed point does not depend
    on it, the number of operator periods does."""
    q = np.clip(prolong(p, src, dst), 0.0, None)
    m = q.sum() * dst.cell_area
    return q / m if m > 0 and np.isfinite(m) else None


def half_noise_correction(pdf, params, grid, dt):
    """Remove half a step of noise from a PDF of the PI scheme: p − (λ²Δt/4) ∂²p/∂Φ² (central differences).

    The PI step is transport then noise (eqs. 12-18), a first-order splitting; its stationary PDFs lie half a
    noise step (variance λ²Δt/2) away from those of the symmetric, second-order splitting N½ T N½
    (if N T p = p then q = N_−½ p solves N½ T N½ q = q). Measured at δ = 3e-2, Δt = 0.25: the error of the
    Φ marginal drops from 0.0032 to 0.0006. Works on (..., Nθ, NΦ) arrays.
    """
    p = np.asarray(pdf, dtype=np.float64)
    pad = [(0, 0)] * (p.ndim - 1) + [(1, 1)]
    q = np.pad(p, pad)
    d2 = (q[..., 2:] - 2.0 * q[..., 1:-1] + q[..., :-2]) / grid.dphi**2
    return p - 0.25 * params.lam**2 * dt * d2


def _corrected(r, params, grid, dt):
    """run_stationary result with the half-noise correction applied to its PDFs (marginals, metrics redone)."""
    a, m = r.arrays, r.meta
    for k in ("pdf", "pdf_mean", "phases"):
        a[k] = half_noise_correction(a[k], params, grid, dt)
    th, ph = grid.theta, grid.phi
    a["marg_theta"], a["marg_phi"] = marginals(a["pdf"], th, ph)
    a["marg_theta_mean"], a["marg_phi_mean"] = marginals(a["pdf_mean"], th, ph)
    m["metrics_uncorrected"] = m["metrics"]
    m["metrics"] = landscape_metrics(a["pdf_mean"], th, ph, params.beta, params.kappa)
    m["masses_phase0"] = region_masses(a["pdf"], th, ph, params.beta)
    m["half_noise_correction"] = True
    m["negative_mass"] = float(-np.minimum(a["pdf"], 0).sum() * grid.cell_area)
    return r


def _gear(params, grid, a, dt, interp, flow, arch, cache):
    """Gear metrics (``analysis.gear_metrics``) of the stationary PDF over ``GEAR_PHASES`` phases: one period of PI
    steps of 1/GEAR_PHASES from the (corrected) phase-0 fixed point when the solve's
    K = 1/Δt phases are fewer and the PDF changes with the phase; else the solve's own phases."""
    K = a["phases"].shape[0]
    phases, n = a["phases"], K
    if K < GEAR_PHASES and params.forced and GEAR_PHASES % K == 0:
        op = PIOperator(params, grid, 1.0 / GEAR_PHASES, interp, flow, cache=cache, arch=arch)
        q = a["pdf"]
        out = []
        for j in range(GEAR_PHASES):
            q = op.step(q, j)
            q = q / grid.mass(q)
            out.append(q)
        phases, n = np.stack(out), GEAR_PHASES
    g = gear_metrics(phases, (np.arange(n) + 1.0) / n, grid.theta, grid.phi, params)
    g["phases"] = n
    return g


def _physics(params, grid, a, dt, interp, flow, arch, cache, mixing: bool) -> dict:
    """``density.physics.stationary_physics`` of a stationary solve: the maxima of the PDF at every phase and, with
    ``mixing``, |μ₂| of the period map deflated with the solve's own (uncorrected) fixed point."""
    op = None
    if mixing:
        op = PIOperator(params, grid, dt, interp, flow, cache=cache, arch=arch)
    return stationary_physics(params, grid, a["phases"], op, p_fixed=a.get("pdf_fixed"))


def coarse_dt(dt: float) -> float:
    """Step of the error-estimate solve: the same Δt. (Twice the step was tried: at δ = 3.5e-3, κ = 229 the
    coarse solve at 2Δt differed by L1 0.11 from a fine solve whose true error was 0.004. The step's own error
    is bounded by the splitting term δΔt instead.)"""
    return 1.0 / int(round(1.0 / dt))


def _solve(params, grid, dt, interp, flow, init, arnoldi_tol, arch, cache, method=None, progress=False,
           checkpoint=None, resume=False, slow_from=None):
    """One stationary solve with the half-noise correction. ``slow_from`` = (RunResult, its Grid) of an earlier solve
    on the same box: its slow error (``arrays["slow_mode"]``), prolonged to ``grid``, deflates this one (two-level
    solver only; ignored for another box)."""
    extra = None
    src = None if slow_from is None else slow_from[1]
    same_box = src is not None and (src.theta_min, src.theta_max, src.phi_min, src.phi_max) == \
        (grid.theta_min, grid.theta_max, grid.phi_min, grid.phi_max)
    if same_box and slow_from[0].arrays.get("slow_mode") is not None and method in (None, "twolevel"):
        # only from a solve on the same box: the pilot's (another box) made Table 1's 419x169 solve take 1369
        # applications instead of 572; on the same box the refined solve took 409 instead of 420 and its estimate
        # solve 217 instead of 436 (that solve is now a reuse)
        extra = [prolong(slow_from[0].arrays["slow_mode"], src, grid)]
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        p0 = init if init is not None else _start_vector(params, grid)
        if p0 is None:
            p0 = default_init(params).pdf(grid)
        r = run_stationary(params, grid, dt=dt, interp=interp, flow=flow, init=p0, arch=arch, cache=cache,
                           tol=arnoldi_tol, method=method, progress=progress, checkpoint=checkpoint, resume=resume,
                           extra=extra)
    r.meta["deflated"] = extra is not None
    r.meta["warnings"] = [str(w.message) for w in caught]
    r.arrays["pdf_fixed"] = r.arrays["pdf"].copy()    # the operator's own eigenvector, before the correction
    return _corrected(r, params, grid, dt)


def _stage(name, grid, r) -> dict:
    """What one solve of ``run_stationary_checked`` cost, for meta['stages']."""
    m = r.meta
    return dict(stage=name, grid=[grid.n_theta, grid.n_phi], applications=int(m["applications"]),
                wall_s=float(m["timings"]["wall_s"]), deflated=bool(m.get("deflated", False)), status=m["status"])


def _error_estimate(params, grid, dt, fine, *, interp, flow, arnoldi_tol, arch, cache, method, checkpoint, resume,
                    say, reuse=None):
    """The error estimate of a stationary solve (arrays ``a``, meta ``m``): a second solve on the same box and Δt
    with COARSE_FACTOR × the cells per axis, warm-started and deflated from the fine one (``rule`` in the returned
    dict)."""
    a, m = fine.arrays, fine.meta
    cg = autogrid.coarse_of(grid)
    cdt = coarse_dt(dt)
    if reuse is not None and reuse[1] == cg and cdt == dt:
        # a solve on exactly this grid and step exists (the fine solve before a refinement): it is the second solve
        say(f"error estimate: the earlier solve on {cg.n_theta}x{cg.n_phi}, dt {cdt:g}")
        coarse = reuse[0]
    else:
        say(f"error estimate: second solve on {cg.n_theta}x{cg.n_phi}, dt {cdt:g}")
        c0 = warm_start(a["pdf"], grid, cg) if cdt == dt else None
        coarse = _solve(params, cg, cdt, interp, flow, c0, arnoldi_tol, arch, cache, method=method,
                        checkpoint=checkpoint, resume=resume, slow_from=(fine, grid) if cdt == dt else None)
    ca, cm = coarse.arrays, coarse.meta
    coarse_gear = _gear(params, cg, ca, cdt, interp, flow, arch, cache)
    stride = int(round(cdt / dt))
    fine_mean = a["phases"][stride - 1::stride].mean(axis=0)   # the fine PDF at the coarse solve's phases
    mf = landscape_metrics(fine_mean, grid.theta, grid.phi, params.beta, params.kappa)
    q = prolong(ca["pdf_mean"], cg, grid)
    l1_res = pdf_l1(fine_mean, q, grid)
    split = SPLITTING_FACTOR * params.delta * dt
    merr = metric_errors(mf, cm["metrics"])
    solver = _solver_bound(m, params.delta) + _solver_bound(cm, params.delta)
    diffusion = _diffusion_bound(m)
    box = box_term(m, params.delta)
    for k in ("mass_upper", "mass_lower", "mass_free"):
        if k in merr:
            # a probability moves by at most half the L1 distance; the box removes at most ``box`` of the mass
            merr[k] += 0.5 * (split + solver + diffusion) + box
    est = dict(l1=l1_res + split + solver + diffusion + 2.0 * box, l1_resolution=l1_res, splitting=split,
               solver=solver, diffusion=diffusion, diffusion_r=m["diagnostics"].get("r"), box=box,
               leak_per_period=float(m.get("leak_per_period", 0.0)),
               l1_phase0=pdf_l1(a["pdf"], prolong(ca["pdf"], cg, grid), grid),
               metrics=merr, coarse_grid=cg.to_dict(),
               coarse_metrics=cm["metrics"], coarse_status=cm["status"], coarse_wall_s=cm["timings"]["wall_s"],
               coarse_gear=coarse_gear, factor=autogrid.COARSE_FACTOR, coarse_dt=cdt, coarse_reused=coarse is (reuse or (None,))[0],
               stage=None if coarse is (reuse or (None,))[0] else _stage("error estimate", cg, coarse),
               rule="second solve on the same box and dt with COARSE_FACTOR x the cells per axis; "
                    "error = |fine - coarse| per metric and L1 of the period-mean PDFs, plus the splitting bound "
                    "SPLITTING_FACTOR * delta * dt, plus the solver bound residual x relaxation periods of both "
                    "solves, plus DIFFUSION_L1_FACTOR * |r| (the numerical diffusion's temperature error), plus twice the box "
                    "term (leak per period x slowest transient; each probability: once)")
    return est


def _pilot_proxy(params, grid, dt, fine, pilot, pg):
    """L1 estimate of the fine solve from the pilot on its box (half the cells per axis; None for another box),
    the terms of ``_error_estimate`` with the fine − pilot distance in place of fine − coarse, scaled by
    PROXY_SCALE (the smallest ratio of the two distances a convergence order up to 4 gives). It only decides an
    early refinement: the refined grid has its own error-estimate solve."""
    if pg is None or pg != autogrid.coarse_of(grid, 0.5):
        return None
    m = fine.meta
    d = pdf_l1(fine.arrays["pdf_mean"], prolong(pilot.arrays["pdf_mean"], pg, grid), grid)
    res = PROXY_SCALE * d
    split = SPLITTING_FACTOR * params.delta * dt
    solver = 2.0 * _solver_bound(m, params.delta)      # the coarse solve's bound, as large as the fine one's
    diffusion = _diffusion_bound(m)
    box = box_term(m, params.delta)
    return dict(l1=res + split + solver + diffusion + 2.0 * box, l1_resolution=res, l1_pilot=d, diffusion=diffusion,
                box=box, rule=f"pilot on the same box with half the cells: PROXY_SCALE = {PROXY_SCALE:.3g} x L1 "
                              f"{d:.3g} + the bounds of _error_estimate")


def _side_terms(params, grid, dt, r, interp, flow, arch) -> dict:
    """Box term of each side of a stationary solve ``r`` on ``grid``: the mass its absorbing edge removes per period
    (``diagnostics.side_leaks``) times the slowest transient (``relaxation_periods``): a deficit of that size builds
    up before the lost mass would have relaxed back."""
    op = PIOperator(params, grid, dt, interp, flow, cache=False, arch=arch)
    a = r.arrays
    leaks = side_leaks(op, [a["pdf"]] + list(a["phases"][:-1]))
    tau = _relaxation(r.meta, params.delta)
    return {k: v * tau for k, v in leaks.items()}


def _relaxation(meta, delta) -> float:
    t = float(meta.get("relaxation_periods") or float("nan"))
    return t if math.isfinite(t) and t > 0 else 2.0 / delta


def box_term(meta, delta) -> float:
    """The probability a box's absorbing edges can move: leak per period × slowest transient in periods. Measured
    against a box that holds the whole free play (aligned cells, ``scripts/forced_box_study.py``): the change of
    P(Θ > β) was 0.5-0.65 of it at five ε > 0 points (Table 1: 0.0010 of 0.0017; δ = 7e-4, λ = 3e-5, ε = 2.5e-4:
    0.0073 of 0.0116)."""
    return float(meta.get("leak_per_period", 0.0)) * _relaxation(meta, delta)


def _cell(g: Grid, side) -> float:
    return g.dphi if side == "phi" else g.dtheta


def _strip_masses(phases, g: Grid, lo, hi, pm) -> dict:
    """The largest share over the phases of the mass in each strip that a box (lo, hi) x (−pm, pm) cuts off ``g``:
    Θ below lo, Θ above hi, |Φ| above pm (inside the Θ range)."""
    q = np.clip(np.asarray(phases, dtype=float), 0.0, None)
    tot = q.sum(axis=(1, 2))
    tot = np.where(tot > 0, tot, 1.0)
    th, ph = g.theta, g.phi
    inside = (th >= lo) & (th <= hi)
    return dict(theta_lo=float(np.max(q[:, th < lo, :].sum(axis=(1, 2)) / tot)),
                theta_hi=float(np.max(q[:, th > hi, :].sum(axis=(1, 2)) / tot)),
                phi=float(np.max(q[:, inside][:, :, np.abs(ph) > pm].sum(axis=(1, 2)) / tot)))


def _grown(g: Grid, grow: dict) -> tuple:
    """(theta_range, phi_range) of ``g`` with each side moved out by ``grow[side]`` times the width of its axis
    (Φ symmetric: each edge by half of that)."""
    wt, wp = g.theta_max - g.theta_min, g.phi_max - g.phi_min
    pm = g.phi_max + 0.5 * grow.get("phi", 0.0) * wp
    return (g.theta_min - grow.get("theta_lo", 0.0) * wt, g.theta_max + grow.get("theta_hi", 0.0) * wt), (-pm, pm)


class _Pilots:
    """The coarse pilot solves (half the cells per axis) of one forced stationary run and the choice of a box: what
    ``_forced_box`` steps share."""

    def __init__(self, params, *, dt, n_sigma, max_nodes, theta_range, phi_range, shape, interp, flow, arnoldi_tol,
                 arch, cache, method, ck, resume, say, stages):
        self.params, self.dt, self.interp, self.flow, self.arch, self.cache = params, dt, interp, flow, arch, cache
        self.method, self.ck, self.resume, self.say, self.stages = method, ck, resume, say, stages
        self.given = dict(theta_range=theta_range, phi_range=phi_range)
        self.sizes = dict(n_sigma=n_sigma, max_nodes=max_nodes, shape=shape)
        self.free = dict(theta_lo=theta_range is None, theta_hi=theta_range is None, phi=phi_range is None)
        self.tol = PILOT_TOL[method] if arnoldi_tol is None else max(arnoldi_tol, PILOT_TOL[method])
        self.wall = 0.0
        self.last = None      # (fixed point, Grid) of the last pilot solved: the start of the next

    def choose(self, tr, pr):
        """The fine choice on the box (tr, pr), a range the user gave overriding it."""
        g = self.given
        return autogrid.stationary_choice(self.params, dt=self.dt, theta_range=g["theta_range"] or tr,
                                          phi_range=g["phi_range"] or pr, **self.sizes)

    def solve(self, choice, tag):
        """(RunResult, Grid, box term per side) of a pilot on the box of ``choice``."""
        g = autogrid.coarse_of(choice.grid, 0.5)
        self.say(f"pilot solve for the support on {g.n_theta}x{g.n_phi}")
        # a pilot starts from the Boltzmann density, never from a sweep neighbour's PDF: a pilot's fixed point is
        # converged only to PILOT_TOL, and the box is chosen from it, so another start may move an edge by a cell and
        # change the grid, the estimate and the status (measured on a map, see ``warm`` of run_stationary_checked);
        # with CHAIN_PILOTS a later pilot starts from the last one's fixed point (Table 1: the two check pilots take
        # 344 and 224 applications from it, 940 and 432 from the Boltzmann start)
        src = self.last if CHAIN_PILOTS else None
        start = None if src is None else warm_start(src[0], src[1], g)
        r = _solve(self.params, g, self.dt, self.interp, self.flow, start, self.tol, self.arch, self.cache,
                   method=self.method, checkpoint=self.ck(tag), resume=self.resume)
        self.last = (r.arrays["pdf_fixed"], g)
        self.wall += r.meta["timings"]["wall_s"]
        self.stages.append(_stage("pilot", g, r))
        return r, g, _side_terms(self.params, g, self.dt, r, self.interp, self.flow, self.arch)


def _grow(pl: _Pilots, choice):
    """Step 1 of ``_forced_box``: pilots on growing boxes. Returns (pilot RunResult, its Grid, box terms, sides
    reached, sides leaking, refit support (tr, pr), growths)."""
    growths = []
    while True:
        pr, pg, terms = pl.solve(choice, "pilot" if not growths else f"pilot{len(growths)}")
        tr2, pr2 = autogrid.refit_box(pr.arrays["pdf_mean"], pg)
        at = reaches_edges(tr2, pr2, pg, pl.params, pl.free["theta_lo"], pl.free["phi"])
        leaking = {k: bool(pl.free[k] and terms[k] > BOX_LEAK_TARGET) for k in terms}
        grow = {k: BOX_GROWTH if at[k] else BOX_LEAK_GROWTH for k in at if at[k] or leaking[k]}
        if not grow or len(growths) >= MAX_BOX_GROWTHS:
            return pr, pg, terms, at, leaking, (tr2, pr2), growths
        tr_g, pr_g = _grown(pg, grow)
        growths.append(dict(sides=sorted(grow), edge=[k for k in grow if at[k]],
                            box_terms={k: terms[k] for k in grow}, theta=list(tr_g), phi=list(pr_g)))
        pl.say(f"the pilot's PDF reaches or leaks through the box edge ({', '.join(sorted(grow))}): box grown to "
               f"theta [{tr_g[0]:.4g}, {tr_g[1]:.4g}], phi +-{pr_g[1]:.4g}")
        choice = pl.choose(tr_g, pr_g)


def _narrow(pl: _Pilots, outer: Grid, box: dict, pilot):
    """Step 2 of ``_forced_box``: check pilots on the narrowed ``box`` (side -> edge); a narrowed side that leaks
    moves back out by BOX_LEAK_GROWTH of the width, at most to ``outer``'s extent (which it takes after
    MAX_BOX_GROWTHS checks). Returns (box, checks, (RunResult, Grid) of the pilot to start from)."""
    extent = dict(theta_lo=outer.theta_min, theta_hi=outer.theta_max, phi=outer.phi_max)
    checks = []
    for attempt in range(MAX_BOX_GROWTHS + 1):
        narrowed = [k for k in SIDES if abs(box[k] - extent[k]) > _cell(outer, k)]
        if not narrowed:
            break
        cand = pl.choose((box["theta_lo"], box["theta_hi"]), (-box["phi"], box["phi"]))
        cr, cg, cterms = pl.solve(cand, f"pilot_check{attempt or ''}")
        bad = [k for k in narrowed if cterms[k] > BOX_LEAK_TARGET]
        checks.append(dict(grid=cg.to_dict(), box_terms=cterms, moved_out=bad))
        if not bad:
            return box, checks, (cr, cg)
        (lo, hi), (_, pm) = _grown(cg, dict.fromkeys(bad, BOX_LEAK_GROWTH))
        moved = dict(theta_lo=max(lo, extent["theta_lo"]), theta_hi=min(hi, extent["theta_hi"]),
                     phi=min(pm, extent["phi"]))
        box = dict(box, **{k: extent[k] if attempt == MAX_BOX_GROWTHS else moved[k] for k in bad})
    return box, checks, pilot


def _forced_box(params, choice, *, first_dt_rule, dt_given, **context):
    """The box of a forced stationary solve, from coarse pilot solves (half the cells per axis).

    1. Grow (``_grow``): a pilot on the box; a side grows where the pilot's PDF reaches it (``reaches_edges``:
       BOX_GROWTH of the width) or where the mass its absorbing edge removes, times the slowest transient
       (``_side_terms``), exceeds BOX_LEAK_TARGET (BOX_LEAK_GROWTH of the width); at most MAX_BOX_GROWTHS times.
       The forcing carries probability into the free play on long flights whose density is low beside the contact
       peak: an edge there shows in the flux across it, not in the marginal.
    2. Narrow (``_narrow``): to the support of the last pilot's marginals (``autogrid.refit_box``), except on a
       side reached, leaking, or whose strip held more than REFIT_MASS_CUT of the mass at some phase; check
       pilots move a narrowed side that leaks back out.
    ``context``: the keywords of ``_Pilots``. Returns (choice, pilot record, the pilot RunResult to start from, its
    Grid).
    """
    pl = _Pilots(params, **context)
    pr, pg, terms, at, leaking, (tr2, pr2), growths = _grow(pl, choice)
    still = sorted(set(k for k, v in at.items() if v) | set(k for k, v in leaking.items() if v))
    pm2 = min(max(-pr2[0], pr2[1]), pg.phi_max)
    cut = _strip_masses(pr.arrays["phases"], pg, tr2[0], tr2[1], pm2)
    keep = {k: at[k] or leaking[k] or cut[k] > REFIT_MASS_CUT for k in at}
    box = dict(theta_lo=pg.theta_min if keep["theta_lo"] else max(tr2[0], pg.theta_min),
               theta_hi=pg.theta_max if keep["theta_hi"] else min(tr2[1], pg.theta_max),
               phi=pg.phi_max if keep["phi"] else pm2)
    box, checks, (pr, start_grid) = _narrow(pl, pg, box, (pr, pg))
    tr2, pm2 = (box["theta_lo"], box["theta_hi"]), box["phi"]
    pilot = dict(grid=pg.to_dict(), refit_theta=list(tr2), refit_phi=[-pm2, pm2], wall_s=pl.wall,
                 growths=growths, still_at_edge=still, box_terms=terms, strip_masses=cut, check=checks or None)
    choice = pl.choose(tr2, (-pm2, pm2))
    choice.why["auto_box"] = True
    choice.why["reason"] = choice.why["reason"].replace("stationary support (given)",
                                                         "stationary support (refit from a coarse pilot solve)")
    if dt_given is None:
        choice.why["reason"] = choice.why["reason"].replace(f"dt = {pl.dt:g} (given)", first_dt_rule)
    choice.why["pilot"] = pilot
    return choice, pilot, pr, start_grid


def _first_choice(params, method, choose: dict):
    """``autogrid.stationary_choice`` of a stationary run; for the direct method refused (``check_size``) before any
    kernel runs when the grid is too large for one LU (with forcing: the unforced box's grid, as fine)."""
    if method == "direct" and params.forced:
        c0 = autogrid.stationary_choice(params.replace(eps=0.0), **choose)
        check_size(c0.grid.n_theta * c0.grid.n_phi, steps_per_period(c0.dt))
    choice = autogrid.stationary_choice(params, **choose)
    if method == "direct":
        check_size(choice.grid.n_theta * choice.grid.n_phi, steps_per_period(choice.dt))
    return choice


def _earned(params, a, m, est, pilot, tol):
    """(verdict, negative mass, edge mass) of a stationary solve: ``trust.assess`` on its diagnostics and estimate,
    with the stationary checks beside them (the coarse solve's own status, mass in the box's outer cells at the
    worst phase, a pilot still at an edge, the mass the box lets out per period over the relaxation time 1/δ)."""
    neg = negative_fraction(a["pdf"])
    extra_un = []
    if est is not None and est["coarse_status"] != "ok":
        extra_un.append(f"the coarse error-estimate solve is {est['coarse_status']}")
    edge = max([_edge_mass(a["pdf_mean"])] + [_edge_mass(q) for q in a["phases"]])   # the worst phase
    extra_wa = [f"{edge:.2g} of the mass in the outermost 2 cells of the box"] if edge > 1e-3 else []
    if pilot is not None and pilot["still_at_edge"]:
        extra_wa.append(f"the pilot's PDF still reaches the box edge ({', '.join(pilot['still_at_edge'])}) after "
                        f"{len(pilot['growths'])} growths of the box: its tail may be cut; widen --theta-range/--phi-range")
    if edge > trust.MASS_UNRELIABLE:
        extra_un.append(f"{edge:.2g} of the mass in the outermost 2 cells: the box cuts the PDF")
        extra_wa = []
    # the stationary analogue of 'mass left the grid': what leaves per period, over the energy relaxation time 1/δ
    # (a box that cuts the PDF at one phase only: δ = 3e-2, κ(t) with a = 0.3 lost 0.6 % per period and the PDF
    # was off by L1 0.31 while the period-mean edge mass was 0.0007)
    # (Table 1's default box: 2.2e-6 per period, 0.0074 over 1/δ, and a finer solve agrees to 1e-4: ok)
    leak = float(m.get("leak_per_period", 0.0)) / params.delta
    if leak > LEAK_UNRELIABLE:
        extra_un.append(f"the box loses {m['leak_per_period']:.2g} of the mass per period ({leak:.2g} over the "
                        f"relaxation time 1/delta): it cuts the PDF")
    elif leak > LEAK_WARN:
        extra_wa.append(f"the box loses {m['leak_per_period']:.2g} of the mass per period ({leak:.2g} over 1/delta)")
    v = trust.assess(lam=params.lam, neg_mass=neg, r=m["diagnostics"].get("r"), solver_status=m["status"],
                     solver_message=m["message"], error_estimate=None if est is None else est["l1"], tol=tol,
                     metrics=m["metrics"], estimate_expected=True, extra_unreliable=extra_un, extra_warnings=extra_wa)
    return v, neg, edge


def run_stationary_checked(params, *, shape=None, theta_range=None, phi_range=None, dt=None, interp="bspline",
                           flow="exact", init=None, arnoldi_tol=None, tol=trust.DEFAULT_TOL, estimate=True,
                           n_sigma=None, max_nodes=autogrid.MAX_NODES_STATIONARY, out_dir=None,
                           arch=None, cache="auto", progress=None, method=None, resume=False,
                           mixing=False, warm=None) -> RunResult:
    """Stationary periodic PDF with the grid chosen from the physics, an error estimate and an earned status.

    Parameters
    ----------
    params : GearParams
    shape, theta_range, phi_range, dt : explicit choices override the automatic ones (``autogrid``)
    init : (Nθ, NΦ) start vector or GaussInit (default: the ε = 0 Boltzmann density on the grid)
    arnoldi_tol : solver tolerance: ARPACK's for 'arnoldi' (None: 1e-10), the residual target for 'twolevel'
        (None: 3e-8; ``stationary.DEFAULT_TOL``)
    method : 'twolevel' (``density.aggregation``) or 'arnoldi'; None: ``stationary.DEFAULT_METHOD`` ('twolevel')
    tol : tolerance on the L1 error estimate (status 'unreliable' above it, 'warning' above tol/2)
    estimate : make the coarse second solve (False: the status says 'no error estimate')
    n_sigma, max_nodes : cells per σ of the automatic grid (None: ``autogrid.n_sigma_rule``) and its node cap; a
        refinement that the error estimate asks for may take up to ``autogrid.REFINE_HEADROOM`` x max_nodes
    progress : callable(str), a mode ('bar', 'lines', 'none', 'auto' = True; ``progress.stage_reporter``) or None
        (silent): told what is being solved
    mixing : also the second eigenvalue |μ₂| of the period map and the mixing time −1/ln|μ₂| in periods
        (``density.physics``, ``density.mixing``: a short deflated Arnoldi, about the cost of the fine solve);
        the maxima of the PDF and their masses are always in meta['physics']
    warm : (pdf, Grid) or None
        Continuation: a neighbouring point's stationary PDF (phase 0) and its grid, prolonged onto the grid of the
        fine solve as its start vector where the run is forced and that solve has no pilot (a box given); the fixed
        point does not depend on the start (to the solver tolerance), the number of operator periods does. An
        unforced run starts from the Boltzmann density, its exact answer, and ignores ``warm``. A forced run on
        the automatic box starts its fine solve from its own pilot and its pilots from the Boltzmann density, so
        that its box, grid and status are those of the same run without ``warm``: pilots started from the
        neighbour (δ 3e-5, ε 3.16e-5 from ε 1e-5) ended on another box, 137216 nodes against 177840, and said
        warning (estimate 0.0109) where the cold run says ok (0.0093).
    out_dir, resume : with ``out_dir``, each solve (pilot, fine, error-estimate) saves its solver state in
        ``out_dir/CHECKPOINT_DIR`` while it runs; ``resume=True`` continues from there (a finished solve is not
        repeated; the result has the same bits as an uninterrupted run). The states are removed when the result
        is saved.

    Returns
    -------
    io.RunResult with the earned ``status``/``message``, ``verdict`` (``trust.Verdict``), ``arrays`` and ``meta``:
    meta as ``stationary.run_stationary`` plus ``status``/``message``/``reasons`` (the earned
    status), ``choice`` (grid, Δt and why), ``error_estimate`` (l1, per-metric errors, coarse grid, coarse
    metrics) and ``solver_status``/``solver_message`` (the eigen-solver's own verdict).
    """
    run = _CheckedRun.start(params, dict(
        interp=interp, flow=flow, arnoldi_tol=arnoldi_tol, arch=arch, cache=cache, tol=tol, estimate=estimate,
        max_nodes=max_nodes, resume=resume, method=DEFAULT_METHOD if method is None else method,
        auto_grid=shape is None), out_dir=out_dir, progress=progress,
        choose=dict(n_sigma=n_sigma, dt=dt, max_nodes=max_nodes, theta_range=theta_range, phi_range=phi_range,
                    shape=shape), init=init, warm=warm)
    while True:
        fine = run.solve()
        nxt = run.next_grid()
        if run.proxy_refines(fine, nxt):     # the pilot already puts the estimate too high: no estimate solve
            run.move_to(nxt, fine)
            continue
        est = run.estimate(fine)
        if not run.estimate_refines(est, nxt):
            break
        run.move_to(nxt, fine)
    return run.finish(fine, est, mixing=mixing)


class _CheckedRun:
    """The state of ``run_stationary_checked``: the options, the grid and Δt of the next solve, its start vector
    and the solve that deflates it, what every solve cost (``stages``) and the refinements made so far."""

    def __init__(self, params, opts, say, ck_dir, choice, t0):
        self.params, self.o, self.say, self.ck_dir, self.t0 = params, opts, say, ck_dir, t0
        self.refined, self.written, self.stages = [], [], []
        self.init, self.warm_used = None, False
        self._take(choice, None, None, None)

    def _take(self, choice, pilot, pr, pg) -> None:
        """The choice the next solve is made on, and the pilot behind it (None: none), whose slow error deflates it."""
        self.choice, self.pilot, self.pr, self.pg_start = choice, pilot, pr, pg
        self.grid, self.dt = choice.grid, choice.dt
        self.deflate = (pr, pg) if pilot is not None else None

    @classmethod
    def start(cls, params, opts, *, out_dir, progress, choose, init, warm):
        """Check the run's arguments, make the first choice (and the forced box's pilots) and the start vector."""
        t0 = time.perf_counter()
        if choose["dt"] is not None:
            steps_per_period(choose["dt"])
        ck_dir = None if out_dir is None else Path(out_dir) / CHECKPOINT_DIR
        if opts["resume"] and (ck_dir is None or not ck_dir.is_dir()):
            raise ParamError(f"`resume`: no stationary solver state in {ck_dir} (`out_dir` = {out_dir}); allowed: "
                             f"the out_dir of an interrupted stationary run")
        o = dict(opts, out_dir=out_dir)
        say = stage_reporter(progress, "stationary")
        run = cls(params, o, say, ck_dir, _first_choice(params, o["method"], choose), t0)
        choice = run.choice
        if params.forced and choice.why.get("auto_box") and params.lam > 0 and params.delta > 0:
            run._take(*_forced_box(
                params, choice, dt=choice.dt, first_dt_rule=choice.why.get("dt_rule", ""), dt_given=choose["dt"],
                n_sigma=choose["n_sigma"], max_nodes=o["max_nodes"], theta_range=choose["theta_range"],
                phi_range=choose["phi_range"], shape=choose["shape"], interp=o["interp"], flow=o["flow"],
                arnoldi_tol=o["arnoldi_tol"], arch=o["arch"], cache=o["cache"], method=o["method"], ck=run.ck,
                resume=o["resume"], say=say, stages=run.stages))
        run.init = run._start_vector(init, warm)
        return run

    def _start_vector(self, init, warm):
        """The given start (a GaussInit on the grid), else the pilot's fixed point, else the warm start where the
        solver's own start is not already the answer, else None (the solver's own, the ε = 0 Boltzmann density:
        exact without forcing, where a neighbour's PDF only moves the start away from it)."""
        if isinstance(init, GaussInit):
            init.check_on(self.grid)
            return init.pdf(self.grid)
        if init is None and self.pilot is not None:
            return warm_start(self.pr.arrays["pdf"], self.pg_start, self.grid)   # fewer solver periods
        if init is None and warm is not None and self.params.forced:
            self.warm_used = True
            return warm_start(warm[0], warm[1], self.grid)
        return init

    def ck(self, stage):
        """The solver-state file of ``stage`` (None without out_dir); the run removes only the files it names."""
        if self.ck_dir is None:
            return None
        self.written.append(self.ck_dir / f"{stage}_{self.o['method']}.npz")
        return self.written[-1]

    @property
    def tag(self) -> str:
        return f"{len(self.refined)}" if self.refined else ""

    def solve(self):
        """The fine solve on the current grid, started from ``init`` and deflated by the solve before it."""
        o, g = self.o, self.grid
        self.say(f"solving on {g.n_theta}x{g.n_phi}, dt {self.dt:g}")
        fine = _solve(self.params, g, self.dt, o["interp"], o["flow"], self.init, o["arnoldi_tol"], o["arch"],
                      o["cache"], method=o["method"], checkpoint=self.ck("fine" + self.tag), resume=o["resume"],
                      slow_from=self.deflate)
        self.stages.append(_stage("fine", g, fine))
        return fine

    def next_grid(self):
        """The refined grid within the node budget, or None where this run may not refine (a grid given by the user,
        MAX_REFINES reached, no finer grid fits, or one the direct method cannot factor)."""
        o = self.o
        nxt = autogrid.refine_within(self.grid, int(autogrid.REFINE_HEADROOM * o["max_nodes"]),
                                       beta=self.params.beta)
        if (len(self.refined) >= MAX_REFINES or not o["auto_grid"] or nxt is None
                or (o["method"] == "direct" and not direct_fits(nxt.n_theta * nxt.n_phi, steps_per_period(self.dt)))):
            return None
        return nxt

    def proxy_refines(self, fine, nxt) -> bool:
        """PILOT_PROXY: where the pilot on this box already puts the estimate above REFINE_ABOVE x tol, the grid is
        refined without its error-estimate solve (the refined grid has its own)."""
        p, o = self.params, self.o
        if not (PILOT_PROXY and o["estimate"] and p.lam > 0 and nxt is not None and self.pilot is not None):
            return False
        proxy = _pilot_proxy(p, self.grid, self.dt, fine, self.pr, self.pg_start)
        if proxy is None:
            return False
        self.choice.why["pilot_estimate"] = dict(proxy, grid=self.grid.to_dict())
        if not (proxy["l1"] > REFINE_ABOVE * o["tol"] and 4.0 * proxy["box"] < proxy["l1"]):
            return False
        self.refined.append(dict(grid=self.grid.to_dict(), l1=proxy["l1"], l1_resolution=proxy["l1_resolution"],
                                 diffusion=proxy["diffusion"], rule=proxy["rule"]))
        self.say(f"the pilot's L1 estimate {proxy['l1']:.3g} > {REFINE_ABOVE:g} x tol {o['tol']:g}: refining to "
                 f"{nxt.n_theta}x{nxt.n_phi}")
        return True

    def estimate(self, fine):
        """The error estimate of the fine solve (``_error_estimate``), or None (no estimate asked, or λ = 0)."""
        o = self.o
        if not (o["estimate"] and self.params.lam > 0):
            return None
        est = _error_estimate(self.params, self.grid, self.dt, fine, interp=o["interp"], flow=o["flow"],
                              arnoldi_tol=o["arnoldi_tol"], arch=o["arch"], cache=o["cache"], method=o["method"],
                              checkpoint=self.ck("coarse" + self.tag), resume=o["resume"], say=self.say,
                              reuse=self.deflate if self.refined else None)
        st = est.pop("stage")
        if st is not None:          # not for a reused solve
            self.stages.append(st)
        return est

    def estimate_refines(self, est, nxt) -> bool:
        """Refine where the estimate exceeds REFINE_ABOVE x tol and a finer grid may be taken. The box term does not
        shrink with the cells: where it is a quarter of the estimate or more, finer cells cannot halve it."""
        tol, g = self.o["tol"], self.grid
        if est is None or est["l1"] <= REFINE_ABOVE * tol or 4.0 * est["box"] >= est["l1"] or nxt is None:
            return False
        far = not self.refined and autogrid.out_of_reach(g, est["l1"], REFINE_ABOVE * tol, self.o["max_nodes"],
                                                          MAX_REFINES, self.params.beta)
        if far:
            self.say(far + "; not refined")
            return False
        if self.refined and not autogrid.converging(self.refined[-1]["l1"], est["l1"], REFINE_ABOVE * tol):
            self.say(f"error estimate L1 {est['l1']:.3g} after {self.refined[-1]['l1']:.3g} on the grid before: "
                     f"one more refinement at that rate would not bring it to {REFINE_ABOVE:g} x tol {tol:g}; "
                     f"not refined further")
            return False
        self.refined.append(dict(grid=g.to_dict(), l1=est["l1"], l1_resolution=est["l1_resolution"],
                                 diffusion=est["diffusion"]))
        self.say(f"error estimate L1 {est['l1']:.3g} > {REFINE_ABOVE:g} x tol {tol:g}: refining to "
                 f"{nxt.n_theta}x{nxt.n_phi} ({nxt.n_theta / g.n_theta:.3g}x the cells per axis"
                 + (", the same box)" if (nxt.theta_min, nxt.theta_max) == (g.theta_min, g.theta_max)
                    else ", the box aligned to +-beta anew)"))
        return True

    def move_to(self, nxt, fine) -> None:
        """The next solve on ``nxt``, started from this solve's fixed point and deflated by its slow error."""
        self.init = warm_start(fine.arrays["pdf"], self.grid, nxt)
        self.deflate = (fine, self.grid)
        self.grid = nxt

    def finish(self, fine, est, *, mixing: bool) -> RunResult:
        """The gear metrics and their errors, the physics, the earned status; saved to out_dir when given."""
        p, o, grid, dt = self.params, self.o, self.grid, self.dt
        a, m = fine.arrays, fine.meta
        m["gear"] = _gear(p, grid, a, dt, o["interp"], o["flow"], o["arch"], o["cache"])
        if est is not None:     # |fine − coarse| of every gear metric: the ± of the engineering summary
            est["gear"] = gear_errors(m["gear"], est.pop("coarse_gear"), grid, p)
        m["physics"] = _physics(p, grid, a, dt, o["interp"], o["flow"], o["arch"], o["cache"], mixing)
        m["stages"] = self.stages
        m["warm_start"] = self.warm_used       # continuation: the first fine solve started from a neighbour's PDF
        if self.refined:
            autogrid.record_refinement(p, grid, self.choice, self.refined)
        v, neg, edge = _earned(p, a, m, est, self.pilot, o["tol"])
        m.update(solver_status=m["status"], solver_message=m["message"],
                 choice=dict(grid=grid.to_dict(), dt=dt, **self.choice.why), error_estimate=est, tol=o["tol"],
                 arnoldi_tol=o["arnoldi_tol"], negative_fraction=neg, edge_mass=edge, **v.to_dict())
        if p.lam > 0 and p.delta > 0:
            m["averaging"] = averaging_model(a["pdf_mean"], grid, p)    # the averaged model's answer, per result
        m["timings"]["wall_total_s"] = time.perf_counter() - self.t0
        if o["resume"]:
            m["resumed"] = True
        a.pop("slow_mode", None)                # solver aids, not results
        a.pop("pdf_fixed", None)
        out_dir = o["out_dir"]
        if out_dir is not None:
            save_result(out_dir, a, m)
            remove_states(self.ck_dir, self.written)     # the result is on disk: the solver states are not needed
        self.say.close()
        return RunResult(status=v.status, message=v.reason, arrays=a, meta=m,
                         out_dir=None if out_dir is None else str(out_dir), verdict=v)


def remove_states(ck_dir: Path, written) -> None:
    """Remove the solver states a run wrote, then their folder if nothing else is in it: a file of the user's in
    ``ck_dir`` stays, and so does the folder."""
    for f in written:
        Path(f).unlink(missing_ok=True)
    try:
        ck_dir.rmdir()
    except OSError:
        pass


def _edge_mass(pdf, cells=2):
    q = np.clip(pdf, 0, None)
    tot = q.sum()
    inner = q[cells:-cells, cells:-cells].sum()
    return float((tot - inner) / tot) if tot > 0 else 1.0
