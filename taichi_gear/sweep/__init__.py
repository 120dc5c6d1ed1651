"""Parameter sweeps that scale out (issue 6, item 4): one JOB per point of a Cartesian parameter grid.

A sweep varies some of the parameters of eq. (11) (``vary = {'delta': [...], 'eps': [...]}``) around a base
``GearParams`` and runs a job at every point of the Cartesian product. A job is a module-level (picklable)
function with the contract ::

    job(params: GearParams, options: dict) -> dict(
        arrays={'pdf_mean': (Nθ, NΦ), 'marg_theta': (Nθ,), 'marg_phi': (NΦ,), ...extra arrays...},
        coords={'theta': (Nθ,), 'phi': (NΦ,)},
        metrics={name: float or str},
        meta={...JSON-able...})

``JOBS`` maps job names to such functions; ``JOB_CHECKS`` maps a job name to an optional
``check(params, options)`` that raises ``ParamError`` for a point the job cannot do, so that bad input is
refused before any work. The built-in job ``'exact'`` is the exact ε = 0 stationary PDF (Boltzmann form,
``model.exact_stationary_pdf``) on ``grid.default_grid`` with ``analysis.landscape_metrics``; cheap, for tests.

Layout of ``out_dir``::

    points/<key>.npz   one finished point (``io.atomic_save_npz``; readable with ``io.load_result``):
                       the job's arrays, ``theta``, ``phi`` and ``__meta__`` (JSON: params, job, options,
                       metrics, job meta, wall time). ``key`` spells all five parameter values.
    sweep.json         the sweep's settings (for people; the point files are the ground truth)
    sweep.nc           the collected ``xarray.Dataset`` (netCDF3, scipy engine)

Points are written as they finish, so a crash loses only the points in flight; a rerun with the same
settings reuses every finished point and computes only the rest. A point whose job raised is reported
(status variable, a warning), not written, and so retried by the next run.

Execution: local worker processes (``ProcessPoolExecutor``, spawn context, safest with Taichi), in-process
(``workers=0``, for debugging and for GPU jobs that must share one device context), or a Dask distributed
cluster (``scheduler=ADDRESS``; the client process writes the point files, so workers need no shared disk).
"""
from __future__ import annotations

import datetime
import itertools
import json
import math
import multiprocessing
import os
import sys
import time
import traceback
import uuid
import warnings
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from taichi_gear.io import atomic_save_npz, version
from taichi_gear.params import PARAM_NAMES, GearParams, ParamError

__all__ = ["JOBS", "JOB_CHECKS", "ARRAY_DIMS", "SweepPoint", "exact_job", "check_exact", "stationary_job",
           "check_stationary", "parse_vary",
           "validate_vary", "sweep_points", "point_key", "run_sweep", "load_sweep", "load_point",
           "metrics_table", "plot_map", "plot_line", "job_metric_names", "result_status", "AXIS_LABELS"]

POINTS_DIR = "points"            # per-point results under out_dir
DATASET_FILE = "sweep.nc"        # the collected dataset
CONFIG_FILE = "sweep.json"       # human-readable settings of the last run
NC_ENGINE = "scipy"              # netCDF3 writer that needs no extra package
EXACT_GRID = (256, 128)          # default (Nθ, NΦ) of the 'exact' job (as grid.default_grid)
COMMON_OPTIONS = ("arch",)       # option keys every job accepts (a numpy job ignores them)
SCHEDULER_TIMEOUT_S = 10.0       # seconds to wait for a Dask scheduler before giving up
LOG_AXIS_SPAN = 10.0             # plot_map: an axis is logarithmic if its values are > 0 and max/min >= this
LOG_COLOR_SPAN = 100.0           # plot_map: the colour scale is logarithmic if the values are > 0, max/min >= this
# contract arrays -> their dims after the varied ones
ARRAY_DIMS = {"pdf_mean": ("theta", "phi"), "marg_theta": ("theta",), "marg_phi": ("phi",)}
RESERVED_NAMES = ("theta", "phi", "__meta__")  # not allowed as job array names (used in the point file)


# --------------------------------------------------------------------------------------------------
# the cheap real job
# --------------------------------------------------------------------------------------------------
_EXACT_OPTIONS = ("grid", "theta_range", "phi_range")


def _exact_grid(params: GearParams, options: dict):
    from taichi_gear.grid import default_grid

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
    if params.eps != 0:
        raise ParamError(f"job 'exact' needs eps = 0 (the exact stationary PDF exists for ε = 0 only), "
                         f"got eps = {params.eps!r}")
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
        marg_phi (NΦ,); ``coords`` theta (Nθ,), phi (NΦ,); ``metrics`` of ``analysis.landscape_metrics``;
        ``meta`` with the grid.
    """
    from taichi_gear.analysis.metrics import landscape_metrics, marginals
    from taichi_gear.model import exact_stationary_pdf

    g = _exact_grid(params, options)
    th, ph = g.theta, g.phi
    pdf = exact_stationary_pdf(th, ph, params)
    mt, mp = marginals(pdf, th, ph)
    return dict(arrays=dict(pdf_mean=pdf, marg_theta=mt, marg_phi=mp), coords=dict(theta=th, phi=ph),
                metrics=landscape_metrics(pdf, th, ph, params.beta, params.kappa),
                meta=dict(grid=g.to_dict(), method="exact stationary PDF for eps = 0 (model.exact_stationary_pdf)"))


# --------------------------------------------------------------------------------------------------
# the PI job: the stationary periodic PDF (issue 6, the landscape map)
# --------------------------------------------------------------------------------------------------
STATIONARY_GRID = (256, 128)     # default (Nθ, NΦ) of the 'stationary' job. Measured at Table 1 (Δt = 0.25, box with
                                 # PHI_ORBIT_FACTOR 1.25): P(Θ > β) = 0.29 on 96x48 and 128x64 (negative mass 11 % / 5 %,
                                 # diffusion r >> 1), 0.579 on 192x96, 0.560 on 256x128, 0.550 on 384x192; with
                                 # PHI_ORBIT_FACTOR 1.75 (a 1.4x wider Φ box) 0.632 on 256x128
STATIONARY_DT = 0.25             # default Δt = 1/K: few long steps are the accurate ones (NUMERICS.md)
STATIONARY_TOL = 1e-7            # ARPACK tolerance; the residual stored is measured independently. Table 1, 128x64:
                                 # 1e-7 and 1e-9 give P(Θ > β) equal to 4e-13 and residual 6e-14, 1e-7 with 33 % fewer periods
_STATIONARY_OPTIONS = ("grid", "theta_range", "phi_range", "dt", "interp", "flow", "tol", "keep_phases")


def _stationary_settings(params: GearParams, options: dict):
    """(grid, dt, interp, flow, tol) of the 'stationary' job; ParamError for a bad option or value."""
    from taichi_gear.density.pathint import DEFAULT_FLOW, DEFAULT_INTERP, FLOWS, INTERPS, steps_per_period

    bad = [k for k in options if k not in _STATIONARY_OPTIONS + COMMON_OPTIONS]
    if bad:
        raise ParamError(f"job 'stationary' has no option {bad[0]!r}; its options: {', '.join(_STATIONARY_OPTIONS)}")
    g = _exact_grid(params, dict(options, grid=options.get("grid", STATIONARY_GRID)))
    dt = options.get("dt", STATIONARY_DT)
    K = steps_per_period(dt)
    interp = options.get("interp", DEFAULT_INTERP)
    if interp not in INTERPS:
        raise ParamError(f"option interp {interp!r}; allowed: {', '.join(INTERPS)}")
    flow = options.get("flow", DEFAULT_FLOW)
    if flow not in FLOWS:
        raise ParamError(f"option flow {flow!r}; allowed: {', '.join(FLOWS)}")
    tol = options.get("tol", STATIONARY_TOL)
    if isinstance(tol, bool) or not isinstance(tol, (int, float)) or not 0 < tol < 1:
        raise ParamError(f"option tol {tol!r}; allowed: 0 < tol < 1")
    for k in ("keep_phases",):
        if not isinstance(options.get(k, False), bool):
            raise ParamError(f"option {k} {options[k]!r}; allowed: true or false")
    return g, 1.0 / K, interp, flow, float(tol)


def check_stationary(params: GearParams, options: dict) -> None:
    """Refuse (``ParamError``) options or a point the 'stationary' job cannot do, before any kernel runs:
    unknown options, a bad grid/dt/interp/flow/tol, or a grid box holding too little of the Fig. 6 start
    (the Arnoldi start vector)."""
    from taichi_gear.initial import default_init

    g, *_ = _stationary_settings(params, options)
    default_init(params).check_on(g)


def stationary_job(params: GearParams, options: dict) -> dict:
    """Stationary periodic PDF (``stationary.run_stationary``: dominant eigenvector of the one-period PI operator,
    eqs. (12)-(18)) with the landscape metrics of its period average.

    Parameters
    ----------
    params : GearParams
        One sweep point.
    options : dict
        ``grid`` (Nθ, NΦ), default ``STATIONARY_GRID``, on ``default_grid(params, grid)``; ``theta_range``,
        ``phi_range`` (A, B) to override the default box; ``dt`` (1/K, default ``STATIONARY_DT``); ``interp``
        ('bspline' default, 'linear'); ``flow`` ('exact' default, 'rk4'); ``tol`` (ARPACK, default
        ``STATIONARY_TOL``); ``keep_phases`` (bool: also return the PDF at every phase); ``arch``.

    Notes
    -----
    The default box holds the orbits of the transients (``grid.default_ranges``) and can be much wider than a
    stationary PDF: at δ = 3e-3 a 256x128 grid has about 0.5 cells per σΦ. ``negative_mass`` and ``diffusion_r``
    say when a point is under-resolved; ``theta_range``/``phi_range`` narrow the box (the same for every point).

    Returns
    -------
    dict
        The job contract: ``arrays`` pdf_mean (Nθ, NΦ) period average normalised on the grid, marg_theta (Nθ,) and
        marg_phi (NΦ,) of it, plus pdf (Nθ, NΦ) at phase 0 and, with ``keep_phases``, phases (K, Nθ, NΦ) after
        steps 1..K; ``coords`` theta, phi; ``metrics`` =
        ``analysis.landscape_metrics`` of pdf_mean plus relaxation_periods (1/e time of the slowest transient),
        residual (‖P p − p‖₁/‖p‖₁), mass_defect (|μ| − 1 per period), periods_applied, diffusion_r
        (numerical-diffusion diagnostic r at phase 0), negative_mass, edge_mass (mass of the positive part in the
        outermost 2 cells of the box, a truncation check) and solver_status ('ok', 'suspect', 'not-converged');
        ``meta`` with grid, scheme, eigenvalues, timings and the warnings the solve raised
        (recorded, not re-raised: a worker's stderr is not the user's).
    """
    from taichi_gear.density.stationary import run_stationary

    g, dt, interp, flow, tol = _stationary_settings(params, options)
    with warnings.catch_warnings(record=True) as caught:   # kept in meta['warnings'] (workers' stderr is lost)
        warnings.simplefilter("always")
        r = run_stationary(params, g, dt=dt, interp=interp, flow=flow, tol=tol, arch=options.get("arch"))
    a, m = r["arrays"], r["meta"]
    pm = np.clip(a["pdf_mean"], 0, None)
    tot = pm.sum()
    inner = pm[2:-2, 2:-2].sum()
    metrics = dict(m["metrics"])
    metrics.update(relaxation_periods=float(m["relaxation_periods"]), residual=float(m["residual"]),
                   mass_defect=float(m["mass_defect_per_period"]), periods_applied=float(m["periods_applied"]),
                   diffusion_r=float(m["diagnostics"].get("r", float("nan"))),
                   negative_mass=float(m["negative_mass"]), edge_mass=float((tot - inner) / tot) if tot > 0 else 0.0,
                   solver_status=str(m["status"]))
    arrays = dict(pdf_mean=a["pdf_mean"], marg_theta=a["marg_theta_mean"], marg_phi=a["marg_phi_mean"], pdf=a["pdf"])
    if options.get("keep_phases"):
        arrays["phases"] = a["phases"]
    keep = ("grid", "dt", "steps_per_period", "interp", "flow", "method", "tol", "mu", "mu2", "applications",
            "status", "message", "timings", "arch", "diagnostics", "eig_residual")
    meta = {k: m[k] for k in keep if k in m}
    meta["warnings"] = sorted({str(w.message) for w in caught})
    meta["eigenvalues"] = [[float(np.real(z)), float(np.imag(z))] for z in np.asarray(a["eigenvalues"]).ravel()]
    return dict(arrays=arrays, coords=dict(theta=a["theta"], phi=a["phi"]), metrics=metrics, meta=meta)


# name -> job function (module level, picklable)
JOBS = {"exact": exact_job, "stationary": stationary_job}
# name -> check(params, options) raising ParamError, run for every point before any work
JOB_CHECKS = {"exact": check_exact, "stationary": check_stationary}
# numeric metrics a job adds to analysis.landscape_metrics (see stationary_job)
_JOB_EXTRA_METRICS = {"exact": (), "stationary": ("relaxation_periods", "residual", "mass_defect", "periods_applied",
                                                  "diffusion_r", "negative_mass", "edge_mass")}
# axis labels of the maps: the symbol and what it is
AXIS_LABELS = {"beta": "β (half backlash)", "delta": "δ (damping)", "eps": "ε (forcing amplitude)",
               "kappa": "κ (mesh stiffness)", "lam": "λ (noise strength)"}


def job_metric_names(job) -> list | None:
    """The numeric metrics (``--map`` names) a built-in job writes; None for a job of unknown metrics."""
    if not isinstance(job, str) or job not in _JOB_EXTRA_METRICS:
        return None
    from taichi_gear.analysis.metrics import landscape_metrics
    th, ph = np.linspace(-1.0, 1.0, 8), np.linspace(-1.0, 1.0, 8)
    m = landscape_metrics(np.ones((8, 8)), th, ph, 0.5, 1.0)
    return [k for k, v in m.items() if not isinstance(v, str)] + list(_JOB_EXTRA_METRICS[job])


def result_status(meta) -> tuple:
    """(status, reason) of one point's result from its meta 'status': 'ok', 'warning' or 'unreliable'.

    A job without a status (the exact job) is 'ok'. Statuses other than ok/warning (the solver's 'suspect',
    'not-converged', 'unreliable', ...) count as 'unreliable'.
    """
    st = str((meta or {}).get("status", "ok") or "ok")
    reason = str((meta or {}).get("message", "") or "")
    if st == "ok":
        return "ok", ""
    if st == "warning":
        return "warning", reason
    return "unreliable", f"{st}: {reason}" if reason and st != "unreliable" else (reason or st)


# --------------------------------------------------------------------------------------------------
# points
# --------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class SweepPoint:
    """One point: ``index`` into the varied axes, the varied ``values``, the full ``params``, the file ``key``."""

    index: tuple
    values: dict
    params: GearParams
    key: str

    @property
    def label(self) -> str:
        return ", ".join(f"{k}={v:g}" for k, v in self.values.items())


def _number(name, text):
    try:
        v = float(text)
    except (TypeError, ValueError):
        raise ParamError(f"--vary {name}: {text!r} is not a number") from None
    if not math.isfinite(v):
        raise ParamError(f"--vary {name}: {text!r} is not a finite number")
    return v


def validate_vary(vary: Mapping) -> dict:
    """``{name: [values]}`` checked and converted to ``{name: tuple of float}`` (order kept).

    Raises ``ParamError`` for an unknown name (the valid names are listed), an empty list, a value that is
    not a finite number, or a repeated value.
    """
    if not isinstance(vary, Mapping) or not vary:
        raise ParamError(f"--vary: give at least one NAME=V1,V2,...; valid names: {', '.join(PARAM_NAMES)}")
    out = {}
    for name, values in vary.items():
        if name not in PARAM_NAMES:
            raise ParamError(f"--vary: unknown parameter {name!r}; valid names: {', '.join(PARAM_NAMES)}")
        if isinstance(values, (str, bytes)) or np.ndim(values) == 0:
            values = [values]
        vals = tuple(_number(name, v) for v in values)
        if not vals:
            raise ParamError(f"--vary {name}: empty list of values; give NAME=V1,V2,...")
        if len(set(vals)) != len(vals):
            raise ParamError(f"--vary {name}: repeated value in {list(vals)}; each value once")
        out[name] = vals
    return out


def parse_vary(items) -> dict:
    """Repeatable CLI strings ``NAME=V1,V2,...`` -> ``{name: tuple of float}`` (see ``validate_vary``)."""
    out = {}
    for item in items or ():
        if "=" not in item:
            raise ParamError(f"--vary expects NAME=V1,V2,..., got {item!r}; valid names: {', '.join(PARAM_NAMES)}")
        name, text = (s.strip() for s in item.split("=", 1))
        if name in out:
            raise ParamError(f"--vary {name} given twice; give all its values in one NAME=V1,V2,...")
        parts = [s.strip() for s in text.split(",")] if text.strip() else []
        if any(s == "" for s in parts):
            raise ParamError(f"--vary {name}: empty entry in {text!r}; give NAME=V1,V2,...")
        out[name] = parts
    return validate_vary(out)


def point_key(params: GearParams) -> str:
    """File key of a point: all parameter values, exactly (``repr`` of the float), e.g. ``beta=0.0006__delta=...``."""
    return "__".join(f"{n}={getattr(params, n)!r}" for n in PARAM_NAMES)


def sweep_points(base: GearParams, vary: Mapping) -> list:
    """The Cartesian product of ``vary`` around ``base`` as ``SweepPoint``s, C order (last name fastest).

    Every point is validated by ``GearParams``; an invalid one raises ``ParamError`` naming the point.
    """
    vary = validate_vary(vary)
    names = list(vary)
    pts = []
    for index in itertools.product(*(range(len(v)) for v in vary.values())):
        values = {n: vary[n][i] for n, i in zip(names, index)}
        try:
            p = base.replace(**values)
        except ParamError as e:
            raise ParamError(f"--vary point {', '.join(f'{k}={v!r}' for k, v in values.items())}: {e}") from None
        pts.append(SweepPoint(index=tuple(index), values=values, params=p, key=point_key(p)))
    return pts


# --------------------------------------------------------------------------------------------------
# JSON helpers (NaN kept as NaN: metrics may be NaN; numpy scalars/arrays converted)
# --------------------------------------------------------------------------------------------------
def _json_default(o):
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (Path, GearParams)):
        return str(o) if isinstance(o, Path) else o.to_dict()
    if isinstance(o, (set, frozenset)):
        return sorted(o)
    raise TypeError(f"{type(o).__name__} is not JSON-serialisable")


def _dumps(o, sort_keys=True, **kw) -> str:
    return json.dumps(o, default=_json_default, sort_keys=sort_keys, **kw)


def _canon_options(options) -> dict:
    """Options as their JSON round trip (tuples -> lists), so stored and requested options compare equal."""
    if options is None:
        return {}
    if not isinstance(options, Mapping):
        raise ParamError(f"options must be a dict, got {type(options).__name__}")
    try:
        return json.loads(_dumps(dict(options)))
    except TypeError as e:
        raise ParamError(f"options must be JSON-serialisable (numbers, strings, lists, dicts): {e}") from None


def _resolve_job(job):
    """(name, function) of ``job`` given as a JOBS name or a module-level callable."""
    if isinstance(job, str):
        if job not in JOBS:
            raise ParamError(f"--job {job!r} is unknown; valid jobs: {', '.join(JOBS)}")
        return job, JOBS[job]
    if callable(job):
        for name, fn in JOBS.items():
            if fn is job:
                return name, fn
        qual = getattr(job, "__qualname__", "")
        if "<locals>" in qual or "<lambda>" in qual or not getattr(job, "__module__", None):
            raise ParamError(f"job {job!r} must be a module-level function (worker processes import it by name)")
        return f"{job.__module__}.{qual}", job
    raise ParamError(f"job must be a name ({', '.join(JOBS)}) or a function, got {job!r}")


# --------------------------------------------------------------------------------------------------
# running one point (in a worker) and checking its result (in the client)
# --------------------------------------------------------------------------------------------------
def _call_job(fn, params: GearParams, options: dict) -> dict:
    """Run ``fn(params, options)`` in a worker; never raises, so no exception has to be pickled back."""
    t0 = time.perf_counter()
    try:
        res = fn(params, dict(options))
        return dict(ok=True, result=res, wall_s=time.perf_counter() - t0)
    except Exception as e:  # reported per point, the sweep goes on
        return dict(ok=False, error=f"{type(e).__name__}: {e}", traceback=traceback.format_exc(),
                    wall_s=time.perf_counter() - t0)


def _checked(res) -> dict:
    """The job result with arrays as float64 numpy and metrics as float or str; ValueError if off-contract."""
    if not isinstance(res, Mapping):
        raise ValueError(f"job returned {type(res).__name__}, not a dict(arrays, coords, metrics, meta)")
    missing = [k for k in ("arrays", "coords", "metrics") if k not in res]
    if missing:
        raise ValueError(f"job result lacks {missing}")
    coords = {k: np.asarray(res["coords"][k], dtype=np.float64) for k in ("theta", "phi")}
    nth, nph = coords["theta"].shape[0], coords["phi"].shape[0]
    if coords["theta"].ndim != 1 or coords["phi"].ndim != 1:
        raise ValueError("job coords theta, phi must be 1-D")
    arrays = {}
    for k, v in res["arrays"].items():
        if k in RESERVED_NAMES:
            raise ValueError(f"job array name {k!r} is reserved")
        arrays[k] = np.asarray(v)
    for k, dims in ARRAY_DIMS.items():
        if k not in arrays:
            raise ValueError(f"job result lacks array {k!r}")
        want = tuple({"theta": nth, "phi": nph}[d] for d in dims)
        if arrays[k].shape != want:
            raise ValueError(f"job array {k} has shape {arrays[k].shape}, expected {want} {dims}")
        arrays[k] = arrays[k].astype(np.float64)
    metrics = {}
    for k, v in (res["metrics"] or {}).items():
        if isinstance(v, (str, np.str_)):
            metrics[str(k)] = str(v)
        elif isinstance(v, (bool, np.bool_, int, float, np.integer, np.floating)):
            metrics[str(k)] = float(v)
        else:
            raise ValueError(f"metric {k!r} = {v!r} is neither a number nor a string")
    meta = json.loads(_dumps(dict(res.get("meta") or {})))
    return dict(arrays=arrays, coords=coords, metrics=metrics, meta=meta)


def _point_path(out: Path, pt: SweepPoint) -> Path:
    return out / POINTS_DIR / f"{pt.key}.npz"


def _save_point(path: Path, pt: SweepPoint, job_name: str, options: dict, rec: dict) -> None:
    meta = dict(key=pt.key, params=pt.params.to_dict(), values=pt.values, job=job_name, options=options,
                metrics=rec["metrics"], job_meta=rec["meta"], wall_s=rec["wall_s"],
                array_names=sorted(rec["arrays"]), package_version=version(),
                finished=datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"))
    # sort_keys=False keeps the job's metric order for the dataset and the table
    atomic_save_npz(path, __meta__=np.array(_dumps(meta, sort_keys=False)), theta=rec["coords"]["theta"],
                    phi=rec["coords"]["phi"],
                    **rec["arrays"])


def load_point(path) -> dict:
    """A point file as ``dict(arrays, coords, metrics, meta, wall_s, job, options, params)``."""
    with np.load(path, allow_pickle=False) as f:
        m = json.loads(str(f["__meta__"]))
        arrays = {k: f[k] for k in f.files if k not in RESERVED_NAMES}
        coords = {k: f[k] for k in ("theta", "phi")}
    return dict(arrays=arrays, coords=coords, metrics=m["metrics"], meta=m.get("job_meta", {}), wall_s=m["wall_s"],
                job=m["job"], options=m["options"], params=m["params"])


# --------------------------------------------------------------------------------------------------
# executors
# --------------------------------------------------------------------------------------------------
def _run_serial(fn, todo, options, on_done):
    for pt in todo:
        on_done(pt, _call_job(fn, pt.params, options))


def _spawn_can_import_main() -> bool:
    """False where spawned workers could not re-import ``__main__`` (code piped to ``python -``)."""
    main = sys.modules.get("__main__")
    if main is None or getattr(main, "__spec__", None) is not None:
        return True
    path = getattr(main, "__file__", None)
    return path is None or os.path.exists(path)


def _run_processes(fn, todo, options, workers, on_done):
    from concurrent.futures import ProcessPoolExecutor, as_completed

    ex = ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn"))
    try:
        futs = {ex.submit(_call_job, fn, pt.params, options): pt for pt in todo}
        for f in as_completed(futs):
            try:
                out = f.result()
            except Exception as e:  # a worker died (BrokenProcessPool) or the result did not unpickle
                out = dict(ok=False, error=f"{type(e).__name__}: {e}", wall_s=float("nan"))
            on_done(futs[f], out)
    except BaseException:
        ex.shutdown(wait=False, cancel_futures=True)
        raise
    ex.shutdown(wait=True)


def _connect(scheduler):
    """(client, owned) for an address string or an existing ``distributed.Client``."""
    if hasattr(scheduler, "submit"):
        return scheduler, False
    from distributed import Client

    try:
        return Client(str(scheduler), timeout=SCHEDULER_TIMEOUT_S, set_as_default=False), True
    except (OSError, TimeoutError) as e:
        raise ParamError(f"--scheduler {scheduler!r}: cannot reach a Dask scheduler there "
                         f"(within {SCHEDULER_TIMEOUT_S:g} s): {e}") from None


def _run_dask(client, fn, todo, options, on_done):
    from distributed import as_completed

    tag = uuid.uuid4().hex[:8]
    futs = {client.submit(_call_job, fn, pt.params, options, key=f"taichi-gear-sweep-{tag}-{i}", pure=False): pt
            for i, pt in enumerate(todo)}
    try:
        for f in as_completed(list(futs), loop=client.loop):
            try:
                out = f.result()
            except Exception as e:  # worker lost, deserialisation failed
                out = dict(ok=False, error=f"{type(e).__name__}: {e}", wall_s=float("nan"))
            on_done(futs[f], out)
    except BaseException:
        client.cancel(list(futs))
        raise


# --------------------------------------------------------------------------------------------------
# the sweep
# --------------------------------------------------------------------------------------------------
def _say(progress, text):
    if progress:
        print(f"sweep: {text}", file=sys.stderr, flush=True)


def run_sweep(base: GearParams, vary: Mapping, *, job="exact", options=None, out_dir, workers=None,
              scheduler=None, progress=True):
    """Run ``job`` at every point of the Cartesian product of ``vary`` around ``base``; collect an xarray.Dataset.

    Parameters
    ----------
    base : GearParams
        Parameters not varied (and the defaults of the varied ones).
    vary : dict name -> list of float
        Varied parameters of eq. (11) (beta, delta, eps, kappa, lam) and their values; the dataset dims follow
        this order.
    job : str or function
        A name in ``JOBS`` or a module-level function with the job contract (module docstring).
    options : dict or None
        Passed to every job call (JSON-able; e.g. ``{'grid': (64, 32)}`` for 'exact').
    out_dir : path
        Results directory: ``points/<key>.npz`` per point, ``sweep.json``, ``sweep.nc``.
    workers : int or None
        Local worker processes (spawn); None: one per CPU core (at most one per point to compute); 0: run in
        this process. Not together with ``scheduler``. As always with spawn, a script calling this needs the
        ``if __name__ == "__main__":`` guard; code piped to ``python -`` falls back to 0 with a warning.
    scheduler : str or distributed.Client or None
        Dask scheduler address (e.g. 'tcp://127.0.0.1:8786'): each point is a ``client.submit`` task.
    progress : bool
        One line per finished point on stderr.

    Returns
    -------
    xarray.Dataset
        dims (varied names..., theta, phi). Data: pdf_mean (..., theta, phi), marg_theta (..., theta),
        marg_phi (..., phi), one variable per metric (float, or string for string metrics), status ('ok' or
        'failed: ...'), wall_s, job_meta (JSON string). Coords: the varied values; theta_nodes (..., theta) and
        phi_nodes (..., phi), the grid of each point; and 1-D theta, phi when all points share one grid.
        Attrs: job, options (JSON), base_params (JSON), varied, base_<name>, n_points, n_computed, n_reused,
        n_failed, package_version, created. Failed points are NaN and raise a warning.

    Raises
    ------
    ParamError
        Before any work: bad ``vary``, an invalid point, a point the job refuses (``JOB_CHECKS``), bad
        ``workers``/``scheduler``/``options``, or an ``out_dir`` holding points of other job/options.
    """
    if not isinstance(base, GearParams):
        raise ParamError(f"base must be a GearParams, got {type(base).__name__}")
    job_name, fn = _resolve_job(job)
    vary = validate_vary(vary)
    options = _canon_options(options)
    points = sweep_points(base, vary)
    check = JOB_CHECKS.get(job_name)
    if check is not None:
        for pt in points:
            try:
                check(pt.params, dict(options))
            except ParamError as e:
                raise ParamError(f"point {pt.label}: {e}") from None
    if workers is not None:
        if isinstance(workers, bool) or not isinstance(workers, (int, np.integer)) or workers < 0:
            raise ParamError(f"--workers {workers!r} must be an integer >= 0 (0: run in this process)")
        if scheduler is not None:
            raise ParamError("give --workers (local processes) or --scheduler (Dask), not both")
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise ParamError(f"--out {str(out)!r} exists and is not a directory")

    # finished points from an earlier run: reuse when job and options agree, refuse to mix otherwise
    records, status = {}, {}
    for pt in points:
        path = _point_path(out, pt)
        if not path.exists():
            continue
        try:
            rec = load_point(path)
        except Exception as e:  # unreadable (should not happen: writes are atomic) -> compute again
            warnings.warn(f"sweep: point file {path} is unreadable ({e}); computing the point again", stacklevel=2)
            continue
        if rec["job"] != job_name or rec["options"] != options:
            raise ParamError(f"--out {str(out)!r} holds point {pt.label} of job {rec['job']!r} with options "
                             f"{_dumps(rec['options'])}, not job {job_name!r} with {_dumps(options)}; "
                             f"use another --out or delete it")
        records[pt.index], status[pt.index] = rec, "ok"
        q, why = result_status(rec.get("meta"))
        if q != "ok":
            _say(progress, f"reused {pt.label}: {q}" + (f" ({why})" if why else ""))
    todo = [pt for pt in points if pt.index not in records]
    n_reused = len(records)

    client, owned = (None, False)
    if todo and scheduler is not None:
        client, owned = _connect(scheduler)
    if todo and workers is None and scheduler is None:
        workers = max(1, min(os.cpu_count() or 1, len(todo)))
    if todo and workers and not _spawn_can_import_main():
        warnings.warn("sweep: worker processes cannot import this __main__ (not a file); running in this "
                      "process (workers=0)", RuntimeWarning, stacklevel=2)
        workers = 0

    (out / POINTS_DIR).mkdir(parents=True, exist_ok=True)
    config = dict(base=base.to_dict(), vary={k: list(v) for k, v in vary.items()}, job=job_name, options=options,
                  package_version=version())
    tmp = out / (CONFIG_FILE + ".tmp")
    tmp.write_text(_dumps(config, indent=2))
    os.replace(tmp, out / CONFIG_FILE)

    where = (f"Dask scheduler {scheduler}" if client is not None
             else "this process" if workers == 0 else f"{workers} local processes")
    _say(progress, f"{len(points)} points, {n_reused} already done, computing {len(todo)}"
                   + (f" on {where}" if todo else ""))
    n_done = [0]
    failures = []

    def on_done(pt, out_):
        n_done[0] += 1
        if out_["ok"]:
            try:
                rec = _checked(out_["result"])
                rec["wall_s"] = float(out_["wall_s"])
                _save_point(_point_path(out, pt), pt, job_name, options, rec)
                records[pt.index], status[pt.index] = rec, "ok"
            except Exception as e:  # off-contract result: a bug in the job; reported like a failure
                out_ = dict(ok=False, error=f"{type(e).__name__}: {e}", wall_s=out_["wall_s"])
        if not out_["ok"]:
            status[pt.index] = f"failed: {out_['error']}"
            failures.append((pt, out_))
        shown = status[pt.index]
        if out_["ok"]:
            q, why = result_status(records[pt.index].get("meta"))
            shown = q + (f" ({why})" if why else "")
        _say(progress, f"[{n_done[0]}/{len(todo)}] {pt.label}: {shown} ({out_['wall_s']:.2f} s)")

    try:
        if todo:
            if client is not None:
                _run_dask(client, fn, todo, options, on_done)
            elif workers == 0:
                _run_serial(fn, todo, options, on_done)
            else:
                _run_processes(fn, todo, options, workers, on_done)
    finally:
        if owned:
            client.close()

    for pt, o in failures:
        warnings.warn(f"sweep: point {pt.label} failed: {o['error']}" + (f"\n{o['traceback']}" if "traceback" in o
                                                                          else ""), RuntimeWarning, stacklevel=2)
    ds = _assemble(base, vary, job_name, options, points, records, status)
    ds.attrs.update(n_computed=len(todo) - len(failures), n_reused=n_reused, n_failed=len(failures))
    path = out / DATASET_FILE
    tmp = out / (DATASET_FILE + ".tmp")
    ds.to_netcdf(tmp, engine=NC_ENGINE)
    os.replace(tmp, path)
    _say(progress, f"wrote {path}")
    return ds


def _assemble(base, vary, job_name, options, points, records, status):
    """One labelled Dataset from the per-point records (see ``run_sweep`` for the layout)."""
    import xarray as xr

    names = list(vary)
    shape = tuple(len(v) for v in vary.values())
    ok = [pt for pt in points if pt.index in records]
    if not ok:
        first = next(iter(status.values()), "no point")
        raise RuntimeError(f"sweep: all {len(points)} points failed; first: {first}")
    r0 = records[ok[0].index]
    nth, nph = r0["coords"]["theta"].shape[0], r0["coords"]["phi"].shape[0]
    for pt in ok:
        c = records[pt.index]["coords"]
        if (c["theta"].shape[0], c["phi"].shape[0]) != (nth, nph):
            raise RuntimeError(f"sweep: point {pt.label} has a {c['theta'].shape[0]}x{c['phi'].shape[0]} grid, "
                               f"point {ok[0].label} {nth}x{nph}; one grid size per sweep")
    size = {"theta": nth, "phi": nph}

    data = {k: np.full(shape + tuple(size[d] for d in dims), np.nan) for k, dims in ARRAY_DIMS.items()}
    nodes = {d: np.full(shape + (size[d],), np.nan) for d in ("theta", "phi")}
    metric_names = list(dict.fromkeys(k for pt in ok for k in records[pt.index]["metrics"]))
    is_str = {k: any(isinstance(records[pt.index]["metrics"].get(k), str) for pt in ok) for k in metric_names}
    metrics = {k: np.full(shape, "", dtype=object) if is_str[k] else np.full(shape, np.nan) for k in metric_names}
    stat = np.full(shape, "", dtype=object)
    rstat = np.full(shape, "", dtype=object)
    rwhy = np.full(shape, "", dtype=object)
    wall = np.full(shape, np.nan)
    jmeta = np.full(shape, "", dtype=object)
    for pt in points:
        stat[pt.index] = status.get(pt.index, "not run")
        rec = records.get(pt.index)
        if rec is None:
            continue
        for k in ARRAY_DIMS:
            data[k][pt.index] = rec["arrays"][k]
        for d in ("theta", "phi"):
            nodes[d][pt.index] = rec["coords"][d]
        for k in metric_names:
            v = rec["metrics"].get(k)
            if v is not None:
                metrics[k][pt.index] = str(v) if is_str[k] else float(v)
        wall[pt.index] = rec["wall_s"]
        jmeta[pt.index] = _dumps(rec["meta"])
        rstat[pt.index], rwhy[pt.index] = result_status(rec["meta"])

    coords = {n: (n, np.asarray(vary[n], dtype=np.float64)) for n in names}
    coords["theta_nodes"] = (names + ["theta"], nodes["theta"], dict(long_name="Θ nodes of each point's grid"))
    coords["phi_nodes"] = (names + ["phi"], nodes["phi"], dict(long_name="Φ = dΘ/dt nodes of each point's grid"))
    if len(ok) == len(points) and all(np.array_equal(records[pt.index]["coords"]["theta"], r0["coords"]["theta"])
                                      and np.array_equal(records[pt.index]["coords"]["phi"], r0["coords"]["phi"])
                                      for pt in ok):
        coords["theta"] = ("theta", r0["coords"]["theta"], dict(long_name="Θ (common grid)"))
        coords["phi"] = ("phi", r0["coords"]["phi"], dict(long_name="Φ = dΘ/dt (common grid)"))
    dvars = {
        "pdf_mean": (names + ["theta", "phi"], data["pdf_mean"],
                     dict(long_name="stationary / period-averaged joint PDF p(Θ, Φ), normalised on the grid")),
        "marg_theta": (names + ["theta"], data["marg_theta"], dict(long_name="marginal PDF p(Θ)")),
        "marg_phi": (names + ["phi"], data["marg_phi"], dict(long_name="marginal PDF p(Φ)")),
    }
    for k in metric_names:
        dvars[k] = (names, metrics[k], dict(long_name=f"metric {k} of job {job_name}"))
    dvars["status"] = (names, stat, dict(long_name="'ok' or 'failed: <error>'"))
    dvars["result_status"] = (names, rstat, dict(long_name="trust in the point's result: 'ok', 'warning' or "
                                                          "'unreliable' ('' for a failed point)"))
    dvars["result_reason"] = (names, rwhy, dict(long_name="why a point's result is not 'ok'"))
    dvars["wall_s"] = (names, wall, dict(long_name="wall time of the job call", units="s"))
    dvars["job_meta"] = (names, jmeta, dict(long_name="job metadata (JSON)"))
    attrs = dict(title="taichi_gear parameter sweep", job=job_name, options=_dumps(options),
                 base_params=_dumps(base.to_dict()), varied=",".join(names), metrics=",".join(metric_names),
                 n_points=len(points), package_version=version(),
                 created=datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"))
    attrs.update({f"base_{n}": getattr(base, n) for n in PARAM_NAMES})
    return xr.Dataset(dvars, coords=coords, attrs=attrs)


def load_sweep(path):
    """The Dataset of ``out_dir/sweep.nc`` (or a path to the .nc), loaded into memory and the file closed."""
    import xarray as xr

    path = Path(path)
    nc = path / DATASET_FILE if path.is_dir() else path
    if not nc.exists():
        raise FileNotFoundError(f"no {DATASET_FILE} at {path}")
    with xr.open_dataset(nc, engine=NC_ENGINE) as ds:
        return ds.load()


# --------------------------------------------------------------------------------------------------
# reporting
# --------------------------------------------------------------------------------------------------
def _metric_names(ds):
    return [k for k in ds.attrs.get("metrics", "").split(",") if k and k in ds]


def metrics_table(ds) -> str:
    """A plain-text table: one row per point, the varied values, every metric and the status."""
    names = ds.attrs["varied"].split(",")
    metrics = _metric_names(ds)
    has_q = "result_status" in ds
    head = names + metrics + ["status"]
    rows = []
    for index in itertools.product(*(range(ds.sizes[n]) for n in names)):
        sel = dict(zip(names, index))
        row = [f"{float(ds[n][i]):.4g}" for n, i in sel.items()]
        for k in metrics:
            v = ds[k].isel(sel).item()
            row.append(v if isinstance(v, str) else f"{v:.4g}")
        st = str(ds["status"].isel(sel).item())
        q = str(ds["result_status"].isel(sel).item()) if has_q else ""
        row.append(q if st == "ok" and q else st)
        rows.append(row)
    width = [max(len(h), *(len(r[j]) for r in rows)) for j, h in enumerate(head)]
    fmt = lambda r: "  ".join(c.rjust(w) if j < len(head) - 1 else c for j, (c, w) in enumerate(zip(r, width)))  # noqa
    return "\n".join([fmt(head), fmt(["-" * w for w in width])] + [fmt(r) for r in rows])


def _edges(v, log):
    """Cell edges around sorted centres ``v`` (geometric midpoints on a log axis)."""
    x = np.log10(v) if log else np.asarray(v, dtype=float)
    if len(x) == 1:
        half = 0.5 if log else (0.5 * abs(x[0]) if x[0] != 0 else 0.5)
        e = np.array([x[0] - half, x[0] + half])
    else:
        mid = 0.5 * (x[1:] + x[:-1])
        e = np.concatenate([[x[0] - (mid[0] - x[0])], mid, [x[-1] + (x[-1] - mid[-1])]])
    return 10.0**e if log else e


def _spans_decades(v, span=LOG_AXIS_SPAN):
    v = np.asarray(v, dtype=float)
    v = v[np.isfinite(v)]
    return v.size > 0 and bool(np.all(v > 0)) and v.max() / v.min() >= span * (1 - 1e-9)  # 3e-4/3e-5 < 10


def plot_map(ds, x="delta", y="eps", metric="mass_upper", path=None, *, overlay=None, select=None, log_x=None,
             log_y=None, log_color=None, fmt=".3g", cmap="viridis", title=None, figsize=(6.4, 4.8), dpi=120):
    """Heat map of a numeric metric over two varied parameters, the value written in each cell.

    Parameters
    ----------
    ds : xarray.Dataset
        A sweep dataset (``run_sweep`` / ``load_sweep``).
    x, y : str
        Varied parameters on the horizontal and vertical axis.
    metric : str
        A numeric data variable with dims including x and y (e.g. 'mass_upper', 'impacts_upper').
    path : path or None
        Where to save the figure (PNG by extension); None: only return it.
    overlay : str, xarray.DataArray, dict or array, optional
        A string per point, written under the value: the name of a string variable of ``ds`` (e.g. 'regime'),
        a DataArray over (x, y), a dict {(x value, y value): text}, or an array shaped (len(ds[x]), len(ds[y]))
        in the dataset's order (e.g. the deterministic orbit class 'P(1,1,0)').
    select : dict, optional
        Values of the other varied parameters (``ds.sel``); dims of size 1 are dropped without it.
    log_x, log_y, log_color : bool or None
        Logarithmic axis / colour scale; None: when the values are positive and max/min >= LOG_AXIS_SPAN.

    Returns
    -------
    matplotlib.figure.Figure
    """
    import matplotlib
    import xarray as xr
    from matplotlib.colors import LogNorm, Normalize
    from matplotlib.figure import Figure

    for name in (x, y):
        if name not in ds.dims or name in ("theta", "phi"):
            raise ParamError(f"plot_map: {name!r} is not a varied parameter of the sweep; "
                             f"varied: {ds.attrs.get('varied', '')}")
    if x == y:
        raise ParamError("plot_map: x and y must be different parameters")
    if metric not in ds.data_vars or ds[metric].dtype.kind not in "fiu":
        numeric = [k for k in ds.data_vars if ds[k].dtype.kind in "fiu" and set(ds[k].dims) <= set(ds.attrs.get(
            "varied", "").split(","))]
        raise ParamError(f"plot_map: metric {metric!r} is not a numeric variable; numeric: {', '.join(numeric)}")
    # the overlay as a DataArray over the dataset's own (unsorted) coordinates
    ov = None
    if overlay is not None:
        if isinstance(overlay, str):
            if overlay not in ds:
                raise ParamError(f"plot_map: overlay variable {overlay!r} is not in the dataset")
            ov = ds[overlay]
        elif isinstance(overlay, xr.DataArray):
            ov = overlay
        elif isinstance(overlay, Mapping):
            arr = np.full((ds.sizes[x], ds.sizes[y]), "", dtype=object)
            xs, ys = [float(v) for v in ds[x].values], [float(v) for v in ds[y].values]
            for (xv, yv), text in overlay.items():
                try:
                    arr[xs.index(float(xv)), ys.index(float(yv))] = str(text)
                except ValueError:
                    raise ParamError(f"plot_map: overlay point ({xv}, {yv}) is not a sweep point") from None
            ov = xr.DataArray(arr, dims=(x, y), coords={x: ds[x], y: ds[y]})
        else:
            arr = np.asarray(overlay, dtype=object)
            if arr.shape != (ds.sizes[x], ds.sizes[y]):
                raise ParamError(f"plot_map: overlay shape {arr.shape} != ({ds.sizes[x]}, {ds.sizes[y]}) ({x}, {y})")
            ov = xr.DataArray(arr, dims=(x, y), coords={x: ds[x], y: ds[y]})

    def reduce(da):
        if select:
            da = da.sel({k: v for k, v in select.items() if k in da.dims})
        extra = [d for d in da.dims if d not in (x, y)]
        for d in extra:
            if da.sizes[d] != 1:
                raise ParamError(f"plot_map: parameter {d!r} has {da.sizes[d]} values; choose one with select=")
        if extra:
            da = da.squeeze(extra, drop=True)
        return da.sortby([x, y]).transpose(y, x)

    z = reduce(ds[metric])
    xv, yv = z[x].values.astype(float), z[y].values.astype(float)
    lx = _spans_decades(xv) if log_x is None else bool(log_x)
    ly = _spans_decades(yv) if log_y is None else bool(log_y)
    zz = z.values.astype(float)
    lc = _spans_decades(zz, LOG_COLOR_SPAN) if log_color is None else bool(log_color)
    finite = zz[np.isfinite(zz)]
    if lc:
        norm = LogNorm(vmin=finite.min(), vmax=finite.max())
    else:
        lo, hi = (finite.min(), finite.max()) if finite.size else (0.0, 1.0)
        norm = Normalize(vmin=lo, vmax=hi if hi > lo else lo + (abs(lo) or 1.0))
    fig = Figure(figsize=figsize, dpi=dpi, layout="constrained")
    ax = fig.add_subplot()
    cm = matplotlib.colormaps[cmap].with_extremes(bad="0.8")  # failed points grey
    mesh = ax.pcolormesh(_edges(xv, lx), _edges(yv, ly), np.ma.masked_invalid(zz), cmap=cm, norm=norm,
                         shading="flat")
    ax.set_xscale("log" if lx else "linear")
    ax.set_yscale("log" if ly else "linear")
    ov_text = reduce(ov).values if ov is not None else None
    for j, yc in enumerate(yv):
        for i, xc in enumerate(xv):
            v = zz[j, i]
            text = format(v, fmt) if np.isfinite(v) else "n/a"
            if ov_text is not None and str(ov_text[j, i]):
                text += "\n" + str(ov_text[j, i])
            r, g, b, _ = cm(norm(v)) if np.isfinite(v) else (0.8, 0.8, 0.8, 1)
            dark = 0.299 * r + 0.587 * g + 0.114 * b < 0.5
            ax.text(xc, yc, text, ha="center", va="center", fontsize=8, color="white" if dark else "black")
    if "result_status" in ds:   # points whose result is not 'ok': hatched, and said in the cell
        from matplotlib.patches import Rectangle
        q = reduce(ds["result_status"]).values
        ex, ey = _edges(xv, lx), _edges(yv, ly)
        marked = set()
        for j in range(len(yv)):
            for i in range(len(xv)):
                if str(q[j, i]) in ("warning", "unreliable"):
                    col = "red" if q[j, i] == "unreliable" else "orange"
                    ax.add_patch(Rectangle((ex[i], ey[j]), ex[i + 1] - ex[i], ey[j + 1] - ey[j], fill=False,
                                           hatch="//", edgecolor=col, lw=0.0,
                                           label=None if q[j, i] in marked else f"result {q[j, i]}"))
                    ax.text(xv[i], yv[j], f"\n\n\n{q[j, i]}", ha="center", va="center", fontsize=6, color=col)
                    marked.add(str(q[j, i]))
        if marked:
            ax.legend(loc="upper left", bbox_to_anchor=(0, -0.12), fontsize=7, ncol=2, frameon=False)
    ax.set_xticks(xv, [f"{v:.3g}" for v in xv])
    ax.set_yticks(yv, [f"{v:.3g}" for v in yv])
    ax.minorticks_off()
    ax.set_xlabel(AXIS_LABELS.get(x, x))
    ax.set_ylabel(AXIS_LABELS.get(y, y))
    fig.colorbar(mesh, ax=ax, label=metric)
    ax.set_title(title if title is not None else f"{metric} (job {ds.attrs.get('job', '?')})", fontsize=10)
    if path is not None:
        fig.savefig(path)
    return fig


def plot_line(ds, x, metric="mass_upper", path=None, *, select=None, log_x=None, title=None, figsize=(6.4, 4.2),
              dpi=120):
    """A numeric metric against one varied parameter (the ``--map`` of a sweep with a single ``--vary``).

    Points whose result is not 'ok' (``result_status``) are drawn as red (unreliable) or orange (warning)
    crosses and named in the legend; failed points are left out.
    """
    from matplotlib.figure import Figure

    if x not in ds.dims or x in ("theta", "phi"):
        raise ParamError(f"plot_line: {x!r} is not a varied parameter of the sweep; varied: {ds.attrs.get('varied', '')}")
    if metric not in ds.data_vars or ds[metric].dtype.kind not in "fiu":
        raise ParamError(f"plot_line: metric {metric!r} is not a numeric variable of the sweep")

    def reduce(da):
        if select:
            da = da.sel({k: v for k, v in select.items() if k in da.dims})
        extra = [d for d in da.dims if d != x]
        for d in extra:
            if da.sizes[d] != 1:
                raise ParamError(f"plot_line: parameter {d!r} has {da.sizes[d]} values; choose one with select=")
        return (da.squeeze(extra, drop=True) if extra else da).sortby(x)

    z = reduce(ds[metric])
    xv, zz = z[x].values.astype(float), z.values.astype(float)
    q = reduce(ds["result_status"]).values if "result_status" in ds else np.full(len(xv), "ok", dtype=object)
    fig = Figure(figsize=figsize, dpi=dpi, layout="constrained")
    ax = fig.add_subplot()
    ax.plot(xv, zz, "o-", color="C0", label=metric)
    for st, col in (("warning", "orange"), ("unreliable", "red")):
        sel = np.array([str(v) == st for v in q])
        if sel.any():
            ax.plot(xv[sel], zz[sel], "x", color=col, ms=12, mew=2, label=f"result {st}")
    if log_x if log_x is not None else _spans_decades(xv):
        ax.set_xscale("log")
    ax.set_xlabel(AXIS_LABELS.get(x, x))
    ax.set_ylabel(metric)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(title if title is not None else f"{metric} (job {ds.attrs.get('job', '?')})", fontsize=10)
    if path is not None:
        fig.savefig(path)
    return fig
