"""taichi_gear: stochastic spur-gear dynamics with backlash by path integration and Monte Carlo.

The public API (see the README):

* ``GearParams``, ``preset`` — the dimensionless model of eqs. (9)-(11), Table 1 presets.
* ``backend.init`` — the one Taichi initialisation (arch, precision, seed).
* ``Grid``, ``default_grid``, ``GaussInit`` — grids and initial PDFs shared by PI and Monte Carlo.
"""
__version__ = "0.1.0"

from .params import GearParams, ParamError, PRESETS, preset  # noqa: E402,F401
from .grid import Grid, default_grid  # noqa: E402,F401
from .initial import GaussInit, parse_init  # noqa: E402,F401
