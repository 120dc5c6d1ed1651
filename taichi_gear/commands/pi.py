"""Path integration: evolve a PDF of eq. (11) by PI steps (eqs. 12-18) and save it.

Writes DIR/result.npz and DIR/meta.json (``io.save_result``): the final PDF, the mean over the last
period, snapshots, marginals and the per-step bookkeeping (mass, mass that left the grid, negative
values). Checkpoints go to DIR/checkpoint.npz; ``--resume`` continues from there.

With --stationary the asymptotic periodic PDF is solved for directly (the fixed point of the one-period
operator); it has no periods to step, so --periods, --resume and --checkpoint-every are refused there, and its
default step is dt = 0.25 (fewer, longer steps are more accurate for the fixed point).

Examples:
  taichi-gear pi --out outputs/pi --periods 100
  taichi-gear pi --out outputs/pi --resume                      (continue to the periods first asked for)
  taichi-gear pi --out outputs/stationary --stationary --grid 320x160
"""
from __future__ import annotations

import sys
from pathlib import Path

from ..cliutil import check_out_dir, int_arg, warnings_once
from ..grid import add_grid_arguments, grid_from_args
from ..initial import parse_init
from ..params import ParamError

USES_PARAMS = True

DEFAULT_GRID = "256x128"
DEFAULT_DT = 0.05
STATIONARY_DT = 0.25       # --stationary: fewer, longer steps are more accurate for the fixed point (README)
DEFAULT_PERIODS = 1000
DEFAULT_CHECKPOINT_EVERY = 100
DEFAULT_SNAPSHOT_EVERY = 10


def add_arguments(p):
    add_grid_arguments(p, DEFAULT_GRID)
    p.add_argument("--dt", type=float, default=None,
                   help=f"time step 1/K (default {DEFAULT_DT}; with --stationary {STATIONARY_DT})")
    p.add_argument("--periods", type=int_arg, default=None,
                   help=f"forcing periods (default {DEFAULT_PERIODS}; with --resume: the periods the run first asked for)")
    p.add_argument("--interp", default="bspline", choices=("linear", "bspline"),
                   help="interpolation at the pre-images (default bspline)")
    p.add_argument("--flow", default="exact", choices=("rk4", "exact"), help="deterministic flow map (default exact)")
    p.add_argument("--init", default=None, metavar="SPEC", help="gauss:MT,MP,ST,SP, fig6 (default) or fig9")
    p.add_argument("--snapshots-per-period", type=int, default=2, metavar="N", help="snapshots per period (default 2)")
    p.add_argument("--snapshot-every", type=int, default=DEFAULT_SNAPSHOT_EVERY, metavar="M",
                   help=f"take the snapshots in every M-th period only (default {DEFAULT_SNAPSHOT_EVERY})")
    p.add_argument("--checkpoint-every", type=int_arg, default=None, metavar="N",
                   help=f"write a checkpoint every N periods (default {DEFAULT_CHECKPOINT_EVERY})")
    p.add_argument("--renormalise", action="store_true", help="rescale to the initial mass after every step (recorded)")
    p.add_argument("--clip-negative", action="store_true", help="zero negative values after every step (recorded)")
    p.add_argument("--no-cache", action="store_true", help="compute the flow in every step (no periodic cache)")
    p.add_argument("--resume", action="store_true",
                   help="continue from DIR/checkpoint.npz (an error when there is none)")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    p.add_argument("--stationary", action="store_true",
                   help="solve for the asymptotic periodic PDF (fixed point of the one-period operator) instead of stepping")
    p.add_argument("--tol", type=float, default=1e-10, help="--stationary: Arnoldi tolerance (default 1e-10)")
    p.add_argument("--out", required=True, metavar="DIR", help="output directory")


def _checkpoint_periods(out: Path, grid=None):
    """The periods the run in ``out`` first asked for, from its checkpoint; ParamError when there is none."""
    import numpy as np
    from ..pathint import CHECKPOINT_NAME
    path = out / CHECKPOINT_NAME
    if not path.exists():
        raise ParamError(f"--resume: no checkpoint in {str(out)!r} ({CHECKPOINT_NAME} missing); "
                         f"run without --resume to start at t = 0")
    with np.load(path, allow_pickle=False) as f:
        return int(f["periods"]) if "periods" in f.files else None


def run(args) -> int:
    from ..pathint import run_pi, steps_per_period
    params = args.params
    grid = grid_from_args(args, params)
    if args.stationary:
        given = [o for o, v in (("--periods", args.periods), ("--resume", args.resume or None),
                                ("--checkpoint-every", args.checkpoint_every),
                                ("--renormalise", args.renormalise or None),
                                ("--clip-negative", args.clip_negative or None)) if v is not None]
        if given:
            raise ParamError(f"{given[0]} does not apply to --stationary (it solves for the fixed point directly, "
                             f"with no periods to step or resume); allowed: leave it out")
    dt = args.dt if args.dt is not None else (STATIONARY_DT if args.stationary else DEFAULT_DT)
    steps_per_period(dt)
    args.dt = dt
    if args.periods is not None and args.periods < 1:
        raise ParamError(f"--periods {args.periods}; allowed: integer >= 1")
    if args.checkpoint_every is not None and args.checkpoint_every < 1:
        raise ParamError(f"--checkpoint-every {args.checkpoint_every}; allowed: integer >= 1")
    init = parse_init(args.init, params)
    init.check_on(grid)
    out = Path(args.out)
    periods = args.periods
    if args.resume:
        first = _checkpoint_periods(out)
        if periods is None:
            if first is None:
                raise ParamError(f"--resume: the checkpoint in {str(out)!r} does not record its periods; "
                                 f"give --periods")
            periods = first
            print(f"pi: --resume: continuing to the {periods} periods the run asked for", file=sys.stderr)
    periods = DEFAULT_PERIODS if periods is None else periods
    if args.stationary and not 0 < args.tol < 1:
        raise ParamError(f"--tol {args.tol}; allowed: 0 < tol < 1")
    check_out_dir(out, "--out")
    if args.stationary:
        return _run_stationary(args, params, grid, init)
    with warnings_once() as caught:
        res = run_pi(params, grid, dt=args.dt, periods=periods, interp=args.interp, flow=args.flow, init=init,
                     snapshots_per_period=args.snapshots_per_period, snapshot_every=args.snapshot_every,
                     out_dir=args.out, checkpoint_every=args.checkpoint_every or DEFAULT_CHECKPOINT_EVERY,
                     resume=args.resume, renormalise=args.renormalise, clip_negative=args.clip_negative,
                     progress=not args.quiet, cache=False if args.no_cache else "auto", arch=args.arch)
    t = res.meta["timings"]
    print(f"pi: {res.status}: {res.message}")
    for msg in caught.new(res.message):
        print(f"pi: warning: {msg}")
    print(f"pi: {negative_line(res.arrays['pdf'], grid.cell_area, res.meta.get('bookkeeping', {}))}")
    cache = (f"plus {t.get('cache_build_s', 0.0):.1f} s building the periodic cache" if res.meta["cache_used"]
             else "no periodic cache")
    print(f"pi: wrote {res.out_dir}/result.npz ({t['wall_s']:.1f} s of time stepping, {cache}; "
          f"{t['ns_per_node_update']:.0f} ns per node update)")
    return 0 if res.status in ("ok", "warning") else 1


def negative_line(pdf, cell_area, book=None, what="final PDF") -> str:
    """'negative values: min -0.8% of the peak, negative mass 2.1e-03 (final PDF); over the run ...'."""
    from ..plotting import negative_summary
    n = negative_summary(pdf, cell_area)
    text = (f"negative values: min {n['min_over_peak']:.2%} of the peak, negative mass {n['negative_mass']:.2g} "
            f"({what})")
    if book and "max_neg_mass" in book:
        text += f"; largest negative mass over the run {book['max_neg_mass']:.2g}"
    return text


def stationary_cli(say, quiet=False, **kw) -> dict:
    """``run_stationary(**kw)`` for the command line: its summary lines through ``say``, each warning once.

    The solver's RuntimeWarnings are collected while it runs; a warning whose text the summary already holds
    is not printed again. ``quiet`` is passed on as ``progress=False`` where the solver has progress lines.
    """
    import inspect
    from ..stationary import run_stationary, summary_lines
    if "progress" in inspect.signature(run_stationary).parameters:
        kw["progress"] = not quiet
    with warnings_once() as caught:
        r = run_stationary(**kw)
    lines = summary_lines(r["meta"])
    for line in lines:
        say(line)
    g = kw["grid"]
    say(negative_line(r["arrays"]["pdf"], g.cell_area, what="phase 0"))
    for msg in caught.new("\n".join(lines)):
        say(f"warning: {msg}")
    return r


def _run_stationary(args, params, grid, init) -> int:
    r = stationary_cli(lambda s: print(f"stationary: {s}"), quiet=args.quiet,
                       params=params, grid=grid, dt=args.dt, interp=args.interp, flow=args.flow, init=init,
                       tol=args.tol, out_dir=args.out, arch=args.arch, cache=False if args.no_cache else "auto")
    m = r["meta"]
    print(f"stationary: wrote {args.out}/result.npz")
    return 0 if m["status"] == "ok" else 1


if __name__ == "__main__":  # pragma: no cover
    from ..cli import main
    sys.exit(main(["pi"] + sys.argv[1:]))
