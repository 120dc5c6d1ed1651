"""Monte Carlo: simulate N paths of eq. (11) (RKM step, eq. 16) and histogram them on the PI grid.

Writes DIR/result.npz and DIR/meta.json (``io.save_result``) with the same keys as ``taichi-gear pi``
(pdf, pdf_mean, snapshots, marginals) plus the per-batch histograms that ``taichi-gear compare`` uses
for the sampling-noise level. Checkpoints go to DIR/checkpoint.npz; ``--resume`` continues exactly.

With --stationary it is the independent check of a stationary PDF (``ensemble.stationary``): runs from two
starts on opposite sides (the Fig. 6 start and the contact blob) relax for --relax periods (default 4.5/δ) and
average the phase-0 histogram over --window periods (default 1.5/δ); P(Θ > β) is their mean, and the status is
unreliable when the two starts still disagree (not yet stationary).

With --like DIR it runs on the box and cells of the saved result in DIR (taichi-gear pi, pi --stationary, mc or a
demo's pi/ or stationary/), with its parameters (--set changes one on top; --preset and --physical do not apply)
and, for a time-stepped result, its start and periods unless --init/--periods are given, so that
taichi-gear compare DIR OUT compares them cell by cell.

Example (Table 1, Fig. 6 start):
  taichi-gear mc --paths 1e5 --periods 100 --out outputs/mc_demo
  taichi-gear mc --stationary --set delta=3e-3 --set lam=1e-4 --paths 1e4 --relax 3000 --out outputs/mc_stationary
  taichi-gear pi --set lam=1e-4 --periods 20 --dt 0.25 --out outputs/pi_short && taichi-gear mc --like outputs/pi_short --paths 2e4 --out outputs/mc_short
"""
from __future__ import annotations

import sys
from pathlib import Path

from taichi_gear.commands.common import (NO_CHECKPOINT_HINT, add_grid_arguments, add_keep_checkpoint,
                                         add_progress_argument, check_out_dir, drop_checkpoint, grid_from_args,
                                         int_arg, progress_mode, warnings_once)
from taichi_gear.commands.lines import gear_line
from taichi_gear.ensemble.montecarlo import (CHECKPOINT_NAME, DEFAULT_BATCHES, DEFAULT_NORMAL, FLOWS, NORMALS,
                                             PRECISIONS, STEPPERS, run_mc)
from taichi_gear.ensemble.stationary import DEFAULT_DT as ST_DT
from taichi_gear.ensemble.stationary import DEFAULT_DT_KT, STARTS, parse_start, run_mc_stationary, stationary_mc_grid
from taichi_gear.grid import parse_grid
from taichi_gear.io import load_result
from taichi_gear.params import ParamError
from taichi_gear.params_cli import apply_sets
from taichi_gear.trust import exit_code

USES_PARAMS = True

DEFAULT_GRID = "256x128"
DEFAULT_DT = 0.01
DEFAULT_PERIODS = 100
DEFAULT_PATHS = 100_000
DEFAULT_CHECKPOINT_EVERY = 50
STATIONARY_ONLY = ("--relax", "--window")
NOT_STATIONARY = (("--periods", "periods"), ("--init", "init"), ("--snapshots", "snapshots"),
                  ("--mean-periods", "mean_periods"), ("--mean-phases", "mean_phases"), ("--theta-range", "theta_range"),
                  ("--phi-range", "phi_range"), ("--flow", "flow"), ("--stepper", "stepper"))


def _times(text):
    try:
        return [float(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise ParamError(f"--snapshots {text!r} is not a comma-separated list of times (e.g. 0,10,100)") from None


def add_arguments(p):
    add_grid_arguments(p, DEFAULT_GRID, "histogram cells")
    p.add_argument("--dt", type=float, default=None,
                   help=f"time step 1/K (default {DEFAULT_DT}; --stationary: {ST_DT}, with kappa_amp != 0 {DEFAULT_DT_KT})")
    p.add_argument("--periods", type=int_arg, default=None, help=f"forcing periods (default {DEFAULT_PERIODS})")
    p.add_argument("--paths", type=int_arg, default=DEFAULT_PATHS, help=f"number of paths, e.g. 100000 or 1e5 (default {DEFAULT_PATHS:.0e})")
    p.add_argument("--seed", type=int_arg, default=0, help="seed of the counter RNG, 0 <= S < 2^63 (default 0)")
    p.add_argument("--init", default=None, metavar="SPEC", help="gauss:MT,MP,ST,SP, fig6 (default) or fig9")
    p.add_argument("--flow", default=None, choices=FLOWS,
                   help="deterministic step: exact flow map, rk4 with switch, or em (Euler-Maruyama, tiny dt only)")
    p.add_argument("--stepper", default=None, choices=STEPPERS,
                   help="exact flow stepping: table (tabulated steps, crossing solver only where needed; default "
                        "for --flow exact) or direct (crossing solver every step); same paths to round-off")
    p.add_argument("--normal", default=None, choices=NORMALS,
                   help=f"normal generator of the noise and the start (default {DEFAULT_NORMAL}; icdf: AS241 inverse "
                        "CDF, what runs made before the ziggurat used)")
    p.add_argument("--precision", default="f64", choices=PRECISIONS,
                   help="path state type (f32 for GPUs, table stepper only; histograms are exact counts)")
    p.add_argument("--chunk-paths", type=int, default=None, metavar="N",
                   help="paths simulated at once (default: all, up to 2^24 / the memory limit); results do not depend on it")
    p.add_argument("--snapshots", default=None, metavar="T1,T2,...", help="snapshot times (default: 0 and ~20 periods)")
    p.add_argument("--mean-periods", type=int_arg, default=None, metavar="M", help="average over the last M periods (default 1)")
    p.add_argument("--mean-phases", type=int_arg, default=None, metavar="K", help="phases per period in the average (default 1/dt)")
    p.add_argument("--batches", type=int_arg, default=DEFAULT_BATCHES, help=f"independent path batches (default {DEFAULT_BATCHES})")
    p.add_argument("--checkpoint-every", type=int_arg, default=DEFAULT_CHECKPOINT_EVERY, metavar="N",
                   help=f"write a checkpoint every N periods (default {DEFAULT_CHECKPOINT_EVERY})")
    add_keep_checkpoint(p)
    p.add_argument("--resume", action="store_true",
                   help="continue from DIR/checkpoint.npz (an error when there is none)")
    p.add_argument("--stationary", action="store_true",
                   help="the stationary P(theta > beta) from two starts that bracket it (the check of pi --stationary)")
    p.add_argument("--relax", type=int_arg, default=None, metavar="N",
                   help="--stationary: relaxation periods before the average (default 4.5/delta)")
    p.add_argument("--window", type=int_arg, default=None, metavar="N",
                   help="--stationary: periods averaged at phase 0 (default 1.5/delta)")
    p.add_argument("--quiet", action="store_true", help="no progress lines (as --progress none)")
    add_progress_argument(p)
    p.add_argument("--accept-unreliable", action="store_true",
                   help="exit 0 even when the result is unreliable (more than 1 %% of the paths ended NaN; default: exit 3)")
    p.add_argument("--like", default=None, metavar="DIR",
                   help="the box, cells and parameters of the saved result in DIR (and its start and periods when it "
                        "is time-stepped), so that taichi-gear compare DIR OUT compares cell by cell; --set overrides "
                        "a parameter")
    p.add_argument("--out", required=True, metavar="DIR", help="output directory")


LIKE_GRID_OPTIONS = ("--theta-range", "--phi-range", "--physical")


def like_source(args):
    """(params, grid, meta) of the result that ``--like DIR`` names, with ``--set`` applied to its parameters; a
    one-line ParamError naming --like when DIR holds no readable result with a grid and parameters."""
    text = args.like
    d = Path(text)
    given = [o for o in LIKE_GRID_OPTIONS if getattr(args, o[2:].replace("-", "_"), None)]
    if given or args.grid != DEFAULT_GRID:
        raise ParamError(f"{(given or ['--grid'])[0]} does not apply with --like (the box, cells and gear are those of "
                         f"{text!r}); allowed: leave it out, or --set NAME=VALUE to change a parameter")
    if not (d / "result.npz").is_file():
        subs = [str(d / s) for s in ("pi", "stationary", "0") if (d / s / "result.npz").is_file()]
        raise ParamError(f"--like {text!r}: no result.npz there" + (f" (it holds {', '.join(subs)})" if subs else "")
                         + "; allowed: a directory written by taichi-gear pi, mc or demo")
    try:
        like = load_result(d)
    except ParamError as e:
        raise ParamError(f"--like {text!r}: {e}") from None
    meta = like.meta
    if not isinstance(meta.get("grid"), dict) or not isinstance(meta.get("params"), dict):
        raise ParamError(f"--like {text!r}: its metadata records no grid or parameters; allowed: a result that "
                         f"taichi-gear wrote")
    try:
        params = apply_sets(like.params, args.set)
        grid = like.grid
    except (TypeError, KeyError) as e:
        raise ParamError(f"--like {text!r}: its parameters or grid are not those of this version ({e}); allowed: a "
                         f"result that taichi-gear wrote") from None
    return params, grid, meta


def _apply_like(args):
    """``args`` filled from the ``--like`` result: params and grid always, the start and periods of a time-stepped
    one unless given; returns (params, grid)."""
    params, grid, meta = like_source(args)
    kind = str(meta.get("kind", ""))
    if not args.stationary and kind in ("pi", "mc"):
        init = meta.get("init")
        if args.init is None and isinstance(init, str) and init != "array":
            args.init = init
        if args.periods is None and meta.get("periods") is not None:
            args.periods = int(meta["periods"])
    if args.stationary:
        edge = (params.beta - grid.theta_min) / grid.dtheta
        if abs(edge - round(edge)) > 1e-9:
            raise ParamError(f"--like {args.like!r} with --stationary: Θ = β = {params.beta:g} lies inside a cell of "
                             f"its grid (the stationary check counts the mass above β on a cell edge); allowed: a "
                             f"pi --stationary result, or --like without --stationary")
    print(f"mc: like {args.like} ({kind or 'result'}): grid {grid.n_theta}x{grid.n_phi} on theta "
          f"[{grid.theta_min!r}, {grid.theta_max!r}], phi [{grid.phi_min!r}, {grid.phi_max!r}]"
          + (f", start {args.init}, {args.periods} periods" if args.init and not args.stationary else ""))
    return params, grid


def _run_stationary(args, params, grid=None) -> int:
    """``mc --stationary``: ``ensemble.stationary.run_mc_stationary`` on its own grid (``--grid`` sets the cells)."""
    given = [o for o, k in NOT_STATIONARY if getattr(args, k) is not None]
    if given:
        raise ParamError(f"{given[0]} does not apply to --stationary (it runs until stationary from its two starts, "
                         f"on its own box); allowed: leave it out")
    if args.resume and not (Path(args.out) / "0" / CHECKPOINT_NAME).exists():
        raise ParamError(f"--resume: no checkpoint in {args.out!r} (0/{CHECKPOINT_NAME} missing); run without --resume")
    check_out_dir(args.out, "--out")
    if grid is None:
        grid = stationary_mc_grid(params, parse_grid(args.grid), init=[parse_start(x, params) for x in STARTS])
    with warnings_once():
        res = run_mc_stationary(params, paths=args.paths, dt=args.dt,
                                relax_periods=args.relax, window_periods=args.window, seed=args.seed,
                                batches=args.batches, grid=grid, out_dir=args.out,
                                checkpoint_every=args.checkpoint_every, resume=args.resume, progress=progress_mode(args),
                                arch=args.arch, normal=args.normal)
    s = res.meta["stationary_mc"]
    for i, q in enumerate(s["per_start"]):
        print(f"mc: start {i} ({q['start']}): P(theta > beta) {q['p_upper']:.4f} ± {q['p_upper_se']:.4f}, "
              f"P(theta < -beta) {q['p_lower']:.4f}; wrote {args.out}/{i}/result.npz")
    print(f"mc: both starts: wrote {args.out}/result.npz")
    print(f"mc: {res.status_line}")
    return exit_code(res.status, getattr(args, "accept_unreliable", False))


def run(args) -> int:
    params, grid = _apply_like(args) if args.like else (args.params, None)
    if args.stationary:
        return _run_stationary(args, params, grid)
    given = [o for o in STATIONARY_ONLY if getattr(args, o[2:]) is not None]
    if given:
        raise ParamError(f"{given[0]} applies to --stationary only; allowed: leave it out, or add --stationary")
    args.dt = DEFAULT_DT if args.dt is None else args.dt
    args.periods = DEFAULT_PERIODS if args.periods is None else args.periods
    args.flow = "exact" if args.flow is None else args.flow
    args.mean_periods = 1 if args.mean_periods is None else args.mean_periods
    grid = grid_from_args(args, params) if grid is None else grid
    snaps = _times(args.snapshots) if args.snapshots else None
    if args.resume and not (Path(args.out) / CHECKPOINT_NAME).exists():
        raise ParamError(f"--resume: no checkpoint in {args.out!r} ({CHECKPOINT_NAME} missing; {NO_CHECKPOINT_HINT}); "
                         f"run without --resume to start at t = 0")
    check_out_dir(args.out, "--out")
    with warnings_once() as caught:
        res = run_mc(params, grid, dt=args.dt, periods=args.periods, paths=args.paths, seed=args.seed, init=args.init,
                     flow=args.flow, snapshot_times=snaps, mean_periods=args.mean_periods,
                     mean_phases=args.mean_phases, out_dir=args.out, checkpoint_every=args.checkpoint_every,
                     resume=args.resume, progress=progress_mode(args), batches=args.batches, arch=args.arch,
                     stepper=args.stepper, precision=args.precision, chunk_paths=args.chunk_paths,
                     **({} if args.normal is None else dict(normal=args.normal)))
    t = res.meta["timings"]
    print(f"mc: {res.status_line}")
    for msg in caught.new(res.message):
        print(f"mc: warning: {msg}")
    extra = ""
    if "impacts_mean" in res.arrays:
        extra = (f"; impacts/path {float(res.arrays['impacts_mean']):.3g}, crossing solver in "
                 f"{100 * t['fallback_fraction']:.2g}% of the steps")
    if res.meta.get("gear") and res.status != "unreliable":
        print(f"mc: {gear_line(res.meta['gear'])}")
    drop_checkpoint(Path(args.out) / CHECKPOINT_NAME, args.keep_checkpoint, prefix="mc: ")
    overall = t["path_steps"] / t["wall_s"] if t["wall_s"] > 0 else float("nan")
    print(f"mc: wrote {args.out}/result.npz ({t['wall_s']:.1f} s on {res.meta['arch']}: {overall:.3g} path-steps/s "
          f"overall, as in the progress lines; {t['path_steps_per_s']:.3g} in the kernels after the "
          f"{t['compile_s']:.1f} s first launch); region masses lower/free/upper = "
          + "/".join(f"{x:.3f}" for x in res.arrays["region_mass"]) + extra
          + (f"; {int(res.arrays['nan_paths'])} NaN paths" if int(res.arrays["nan_paths"]) else "")
          + f"; status {res.status}")
    return exit_code(res.status, getattr(args, "accept_unreliable", False))


if __name__ == "__main__":  # pragma: no cover
    from taichi_gear.cli import main
    sys.exit(main(["mc"] + sys.argv[1:]))
