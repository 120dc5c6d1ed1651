"""Monte Carlo: simulate N paths of eq. (11) (RKM step, eq. 16) and histogram them on the PI grid.

Writes DIR/result.npz and DIR/meta.json (``io.save_result``) with the same keys as ``taichi-gear pi``
(pdf, pdf_mean, snapshots, marginals) plus the per-batch histograms that ``taichi-gear compare`` uses
for the sampling-noise level. Checkpoints go to DIR/checkpoint.npz; ``--resume`` continues exactly.

Example (Table 1, Fig. 6 start):
  taichi-gear mc --paths 1e5 --periods 100 --out outputs/mc_demo
"""
from __future__ import annotations

import sys
from pathlib import Path

from taichi_gear.commands.common import check_out_dir, int_arg, warnings_once
from taichi_gear.commands.common import add_grid_arguments, grid_from_args
from taichi_gear.params import ParamError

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
    from taichi_gear.ensemble.montecarlo import DEFAULT_BATCHES, FLOWS, PRECISIONS, STEPPERS
    add_grid_arguments(p, DEFAULT_GRID, "histogram cells")
    p.add_argument("--dt", type=float, default=DEFAULT_DT, help=f"time step 1/K (default {DEFAULT_DT})")
    p.add_argument("--periods", type=int_arg, default=DEFAULT_PERIODS, help=f"forcing periods (default {DEFAULT_PERIODS})")
    p.add_argument("--paths", type=int_arg, default=DEFAULT_PATHS, help=f"number of paths, e.g. 100000 or 1e5 (default {DEFAULT_PATHS:.0e})")
    p.add_argument("--seed", type=int_arg, default=0, help="seed of the counter RNG, 0 <= S < 2^63 (default 0)")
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
    p.add_argument("--mean-periods", type=int_arg, default=1, metavar="M", help="average over the last M periods (default 1)")
    p.add_argument("--mean-phases", type=int_arg, default=None, metavar="K", help="phases per period in the average (default 1/dt)")
    p.add_argument("--batches", type=int_arg, default=DEFAULT_BATCHES, help=f"independent path batches (default {DEFAULT_BATCHES})")
    p.add_argument("--checkpoint-every", type=int_arg, default=DEFAULT_CHECKPOINT_EVERY, metavar="N",
                   help=f"write a checkpoint every N periods (default {DEFAULT_CHECKPOINT_EVERY})")
    p.add_argument("--resume", action="store_true",
                   help="continue from DIR/checkpoint.npz (an error when there is none)")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    p.add_argument("--accept-unreliable", action="store_true",
                   help="exit 0 even when the result is unreliable (more than 1 %% of the paths ended NaN; default: exit 3)")
    p.add_argument("--out", required=True, metavar="DIR", help="output directory")


def run(args) -> int:
    from taichi_gear.ensemble.montecarlo import run_mc
    params = args.params
    grid = grid_from_args(args, params)
    snaps = _times(args.snapshots) if args.snapshots else None
    from taichi_gear.ensemble.montecarlo import CHECKPOINT_NAME
    if args.resume and not (Path(args.out) / CHECKPOINT_NAME).exists():
        raise ParamError(f"--resume: no checkpoint in {args.out!r} ({CHECKPOINT_NAME} missing); "
                         f"run without --resume to start at t = 0")
    check_out_dir(args.out, "--out")
    with warnings_once() as caught:
        res = run_mc(params, grid, dt=args.dt, periods=args.periods, paths=args.paths, seed=args.seed, init=args.init,
                     flow=args.flow, snapshot_times=snaps, mean_periods=args.mean_periods,
                     mean_phases=args.mean_phases, out_dir=args.out, checkpoint_every=args.checkpoint_every,
                     resume=args.resume, progress=not args.quiet, batches=args.batches, arch=args.arch,
                     stepper=args.stepper, precision=args.precision, chunk_paths=args.chunk_paths)
    t = res.meta["timings"]
    print(f"mc: {res.status}: {res.message}")
    for msg in caught.new(res.message):
        print(f"mc: warning: {msg}")
    extra = ""
    if "impacts_mean" in res.arrays:
        extra = (f"; impacts/path {float(res.arrays['impacts_mean']):.3g}, crossing solver in "
                 f"{100 * t['fallback_fraction']:.2g}% of the steps")
    if res.meta.get("gear") and res.status != "unreliable":
        from taichi_gear.density.checked import gear_line
        print(f"mc: {gear_line(res.meta['gear'])}")
    overall = t["path_steps"] / t["wall_s"] if t["wall_s"] > 0 else float("nan")
    print(f"mc: wrote {args.out}/result.npz ({t['wall_s']:.1f} s on {res.meta['arch']}: {overall:.3g} path-steps/s "
          f"overall, as in the progress lines; {t['path_steps_per_s']:.3g} in the kernels after the "
          f"{t['compile_s']:.1f} s first launch); region masses lower/free/upper = "
          + "/".join(f"{x:.3f}" for x in res.arrays["region_mass"]) + extra
          + (f"; {int(res.arrays['nan_paths'])} NaN paths" if int(res.arrays["nan_paths"]) else "")
          + f"; status {res.status}")
    from taichi_gear.trust import exit_code
    return exit_code(res.status, getattr(args, "accept_unreliable", False))


if __name__ == "__main__":  # pragma: no cover
    from taichi_gear.cli import main
    sys.exit(main(["mc"] + sys.argv[1:]))
