"""Parameter sweep: run a job (exact ε = 0 PDF, stationary PI PDF) at every point of a Cartesian parameter grid; DIR/sweep.nc.

Jobs: 'exact' is the exact eps = 0 stationary PDF (cheap); 'stationary' solves for the stationary periodic
PI PDF at each point (taichi-gear pi --stationary).

Examples:
  taichi-gear sweep --preset unforced --vary delta=3e-5,1.5e-4,3e-4 --vary lam=1e-5,3e-5 --grid 128x64 --out outputs/sweep-exact --map mass_upper
  taichi-gear sweep --vary delta=1e-3,3e-3 --vary eps=1e-4,1e-3 --job stationary --out outputs/sweep-pi --map mass_upper --map impacts_upper
  taichi-gear sweep --preset unforced --vary lam=1e-5,3e-5,1e-4 --out outputs/sweep-line --map mass_upper   (one --vary: a line plot)

Each point's result carries a status (ok, warning, unreliable) that is shown in the progress lines, the table,
the dataset (variable result_status) and the map (hatched cells / crosses). A 'stationary' point is solved as
pi --stationary alone (its own box, cells, refinement, error estimate); one the PI solve leaves unreliable is replaced by its Monte Carlo stand-in (variable method:
PI or MC; mass_upper_error: the +- of P(theta > beta)).
Finished points are kept in DIR/points/; a rerun with the same settings computes only the missing ones.
Exit code 0 when every point is ok or warning, 3 when some result is unreliable (unless --accept-unreliable),
1 when some point failed (see the status column), 2 for bad input.
"""
from __future__ import annotations

from pathlib import Path

from taichi_gear.commands.common import add_progress_argument, check_out_dir, progress_mode
from taichi_gear.density.stationary import METHODS as STATIONARY_METHODS
from taichi_gear.grid import parse_grid
from taichi_gear.params import ParamError
from taichi_gear.sweep import (DATASET_FILE, JOBS, job_metric_names, metrics_table, parse_vary, plot_line, plot_map,
                               run_sweep)

JOB_OPTION_PREFIX = "opt_"   # argparse dests with this prefix are passed to the job as options[<rest>]


def add_job_arguments(p):
    """Options passed through to the job. Each is an argument with ``dest='opt_<key>'`` and default None;
    a given one arrives as ``options[<key>]`` (an option not given is not passed, so jobs that do not know
    it are not bothered). Add the PI solver's options here."""

    g = p.add_argument_group("job options (passed to the job)")
    g.add_argument("--grid", type=parse_grid, default=None, dest=JOB_OPTION_PREFIX + "grid", metavar="NTHxNPHI",
                   help="grid size per point (the job's default when not given; 'exact': 256x128, 'stationary': 256x128)")
    g.add_argument("--dt", type=float, default=None, dest=JOB_OPTION_PREFIX + "dt",
                   help="'stationary': PI time step 1/K (default: chosen per point as pi --stationary; 0.25 with --box orbits)")
    g.add_argument("--interp", default=None, choices=("bspline", "linear"), dest=JOB_OPTION_PREFIX + "interp",
                   help="'stationary': interpolation at the pre-images (default bspline)")
    g.add_argument("--tol", type=float, default=None, dest=JOB_OPTION_PREFIX + "tol",
                   help="'stationary': solver tolerance (default 1e-7: the two-level residual target, or ARPACK's)")
    g.add_argument("--box", default=None, choices=("auto", "orbits"), dest=JOB_OPTION_PREFIX + "box",
                   help="'stationary': auto (default: each point's box on its stationary support, as pi --stationary) "
                        "or orbits (the box that holds the transients' orbits, often much wider)")
    g.add_argument("--method", default=None, choices=STATIONARY_METHODS, dest=JOB_OPTION_PREFIX + "method",
                   help="'stationary': eigen-solver (default twolevel)")
    g.add_argument("--no-estimate", action="store_const", const=False, default=None, dest=JOB_OPTION_PREFIX + "estimate",
                   help="'stationary': skip the coarse second solve of each point (about half the time; the points "
                        "are then at best 'warning': no error estimate)")
    g.add_argument("--mixing", action="store_const", const=True, default=None, dest=JOB_OPTION_PREFIX + "mixing",
                   help="'stationary': also |mu2| of each point's period map and the mixing time -1/ln|mu2| in periods "
                        "(map metric mixing_periods; about the cost of the solve again)")
    g.add_argument("--standin", default=None, choices=("mc", "none"), dest=JOB_OPTION_PREFIX + "standin",
                   help="'stationary': what replaces a point the PI solve leaves unreliable: mc (default: the long "
                        "Monte Carlo check from two starts, with its own status and +-; map metric method says PI or "
                        "MC) or none")
    g.add_argument("--standin-budget", type=float, default=None, dest=JOB_OPTION_PREFIX + "standin_budget",
                   metavar="PATH_STEPS", help="'stationary': path-steps of one Monte Carlo stand-in over both starts "
                                              "(default 3e9, about 2.5 min on 2 free cores at delta = 1.5e-4)")
    return g


def job_options(args) -> dict:
    """The ``options`` dict of the job: every given ``opt_<key>`` argument, plus ``arch`` when --arch is given."""
    opts = {k[len(JOB_OPTION_PREFIX):]: v for k, v in vars(args).items()
            if k.startswith(JOB_OPTION_PREFIX) and v is not None}
    if getattr(args, "arch", None):
        opts["arch"] = args.arch
    return opts


def add_arguments(p):

    p.add_argument("--vary", action="append", default=[], required=True, metavar="NAME=V1,V2,...",
                   help="a varied parameter (beta, delta, eps, kappa, lam) and its values; repeatable, "
                        "one dataset dimension each")
    p.add_argument("--job", default="exact", help=f"job per point ({', '.join(JOBS)}); default exact")
    p.add_argument("--workers", type=int, default=None,
                   help="local worker processes (default: one per core; 0: in this process)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="Dask distributed scheduler address (e.g. tcp://10.0.0.5:8786) instead of local processes")
    p.add_argument("--out", required=True, metavar="DIR", help="results directory (points/, sweep.nc)")
    g2 = p.add_mutually_exclusive_group()
    g2.add_argument("--continuation", action="store_true", dest="continuation", default=None,
                    help="solve the points along the last --vary axis in order, a forced point on a given box "
                         "started from its neighbour's PDF (default off: measured to save nothing overall; an "
                         "unforced point and the pilots of a forced one start from the Boltzmann density either way)")
    g2.add_argument("--no-continuation", action="store_false", dest="continuation",
                    help="solve every point from a cold start (the default)")
    p.add_argument("--reuse-older", action="store_true",
                   help="reuse finished points that another taichi_gear version computed (default: computed again)")
    p.add_argument("--map", action="append", default=[], metavar="METRIC",
                   help="also write DIR/map_<METRIC>.png over the first two varied parameters (a line plot for one); "
                        "repeatable. Metrics: " + _metric_help())
    p.add_argument("--accept-unreliable", action="store_true",
                   help="exit 0 even when some point's result is unreliable (default: exit code 3)")
    p.add_argument("--quiet", action="store_true", help="no progress lines (as --progress none)")
    add_progress_argument(p)
    add_job_arguments(p)


def _metric_help() -> str:
    base = job_metric_names("exact")
    extra = [m for m in job_metric_names("stationary") if m not in base]
    return ", ".join(base) + "; the stationary job also: " + ", ".join(extra)


def run(args) -> int:

    vary = parse_vary(args.vary)
    if args.map:
        known = job_metric_names(args.job)
        bad = [m for m in args.map if known is not None and m not in known]
        if bad:
            raise ParamError(f"--map {bad[0]!r} is not a metric of job {args.job!r}; allowed: {', '.join(known)}")
        extra = [n for n in list(vary)[2:] if len(vary[n]) > 1]
        if extra:
            raise ParamError(f"--map draws the first two --vary parameters; {extra[0]} must then have one value")
    check_out_dir(args.out, "--out")
    ds = run_sweep(args.params, vary, job=args.job, options=job_options(args), out_dir=args.out,
                   workers=args.workers, scheduler=args.scheduler, progress=progress_mode(args),
                   reuse_older=args.reuse_older, continuation=args.continuation)
    print(metrics_table(ds))
    print(f"dataset: {Path(args.out) / DATASET_FILE}")
    names = list(vary)
    for metric in args.map:
        path = Path(args.out) / f"map_{metric}.png"
        if len(names) == 1 or all(len(vary[n]) == 1 for n in names[1:2]):
            plot_line(ds, x=names[0], metric=metric, path=path, select={n: vary[n][0] for n in names[1:]})
        else:
            plot_map(ds, x=names[0], y=names[1], metric=metric, path=path,
                     overlay="regime" if "regime" in ds and ds["regime"].dtype.kind == "O" else None)
        print(f"map: {path}")
    q = [str(v) for v in ds["result_status"].values.ravel()] if "result_status" in ds else []
    n_bad, n_warn = q.count("unreliable"), q.count("warning")
    if n_bad or n_warn:
        print(f"sweep: {n_bad} point(s) unreliable, {n_warn} with a warning (see the status column)")
    if ds.attrs["n_failed"]:
        return 1
    if n_bad and not args.accept_unreliable:
        print("sweep: exit code 3 because some results are unreliable (--accept-unreliable to accept them)")
        return 3
    return 0
