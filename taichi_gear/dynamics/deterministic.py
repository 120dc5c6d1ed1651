"""Deterministic ensembles of eq. (10) (λ = 0): stroboscopic maps and stroboscopic clouds (basin maps: ``basins``).

The stroboscopic map S advances a state (Θ, Φ) given at phase t0 (mod 1) over one forcing period with the
exact piecewise-linear flow; S^m is its m-th iterate. Many states run in parallel in one Taichi kernel
(``kernels.det``); ``engine='numpy'`` runs the plain twin (``reference.det``), used by the tests.

Scales. Θ is measured in units of β and Φ in units of ``v_orbit = sqrt(2·4πδ·2β)`` (the speed the mean
torque 4πδ gives over the whole free play; it bounds the speed of orbits that bounce on one side only,
P(m, 1, 0), see ``search_box``). All tolerances of ``orbits`` and of the basin map are in these units.

References
----------
Naess, A., Kolnes, F. E., Mo, E. (2007). Stochastic spur gear dynamics by numerical path integration.
Journal of Sound and Vibration 302(4-5), 936-950. Equation, section and figure numbers are the paper's.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from taichi_gear import backend
from taichi_gear.io import read_result, save_result
from taichi_gear.params import GearParams, ParamError
from taichi_gear.reference import det as ref

__all__ = ["STEPS_PER_PERIOD", "ENGINES", "Ensemble", "state_scales", "search_box", "run_ensemble",
           "strobe", "stroboscopic_cloud", "save_ensemble", "load_ensemble"]

STEPS_PER_PERIOD = 1       # exact-flow steps per forcing period (the exact map handles any number of crossings
                           # per step up to its MAX_SEGMENTS guard; more steps only cost time)
ENGINES = ("taichi", "numpy")
PHI_BOX_FACTOR = 1.25      # search box: margin on the largest orbit speed
TWO_SIDED_SPEED = 4.0      # fast P(1,1,1) speed estimate 4β/(1 − 2t_c): a 1-period round trip wall to wall


# ---------------------------------------------------------------------------------------------- scales, box
def state_scales(p: GearParams) -> tuple[float, float]:
    """Scales (sΘ, sΦ) = (β, v_orbit) used to measure distances in the (Θ, Φ) plane.

    ``v_orbit = sqrt(16πδβ)``; for δ → 0 it falls back on ``max(ε/π, 1e-3 ωβ)`` so it stays positive.
    """
    v = math.sqrt(16.0 * math.pi * p.delta * p.beta)
    v = max(v, p.eps / math.pi, 1e-3 * p.omega * p.beta)
    return p.beta, v


def search_box(p: GearParams, max_period: int = 4) -> tuple[float, float, float, float]:
    """Box (Θmin, Θmax, Φmin, Φmax) of phase-0 states that holds the periodic orbits up to ``max_period``.

    Speeds: an orbit bouncing on the upper side only, P(m, 1, 0), leaves Θ = β at speed ≈ 2πδ m and reaches
    back (2πδm)²/(8πδ) = πδm²/2 into the free play, so it exists only below ``v_orbit = sqrt(16πδβ)`` (above,
    it reaches −β). Orbits hitting both sides are fastest for m = 1: a round trip wall to wall in one period,
    speed ≈ 4β/(1 − 2t_c), t_c = π/ω the contact time. The box is ``PHI_BOX_FACTOR`` times the larger of
    these (+ the forcing amplitude ε/2π), and in Θ the free play plus the penetration Φmax/ω.
    """
    if int(max_period) < 1:
        raise ParamError(f"max_period = {max_period} is out of range; allowed: integer >= 1")
    _, v_orb = state_scales(p)
    tc = math.pi / p.omega
    v_two = TWO_SIDED_SPEED * p.beta / max(1.0 - 2.0 * tc, 0.25)
    vmax = PHI_BOX_FACTOR * max(v_orb, v_two, 2 * math.pi * p.delta) + p.eps / (2 * math.pi)
    pen = vmax / p.omega
    return -p.beta - pen, p.beta + pen, -vmax, vmax


# ---------------------------------------------------------------------------------------------- ensemble
@dataclass(frozen=True)
class Ensemble:
    """Stroboscopic record of N deterministic trajectories.

    theta, phi : (N, R + 1) states at times ``t_record + j``, j = 0..R (phase of t0).
    n_plus, n_minus : (N, R) int32, entries into Θ > β / Θ < −β during recorded period j.
    """

    theta: np.ndarray
    phi: np.ndarray
    n_plus: np.ndarray
    n_minus: np.ndarray
    t_record: float
    n_periods: int
    engine: str
    arch: str
    seconds: float


def check_engine(engine):
    if engine not in ENGINES:
        raise ParamError(f"engine {engine!r} is not supported; allowed: {', '.join(ENGINES)}")


def _as_states(theta0, phi0):
    th = np.ascontiguousarray(np.asarray(theta0, dtype=np.float64).ravel())
    ph = np.ascontiguousarray(np.asarray(phi0, dtype=np.float64).ravel())
    if th.shape != ph.shape:
        raise ParamError(f"theta0 and phi0 must have the same size, got {th.size} and {ph.size}")
    if th.size == 0:
        raise ParamError("theta0/phi0: at least one start state is needed")
    if not (np.all(np.isfinite(th)) and np.all(np.isfinite(ph))):
        raise ParamError("theta0/phi0 must be finite")
    return th, ph


def _check_counts(n_periods, n_record, steps_per_period):
    if int(n_periods) != n_periods or n_periods < 1:
        raise ParamError(f"n_periods = {n_periods} is out of range; allowed: integer >= 1")
    if int(n_record) != n_record or not 1 <= n_record <= n_periods:
        raise ParamError(f"n_record = {n_record} is out of range; allowed: integer 1..n_periods ({n_periods})")
    if int(steps_per_period) != steps_per_period or steps_per_period < 1:
        raise ParamError(f"steps_per_period = {steps_per_period} is out of range; allowed: integer >= 1")


def run_ensemble(theta0, phi0, p: GearParams, n_periods: int, n_record: int | None = None, *, t0: float = 0.0,
                 engine: str = "taichi", steps_per_period: int = STEPS_PER_PERIOD) -> Ensemble:
    """Integrate N states of eq. (10) for ``n_periods`` periods; keep the last ``n_record`` (default all).

    Parameters
    ----------
    theta0, phi0 : array_like (N,)
        Start states at time ``t0``.
    p : GearParams
        λ is ignored (deterministic).
    n_periods, n_record : int
        Periods integrated and recorded at the end (1 <= n_record <= n_periods).
    engine : {'taichi', 'numpy'}
        The kernel ``kernels.det.ensemble_kernel`` or its twin ``reference.det.ensemble``.
    """
    check_engine(engine)
    n_record = n_periods if n_record is None else n_record
    _check_counts(n_periods, n_record, steps_per_period)
    if not math.isfinite(t0):
        raise ParamError(f"t0 = {t0!r} must be finite")
    th, ph = _as_states(theta0, phi0)
    n, R = th.size, int(n_record)
    tic = time.perf_counter()
    if engine == "numpy":
        out = ref.ensemble(th, ph, float(t0), int(n_periods), R, int(steps_per_period), p)
        arch = "numpy"
    else:
        backend.ensure()
        from taichi_gear.kernels import det as kd  # lazy: kernels/ imports Taichi (~0.4 s)
        out = (np.empty((n, R + 1)), np.empty((n, R + 1)), np.zeros((n, R), np.int32), np.zeros((n, R), np.int32))
        kd.ensemble_kernel(th, ph, *out, float(t0), int(n_periods), R, int(steps_per_period), *p.kernel_args)
        arch = backend.info()["arch"]
    sec = time.perf_counter() - tic
    return Ensemble(theta=out[0], phi=out[1], n_plus=out[2], n_minus=out[3],
                    t_record=float(t0) + int(n_periods) - R, n_periods=int(n_periods), engine=engine, arch=arch,
                    seconds=sec)


def strobe(theta, phi, p: GearParams, m: int = 1, *, t0: float = 0.0, engine: str = "taichi",
           steps_per_period: int = STEPS_PER_PERIOD):
    """The m-th iterate of the stroboscopic map, S^m, on arrays of states.

    Returns
    -------
    theta, phi : arrays shaped like the input
        States at t0 + m.
    n_plus, n_minus : int arrays shaped like the input
        Entries into Θ > β / Θ < −β during the m periods.
    """
    shape = np.shape(theta)
    e = run_ensemble(theta, phi, p, m, m, t0=t0, engine=engine, steps_per_period=steps_per_period)
    return (e.theta[:, -1].reshape(shape), e.phi[:, -1].reshape(shape),
            e.n_plus.sum(1).reshape(shape), e.n_minus.sum(1).reshape(shape))


def stroboscopic_cloud(p: GearParams, n_starts: int = 2000, transient: int = 200, n_record: int = 50, *,
                       box=None, seed: int = 0, engine: str = "taichi") -> Ensemble:
    """Stroboscopic plot data: random starts (uniform in ``box``, default ``search_box(p)``) at phase 0,
    ``transient`` periods discarded, the next ``n_record`` phase-0 points kept."""
    if int(n_starts) != n_starts or n_starts < 1:
        raise ParamError(f"n_starts = {n_starts} is out of range; allowed: integer >= 1")
    if int(transient) != transient or transient < 0:
        raise ParamError(f"transient = {transient} is out of range; allowed: integer >= 0")
    box = search_box(p) if box is None else box
    rng = np.random.default_rng(seed)
    th = rng.uniform(box[0], box[1], int(n_starts))
    ph = rng.uniform(box[2], box[3], int(n_starts))
    return run_ensemble(th, ph, p, int(transient) + int(n_record), int(n_record), engine=engine)


def save_ensemble(out_dir, ens: Ensemble, p: GearParams, extra: dict | None = None):
    meta = dict(kind="ensemble", params=p.to_dict(), t_record=ens.t_record, n_periods=ens.n_periods,
                engine=ens.engine, arch=ens.arch, seconds=ens.seconds, dtype="f64", **(extra or {}))
    return save_result(out_dir, dict(theta=ens.theta, phi=ens.phi, n_plus=ens.n_plus, n_minus=ens.n_minus), meta)


def load_ensemble(path):
    a, meta = read_result(path)
    ens = Ensemble(theta=a["theta"], phi=a["phi"], n_plus=a["n_plus"], n_minus=a["n_minus"],
                   t_record=meta["t_record"], n_periods=meta["n_periods"], engine=meta["engine"], arch=meta["arch"],
                   seconds=meta["seconds"])
    return ens, meta
