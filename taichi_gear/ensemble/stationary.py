"""Stationary Monte Carlo: a long ensemble run that is the independent check of a stationary PI result.

The stationary periodic PDF of eq. (11) is approached on the energy relaxation time 1/δ (the slowest rate of
the lightly damped gear; 3300 periods for Table 1), so the run relaxes for ``RELAX_E_FOLDS``/δ periods from the
Fig. 6 start (or any ``init``) and then averages the histogram at phase 0 (t = whole periods; or at every step: the period mean) over a window of
``WINDOW_E_FOLDS``/δ periods (``run_mc`` with ``mean_periods`` = window, ``mean_phases`` = 1). Nothing of a PI
result goes into it.

Estimate and its error: P(Θ > β) at phase 0 from each of the B independent path batches; the estimate is their
mean, its standard error their standard deviation / √B (the time average within a path is correlated over
~1/δ, which the batch spread includes). β lies on a cell edge of the histogram grid, so the mass above β is
an exact count; the paths off the grid (``mass_outside_mean``) are an interval [p, p + outside] on top.

The relaxation left after R e-folds is ~e^(−R) of the initial energy deviation: ``RELAX_E_FOLDS`` = 4.5 leaves
about 1 %, and the estimate says so (``relax_residual``).
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from taichi_gear.grid import Grid
from taichi_gear.io import save_result
from taichi_gear.params import GearParams, ParamError

__all__ = ["RELAX_E_FOLDS", "WINDOW_E_FOLDS", "DEFAULT_DT", "stationary_mc_grid", "run_mc_stationary"]

RELAX_E_FOLDS = 4.5     # relaxation periods = this / δ before the average starts
WINDOW_E_FOLDS = 1.5    # averaging window = this / δ periods, at phase 0
DEFAULT_DT = 0.05       # 20 steps per period: the table stepper's flow is exact, only the noise is split per step
BOX_WIDEN = 0.25        # the stationary box of autogrid widened by this fraction of its length on each side
GRID_SHAPE = (128, 96)
INIT_SIGMAS = 4.0       # the grid holds the initial Gaussian to this many σ (run_mc checks that it lies on the grid)


def stationary_mc_grid(p: GearParams, shape=GRID_SHAPE, init=None) -> Grid:
    """Histogram grid on the stationary box of ``density.autogrid`` (widened by ``BOX_WIDEN``) joined with the
    ±``INIT_SIGMAS`` σ box of the initial Gaussian (``initial.parse_init`` spec or GaussInit; None: Fig. 6),
    with Θ = β on a cell edge so that the mass above β is a count."""
    from taichi_gear.density.autogrid import stationary_box
    from taichi_gear.initial import GaussInit, parse_init
    (lo, hi), (plo, phi_), _ = stationary_box(p)
    w, wp = BOX_WIDEN * (hi - lo), BOX_WIDEN * (phi_ - plo)
    g0 = init if isinstance(init, GaussInit) else parse_init(init, p)
    lo, hi = min(lo - w, g0.mt - INIT_SIGMAS * g0.st), max(hi + w, g0.mt + INIT_SIGMAS * g0.st)
    plo, phi_ = min(plo - wp, g0.mp - INIT_SIGMAS * g0.sp), max(phi_ + wp, g0.mp + INIT_SIGMAS * g0.sp)
    h = (hi - lo) / shape[0]
    below = math.ceil((p.beta - lo) / h)
    tmin = p.beta - below * h
    n = below + math.ceil((hi - p.beta) / h)
    return Grid(theta_min=tmin, theta_max=tmin + n * h, n_theta=n, phi_min=plo, phi_max=phi_, n_phi=shape[1])


def _mass_above(pdf, grid: Grid, level: float) -> float:
    """Mass of a histogram PDF in the cells above ``level`` (a cell edge)."""
    i = int(round((level - grid.theta_min) / grid.dtheta))
    return float(pdf[i:].sum() * grid.dtheta * grid.dphi)


def run_mc_stationary(params: GearParams, *, paths: int = 20000, dt: float = DEFAULT_DT, relax_periods=None,
                      window_periods=None, seed: int = 0, batches: int = 8, init=None, grid: Grid | None = None,
                      period_mean: bool = False,
                      out_dir=None, checkpoint_every=None, resume: bool = False, progress: bool = True, arch=None):
    """Stationary MC estimate of P(Θ > β) at phase 0 (and of the lower contact), with its batch standard error.

    Parameters
    ----------
    params : GearParams
        δ > 0 (the relaxation time 1/δ sets the run length).
    paths, dt, seed, batches, init, out_dir, checkpoint_every, resume, progress, arch
        As ``ensemble.montecarlo.run_mc`` (batches >= 4 for an error estimate).
    relax_periods, window_periods : int or None
        Relaxation before and averaging window after (None: RELAX_E_FOLDS/δ and WINDOW_E_FOLDS/δ, rounded up).
    grid : Grid or None
        Histogram grid (None: ``stationary_mc_grid``); β must lie on a cell edge.
    period_mean : bool
        Average over all 1/dt phases of each period (the period-mean PDF, as a stationary PI result's
        ``meta["metrics"]``) instead of phase 0 only.

    Returns
    -------
    RunResult of ``run_mc`` with ``meta["stationary_mc"]``: p_upper, p_upper_se, p_lower, p_lower_se,
    outside (mass off the grid), relax_periods, window_periods, relax_residual = e^(−δ·relax), batches.
    """
    from taichi_gear.ensemble.montecarlo import run_mc
    if not (isinstance(params, GearParams) and params.delta > 0):
        raise ParamError("`delta` must be > 0 for a stationary Monte Carlo run (its length is a few 1/δ); "
                         f"got {getattr(params, 'delta', params)!r}")
    if batches < 4:
        raise ParamError(f"`batches` = {batches!r}: allowed: >= 4 (the error estimate is the spread of the batches)")
    relax = math.ceil(RELAX_E_FOLDS / params.delta) if relax_periods is None else int(relax_periods)
    window = math.ceil(WINDOW_E_FOLDS / params.delta) if window_periods is None else int(window_periods)
    if relax < 0 or window < 1:
        raise ParamError(f"`relax_periods` = {relax}, `window_periods` = {window}: allowed: relax >= 0, window >= 1")
    g = stationary_mc_grid(params, init=init) if grid is None else grid
    edge = (params.beta - g.theta_min) / g.dtheta
    if abs(edge - round(edge)) > 1e-9:
        raise ParamError("`grid`: Θ = β must lie on a cell edge (stationary_mc_grid builds such a grid)")
    r = run_mc(params, g, dt=dt, periods=relax + window, paths=paths, seed=seed, init=init, mean_periods=window,
               mean_phases=None if period_mean else 1, batches=batches, out_dir=out_dir, checkpoint_every=checkpoint_every, resume=resume,
               progress=progress, arch=arch, snapshot_times=[0, relax + window])
    pb = r.arrays["pdf_mean_batches"]
    up = np.array([_mass_above(b, g, params.beta) for b in pb])
    low = np.array([float(b.sum() * g.dtheta * g.dphi) - _mass_above(b, g, -params.beta) for b in pb])
    B = len(pb)
    est = dict(p_upper=float(up.mean()), p_upper_se=float(up.std(ddof=1) / math.sqrt(B)),
               p_lower=float(low.mean()), p_lower_se=float(low.std(ddof=1) / math.sqrt(B)),
               outside=float(r.arrays["mass_outside_mean"]), relax_periods=relax, window_periods=window,
               relax_residual=math.exp(-params.delta * relax), batches=B, paths=int(paths), dt=float(dt),
               average="period mean" if period_mean else "phase 0")
    message = (f"stationary MC: P(Θ>β) ({est['average']}) = {est['p_upper']:.4f} ± {est['p_upper_se']:.4f} "
               f"(relaxed {relax} periods, averaged {window}; off grid {est['outside']:.2g}); " + r.message)
    meta = dict(r.meta, stationary_mc=est, message=message)
    if r.out_dir is not None:
        save_result(r.out_dir, r.arrays, meta)
    return dataclasses.replace(r, message=message, meta=meta)
