"""Deterministic stepping of the gear equation: the flow map of eq. (11) without noise.

Two schemes (``SCHEMES``):

* ``'exact'`` — closed form of the linear dynamics in each region of eq. (3), crossings of
  Θ = ±β located by root finding on the closed form (exact up to rounding);
* ``'rk4'`` — the paper's scheme of Sect. 5.2 / Fig. 5: one RK4 step per region segment, the
  switch time by Newton iteration on the RK4 polynomial (global order 4).

Two engines: ``'taichi'`` (``kernels.flow``, ``kernels.rk4``; compiled, parallel) and ``'numpy'``
(``reference.flow``, ``reference.rk4``: the readable twins the tests compare against). Both take and return numpy
arrays; ``t0`` and ``dt`` are scalars and ``dt`` may be negative (backward map).

References
----------
Naess, A., Kolnes, F. E., Mo, E. (2007). Stochastic spur gear dynamics by numerical path integration.
Journal of Sound and Vibration 302(4-5), 936-950. Equation, section and figure numbers are the paper's.
"""
from __future__ import annotations

import math

import numpy as np

from taichi_gear import backend
from taichi_gear.params import GearParams, ParamError
from taichi_gear.reference import flow as _ref
from taichi_gear.reference import rk4 as _ref_rk4

__all__ = ["SCHEMES", "ENGINES", "flow", "flow_events", "trajectory", "crossing_times"]

SCHEMES = {"exact": 0, "rk4": 1}
ENGINES = ("taichi", "numpy")
TRAJ_MAX_SAMPLES = 10_000_000   # guard against a mistyped dt in trajectory()


def _scheme_id(scheme) -> int:
    if scheme not in SCHEMES:
        raise ParamError(f"scheme {scheme!r} is not supported; allowed: {', '.join(SCHEMES)}")
    return SCHEMES[scheme]


def _check_engine(engine):
    if engine not in ENGINES:
        raise ParamError(f"engine {engine!r} is not supported; allowed: {', '.join(ENGINES)}")


def _check_scalar(name, v):
    if isinstance(v, bool) or not np.isscalar(v) or not isinstance(v, (int, float, np.integer, np.floating)) \
            or not math.isfinite(float(v)):
        raise ParamError(f"{name} must be a finite scalar number, got {v!r}")
    return float(v)


def _validate(theta, phi, t0, dt, p, scheme, engine):
    sid = _scheme_id(scheme)
    _check_engine(engine)
    _ref.check_params(p, closed_form=(sid == SCHEMES["exact"]))
    t0 = _check_scalar("t0", t0)
    dt = _check_scalar("dt", dt)
    try:
        th, ph = np.broadcast_arrays(np.asarray(theta, dtype=float), np.asarray(phi, dtype=float))
    except ValueError as e:
        raise ParamError(f"theta and phi must have broadcastable shapes: {e}") from None
    return sid, t0, dt, th, ph


def _taichi_run(th, ph, t0, dt, p, sid, events):
    from taichi_gear.kernels import flow as kf  # lazy: kernels/ imports Taichi (~0.4 s)

    backend.ensure()
    shape = th.shape
    x = np.ascontiguousarray(th, dtype=np.float64).ravel().copy()
    y = np.ascontiguousarray(ph, dtype=np.float64).ravel().copy()
    if x.size == 0:
        z = np.zeros(shape, dtype=np.int64)
        return (x.reshape(shape), y.reshape(shape)) + ((z, z.copy()) if events else ())
    if events:
        a = np.zeros(x.size, dtype=np.int32)
        b = np.zeros(x.size, dtype=np.int32)
        kf.flow_events_kernel(x, y, a, b, t0, dt, *p.kernel_args)
        return (x.reshape(shape), y.reshape(shape), a.astype(np.int64).reshape(shape),
                b.astype(np.int64).reshape(shape))
    kf.flow_kernel(x, y, t0, dt, *p.kernel_args, sid)
    return x.reshape(shape), y.reshape(shape)


def flow(theta, phi, t0, dt, p: GearParams, scheme: str = "exact", engine: str = "taichi"):
    """Map states (Θ, Φ) at time t0 to t0 + dt along the deterministic part of eq. (11).

    Parameters
    ----------
    theta, phi : array_like, broadcastable shapes
    t0, dt : float
        Start time and signed step (dt < 0: backward map, as the PI step needs).
    p : GearParams
    scheme : {'exact', 'rk4'}
    engine : {'taichi', 'numpy'}
        'taichi' runs ``kernels.flow.flow_kernel`` (initialising Taichi via ``backend.ensure``).

    Returns
    -------
    theta, phi : ndarray, broadcast shape, float64
    """
    sid, t0, dt, th, ph = _validate(theta, phi, t0, dt, p, scheme, engine)
    if engine == "numpy":
        f = _ref.flow_exact if sid == SCHEMES["exact"] else _ref_rk4.flow_rk4
        return f(th, ph, t0, dt, p)
    return _taichi_run(th, ph, t0, dt, p, sid, events=False)


def flow_events(theta, phi, t0, dt, p: GearParams, engine: str = "taichi"):
    """Exact map with counts of entries into Θ > β (n_plus) and Θ < −β (n_minus).

    Counts refer to the trajectory piece between t0 and t0 + dt in forward time, whatever the
    sign of dt (``reference.flow`` module docstring). Returns (theta, phi, n_plus, n_minus),
    the counts as int64 arrays.
    """
    _, t0, dt, th, ph = _validate(theta, phi, t0, dt, p, "exact", engine)
    if engine == "numpy":
        return _ref.flow_exact_events(th, ph, t0, dt, p)
    return _taichi_run(th, ph, t0, dt, p, SCHEMES["exact"], events=True)


def trajectory(theta0, phi0, t0, t1, dt, p: GearParams, scheme: str = "exact", engine: str = "numpy"):
    """States sampled every dt from t0 to t1 (the last interval shorter if dt does not divide t1 − t0).

    Parameters
    ----------
    theta0, phi0 : float or array_like (broadcastable)
    t0, t1 : float
        Start and end times; t1 < t0 integrates backward.
    dt : float > 0
        Sampling interval (= step of the map; the exact map is exact for any dt).

    Returns
    -------
    t : (m,) ndarray
        Sample times t0, t0 ± dt, ..., t1.
    theta, phi : (m,) + broadcast shape of (theta0, phi0)
    """
    t0 = _check_scalar("t0", t0)
    t1 = _check_scalar("t1", t1)
    dt = _check_scalar("dt", dt)
    if not dt > 0:
        raise ParamError(f"dt (sampling interval) must be > 0, got {dt!r}")
    span = abs(t1 - t0)
    nfull = math.floor(span / dt * (1.0 + 1e-12))
    last = span - nfull * dt
    n = nfull + (1 if last > 1e-12 * max(dt, span) else 0)
    if n > TRAJ_MAX_SAMPLES:
        raise ParamError(f"dt = {dt!r} gives {n} samples over [{t0}, {t1}]; allowed: at most {TRAJ_MAX_SAMPLES}")
    sgn = 1.0 if t1 >= t0 else -1.0
    t = np.array([t0 + sgn * k * dt for k in range(nfull + 1)] + ([t1] if n > nfull else []))
    t[-1] = t1 if n > 0 else t0
    th, ph = np.broadcast_arrays(np.asarray(theta0, dtype=float), np.asarray(phi0, dtype=float))
    TH = np.empty((t.size,) + th.shape)
    PH = np.empty((t.size,) + th.shape)
    TH[0], PH[0] = th, ph
    for k in range(1, t.size):
        TH[k], PH[k] = flow(TH[k - 1], PH[k - 1], t[k - 1], t[k] - t[k - 1], p, scheme=scheme, engine=engine)
    return t, TH, PH


def crossing_times(theta0, phi0, t0, dt, p: GearParams):
    """Times at which the exact trajectory of one state crosses Θ = ±β in [t0, t0 + dt] (numpy).

    Returns (times, boundary, region_after): see ``reference.flow.crossings``.
    """
    _validate(theta0, phi0, t0, dt, p, "exact", "numpy")
    return _ref.crossings(theta0, phi0, t0, dt, p)
