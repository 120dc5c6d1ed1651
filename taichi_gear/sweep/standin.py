"""The Monte Carlo stand-in of a map point that path integration cannot resolve.

Where a stationary PI solve ends unreliable after its refinements (the estimate above the tolerance at the node
cap, the solver stalled, the box cut), the point is solved again by the long Monte Carlo check
(``ensemble.stationary.run_mc_stationary``: two starts on opposite sides, each relaxed for max(4.5/δ, 5 mixing
times) periods and then averaged over the period for 1.5/δ periods). Its period-mean P(Θ > β) is the mean of the
two starts, its ± half their spread plus the batch standard error, and its status is the bracket's own: ok when
the starts agree, unreliable when they do not (not yet stationary). The point then says method 'MC'.

The run's cost grows as 1/δ; the number of paths is set from a budget of path-steps (``STANDIN_BUDGET``),
between ``MIN_PATHS`` and ``MAX_PATHS``, so that a map point at small δ costs about as much as one at large δ.
"""
from __future__ import annotations

import math
import time

from taichi_gear.ensemble.stationary import (DEFAULT_DT, DEFAULT_DT_KT, MIXING_FOLDS, RELAX_E_FOLDS, STARTS,
                                             WINDOW_E_FOLDS, run_mc_stationary)
from taichi_gear.metrics import landscape_metrics, marginals
from taichi_gear.params import GearParams

STANDIN_BUDGET = 3e9       # path-steps of one stand-in over both starts: about 2.5 min on 2 free cores. At δ = 1.5e-4,
                           # ε = 1e-4 it buys MIN_PATHS paths relaxed 66665 periods: P(Θ > β) 0.2274 ± 0.0056 and
                           # 0.2217 ± 0.0051 (two seeds, 155-168 s) around the PI value 0.2214-0.2225 of 780x202 to
                           # 1560x404; 4x the budget narrows the ± only to 0.004 (the starts' spread is most of it).
                           # MIN_PATHS makes a stand-in at δ = 3e-5 cost more than the budget
MIN_PATHS = 1000           # fewer paths leave too few per batch for the standard error
MAX_PATHS = 20000          # more gain little: the spread of the starts, not the paths, dominates the ±
STANDINS = ("mc", "none")


def run_lengths(params: GearParams, mixing_periods: float | None) -> tuple:
    """(relaxation, window) in periods of a stand-in, as ``run_mc_stationary`` sets them."""
    mix = float(mixing_periods) if mixing_periods is not None and math.isfinite(mixing_periods) else 0.0
    relax = math.ceil(max(RELAX_E_FOLDS / params.delta, MIXING_FOLDS * mix))
    return relax, math.ceil(WINDOW_E_FOLDS / params.delta)


def standin_paths(params: GearParams, mixing_periods: float | None, budget: float = STANDIN_BUDGET) -> int:
    """Paths per start that spend ``budget`` path-steps over both starts, within [MIN_PATHS, MAX_PATHS]."""
    relax, window = run_lengths(params, mixing_periods)
    dt = DEFAULT_DT_KT if params.time_varying else DEFAULT_DT
    steps = (relax + window) * round(1.0 / dt) * len(STARTS)
    return int(min(MAX_PATHS, max(MIN_PATHS, budget // steps)))


def mc_standin(params: GearParams, mixing_periods: float | None, *, budget: float = STANDIN_BUDGET,
               arch=None, seed: int = 0) -> dict:
    """The stand-in of one point: ``metrics`` (``landscape_metrics`` of the mean of the two starts' period-mean
    histograms, with mass_upper the bracket's estimate and mass_upper_error its ±), ``status``/``message`` (the
    bracket's) and ``meta`` (``stationary_mc`` of the run, paths, wall time)."""
    paths = standin_paths(params, mixing_periods, budget)
    t0 = time.perf_counter()
    r = run_mc_stationary(params, paths=paths, period_mean=True, mixing_periods=mixing_periods, progress=False,
                          arch=arch, seed=seed)
    est = r.meta["stationary_mc"]
    th, ph = r.arrays["theta"], r.arrays["phi"]
    pdf = r.arrays["pdf_mean"]                      # the starts' histograms pooled
    metrics = landscape_metrics(pdf, th, ph, params.beta, params.kappa)
    metrics.update(mass_upper=float(est["p_upper"]), mass_upper_error=float(est["p_upper_bound"]))
    mt, mp = marginals(pdf, th, ph)
    return dict(metrics=metrics, status=str(r.status), message=str(r.message), pdf=pdf, theta=th, phi=ph,
                marg_theta=mt, marg_phi=mp,
                meta=dict(stationary_mc={k: v for k, v in est.items() if k != "run_messages"}, paths=paths,
                          budget=float(budget), wall_s=time.perf_counter() - t0))
