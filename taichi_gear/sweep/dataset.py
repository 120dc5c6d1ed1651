"""Per-point result files and the collected xarray dataset (netCDF) of a sweep.
"""
from __future__ import annotations

import datetime
import itertools
import json
import time
import traceback
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from taichi_gear.io import atomic_save_npz, version
from taichi_gear.params import PARAM_NAMES, GearParams
from taichi_gear.sweep.config import ARRAY_DIMS, DATASET_FILE, NC_ENGINE, POINTS_DIR, RESERVED_NAMES
from taichi_gear.sweep.points import SweepPoint, canon_dumps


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
# running one point (in a worker) and checking its result (in the client)
# --------------------------------------------------------------------------------------------------
def call_job(fn, params: GearParams, options: dict) -> dict:
    """Run ``fn(params, options)`` in a worker; never raises, so no exception has to be pickled back."""
    t0 = time.perf_counter()
    try:
        res = fn(params, dict(options))
        return dict(ok=True, result=res, wall_s=time.perf_counter() - t0)
    except Exception as e:  # reported per point, the sweep goes on
        return dict(ok=False, error=f"{type(e).__name__}: {e}", traceback=traceback.format_exc(),
                    wall_s=time.perf_counter() - t0)


def checked_result(res) -> dict:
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
    meta = json.loads(canon_dumps(dict(res.get("meta") or {})))
    return dict(arrays=arrays, coords=coords, metrics=metrics, meta=meta)


def point_path(out: Path, pt: SweepPoint) -> Path:
    return out / POINTS_DIR / f"{pt.key}.npz"


def save_point(path: Path, pt: SweepPoint, job_name: str, options: dict, rec: dict) -> None:
    meta = dict(key=pt.key, params=pt.params.to_dict(), values=pt.values, job=job_name, options=options,
                metrics=rec["metrics"], job_meta=rec["meta"], wall_s=rec["wall_s"],
                array_names=sorted(rec["arrays"]), package_version=version(),
                finished=datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"))
    # sort_keys=False keeps the job's metric order for the dataset and the table
    atomic_save_npz(path, __meta__=np.array(canon_dumps(meta, sort_keys=False)), theta=rec["coords"]["theta"],
                    phi=rec["coords"]["phi"],
                    **rec["arrays"])


def load_point(path) -> dict:
    """A point file as ``dict(arrays, coords, metrics, meta, wall_s, job, options, params)``."""
    with np.load(path, allow_pickle=False) as f:
        m = json.loads(str(f["__meta__"]))
        arrays = {k: f[k] for k in f.files if k not in RESERVED_NAMES}
        coords = {k: f[k] for k in ("theta", "phi")}
    return dict(arrays=arrays, coords=coords, metrics=m["metrics"], meta=m.get("job_meta", {}), wall_s=m["wall_s"],
                job=m["job"], options=m["options"], params=m["params"], package_version=m.get("package_version"))


def assemble_dataset(base, vary, job_name, options, points, records, status):
    """One labelled Dataset from the per-point records (see ``run_sweep`` for the layout)."""
    import xarray as xr  # lazy: xarray (~0.7 s)

    names = list(vary)
    shape = tuple(len(v) for v in vary.values())
    ok = [pt for pt in points if pt.index in records]
    if not ok:
        first = next(iter(status.values()), "no point")
        raise RuntimeError(f"sweep: all {len(points)} points failed; first: {first}")
    r0 = records[ok[0].index]
    # each point may have its own grid (the stationary job sizes it from the point's physics): the theta and phi
    # dims are the largest, a smaller point's arrays and nodes are padded with NaN
    size = {d: max(records[pt.index]["coords"][d].shape[0] for pt in ok) for d in ("theta", "phi")}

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
        for k, dims in ARRAY_DIMS.items():
            a = np.asarray(rec["arrays"][k])
            data[k][pt.index][tuple(slice(0, n) for n in a.shape)] = a
        for d in ("theta", "phi"):
            nodes[d][pt.index][:rec["coords"][d].shape[0]] = rec["coords"][d]
        for k in metric_names:
            v = rec["metrics"].get(k)
            if v is not None:
                metrics[k][pt.index] = str(v) if is_str[k] else float(v)
        wall[pt.index] = rec["wall_s"]
        jmeta[pt.index] = canon_dumps(rec["meta"])
        rstat[pt.index], rwhy[pt.index] = result_status(rec["meta"])

    coords = {n: (n, np.asarray(vary[n], dtype=np.float64)) for n in names}
    coords["theta_nodes"] = (names + ["theta"], nodes["theta"],
                             dict(long_name="Θ nodes of each point's grid (NaN past its size)"))
    coords["phi_nodes"] = (names + ["phi"], nodes["phi"],
                           dict(long_name="Φ = dΘ/dt nodes of each point's grid (NaN past its size)"))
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
    attrs = dict(title="taichi_gear parameter sweep", job=job_name, options=canon_dumps(options),
                 base_params=canon_dumps(base.to_dict()), varied=",".join(names), metrics=",".join(metric_names),
                 n_points=len(points), package_version=version(),
                 created=datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"))
    attrs.update({f"base_{n}": getattr(base, n) for n in PARAM_NAMES})
    return xr.Dataset(dvars, coords=coords, attrs=attrs)


def load_sweep(path):
    """The Dataset of ``out_dir/sweep.nc`` (or a path to the .nc), loaded into memory and the file closed."""
    import xarray as xr  # lazy: xarray (~0.7 s)

    path = Path(path)
    nc = path / DATASET_FILE if path.is_dir() else path
    if not nc.exists():
        raise FileNotFoundError(f"no {DATASET_FILE} at {path}")
    with xr.open_dataset(nc, engine=NC_ENGINE) as ds:
        return ds.load()


# --------------------------------------------------------------------------------------------------
# reporting
# --------------------------------------------------------------------------------------------------
def job_seconds(ds) -> float:
    """The job time of a sweep's points in s: the sum of each job call's wall time (``wall_s``), which holds the PI
    solve and the Monte Carlo stand-in after it (``standin_wall_s`` is the stand-in's part of it, not added again)."""
    return float(np.nansum(ds["wall_s"].values.astype(float)))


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
