"""Parameter sweeps that scale out : one JOB per point of a Cartesian parameter grid.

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

  points/<key>.npz  one finished point (``io.atomic_save_npz``; readable with ``io.read_result``):
            the job's arrays, ``theta``, ``phi`` and ``__meta__`` (JSON: params, job, options,
            metrics, job meta, wall time). ``key`` spells all five parameter values.
  sweep.json     the sweep's settings (for people; the point files are the ground truth)
  sweep.nc      the collected ``xarray.Dataset`` (netCDF3, scipy engine)

Points are written as they finish, so a crash loses only the points in flight; a rerun with the same
settings reuses every finished point and computes only the rest. A point whose job raised is reported
(status variable, a warning), not written, and so retried by the next run.

Execution: local worker processes (``ProcessPoolExecutor``, spawn context, safest with Taichi), in-process
(``workers=0``, for debugging and for GPU jobs that must share one device context), or a Dask distributed
cluster (``scheduler=ADDRESS``; the client process writes the point files, so workers need no shared disk).

Modules: ``config`` (file names, layout), ``points`` (the Cartesian grid of points), ``jobs`` (what a point
computes), ``executors`` (serial, processes, Dask), ``dataset`` (point files, the netCDF dataset), ``runner``
(``run_sweep``); the maps and line plots live in ``viz.maps``.
"""
from __future__ import annotations

from taichi_gear.sweep.jobs import (STATIONARY_DT, STATIONARY_GRID, STATIONARY_TOL, JOBS, JOB_CHECKS, exact_job,
                                    check_exact, stationary_job, check_stationary, job_metric_names)  # noqa: F401
from taichi_gear.sweep.config import (ARRAY_DIMS, CONFIG_FILE, DATASET_FILE, EXACT_GRID, NC_ENGINE, POINTS_DIR,  # noqa: F401
                                      RESERVED_NAMES)
from taichi_gear.sweep.points import SweepPoint, parse_vary, validate_vary, sweep_points, point_key  # noqa: F401
from taichi_gear.sweep.runner import run_sweep  # noqa: F401
from taichi_gear.sweep.dataset import checked_result, job_seconds, load_sweep, load_point, metrics_table, result_status  # noqa: F401
from taichi_gear.viz.maps import plot_map, plot_line, AXIS_LABELS  # noqa: F401

__all__ = ['JOBS', 'JOB_CHECKS', 'ARRAY_DIMS', 'SweepPoint', 'exact_job', 'check_exact', 'stationary_job', 'check_stationary', 'parse_vary', 'validate_vary', 'sweep_points', 'point_key', 'run_sweep', 'load_sweep', 'load_point', 'metrics_table', 'job_seconds', 'plot_map', 'plot_line', 'job_metric_names', 'result_status', 'AXIS_LABELS']
