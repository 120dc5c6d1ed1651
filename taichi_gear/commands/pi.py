"""Path integration: evolve a PDF of eq. (11) by PI steps (eqs. 12-18) and save it.

Writes DIR/result.npz and DIR/meta.json (``io.save_result``): the final PDF, the mean over the last
period, snapshots, marginals and the per-step bookkeeping (mass, mass that left the grid, negative
values). Checkpoints go to DIR/checkpoint.npz; ``--resume`` continues from there.

Example: ``taichi-gear pi --out outputs/demo`` (Table 1, Fig. 6 start; about a minute on 2 cores).
"""
from __future__ import annotations

import sys

from ..grid import add_grid_arguments, grid_from_args
from ..initial import parse_init
from ..params import ParamError

USES_PARAMS = True

DEFAULT_GRID = "256x128"
DEFAULT_DT = 0.05
DEFAULT_PERIODS = 1000
DEFAULT_CHECKPOINT_EVERY = 100
DEFAULT_SNAPSHOT_EVERY = 10


def add_arguments(p):
    add_grid_arguments(p, DEFAULT_GRID)
    p.add_argument("--dt", type=float, default=DEFAULT_DT, help=f"time step 1/K (default {DEFAULT_DT})")
    p.add_argument("--periods", type=int, default=DEFAULT_PERIODS, help=f"forcing periods (default {DEFAULT_PERIODS})")
    p.add_argument("--interp", default="bspline", choices=("linear", "bspline"),
                   help="interpolation at the pre-images (default bspline)")
    p.add_argument("--flow", default="exact", choices=("rk4", "exact"), help="deterministic flow map (default exact)")
    p.add_argument("--init", default=None, metavar="SPEC", help="gauss:MT,MP,ST,SP, fig6 (default) or fig9")
    p.add_argument("--snapshots-per-period", type=int, default=2, metavar="N", help="snapshots per period (default 2)")
    p.add_argument("--snapshot-every", type=int, default=DEFAULT_SNAPSHOT_EVERY, metavar="M",
                   help=f"take the snapshots in every M-th period only (default {DEFAULT_SNAPSHOT_EVERY})")
    p.add_argument("--checkpoint-every", type=int, default=DEFAULT_CHECKPOINT_EVERY, metavar="N",
                   help=f"write a checkpoint every N periods (default {DEFAULT_CHECKPOINT_EVERY})")
    p.add_argument("--renormalise", action="store_true", help="rescale to the initial mass after every step (recorded)")
    p.add_argument("--clip-negative", action="store_true", help="zero negative values after every step (recorded)")
    p.add_argument("--no-cache", action="store_true", help="compute the flow in every step (no periodic cache)")
    p.add_argument("--resume", action="store_true", help="continue from DIR/checkpoint.npz")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    p.add_argument("--stationary", action="store_true",
                   help="solve for the asymptotic periodic PDF (fixed point of the one-period operator) instead of stepping")
    p.add_argument("--tol", type=float, default=None,
                   help="--stationary: Arnoldi tolerance, or the two-level residual target (default 1e-10 arnoldi, "
                        "1e-6 twolevel)")
    p.add_argument("--method", default="arnoldi", choices=("arnoldi", "twolevel"),
                   help="--stationary: restarted Arnoldi on the period operator (default) or two-level cycles on "
                        "energy shells (progress with residual and ETA; --resume continues a stopped solve)")
    p.add_argument("--out", required=True, metavar="DIR", help="output directory")


def run(args) -> int:
    from ..pathint import run_pi, steps_per_period
    params = args.params
    grid = grid_from_args(args, params)
    steps_per_period(args.dt)
    if args.periods < 1:
        raise ParamError(f"--periods {args.periods}; allowed: integer >= 1")
    if args.checkpoint_every < 1:
        raise ParamError(f"--checkpoint-every {args.checkpoint_every}; allowed: integer >= 1")
    init = parse_init(args.init, params)
    init.check_on(grid)
    if args.stationary:
        return _run_stationary(args, params, grid, init)
    res = run_pi(params, grid, dt=args.dt, periods=args.periods, interp=args.interp, flow=args.flow, init=init,
                 snapshots_per_period=args.snapshots_per_period, snapshot_every=args.snapshot_every, out_dir=args.out,
                 checkpoint_every=args.checkpoint_every, resume=args.resume, renormalise=args.renormalise,
                 clip_negative=args.clip_negative, progress=not args.quiet,
                 cache=False if args.no_cache else "auto", arch=args.arch)
    t = res.meta["timings"]
    print(f"pi: {res.status}: {res.message}")
    print(f"pi: wrote {res.out_dir}/result.npz ({t['wall_s']:.1f} s, {t['ns_per_node_update']:.0f} ns per node update, "
          f"cache {'on' if res.meta['cache_used'] else 'off'})")
    return 0 if res.status in ("ok", "warning") else 1


def _run_stationary(args, params, grid, init) -> int:
    from ..stationary import run_stationary, summary_lines
    if args.tol is not None and not 0 < args.tol < 1:
        raise ParamError(f"--tol {args.tol}; allowed: 0 < tol < 1")
    init_given = args.init is not None
    r = run_stationary(params, grid, dt=args.dt, interp=args.interp, flow=args.flow,
                       init=init if init_given or args.method == "arnoldi" else None, tol=args.tol,
                       out_dir=args.out, arch=args.arch, cache=False if args.no_cache else "auto", method=args.method,
                       progress=not args.quiet, resume=args.resume)
    m = r["meta"]
    for line in summary_lines(m):
        print(f"stationary: {line}")
    print(f"stationary: wrote {args.out}/result.npz")
    return 0 if m["status"] == "ok" else 1


if __name__ == "__main__":  # pragma: no cover
    from ..cli import main
    sys.exit(main(["pi"] + sys.argv[1:]))
