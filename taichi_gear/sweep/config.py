"""Constants of the sweep package: file names, default grids, dataset layout.
"""
from __future__ import annotations


POINTS_DIR = "points"            # per-point results under out_dir


DATASET_FILE = "sweep.nc"        # the collected dataset


CONFIG_FILE = "sweep.json"       # human-readable settings of the last run


NC_ENGINE = "scipy"              # netCDF3 writer that needs no extra package


EXACT_GRID = (256, 128)          # default (Nθ, NΦ) of the 'exact' job (as grid.default_grid)


COMMON_OPTIONS = ("arch",)       # option keys every job accepts (a numpy job ignores them)


SCHEDULER_TIMEOUT_S = 10.0       # seconds to wait for a Dask scheduler before giving up


# contract arrays -> their dims after the varied ones
ARRAY_DIMS = {"pdf_mean": ("theta", "phi"), "marg_theta": ("theta",), "marg_phi": ("phi",)}


RESERVED_NAMES = ("theta", "phi", "__meta__")  # not allowed as job array names (used in the point file)
