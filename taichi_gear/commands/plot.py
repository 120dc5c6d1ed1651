"""Plot one result (PI, Monte Carlo or stationary): the PDF at a chosen time or phase, both marginals, and the mass
defect 1 − mass and the negative mass on the grid over time (a number where the mass is flat to round-off), with the
status, parameters and mass on the grid in the title.

Negative PDF values (B-spline undershoots) are painted red and reported in the final line.

Examples:
  taichi-gear plot outputs/demo/pi                       (the final PDF)
  taichi-gear plot outputs/demo/pi --time 10.5           (the snapshot nearest t = 10.5 periods)
  taichi-gear plot outputs/demo/stationary --time 0.25   (phase 0.25 of the stationary periodic PDF)
  taichi-gear plot outputs/mc_demo --mean --log --out mc_mean.png
  taichi-gear plot outputs/demo/stationary --exceedance  (mesh-force exceedance curves)
"""
from __future__ import annotations

from pathlib import Path

from taichi_gear.commands.common import check_out_file, check_result_dir
from taichi_gear.params import ParamError
from taichi_gear.viz.exceedance import default_exceedance_name, exceedance_figure
from taichi_gear.viz.result import default_name, result_figure

USES_PARAMS = False


def add_arguments(p):
    p.add_argument("result_dir", help="a directory written by taichi-gear pi, pi --stationary, mc or demo (its pi/ "
                                      "or stationary/)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--time", type=float, default=None, metavar="T",
                   help="the snapshot nearest t = T periods; for a stationary result the phase T mod 1")
    g.add_argument("--snapshot", type=int, default=None, metavar="I",
                   help="snapshot number I (negative: from the end); for a stationary result the phase number")
    g.add_argument("--mean", action="store_true", help="the period-averaged PDF")
    g.add_argument("--exceedance", action="store_true", help="exceedance curves of the mesh force of a stationary "
                   "result instead: up-crossings per period and P(F_max > F) per mesh cycle (DIR/exceedance.png)")
    p.add_argument("--log", action="store_true", help="logarithmic colour scale (4 decades)")
    p.add_argument("--cmap", default=None, metavar="NAME",
                   help="matplotlib colour map (default viridis, perceptually uniform; jet for the paper's look)")
    p.add_argument("--out", default=None, metavar="FILE", help="the figure (default DIR/plot_<time>.png)")
    p.add_argument("--dpi", type=int, default=110, help="resolution (default 110)")


def run(args) -> int:
    d = check_result_dir(args.result_dir)
    if args.cmap:
        import matplotlib  # lazy: matplotlib (~0.5 s), for figures only
        if args.cmap not in matplotlib.colormaps:
            raise ParamError(f"--cmap {args.cmap!r} is not a matplotlib colour map; e.g. viridis, magma, jet")
    if args.dpi < 20:
        raise ParamError(f"--dpi {args.dpi}; allowed: >= 20")
    if args.exceedance:
        out = check_out_file(args.out or default_exceedance_name(d), "--out")
        fig, s = exceedance_figure(d)
        fig.savefig(out, dpi=args.dpi)
        print(f"plot: wrote {out}\nplot: exceedance {s['status']}: {s['message']}")
        return 0
    out = Path(args.out) if args.out else default_name(d, time=args.time, snapshot=args.snapshot, mean=args.mean,
                                                        log=args.log)
    check_out_file(out, "--out")
    fig, s = result_figure(d, time=args.time, snapshot=args.snapshot, mean=args.mean, log=args.log, cmap=args.cmap)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=args.dpi)
    print(f"plot: wrote {out}")
    print(f"plot: {s['what']}: status {s['status'] or 'not recorded'}, mass on grid {s['mass']:.6f}, "
          f"most negative value {s['min_value']:.3g} ({s['min_over_peak']:.2%} of the peak), "
          f"negative mass {s['negative_mass']:.3g}")
    return 0
