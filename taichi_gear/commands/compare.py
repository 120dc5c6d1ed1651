"""Compare two results (PI or MC): L1 distances of the joint PDF and both marginals, and the MC noise level.

For a Monte Carlo result the sampling-noise level of each distance is simulated from the result's own
independent path batches (``taichi_gear.analysis.compare``), and the verdict says "difference significant" or
"within MC noise". ``--plot`` overlays the marginals (Fig. 7/8 style).

Results on different boxes or cell counts are compared on the common box, on the coarser of the two grids' cells
(the other result integrated over them by the overlap of its cells); the mass outside the common box is reported.
``taichi-gear mc --like DIR`` runs Monte Carlo on the box and cells of a saved result, for a cell-by-cell comparison.

Example:
  taichi-gear compare outputs/pi_short outputs/mc_short --field pdf_mean --plot marg.png   (the runs of mc --like's example)
"""
from __future__ import annotations

import sys

from taichi_gear.analysis.compare import FIELDS, N_BOOT, compare_dirs, format_comparison
from taichi_gear.commands.common import check_out_file
from taichi_gear.params import ParamError
from taichi_gear.viz.compare import plot_comparison

USES_PARAMS = False


def add_arguments(p):
    p.add_argument("dir_a", help="first result directory (taichi-gear pi or mc)")
    p.add_argument("dir_b", help="second result directory")
    p.add_argument("--field", default="pdf_mean", choices=FIELDS, help="which PDF to compare (default pdf_mean)")
    p.add_argument("--plot", default=None, metavar="PATH", help="save a marginal overlay figure here")
    p.add_argument("--boot", type=int, default=None, metavar="R", help="bootstrap replicas of the noise model (default 200)")


def run(args) -> int:
    n_boot = N_BOOT if args.boot is None else args.boot
    if n_boot < 10:
        raise ParamError(f"--boot {n_boot}; allowed: integer >= 10")
    if args.plot:
        check_out_file(args.plot, "--plot")
    c = compare_dirs(args.dir_a, args.dir_b, args.field, n_boot=n_boot)
    print(format_comparison(c))
    if args.plot:
        print(f"compare: wrote {plot_comparison(c, args.plot)}")
    return 0


if __name__ == "__main__":  # pragma: no cover
    from taichi_gear.cli import main
    sys.exit(main(["compare"] + sys.argv[1:]))
