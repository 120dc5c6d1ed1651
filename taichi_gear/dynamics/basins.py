"""Basins of attraction of the stable periodic orbits P(m, n+, n−) (deterministic eq. (10), λ = 0).

Each start of a (Θ, Φ) grid is iterated with the stroboscopic map until it stays within a capture radius of
one stable orbit point for a hold time; the label is that orbit (or −1). Radii and hold times follow from
the orbits' spacing and Floquet multipliers; distances are in the scales of ``deterministic.state_scales``.

References
----------
Naess, A., Kolnes, F. E., Mo, E. (2007). Stochastic spur gear dynamics by numerical path integration.
Journal of Sound and Vibration 302(4-5), 936-950. Equation, section and figure numbers are the paper's.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from taichi_gear import backend
from taichi_gear.dynamics.deterministic import STEPS_PER_PERIOD, check_engine, search_box, state_scales
from taichi_gear.dynamics.orbits import Orbit
from taichi_gear.io import read_result, save_result
from taichi_gear.params import GearParams, ParamError
from taichi_gear.reference import det as ref

__all__ = ["BasinMap", "basin_map", "basin_tolerances", "basin_holds", "save_basin", "load_basin"]

BASIN_TOL_FRACTION = 0.5   # capture radius = this × distance to the nearest other known orbit point ...
BASIN_TOL_MAX = 0.3        # ... but at most this (scaled units)
BASIN_HOLD_CYCLES = 3      # hold time: at least this many orbit periods (3 m forcing periods) of hits ...
BASIN_HOLD_LIBRATIONS = 3  # ... and this many libration periods 2πm/|arg μ| about a focus (μ: Floquet multiplier)
BASIN_HOLD_MAX = 1000      # ... but at most this many forcing periods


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
    check_engine(engine)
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
        from taichi_gear.kernels import det as kd  # lazy: kernels/ imports Taichi (~0.4 s)
        if at.size == 0:   # a zero-size ndarray cannot be passed: one far dummy point that never hits
            at, ap, aid, atol = np.array([1e300]), np.array([1e300]), np.array([0], np.int32), np.array([0.0])
            ahold = np.array([1], np.int32)
    bounds = np.linspace(0, n, max(1, int(chunks)) + 1).astype(int)
    for c0, c1 in zip(bounds[:-1], bounds[1:]):
        a0, b0 = np.ascontiguousarray(th0[c0:c1]), np.ascontiguousarray(ph0[c0:c1])
        if engine == "numpy":
            lab[c0:c1], per[c0:c1], _, _ = ref.basin(a0, b0, 0.0, int(n_periods), at, ap, aid, atol, ahold, st, sp,
                                                     int(steps_per_period), p)
        else:
            l_, p_ = np.empty(c1 - c0, np.int32), np.empty(c1 - c0, np.int32)
            fth, fph = np.empty(c1 - c0), np.empty(c1 - c0)
            kd.basin_kernel(a0, b0, at, ap, aid, atol, ahold, l_, p_, fth, fph, 0.0, int(n_periods),
                            int(steps_per_period), st, sp, *p.kernel_args)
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
    meta = dict(kind="basin", params=p.to_dict(), names=list(bm.names), n_periods=bm.n_periods, holds=list(bm.holds),
                tolerances=list(bm.tolerances), engine=bm.engine, arch=bm.arch, seconds=bm.seconds, dtype="f64",
                attractors=[o.to_full_dict() for o in bm.attractors], fractions=bm.fractions())
    return save_result(out_dir, dict(theta=bm.theta, phi=bm.phi, label=bm.label, periods=bm.periods), meta)


def load_basin(path) -> tuple[BasinMap, dict]:
    a, meta = read_result(path)
    atts = tuple(Orbit.from_dict(d) for d in meta.get("attractors", []))
    bm = BasinMap(theta=a["theta"], phi=a["phi"], label=a["label"], periods=a["periods"], names=tuple(meta["names"]),
                  n_periods=meta["n_periods"], holds=tuple(meta["holds"]), tolerances=tuple(meta["tolerances"]),
                  engine=meta["engine"], arch=meta["arch"], seconds=meta["seconds"], attractors=atts)
    return bm, meta
