"""Sweep jobs: one function per kind of point ('exact': the exact ε = 0 stationary PDF; 'stationary': the
asymptotic periodic PDF of path integration), each with a check that runs before any point starts.
"""
from __future__ import annotations

import warnings

import numpy as np

from taichi_gear.density.autogrid import MAX_NODES_STATIONARY, STATIONARY_DT  # Δt of the 'orbits' box
from taichi_gear.density.checked import run_stationary_checked
from taichi_gear.density.direct import check_size
from taichi_gear.density.pathint import DEFAULT_FLOW, DEFAULT_INTERP, FLOWS, INTERPS, steps_per_period
from taichi_gear.grid import MAX_NODES, default_grid, default_ranges
from taichi_gear.initial import default_init
from taichi_gear.metrics import gear_metrics, landscape_metrics, marginals
from taichi_gear.model import exact_stationary_pdf
from taichi_gear.params import GearParams, ParamError
from taichi_gear.sweep.config import COMMON_OPTIONS, EXACT_GRID
from taichi_gear.sweep.continuation import take_warm
from taichi_gear.sweep.standin import STANDIN_BUDGET, STANDINS, mc_standin

# --------------------------------------------------------------------------------------------------
# the cheap real job
# --------------------------------------------------------------------------------------------------
_EXACT_OPTIONS = ("grid", "theta_range", "phi_range")


def _exact_grid(params: GearParams, options: dict):

    shape = options.get("grid", EXACT_GRID)
    try:
        shape = tuple(int(n) for n in shape)
        if len(shape) != 2:
            raise ValueError
    except (TypeError, ValueError):
        raise ParamError(f"option grid {shape!r} must be two integers (Nθ, NΦ)") from None
    tr, pr = options.get("theta_range"), options.get("phi_range")
    return default_grid(params, shape, theta_range=tuple(tr) if tr else None, phi_range=tuple(pr) if pr else None)


def check_exact(params: GearParams, options: dict) -> None:
    """Refuse (``ParamError``) a point or options the 'exact' job cannot do: it needs ε = 0, δ > 0, λ > 0."""
    bad = [k for k in options if k not in _EXACT_OPTIONS + COMMON_OPTIONS]
    if bad:
        raise ParamError(f"job 'exact' has no option {bad[0]!r}; its options: {', '.join(_EXACT_OPTIONS)}")
    if params.forced:
        raise ParamError(f"job 'exact' needs eps = 0 and kappa_amp = 0 (the exact stationary PDF exists for ε = 0 "
                         f"and a constant stiffness only), got eps = {params.eps!r}, kappa_amp = {params.kappa_amp!r}")
    if not params.delta > 0:
        raise ParamError(f"job 'exact' needs delta > 0, got delta = {params.delta!r}")
    if not params.lam > 0:
        raise ParamError(f"job 'exact' needs lam > 0, got lam = {params.lam!r}")
    _exact_grid(params, options)  # Grid validation: sizes >= MIN_CELLS, ranges A < B


def exact_job(params: GearParams, options: dict) -> dict:
    """Exact ε = 0 stationary PDF p ∝ exp(−(2δ/λ²)(Φ²/2 + V(Θ))) on ``default_grid(params, grid)``.

    Parameters
    ----------
    params : GearParams
        One sweep point (eps must be 0).
    options : dict
        ``grid`` (Nθ, NΦ), default ``EXACT_GRID``; optional ``theta_range``, ``phi_range`` (A, B).

    Returns
    -------
    dict
        The job contract of this module: ``arrays`` pdf_mean (Nθ, NΦ) normalised on the grid, marg_theta (Nθ,),
        marg_phi (NΦ,); ``coords`` theta (Nθ,), phi (NΦ,); ``metrics`` of ``analysis.landscape_metrics`` and the
        gear metrics ``GEAR_MAP_METRICS`` as gear_<name>; ``meta`` with the grid and ``gear`` (all of
        ``analysis.gear_metrics``).
    """

    g = _exact_grid(params, options)
    th, ph = g.theta, g.phi
    pdf = exact_stationary_pdf(th, ph, params)
    mt, mp = marginals(pdf, th, ph)
    metrics = landscape_metrics(pdf, th, ph, params.beta, params.kappa)
    gear = gear_metrics(pdf[None], [0.0], th, ph, params)       # ε = 0, constant κ: the PDF is the same at every phase
    metrics.update(gear_map_metrics(gear))
    return dict(arrays=dict(pdf_mean=pdf, marg_theta=mt, marg_phi=mp), coords=dict(theta=th, phi=ph),
                metrics=metrics,
                meta=dict(grid=g.to_dict(), gear=gear,
                          method="exact stationary PDF for eps = 0 (model.exact_stationary_pdf)"))


# --------------------------------------------------------------------------------------------------
# the PI job: the stationary periodic PDF (the landscape map)
# --------------------------------------------------------------------------------------------------
STATIONARY_GRID = (256, 128)     # (Nθ, NΦ) of the 'orbits' box: at Table 1 (Δt = 0.25) P(Θ > β) is 0.29 on 96x48 and
                                 # 128x64 (negative mass 11 % / 5 %, diffusion r >> 1), 0.579 on 192x96, 0.560 on 256x128,
                                 # 0.550 on 384x192: the coarsest shape that resolves the transients' orbits


STATIONARY_TOL = None            # solver tolerance: None is pi --stationary's (``stationary.DEFAULT_TOL`` per method:
                                 # the residual target of 'twolevel', ARPACK's for 'arnoldi'), so that a point of a
                                 # sweep is the single-point solve
_STATIONARY_OPTIONS = ("grid", "theta_range", "phi_range", "dt", "interp", "flow", "tol", "keep_phases", "box",
                       "estimate", "method", "max_nodes", "mixing", "standin", "standin_budget")
STATIONARY_BOXES = ("auto", "orbits")
from taichi_gear.density.stationary import DEFAULT_METHOD  # noqa: E402
from taichi_gear.density.stationary import METHODS as STATIONARY_METHODS


def _stationary_settings(params: GearParams, options: dict):
    """(grid or None, dt or None, interp, flow, tol, box, estimate, method) of the 'stationary' job; ParamError for a
    bad option or value. With box 'auto' (default) the grid is None (chosen per point) unless ranges are given."""

    bad = [k for k in options if k not in _STATIONARY_OPTIONS + COMMON_OPTIONS]
    if bad:
        raise ParamError(f"job 'stationary' has no option {bad[0]!r}; its options: {', '.join(_STATIONARY_OPTIONS)}")
    box = options.get("box", "auto")
    if box not in STATIONARY_BOXES:
        raise ParamError(f"option box {box!r}; allowed: {', '.join(STATIONARY_BOXES)}")
    g = _exact_grid(params, dict(options, grid=options.get("grid", STATIONARY_GRID)))   # validates grid and ranges
    dt = options.get("dt")
    if dt is not None:
        dt = 1.0 / steps_per_period(dt)
    elif box == "orbits":
        dt = STATIONARY_DT
    interp = options.get("interp", DEFAULT_INTERP)
    if interp not in INTERPS:
        raise ParamError(f"option interp {interp!r}; allowed: {', '.join(INTERPS)}")
    flow = options.get("flow", DEFAULT_FLOW)
    if flow not in FLOWS:
        raise ParamError(f"option flow {flow!r}; allowed: {', '.join(FLOWS)}")
    tol = options.get("tol", STATIONARY_TOL)
    if tol is not None and (isinstance(tol, bool) or not isinstance(tol, (int, float)) or not 0 < tol < 1):
        raise ParamError(f"option tol {tol!r}; allowed: 0 < tol < 1")
    for k in ("keep_phases", "estimate"):
        if not isinstance(options.get(k, False), bool):
            raise ParamError(f"option {k} {options[k]!r}; allowed: true or false")
    method = options.get("method", DEFAULT_METHOD)
    if method not in STATIONARY_METHODS:
        raise ParamError(f"option method {method!r}; allowed: {', '.join(STATIONARY_METHODS)}")
    if method == "direct":       # one sparse LU per point: refused for the sweep's grid before any point runs
        nth, nph = options.get("grid", STATIONARY_GRID)
        check_size(int(nth) * int(nph), steps_per_period(dt if dt is not None else STATIONARY_DT))
    cap = options.get("max_nodes", MAX_NODES_STATIONARY)
    if isinstance(cap, bool) or not isinstance(cap, int) or not 1024 <= cap <= MAX_NODES:
        raise ParamError(f"option max_nodes {cap!r}; allowed: an integer in [1024, {MAX_NODES}] (the node cap of each "
                         f"point's automatic grid)")
    if options.get("standin", "mc") not in STANDINS:
        raise ParamError(f"option standin {options['standin']!r}; allowed: {', '.join(STANDINS)} (the Monte Carlo "
                         f"stand-in of an unreliable point, or none)")
    budget = options.get("standin_budget", STANDIN_BUDGET)
    if isinstance(budget, bool) or not isinstance(budget, (int, float)) or not 1e6 <= budget <= 1e14:
        raise ParamError(f"option standin_budget {budget!r}; allowed: path-steps in [1e6, 1e14]")
    return g, dt, interp, flow, None if tol is None else float(tol), box, bool(options.get("estimate", True)), method


def check_stationary(params: GearParams, options: dict) -> None:
    """Refuse (``ParamError``) options or a point the 'stationary' job cannot do, before any kernel runs:
    unknown options, a bad grid/dt/interp/flow/tol/box/method, or (box 'orbits') a grid box holding too little of
    the Fig. 6 start (the Arnoldi start vector there)."""

    g, _, _, _, _, box, _, _ = _stationary_settings(params, options)
    if box == "orbits":
        default_init(params).check_on(g)


def stationary_job(params: GearParams, options: dict) -> dict:
    """Stationary periodic PDF (``stationary.run_stationary``: dominant eigenvector of the one-period PI operator,
    eqs. (12)-(18)) with the landscape metrics of its period average and the status of ``trust.assess``, by the
    same rules as ``taichi-gear pi --stationary`` (``density.checked.run_stationary_checked``).

    Parameters
    ----------
    params : GearParams
        One sweep point.
    options : dict
        ``grid`` (Nθ, NΦ): the shape of every point's grid, an explicit override (the point is then not refined);
        default: each point chooses its box, cells, refinement and step as ``pi --stationary`` does;
        ``box`` 'auto' (default: each point's box on the support of its stationary PDF, ``autogrid``) or 'orbits'
        (the box of ``grid.default_ranges`` on the ``STATIONARY_GRID`` shape unless ``grid`` is given, which holds
        the transients' orbits and can be much wider than a stationary PDF: at δ = 3e-3 a 256x128 grid has about
        0.5 cells per σΦ); ``theta_range``, ``phi_range``
        (A, B) override the box; ``dt`` (1/K; default: ``autogrid.stationary_dt`` with box 'auto',
        ``STATIONARY_DT`` with 'orbits'); ``interp`` ('bspline' default, 'linear'); ``flow`` ('exact' default,
        'rk4'); ``tol`` (solver tolerance, default that of ``pi --stationary``); ``estimate`` (default true: a second solve
        at ``autogrid.COARSE_FACTOR`` times the cells gives the error estimate; false: the status is at best
        'warning'); ``method`` ('twolevel' default, 'arnoldi'); ``keep_phases`` (bool: also return the PDF at every
        phase); ``mixing`` (bool: also |μ₂| of the period map and the mixing time, about the cost of the solve);
        ``standin`` ('mc' default: a point the PI solve leaves unreliable is solved again by the long Monte Carlo
        check, ``sweep.standin``; 'none'); ``standin_budget`` (path-steps of one stand-in, default
        ``standin.STANDIN_BUDGET``); ``arch``. The per-call key ``continuation.WARM_KEY`` (set by ``run_sweep``,
        not an option) carries the neighbour's PDF to start from.

    Returns
    -------
    dict
        The job contract: ``arrays`` pdf_mean (Nθ, NΦ) period average normalised on the grid, marg_theta (Nθ,) and
        marg_phi (NΦ,) of it, plus pdf (Nθ, NΦ) at phase 0 and, with ``keep_phases``, phases (K, Nθ, NΦ) after
        steps 1..K; ``coords`` theta, phi; ``metrics`` =
        ``analysis.landscape_metrics`` of pdf_mean plus relaxation_periods (1/e time of the slowest transient),
        box_term (``checked.box_term``), applications (of the period operator, the final solve), wall_s (the whole
        point), nodes (of its final grid), refined (1 when the estimate asked for a finer grid),
        residual (‖P p − p‖₁/‖p‖₁), mass_defect (|μ| − 1 per period), periods_applied, diffusion_r
        (numerical-diffusion diagnostic r at phase 0), n_maxima, n_maxima_max, secondary_mass and mixing_periods
        (``_physics_metrics``), negative_mass, edge_mass (mass of the positive part in the
        outermost 2 cells of the box, a truncation check), error_estimate (L1, NaN when not made),
        averaging_upper, averaging_error, averaging_l1 (the stochastic-averaging fast model
        ``aggregation.averaging_model``: its P(Θ > β), that minus the PI's, its L1 distance to the PI PDF) and
        solver_status ('ok', 'suspect', 'not-converged'), and the gear metrics ``GEAR_MAP_METRICS`` of
        ``analysis.gear_metrics`` as gear_<name> (mesh force, dynamic factor, transmission error, separations);
        method ('PI', or 'MC' for a stand-in), mass_upper_error (the ± of mass_upper: the estimate's per-metric error,
        or the stand-in's bracket), pi_mass_upper (the PI value, also of a replaced point) and standin_wall_s.
        A stand-in point's PDF metrics (masses, impacts, force, regime) are the Monte Carlo histogram's, those it
        does not measure (gear, maxima, mixing, averaging) NaN, its arrays and coords the histogram's, its status and
        message its own; the PI attempt stays in meta['pi']. ``meta`` with grid, scheme, eigenvalues, timings, the
        earned ``status``/``message`` and the warnings the solve raised (recorded, not re-raised: a worker's
        stderr is not the user's).
    """

    options, warm = take_warm(options)
    with warnings.catch_warnings(record=True) as caught:   # kept in meta['warnings'] (workers' stderr is lost)
        warnings.simplefilter("always")
        r = _solve_point(params, options, warm)
    metrics = _point_metrics(r.meta)
    a = r.arrays
    arrays = dict(pdf_mean=a["pdf_mean"], marg_theta=a["marg_theta_mean"], marg_phi=a["marg_phi_mean"], pdf=a["pdf"])
    if options.get("keep_phases"):
        arrays["phases"] = a["phases"]
    meta = _point_meta(r, caught)
    coords = dict(theta=a["theta"], phi=a["phi"])
    if options.get("standin", "mc") == "mc" and str(r.status) == "unreliable" and params.delta > 0 and params.lam > 0:
        arrays, coords = _stand_in(params, metrics, meta, options)
    return dict(arrays=arrays, coords=coords, metrics=metrics, meta=meta)


def _solve_point(params, options: dict, warm):
    """``run_stationary_checked`` on the job's options: every point on the rules of pi --stationary (its own box,
    cells, refinement and step); a given grid overrides the cells (and the point is then not refined)."""
    g, dt, interp, flow, tol, box, estimate, method = _stationary_settings(params, options)
    tr, pr = options.get("theta_range"), options.get("phi_range")
    if box == "orbits":
        tr0, pr0 = default_ranges(params)
        tr, pr = tr or tr0, pr or pr0
    shape = (g.n_theta, g.n_phi) if options.get("grid") is not None or box == "orbits" else None
    return run_stationary_checked(params, shape=shape, theta_range=tuple(tr) if tr else None,
                                  phi_range=tuple(pr) if pr else None, dt=dt, interp=interp, flow=flow,
                                  arnoldi_tol=tol, estimate=estimate, method=method, arch=options.get("arch"),
                                  max_nodes=options.get("max_nodes", MAX_NODES_STATIONARY),
                                  mixing=bool(options.get("mixing", False)), warm=warm)


def _point_metrics(m: dict) -> dict:
    """The map metrics of one PI point from its meta (see ``stationary_job``)."""
    nan = float("nan")
    est = m.get("error_estimate") or {}
    metrics = dict(m["metrics"])
    metrics.update(relaxation_periods=float(m["relaxation_periods"]), residual=float(m["residual"]),
                   mass_defect=float(m["mass_defect_per_period"]), periods_applied=float(m["periods_applied"]),
                   diffusion_r=float(m["diagnostics"].get("r", nan)),
                   negative_mass=float(m["negative_fraction"]), edge_mass=float(m["edge_mass"]),
                   error_estimate=float(est.get("l1", nan)), solver_status=str(m["solver_status"]),
                   box_term=float(est.get("box", nan)), applications=float(m["applications"]),
                   wall_s=float(m["timings"].get("wall_total_s", m["timings"]["wall_s"])),
                   nodes=float(m["grid"]["n_theta"] * m["grid"]["n_phi"]),
                   refined=float(bool((m.get("choice") or {}).get("refined"))))
    av = m.get("averaging") or {}
    metrics.update(averaging_upper=float(av.get("mass_upper", nan)), averaging_error=float(av.get("error_upper", nan)),
                   averaging_l1=float(av.get("l1", nan)))
    metrics.update(gear_map_metrics(m.get("gear"), est.get("gear") or {}))
    metrics.update(_physics_metrics(m.get("physics") or {}))
    metrics.update(method="PI", mass_upper_error=float((est.get("metrics") or {}).get("mass_upper", nan)),
                   pi_mass_upper=float(metrics["mass_upper"]), standin_wall_s=0.0)
    return metrics


_KEPT_META = ("grid", "dt", "steps_per_period", "interp", "flow", "method", "tol", "mu", "mu2", "applications",
              "status", "message", "reasons", "solver_status", "solver_message", "timings", "arch", "diagnostics",
              "eig_residual", "choice", "error_estimate")


def _point_meta(r, caught) -> dict:
    """The meta of one PI point: what the map keeps of the solve's meta, the warnings it raised, its eigenvalues
    and whether it started from a neighbour's PDF."""
    m = r.meta
    meta = {k: m[k] for k in _KEPT_META if k in m}
    meta["warm_start"] = bool(m.get("warm_start", False))   # continuation: the neighbour's PDF was the start
    meta["warnings"] = sorted({str(w.message) for w in caught} | set(m.get("warnings", [])))
    meta["eigenvalues"] = [[float(np.real(z)), float(np.imag(z))] for z in np.asarray(r.arrays["eigenvalues"]).ravel()]
    return meta


# metrics of a PI point that describe the PI attempt (kept for a stand-in point); the others describe the PDF and
# are the stand-in's or NaN
_ATTEMPT_METRICS = ("residual", "mass_defect", "periods_applied", "diffusion_r", "negative_mass", "edge_mass",
                    "error_estimate", "box_term", "applications", "wall_s", "nodes", "refined", "solver_status",
                    "pi_mass_upper", "relaxation_periods")


def _stand_in(params, metrics: dict, meta: dict, options: dict):
    """Replace an unreliable PI point by its Monte Carlo stand-in (``sweep.standin``), in place: the PDF metrics
    become the stand-in's (NaN where it has none), the status and message its own; the PI attempt stays in
    meta['pi']. Returns the stand-in's (arrays, coords)."""
    s = mc_standin(params, metrics["relaxation_periods"], budget=options.get("standin_budget", STANDIN_BUDGET),
                   arch=options.get("arch"))
    meta["pi"] = dict(status=meta.get("status"), message=meta.get("message"),
                      metrics={k: v for k, v in metrics.items() if k not in _ATTEMPT_METRICS})
    for k, v in metrics.items():
        if k not in _ATTEMPT_METRICS:
            metrics[k] = s["metrics"].get(k, float("nan") if not isinstance(v, str) else "")
    metrics.update(method="MC", standin_wall_s=s["meta"]["wall_s"])
    meta.update(status=s["status"], standin=s["meta"],
                message=f"Monte Carlo stand-in: {s['message']} (the PI solve was unreliable: {meta.get('message')})")
    arrays = dict(pdf_mean=s["pdf"], marg_theta=s["marg_theta"], marg_phi=s["marg_phi"], pdf=s["pdf"])
    return arrays, dict(theta=s["theta"], phi=s["phi"])


def _physics_metrics(ph: dict) -> dict:
    """The map metrics of ``meta['physics']`` (``density.physics``): the number of maxima of the stationary PDF at
    phase 0 and the most at any phase, the mass outside the largest peak's basin (0 for one peak: coexisting
    attractors share the probability where it is not), and the mixing time when it was computed (NaN if not)."""
    nan = float("nan")
    masses = ph.get("maxima_masses") or []
    mix = ph.get("mixing_periods")
    return dict(n_maxima=float(ph.get("n_maxima", nan)), n_maxima_max=float(ph.get("n_maxima_max", nan)),
                secondary_mass=float(1.0 - masses[0]) if masses else nan,
                mixing_periods=float(mix) if mix is not None else nan)


# name -> job function (module level, picklable)
JOBS = {"exact": exact_job, "stationary": stationary_job}


# name -> check(params, options) raising ParamError, run for every point before any work
JOB_CHECKS = {"exact": check_exact, "stationary": check_stationary}


# numeric metrics a job adds to analysis.landscape_metrics (see stationary_job)
GEAR_MAP_METRICS = ("force_rms", "force_q999", "dynamic_factor", "dte_rms", "separations_per_period",
                    "backside_impacts_per_period", "contact_loss_per_cycle")   # kept per point as gear_<name>
_JOB_EXTRA_METRICS = {"exact": tuple(f"gear_{k}" for k in GEAR_MAP_METRICS),
                      "stationary": ("relaxation_periods", "residual", "mass_defect", "periods_applied",
                                                  "diffusion_r", "negative_mass", "edge_mass",
                                                  "error_estimate", "box_term", "applications", "wall_s", "nodes",
                                                  "refined", "averaging_upper", "averaging_error",
                                                  "averaging_l1", "n_maxima", "n_maxima_max", "secondary_mass",
                                                  "mixing_periods", "mass_upper_error", "pi_mass_upper",
                                                  "standin_wall_s", "gear_contact_loss_per_cycle_error")
                      + tuple(f"gear_{k}" for k in GEAR_MAP_METRICS)}


def gear_map_metrics(gear: dict | None, errors: dict | None = None) -> dict:
    """The ``GEAR_MAP_METRICS`` of a meta['gear'] as gear_<name> (NaN where the result did not measure one) and,
    with the error estimate's gear errors, the contact loss's ± as gear_contact_loss_per_cycle_error."""
    g = gear or {}
    out = {f"gear_{k}": float("nan") if g.get(k) is None else float(g[k]) for k in GEAR_MAP_METRICS}
    if errors is not None:
        e = errors.get("contact_loss_per_cycle")
        out["gear_contact_loss_per_cycle_error"] = float("nan") if e is None else float(e)
    return out


def job_metric_names(job) -> list | None:
    """The numeric metrics (``--map`` names) a built-in job writes; None for a job of unknown metrics."""
    if not isinstance(job, str) or job not in _JOB_EXTRA_METRICS:
        return None
    th, ph = np.linspace(-1.0, 1.0, 8), np.linspace(-1.0, 1.0, 8)
    m = landscape_metrics(np.ones((8, 8)), th, ph, 0.5, 1.0)
    return [k for k, v in m.items() if not isinstance(v, str)] + list(_JOB_EXTRA_METRICS[job])
