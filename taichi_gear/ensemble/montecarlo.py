"""Monte Carlo ensembles of eq. (11) and their histograms on a ``Grid`` (the MC side of Sect. 6.1).

``run_mc`` simulates N independent paths with the RKM scheme of eq. (16), the same deterministic step as
path integration (``flow='exact'``: the exact piecewise-linear flow map; ``'rk4'``: RK4 with switch
location, Sect. 5.2), followed by the noise increment ``Φ += λ √Δt Z``; ``'em'`` is Euler–Maruyama,
eq. (15), allowed only for step sizes where it is stable (``em_dt_max``). One Taichi thread runs one
path; the paths never travel to the host during a run. Histograms are accumulated in the kernel:

* snapshots at given times (whole steps), each with N samples;
* the final histogram (t = periods), split into B independent path batches (``pdf_batches``);
* the period-averaged histogram: K phases per period over the last M periods (default: the last period,
  K = steps per period, i.e. the states at t = T − 1 + Δt, ..., T), also split into the B batches.

A histogram becomes a PDF as ``counts / (N_samples · cell_area)`` with N_samples including the samples off
the grid, so the mass on the grid is 1 − ``mass_outside`` (as for path integration, nothing is
renormalised).

Stepper (``flow='exact'``): by default (``stepper='table'``, ``kernels/mc_tab.py``) a step inside one
region of eq. (3) is the tabulated per-phase affine map of the exact flow, used where a certificate proves
that the path cannot reach Θ = ±β within the step; the other steps (about 1-4 % for Table 1 at Δt = 0.01)
run the exact crossing solver. The paths equal those of ``stepper='direct'`` (the crossing solver in every
step, ``kernels/mc.py``) to round-off. The table stepper also counts impacts and separations per path and
offers an f32 state (``precision='f32'``, for GPUs; histograms stay i64 counts). Paths run in chunks of
``chunk_paths`` (sequentially, each chunk from t = 0 to the end); the per-path random streams depend only on
the global path index, so the result does not depend on the chunk size. With a time-varying stiffness
(``kappa_amp`` != 0) the table stepper tabulates the exact per-phase contact maps (``linear.contact_tables``)
and, for its crossing steps, the exact maps over the sub-steps of the direct stepper's substepped RK4
(``linear.step_maps``), locating a switch by the region's Taylor polynomial (``kernels.mc_tab.kt_sub_events``):
the paths then agree with the direct ones to the direct's RK4 accuracy (~1e-8 β per period), are closer to an
independent DOP853 solution (tests/ensemble/test_mc_tab.py), and run at about the speed of a = 0.

Randomness: the counter-based generator of ``kernels/rng.py``; initial states are drawn *in the kernel*
from the ``GaussInit`` (counter 0, draws 2, 3 of each path), the noise of step s from counter s, draw 0.
The normals: ``normal='ziggurat'`` (default; Marsaglia–Tsang, 1024 layers, about 9 ns per path-step cheaper
in the table step than the inverse CDF) or ``'icdf'`` (AS241 inverse CDF, what runs before the ziggurat used: their
records regenerate bit for bit with it); recorded in meta["normal"]. A run is therefore a pure function of
(params, grid, dt, scheme, paths, seed, init, normal): independent of the thread schedule and of how the steps are split into launches,
reproduced by the numpy twin ``reference.mc`` (uniforms bit for bit, states to ~1e-13 relative: libm
log/cos/sin differ by an ulp or so), and resumable exactly from a checkpoint. Across archs the same holds
up to the ulp-level differences of the transcendental functions.
"""
from __future__ import annotations

import math
import time
import warnings
from pathlib import Path

import numpy as np

from taichi_gear import backend
from taichi_gear.ensemble.gear_samples import GearSamples
from taichi_gear.grid import Grid
from taichi_gear.initial import GaussInit, parse_init
from taichi_gear.io import RunResult, save_result
from taichi_gear.numerics import SEED_MAX
from taichi_gear.params import GearParams, ParamError
from taichi_gear.progress import period_progress
from taichi_gear.reference import flow as rflow
from taichi_gear.runs import (PROGRESS_SECONDS, CheckpointOptions,  # noqa: F401  (steps_per_period: public here too)
                              Progress, load_checkpoint, save_checkpoint, steps_per_period,
                              whole_number)
from taichi_gear.trust import MASS_UNRELIABLE, STATUSES, never_seen

__all__ = ["run_mc", "MCResult", "em_dt_max", "max_paths", "steps_per_period", "FLOWS", "STEPPERS", "PRECISIONS",
           "DEFAULT_BATCHES", "CHECKPOINT_NAME"]

# ---- tuning constants ------------------------------------------------------------------------------
FLOWS = ("exact", "rk4", "em")
STEPPERS = ("table", "direct")   # exact flow: tabulated per-phase affine steps + crossing solver, or the solver every step
NORMALS = ("ziggurat", "icdf")   # normal generator of the noise and the start (kernels/rng.py)
DEFAULT_NORMAL = "ziggurat"
PRECISIONS = ("f64", "f32")      # state of the paths (table stepper only); histograms are always i64 counts
DEFAULT_CHUNK_PATHS = 2**24      # paths simulated at once (device memory); more paths run as sequential chunks
DEFAULT_BATCHES = 8          # independent path batches with their own histograms (noise estimate, compare.py)
DEFAULT_SNAPSHOTS = 20       # default snapshots: t = 0 and up to this many equally spaced whole periods
EM_DAMPING_RTOL = 0.1        # EM allowed when its spurious energy growth ω²Δt per unit time is <= this · δ
MEMORY_FRACTION = 0.5        # use at most this fraction of the available RAM
BYTES_PER_PATH = 96          # state + counters on the device (32 B) + host copy at checkpoints (32 B) + savez buffer (32 B)
MAX_PATHS = 2**31 - 1        # the kernels index paths with i32 loop counters
CHUNK_SECONDS = 0.5          # aim for kernel launches of about this length (progress, Ctrl-C latency)
MASS_OUTSIDE_WARN = 1e-3     # warn when more than this fraction of the samples fell off the grid
CHECKPOINT_NAME = "checkpoint.npz"
_SCHEME_CODES = {"exact": 0, "rk4": 1, "em": 2}   # kernels.flow SCHEME_EXACT / SCHEME_RK4, kernels.mc SCHEME_EM


MCResult = RunResult  # the shared result type (status, message, arrays, meta, out_dir)


# ---- checks ----------------------------------------------------------------------------------------
def em_dt_max(p: GearParams) -> float:
    """Largest Δt for which ``flow='em'`` is allowed: EM_DAMPING_RTOL · δ / ω², ω² = 2κ.

    In contact the Euler–Maruyama amplification matrix [[1, Δt], [−ω²Δt, 1 − δΔt]] has determinant
    1 − δΔt + ω²Δt², so the oscillation energy changes by that factor per step: a rate −δ + ω²Δt per unit
    time instead of the physical −δ. The spurious growth ω²Δt must stay below EM_DAMPING_RTOL · δ,
    otherwise the stationary contact variance (∝ 1/(δ − ω²Δt)) is off by more than that fraction or diverges
    (NUMERICS.md: EM diverges at Δt = 0.01 with Table 1).
    """
    return EM_DAMPING_RTOL * p.delta / (2.0 * p.kappa)


def _hist_bytes(grid: Grid, batches: int, n_snap: int) -> int:
    cells = grid.shape[0] * grid.shape[1]
    return 8 * cells * (2 * batches + n_snap) * 3  # device + host copy + result PDFs


def max_paths(grid: Grid, batches: int = DEFAULT_BATCHES, n_snapshots: int = DEFAULT_SNAPSHOTS + 1) -> int:
    """Most paths this machine's available RAM allows (MEMORY_FRACTION of it, BYTES_PER_PATH each)."""
    free = MEMORY_FRACTION * backend.available_memory() - _hist_bytes(grid, batches, n_snapshots)
    return int(max(0, min(MAX_PATHS, free // BYTES_PER_PATH)))


def _int_arg(v, name, lo, hi=None):
    """``v`` as an int in lo..hi; ParamError naming the argument ``name`` (an integer type only: 2.0 is refused)."""
    return whole_number(name, v, lo, hi, strict=True)


def _step_of_time(t, dt, n_total, name="snapshot_times"):
    k = round(t / dt)
    if not (math.isfinite(t) and 0 <= k <= n_total and abs(k * dt - t) <= 1e-9 * max(1.0, abs(t))):
        raise ParamError(f"`{name}`: time {t!r} is not a whole step k·dt in [0, periods]; allowed: multiples of dt={dt!r}")
    return int(k)


def _validate(params, grid, dt, periods, paths, seed, init, flow, snapshot_times, mean_periods, mean_phases,
              out_dir, checkpoint_every, resume, batches, stepper=None, precision="f64", chunk_paths=None,
              keep_paths=False, normal=DEFAULT_NORMAL):
    if not isinstance(params, GearParams):
        raise ParamError(f"params must be a GearParams, got {type(params).__name__}")
    if not isinstance(grid, Grid):
        raise ParamError(f"grid must be a taichi_gear.grid.Grid, got {type(grid).__name__}")
    if flow not in FLOWS:
        raise ParamError(f"`flow` = {flow!r} is not supported; allowed: {', '.join(FLOWS)}")
    spp = steps_per_period(dt)
    periods = _int_arg(periods, "periods", 1)
    paths = _int_arg(paths, "paths", 1)
    seed = _int_arg(seed, "seed", 0, SEED_MAX)
    batches = _int_arg(batches, "batches", 1)
    if batches > paths:
        raise ParamError(f"`batches` = {batches} exceeds `paths` = {paths}; allowed: 1 <= batches <= paths")
    mean_periods = _int_arg(mean_periods, "mean_periods", 1, periods)
    mean_phases = spp if mean_phases is None else _int_arg(mean_phases, "mean_phases", 1, spp)
    if spp % mean_phases:
        raise ParamError(f"`mean_phases` = {mean_phases} must divide the steps per period {spp} (1/dt)")
    if flow == "em" and dt > em_dt_max(params):
        raise ParamError(
            f"`dt` = {dt!r} is unstable for `flow` em: Euler–Maruyama amplifies the contact oscillation by "
            f"sqrt(1 − δΔt + ω²Δt²) per step; allowed: dt <= {em_dt_max(params):.3g} "
            f"(= {EM_DAMPING_RTOL}·delta/(2·kappa): spurious energy growth ω²Δt <= {EM_DAMPING_RTOL}·δ); "
            f"use `flow` exact or rk4")
    if isinstance(init, GaussInit):
        ginit = init
    elif init is None or isinstance(init, str):
        ginit = parse_init(init, params)
    else:
        raise ParamError(f"`init` must be a GaussInit or a spec string, got {type(init).__name__}")
    ginit.check_on(grid)
    n_total = periods * spp
    if snapshot_times is None:
        every = max(1, math.ceil(periods / DEFAULT_SNAPSHOTS))
        snapshot_times = sorted(set(range(0, periods + 1, every)) | {periods})
    snap_steps = sorted({_step_of_time(float(t), dt, n_total) for t in snapshot_times})
    if checkpoint_every is not None:
        _int_arg(checkpoint_every, "checkpoint_every", 1)
    ckpt = CheckpointOptions(every=checkpoint_every, resume=resume)
    ckpt.check_out_dir(out_dir)
    checkpoint_every = ckpt.every
    if stepper is None:
        stepper = "table" if flow == "exact" else "direct"
    if stepper not in STEPPERS:
        raise ParamError(f"`stepper` = {stepper!r} is not supported; allowed: {', '.join(STEPPERS)}")
    if stepper == "table" and flow != "exact":
        raise ParamError(f"`stepper` table tabulates the exact flow; allowed with `flow` exact only (got `flow` {flow})")
    if precision not in PRECISIONS:
        raise ParamError(f"`precision` = {precision!r} is not supported; allowed: {', '.join(PRECISIONS)}")
    if precision == "f32" and stepper != "table":
        raise ParamError("`precision` f32 needs `stepper` table (the direct kernels keep an f64 state)")
    if normal not in NORMALS:
        raise ParamError(f"`normal` = {normal!r} is not supported; allowed: {', '.join(NORMALS)}")
    contact = None
    if stepper == "table" and params.time_varying:       # k(t): per-phase contact maps (raises before any kernel)
        from taichi_gear.linear import contact_tables  # lazy: linear imports scipy.special (~0.07 s)
        contact = (contact_tables(params, round(1.0 / dt)), _contact_sub_maps(params, dt))
    limit = max_paths(grid, batches, len(snap_steps))
    if chunk_paths is not None:
        chunk_paths = _int_arg(chunk_paths, "chunk_paths", 1, MAX_PATHS)
        if chunk_paths > limit:
            raise ParamError(f"`chunk_paths` = {chunk_paths} exceeds what this machine's memory allows; allowed: "
                             f"`chunk_paths` <= {limit} ({BYTES_PER_PATH} B per path)")
    chunk = min(paths, chunk_paths if chunk_paths is not None else min(DEFAULT_CHUNK_PATHS, max(1, limit)))
    if paths > MAX_PATHS:
        raise ParamError(f"`paths` = {paths}: allowed: `paths` <= {MAX_PATHS} (the kernels count paths in 32-bit "
                         f"integers; more paths: run several seeds and pool them)")
    if chunk > limit or (keep_paths and paths > limit):
        raise ParamError(f"`paths` = {paths} exceeds what this machine's memory allows; allowed: `paths` <= "
                         f"{limit} "
                         f"({BYTES_PER_PATH} B per path, {MEMORY_FRACTION:.0%} of {backend.available_memory() / 2**30:.1f} GiB available)")
    if flow != "em":
        _check_flow_params(params)
    return dict(spp=spp, periods=periods, paths=paths, seed=seed, batches=batches, mean_periods=mean_periods,
                mean_phases=mean_phases, init=ginit, n_total=n_total, snap_steps=snap_steps,
                checkpoint_every=checkpoint_every, stepper=stepper, precision=precision, chunk=chunk, contact=contact,
                normal=normal)


def _contact_sub_maps(params, dt):
    """Contact sub-step maps of the table stepper's k(t) crossing solver (``kernels.mc_tab.kt_sub_events``):
    SC (K, n, 6) = (E11 − 1, E12, E21, E22, c1, c2) of the exact contact flow over sub-step j of phase k, from
    t = k Δt + j h (h = Δt/n, n = ``kernels.mc_tab.sub_steps``), in b = B(Θ) of eq. (3); the maps of
    ``linear.step_maps`` with K·n phases per period."""
    from taichi_gear.kernels.mc_tab import sub_steps  # lazy: kernels/ imports Taichi (~0.4 s)
    from taichi_gear.linear import step_maps  # lazy: linear imports scipy.special (~0.07 s)
    K = round(1.0 / dt)
    n = sub_steps(float(dt), params.kappa, params.kappa_amp, params.delta)
    E, c = step_maps(params, K=K * n)
    SC = np.stack([E[:, 0, 0] - 1.0, E[:, 0, 1], E[:, 1, 0], E[:, 1, 1], c[:, 0], c[:, 1]], axis=1)
    return np.ascontiguousarray(SC.reshape(K, n, 6))


def _check_flow_params(params):
    """Parameters the closed-form flow refuses (resonance) fail here, before any kernel runs."""
    rflow.flow_exact(np.zeros(1), np.zeros(1), 0.0, 1e-3, params)


# ---- progress --------------------------------------------------------------------------------------
# ---- checkpoints -----------------------------------------------------------------------------------
def _settings(params, grid, dt, flow, v):
    """What must agree between a checkpoint and the run that resumes it (``runs.fingerprint``)."""
    return dict(params=params.to_dict(), grid=grid.to_dict(), dt=float(dt), flow=flow, paths=v["paths"],
                seed=v["seed"], batches=v["batches"], init=v["init"].spec, stepper=v["stepper"],
                precision=v["precision"], chunk_paths=v["chunk"],
                # the generator only when not icdf: checkpoints written before the choice existed (icdf) still resume
                **({} if v["normal"] == "icdf" else dict(normal=v["normal"])))


def _load_checkpoint(path, settings, v, hist_from, hist_stride):
    """The arrays of the checkpoint ``path`` made ready for this run: the same ``settings`` (``runs.load_checkpoint``),
    a step this run can continue from, its averaging window and snapshot histograms carried over."""
    ck, old = load_checkpoint(path, settings)
    step = int(ck["step"])
    chunk = int(ck["chunk"]) if "chunk" in ck else 0
    ck["chunk"] = chunk
    if chunk > 0:
        step = v["n_total"] + 1          # earlier chunks ran to the end: nothing of them may change
    if step > v["n_total"] and chunk == 0:
        raise ParamError(f"`periods` = {v['periods']}: the checkpoint {str(path)!r} is already at period "
                         f"{step / v['spp']:g}; allowed: `periods` >= {math.ceil(step / v['spp'])}")
    # period-averaged histogram: keep it if accumulated with the same window, else it must not have started yet
    if (int(old["hist_from"]), int(old["hist_stride"])) != (hist_from, hist_stride):
        if step >= hist_from:
            raise ParamError(f"`resume`: the averaging window of this run (from period {hist_from / v['spp']:g}) starts "
                             f"before the checkpoint (period {step / v['spp']:g}) but the checkpoint averaged another "
                             f"window; allowed: the same `periods`/`mean_periods`, or a window starting after the checkpoint")
        ck["counts_mean"][:] = 0
        ck["outside_mean"][:] = 0
    if chunk > 0 and int(old.get("n_total", -1)) != v["n_total"]:
        raise ParamError(f"`periods` = {v['periods']}: the checkpoint {str(path)!r} is of a run in several path chunks "
                         f"(`chunk_paths`) whose earlier chunks ended at period {old.get('n_total', 0) / v['spp']:g}; "
                         f"allowed: the same `periods` (a chunked run cannot be extended)")
    # snapshots: those before the checkpoint must have been taken by it
    old_steps = [int(s) for s in ck["snap_steps"]]
    snap = np.zeros((len(v["snap_steps"]),) + ck["counts_mean"].shape[1:], np.int64)
    snap_out = np.zeros(len(v["snap_steps"]), np.int64)
    for i, s in enumerate(v["snap_steps"]):
        if s in old_steps:
            snap[i] = ck["counts_snap"][old_steps.index(s)]
            snap_out[i] = ck["outside_snap"][old_steps.index(s)]
        elif s <= step:
            raise ParamError(f"`resume`: snapshot time {s / v['spp']:g} lies before the checkpoint "
                             f"(period {step / v['spp']:g}) and was not recorded; allowed: snapshot times after it")
    ck["counts_snap"], ck["outside_snap"] = snap, snap_out
    ck["step"] = int(ck["step"])
    return ck


# ---- the run ---------------------------------------------------------------------------------------
def run_mc(params: GearParams, grid: Grid, *, dt: float, periods: int, paths: int, seed: int = 0, init=None,
           flow: str = "exact", snapshot_times=None, mean_periods: int = 1, mean_phases: int | None = None,
           out_dir=None, checkpoint_every: int | None = None, resume: bool = False, progress: bool | str = True,
           batches: int = DEFAULT_BATCHES, keep_paths: bool = False, arch: str | None = None,
           stepper: str | None = None, precision: str = "f64", chunk_paths: int | None = None,
           normal: str = DEFAULT_NORMAL) -> MCResult:
    """Monte Carlo ensemble of eq. (11) with in-kernel histograms on ``grid``.

    Parameters
    ----------
    params : GearParams
    grid : Grid
        Histogram cells (the PI grid, so results compare node by node).
    dt : float
        Time step; 1/dt must be an integer (steps per forcing period).
    periods : int
        Simulated time T = periods (forcing period 1), from t = 0.
    paths : int
        Number of paths N (checked against the available memory).
    seed : int
        0 <= seed < 2^63; the run is a pure function of the seed (counter RNG, see module docstring).
    init : GaussInit, str or None
        Initial PDF (``initial.parse_init`` spec; None: the Fig. 6 start).
    flow : {'exact', 'rk4', 'em'}
        Deterministic part of the step: exact flow map or RK4 with switch (RKM, eq. 16), or Euler–Maruyama
        (eq. 15, only for dt <= ``em_dt_max(params)``).
    snapshot_times : sequence of float or None
        Times (whole steps in [0, periods]) of the snapshot histograms; None: 0 and up to DEFAULT_SNAPSHOTS
        equally spaced whole periods including the end.
    mean_periods, mean_phases : int
        Period average over the last M periods at K phases per period (K divides 1/dt; default K = 1/dt).
    out_dir : path or None
        Write ``result.npz`` + ``meta.json`` (io.save_result) and checkpoints here.
    checkpoint_every : int or None
        Write ``out_dir/checkpoint.npz`` (path states, histograms, step) every this many periods; a checkpoint
        is always written at the end when ``out_dir`` is given, so a finished run can be extended.
    resume : bool
        Continue from ``out_dir/checkpoint.npz`` (identical, bit for bit, to an uninterrupted run); without a
        checkpoint the run starts fresh (and says so in the message).
    progress : bool or {'bar', 'lines', 'none', 'auto'}
        Progress on stderr (``taichi_gear.progress``): a line every PROGRESS_SECONDS, a tqdm bar, or nothing; True
        is 'auto' (a bar on a terminal, else lines), False 'none'.
    batches : int
        B independent path batches, each with its own final and period-averaged histogram.
    keep_paths : bool
        Also return (and save) the final states ``theta_paths``, ``phi_paths`` (N,).
    arch : str or None
        Taichi arch for ``backend.ensure`` (default: keep the current init, else $TAICHI_GEAR_ARCH or cpu).
    stepper : {'table', 'direct'} or None
        How the exact flow is stepped: tabulated affine steps with the crossing solver only where a crossing
        cannot be ruled out (default for ``flow='exact'``), or the crossing solver in every step ('direct',
        the only choice for rk4/em). Both give the same paths to round-off.
    precision : {'f64', 'f32'}
        Type of the path state (f32 only with the table stepper; histograms stay exact i64 counts).
    normal : {'ziggurat', 'icdf'}
        Normal generator of the noise and the initial states (``kernels/rng.py``): the ziggurat (default,
        cheaper) or the AS241 inverse CDF (earlier runs). Same distribution, other numbers.
    chunk_paths : int or None
        Paths simulated at once (default min(paths, DEFAULT_CHUNK_PATHS, memory limit)); the chunks run one
        after the other with the same per-path random streams, so the result does not depend on it.

    Returns
    -------
    MCResult
        arrays: theta (Nθ,), phi (NΦ,), pdf, pdf_mean (Nθ, NΦ), snapshots (S, Nθ, NΦ), snapshot_times (S,),
        marg_theta, marg_phi (of pdf), marg_theta_mean, marg_phi_mean (of pdf_mean), paths (), pdf_batches,
        pdf_mean_batches (B, Nθ, NΦ) with their sample counts samples_batches, samples_mean_batches (B,),
        mass_outside, mass_outside_mean (), mass_outside_snapshots (S,), region_mass (3,) = fractions of paths
        in Θ < −β, |Θ| <= β, Θ > β at the end; with ``keep_paths`` also theta_paths, phi_paths (N,).
        Table stepper: impacts_mean, separations_mean () = impacts/separations per path over the run, both
        contacts; impacts_sides_mean, separations_sides_mean (2,) = the same for the drive side (Θ > β) and the back
        side (Θ < −β) (and impacts_paths, separations_paths (N,) int32, both sides, with ``keep_paths``);
        meta["gear"]: ``analysis.gear_summary`` of the ensemble: mesh force and transmission error over the path
        states at the ``runs.gear_phase_steps`` phases of the last period (``window``, ``times``); separations
        (exits from Θ > β) and back-side impacts (entries into Θ < −β) per period from the table stepper's
        counters over the whole run (``counts_window``; None with the direct stepper, ``note_counts``);
        meta["timings"]["fallback_fraction"]
        = fraction of the steps that ran the crossing solver.
    """
    t_wall = time.perf_counter()
    v = _validate(params, grid, dt, periods, paths, seed, init, flow, snapshot_times, mean_periods, mean_phases,
                  out_dir, checkpoint_every, resume, batches, stepper, precision, chunk_paths, keep_paths, normal)
    run = _MCRun(params, grid, dt, flow, v, out_dir, keep_paths)
    run.allocate(arch)
    run.start(resume)
    n_total, n_chunks = run.n_total, len(run.chunks)
    prog = period_progress("mc", n_total * n_chunks, run.spp, mode=progress, start=run.step + run.chunk0 * n_total)
    for ci in range(run.chunk0, n_chunks):
        run.start_chunk(ci)
        for ev in run.events():
            run.advance(ev, prog)
            run.at_event()
        run.finish_chunk()
    prog.update(n_total * n_chunks, f"{prog.rate(n_total * n_chunks) * run.C:.3g} path-steps/s", force=True)
    arrays = run.assemble()
    wall = time.perf_counter() - t_wall
    gear_m = run.gear.result(run.tot, v["periods"], run.tabulated, run.N)
    status, msg = mc_status(float(arrays["mass_outside"]), float(arrays["mass_outside_mean"]), run.nan_paths, run.N,
                            metrics=gear_m)
    if msg:
        warnings.warn(msg, RuntimeWarning, stacklevel=2)
    message = run.message(msg, wall)
    meta = run.meta(status, message, wall, gear_m)
    if run.out is not None:
        save_result(run.out, arrays, meta)
    return MCResult(status=status, message=message, arrays=arrays, meta=meta,
                    out_dir=str(out_dir) if out_dir is not None else None)


class _MCRun:
    """The state of one ``run_mc``: the checked settings ``v``, the device histograms and step tables, the host
    totals of the finished path chunks, the kept final states, the gear samples and the timings. ``allocate`` and
    ``start`` (from t = 0 or from the checkpoint); per path chunk ``start_chunk``, then for each of its ``events``
    (snapshot, checkpoint, gear phase, end) ``advance`` and ``at_event``, then ``finish_chunk``; ``assemble`` makes
    the arrays, ``message`` and ``meta`` the rest of the result."""

    def __init__(self, params, grid, dt, flow, v, out_dir, keep_paths):
        self.params, self.grid, self.dt, self.flow, self.v, self.keep_paths = params, grid, dt, flow, v, keep_paths
        self.spp, self.n_total, self.N, self.B = v["spp"], v["n_total"], v["paths"], v["batches"]
        self.tabulated, self.f32 = v["stepper"] == "table", v["precision"] == "f32"
        self.stride = self.spp // v["mean_phases"]
        self.hist_from = self.n_total - v["mean_periods"] * self.spp + self.stride
        self.n_mean = v["mean_periods"] * v["mean_phases"]          # samples per path in the period average
        self.snap_steps = v["snap_steps"]
        self.out = Path(out_dir) if out_dir is not None else None
        self.ck_path = self.out / CHECKPOINT_NAME if self.out is not None else None
        self.settings = _settings(params, grid, dt, flow, v)
        self.C = C = v["chunk"]
        self.chunks = [(c0, min(C, self.N - c0)) for c0 in range(0, self.N, C)]

    def allocate(self, arch):
        """The backend, the zeroed device histograms (period mean, snapshots, final; counts and samples off the grid
        per batch) and fallback counter, the ziggurat tables and, for the table stepper, its step tables."""
        if self.out is not None:
            self.out.mkdir(parents=True, exist_ok=True)
        self.binfo = backend.ensure(arch)
        import taichi as ti  # lazy: Taichi (~0.4 s)

        from taichi_gear.kernels import mc as K  # lazy: kernels/ imports Taichi (~0.4 s)
        from taichi_gear.kernels import mc_tab as KT
        from taichi_gear.kernels import rng as KR
        self.ti, self.kmc, self.ktab = ti, K, KT
        g, B, S = self.grid, self.B, max(1, len(self.snap_steps))
        self.gargs = (g.theta_min, 1.0 / g.dtheta, g.phi_min, 1.0 / g.dphi)
        self.real = ti.f32 if self.f32 else ti.f64
        self.lanes = KT.lanes_for(self.C, self.binfo.get("arch") in ("x64", "arm64", "cpu"),
                                  ti.lang.impl.current_cfg().cpu_max_num_threads)
        self.c_mean, self.o_mean = ti.ndarray(ti.i64, shape=(B,) + g.shape), ti.ndarray(ti.i64, shape=(B,))
        self.c_snap, self.o_snap = ti.ndarray(ti.i64, shape=(S,) + g.shape), ti.ndarray(ti.i64, shape=(S,))
        self.c_final, self.o_final = ti.ndarray(ti.i64, shape=(B,) + g.shape), ti.ndarray(ti.i64, shape=(B,))
        self.n_fb = ti.ndarray(ti.i64, shape=(1,))
        for a in (self.c_mean, self.o_mean, self.c_snap, self.o_snap, self.c_final, self.o_final, self.n_fb):
            a.fill(0)
        self.zig = 1 if self.v["normal"] == "ziggurat" else 0
        self.tZ = KR.zig_tables()
        if self.tabulated:
            self._tables()

    def _tables(self):
        """The table stepper's per-phase tables (``kernels.mc_tab.build_tables``); with k(t) the exact per-phase
        contact maps in their place and the sub-step maps of its crossing steps (free play in closed form)."""
        ti, KT, p, dt, spp = self.ti, self.ktab, self.params, float(self.dt), self.spp
        tabs = (ti.ndarray(ti.f64, shape=(2, 4)), ti.ndarray(ti.f64, shape=(2, spp, 2)),
                ti.ndarray(ti.f64, shape=(spp, 2)), ti.ndarray(ti.f64, shape=(KT.N_CONST,)),
                ti.ndarray(ti.f64, shape=(spp, 4)), ti.ndarray(ti.f64, shape=(spp,)))   # P, D, U, Q, PK, W
        KT.build_tables(*tabs, dt, p.beta, p.delta, p.eps, p.kappa)
        self.tabs, self.sub = tabs, None
        if self.v["contact"] is not None:
            ct, SC = self.v["contact"]
            host = [a.to_numpy() for a in tabs[1:]]
            ct.fill(dt, *host)
            for a, h in zip(tabs[1:], host):
                a.from_numpy(h)
            tSF = ti.ndarray(ti.f64, shape=SC.shape[:2] + (2,))
            KT.build_sub_tables(tSF, dt, p.beta, p.delta, p.eps, p.kappa)
            tSC = ti.ndarray(ti.f64, shape=SC.shape)
            tSC.from_numpy(SC)
            self.sub = (tSF, tSC)

    def start(self, resume):
        """Where the run starts: t = 0 of the first chunk, or the checkpoint's chunk and step where ``resume`` finds
        one (its histograms and totals loaded); the counters, the checkpoint steps and the gear samples."""
        # impacts/separations: (drive side Θ > β, back side Θ < −β) totals over the paths; *_sq: Σ of squares per path
        self.tot = dict(region=np.zeros(3, np.int64), impacts=np.zeros(2, np.int64),
                        separations=np.zeros(2, np.int64), impacts_sq=np.zeros(2), separations_sq=np.zeros(2))
        self.kept = dict(theta=[], phi=[], imp=[], sep=[])
        self.chunk0, self.step, self.note, self.ck = 0, 0, "", None
        if resume and self.ck_path.exists():
            self._resume()
        elif resume:
            self.note = "no checkpoint found, started fresh; "
        self.path_steps = self.timed_steps = 0
        self.t_compile = self.t_kernel = 0.0
        self.first = True                          # the first launch compiles: timed apart
        ce = self.v["checkpoint_every"]
        self.ck_steps = set(range(ce * self.spp, self.n_total, ce * self.spp)) if ce else set()
        self.gear = GearSamples(self.params, self.n_total, self.spp, self.dt, self.N)
        if self.ck is not None and (self.chunk0 > 0 or self.step >= self.gear.steps[0]):
            self.gear.missed = True    # the states of earlier chunks or phases before the checkpoint were not kept
        self.th = self.ph = self.imp = self.sep = None

    def _resume(self):
        ck = self.ck = _load_checkpoint(self.ck_path, self.settings, self.v, self.hist_from, self.stride)
        self.chunk0, self.step = ck["chunk"], ck["step"]
        for a, k in ((self.c_mean, "counts_mean"), (self.o_mean, "outside_mean"), (self.c_final, "counts_final"),
                     (self.o_final, "outside_final"), (self.n_fb, "fallback")):
            if k in ck:
                a.from_numpy(ck[k])
        if self.snap_steps:
            self.c_snap.from_numpy(ck["counts_snap"])
            self.o_snap.from_numpy(ck["outside_snap"])
        if "region_done" in ck:
            self.tot["region"] = ck["region_done"].copy()
            if np.shape(ck["impacts_done"]) != (2,):
                raise ParamError(f"`resume`: the checkpoint {str(self.ck_path)!r} counts impacts without their side (an "
                                 f"older version); allowed: start afresh")
            for k in ("impacts", "separations", "impacts_sq", "separations_sq"):
                self.tot[k] = np.array(ck[f"{k}_done"])
            if self.keep_paths and self.chunk0 > 0:
                if "kept_theta" not in ck:
                    raise ParamError(f"`resume`: the checkpoint is in path chunk {self.chunk0 + 1} and did not keep "
                                     f"the final states of the earlier chunks; allowed: resume without keep_paths")
                for k in self.kept:
                    if f"kept_{k}" in ck:
                        self.kept[k].append(ck[f"kept_{k}"])
        self.note = (f"resumed from period {self.step / self.spp:g}"
                     + (f" of path chunk {self.chunk0 + 1}/{len(self.chunks)}" if self.chunk0 else "") + "; ")

    def start_chunk(self, ci):
        """Path chunk ci: its states on the device (the checkpoint's where it resumes, else drawn in the kernel from
        the start PDF), its crossing counters, the totals of the earlier chunks that its checkpoints hold, and the
        snapshot at t = 0."""
        ti, p0_n = self.ti, self.chunks[ci]
        self.ci, (self.p0, n) = ci, p0_n
        if self.th is None or self.th.shape[0] != n:
            self.th, self.ph = ti.ndarray(self.real, shape=(n,)), ti.ndarray(self.real, shape=(n,))
            self.imp, self.sep = ti.ndarray(ti.i32, shape=(n, 2)), ti.ndarray(ti.i32, shape=(n, 2))
        self.imp.fill(0)
        self.sep.fill(0)
        ck = self.ck
        if ck is not None and ci == self.chunk0:
            self.th.from_numpy(ck["theta_paths"].astype(np.float32 if self.f32 else np.float64))
            self.ph.from_numpy(ck["phi_paths"].astype(np.float32 if self.f32 else np.float64))
            if "impacts_paths" in ck:
                if ck["impacts_paths"].shape != (n, 2):
                    raise ParamError(f"`resume`: the checkpoint {str(self.ck_path)!r} counts impacts without their "
                                     f"side (an older version); allowed: start afresh")
                self.imp.from_numpy(ck["impacts_paths"])
                self.sep.from_numpy(ck["separations_paths"])
        else:
            self.step = 0
            v, ini = self.v, _init_args(self.v["init"])
            if self.f32:
                self.ktab.init_paths_real(self.th, self.ph, v["seed"], self.p0, *ini, self.tZ, self.real, self.zig)
            else:
                self.kmc.init_paths(self.th, self.ph, v["seed"], self.p0, *ini, self.tZ, self.zig)
        self.step0 = self.step
        self.base = dict(cf=self.c_final.to_numpy(), of=self.o_final.to_numpy(), nkept=len(self.kept["theta"]),
                         **{k: np.array(a, copy=True) for k, a in self.tot.items()})
        if self.step == 0:
            self._snap_if_due(0)
        self.launch = 1                              # the first launch compiles; keep it short

    def events(self):
        """The steps after the current one where the chunk stops: snapshots, checkpoints, gear phases, the end."""
        stops = set(self.snap_steps) | self.ck_steps | {self.n_total} | set(self.gear.steps)
        return sorted(e for e in stops if e > self.step)

    def advance(self, ev, prog):
        """The chunk's paths from the current step to step ``ev``, in launches of about CHUNK_SECONDS each."""
        v, n, dt = self.v, self.chunks[self.ci][1], float(self.dt)
        kargs = (*self.params.kernel_args, self.params.lam)      # β, δ, ε, κ, a, ψ, λ
        while self.step < ev:
            m = int(min(ev - self.step, self.launch))
            t1 = time.perf_counter()
            if self.tabulated:
                self.ktab.advance_tab(self.th, self.ph, self.imp, self.sep, v["seed"], self.p0, self.N, self.step, m,
                                      dt, *self.tabs, *kargs, self.hist_from, self.stride, self.c_mean, self.o_mean,
                                      self.n_fb, *self.gargs, self.tZ, self.real, self.lanes, self.zig, sub=self.sub)
            else:
                self.kmc.advance(self.th, self.ph, v["seed"], self.p0, self.N, self.step, m, dt,
                                 _SCHEME_CODES[self.flow], *kargs, self.hist_from, self.stride, self.c_mean,
                                 self.o_mean, *self.gargs, self.tZ, self.zig)
            self.ti.sync()
            el = time.perf_counter() - t1
            if self.first:
                self.t_compile, self.first = el, False
            else:
                self.t_kernel += el
                self.timed_steps += m * n
            self.launch = int(min(2**30, max(1, m * CHUNK_SECONDS / max(el, 1e-6))))
            self.step += m
            done = self.step + self.ci * self.n_total
            prog.update(done, f"{prog.rate(done) * self.C:.3g} path-steps/s")

    def at_event(self):
        """At an event step: the snapshot, the gear sample and the checkpoint that are due."""
        self._snap_if_due(self.step)
        if self.step in self.gear.steps:
            self.gear.add(self.step, self.th.to_numpy(), self.p0)
        if self.step in self.ck_steps:
            self._write_checkpoint()

    def _histogram(self, lane0, n_lanes, counts, outside):
        args = (self.th, self.ph, self.p0, self.N, lane0, n_lanes, counts, outside, *self.gargs)
        (self.ktab.histogram_real if self.f32 else self.kmc.histogram)(*args)

    def _snap_if_due(self, s):
        if s in self.snap_steps:
            self._histogram(self.snap_steps.index(s), 1, self.c_snap, self.o_snap)

    def _write_checkpoint(self):
        """The chunk's path states and counters at the current step, the histograms, and the totals of the earlier
        chunks (``base``: a resumed chunk adds its own again)."""
        s, ci, base, kept, snaps = self.step, self.ci, self.base, self.kept, self.snap_steps
        config = dict(hist_from=self.hist_from, hist_stride=self.stride, step=s, chunk=ci, n_total=self.n_total)
        extra = {}
        if self.keep_paths and ci > 0:
            extra = {f"kept_{k}": np.concatenate(kept[k][:base["nkept"]]) for k in kept if kept[k][:base["nkept"]]}
        arrays = dict(step=np.array(s, np.int64), chunk=np.array(ci, np.int64),
                      theta_paths=self.th.to_numpy(), phi_paths=self.ph.to_numpy(),
                      impacts_paths=self.imp.to_numpy(), separations_paths=self.sep.to_numpy(),
                      counts_mean=self.c_mean.to_numpy(), outside_mean=self.o_mean.to_numpy(),
                      counts_final=base["cf"], outside_final=base["of"], fallback=self.n_fb.to_numpy(),
                      counts_snap=self.c_snap.to_numpy()[:len(snaps)], outside_snap=self.o_snap.to_numpy()[:len(snaps)],
                      snap_steps=np.array(snaps, np.int64), region_done=base["region"],
                      **{f"{k}_done": base[k] for k in ("impacts", "separations", "impacts_sq", "separations_sq")},
                      **extra)
        save_checkpoint(self.ck_path, arrays, self.settings, config)

    def finish_chunk(self):
        """The chunk at the end: its final histogram, its paths' regions and crossing counts added to the totals,
        its final states kept where asked, and the last chunk's checkpoint."""
        tot, tabulated = self.tot, self.tabulated
        self.path_steps += (self.n_total - self.step0) * self.chunks[self.ci][1]
        self._histogram(0, self.B, self.c_final, self.o_final)
        thp = self.th.to_numpy().astype(np.float64)
        beta = self.params.beta
        with np.errstate(invalid="ignore"):
            tot["region"] += np.array([np.sum(thp < -beta), np.sum(np.abs(thp) <= beta), np.sum(thp > beta)])
        if tabulated:
            ip, sp = self.imp.to_numpy().astype(np.int64), self.sep.to_numpy().astype(np.int64)
            tot["impacts"] += ip.sum(0)
            tot["separations"] += sp.sum(0)
            tot["impacts_sq"] += (ip.astype(float) ** 2).sum(0)
            tot["separations_sq"] += (sp.astype(float) ** 2).sum(0)
            ip, sp = ip.sum(1).astype(np.int32), sp.sum(1).astype(np.int32)    # per path, both sides
        if self.keep_paths:
            self.kept["theta"].append(thp)
            self.kept["phi"].append(self.ph.to_numpy().astype(np.float64))
            if tabulated:
                self.kept["imp"].append(ip)
                self.kept["sep"].append(sp)
        if self.ck_path is not None and self.ci == len(self.chunks) - 1:
            self._write_checkpoint()

    def assemble(self) -> dict:
        """The arrays of the result (``run_mc``'s Returns) from the device histograms and the host totals."""
        g, N, B, n_mean, tot, kept = self.grid, self.N, self.B, self.n_mean, self.tot, self.kept
        A, S = g.cell_area, len(self.snap_steps)
        lane_paths = np.array([((b + 1) * N + B - 1) // B - (b * N + B - 1) // B for b in range(B)], np.int64)
        cf, of = self.c_final.to_numpy(), self.o_final.to_numpy()
        cm, om = self.c_mean.to_numpy(), self.o_mean.to_numpy()
        cs, os_ = self.c_snap.to_numpy()[:S], self.o_snap.to_numpy()[:S]
        assert np.array_equal(cf.sum((1, 2)) + of, lane_paths), "lane sizes of the kernel and the host disagree"
        pdf = cf.sum(0) / (N * A)
        pdf_mean = cm.sum(0) / (N * n_mean * A)
        arrays = dict(
            theta=g.theta, phi=g.phi, pdf=pdf, pdf_mean=pdf_mean,
            snapshots=cs / (N * A), snapshot_times=np.array(self.snap_steps, float) * self.dt,
            marg_theta=pdf.sum(1) * g.dphi, marg_phi=pdf.sum(0) * g.dtheta,
            marg_theta_mean=pdf_mean.sum(1) * g.dphi, marg_phi_mean=pdf_mean.sum(0) * g.dtheta,
            snap_marg_theta=cs.sum(2) / N * (g.dphi / A), snap_marg_phi=cs.sum(1) / N * (g.dtheta / A),
            paths=np.array(N, np.int64),
            pdf_batches=cf / (lane_paths[:, None, None] * A), samples_batches=lane_paths,
            pdf_mean_batches=cm / (lane_paths[:, None, None] * n_mean * A), samples_mean_batches=lane_paths * n_mean,
            mass_outside=np.array(of.sum() / N), mass_outside_mean=np.array(om.sum() / (N * n_mean)),
            mass_outside_snapshots=os_ / N, region_mass=tot["region"] / N,
        )
        if self.tabulated:
            arrays.update(impacts_mean=np.array(tot["impacts"].sum() / N),
                          separations_mean=np.array(tot["separations"].sum() / N),
                          impacts_sides_mean=tot["impacts"] / N, separations_sides_mean=tot["separations"] / N)
        if self.keep_paths:
            arrays.update(theta_paths=np.concatenate(kept["theta"]), phi_paths=np.concatenate(kept["phi"]))
            if self.tabulated:
                arrays.update(impacts_paths=np.concatenate(kept["imp"]), separations_paths=np.concatenate(kept["sep"]))
        self.nan_paths = int(N - tot["region"].sum())     # a NaN state is in none of the three regions
        arrays["nan_paths"] = np.array(self.nan_paths, np.int64)
        self.mass_outside = float(arrays["mass_outside"])
        return arrays

    def message(self, msg, wall) -> str:
        v, n = self.v, len(self.chunks)
        return (f"{self.note}{self.N} paths x {v['periods']} periods (dt={self.dt!r}, {self.flow}, {v['stepper']} "
                f"stepper, {v['precision']}" + (f", {n} path chunks" if n > 1 else "") + f", {v['normal']} normals"
                + f") in {wall:.1f} s; mass off grid {self.mass_outside:.3g}" + (f"; {msg}" if msg else ""))

    def meta(self, status, message, wall, gear_m) -> dict:
        v, flow, N = self.v, self.flow, self.N
        fb_frac = float(self.n_fb.to_numpy()[0]) / max(1, self.n_total * N) if self.tabulated else float("nan")
        return dict(
            kind="mc", method="mc", status=status, flow=flow, dtype=v["precision"], message=message,
            params=self.params.to_dict(), grid=self.grid.to_dict(), dt=float(self.dt),
            steps_per_period=self.spp, periods=v["periods"], paths=N, seed=v["seed"], scheme=flow,
            init=v["init"].spec, stepper=v["stepper"], chunk_paths=self.C, chunks=len(self.chunks),
            batches=self.B, mean_periods=v["mean_periods"], mean_phases=v["mean_phases"],
            snapshot_times=list(np.array(self.snap_steps, float) * self.dt),
            arch=self.binfo.get("arch"), precision=v["precision"],
            normal=v["normal"],
            rng="counter-based SplitMix64 hash of (seed, path, step, draw) + "
                + ("Marsaglia-Tsang ziggurat normal, 1024 layers" if v["normal"] == "ziggurat"
                   else "AS241 inverse normal CDF") + " (kernels/rng.py)",
            resumed_from_step=int(self.ck["step"]) if self.ck is not None else 0, nan_paths=self.nan_paths,
            timings=dict(wall_s=wall, compile_s=self.t_compile, kernel_s=self.t_kernel, path_steps=self.path_steps,
                         path_steps_per_s=(self.timed_steps / self.t_kernel if self.t_kernel > 0 else float("nan")),
                         fallback_fraction=fb_frac),
            gear=gear_m,
        )


NAN_UNRELIABLE = 0.01    # fraction of paths with a NaN state above which an MC result is unreliable


def mc_status(mass_outside: float, mass_outside_mean: float, nan_paths: int, paths: int, metrics=None) -> tuple:
    """(status, message) of an MC run by the rules PI results meet (``trust``): samples off the grid are mass that
    left the box ('warning' above MASS_OUTSIDE_WARN, 'unreliable' above trust.MASS_UNRELIABLE); any path that ended
    NaN (a step that needed more than MAX_SEGMENTS crossings: counted apart from the samples off the grid, which they
    would otherwise join) is a warning, more than NAN_UNRELIABLE of them unreliable; an infinite metric (``metrics``,
    e.g. the gear metrics: the states overflowed) is unreliable (NaN there means 'not measured': a resumed run past
    its window), except the mean time between events that never happened (``trust.never_seen``)."""
    worst = max(mass_outside, mass_outside_mean)
    status, msgs = "ok", []

    def worse(s):
        nonlocal status
        status = max(status, s, key=STATUSES.index)
    if nan_paths > 0:
        frac = nan_paths / max(1, paths)
        worse("unreliable" if frac > NAN_UNRELIABLE else "warning")
        msgs.append(f"{nan_paths} of {paths} paths ({frac:.2g}) ended NaN: their step needed more than MAX_SEGMENTS "
                    f"region crossings; they count as off the grid")
    if not math.isfinite(worst) or worst > MASS_UNRELIABLE:
        worse("unreliable")
        msgs.append(f"{worst:.3g} of the samples fell off the grid (more than {MASS_UNRELIABLE:g}): the grid does not "
                    f"hold the PDF; widen the grid ranges")
    elif worst > MASS_OUTSIDE_WARN:
        worse("warning")
        msgs.append(f"{worst:.3g} of the samples fell off the grid (more than {MASS_OUTSIDE_WARN}); widen the grid ranges")
    bad = sorted(k for k, v in (metrics or {}).items()
                 if isinstance(v, (int, float)) and not isinstance(v, bool) and math.isinf(v)
                 and not never_seen(k, v, metrics))
    if bad:
        worse("unreliable")
        msgs.append(f"infinite: {', '.join(bad)} (the states overflowed)")
    return status, "; ".join(msgs)


def _init_args(ini):
    return ini.mt, ini.mp, ini.st, ini.sp
