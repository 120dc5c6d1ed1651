"""``run_sweep``: validate, run the missing points with an executor, checkpoint per point, assemble.
"""
from __future__ import annotations
import os
import sys
import warnings
from collections.abc import Mapping
from pathlib import Path
import numpy as np
from taichi_gear.io import atomic_write_text, temp_path, version
from taichi_gear.params import GearParams, ParamError
from taichi_gear.progress import ItemProgress, resolve
from taichi_gear.sweep.continuation import Chains, independent
from taichi_gear.sweep.config import CONFIG_FILE, DATASET_FILE, NC_ENGINE, POINTS_DIR
from taichi_gear.sweep.dataset import (assemble_dataset, checked_result, point_path, save_point, load_point,
                                       result_status)
from taichi_gear.sweep.executors import (check_scheduler_address, connect, run_dask, run_processes, run_serial,
                                         spawn_can_import_main)
from taichi_gear.sweep.jobs import JOB_CHECKS
from taichi_gear.sweep.points import canon_options, canon_dumps, resolve_job, sweep_points, validate_vary


# --------------------------------------------------------------------------------------------------
# the sweep
# --------------------------------------------------------------------------------------------------
CONTINUED_JOBS = ()   # jobs whose points start from their neighbour's by default: none, measured to save nothing
#                       overall (docs/numerics.md, "Continuation along a map")
def _say(progress, text):
    if progress and progress != "none":
        print(f"sweep: {text}", file=sys.stderr, flush=True)


def run_sweep(base: GearParams, vary: Mapping, *, job="exact", options=None, out_dir, workers=None,
              scheduler=None, progress=True, reuse_older=False, continuation=None):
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
    progress : bool or {'bar', 'lines', 'none', 'auto'}
        One line per finished point on stderr, or a tqdm bar over the points (``taichi_gear.progress``); True is
        'auto' (a bar on a terminal, else lines), False 'none'.
    reuse_older : bool
        Reuse finished points that another version of taichi_gear computed (default: they are computed again, and
        each such point is said on stderr).
    continuation : bool or None
        Solve the points of each chain (along the last varied axis) in order, each started from its
        neighbour's stationary PDF (``sweep.continuation``); None: off (``CONTINUED_JOBS``). The chains run in
        parallel. A stationary solve takes the neighbour's PDF only where it is forced on a given box, and
        ``scripts/bench_continuation.py`` measured no saving there overall (1.5% fewer operator periods at one
        point, 3x more at the next).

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
    progress = resolve(progress)
    job_name, fn = resolve_job(job)
    vary = validate_vary(vary)
    options = canon_options(options)
    points = sweep_points(base, vary)
    _check_points(job_name, points, options)
    out = _check_run_args(workers, scheduler, out_dir)
    records, status = _reuse_finished(points, out, job_name, options, reuse_older, progress)
    todo = [pt for pt in points if pt.index not in records]
    client, owned, workers = _executor(todo, workers, scheduler)
    _write_config(out, base, vary, job_name, options)
    where = (f"Dask scheduler {scheduler}" if client is not None
             else "this process" if workers == 0 else f"{workers} local processes")
    _say(progress, f"{len(points)} points, {len(records)} already done, computing {len(todo)}"
                   + (f" on {where}" if todo else ""))
    if continuation is None:
        continuation = job_name in CONTINUED_JOBS
    plan = Chains(points, todo, records, options) if continuation else None
    col = _Collector(out, job_name, options, records, status, plan, ItemProgress("sweep", len(todo), progress))
    try:
        if todo:
            calls = plan.first() if plan else independent(todo, options)
            if client is not None:
                run_dask(client, fn, calls, col.on_done)
            elif workers == 0:
                run_serial(fn, calls, col.on_done)
            else:
                run_processes(fn, calls, workers, col.on_done)
    finally:
        col.items.close()
        if owned:
            client.close()
    for pt, o in col.failures:
        warnings.warn(f"sweep: point {pt.label} failed: {o['error']}" + (f"\n{o['traceback']}" if "traceback" in o
                                                                          else ""), RuntimeWarning, stacklevel=2)
    ds = assemble_dataset(base, vary, job_name, options, points, records, status)
    ds.attrs.update(n_computed=len(todo) - len(col.failures), n_reused=len(points) - len(todo),
                    n_failed=len(col.failures))
    path = _write_dataset(ds, out)
    _say(progress, f"wrote {path}")
    return ds


def _check_points(job_name, points, options) -> None:
    """Every point through its job's check (``JOB_CHECKS``) before any work: a ParamError names the point."""
    check = JOB_CHECKS.get(job_name)
    if check is None:
        return
    for pt in points:
        try:
            check(pt.params, dict(options))
        except ParamError as e:
            raise ParamError(f"point {pt.label}: {e}") from None


def _check_run_args(workers, scheduler, out_dir) -> Path:
    """``workers``, ``scheduler`` and ``out_dir`` checked before any work; returns the output Path."""
    if workers is not None:
        if isinstance(workers, bool) or not isinstance(workers, (int, np.integer)) or workers < 0:
            raise ParamError(f"`workers` = {workers!r} must be an integer >= 0 (0: run in this process)")
        if scheduler is not None:
            raise ParamError("give `workers` (local processes) or `scheduler` (Dask), not both")
    if scheduler is not None and not hasattr(scheduler, "submit"):
        check_scheduler_address(scheduler)
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise ParamError(f"`out` = {str(out)!r} exists and is not a directory")
    return out


def _reuse_finished(points, out: Path, job_name, options, reuse_older, progress):
    """(records, status) of the finished points of an earlier run in ``out``: reused when job and options agree
    (and the package version, unless ``reuse_older``), refused (ParamError) when they mix other settings."""
    records, status = {}, {}
    for pt in points:
        path = point_path(out, pt)
        if not path.exists():
            continue
        try:
            rec = load_point(path)
        except Exception as e:  # unreadable (should not happen: writes are atomic) -> compute again
            warnings.warn(f"sweep: point file {path} is unreadable ({e}); computing the point again", stacklevel=3)
            continue
        if rec.get("package_version") != version() and not reuse_older:
            _say(progress, f"recomputing {pt.label}: computed by taichi_gear {rec.get('package_version') or '(unknown)'}"
                           f", this is {version()} (reuse_older / --reuse-older keeps such points)")
            continue
        if rec["job"] != job_name or rec["options"] != options:
            raise ParamError(f"`out` = {str(out)!r} holds point {pt.label} of job {rec['job']!r} with options "
                             f"{canon_dumps(rec['options'])}, not job {job_name!r} with {canon_dumps(options)}; "
                             f"use another --out or delete it")
        records[pt.index], status[pt.index] = rec, "ok"
        q, why = result_status(rec.get("meta"))
        if q != "ok":
            _say(progress, f"reused {pt.label}: {q}" + (f" ({why})" if why else ""))
    return records, status


def _executor(todo, workers, scheduler):
    """(Dask client or None, whether this run owns it, local workers) for the points to compute."""
    client, owned = (None, False)
    if todo and scheduler is not None:
        client, owned = connect(scheduler)
    if todo and workers is None and scheduler is None:
        workers = max(1, min(os.cpu_count() or 1, len(todo)))
    if todo and workers and not spawn_can_import_main():
        warnings.warn("sweep: worker processes cannot import this __main__ (not a file); running in this "
                      "process (workers=0)", RuntimeWarning, stacklevel=3)
        workers = 0
    return client, owned, workers


def _write_config(out: Path, base, vary, job_name, options) -> None:
    (out / POINTS_DIR).mkdir(parents=True, exist_ok=True)
    config = dict(base=base.to_dict(), vary={k: list(v) for k, v in vary.items()}, job=job_name, options=options,
                  package_version=version())
    atomic_write_text(out / CONFIG_FILE, canon_dumps(config, indent=2))


def _write_dataset(ds, out: Path) -> Path:
    """The dataset to ``out/DATASET_FILE`` through a temporary file (never half written)."""
    path = out / DATASET_FILE
    tmp = temp_path(path)
    try:
        ds.to_netcdf(tmp, engine=NC_ENGINE)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path


class _Collector:
    """What happens when a point finishes: its record checked and saved (an off-contract result counts as a failure),
    its line of progress, and the calls that follow it in its chain (continuation)."""

    def __init__(self, out, job_name, options, records, status, plan, items):
        self.out, self.job_name, self.options = out, job_name, options
        self.records, self.status, self.plan, self.items = records, status, plan, items
        self.failures = []

    def on_done(self, pt, out_):
        self.finished(pt, out_)
        if self.plan is None:
            return []
        ok = self.status.get(pt.index) == "ok"
        return self.plan.after(pt, self.records.get(pt.index) if ok else None)

    def finished(self, pt, out_):
        if out_["ok"]:
            try:
                rec = checked_result(out_["result"])
                rec["wall_s"] = float(out_["wall_s"])
                save_point(point_path(self.out, pt), pt, self.job_name, self.options, rec)
                self.records[pt.index], self.status[pt.index] = rec, "ok"
            except Exception as e:  # off-contract result: a bug in the job; reported like a failure
                out_ = dict(ok=False, error=f"{type(e).__name__}: {e}", wall_s=out_["wall_s"])
        if not out_["ok"]:
            self.status[pt.index] = f"failed: {out_['error']}"
            self.failures.append((pt, out_))
        shown = self.status[pt.index]
        if out_["ok"]:
            q, why = result_status(self.records[pt.index].get("meta"))
            shown = q + (f" ({why})" if why else "")
        self.items.item(f"{pt.label}: {shown} ({out_['wall_s']:.2f} s)")
