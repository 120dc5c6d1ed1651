"""The main job on its defaults: a PI run from the Fig. 6 start, its animation, and the stationary periodic PDF.

Writes DIR/pi (time stepping, snapshots every half period, pdf.gif + pdf.mp4), DIR/stationary (the fixed point of
the one-period operator) and DIR/summary.png (snapshot, stationary PDF and marginals side by side). About 2-4
minutes on 2 CPU cores.
"""
from __future__ import annotations

from pathlib import Path

from taichi_gear.grid import default_grid, parse_grid
from taichi_gear.params import ParamError

USES_PARAMS = True

DEMO_PERIODS = 40          # periods of time stepping (Fig. 6 shows the first few)
DEMO_DT = 0.05             # PI step of the time-stepped run (20 phases per period for the animation)
DEMO_GRID = "320x160"
STATIONARY_DT = 0.25       # fewer, longer steps are more accurate for the fixed point (README, accuracy table)


def add_arguments(p):
    p.add_argument("--out", default="outputs/demo", metavar="DIR", help="output directory (default outputs/demo)")
    p.add_argument("--periods", type=int, default=DEMO_PERIODS, help=f"time-stepped periods (default {DEMO_PERIODS})")
    p.add_argument("--grid", default=DEMO_GRID, metavar="NTHxNPHI", help=f"grid of both runs (default {DEMO_GRID})")
    p.add_argument("--no-stationary", action="store_true", help="skip the stationary solve")
    p.add_argument("--quiet", action="store_true")


def run(args) -> int:
    from taichi_gear.analysis.metrics import landscape_metrics
    from taichi_gear.viz.animation import animate_result
    from taichi_gear.initial import default_init
    from taichi_gear.density.pathint import run_pi
    from taichi_gear.viz.pdf import _mpl, draw_pdf
    from taichi_gear.density.stationary import run_stationary, summary_lines

    p = args.params
    if args.periods < 1:
        raise ParamError(f"--periods {args.periods}; allowed: integer >= 1")
    grid = default_grid(p, parse_grid(args.grid))
    init = default_init(p)
    init.check_on(grid)
    out = Path(args.out)
    res = run_pi(p, grid, dt=DEMO_DT, periods=args.periods, init=init, snapshots_per_period=2, snapshot_every=1,
                 out_dir=out / "pi", checkpoint_every=10, resume=True, progress=not args.quiet, arch=args.arch)
    print(f"demo: PI {args.periods} periods: {res.status}: {res.message}")
    for f in animate_result(out / "pi"):
        print(f"demo: wrote {f}")
    figs = [("PDF after %d periods" % args.periods, res.arrays["pdf"])]
    if not args.no_stationary:
        st = run_stationary(p, grid, dt=STATIONARY_DT, init=init, out_dir=out / "stationary", arch=args.arch)
        for line in summary_lines(st["meta"]):
            print(f"demo: stationary {line}")
        figs.append(("stationary periodic PDF (period average)", st["arrays"]["pdf_mean"]))
    plt = _mpl()
    fig, axs = plt.subplots(1, len(figs), figsize=(6 * len(figs), 4.5), layout="constrained", squeeze=False)
    for ax, (title, pdf) in zip(axs[0], figs):
        draw_pdf(ax, grid.theta, grid.phi, pdf, p.beta, title=title)
    fig.savefig(out / "summary.png", dpi=100)
    plt.close(fig)
    print(f"demo: wrote {out / 'summary.png'}")
    lm = landscape_metrics(res.arrays["pdf_mean"], grid.theta, grid.phi, p.beta, p.kappa)
    print(f"demo: after {args.periods} periods P(theta > beta) = {lm['mass_upper']:.3f} (period average)")
    return 0
