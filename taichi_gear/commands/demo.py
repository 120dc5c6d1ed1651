"""The main job on its defaults (Table 1, Fig. 6 start): PI time stepping with its animation, the stationary periodic
PDF, and a summary figure.

Writes DIR/pi (time stepping on a box that holds the PDF over the run, snapshots twice per period, pdf.gif + pdf.mp4),
DIR/stationary (the fixed point of the one-period operator, as taichi-gear pi --stationary: grid from the physics,
error estimate) and DIR/summary.png (the PDF after the time stepping, the stationary PDF, and the marginals of
both). Each part prints the status that trust.assess earns it (the rules of taichi-gear pi); the exit code is 0
when every part is ok or has a warning, 3 when one is unreliable (unless --accept-unreliable).

A demo always starts fresh (it overwrites an earlier one in DIR); --resume continues the time stepping of an earlier
demo in DIR from its checkpoint (kept with --keep-checkpoint; a finished demo removes it) and reuses its stationary
solve when the settings agree.
--quick runs the time-stepped part (20 periods) and the summary, without the stationary solve.

Examples:
  taichi-gear demo --out outputs/demo
  taichi-gear demo --quick --out outputs/demo-quick
  taichi-gear demo --out outputs/demo --keep-checkpoint && taichi-gear demo --out outputs/demo --periods 80 --resume
                                                                (continue the kept demo to 80 periods)
"""
from __future__ import annotations

import json
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from taichi_gear.commands.common import (NO_CHECKPOINT_HINT, add_keep_checkpoint, add_progress_argument, check_out_dir,
                                         drop_checkpoint, int_arg, progress_mode, warnings_once)
from taichi_gear.commands.pi import negative_line, report_stationary
from taichi_gear.density.checked import run_stationary_checked
from taichi_gear.density.pathint import CHECKPOINT_NAME, CheckpointOptions, SaveOptions, steps_per_period
from taichi_gear.density.transient import run_pi_checked
from taichi_gear.grid import parse_grid
from taichi_gear.initial import default_init
from taichi_gear.io import RunResult, Status, atomic_write_text, read_result
from taichi_gear.metrics import landscape_metrics
from taichi_gear.params import GearParams, ParamError
from taichi_gear.progress import stage_reporter
from taichi_gear.timings import claim
from taichi_gear.trust import STATUSES, exit_code
from taichi_gear.viz.animation import animate_result, params_text
from taichi_gear.viz.maps import value_text
from taichi_gear.viz.summary import SummaryPanel, summary_figure

USES_PARAMS = True

# Every part of the default demo earns status ok at these settings (checked by scripts/time_demo.py).
DEMO_PERIODS = 40          # periods of time stepping from the Fig. 6 start
DEMO_DT = 0.25             # PI step of the time-stepped run (long steps: least numerical diffusion, README)
DEMO_SNAPSHOTS = 2         # snapshots (animation frames) per period
DEMO_GRID = "auto"         # box and cells of the time stepping from autogrid.transient_choice, as taichi-gear pi
DEMO_LAM = 1e-4            # noise of the demo unless --set lam= is given: the paper's larger level (it found the
#                            effect of λ marginal). At Table 1's λ = 1e-5 the time-stepped PDF draws filaments
#                            thinner than the cells PI affords on a CPU: its error estimate is L1 0.04-0.25 at
#                            6-40 periods on 688x232 (unreliable); the stationary PDF at 1e-5 is resolved (ok, L1 0.0094).
STATIONARY_GRID = "auto"   # cells per sigma of the stationary PDF from autogrid (16 at Table 1), as pi --stationary
STATIONARY_METHOD = "twolevel"   # the faster eigen-solver (density.aggregation)
STATIONARY_TOL = 3e-8      # its residual target (the two-level default): the solver term of the error estimate,
#                            residual x relaxation max(coarse, 2/δ) per solve, is then 4e-4 in all; at 2e-7 it was
#                            2.7e-3 and pushed the demo's L1 estimate to 0.0104 (> tol/2: warning)
QUICK = dict(periods=20, grid="auto")


def add_arguments(p):
    p.add_argument("--out", default="outputs/demo", metavar="DIR", help="output directory (default outputs/demo)")
    p.add_argument("--quick", action="store_true",
                   help=f"coarse grid ({QUICK['grid']}), {QUICK['periods']} periods, no stationary solve: "
                        f"{claim('demo --quick')}")
    p.add_argument("--periods", type=int_arg, default=None,
                   help=f"time-stepped periods (default {DEMO_PERIODS}; --quick {QUICK['periods']})")
    p.add_argument("--grid", default=None, metavar="NTHxNPHI",
                   help=f"grid of the time stepping (default {DEMO_GRID}: from the physics, as taichi-gear pi)")
    p.add_argument("--stationary-grid", default=None, metavar="NTHxNPHI",
                   help=f"grid of the stationary solve (default {STATIONARY_GRID}: from the physics, as pi "
                        f"--stationary; or --grid when given)")
    p.add_argument("--no-stationary", action="store_true", help="skip the stationary solve")
    add_keep_checkpoint(p)
    p.add_argument("--resume", action="store_true",
                   help="continue an earlier demo in DIR (its time stepping from the checkpoint; its stationary solve "
                        "is reused when the settings agree)")
    p.add_argument("--cmap", default=None, metavar="NAME", help="colour map (default viridis; jet for the paper's look)")
    p.add_argument("--quiet", action="store_true", help="no progress lines (as --progress none)")
    add_progress_argument(p)
    p.add_argument("--accept-unreliable", action="store_true",
                   help="exit 0 even when a part is unreliable (default: exit 3)")


def _stationary_settings(params, shape) -> dict:
    return dict(params=params.to_dict(), shape=list(shape) if shape else None, method=STATIONARY_METHOD,
                tol=STATIONARY_TOL)


def _same_stationary(path: Path, settings: dict) -> bool:
    try:
        return json.loads((path / SETTINGS_FILE).read_text()) == settings and (path / "result.npz").exists()
    except (FileNotFoundError, OSError, ValueError):
        return False


SETTINGS_FILE = "demo_settings.json"


def _err(meta, status):
    """The ± of P(Θ > β) from a result's error estimate (None without one, or for an unreliable result)."""
    e = ((meta.get("error_estimate") or {}).get("metrics") or {}).get("mass_upper")
    return None if e is None or status == "unreliable" else float(e)


def run(args) -> int:
    """The demo: settings, the output folder, time stepping, the stationary solve, the summary figure."""
    tic = time.perf_counter()
    d = _settings(args)
    _prepare_out(args, d)
    say = print
    if not d.lam_given:
        say(f"demo: lam = {DEMO_LAM:g}, the paper's larger noise level (--set lam=1e-5 for Table 1's own: its "
            f"time-stepped PDF is finer than the cells PI affords here, and the demo then says unreliable)")
    statuses = {}
    panel, lm, statuses["time stepping"] = _time_stepping(args, d, say)
    parts = [panel]
    ls = None
    if d.do_stat:
        panel, ls, statuses["stationary solve"] = _stationary(args, d, say)
        parts.append(panel)
    _summary(args, d, parts, lm, ls, say)
    worst = max(statuses.values(), key=STATUSES.index)
    say(f"{worst}: demo done in {time.perf_counter() - tic:.0f} s; " + ", ".join(f"{k} {v}" for k, v in statuses.items()))
    return exit_code(worst, args.accept_unreliable)


@dataclass
class _Demo:
    """What the demo runs: the gear, its periods and grids, whether it solves the stationary PDF, where it writes."""

    p: GearParams
    lam_given: bool
    periods: int
    shape: tuple | None
    do_stat: bool
    sshape: tuple | None
    out: Path
    ck: Path


def _settings(args) -> _Demo:
    """The demo's settings from its arguments, checked before any kernel runs."""
    p = args.params
    lam_given = any(str(item).split("=", 1)[0].strip() == "lam" for item in (getattr(args, "set", None) or []))
    if not lam_given:
        p = p.replace(lam=DEMO_LAM)
    periods = args.periods if args.periods is not None else (QUICK["periods"] if args.quick else DEMO_PERIODS)
    if periods < 1:
        raise ParamError(f"--periods {periods}; allowed: integer >= 1")
    gtext = args.grid or (QUICK["grid"] if args.quick else DEMO_GRID)
    stext = args.stationary_grid or args.grid
    if args.cmap:
        import matplotlib  # lazy: matplotlib (~0.5 s), for figures only
        if args.cmap not in matplotlib.colormaps:
            raise ParamError(f"--cmap {args.cmap!r} is not a matplotlib colour map; e.g. viridis, magma, jet")
    steps_per_period(DEMO_DT)
    out = Path(args.out)
    return _Demo(p=p, lam_given=lam_given, periods=periods, shape=None if gtext == "auto" else parse_grid(gtext),
                 do_stat=not (args.no_stationary or args.quick),
                 sshape=parse_grid(stext) if stext and stext != "auto" else None, out=out,
                 ck=out / "pi" / CHECKPOINT_NAME)


def _prepare_out(args, d: _Demo) -> None:
    """Refuse a --resume with nothing to continue or a folder that is not the tool's; a fresh demo drops the
    earlier one's checkpoint."""
    if args.resume and not d.ck.exists():
        raise ParamError(f"--resume: {str(d.out)!r} holds no earlier demo to continue ({d.ck} missing; "
                         f"{NO_CHECKPOINT_HINT}); run without --resume")
    check_out_dir(d.out, "--out")
    if not args.resume and ((d.out / "pi" / "result.npz").exists() or d.ck.exists()):
        print(f"demo: {d.out} holds an earlier demo; starting fresh (--resume continues it instead)", file=sys.stderr)
        d.ck.unlink(missing_ok=True)


def _time_stepping(args, d: _Demo, say):
    """1. Time stepping from the Fig. 6 start on a box that holds the PDF over the run, with snapshots and the
    animation: (summary panel, landscape metrics of the final PDF, status)."""
    with warnings_once() as caught:
        res, v = run_pi_checked(d.p, periods=d.periods, dt=DEMO_DT, shape=d.shape, init=default_init(d.p),
                                save=SaveOptions(out_dir=d.out / "pi", snapshots_per_period=DEMO_SNAPSHOTS, snapshot_every=1),
                                checkpoint=CheckpointOptions(every=10, resume=args.resume), progress=progress_mode(args),
                                arch=args.arch)
    grid = res.grid
    bk = res.meta["bookkeeping"]
    est = res.meta.get("error_estimate") or {}
    say(f"demo: PI time stepping on {grid.n_theta}x{grid.n_phi}, theta [{grid.theta_min:.3g}, {grid.theta_max:.3g}], "
        f"phi [{grid.phi_min:.3g}, {grid.phi_max:.3g}]; mass left the grid {bk['mass_lost_total']:.2g}"
        + (f"; error estimate L1 {est['l1']:.2g}" if est else ""))
    say(f"demo: PI {negative_line(res.arrays['pdf'], grid.cell_area, bk)}")
    for msg in caught.new(v.reason):
        say(f"demo: PI warning: {msg}")
    say(f"demo: PI time stepping: {v.status}: {v.reason}")
    drop_checkpoint(d.ck, args.keep_checkpoint, say, prefix="demo: ")
    for f in animate_result(d.out / "pi", cmap=args.cmap):
        say(f"demo: wrote {f}")
    lm = landscape_metrics(res.arrays["pdf"], grid.theta, grid.phi, d.p.beta, d.p.kappa)
    panel = SummaryPanel(f"PDF at t = {d.periods} periods, from the Fig. 6 start", grid, res.arrays["pdf"], v.status,
                         lm["mass_upper"], _err(res.meta, v.status))
    return panel, lm, v.status


def _stationary(args, d: _Demo, say):
    """2. The stationary periodic PDF by the rules of pi --stationary (reused on --resume when its settings are
    the same): (summary panel, landscape metrics at phase 0, status)."""
    sdir = d.out / "stationary"
    settings = _stationary_settings(d.p, d.sshape)
    if args.resume and _same_stationary(sdir, settings):
        a, m = read_result(sdir)
        st = RunResult(status=Status.parse(m["status"]), message=m["message"], arrays=a, meta=m)
        say(f"demo: stationary: reused {sdir} (same settings): {m['status']}: {m['message']}")
    else:
        (sdir / SETTINGS_FILE).unlink(missing_ok=True)
        with warnings_once() as caught:
            st = run_stationary_checked(d.p, shape=d.sshape, method=STATIONARY_METHOD, arnoldi_tol=STATIONARY_TOL,
                                        out_dir=sdir, arch=args.arch,
                                        progress=stage_reporter(progress_mode(args), "demo: stationary",
                                                                lines=lambda s: say(f"demo: stationary: {s}")))
        report_stationary(st, lambda s: say(f"demo: stationary {s}"), caught, sdir)
        atomic_write_text(sdir / SETTINGS_FILE, json.dumps(settings))
    sgrid = st.grid
    pdf_st = st.arrays["pdf"]
    ls = landscape_metrics(pdf_st, sgrid.theta, sgrid.phi, d.p.beta, d.p.kappa)
    mean = (st.meta.get("metrics") or {}).get("mass_upper")
    # the estimate's ± is that of the period mean: the phase-0 value is shown beside it without one
    note = "" if mean is None else f"period mean {value_text(mean, _err(st.meta, st.meta['status']), '.4f')}"
    panel = SummaryPanel("stationary periodic PDF, phase 0", sgrid, pdf_st, st.meta["status"], ls["mass_upper"], None,
                         note)
    return panel, ls, st.meta["status"]


def _summary(args, d: _Demo, parts, lm, ls, say) -> None:
    """3. The summary figure and its line."""
    p = d.p
    title = (f"Table 1 gear{'' if p.to_dict() == type(p)().to_dict() else ' (modified)'}: {params_text(p.to_dict())}"
             f"\nP(Θ > β) at t = {d.periods}: {lm['mass_upper']:.3f}")
    if ls is not None:
        title += f"; stationary: {ls['mass_upper']:.3f} (both at phase 0)"
    path = summary_figure(d.out / "summary.png", p.beta, parts, title, cmap=args.cmap)
    say(f"demo: wrote {path}")
    say(f"demo: P(theta > beta) at t = {d.periods}: {lm['mass_upper']:.3f}"
        + (f"; stationary: {ls['mass_upper']:.3f} (both at phase 0)" if ls is not None else ""))
