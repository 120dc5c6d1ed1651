"""The main job on its defaults (Table 1, Fig. 6 start): PI time stepping with its animation, the stationary periodic
PDF, and a summary figure.

Writes DIR/pi (time stepping, snapshots twice per period, pdf.gif + pdf.mp4), DIR/stationary (the fixed point of the
one-period operator, taichi-gear pi --stationary) and DIR/summary.png (the PDF after the time stepping, the
stationary PDF, and the marginals of both). Each part prints its status; the exit code is 0 when every part is ok
or has a warning.

A demo always starts fresh (it overwrites an earlier one in DIR); --resume continues the time stepping of an earlier
demo in DIR from its checkpoint and reuses its stationary solve when the settings agree.
--quick runs the time-stepped part and the summary on a coarse grid, without the stationary solve.

Examples:
  taichi-gear demo --out outputs/demo
  taichi-gear demo --quick --out outputs/demo-quick
  taichi-gear demo --out outputs/demo --periods 80 --resume     (continue the earlier demo to 80 periods)
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

from taichi_gear.commands.common import check_out_dir, int_arg, warnings_once
from taichi_gear.params import ParamError
from taichi_gear.timings import claim

USES_PARAMS = True

# Every part of the default demo is status ok at these settings (checked by scripts/time_demo.py).
DEMO_PERIODS = 40          # periods of time stepping from the Fig. 6 start
DEMO_DT = 0.25             # PI step of the time-stepped run (long steps: least numerical diffusion, README)
DEMO_SNAPSHOTS = 2         # snapshots (animation frames) per period
DEMO_GRID = "256x128"
STATIONARY_GRID = "192x96"
STATIONARY_DT = 0.25       # fewer, longer steps are more accurate for the fixed point (README, accuracy table)
STATIONARY_TOL = 1e-7      # Arnoldi tolerance of the demo's stationary solve (its residual is ~1e-11)
QUICK = dict(periods=20, grid="256x128")


def add_arguments(p):
    p.add_argument("--out", default="outputs/demo", metavar="DIR", help="output directory (default outputs/demo)")
    p.add_argument("--quick", action="store_true",
                   help=f"coarse grid ({QUICK['grid']}), {QUICK['periods']} periods, no stationary solve: "
                        f"{claim('demo --quick')}")
    p.add_argument("--periods", type=int_arg, default=None,
                   help=f"time-stepped periods (default {DEMO_PERIODS}; --quick {QUICK['periods']})")
    p.add_argument("--grid", default=None, metavar="NTHxNPHI",
                   help=f"grid of the time stepping (default {DEMO_GRID}; --quick {QUICK['grid']})")
    p.add_argument("--stationary-grid", default=None, metavar="NTHxNPHI",
                   help=f"grid of the stationary solve (default {STATIONARY_GRID}, or --grid when given)")
    p.add_argument("--no-stationary", action="store_true", help="skip the stationary solve")
    p.add_argument("--resume", action="store_true",
                   help="continue an earlier demo in DIR (its time stepping from the checkpoint; its stationary solve "
                        "is reused when the settings agree)")
    p.add_argument("--cmap", default=None, metavar="NAME", help="colour map (default viridis; jet for the paper's look)")
    p.add_argument("--quiet", action="store_true", help="no progress lines")


def _same_stationary(path: Path, params, grid, dt, tol) -> bool:
    from taichi_gear.io import load_result
    try:
        _, m = load_result(path)
    except (FileNotFoundError, OSError, ValueError):
        return False
    return (m.get("params") == params.to_dict() and m.get("grid") == grid.to_dict()
            and abs(float(m.get("dt", -1)) - dt) < 1e-12 and float(m.get("tol", -1)) == tol)


def summary_figure(path, beta, parts, title, cmap=None):
    """The demo's summary: each (label, grid, pdf, status) PDF side by side, and below them both marginals of all."""
    from taichi_gear.viz.pdf import _mpl, draw_pdf
    plt = _mpl()
    n = len(parts)
    fig = plt.figure(figsize=(6 * max(n, 2), 8.5), layout="constrained")
    gs = fig.add_gridspec(2, 2 * max(n, 2))
    w = 2 * max(n, 2) // n
    for i, (label, grid, pdf, status) in enumerate(parts):
        ax = fig.add_subplot(gs[0, i * w:(i + 1) * w])
        draw_pdf(ax, grid.theta, grid.phi, pdf, beta, title=f"{label} ({status})", cmap=cmap)
    half = max(n, 2)
    a1, a2 = fig.add_subplot(gs[1, :half]), fig.add_subplot(gs[1, half:])
    styles = ["-", "--", "-.", ":"]
    for i, (label, grid, pdf, _) in enumerate(parts):
        mt, mp = pdf.sum(1) * grid.dphi, pdf.sum(0) * grid.dtheta
        a1.plot(grid.theta, mt, ls=styles[i % 4], label=label)
        a2.plot(grid.phi, mp, ls=styles[i % 4], label=label)
    for s, lab in ((-beta, "−β"), (beta, "+β")):
        a1.axvline(s, color="k", lw=0.6, ls=":")
        a1.text(s, 0.98, lab, transform=a1.get_xaxis_transform(), ha="center", va="top", fontsize=8)
    a1.set_xlabel("Θ"); a1.set_ylabel("p(Θ)"); a1.set_title("marginal of Θ", fontsize=9)
    a2.set_xlabel("dΘ/dt"); a2.set_ylabel("p(dΘ/dt)"); a2.set_title("marginal of dΘ/dt", fontsize=9)
    for a in (a1, a2):
        a.ticklabel_format(axis="both", style="sci", scilimits=(-2, 3))
        a.axhline(0, color="0.6", lw=0.5)
        a.legend(fontsize=8, loc="upper left")
    fig.suptitle(title, fontsize=10)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def run(args) -> int:
    from taichi_gear.analysis.metrics import landscape_metrics
    from taichi_gear.viz.animation import animate_result, params_text
    from taichi_gear.grid import default_grid, parse_grid
    from taichi_gear.initial import default_init
    from taichi_gear.density.pathint import CHECKPOINT_NAME, run_pi, steps_per_period
    from taichi_gear.commands.pi import negative_line, stationary_cli

    tic = time.perf_counter()
    p = args.params
    periods = args.periods if args.periods is not None else (QUICK["periods"] if args.quick else DEMO_PERIODS)
    if periods < 1:
        raise ParamError(f"--periods {periods}; allowed: integer >= 1")
    gtext = args.grid or (QUICK["grid"] if args.quick else DEMO_GRID)
    grid = default_grid(p, parse_grid(gtext))
    do_stat = not (args.no_stationary or args.quick)
    sgrid = default_grid(p, parse_grid(args.stationary_grid or args.grid or STATIONARY_GRID)) if do_stat else None
    if args.cmap:
        import matplotlib
        if args.cmap not in matplotlib.colormaps:
            raise ParamError(f"--cmap {args.cmap!r} is not a matplotlib colour map; e.g. viridis, magma, jet")
    steps_per_period(DEMO_DT)
    init = default_init(p)
    init.check_on(grid)
    if sgrid is not None:
        init.check_on(sgrid)
    out = Path(args.out)
    ck = out / "pi" / CHECKPOINT_NAME
    if args.resume and not ck.exists():
        raise ParamError(f"--resume: {str(out)!r} holds no earlier demo ({ck} missing); run without --resume")
    check_out_dir(out, "--out")
    if not args.resume and ((out / "pi" / "result.npz").exists() or ck.exists()):
        print(f"demo: {out} holds an earlier demo; starting fresh (--resume continues it instead)", file=sys.stderr)
        ck.unlink(missing_ok=True)
    say = print
    statuses = {}

    # 1. time stepping from the Fig. 6 start, with snapshots for the animation
    with warnings_once() as caught:
        res = run_pi(p, grid, dt=DEMO_DT, periods=periods, init=init, snapshots_per_period=DEMO_SNAPSHOTS,
                     snapshot_every=1, out_dir=out / "pi", checkpoint_every=10, resume=args.resume,
                     progress=not args.quiet, arch=args.arch)
    pi_status = res.meta.get("status", res.status)
    statuses["time stepping"] = pi_status
    say(f"demo: PI time stepping: {pi_status}: {res.message}")
    for msg in caught.new(res.message):
        say(f"demo: PI warning: {msg}")
    say(f"demo: PI {negative_line(res.arrays['pdf'], grid.cell_area, res.meta.get('bookkeeping', {}))}")
    for f in animate_result(out / "pi", cmap=args.cmap):
        say(f"demo: wrote {f}")
    parts = [(f"PDF at t = {periods} periods, from the Fig. 6 start", grid, res.arrays["pdf"], pi_status)]

    # 2. the stationary periodic PDF
    if do_stat:
        sdir = out / "stationary"
        if args.resume and _same_stationary(sdir, p, sgrid, STATIONARY_DT, STATIONARY_TOL):
            from taichi_gear.io import load_result
            a, m = load_result(sdir)
            st = dict(arrays=a, meta=m)
            say(f"demo: stationary: reused {sdir} (same settings)")
        else:
            st = stationary_cli(lambda s: say(f"demo: stationary {s}"), quiet=args.quiet, params=p, grid=sgrid,
                                dt=STATIONARY_DT, init=init, tol=STATIONARY_TOL, out_dir=sdir, arch=args.arch)
        statuses["stationary solve"] = st["meta"]["status"]
        pdf_st = st["arrays"]["pdf"]
        parts.append(("stationary periodic PDF, phase 0", sgrid, pdf_st, st["meta"]["status"]))

    # 3. the summary figure
    lm = landscape_metrics(res.arrays["pdf"], grid.theta, grid.phi, p.beta, p.kappa)
    title = (f"Table 1 gear{'' if p.to_dict() == type(p)().to_dict() else ' (modified)'}: {params_text(p.to_dict())}"
             f"\nP(Θ > β) at t = {periods}: {lm['mass_upper']:.3f}")
    if do_stat:
        ls = landscape_metrics(pdf_st, sgrid.theta, sgrid.phi, p.beta, p.kappa)
        title += f"; stationary: {ls['mass_upper']:.3f} (both at phase 0)"
    path = summary_figure(out / "summary.png", p.beta, parts, title, cmap=args.cmap)
    say(f"demo: wrote {path}")
    say(f"demo: P(theta > beta) at t = {periods}: {lm['mass_upper']:.3f}"
        + (f"; stationary: {ls['mass_upper']:.3f} (both at phase 0)" if do_stat else ""))
    bad = {k: v for k, v in statuses.items() if v not in ("ok", "warning")}
    say(f"demo: done in {time.perf_counter() - tic:.0f} s; " + ", ".join(f"{k} {v}" for k, v in statuses.items()))
    return 1 if bad else 0
