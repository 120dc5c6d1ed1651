"""Time stepping that chooses its own box, grid and step and says how far it can be trusted (``run_pi_checked``).

The box and cells come from ``autogrid.transient_choice``; the error estimate of the final PDF is a coarse rerun at
``autogrid.COARSE_FACTOR`` times the cells on the same box (counted ``PRE_ASYMPTOTIC_FACTOR`` times on grids with
fewer than ``MIN_SPREAD_CELLS`` cells per noise spread); an automatic grid is refined while the estimate asks,
within a memory and a work budget (``autogrid.transient_refinement``); the status is ``trust.assess``'s. The
stationary counterpart is ``density.checked.run_stationary_checked``.
"""
from __future__ import annotations

import math
from dataclasses import replace

from taichi_gear import trust
from taichi_gear.density import autogrid
from taichi_gear.density.checked import REFINE_ABOVE, pdf_l1, remove_states
from taichi_gear.density.options import pi_options
from taichi_gear.density.pathint import run_pi, steps_per_period
from taichi_gear.density.stationary import negative_fraction
from taichi_gear.grid import Grid
from taichi_gear.initial import GaussInit, default_init
from taichi_gear.io import RunResult, save_result
from taichi_gear.metrics import gear_errors, landscape_metrics, metric_errors
from taichi_gear.progress import stage_reporter
from taichi_gear.stencils import prolong

__all__ = ["run_pi_checked", "noise_spread_cells", "transient_negative", "ESTIMATE_BUDGET_NODE_STEPS",
           "MIN_SPREAD_CELLS", "PRE_ASYMPTOTIC_FACTOR"]

ESTIMATE_BUDGET_NODE_STEPS = 1e9   # time stepping: coarse rerun made ('auto') when nodes x steps is below this
MIN_SPREAD_CELLS = 1.5   # time stepping: below this many cells per noise spread (``noise_spread_cells``) the
PRE_ASYMPTOTIC_FACTOR = 6.0   # ... and counts this many times (the largest measured ratio, 5.8, rounded up)


def noise_spread_cells(params, grid: Grid, periods: float) -> float:
    """Cells per noise spread of a time-stepped PDF after ``periods``: the noise has smoothed its filaments over
    s = λ√min(t, 1/(2δ)) in Φ (the stationary σΦ once t > 1/(2δ)) and s/ω in Θ (a contact quarter turn,
    ω = √(2κ)); the fewer cells of the two axes. Below MIN_SPREAD_CELLS the error estimate is pre-asymptotic."""
    t = min(periods, 0.5 / params.delta) if params.delta > 0 else periods
    s = params.lam * math.sqrt(t)
    w = math.sqrt(2.0 * params.kappa) if params.kappa > 0 else 1.0
    return min(s / grid.dphi, s / w / grid.dtheta)


def transient_negative(neg_end: float, neg_run: float, *, estimated: bool) -> tuple:
    """(negative mass that ``trust.assess`` judges, warnings) of a time-stepped run: the final PDF's when the error
    estimate measured what the worst step left in it (the worst step's is then a warning above NEG_WARN), the
    worst step's when no estimate was made."""
    if not estimated:
        return max(neg_end, neg_run), []
    if neg_run > trust.NEG_WARN:
        return neg_end, [f"negative mass up to {neg_run:.2g} during the run (final PDF {neg_end:.2g}): an early step "
                         f"under-resolved the PDF, and the error estimate measures what that left in the final PDF"]
    return neg_end, []


def _transient_estimate(params, grid, res, cg, cr, periods) -> dict:
    """Error estimate of a time-stepped final PDF ``res`` on ``grid`` from the run ``cr`` on the coarser ``cg`` (the
    same box): L1 of the two, |fine − coarse| of the metrics; PRE_ASYMPTOTIC_FACTOR times below MIN_SPREAD_CELLS."""
    q = prolong(cr.arrays["pdf"], cg, grid)
    mf = landscape_metrics(res.arrays["pdf_mean"], grid.theta, grid.phi, params.beta, params.kappa)
    mc = landscape_metrics(cr.arrays["pdf_mean"], cg.theta, cg.phi, params.beta, params.kappa)
    est = dict(l1=pdf_l1(res.arrays["pdf"], q, grid), metrics=metric_errors(mf, mc), coarse_grid=cg.to_dict(),
               factor=cg.n_theta / grid.n_theta, fine_metrics=mf, coarse_metrics=mc,
               gear=gear_errors(res.meta["gear"], cr.meta["gear"], grid, params),
               coarse_wall_s=cr.meta["timings"]["wall_s"])
    spread = noise_spread_cells(params, grid, periods)
    if spread < MIN_SPREAD_CELLS:
        est.update(l1_measured=est["l1"], l1=PRE_ASYMPTOTIC_FACTOR * est["l1"], spread_cells=spread)
    return est


def run_pi_checked(params, *, periods, dt, shape=None, theta_range=None, phi_range=None, init=None, tol=trust.DEFAULT_TOL,
                   estimate="auto", n_sigma=None, max_nodes=None, refine=True, scheme=None, save=None,
                   checkpoint=None, renormalise=False, progress=True, arch=None, **options):
    """``pathint.run_pi`` on the box ``autogrid.transient_choice`` finds (explicit shape/ranges override), with the
    earned status and, when ``estimate`` is True (or 'auto' and nodes × steps <= ESTIMATE_BUDGET_NODE_STEPS), a
    coarse rerun for the error estimate of the final PDF. An automatic grid (``shape`` None, ``refine``) whose
    estimate exceeds REFINE_ABOVE × tol is refined by 1/COARSE_FACTOR per axis on the same box while the estimate
    asks (on pre-asymptotic grids it can rise before it falls), the grid before being the coarse run of the next
    (``autogrid.transient_refinement``). The first grid has at most ``max_nodes`` nodes (default
    ``autogrid.MAX_NODES_TRANSIENT``), a refined one at most ``max_nodes`` or by default
    ``autogrid.transient_node_budget`` (memory), within ``autogrid.TRANSIENT_WORK_BUDGET`` node-steps in all; refined
    grids checkpoint into ``out_dir/refine/<grid>/`` while they run. ``scheme``, ``save``, ``checkpoint`` (or their
    keyword form ``options``), ``renormalise``, ``progress`` and ``arch`` are those of ``run_pi``. Returns
    (PIResult, Verdict)."""
    scheme, save, checkpoint = pi_options(scheme, save, checkpoint, **options)
    K = steps_per_period(dt)
    if init is None:
        init = default_init(params)
    if not isinstance(init, GaussInit):
        raise ValueError("run_pi_checked needs a GaussInit (an array start has its own grid)")
    choice = autogrid.transient_choice(params, init, periods, 1.0 / K, n_sigma=n_sigma, theta_range=theta_range,
                                       max_nodes=autogrid.MAX_NODES_TRANSIENT if max_nodes is None else max_nodes,
                                       phi_range=phi_range, shape=shape)
    grid = choice.grid
    init.check_on(grid)
    run = dict(dt=dt, periods=periods, init=init, scheme=scheme, renormalise=renormalise, arch=arch)
    res = run_pi(params, grid, save=save, checkpoint=checkpoint, progress=progress, **run)
    m = dict(res.meta)
    nodes, steps = grid.n_theta * grid.n_phi, periods * K
    do_est = estimate is True or (estimate == "auto" and nodes * steps <= ESTIMATE_BUDGET_NODE_STEPS)
    est, work, refined, stop, written = None, float(nodes * steps), [], "", []
    if do_est and params.lam > 0:       # a resumed run is assessed as an uninterrupted one: the estimate again
        cg = autogrid.coarse_of(grid)
        cr = run_pi(params, cg, save=replace(save, out_dir=None), progress=False, **run)
        work += cg.n_theta * cg.n_phi * steps
        est = _transient_estimate(params, grid, res, cg, cr, periods)
    snaps = 1 + save.snapshots_per_period * (periods // save.snapshot_every)
    cap = autogrid.transient_node_budget(K, snaps) if max_nodes is None else max_nodes
    budget = autogrid.TRANSIENT_WORK_BUDGET if max_nodes is None else None
    while refine and shape is None and est is not None and est["l1"] > REFINE_ABOVE * tol:
        nxt, cost, reuse, stop = autogrid.transient_refinement(grid, cap, work, steps, K, budget, scheme.cache)
        if nxt is None:
            break
        refined.append(dict(grid=grid.to_dict(), l1=est["l1"], l1_measured=est.get("l1_measured", est["l1"]),
                            wall_s=res.meta["timings"]["wall_s"]))
        stage_reporter("none" if progress in (False, "none") else "lines", "pi")(
            f"error estimate L1 {est['l1']:.3g} > {REFINE_ABOVE:g} x tol on {grid.n_theta}x{grid.n_phi}: refining to "
            f"{nxt.n_theta}x{nxt.n_phi}")
        d = None if save.out_dir is None else save.out_dir / "refine" / f"{nxt.n_theta}x{nxt.n_phi}"
        written += [] if d is None else [d / n for n in ("result.npz", "meta.json", "checkpoint.npz")]
        r2 = run_pi(params, nxt, save=replace(save, out_dir=d), checkpoint=checkpoint, progress=progress, **run)
        cg, cr = (grid, res) if reuse else (autogrid.coarse_of(nxt), None)
        if cr is None:
            cr = run_pi(params, cg, save=replace(save, out_dir=None), progress=False, **run)
        est = _transient_estimate(params, nxt, r2, cg, cr, periods)
        res, grid, work = r2, nxt, work + cost
        m = dict(res.meta)
    if refined or stop:
        _say_refined(choice, grid, refined, stop, work, cap)
    neg_end = negative_fraction(res.arrays["pdf"])
    v = _earned(params, m, est, tol, neg_end)
    m.update(choice=dict(grid=grid.to_dict(), dt=1.0 / K, **choice.why), error_estimate=est, tol=tol,
             negative_fraction=neg_end,
             run_status=res.status, run_message=res.message, **v.to_dict())
    if save.out_dir is not None:
        _save(save.out_dir, res, m, written)
    out = RunResult(status=v.status, message=f"{v.reason}; {res.message}", arrays=res.arrays, meta=m,
                    out_dir=str(save.out_dir) if save.out_dir is not None else res.out_dir)
    return out, v


def _say_refined(choice, grid, refined, stop, work, cap) -> None:
    """The refinements (and why they stopped) in the choice's record and its reason."""
    cth, cph = choice.why["resolve_sigma_theta"] / grid.dtheta, choice.why["resolve_sigma_phi"] / grid.dphi
    choice.why.update(refined=refined, refine_stop=stop, work_node_steps=work, node_budget=cap,
                      cells_per_sigma_theta=cth, cells_per_sigma_phi=cph)
    if refined:
        choice.why["reason"] += (f"; refined {len(refined)}x to {cth:.1f} cells per sigma_theta, {cph:.1f} per "
                                 f"sigma_phi (L1 estimate {refined[0]['l1']:.3g} at first)")
    choice.why["reason"] += f"; refinement stopped: {stop}" if stop else ""


def _earned(params, m, est, tol, neg_end):
    """The earned ``trust.Verdict`` of the final run (``neg_end`` the negative fraction of its final PDF): mass
    carried off the box, negative mass, numerical diffusion
    at the start and the end, the error estimate (counted PRE_ASYMPTOTIC_FACTOR x where both of its grids are
    under-resolved)."""
    extra_wa = []
    if est is not None and "spread_cells" in est:
        extra_wa.append(f"{est['spread_cells']:.2g} cells per noise spread lam*sqrt(t) (< {MIN_SPREAD_CELLS:g}): the "
                        f"grids of the estimate are both under-resolved, so it counts {PRE_ASYMPTOTIC_FACTOR:g}x "
                        f"(measured {est['l1_measured']:.3g}); more nodes (--max-nodes) resolve it")
    bk = m["bookkeeping"]
    m0 = bk["mass_initial"] if bk["mass_initial"] > 0 else 1.0
    r_end = m["diagnostics"].get("end", {}).get("r")
    r_start = m["diagnostics"].get("start", {}).get("r")
    if isinstance(r_start, float) and math.isfinite(r_start) and abs(r_start) > trust.R_WARN:
        extra_wa.append(f"numerical diffusion of the initial PDF r = {r_start:.3g}")
    neg, why = transient_negative(neg_end, bk["max_neg_mass"] / m0, estimated=est is not None)
    extra_wa += why
    return trust.assess(lam=params.lam, mass_left=bk["mass_lost_total"] / m0, neg_mass=neg,
                        r=r_end, error_estimate=None if est is None else est["l1"], tol=tol,
                        metrics=None if est is None else est["fine_metrics"], estimate_expected=True,
                        extra_warnings=extra_wa)


def _save(out_dir, res, m, written) -> None:
    """The result into out_dir; then the refined grids' own files go (the result is in out_dir now)."""
    save_result(out_dir, res.arrays, m)
    for d in {w.parent for w in written}:
        remove_states(d, [w for w in written if w.parent == d])
    if written:
        remove_states(out_dir / "refine", [])
