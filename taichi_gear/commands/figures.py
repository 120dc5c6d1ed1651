"""Deterministic figures: backlash (Fig. 2), periodic orbits (Figs. 3, 4), stroboscopic plots, basin maps.

Computes the orbit searches (JSON), stroboscopic clouds and basin maps (result.npz + meta.json) under DIR,
then plots them from the saved files (``taichi_gear.viz.dynamics``). ``--quick`` is a smoke run (small grids,
m <= 2, short transients).

Example:
  taichi-gear figures --out outputs/deterministic
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

from taichi_gear import backend
from taichi_gear.commands.common import check_out_dir
from taichi_gear.commands.orbits import parse_shape
from taichi_gear.dynamics.study import compute_deterministic
from taichi_gear.params import ParamError
from taichi_gear.timings import claim
from taichi_gear.viz.dynamics import plot_deterministic

USES_PARAMS = False
DEFAULT_OUT = "outputs/deterministic"


def add_arguments(p):
    p.add_argument("--out", default=DEFAULT_OUT, metavar="DIR", help=f"output directory (default {DEFAULT_OUT})")
    p.add_argument("--quick", action="store_true",
                   help=f"small grids and short runs (smoke test, {claim('figures --quick')}; the full run "
                        f"{claim('figures')})")
    p.add_argument("--plot-only", action="store_true", help="only re-plot what an earlier run saved in DIR")
    p.add_argument("--basin-periods", type=int, default=None, metavar="T",
                   help="periods per basin-map start (default 30000; --quick 300)")
    p.add_argument("--basin-grid", default=None, metavar="NTHxNPHI", help="basin-map starts (default 48x48)")
    p.add_argument("--quiet", action="store_true", help="no progress lines")


def run(args) -> int:

    out = Path(args.out)
    if args.basin_periods is not None and args.basin_periods < 1:
        raise ParamError(f"--basin-periods {args.basin_periods} is out of range; allowed: integer >= 1")
    grid = None
    if args.basin_grid:
        grid = parse_shape(args.basin_grid, "--basin-grid")
    if args.plot_only and not (out / "orbits_table1.json").exists():
        raise ParamError(f"--plot-only: {out} holds no earlier run (orbits_table1.json missing)")
    check_out_dir(out, "--out")
    say = (lambda s: None) if args.quiet else (lambda s: print(f"figures: {s}", flush=True))
    tic = time.perf_counter()
    if not args.plot_only:
        backend.ensure(args.arch)
        compute_deterministic(out, quick=args.quick, progress=say, basin_periods=args.basin_periods, basin_grid=grid)
    paths = plot_deterministic(out, progress=say)
    print(f"figures: {len(paths)} figures in {out} ({time.perf_counter() - tic:.1f} s)")
    return 0


if __name__ == "__main__":  # pragma: no cover
    from taichi_gear.cli import main
    sys.exit(main(["figures"] + sys.argv[1:]))
