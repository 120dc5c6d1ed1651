"""Assemble the PDF evolution of a result directory into GIF and MP4 (Fig. 6 style).

Each frame is scaled to its own peak by default, so that no frame is dim whatever the start (the colour bar gives
its values); --scale robust gives all frames one scale, the 99.5th percentile of the values of all frames (a narrow
start's few tall cells saturate), --scale max the largest value of all frames. The colour bar says which scale, the title gives t, the parameters and the mass on the grid, a corner the result's status; cells with negative
values are marked red.

Examples:
  taichi-gear animate outputs/demo/pi
  taichi-gear animate outputs/demo/pi --log --cmap jet
"""
from __future__ import annotations

from pathlib import Path

from taichi_gear.commands.common import check_out_dir
from taichi_gear.params import ParamError
from taichi_gear.viz.animation import DEFAULT_SCALE, SCALES, animate_result

USES_PARAMS = False


def add_arguments(p):
    p.add_argument("result_dir", help="a directory written by `taichi-gear pi` or `taichi-gear mc`")
    p.add_argument("--log", action="store_true", help="logarithmic colour scale (4 decades)")
    p.add_argument("--scale", default=DEFAULT_SCALE, choices=SCALES,
                   help=f"colour scale: frame (each frame's own peak), robust (one for all frames, the 99.5th "
                        f"percentile of all frames' values) or max (the largest value of all frames); default "
                        f"{DEFAULT_SCALE}")
    p.add_argument("--fixed-scale", action="store_const", const="max", dest="scale", help="the same as --scale max")
    p.add_argument("--free-scale", action="store_const", const="frame", dest="scale", help="the same as --scale frame")
    p.add_argument("--cmap", default=None, metavar="NAME",
                   help="matplotlib colour map (default viridis, perceptually uniform; jet for the paper's look)")
    p.add_argument("--fps", type=float, default=8.0)
    p.add_argument("--format", action="append", choices=("gif", "mp4"), help="default: both")
    p.add_argument("--max-frames", type=int, default=400, help="at most this many frames, evenly spaced (default 400)")
    p.add_argument("--dpi", type=int, default=90, help="resolution of the frames (default 90)")


def run(args) -> int:
    if not (Path(args.result_dir) / "result.npz").exists():
        raise ParamError(f"result_dir {args.result_dir!r} has no result.npz")
    check_out_dir(args.result_dir, "result_dir")
    if not args.fps > 0:
        raise ParamError(f"--fps {args.fps} must be > 0")
    if args.max_frames < 1 or args.dpi < 20:
        raise ParamError(f"--max-frames {args.max_frames} / --dpi {args.dpi}; allowed: max-frames >= 1, dpi >= 20")
    if args.cmap:
        import matplotlib  # lazy: matplotlib (~0.5 s), for figures only
        if args.cmap not in matplotlib.colormaps:
            raise ParamError(f"--cmap {args.cmap!r} is not a matplotlib colour map; e.g. viridis, magma, jet")
    paths = animate_result(args.result_dir, log=args.log, scale=args.scale, fps=args.fps, cmap=args.cmap,
                           formats=tuple(args.format or ("gif", "mp4")), max_frames=args.max_frames, dpi=args.dpi)
    for p in paths:
        print(p)
    return 0
