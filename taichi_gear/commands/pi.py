"""Path integration: evolve a PDF of eq. (11) by PI steps (eqs. 12-18) and save it.

By default the box, the cells and (for --stationary) the step are chosen from the physics of the job
(``density.autogrid``): explicit --grid/--theta-range/--phi-range/--dt override. Every result carries a status
(ok / warning / unreliable, ``trust``); the last printed line starts with it, and an unreliable result
exits with code 3 unless --accept-unreliable.

Writes DIR/result.npz and DIR/meta.json (``io.save_result``): the final PDF, the mean over the last
period, snapshots, marginals and the per-step bookkeeping (mass, mass that left the grid, negative
values). Checkpoints go to DIR/checkpoint.npz; ``--resume`` continues from there.

With --stationary the asymptotic periodic PDF is solved for directly (the fixed point of the one-period
operator); it has no periods to step, so --periods and --checkpoint-every are refused there, and its default
step is dt = 0.25 (fewer, longer steps are more accurate for the fixed point). Its solver states go to
DIR/stationary_state/ while it runs (every minute), and ``--stationary --resume`` continues an interrupted solve.

Examples:
  taichi-gear pi --out outputs/pi --periods 40 --dt 0.25 --set lam=1e-4 --keep-checkpoint   (the demo's time stepping)
  taichi-gear pi --out outputs/pi --periods 60 --dt 0.25 --set lam=1e-4 --resume   (continue the kept run to 60 periods)
  taichi-gear pi --out outputs/stationary --stationary
  taichi-gear pi --out outputs/stationary --stationary --resume   (continue an interrupted solve)
  taichi-gear pi --out outputs/stationary --stationary --max-nodes 1e6   (a larger automatic grid: GPU, big machine)
"""
from __future__ import annotations

import sys
from pathlib import Path

from taichi_gear.commands.common import (NO_CHECKPOINT_HINT, add_keep_checkpoint, add_progress_argument, check_out_dir,
                                         drop_checkpoint, int_arg, progress_mode, warnings_once)
from taichi_gear.commands.lines import gear_line, summary_lines
from taichi_gear.density import autogrid
from taichi_gear.density.autogrid import COARSE_FACTOR as COARSE
from taichi_gear.density.autogrid import STATIONARY_DT as DEFAULT_STATIONARY_DT
from taichi_gear.density.checked import CHECKPOINT_DIR, run_stationary_checked
from taichi_gear.density.direct import MAX_UNKNOWNS as DIRECT_MAX_UNKNOWNS
from taichi_gear.density.options import SaveOptions, Scheme
from taichi_gear.density.pathint import CHECKPOINT_NAME
from taichi_gear.density.stationary import DEFAULT_METHOD, METHODS
from taichi_gear.density.stationary import DEFAULT_TOL as STATIONARY_TOLS
from taichi_gear.density.transient import run_pi_checked
from taichi_gear.grid import Grid, default_ranges, parse_grid, parse_range
from taichi_gear.initial import parse_init
from taichi_gear.io import read_npz
from taichi_gear.params import ParamError
from taichi_gear.progress import stage_reporter
from taichi_gear.runs import CheckpointOptions, steps_per_period, whole_number
from taichi_gear.trust import DEFAULT_TOL as TOL_DEFAULT
from taichi_gear.trust import exit_code
from taichi_gear.viz.pdf import negative_summary

USES_PARAMS = True

DEFAULT_GRID = "auto"
DEFAULT_DT = 0.05
DEFAULT_PERIODS = 1000
DEFAULT_CHECKPOINT_EVERY = 100
DEFAULT_SNAPSHOT_EVERY = 10
MIN_NODES = 1024          # --max-nodes: allowed range (32x32 cells ... 100 million nodes, about 0.8 GB per array)
MAX_NODES = 100_000_000


def add_arguments(p):
    p.add_argument("--grid", default=DEFAULT_GRID, metavar="NTHxNPHI",
                   help="cells in theta x phi (default auto: cells per sigma of the PDF, bounded by memory)")
    p.add_argument("--max-nodes", type=int_arg, default=None, metavar="N",
                   help=f"cap on the automatic grid's nodes (default {autogrid.MAX_NODES_STATIONARY} for "
                        f"--stationary, where a refinement the error estimate asks for may take "
                        f"{autogrid.REFINE_HEADROOM:g}x it; {autogrid.MAX_NODES_TRANSIENT} for time stepping, "
                        f"refinements included: a few minutes on 2 cores); raise it on a bigger machine or a GPU; "
                        f"not with --grid")
    p.add_argument("--theta-range", default=None, metavar="A,B", help="theta box (default: from the job's physics)")
    p.add_argument("--phi-range", default=None, metavar="A,B", help="phi box (default: from the job's physics)")
    p.add_argument("--dt", type=float, default=None,
                   help=f"time step 1/K (default {DEFAULT_DT}; --stationary: {DEFAULT_STATIONARY_DT} or the nearest 1/K "
                        f"whose contact rotation per step is away from a multiple of pi)")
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
    add_keep_checkpoint(p)
    p.add_argument("--resume", action="store_true",
                   help="continue from DIR/checkpoint.npz (--stationary: from DIR/stationary_state/); an error when "
                        "there is none")
    p.add_argument("--quiet", action="store_true", help="no progress lines (as --progress none)")
    add_progress_argument(p)
    p.add_argument("--stationary", action="store_true",
                   help="solve for the asymptotic periodic PDF (fixed point of the one-period operator) instead of stepping")
    p.add_argument("--tol", type=float, default=TOL_DEFAULT,
                   help=f"tolerance on the L1 error estimate (difference to a solve with {COARSE:g}x the cells per "
                        f"axis): unreliable above it, warning above tol/2 (default {TOL_DEFAULT:g})")
    p.add_argument("--arnoldi-tol", type=float, default=None,
                   help=f"--stationary: solver tolerance (the residual target for twolevel, default "
                        f"{STATIONARY_TOLS['twolevel']:g}; ARPACK's for arnoldi, default {STATIONARY_TOLS['arnoldi']:g})")
    p.add_argument("--error-estimate", default="auto", choices=("auto", "on", "off"),
                   help="second solve at coarser resolution (stationary: auto = on; time stepping: auto = when cheap)")
    p.add_argument("--method", default=DEFAULT_METHOD, choices=METHODS,
                   help="--stationary: two-level cycles on energy shells (default; progress with residual and ETA), "
                        "restarted Arnoldi on the period operator, or direct (one sparse LU of the block-cyclic "
                        f"system: exact, for small grids only, K x cells <= {DIRECT_MAX_UNKNOWNS})")
    p.add_argument("--mixing", action="store_true",
                   help="--stationary: also |mu2| of the period map and the mixing time -1/ln|mu2| in periods (the "
                        "time scale of switching between coexisting orbits; about the cost of the solve again)")
    p.add_argument("--accept-unreliable", action="store_true", help="exit 0 even when the result is unreliable")
    p.add_argument("--out", required=True, metavar="DIR", help="output directory")


def _explicit(args):
    shape = None if args.grid in (None, "auto") else parse_grid(args.grid)
    tr = parse_range(args.theta_range, "--theta-range") if args.theta_range else None
    pr = parse_range(args.phi_range, "--phi-range") if args.phi_range else None
    return shape, tr, pr


def _node_cap(args) -> dict:
    """The ``max_nodes`` keyword of the checked runs when --max-nodes is given (else their own default)."""
    return {} if args.max_nodes is None else dict(max_nodes=args.max_nodes)


def _checkpoint_periods(out: Path, grid=None):
    """The periods the run in ``out`` first asked for, from its checkpoint; ParamError when there is none."""
    path = out / CHECKPOINT_NAME
    if not path.exists():
        raise ParamError(f"--resume: no checkpoint in {str(out)!r} ({CHECKPOINT_NAME} missing; {NO_CHECKPOINT_HINT}); "
                         f"run without --resume to start at t = 0")
    f = read_npz(path, "checkpoint (run without --resume to start at t = 0)")
    return int(f["periods"]) if "periods" in f else None


INIT_BOX_FACTOR = 10.0   # with an automatic box, an initial PDF must lie mostly within this many default boxes


def _check_before_kernels(args, params, init, shape, tr, pr, dt):
    """Every check that needs no kernel, before the pilot or any solve runs (ParamError, exit 2)."""
    save = _save_options(args)
    if dt is not None and not args.stationary:
        save.check_steps(steps_per_period(dt))
    (a, b), (c, d) = default_ranges(params)
    f = INIT_BOX_FACTOR
    if args.stationary and args.init is None:
        return      # no --init: the stationary solve starts from its own vector (Boltzmann or pilot), not fig6
    box = Grid(theta_min=tr[0] if tr else f * a, theta_max=tr[1] if tr else f * b, n_theta=shape[0] if shape else 16,
               phi_min=pr[0] if pr else f * c, phi_max=pr[1] if pr else f * d, n_phi=shape[1] if shape else 16)
    init.check_on(box)


def _save_options(args, out_dir=None):
    """The SaveOptions of the parsed options (checked: ParamError naming the option)."""
    return SaveOptions(out_dir=out_dir, snapshots_per_period=args.snapshots_per_period,
                       snapshot_every=args.snapshot_every)


def run(args) -> int:
    params = args.params
    shape, tr, pr = _explicit(args)
    dt, periods = _checked_args(args, shape)
    init = parse_init(args.init, params)
    out = Path(args.out)
    periods = _resumed_periods(args, out, periods)
    check_out_dir(out, "--out")
    _check_before_kernels(args, params, init, shape, tr, pr, dt)
    if args.stationary:
        return _run_stationary(args, params, shape, tr, pr, dt, init)
    est = {"auto": "auto", "on": True, "off": False}[args.error_estimate]
    with warnings_once() as caught:
        res, v = run_pi_checked(params, periods=periods, dt=dt, shape=shape, theta_range=tr, phi_range=pr, init=init,
                                tol=args.tol, estimate=est, progress=progress_mode(args),
                                scheme=Scheme(interp=args.interp, flow=args.flow, cache=False if args.no_cache else "auto",
                                              clip_negative=args.clip_negative),
                                save=_save_options(args, args.out),
                                checkpoint=CheckpointOptions(every=args.checkpoint_every or DEFAULT_CHECKPOINT_EVERY,
                                                             resume=args.resume),
                                renormalise=args.renormalise, arch=args.arch, **_node_cap(args))
    _print_transient(res, v, args)
    for msg in caught.new(v.reason):
        print(f"pi: warning: {msg}")
    drop_checkpoint(Path(args.out) / CHECKPOINT_NAME, args.keep_checkpoint, prefix="pi: ")
    print(f"{v.status}: {v.reason}")
    return exit_code(v.status, args.accept_unreliable)


def _checked_args(args, shape):
    """The options checked before anything runs: (Δt or None for the stationary default, --periods or None)."""
    if args.stationary:
        given = [o for o, v in (("--periods", args.periods), ("--checkpoint-every", args.checkpoint_every),
                                ("--renormalise", args.renormalise or None),
                                ("--clip-negative", args.clip_negative or None)) if v is not None]
        if given:
            raise ParamError(f"{given[0]} does not apply to --stationary (it solves for the fixed point directly, "
                             f"with no periods to step); allowed: leave it out")
    elif args.mixing:
        raise ParamError("--mixing is a property of the stationary period map; allowed: with --stationary")
    dt = args.dt if args.dt is not None else (None if args.stationary else DEFAULT_DT)
    if dt is not None:
        steps_per_period(dt)
    if args.periods is not None:
        whole_number("periods", args.periods, 1)
    CheckpointOptions(every=args.checkpoint_every)
    if not 0 < args.tol < 2:
        raise ParamError(f"--tol {args.tol}; allowed: 0 < tol < 2 (an L1 distance of PDFs)")
    if args.max_nodes is not None:
        if shape is not None:
            raise ParamError("--max-nodes caps the automatic grid; allowed: leave out either --grid or --max-nodes")
        if not MIN_NODES <= args.max_nodes <= MAX_NODES:
            raise ParamError(f"--max-nodes {args.max_nodes}; allowed: {MIN_NODES} <= N <= {MAX_NODES}")
    if args.arnoldi_tol is not None and not 0 < args.arnoldi_tol < 1:
        raise ParamError(f"--arnoldi-tol {args.arnoldi_tol}; allowed: 0 < tol < 1")
    return dt, args.periods


def _resumed_periods(args, out: Path, periods):
    """The periods to run: --periods, else with --resume those the checkpoint asked for, else DEFAULT_PERIODS; a
    --resume without a state to resume from is refused."""
    if args.resume and args.stationary:
        if not (out / CHECKPOINT_DIR).is_dir():
            raise ParamError(f"--resume: no stationary solver state in {str(out)!r} ({CHECKPOINT_DIR}/ missing: the "
                             f"run finished or never started); run without --resume to start afresh")
    elif args.resume:
        first = _checkpoint_periods(out)
        if periods is None:
            if first is None:
                raise ParamError(f"--resume: the checkpoint in {str(out)!r} does not record its periods; "
                                 f"give --periods")
            periods = first
            print(f"pi: --resume: continuing to the {periods} periods the run asked for", file=sys.stderr)
    return DEFAULT_PERIODS if periods is None else periods


def _print_transient(res, v, args) -> None:
    """What a time-stepping run chose and found: grid, mass, diffusion, error estimate, gear metrics, negative
    values, where it wrote and how fast."""
    m = res.meta
    t = m["timings"]
    g = m["grid"]
    print(f"pi: chosen: grid {g['n_theta']}x{g['n_phi']} on theta [{g['theta_min']:.4g}, {g['theta_max']:.4g}], "
          f"phi [{g['phi_min']:.4g}, {g['phi_max']:.4g}], dt {m['dt']:g} ({m['choice'].get('reason', '')})")
    bk = m["bookkeeping"]
    print(f"pi: {m['periods']} periods; mass {bk['mass_initial']:.6g} -> {bk['mass_final']:.6g}, left the grid "
          f"{bk['mass_lost_total']:.3g}; numerical diffusion r = {m['diagnostics'].get('end', {}).get('r', float('nan')):.3g}")
    if m.get("error_estimate"):
        e = m["error_estimate"]
        cg = e["coarse_grid"]
        print(f"pi: error estimate: L1 {e['l1']:.3g} between the final PDF and the run on {cg['n_theta']}x{cg['n_phi']} "
              f"(tol {args.tol:g})")
    if m.get("gear") and v.status != "unreliable":
        print(f"pi: {gear_line(m['gear'])}")
    print(f"pi: {negative_line(res.arrays['pdf'], (g['theta_max'] - g['theta_min']) / g['n_theta'] * (g['phi_max'] - g['phi_min']) / g['n_phi'], bk)}")
    cache = (f"plus {t.get('cache_build_s', 0.0):.1f} s building the periodic cache" if m["cache_used"]
             else "no periodic cache")
    print(f"pi: wrote {res.out_dir}/result.npz ({t['wall_s']:.1f} s of time stepping, {cache}; "
          f"{t['ns_per_node_update']:.0f} ns per node update)")


def negative_line(pdf, cell_area, book=None, what="final PDF") -> str:
    """'negative values: min -0.8% of the peak, negative mass 2.1e-03 (final PDF); over the run ...'."""
    n = negative_summary(pdf, cell_area)
    text = (f"negative values: min {n['min_over_peak']:.2%} of the peak, negative mass {n['negative_mass']:.2g} "
            f"({what})")
    if book and "max_neg_mass" in book:
        text += f"; largest negative mass over the run {book['max_neg_mass']:.2g}"
    return text


def report_stationary(r, say, caught, out_dir, say_last=None) -> None:
    """The lines of a ``run_stationary_checked`` result through ``say``: what was chosen, the metrics with their
    error estimates, the negative values, each warning once, where it was written; the status line LAST (through
    ``say_last``, default ``say``)."""
    m = r.meta
    lines = summary_lines(m)
    for line in lines[:-1]:
        say(line)
    say(negative_line(r.arrays["pdf"], r.grid.cell_area, what="phase 0"))
    for msg in caught.new("\n".join(lines)):
        say(f"warning: {msg}")
    say(f"wrote {out_dir}/result.npz")
    (say_last or say)(lines[-1])


def _run_stationary(args, params, shape, tr, pr, dt, init) -> int:
    with warnings_once() as caught:
        r = run_stationary_checked(params, shape=shape, theta_range=tr, phi_range=pr, dt=dt, interp=args.interp,
                                   flow=args.flow, init=init if args.init is not None else None,
                                   arnoldi_tol=args.arnoldi_tol, tol=args.tol, method=args.method,
                                   estimate=args.error_estimate != "off",
                                   out_dir=args.out, arch=args.arch, cache=False if args.no_cache else "auto",
                                   resume=args.resume,
                                   progress=stage_reporter(progress_mode(args), "stationary",
                                                           lines=lambda s: print(f"stationary: {s}", flush=True)),
                                   mixing=args.mixing, **_node_cap(args))
    report_stationary(r, lambda s: print(f"stationary: {s}"), caught, args.out, say_last=print)
    return exit_code(r.status, args.accept_unreliable)


if __name__ == "__main__":  # pragma: no cover
    from taichi_gear.cli import main
    sys.exit(main(["pi"] + sys.argv[1:]))
