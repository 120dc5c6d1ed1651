"""The paper end to end: Figs. 2-12, the noise check, the (δ, ε) landscape map and REPORT.md.

Computes every result under DIR (default outputs/paper/), reusing the finished ones, then draws the figures and
animations from the saved results and writes DIR/REPORT.md. The sweeps (map, Figs. 11-12, λ check) run on a local
Dask cluster on 127.0.0.1 (``--workers`` processes) or on ``--scheduler ADDRESS``.

Examples:
  taichi-gear paper --quick --out outputs/paper-quick   (coarse, numbers not converged)
  taichi-gear paper                                     (the full run into outputs/paper/, the longest job)
  taichi-gear paper --plot-only                         (re-draw figures and REPORT.md from the saved results)
"""
from __future__ import annotations

import sys
import time

from taichi_gear.commands.common import add_progress_argument, check_out_dir, progress_mode
from taichi_gear.paper import CURATED_DIR, DEFAULT_OUT, curate, make_paper
from taichi_gear.timings import claim

USES_PARAMS = False


def add_arguments(p):
    p.add_argument("--out", default=DEFAULT_OUT, metavar="DIR", help=f"output directory (default {DEFAULT_OUT})")
    mode = p.add_mutually_exclusive_group()
    mode.add_argument("--quick", action="store_const", const="quick", dest="mode",
                      help=f"coarse grids and short runs ({claim('paper --quick')}; numbers not converged)")
    mode.add_argument("--tiny", action="store_const", const="tiny", dest="mode",
                      help="smallest run (the smoke test)")
    p.set_defaults(mode="full")
    p.add_argument("--plot-only", action="store_true", help="only re-draw figures and REPORT.md from DIR")
    p.add_argument("--no-landscape", action="store_true",
                   help="skip the sweeps (map, Figs. 11-12, λ check), the map orbits and the flux check")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="Dask scheduler for the sweeps (default: a local cluster on 127.0.0.1)")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="worker processes of the local Dask cluster (default 2)")
    p.add_argument("--no-animations", action="store_true", help="skip the GIF/MP4 animations")
    p.add_argument("--curate", action="store_true",
                   help="also copy REPORT.md and the key figures (< 300 KB each) to outputs/curated/paper/")
    p.add_argument("--verbose", action="store_true",
                   help="progress of the runs themselves (also shown when --progress bar|lines is given)")
    p.add_argument("--quiet", action="store_true", help="no progress lines (as --progress none)")
    add_progress_argument(p)


def run(args) -> int:
    check_out_dir(args.out, "--out")
    mode = progress_mode(args)
    say = (lambda s: None) if mode == "none" else (lambda s: print(f"paper: {s}", file=sys.stderr, flush=True))
    t = time.perf_counter()
    res = make_paper(args.out, args.mode, arch=args.arch, progress=say, plot_only=args.plot_only,
                     landscape=not args.no_landscape, scheduler=args.scheduler, workers=args.workers,
                     animations=not args.no_animations,
                     stage_progress=mode if args.verbose or args.progress else False)
    for f in res["figures"]:
        print(f)
    print(res["report"])
    if args.curate:
        for f in curate(args.out, CURATED_DIR):
            print(f"curated: {f}")
    print(f"paper: {args.mode} run in {time.perf_counter() - t:.1f} s ({len(res['figures'])} figures; report "
          f"{res['report']})")
    return 0


if __name__ == "__main__":  # pragma: no cover
    from taichi_gear.cli import main
    sys.exit(main(["paper"] + sys.argv[1:]))
