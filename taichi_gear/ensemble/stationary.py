"""Stationary Monte Carlo: a long ensemble run that is the independent check of a stationary PI result.

The stationary periodic PDF of eq. (11) is approached on the energy relaxation time 1/δ (3300 periods for
Table 1) or slower, so each run relaxes for ``RELAX_E_FOLDS``/δ periods from its start and then averages the
histogram at phase 0 (t = whole periods; with ``period_mean`` at every step) over a window of
``WINDOW_E_FOLDS``/δ periods (``run_mc`` with ``mean_periods`` = window, ``mean_phases`` = 1). Nothing of a PI
result goes into it.

Estimate and its error: P(Θ > β) at phase 0 from each of the B independent path batches; the estimate is their
mean, its standard error their standard deviation / √B (the time average within a path is correlated over
~1/δ, which the batch spread includes). β lies on a cell edge of the histogram grid, so the mass above β is
an exact count; the paths off the grid (``mass_outside_mean``) are an interval [p, p + outside] on top.

Two starts bracket the answer. The energy relaxes on 1/δ, but the share between coexisting attractors (Table 1
has six stable periodic orbits) can relax much more slowly: Table 1's slowest PI mode decays by 1/e in about
7900 periods = 2.4/δ. The run is therefore made from two starts on opposite sides, the Fig. 6 start (wide, in
free play) and the contact start (the ε = 0 stationary blob at the static deflection β + 2πδ/κ): approached
from below and from above, their estimates bracket the stationary value. The estimate is the mean of the two,
its error bound half their spread plus the standard error, and the status says whether the starts agree:
ok when the spread is within max(``SPREAD_TOL``, 4 standard errors), else unreliable (not yet stationary:
run longer, ``relax_periods``).
"""
from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np

from taichi_gear.density.autogrid import stationary_box
from taichi_gear.ensemble.montecarlo import run_mc
from taichi_gear.grid import Grid
from taichi_gear.initial import GaussInit, parse_init
from taichi_gear.io import Status, save_result
from taichi_gear.params import GearParams, ParamError
from taichi_gear.trust import STATUSES

__all__ = ["RELAX_E_FOLDS", "MIXING_FOLDS", "WINDOW_E_FOLDS", "DEFAULT_DT", "SPREAD_TOL", "STARTS", "contact_start", "parse_start",
           "default_relax", "default_dt", "stationary_mc_grid", "run_mc_stationary"]

RELAX_E_FOLDS = 4.5     # relaxation periods = this / δ before the average starts
MIXING_FOLDS = 5.0      # ... or this many mixing times −1/ln|μ₂| of the period map, when given and longer
WINDOW_E_FOLDS = 1.5    # averaging window = this / δ periods, at phase 0
DEFAULT_DT = 0.05       # 20 steps per period: the table stepper's flow is exact, only the noise is split per step
DEFAULT_DT_KT = 0.01    # with k(t): a crossing step runs ~ω·Δt/0.02 RK4 substeps, so shorter steps cost less overall
BOX_WIDEN = 0.25        # the stationary box of autogrid widened by this fraction of its length on each side
GRID_SHAPE = (128, 96)
SPREAD_TOL = 0.01      # the two starts must agree within this (or 4 standard errors) for status ok
STARTS = ("fig6", "contact")
INIT_SIGMAS = 4.0       # the grid holds the initial Gaussian to this many σ (run_mc checks that it lies on the grid)


def stationary_mc_grid(p: GearParams, shape=GRID_SHAPE, init=None) -> Grid:
    """Histogram grid on the stationary box of ``density.autogrid`` (widened by ``BOX_WIDEN``) joined with the
    ±``INIT_SIGMAS`` σ box of the initial Gaussians (``initial.parse_init`` specs or GaussInits; None: Fig. 6),
    with Θ = β on a cell edge so that the mass above β is a count."""
    (lo, hi), (plo, phi_), _ = stationary_box(p)
    w, wp = BOX_WIDEN * (hi - lo), BOX_WIDEN * (phi_ - plo)
    lo, hi, plo, phi_ = lo - w, hi + w, plo - wp, phi_ + wp
    for g0 in (init if isinstance(init, (list, tuple)) else [init]):
        g0 = g0 if isinstance(g0, GaussInit) else parse_init(g0, p)
        lo, hi = min(lo, g0.mt - INIT_SIGMAS * g0.st), max(hi, g0.mt + INIT_SIGMAS * g0.st)
        plo, phi_ = min(plo, g0.mp - INIT_SIGMAS * g0.sp), max(phi_, g0.mp + INIT_SIGMAS * g0.sp)
    h = (hi - lo) / shape[0]
    below = math.ceil((p.beta - lo) / h)
    tmin = p.beta - below * h
    n = below + math.ceil((hi - p.beta) / h)
    return Grid(theta_min=tmin, theta_max=tmin + n * h, n_theta=n, phi_min=plo, phi_max=phi_, n_phi=shape[1])


def contact_start(p: GearParams):
    """The contact start: the Gaussian of the ε = 0 stationary blob at the static deflection β + 4πδ/(2κ) (σΘ, σΦ
    of the exact ε = 0 PDF)."""
    return GaussInit(mt=p.beta + p.contact_offset, mp=0.0, st=p.sigma_theta, sp=p.sigma_phi)


def parse_start(name, p):
    """A start of ``run_mc_stationary``: 'contact' (``contact_start``), an ``initial.parse_init`` spec or a GaussInit."""
    if isinstance(name, GaussInit):
        return name
    return contact_start(p) if name == "contact" else parse_init(name, p)


def _mass_above(pdf, grid: Grid, level: float) -> float:
    """Mass of a histogram PDF in the cells above ``level`` (a cell edge)."""
    i = int(round((level - grid.theta_min) / grid.dtheta))
    return float(pdf[i:].sum() * grid.dtheta * grid.dphi)


def run_mc_stationary(params: GearParams, *, paths: int = 20000, dt: float | None = None, relax_periods=None,
                      window_periods=None, seed: int = 0, batches: int = 8, starts=STARTS, grid: Grid | None = None,
                      period_mean: bool = False, out_dir=None, checkpoint_every=None, resume: bool = False,
                      progress: bool = True, arch=None, normal=None, mixing_periods: float | None = None):
    """Stationary MC estimate of P(Θ > β) at phase 0 (and of the lower contact): one run per start, batch errors.

    Parameters
    ----------
    params : GearParams
        δ > 0 (the relaxation time 1/δ sets the run length).
    paths : int
        Paths per start.
    dt : float or None
        Step (None: DEFAULT_DT, or DEFAULT_DT_KT with a time-varying stiffness).
    seed, batches, checkpoint_every, resume, progress, arch, normal
        As ``ensemble.montecarlo.run_mc`` (batches >= 4 for an error estimate; normal None: its default generator,
        'icdf' reproduces runs made before the ziggurat became the default).
    relax_periods, window_periods : int or None
        Relaxation before and averaging window after (None: RELAX_E_FOLDS/δ, or MIXING_FOLDS × ``mixing_periods``
        when longer, and WINDOW_E_FOLDS/δ, rounded up).
    mixing_periods : float or None
        The slowest transient of the period map in periods, −1/ln|μ₂| (a stationary PI result's
        ``relaxation_periods``). Coexisting attractors with slow switching make it far longer than 1/δ, and two
        starts that have not mixed may still agree; a relaxation shorter than MIXING_FOLDS of it is at best
        'warning', with that reason.
    starts : sequence
        Initial PDFs, each 'fig6', 'fig9', 'contact' (``contact_start``), a 'gauss:...' spec or a GaussInit.
        Two starts on opposite sides (the default) bracket the stationary value; one start gives no bracket
        and at best status warning.
    grid : Grid or None
        Histogram grid (None: ``stationary_mc_grid`` holding every start); β must lie on a cell edge.
    period_mean : bool
        Average over all 1/dt phases of each period (the period-mean PDF, as a stationary PI result's
        ``meta["metrics"]``) instead of phase 0 only.
    out_dir : path or None
        Each start's run is saved (and checkpointed) in out_dir/<start index>, the combined result in out_dir.

    Returns
    -------
    RunResult of both starts: ``arrays["pdf_mean"]`` the averaged histogram pooled over the starts and
    ``arrays["pdf_mean_starts"]`` (S, Nθ, NΦ) each start's; the other arrays and meta (time series, snapshots, the gear
    statistics) the last start's run; the status of the bracket and ``meta["stationary_mc"]``: p_upper
    (mean over the starts), p_upper_se (their standard errors combined), p_upper_bound (half the spread + the
    standard error), spread, spread_limit and settled (the spread within it: the starts agree), per_start
    (p_upper, p_upper_se, p_lower, p_lower_se, outside of each), p_lower,
    relax_periods, window_periods, relax_residual = e^(−δ·relax), batches, paths, dt, average, run_messages (the
    message of each start's run_mc: timings, resume notes).
    """
    relax, window, mix, inits, dt, g = _plan(params, dt, relax_periods, window_periods, mixing_periods, batches,
                                             starts, grid)
    per, runs, r, means = [], [], None, []
    for i, ini in enumerate(inits):
        r = run_mc(params, g, dt=dt, periods=relax + window, paths=paths, seed=seed + i, init=ini,
                   mean_periods=window, mean_phases=None if period_mean else 1, batches=batches,
                   out_dir=None if out_dir is None else Path(out_dir) / str(i), checkpoint_every=checkpoint_every,
                   resume=resume, progress=progress, arch=arch, snapshot_times=[0, relax + window],
                   **({} if normal is None else dict(normal=normal)))
        runs.append(r.message)
        means.append(r.arrays["pdf_mean"])
        per.append(_start_estimate(r, g, params, ini))
    est = _bracket(per, relax=relax, window=window, mix=mix, delta=params.delta, batches=batches, paths=paths, dt=dt,
                   average="period mean" if period_mean else "phase 0", runs=runs)
    limit = _spread_limit(per)
    status, why = _verdict(per, est["spread"], limit, relax, window, mix)
    est.update(status=str(status), reason=why, spread_limit=limit,
               settled=len(per) < 2 or est["spread"] <= limit)            # False: the starts still disagree
    each = ", ".join(format(q["p_upper"], ".4f") for q in per)
    message = (f"stationary MC P(Θ>β) ({est['average']}) = {est['p_upper']:.4f} ± {est['p_upper_bound']:.4f} "
               f"(starts {each}; relaxed {relax} periods, averaged "
               f"{window}; off grid {est['outside']:.2g}); {why}")
    meta = dict(r.meta, stationary_mc=est, message=message, status=str(status))
    each_start = np.stack(means)
    arrays = dict(r.arrays, pdf_mean=each_start.mean(axis=0), pdf_mean_starts=each_start)   # equal paths: pooled
    if out_dir is not None:                    # the combined result beside the starts' own runs
        save_result(out_dir, arrays, meta)
    return dataclasses.replace(r, status=status, message=message, meta=meta, arrays=arrays,
                               out_dir=None if out_dir is None else str(out_dir))


def default_relax(params: GearParams, mixing_periods: float | None) -> tuple:
    """(relaxation periods, mixing periods) of a run without ``relax_periods``: max(RELAX_E_FOLDS/δ, MIXING_FOLDS x
    the mixing time), the mixing time 0 where not given or not finite."""
    mix = float(mixing_periods) if mixing_periods is not None and math.isfinite(mixing_periods) else 0.0
    return math.ceil(max(RELAX_E_FOLDS / params.delta, MIXING_FOLDS * mix)), mix


def default_dt(params: GearParams) -> float:
    """The step of a stationary run: DEFAULT_DT, with a time-varying stiffness DEFAULT_DT_KT."""
    return DEFAULT_DT_KT if params.time_varying else DEFAULT_DT


def _plan(params, dt, relax_periods, window_periods, mixing_periods, batches, starts, grid):
    """(relax, window, mixing periods, start GaussInits, dt, grid) of ``run_mc_stationary``, checked before any run."""
    if not (isinstance(params, GearParams) and params.delta > 0):
        raise ParamError("`delta` must be > 0 for a stationary Monte Carlo run (its length is a few 1/δ); "
                         f"got {getattr(params, 'delta', params)!r}")
    if batches < 4:
        raise ParamError(f"`batches` = {batches!r}: allowed: >= 4 (the error estimate is the spread of the batches)")
    relax, mix = default_relax(params, mixing_periods)
    relax = relax if relax_periods is None else int(relax_periods)
    window = math.ceil(WINDOW_E_FOLDS / params.delta) if window_periods is None else int(window_periods)
    if relax < 0 or window < 1:
        raise ParamError(f"`relax_periods` = {relax}, `window_periods` = {window}: allowed: relax >= 0, window >= 1")
    if not starts:
        raise ParamError("`starts` is empty; allowed: one or more of 'fig6', 'fig9', 'contact', 'gauss:...'")
    inits = [parse_start(x, params) for x in starts]
    dt = default_dt(params) if dt is None else dt
    g = stationary_mc_grid(params, init=inits) if grid is None else grid
    edge = (params.beta - g.theta_min) / g.dtheta
    if abs(edge - round(edge)) > 1e-9:
        raise ParamError("`grid`: Θ = β must lie on a cell edge (stationary_mc_grid builds such a grid)")
    return relax, window, mix, inits, dt, g


def _start_estimate(r, g, params, ini) -> dict:
    """One start's P(Θ > β) and P(Θ < −β) at the averaged phase: the mean over its path batches and the standard
    error of that mean (their spread / √B), with its mass off the grid and its run's status."""
    pb = r.arrays["pdf_mean_batches"]
    up = np.array([_mass_above(b, g, params.beta) for b in pb])
    low = np.array([float(b.sum() * g.dtheta * g.dphi) - _mass_above(b, g, -params.beta) for b in pb])
    B = len(pb)
    return dict(start=ini.spec, p_upper=float(up.mean()), p_upper_se=float(up.std(ddof=1) / math.sqrt(B)),
                p_lower=float(low.mean()), p_lower_se=float(low.std(ddof=1) / math.sqrt(B)),
                outside=float(r.arrays["mass_outside_mean"]), mc_status=str(r.status))


def _bracket(per, *, relax, window, mix, delta, batches, paths, dt, average, runs) -> dict:
    """``meta["stationary_mc"]`` without its verdict: the mean of the starts, their combined standard error, their
    spread and the bound half the spread + the standard error."""
    ups = np.array([q["p_upper"] for q in per])
    se = float(math.sqrt(sum(q["p_upper_se"] ** 2 for q in per)) / len(per))
    spread = float(ups.max() - ups.min())
    return dict(p_upper=float(ups.mean()), p_upper_se=se, spread=spread, p_upper_bound=0.5 * spread + se,
                p_lower=float(np.mean([q["p_lower"] for q in per])), per_start=per,
                outside=max(q["outside"] for q in per), relax_periods=relax, window_periods=window,
                relax_residual=math.exp(-delta * relax), mixing_periods=mix or None, batches=batches,
                paths=int(paths), dt=float(dt), average=average, run_messages=runs)


def _spread_limit(per) -> float:
    """The largest spread of the starts' estimates that still counts as agreement: SPREAD_TOL or 4 standard errors
    of their difference, whichever is larger."""
    return max(SPREAD_TOL, 4.0 * math.sqrt(sum(q["p_upper_se"] ** 2 for q in per)))


def _verdict(per, spread, limit, relax, window, mix):
    """(Status, reason) of the bracket: ok when the starts agree within ``limit`` (``_spread_limit``), a
    warning with one start or a relaxation shorter than MIXING_FOLDS mixing times, and never better than the
    status of a start's own run (mass off the grid, NaN paths)."""
    if len(per) < 2:
        status, why = Status.WARNING, "one start: no bracket of the stationary value"
    elif spread > limit:
        status, why = Status.UNRELIABLE, (f"not yet stationary: the starts differ by {spread:.4f} > {limit:.4f} "
                                          f"(run longer than {relax} + {window} periods)")
    else:
        status, why = Status.OK, f"the {len(per)} starts agree within {spread:.4f} <= {limit:.4f}"
    if relax < MIXING_FOLDS * mix and status == Status.OK:
        status, why = Status.WARNING, (why + f"; the relaxation ({relax} periods) is shorter than {MIXING_FOLDS:g} x "
                                       f"the mixing time {mix:.0f} periods (-1/ln|mu2| of the period map): the "
                                       f"starts cannot show a slow switching")
    for q in per:
        if STATUSES.index(q["mc_status"]) > STATUSES.index(status):
            status, why = Status.parse(q["mc_status"]), why + f"; the run from {q['start']} is {q['mc_status']}"
    return status, why
