"""The Monte Carlo stand-in of a map point that path integration cannot resolve.

Where a stationary PI solve ends unreliable after its refinements (the estimate above the tolerance at the node
cap, the solver stalled, the box cut), the point is solved again by the long Monte Carlo check
(``ensemble.stationary.run_mc_stationary``: two starts on opposite sides, each relaxed for max(4.5/δ, 5 mixing
times) periods and then averaged over the period over a window, below). Its period-mean P(Θ > β) is the mean of the
two starts, its ± half their spread plus the batch standard error, and its status is the bracket's own: ok when
the starts agree, unreliable when they do not (not yet stationary). Starts that still disagree are what a too
short relaxation leaves, and the relaxation comes from the mixing time of an unreliable PI attempt, which can be
too short, so a stand-in whose starts disagree runs once more, relaxed ``RETRY_RELAX`` times as long, with the same
paths and window and new seeds; that run's verdict is the point's. The point then says method 'MC'.

The run's cost is its paths times their relaxation plus window. The relaxation is paid by every path and only
forgets the start; the statistics come from the window's path-periods (time averages along a stationary path are
samples like the ensemble's, worth less per period where the paths switch slowly between attractors). A stand-in
spends ``STANDIN_BUDGET`` path-steps: the window holds ``WINDOW_PATH_FOLDS``/δ path-periods per start, the rest of
the budget buys paths (between ``MIN_PATHS`` and ``MAX_PATHS``). At small δ the relaxation takes most of the budget,
so few paths average over a long window; at large δ many paths over WINDOW_E_FOLDS/δ, the shortest window.
"""
from __future__ import annotations

import math
import time

from taichi_gear.ensemble.stationary import STARTS, WINDOW_E_FOLDS, default_dt, default_relax, run_mc_stationary
from taichi_gear.metrics import landscape_metrics, marginals
from taichi_gear.params import GearParams

STANDIN_BUDGET = 3e9       # path-steps of one stand-in over both starts; measured in docs/numerics.md
WINDOW_PATH_FOLDS = 1600.0 # path-periods x δ of the window per start (64 paths at δ = 3e-5: 25/δ periods each)
MIN_PATHS = 64             # 8 batches of 8 paths for the standard error
MAX_PATHS = 20000          # more gain little: the spread of the starts, not the paths, dominates the ±
RETRY_RELAX = 2.0          # relaxation of the one rerun of a stand-in whose starts disagree, x the first's
STANDINS = ("mc", "none")


def plan(params: GearParams, mixing_periods: float | None, budget: float = STANDIN_BUDGET) -> tuple:
    """(paths, relaxation, window) of a stand-in, periods per start: the relaxation as ``run_mc_stationary`` sets it
    (max(RELAX_E_FOLDS/δ, MIXING_FOLDS mixing times)); the paths that ``budget`` buys beside the window's
    WINDOW_PATH_FOLDS/δ path-periods, within [MIN_PATHS, MAX_PATHS]; the window those path-periods over the paths,
    at least WINDOW_E_FOLDS/δ (the paths then cut to the budget)."""
    relax = default_relax(params, mixing_periods)[0]
    per_start = budget / (len(STARTS) * round(1.0 / default_dt(params)))     # path-periods of one start
    target = WINDOW_PATH_FOLDS / params.delta
    first = min(MAX_PATHS, max(MIN_PATHS, math.floor((per_start - target) / relax + 1e-9)))
    window = max(math.ceil(WINDOW_E_FOLDS / params.delta), math.ceil(target / first))
    paths = max(MIN_PATHS, min(first, math.floor(per_start / (relax + window))))
    return paths, relax, window


def mc_standin(params: GearParams, mixing_periods: float | None, *, budget: float = STANDIN_BUDGET,
               arch=None, seed: int = 0, split: tuple | None = None, retry: bool = True) -> dict:
    """The stand-in of one point: ``metrics`` (``landscape_metrics`` of the mean of the two starts' period-mean
    histograms, with mass_upper the bracket's estimate and mass_upper_error its ±), ``status``/``message`` (the
    bracket's) and ``meta`` (``stationary_mc`` of the run, paths, wall time of all runs, ``first_run`` when the
    starts disagreed and it ran again, relaxed RETRY_RELAX times as long). ``split``: (paths, relaxation, window)
    instead of ``plan``'s (scripts/standin_check.py compares splits); ``retry`` False: no second run."""
    paths, relax, window = split if split is not None else plan(params, mixing_periods, budget)
    t0 = time.perf_counter()
    s = _standin_run(params, mixing_periods, paths, relax, window, arch, seed)
    first = None
    if retry and not s["meta"]["stationary_mc"]["settled"]:
        first = {k: s["meta"]["stationary_mc"][k] for k in ("p_upper", "p_upper_bound", "spread", "spread_limit",
                                                             "relax_periods", "status", "reason")}
        s = _standin_run(params, mixing_periods, paths, math.ceil(RETRY_RELAX * relax), window, arch,
                         seed + len(STARTS))
        s["message"] += (f" (a second run: the first, relaxed {relax} periods, gave {first['p_upper']:.4f} with "
                         f"starts {first['spread']:.4f} apart > {first['spread_limit']:.4f})")
    s["meta"].update(paths=paths, budget=float(budget), wall_s=time.perf_counter() - t0,
                     **({} if first is None else dict(first_run=first)))
    return s


def _standin_run(params, mixing_periods, paths, relax, window, arch, seed) -> dict:
    """One stationary Monte Carlo run of a stand-in (both starts) and what ``mc_standin`` returns of it."""
    r = run_mc_stationary(params, paths=paths, relax_periods=relax, window_periods=window, period_mean=True,
                          mixing_periods=mixing_periods, progress=False, arch=arch, seed=seed)
    est = r.meta["stationary_mc"]
    th, ph = r.arrays["theta"], r.arrays["phi"]
    pdf = r.arrays["pdf_mean"]                      # the starts' histograms pooled
    metrics = landscape_metrics(pdf, th, ph, params.beta, params.kappa)
    metrics.update(mass_upper=float(est["p_upper"]), mass_upper_error=float(est["p_upper_bound"]))
    mt, mp = marginals(pdf, th, ph)
    return dict(metrics=metrics, status=str(r.status), message=str(r.message), pdf=pdf, theta=th, phi=ph,
                marg_theta=mt, marg_phi=mp,
                meta=dict(stationary_mc={k: v for k, v in est.items() if k != "run_messages"}))
