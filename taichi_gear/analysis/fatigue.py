"""Exceedance and fatigue of the mesh force F = 2κ(t)B(Θ) of eq. (11): from a stationary PDF (Rice's level-crossing
rates, ``analysis.rice``) and from Monte Carlo force paths (rainflow counting).

Crossing spectrum
-----------------
ν⁺(u): the mean number of up-crossings of the signed force level u per forcing period (period mean over the phases
of a periodic PDF). A drive-side level F >= 0 is up-crossed when Θ up-crosses β + F/(2κ(t)); a back-side level
u = −F < 0 when Θ up-crosses −β − F/(2κ(t)), whose period-mean rate equals that of the down-crossings that
``rice.force_crossing_rates`` gives (a periodic state crosses each level as often up as down per period). The
levels are uniform, spacing h, from the back-side box edge to the drive-side one. The period mean is the mean over
the K given phases: a strongly periodic response (a resonance, a small noise) passes a level within a short window
of the period, and K phases then alias the mean (κ = 30, δ = 3e-3, λ = 1e-4, ε = 1e-5, a = 0.2: 16 phases give
rates 0.81..1.24 where 32 and 64 give 1.000 ± 0.001, and a narrow-band damage 2.8 % low); ``alias`` compares the
mean of every other phase with that of all K.

Where the spectrum ends (``resolved``): outward from its peak, at the first level where ν⁺ falls to FLOOR_MARGIN
times its floor, the phase mean of the larger of
* the flux ∫ |Φ| max(−p, 0) dΦ that the PDF's negative values carry (B-spline undershoot and its ringing, which
  comes with both signs) in the columns at and beyond the level's Θ column, towards the edge the tail runs to, at
  least DOUBLE_FLOOR × the largest column flux ("numerical floor"); and
* the rate at the outermost node column on that side: the box cuts the tail there, and a level whose rate is not
  well above what the box cuts is not resolved; a level beyond the box at some phase counts 0 there ("box edge").
Within the resolved levels a ringing of the size of the negative values changes ν⁺ by at most 1/FLOOR_MARGIN.

Exceedance per mesh cycle
-------------------------
P(F_max > F) over a mesh cycle of T periods (T = 1: the forcing period is the mesh period, ``params``):
Poisson approximation of the up-crossings (Rice 1944; Cramér & Leadbetter 1967),

    P(F_max > F) = 1 − (1 − q₀(F)) exp(−ν⁺(F) T),      q₀(F) = P(F(0) > F) at the cycle's start (phase 0).

Up-crossings are taken as independent. A narrow-band force crosses a high level in clumps (one per oscillation
while its envelope stays above the level), so where P << 1 the approximation overestimates the probability: it is
conservative there (ε = 0, δ = 3e-2, 2.4 oscillations per cycle: 1.4-2.3 times the Monte Carlo per-cycle maxima at
P = 0.5 .. 1e-3). In the bulk, where ν⁺T >~ 1, the crossings are regular rather than Poisson and it underestimates
(0.95 against 1 at the mean force). Boole's bound q₀ + ν⁺T is a strict upper bound.

Fatigue damage rate per period
------------------------------
Basquin's S–N curve N(S) = K S^(−m), K = n_ref s_ref^m (S the force range, n_ref cycles at the range s_ref), and
Palmgren–Miner's rule D = Σ_i 1/N(S_i) = Σ_i S_i^m / K.

* Narrow band, from the crossing spectrum (Rychlik 1993): with f(S) = S^m,

      D_NB = (1/K) [f'(0) M(0) + ∫₀^∞ f''(s) M(s) ds],     M(s) = ∫ min(ν⁺(u), ν⁺(u + s)) du,

  the damage of cycles that pair each peak with the valley of the same rank. For a Gaussian narrow-band force it
  is Bendat's (1964) D = ν₀⁺ E[S^m]/K with the Rayleigh ranges of the peak distribution −(dν⁺/dx)/ν₀⁺
  (the crossing-rate differentiation route), D = ν₀⁺ (2√2 σ)^m Γ(1 + m/2)/K (``gaussian_damage``); for any
  process it bounds the expected rainflow damage from above (Rychlik 1993), so rainflow/narrow-band <= 1.
  Computed on the uniform levels by the trapezoidal rule in u and s (error O(h²)); ``equivalent_range`` is
  (K D/ν₀⁺)^(1/m), ν₀⁺ = max ν⁺.
* Rainflow, from Monte Carlo force paths (``ensemble.force_paths``): ASTM E1049-85 §5.4.4 cycle counting by the
  ``rainflow`` package (half cycles count ½), D per period = Σ count·S^m / K / periods per path, the ensemble mean
  with its standard error over the paths.

References
----------
Rice, S. O. (1944). Mathematical analysis of random noise. Bell System Technical Journal 23, 282-332.
Bendat, J. S. (1964). Probability functions for random responses. NASA CR-33.
Cramér, H., Leadbetter, M. R. (1967). Stationary and Related Stochastic Processes. Wiley.
Rychlik, I. (1993). On the "narrow-band" approximation for expected fatigue damage. Probabilistic Engineering
Mechanics 8(1), 1-4.
ASTM E1049-85 (2011). Standard practices for cycle counting in fatigue analysis.
Naess, A., Kolnes, F. E., Mo, E. (2007). Stochastic spur gear dynamics by numerical path integration.
Journal of Sound and Vibration 302(4-5), 936-950. Equation numbers are the paper's.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from taichi_gear.analysis.rice import DOWN, period_crossing_rates
from taichi_gear.metrics import contact_loss_per_cycle, cycle_start_index, normalise
from taichi_gear.params import GearParams, ParamError

__all__ = ["SNCurve", "CrossingSpectrum", "Exceedance", "DamageRate", "crossing_spectrum", "exceedance",
           "contact_loss", "contact_loss_first_passage", "crossing_damage", "gaussian_damage", "narrow_band_damage",
           "rainflow_damage", "path_crossing_rates", "cycle_exceedance", "compare_damage", "EXCEEDANCE_MIN", "LEVELS",
           "FLOOR_MARGIN", "DOUBLE_FLOOR", "TAIL_LOSS_WARN", "ALIAS_WARN", "FIRST_PASSAGE_STEPS", "APPROXIMATION"]

EXCEEDANCE_MIN = 1e-6     # exceedance curves go down to this probability per mesh cycle where the PDF resolves it
LEVELS = 600              # force levels from 0 to the drive-side box edge (the back side with the same spacing)
FLOOR_MARGIN = 10.0       # a rate counts as resolved while it is above this many times its numerical floor
DOUBLE_FLOOR = 1e-13      # the floor of a PDF without negative values: round-off, relative to its peak
FIRST_PASSAGE_STEPS = 64  # PI steps per period of the absorbed first-passage solve (contact looked at after each)
ALIAS_WARN = 0.01         # the period mean of K phases and of every other phase differ by more (of the peak): warning
TAIL_LOSS_WARN = 0.01     # damage: a Gaussian-tail estimate of the part beyond the resolved levels above this: warning
APPROXIMATION = ("Poisson: P(F_max > F) = 1 - (1 - q0(F)) exp(-nu+(F) T), up-crossings independent (conservative "
                 "where P << 1 for a narrow-band force, whose high-level crossings come in clumps; low where "
                 "nu+(F) T >~ 1 and the crossings are regular)")


@dataclass(frozen=True)
class SNCurve:
    """Basquin's S–N curve N(S) = K S^(−m) of the force range S (dimensionless force of eq. (11), or N with SI
    forces): ``m`` >= 1 the slope, ``n_ref`` cycles to failure at the range ``s_ref``; K = n_ref s_ref^m."""

    m: float
    s_ref: float
    n_ref: float = 1.0

    def __post_init__(self):
        for name, lo in (("m", 1.0), ("s_ref", 0.0), ("n_ref", 0.0)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or not (
                    v >= lo if name == "m" else v > lo):
                raise ParamError(f"S-N curve `{name}` = {v!r}; allowed: a finite number "
                                 + (">= 1 (Rychlik's bound needs a convex S^m)" if name == "m" else "> 0"))
            object.__setattr__(self, name, float(v))

    @property
    def K(self) -> float:
        return self.n_ref * self.s_ref ** self.m


@dataclass(frozen=True)
class CrossingSpectrum:
    """Up-crossings per period of the signed mesh force (module docstring).

    levels (L,) uniform signed force levels u (back side u < 0); rates (L,) ν⁺(u) per period; floor (L,) the
    numerical floor of each rate; resolved (L,) bool, a contiguous run around the peak; limits: why the resolved run
    ends below and above ('box edge' or 'numerical floor'); phases: how many phases the period mean took; alias:
    max |ν⁺_K − ν⁺_(K/2)| / max ν⁺_K, the period mean of every other phase against all K (None for K odd), large
    where the phases are too few for a fast periodic response (module docstring).
    """

    levels: np.ndarray
    rates: np.ndarray
    floor: np.ndarray
    resolved: np.ndarray
    limits: dict
    phases: int
    alias: float | None = None

    def alias_note(self) -> str:
        """'' or the warning that the phases alias the period mean."""
        if self.alias is None or self.alias <= ALIAS_WARN:
            return ""
        return (f"; the {self.phases} phases alias the period mean of the rates (every other phase gives rates "
                f"{self.alias:.2g} of the peak apart): more phases")

    @property
    def h(self) -> float:
        return float(self.levels[1] - self.levels[0])

    @property
    def peak(self) -> float:
        """ν₀⁺ = max ν⁺ over the resolved levels (the rate of the narrow-band cycles)."""
        return float(np.max(self.rates[self.resolved]))

    @property
    def resolved_range(self) -> tuple:
        u = self.levels[self.resolved]
        return float(u[0]), float(u[-1])


@dataclass(frozen=True)
class Exceedance:
    """The exceedance curves of the drive-side mesh force F >= 0 (module docstring).

    levels (L,) F from 0 up to where the curve ends; rates (L,) ν⁺(F) per period; p_start (L,) q₀(F) at the
    cycle's start; p_cycle (L,) P(F_max > F) per mesh cycle of ``cycle`` periods; resolved_to: the largest level
    the PDF resolves and ``limit`` why ('box edge', 'numerical floor'); the curve ends there or where p_cycle
    first falls below ``p_min`` ('p_min reached'), whichever comes first (``end``); status 'ok' when it reaches
    p_min, else 'warning'.
    """

    levels: np.ndarray
    rates: np.ndarray
    p_start: np.ndarray
    p_cycle: np.ndarray
    resolved_to: float
    limit: str
    end: str
    p_min: float
    cycle: float
    status: str
    message: str
    approximation: str = APPROXIMATION

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        return {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in d.items()}


@dataclass(frozen=True)
class DamageRate:
    """A fatigue damage rate per period: ``damage`` (Miner's sum per period) with ``std_error`` (Monte Carlo) or
    None, ``method`` ('narrow band (Rychlik)' or 'rainflow'), ``cycles_per_period`` (ν₀⁺ for the narrow band, the
    counted cycles for rainflow), ``equivalent_range`` (K D / cycles)^(1/m), ``tail_loss`` (narrow band: a
    Gaussian-tail estimate of the damage fraction beyond the resolved levels), status and message."""

    damage: float
    std_error: float | None
    method: str
    cycles_per_period: float
    equivalent_range: float
    sn: SNCurve
    tail_loss: float | None = None
    status: str = "ok"
    message: str = ""

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["sn"] = dataclasses.asdict(self.sn)
        return d


# ---- the crossing spectrum of a PDF ---------------------------------------------------------------------------
def _phases(phases, times):
    ph = np.asarray(phases, dtype=float)
    ph = ph[None] if ph.ndim == 2 else ph
    t = np.atleast_1d(np.asarray(times, dtype=float))
    if ph.ndim != 3 or ph.shape[0] != t.size:
        raise ParamError(f"`phases` of shape {np.shape(phases)} with {t.size} `times`; allowed: (K, Nθ, NΦ) with K "
                         f"times, or one (Nθ, NΦ) PDF with one time")
    return ph, t


def _column_floors(p, phi, half):
    """Per Θ column of one phase, for the flux of the Φ half ``half`` (+1: Φ > 0, −1: Φ < 0): the largest flux the
    PDF's negative values carry in a column at or beyond it, towards the upper edge (``up``) and towards the lower
    edge (``down``), at least DOUBLE_FLOOR × the largest column flux; and the rate at the outermost node columns,
    what the box edge cuts (``edge_up``, ``edge_down``)."""
    hphi = float(phi[1] - phi[0])
    speed = np.where(half * phi > 0, half * phi, 0.0)
    neg = np.maximum(-p, 0.0) @ speed * hphi
    flux = np.maximum(p, 0.0) @ speed * hphi
    base = DOUBLE_FLOOR * flux.max()
    return dict(up=np.maximum(np.maximum.accumulate(neg[::-1])[::-1], base),
                down=np.maximum(np.maximum.accumulate(neg), base), edge_up=float(flux[-1]), edge_down=float(flux[0]))


def _floors(pdfs, theta, xs, halves, outward_up, phi):
    """(negative part, edge part) (L,) of the floor of the period-mean rate at the Θ levels ``xs`` (K, L) of the
    phases: the phase mean of the tail floor of the level's column, looking outwards (``outward_up`` (L,) bool:
    towards the upper edge, else the lower one) in the Φ half ``halves`` (L,) of its flux, and of the edge rate."""
    h = float(theta[1] - theta[0])
    n = theta.size
    neg, edge = np.zeros(xs.shape[1]), np.zeros(xs.shape[1])
    for q, x in zip(pdfs, xs):
        p = normalise(q, theta, phi)
        i = np.floor((x - theta[0]) / h).astype(int)
        for half in (1.0, -1.0):
            c = _column_floors(p, phi, half)
            sel = halves == half
            up, dn = sel & outward_up, sel & ~outward_up
            neg[up] += c["up"][np.clip(i[up], 0, n - 1)]
            neg[dn] += c["down"][np.clip(i[dn] + 1, 0, n - 1)]
            edge[up] += c["edge_up"]
            edge[dn] += c["edge_down"]
    return neg / len(pdfs), edge / len(pdfs)


def _run_around(ok, start):
    """(lo, hi): the contiguous run of True in ``ok`` around index ``start`` (ok[start] must be True)."""
    lo = start
    while lo > 0 and ok[lo - 1]:
        lo -= 1
    hi = start
    while hi < ok.size - 1 and ok[hi + 1]:
        hi += 1
    return lo, hi


def crossing_spectrum(phases, times, theta, phi, params: GearParams, *, n_levels: int = LEVELS) -> CrossingSpectrum:
    """Up-crossings per period of signed mesh-force levels of a (periodic) stationary PDF, with their resolution.

    Parameters
    ----------
    phases : (K, Nθ, NΦ) the PDF at the times ``times`` (K,) of one period (a stationary result's ``phases`` at
        (j + 1)/K), or one (Nθ, NΦ) PDF (ε = 0) with one time
    theta, phi : uniform cell-centred grid nodes
    params : GearParams (β, κ, the stiffness modulation a, ψ)
    n_levels : levels from F = 0 to 2 max κ(t_k) (θ_N − β), θ_N the last node (beyond it the level is outside the
        box at every phase); the back side with the same spacing to its box edge

    Returns
    -------
    CrossingSpectrum
    """
    pdfs, times = _phases(phases, times)
    theta, phi = np.asarray(theta, float), np.asarray(phi, float)
    if not (isinstance(n_levels, int) and n_levels >= 8):
        raise ParamError(f"`n_levels` = {n_levels!r}; allowed: an integer >= 8")
    kt = params.kappa * (1.0 + params.kappa_amp * np.cos(2 * math.pi * times + params.kappa_phase))   # κ(t_k)
    kmax = float(kt.max())
    f_drive = 2.0 * kmax * (theta[-1] - params.beta)      # beyond: the level is outside the box at every phase
    if not f_drive > 0:
        raise ParamError(f"the grid ends at Θ = {theta[-1]:.4g} <= β = {params.beta:g}: no drive-side force levels")
    h = f_drive / (n_levels - 1)
    f_back = 2.0 * kmax * (-params.beta - theta[0])
    nb = int(min(n_levels - 1, math.floor(f_back / h * (1 + 1e-12)))) if f_back > 0 else 0
    fd = np.arange(n_levels) * h
    fb = np.arange(1, nb + 1) * h
    rd_k = period_crossing_rates(pdfs, times, theta, phi, forces=fd, params=params)["drive"]
    rb_k = (period_crossing_rates(pdfs, times, theta, phi, forces=fb, params=params)["back"] if nb
            else np.zeros((len(times), 0)))
    rd, rb = rd_k.mean(axis=0), rb_k.mean(axis=0)
    alias = None
    if len(times) % 2 == 0:          # every other phase: the same period mean where the phases resolve the response
        both = np.concatenate([rb_k[:, ::-1], rd_k], axis=1)
        mean = both.mean(axis=0)
        alias = float(np.max(np.abs(both[1::2].mean(axis=0) - mean)) / max(mean.max(), 1e-300))
    levels = np.concatenate([-fb[::-1], fd])
    rates = np.concatenate([rb[::-1], rd])
    # the Θ level of each signed force level at each phase: x = sign(u)β + u/(2κ(t)), increasing in u
    xs = np.where(levels >= 0, params.beta, -params.beta)[None, :] + levels[None, :] / (2 * kt[:, None])
    outward_up = np.arange(levels.size) > int(np.argmax(rates))     # beyond the peak: the tail towards the top
    neg, edge = _floors(pdfs, theta, xs, np.where(levels >= 0, 1.0, -1.0), outward_up, phi)
    floor = np.maximum(neg, edge)
    ok = rates > FLOOR_MARGIN * floor
    resolved = np.zeros(levels.size, bool)
    limits = dict(low="numerical floor", high="numerical floor")

    def why(j):
        return "box edge" if j < 0 or j >= levels.size or edge[j] >= neg[j] else "numerical floor"
    if ok.any():
        peak = int(np.argmax(np.where(ok, rates, -np.inf)))
        lo, hi = _run_around(ok, peak)
        resolved[lo:hi + 1] = True
        limits = dict(low=why(lo - 1), high=why(hi + 1))
    return CrossingSpectrum(levels=levels, rates=rates, floor=floor, resolved=resolved, limits=limits,
                            phases=len(times), alias=alias)


# ---- exceedance ---------------------------------------------------------------------------------------------
def _mass_above(pdf, theta, phi, x):
    """P(Θ > x) for each level x of the normalised PDF, from cell fractions (``metrics.region_masses``' rule)."""
    h = float(theta[1] - theta[0])
    mt = normalise(pdf, theta, phi).sum(axis=1) * float(phi[1] - phi[0]) * h
    frac = np.clip((theta[None, :] + 0.5 * h - np.asarray(x)[:, None]) / h, 0.0, 1.0)
    return frac @ mt


def exceedance(phases, times, theta, phi, params: GearParams, *, cycle: float = 1.0, p_min: float = EXCEEDANCE_MIN,
               n_levels: int = LEVELS, spectrum: CrossingSpectrum | None = None) -> Exceedance:
    """Exceedance curves of the drive-side mesh force: ν⁺(F) per period and P(F_max > F) per mesh cycle.

    Parameters
    ----------
    phases, times, theta, phi, params, n_levels : as ``crossing_spectrum`` (or its result as ``spectrum``)
    cycle : periods per mesh cycle T (1: the forcing period is the mesh period)
    p_min : the curve stops at the first level where P(F_max > F) < p_min (default EXCEEDANCE_MIN)

    Returns
    -------
    Exceedance (the Poisson approximation of the module docstring).
    """
    if not (isinstance(cycle, (int, float)) and math.isfinite(cycle) and cycle > 0):
        raise ParamError(f"`cycle` = {cycle!r}; allowed: periods per mesh cycle > 0")
    if not (isinstance(p_min, (int, float)) and 0 < p_min < 1):
        raise ParamError(f"`p_min` = {p_min!r}; allowed: 0 < p_min < 1")
    pdfs, times = _phases(phases, times)
    sp = spectrum if spectrum is not None else crossing_spectrum(pdfs, times, theta, phi, params, n_levels=n_levels)
    drive = sp.levels >= 0
    F, nu, res = sp.levels[drive], sp.rates[drive], sp.resolved[drive]
    limit = sp.limits["high"]
    j0 = cycle_start_index(times)
    kt0 = params.kappa * (1.0 + params.kappa_amp * math.cos(2 * math.pi * times[j0] + params.kappa_phase))
    q0 = _mass_above(pdfs[j0], np.asarray(theta, float), np.asarray(phi, float), params.beta + F / (2 * kt0))
    if not res.any():
        nan = np.array([np.nan])
        return Exceedance(levels=F[:1], rates=nu[:1], p_start=q0[:1], p_cycle=nan, resolved_to=float("nan"),
                          limit=limit, end="nothing resolved", p_min=float(p_min), cycle=float(cycle),
                          status="unreliable", message="no drive-side force level has its rate above "
                          f"{FLOOR_MARGIN:g} x its numerical floor (negative values of the PDF or the box edge)")
    last = int(np.nonzero(res)[0][-1])
    nu_c = np.where(np.arange(F.size) <= last, np.maximum(nu, 0.0), np.nan)     # NaN beyond the resolution
    p = 1.0 - (1.0 - np.clip(q0, 0.0, 1.0)) * np.exp(-nu_c * cycle)
    below = np.nonzero((p < p_min) & (np.arange(F.size) <= last))[0]
    end = int(below[0]) if below.size else last
    reached = below.size > 0
    F_end = float(F[end])
    note = sp.alias_note()
    status = "ok" if reached and not note else "warning"
    msg = (f"resolved to F = {float(F[last]):.4g} ({limit}); the curve reaches P = {p[end]:.2g} < {p_min:g} at "
           f"F = {F_end:.4g}" if reached else
           f"the curve ends at F = {F_end:.4g}, P = {p[end]:.2g} > {p_min:g}: the {limit} ends the resolution") + note
    return Exceedance(levels=F[:end + 1], rates=nu[:end + 1], p_start=q0[:end + 1], p_cycle=p[:end + 1],
                      resolved_to=float(F[last]), limit=limit, end="p_min reached" if reached else limit,
                      p_min=float(p_min), cycle=float(cycle), status=status, message=msg)


def contact_loss(phases, times, theta, phi, params: GearParams, *, cycle: float = 1.0) -> dict:
    """P(contact loss) per mesh cycle: P(Θ <= β somewhere in a cycle of T periods), Poisson as ``exceedance``:
    1 − (1 − P(Θ(0) <= β)) exp(−ν_sep T), ν_sep the separations (down-crossings of Θ = β) per period.

    Returns dict(separations_per_period, p_free_start, p_cycle, approximation)."""
    pdfs, times = _phases(phases, times)
    theta, phi = np.asarray(theta, float), np.asarray(phi, float)
    sep = float(period_crossing_rates(pdfs, times, theta, phi, levels=[params.beta], direction=DOWN)["mean"][0])
    j0 = cycle_start_index(times)
    q = 1.0 - float(_mass_above(pdfs[j0], theta, phi, [params.beta])[0])
    return dict(separations_per_period=sep, p_free_start=q, p_cycle=contact_loss_per_cycle(sep, q, cycle),
                approximation=APPROXIMATION.replace("F_max > F", "Θ_min <= β").replace("nu+(F)", "separations")
                .replace("q0(F)", "P(Θ(0) <= β)"))


def contact_loss_first_passage(params: GearParams, grid, pdf0, *, steps: int = FIRST_PASSAGE_STEPS,
                               cycle: int = 1, interp: str = "bspline", flow: str = "exact") -> dict:
    """P(contact loss) per mesh cycle as a first passage: 1 − the mass of the phase-0 PDF that stays in drive
    contact Θ > β through the cycle, by PI (eqs. (12)-(18)) with the free play and back side absorbing.

    The phase-0 PDF ``pdf0`` (Nθ, NΦ) on ``grid`` is cut to Θ > β (the cut mass is P(Θ(0) <= β)), stepped ``steps``
    times per period for ``cycle`` periods by ``density.pathint.PIOperator`` (Δt = 1/steps), and after each step
    the nodes with Θ <= β are zeroed. Contact is looked at after each step only: an excursion into free play that
    begins and ends within one step is missed, so the result is a lower bound that rises towards the continuous
    first passage as ``steps`` grows; mass carried off the box counts as lost. Unlike ``contact_loss`` it needs no
    assumption on how separations cluster (at the resonance they come once per cycle, regularly, and the Poisson
    form underestimates).

    Returns dict(p_cycle (1 − survival clipped to [0, 1]), p_free_start, survival (the surviving mass, which
    interpolation can leave a round-off above the start), steps, cycle, rule).
    """
    from taichi_gear.density.pathint import PIOperator
    steps = int(steps)
    op = PIOperator(params, grid, 1.0 / steps, interp, flow)
    contact = (grid.theta > params.beta)[:, None]
    q = np.where(contact, normalise(np.asarray(pdf0, dtype=float), grid.theta, grid.phi), 0.0)
    start = float(q.sum() * grid.cell_area)
    for k in range(steps * int(cycle)):
        q = np.where(contact, op.step(q, k % steps), 0.0)
    survival = float(q.sum() * grid.cell_area)
    return dict(p_cycle=min(max(1.0 - survival, 0.0), 1.0), p_free_start=1.0 - start, survival=survival, steps=steps,
                cycle=int(cycle),
                rule=f"first passage by PI, Θ <= β absorbing, looked at after each of {steps} steps per period "
                     f"(a lower bound: excursions within a step are missed)")


# ---- damage -------------------------------------------------------------------------------------------------
def _check_sn(sn):
    if not isinstance(sn, SNCurve):
        raise ParamError(f"`sn` must be an SNCurve, got {type(sn).__name__}")


def crossing_damage(levels, rates, sn: SNCurve) -> float:
    """Rychlik's narrow-band damage per period (module docstring) of the crossing spectrum ν⁺ (``rates`` (L,), per
    period) on uniform ``levels`` (L,), ν⁺ = 0 beyond them: (1/K)[f'(0) M(0) + ∫ f''(s) M(s) ds], trapezoidal."""
    _check_sn(sn)
    u = np.asarray(levels, dtype=float)
    nu = np.maximum(np.asarray(rates, dtype=float), 0.0)
    if u.ndim != 1 or u.size < 2 or nu.shape != u.shape or not np.all(np.isfinite(nu)):
        raise ParamError("`levels` and `rates`: equal (L,) arrays of finite numbers, L >= 2")
    h = float(u[1] - u[0])
    if not (h > 0 and np.allclose(np.diff(u), h, rtol=1e-9, atol=0)):
        raise ParamError("`levels` must be uniformly spaced and increasing")
    L, m = u.size, sn.m
    M = np.empty(L)
    for k in range(L):
        a = np.minimum(nu[:L - k], nu[k:])
        M[k] = (a.sum() - 0.5 * (a[0] + a[-1])) * h if a.size > 1 else 0.0
    s = np.arange(L) * h
    w = np.full(L, h)
    w[0] = w[-1] = 0.5 * h
    d = float(np.sum(w * m * (m - 1) * s ** (m - 2) * M)) if m > 1 else 0.0
    if m == 1:
        d += float(M[0])                  # f'(0) = 1 for f(S) = S
    return d / sn.K


def gaussian_damage(sigma: float, nu0: float, sn: SNCurve) -> float:
    """Bendat's narrow-band damage per period of a Gaussian force of standard deviation σ with ν₀⁺ mean up-crossings
    per period: ν₀⁺ (2√2 σ)^m Γ(1 + m/2) / K (Rayleigh amplitudes, range twice the amplitude)."""
    _check_sn(sn)
    return nu0 * (2.0 * math.sqrt(2.0) * sigma) ** sn.m * math.gamma(1.0 + sn.m / 2.0) / sn.K


def narrow_band_damage(spectrum: CrossingSpectrum, sn: SNCurve) -> DamageRate:
    """D_NB of the resolved part of a ``crossing_spectrum`` (ν⁺ = 0 beyond it), with a Gaussian-tail estimate of
    the fraction it misses: Γ(1 + m/2, ln(ν₀⁺/ν_end))/Γ(1 + m/2), ν_end the larger rate at the two resolved ends
    (the fraction of E[S^m] beyond the amplitude where a Gaussian's rate is ν_end)."""
    from scipy.special import gammaincc  # lazy: scipy.special (~0.07 s)
    _check_sn(sn)
    r = spectrum.resolved
    if not r.any():
        return DamageRate(damage=float("nan"), std_error=None, method="narrow band (Rychlik)",
                          cycles_per_period=float("nan"), equivalent_range=float("nan"), sn=sn, tail_loss=None,
                          status="unreliable", message="no force level is resolved above its numerical floor")
    nu = np.where(r, spectrum.rates, 0.0)
    d = crossing_damage(spectrum.levels, nu, sn)
    nu0 = spectrum.peak
    idx = np.nonzero(r)[0]
    ends = [spectrum.rates[idx[0]], spectrum.rates[idx[-1]]]
    nu_end = max(ends)
    loss = float(gammaincc(1.0 + sn.m / 2.0, math.log(nu0 / nu_end))) if 0 < nu_end < nu0 else 1.0
    lo, hi = spectrum.resolved_range
    msg = (f"levels {lo:.4g}..{hi:.4g} resolved ({spectrum.limits['low']} / {spectrum.limits['high']}), end rates "
           f"{ends[0] / nu0:.2g}, {ends[1] / nu0:.2g} of the peak; Gaussian-tail estimate of the damage beyond: "
           f"{loss:.2g}")
    note = spectrum.alias_note()
    return DamageRate(damage=d, std_error=None, method="narrow band (Rychlik)", cycles_per_period=nu0,
                      equivalent_range=(sn.K * d / nu0) ** (1.0 / sn.m) if d > 0 else 0.0, sn=sn, tail_loss=loss,
                      status="ok" if loss <= TAIL_LOSS_WARN and not note else "warning", message=msg + note)


def rainflow_damage(reversals, sn: SNCurve, periods: int) -> DamageRate:
    """Rainflow damage per period of force paths: ``reversals`` a list of N (R_i,) force series (their reversal
    samples, ``ensemble.force_paths``), each over ``periods`` periods. ASTM E1049-85 cycles of the ``rainflow``
    package, half cycles ½; the mean over the paths with its standard error."""
    import rainflow  # lazy: an optional dependency
    _check_sn(sn)
    if not len(reversals):
        raise ParamError("`reversals`: one or more force series")
    per, cycles = np.empty(len(reversals)), 0.0
    for i, x in enumerate(reversals):
        tot = 0.0
        for rng, _mean, count, _i0, _i1 in rainflow.extract_cycles(np.asarray(x, dtype=float)):
            tot += count * rng ** sn.m
            cycles += count
        per[i] = tot / sn.K / periods
    n = per.size
    d = float(per.mean())
    se = float(per.std(ddof=1) / math.sqrt(n)) if n > 1 else None
    cpp = cycles / (n * periods)
    return DamageRate(damage=d, std_error=se, method="rainflow", cycles_per_period=cpp,
                      equivalent_range=(sn.K * d / cpp) ** (1.0 / sn.m) if d > 0 and cpp > 0 else 0.0, sn=sn,
                      message=f"{n} paths x {periods} periods, {cpp:.3g} cycles per period")


def path_crossing_rates(reversals, levels, periods: int):
    """Up-crossings per period of the levels (L,) by force series (their reversals: an up-going piece a -> b crosses
    the levels a < u <= b). Returns (rates (L,), standard errors over the paths (L,))."""
    u = np.asarray(levels, dtype=float)
    per = np.zeros((len(reversals), u.size))
    for i, x in enumerate(reversals):
        x = np.asarray(x, dtype=float)
        a, b = x[:-1], x[1:]
        upw = b > a
        i0 = np.searchsorted(u, a[upw], side="right")
        i1 = np.searchsorted(u, b[upw], side="right")
        diff = np.zeros(u.size + 1)
        np.add.at(diff, i0, 1.0)
        np.add.at(diff, i1, -1.0)
        per[i] = np.cumsum(diff)[:-1] / periods
    n = per.shape[0]
    return per.mean(axis=0), (per.std(axis=0, ddof=1) / math.sqrt(n) if n > 1 else np.full(u.size, np.nan))


def cycle_exceedance(period_max, levels):
    """P(F_max > F) per period from Monte Carlo per-period maxima (N, P) at the levels (L,): the fraction of
    (path, period) pairs above each level, with its standard error over the paths. Returns (p (L,), se (L,))."""
    pm = np.asarray(period_max, dtype=float)
    u = np.asarray(levels, dtype=float)
    frac = (pm[:, :, None] > u[None, None, :]).mean(axis=1)      # (N, L): per path
    n = frac.shape[0]
    return frac.mean(axis=0), (frac.std(axis=0, ddof=1) / math.sqrt(n) if n > 1 else np.full(u.size, np.nan))


def compare_damage(narrow: DamageRate, rain: DamageRate) -> dict:
    """The two damage rates side by side: ratio rainflow / narrow band (<= 1 up to the Monte Carlo error: Rychlik's
    bound) with the ratio's standard error from the rainflow's."""
    ratio = rain.damage / narrow.damage if narrow.damage > 0 else float("nan")
    se = None if rain.std_error is None or not narrow.damage > 0 else rain.std_error / narrow.damage
    return dict(narrow_band=narrow.damage, rainflow=rain.damage, rainflow_se=rain.std_error, ratio=ratio,
                ratio_se=se, narrow_band_cycles=narrow.cycles_per_period, rainflow_cycles=rain.cycles_per_period,
                m=narrow.sn.m, rule="rainflow <= narrow band for any process (Rychlik 1993); near 1 for a "
                                    "narrow-band one")
