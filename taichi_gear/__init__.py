"""taichi_gear: stochastic spur-gear dynamics with backlash by path integration and Monte Carlo.

The public API (this list *is* the API; see the README). Importing it does not import or initialise Taichi:
``backend.init`` does, on first use.

* ``GearParams``, ``preset``, ``PRESETS``, ``ParamError`` — the dimensionless model of eqs. (9)-(11), Table 1.
* ``Grid``, ``default_grid``, ``GaussInit``, ``parse_init`` — grids and initial PDFs shared by PI and Monte Carlo.
* ``flow`` — the switching flow map (exact or the paper's RK4 with switch location, Sect. 5.2).
* ``PIOperator``, ``run_pi`` — path integration, eqs. (12)-(18), with its options ``Scheme`` (interpolation, flow,
  cache, clipping), ``SaveOptions`` (output directory, snapshots, diagnostics) and ``CheckpointOptions`` (checkpoints,
  resume; also Monte Carlo's); ``run_stationary``, ``solve_pi_stationary`` — the asymptotic periodic PDF as the
  fixed point of the one-period operator.
* ``run_mc`` — Monte Carlo ensembles; ``run_mc_stationary`` — the long MC check of a stationary PDF; ``compare_dirs`` — PI/MC distances with the MC noise level.
* ``find_orbits`` — periodic orbits P(m, n+, n−); ``landscape_metrics`` — contact masses, impact rates.
* ``run_pi_checked``, ``run_stationary_checked`` — the same with the box, grid and step chosen from the physics, an
  error estimate and an earned status (what the command line runs).
* ``run_sweep`` — parameter sweeps (local processes or Dask); ``save_result``/``load_result`` — result files
  (``load_result`` gives a saved result as a ``RunResult``; ``io.read_result`` its bare arrays and metadata);
  ``RunResult`` and ``Status`` (ok, warning, unreliable, failed) — what every run returns.
* ``result_figure`` — the PDF, both marginals and the mass over time of any saved result.
"""
from taichi_gear._version import __version__  # noqa: E402

from taichi_gear.params import GearParams, ParamError, PRESETS, preset  # noqa: E402
from taichi_gear.grid import Grid, default_grid  # noqa: E402
from taichi_gear.initial import GaussInit, parse_init  # noqa: E402
from taichi_gear.dynamics.flowmap import flow  # noqa: E402
from taichi_gear.density.pathint import PIOperator, run_pi  # noqa: E402
from taichi_gear.density.options import CheckpointOptions, SaveOptions, Scheme  # noqa: E402
from taichi_gear.density.stationary import run_stationary, solve_pi_stationary  # noqa: E402
from taichi_gear.ensemble.montecarlo import run_mc  # noqa: E402
from taichi_gear.ensemble.stationary import run_mc_stationary  # noqa: E402
from taichi_gear.analysis.compare import compare_dirs  # noqa: E402
from taichi_gear.dynamics.orbits import find_orbits  # noqa: E402
from taichi_gear.metrics import landscape_metrics  # noqa: E402
from taichi_gear.sweep import run_sweep  # noqa: E402
from taichi_gear.io import RunResult, Status, load_result, save_result  # noqa: E402
from taichi_gear.density.checked import run_stationary_checked  # noqa: E402
from taichi_gear.density.transient import run_pi_checked  # noqa: E402
from taichi_gear.viz.result import result_figure  # noqa: E402
from taichi_gear.export import open_result  # noqa: E402

__all__ = ["GearParams", "ParamError", "PRESETS", "preset", "Grid", "default_grid", "GaussInit", "parse_init",
           "flow", "PIOperator", "run_pi", "Scheme", "SaveOptions", "CheckpointOptions", "run_stationary",
           "solve_pi_stationary", "run_mc", "run_mc_stationary", "compare_dirs",
           "find_orbits", "landscape_metrics", "run_sweep", "load_result", "save_result", "__version__",
           "RunResult", "Status", "run_pi_checked", "run_stationary_checked", "result_figure", "open_result"]
