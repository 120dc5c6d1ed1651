"""Monte Carlo: simulate N paths of eq. (11) (RKM step, eq. 16) and histogram them on the PI grid.

Writes DIR/result.npz and DIR/meta.json (``io.save_result``) with the same keys as ``taichi-gear pi``
(pdf, pdf_mean, snapshots, marginals) plus the per-batch histograms that ``taichi-gear compare`` uses
for the sampling-noise level. Checkpoints go to DIR/checkpoint.npz; ``--resume`` continues exactly.

Example: ``taichi-gear mc --paths 100000 --periods 100 --out outputs/mc_demo`` (Table 1, Fig. 6 start).
"""
from __future__ import annotations

import sys

from ..grid import add_grid_arguments, grid_from_args
from ..params import ParamError

USES_PARAMS = True

DEFAULT_GRID = "256x128"
DEFAULT_DT = 0.01
DEFAULT_PERIODS = 100
DEFAULT_PATHS = 100_000
DEFAULT_CHECKPOINT_EVERY = 50


def _times(text):
    try:
        return [float(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise ParamError(f"--snapshots {text!r} is not a comma-separated list of times (e.g. 0,10,100)") from None


def add_arguments(p):
    from ..montecarlo import DEFAULT_BATCHES, FLOWS, PRECISIONS, STEPPERS
    add_grid_arguments(p, DEFAULT_GRID, "histogram cells")
    p.add_argument("--dt", type=float, default=DEFAULT_DT, help=f"time step 1/K (default {DEFAULT_DT})")
    p.add_argument("--periods", type=int, default=DEFAULT_PERIODS, help=f"forcing periods (default {DEFAULT_PERIODS})")
    p.add_argument("--paths", type=int, default=DEFAULT_PATHS, help=f"number of paths (default {DEFAULT_PATHS})")
    p.add_argument("--seed", type=int, default=0, help="seed of the counter RNG, 0 <= S < 2^63 (default 0)")
    p.add_argument("--init", default=None, metavar="SPEC", help="gauss:MT,MP,ST,SP, fig6 (default) or fig9")
    p.add_argument("--flow", default="exact", choices=FLOWS,
                   help="deterministic step: exact flow map, rk4 with switch, or em (Euler-Maruyama, tiny dt only)")
    p.add_argument("--stepper", default=None, choices=STEPPERS,
                   help="exact flow stepping: table (tabulated steps, crossing solver only where needed; default "
                        "for --flow exact) or direct (crossing solver every step); same paths to round-off")
    p.add_argument("--precision", default="f64", choices=PRECISIONS,
                   help="path state type (f32 for GPUs, table stepper only; histograms are exact counts)")
    p.add_argument("--chunk-paths", type=int, default=None, metavar="N",
                   help="paths simulated at once (default: all, up to 2^24 / the memory limit); results do not depend on it")
    p.add_argument("--snapshots", default=None, metavar="T1,T2,...", help="snapshot times (default: 0 and ~20 periods)")
    p.add_argument("--mean-periods", type=int, default=1, metavar="M", help="average over the last M periods (default 1)")
    p.add_argument("--mean-phases", type=int, default=None, metavar="K", help="phases per period in the average (default 1/dt)")
    p.add_argument("--batches", type=int, default=DEFAULT_BATCHES, help=f"independent path batches (default {DEFAULT_BATCHES})")
    p.add_argument("--checkpoint-every", type=int, default=DEFAULT_CHECKPOINT_EVERY, metavar="N",
                   help=f"write a checkpoint every N periods (default {DEFAULT_CHECKPOINT_EVERY})")
    p.add_argument("--resume", action="store_true", help="continue from DIR/checkpoint.npz")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    p.add_argument("--out", required=True, metavar="DIR", help="output directory")


def run(args) -> int:
    from ..montecarlo import run_mc
    params = args.params
    grid = grid_from_args(args, params)
    snaps = _times(args.snapshots) if args.snapshots else None
    res = run_mc(params, grid, dt=args.dt, periods=args.periods, paths=args.paths, seed=args.seed, init=args.init,
                 flow=args.flow, snapshot_times=snaps, mean_periods=args.mean_periods, mean_phases=args.mean_phases,
                 out_dir=args.out, checkpoint_every=args.checkpoint_every, resume=args.resume,
                 progress=not args.quiet, batches=args.batches, arch=args.arch, stepper=args.stepper,
                 precision=args.precision, chunk_paths=args.chunk_paths)
    t = res.meta["timings"]
    print(f"mc: {res.status}: {res.message}")
    extra = ""
    if "impacts_mean" in res.arrays:
        extra = (f"; impacts/path {float(res.arrays['impacts_mean']):.3g}, crossing solver in "
                 f"{100 * t['fallback_fraction']:.2g}% of the steps")
    print(f"mc: wrote {args.out}/result.npz ({t['wall_s']:.1f} s, {t['path_steps_per_s']:.3g} path-steps/s on "
          f"{res.meta['arch']}); region masses lower/free/upper = "
          + "/".join(f"{x:.3f}" for x in res.arrays["region_mass"]) + extra + f"; status {res.status}")
    return 0


if __name__ == "__main__":  # pragma: no cover
    from ..cli import main
    sys.exit(main(["mc"] + sys.argv[1:]))
