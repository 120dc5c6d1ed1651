"""Deterministic ensembles of eq. (10) (λ = 0): stroboscopic maps, stroboscopic clouds, basin maps.

The stroboscopic map S advances a state (Θ, Φ) given at phase t0 (mod 1) over one forcing period with the
exact piecewise-linear flow; S^m is its m-th iterate. Many states run in parallel in one Taichi kernel
(``kernels.det``); ``engine='numpy'`` runs the plain twin (``reference.det``), used by the tests.

Scales. Θ is measured in units of β and Φ in units of ``v_orbit = sqrt(2·4πδ·2β)`` (the speed the mean
torque 4πδ gives over the whole free play; it bounds the speed of orbits that bounce on one side only,
P(m, 1, 0), see ``search_box``). All tolerances of ``orbits`` and of the basin map are in these units.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from . import backend
from .params import GearParams, ParamError

__all__ = ["STEPS_PER_PERIOD", "ENGINES", "Ensemble", "BasinMap", "state_scales", "search_box", "run_ensemble",
           "strobe", "stroboscopic_cloud", "basin_map", "basin_tolerances", "basin_holds", "save_basin", "load_basin",
           "save_ensemble", "load_ensemble"]

STEPS_PER_PERIOD = 1       # exact-flow steps per forcing period (the exact map handles any number of crossings
                           # per step up to its MAX_SEGMENTS guard; more steps only cost time)
ENGINES = ("taichi", "numpy")
PHI_BOX_FACTOR = 1.25      # search box: margin on the largest orbit speed
TWO_SIDED_SPEED = 4.0      # fast P(1,1,1) speed estimate 4β/(1 − 2t_c): a 1-period round trip wall to wall
BASIN_TOL_FRACTION = 0.5   # capture radius = this × distance to the nearest other known orbit point ...
BASIN_TOL_MAX = 0.3        # ... but at most this (scaled units)
BASIN_HOLD_CYCLES = 3      # hold time: at least this many orbit periods (3 m forcing periods) of hits ...
BASIN_HOLD_LIBRATIONS = 3  # ... and this many libration periods 2πm/|arg μ| about a focus (μ: Floquet multiplier)
BASIN_HOLD_MAX = 1000      # ... but at most this many forcing periods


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


def _check_engine(engine):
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
    _check_engine(engine)
    n_record = n_periods if n_record is None else n_record
    _check_counts(n_periods, n_record, steps_per_period)
    if not math.isfinite(t0):
        raise ParamError(f"t0 = {t0!r} must be finite")
    th, ph = _as_states(theta0, phi0)
    n, R = th.size, int(n_record)
    tic = time.perf_counter()
    if engine == "numpy":
        from .reference import det as ref
        out = ref.ensemble(th, ph, float(t0), int(n_periods), R, int(steps_per_period), p)
        arch = "numpy"
    else:
        backend.ensure()
        from .kernels import det as kd
        out = (np.empty((n, R + 1)), np.empty((n, R + 1)), np.zeros((n, R), np.int32), np.zeros((n, R), np.int32))
        kd.ensemble_kernel(th, ph, *out, float(t0), int(n_periods), R, int(steps_per_period),
                           p.beta, p.delta, p.eps, p.kappa)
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
    from .io import save_result
    meta = dict(kind="ensemble", params=p.to_dict(), t_record=ens.t_record, n_periods=ens.n_periods,
                engine=ens.engine, arch=ens.arch, seconds=ens.seconds, dtype="f64", **(extra or {}))
    return save_result(out_dir, dict(theta=ens.theta, phi=ens.phi, n_plus=ens.n_plus, n_minus=ens.n_minus), meta)


def load_ensemble(path):
    from .io import load_result
    a, meta = load_result(path)
    ens = Ensemble(theta=a["theta"], phi=a["phi"], n_plus=a["n_plus"], n_minus=a["n_minus"],
                   t_record=meta["t_record"], n_periods=meta["n_periods"], engine=meta["engine"], arch=meta["arch"],
                   seconds=meta["seconds"])
    return ens, meta


# ---------------------------------------------------------------------------------------------- basins
@dataclass(frozen=True)
class BasinMap:
    """Basin-of-attraction map on a grid of phase-0 starts.

    theta (nθ,), phi (nΦ,) : start coordinates; label (nθ, nΦ) int32 : index into ``names`` or −1
    ("other / not captured"); periods (nθ, nΦ) int32 : periods until capture; names, holds, tolerances,
    attractors : per attractor, its label P(m,n+,n−), hold time, capture radius and Orbit.
    """

    theta: np.ndarray
    phi: np.ndarray
    label: np.ndarray
    periods: np.ndarray
    names: tuple
    n_periods: int
    holds: tuple
    tolerances: tuple
    engine: str
    arch: str
    seconds: float
    attractors: tuple = field(default=())   # the Orbit objects (stable ones), same order as names

    def fractions(self) -> dict:
        """Share of starts per attractor name (and 'other')."""
        n = self.label.size
        out = {nm: float(np.count_nonzero(self.label == i)) / n for i, nm in enumerate(self.names)}
        out["other"] = float(np.count_nonzero(self.label < 0)) / n
        return out


def basin_tolerances(orbits, p: GearParams) -> np.ndarray:
    """Capture radius (scaled units) of each attractor: BASIN_TOL_FRACTION × the distance from its points
    to the nearest point of any *other* known orbit (stable or not) or to its own other points, at most
    BASIN_TOL_MAX. ``orbits`` is a sequence of ``orbits.Orbit``; returns an array, one value per orbit."""
    st, sp = state_scales(p)
    pts = [np.asarray(o.points, dtype=float).reshape(-1, 2) / (st, sp) for o in orbits]
    tol = np.empty(len(orbits))
    for i, a in enumerate(pts):
        dmin = np.inf
        for j, b in enumerate(pts):
            d = np.sqrt(((a[:, None, :] - b[None, :, :]) ** 2).sum(-1))
            if i == j:
                d = d + np.where(np.eye(len(a), dtype=bool), np.inf, 0.0)
            dmin = min(dmin, float(d.min()) if d.size else np.inf)
        tol[i] = min(BASIN_TOL_MAX, BASIN_TOL_FRACTION * dmin)
    return tol


def basin_holds(orbits) -> np.ndarray:
    """Hold time (consecutive periods within the capture radius) of each orbit as an attractor.

    A start counts as captured only when it stays near the attractor for ``BASIN_HOLD_CYCLES`` orbit periods
    and ``BASIN_HOLD_LIBRATIONS`` libration periods 2πm/|arg μ| (a weakly damped focus: the trajectory circles
    the orbit while it spirals in, e^(−δ/2) per period; a trajectory that only passes by leaves within one
    libration period), at most ``BASIN_HOLD_MAX``.
    """
    out = []
    for o in orbits:
        h = BASIN_HOLD_CYCLES * o.m
        args = [abs(np.angle(z)) for z in o.multipliers if abs(np.imag(z)) > 0]
        if args and max(args) > 0:
            h = max(h, math.ceil(BASIN_HOLD_LIBRATIONS * 2 * math.pi * o.m / max(args)))
        out.append(min(h, BASIN_HOLD_MAX))
    return np.asarray(out, dtype=np.int32)


def basin_map(p: GearParams, orbits, *, shape=(96, 96), box=None, n_periods: int = 2000, n_hold: int | None = None,
              engine: str = "taichi", steps_per_period: int = STEPS_PER_PERIOD, chunks: int = 1,
              progress=None) -> BasinMap:
    """Basin of attraction of the stable orbits among ``orbits`` on a grid of phase-0 starts.

    Every start (Θ0, Φ0) is integrated (one kernel over the grid, ``kernels.det.basin_kernel``) until its
    stroboscopic points stay within the capture radius (``basin_tolerances``) of one attractor's points
    for that attractor's hold time (``basin_holds``, or ``n_hold`` for all), at most ``n_periods``
    periods; otherwise it is labelled −1 ("other / not captured"). With δ = 3e-4 a focus attracts by
    e^(−δ/2) per period, so a start far from every attractor needs ~1e4 periods: "other" is mostly
    "not yet captured", not "no attractor".

    Parameters
    ----------
    orbits : sequence of ``orbits.Orbit``
        Known orbits; the stable ones are the attractors, all are used for the capture radii.
    shape : (nθ, nΦ)
        Start grid (cell centres of ``box``, default ``search_box(p)``).
    chunks : int
        The grid is run in this many kernel calls (progress is reported after each).
    progress : callable(str) or None
    """
    _check_engine(engine)
    nt, nphi = (int(s) for s in shape)
    if nt < 2 or nphi < 2:
        raise ParamError(f"basin grid shape {shape} is out of range; allowed: at least 2 x 2")
    if int(n_periods) != n_periods or n_periods < 1:
        raise ParamError(f"n_periods = {n_periods} is out of range; allowed: integer >= 1")
    box = search_box(p) if box is None else tuple(float(b) for b in box)
    if not (box[1] > box[0] and box[3] > box[2]):
        raise ParamError(f"basin box {box} is empty or inverted; allowed: THMIN < THMAX, PHMIN < PHMAX")
    orbits = list(orbits)
    tol_all = basin_tolerances(orbits, p) if orbits else np.zeros(0)
    hold_all = basin_holds(orbits) if orbits else np.zeros(0, np.int32)
    if n_hold is not None:
        if int(n_hold) != n_hold or n_hold < 1:
            raise ParamError(f"n_hold = {n_hold} is out of range; allowed: integer >= 1")
        hold_all = np.full(len(orbits), int(n_hold), np.int32)
    att = [(o, t, h) for o, t, h in zip(orbits, tol_all, hold_all) if o.stable]
    at, ap, aid, atol, ahold = [], [], [], [], []
    for k, (o, t, h) in enumerate(att):
        for (a, b) in o.points:
            at.append(a); ap.append(b); aid.append(k); atol.append(t); ahold.append(h)
    at, ap = np.asarray(at, float), np.asarray(ap, float)
    aid, atol, ahold = np.asarray(aid, np.int32), np.asarray(atol, float), np.asarray(ahold, np.int32)
    ht, hp = (box[1] - box[0]) / nt, (box[3] - box[2]) / nphi
    theta = box[0] + (np.arange(nt) + 0.5) * ht
    phi = box[2] + (np.arange(nphi) + 0.5) * hp
    TH, PH = np.meshgrid(theta, phi, indexing="ij")
    th0, ph0 = np.ascontiguousarray(TH.ravel()), np.ascontiguousarray(PH.ravel())
    st, sp = state_scales(p)
    tic = time.perf_counter()
    n = th0.size
    lab, per = np.empty(n, np.int32), np.empty(n, np.int32)
    if engine == "taichi":
        backend.ensure()
        from .kernels import det as kd
        if at.size == 0:   # a zero-size ndarray cannot be passed: one far dummy point that never hits
            at, ap, aid, atol = np.array([1e300]), np.array([1e300]), np.array([0], np.int32), np.array([0.0])
            ahold = np.array([1], np.int32)
    bounds = np.linspace(0, n, max(1, int(chunks)) + 1).astype(int)
    for c0, c1 in zip(bounds[:-1], bounds[1:]):
        a0, b0 = np.ascontiguousarray(th0[c0:c1]), np.ascontiguousarray(ph0[c0:c1])
        if engine == "numpy":
            from .reference import det as ref
            lab[c0:c1], per[c0:c1], _, _ = ref.basin(a0, b0, 0.0, int(n_periods), at, ap, aid, atol, ahold, st, sp,
                                                     int(steps_per_period), p)
        else:
            l_, p_ = np.empty(c1 - c0, np.int32), np.empty(c1 - c0, np.int32)
            fth, fph = np.empty(c1 - c0), np.empty(c1 - c0)
            kd.basin_kernel(a0, b0, at, ap, aid, atol, ahold, l_, p_, fth, fph, 0.0, int(n_periods),
                            int(steps_per_period), st, sp, p.beta, p.delta, p.eps, p.kappa)
            lab[c0:c1], per[c0:c1] = l_, p_
        if progress:
            progress(f"basin map: {c1}/{n} starts done ({time.perf_counter() - tic:.0f} s)")
    arch = "numpy" if engine == "numpy" else backend.info()["arch"]
    sec = time.perf_counter() - tic
    return BasinMap(theta=theta, phi=phi, label=lab.reshape(nt, nphi), periods=per.reshape(nt, nphi),
                    names=tuple(o.label for o, _, _ in att), n_periods=int(n_periods),
                    holds=tuple(int(h) for _, _, h in att), tolerances=tuple(float(t) for _, t, _ in att),
                    engine=engine, arch=arch, seconds=sec, attractors=tuple(o for o, _, _ in att))


def save_basin(out_dir, bm: BasinMap, p: GearParams):
    """Write the basin map as ``out_dir/result.npz`` + ``meta.json`` (attractor orbits in the metadata)."""
    from .io import save_result
    meta = dict(kind="basin", params=p.to_dict(), names=list(bm.names), n_periods=bm.n_periods, holds=list(bm.holds),
                tolerances=list(bm.tolerances), engine=bm.engine, arch=bm.arch, seconds=bm.seconds, dtype="f64",
                attractors=[o.to_full_dict() for o in bm.attractors], fractions=bm.fractions())
    return save_result(out_dir, dict(theta=bm.theta, phi=bm.phi, label=bm.label, periods=bm.periods), meta)


def load_basin(path) -> tuple[BasinMap, dict]:
    from .io import load_result
    from .orbits import Orbit
    a, meta = load_result(path)
    atts = tuple(Orbit.from_dict(d) for d in meta.get("attractors", []))
    bm = BasinMap(theta=a["theta"], phi=a["phi"], label=a["label"], periods=a["periods"], names=tuple(meta["names"]),
                  n_periods=meta["n_periods"], holds=tuple(meta["holds"]), tolerances=tuple(meta["tolerances"]),
                  engine=meta["engine"], arch=meta["arch"], seconds=meta["seconds"], attractors=atts)
    return bm, meta
