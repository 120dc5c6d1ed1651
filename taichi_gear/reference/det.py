"""Plain-numpy twins of the deterministic ensemble kernels in ``taichi_gear.kernels.det``.

Same algorithm, same loop structure, same time arithmetic (step ``s`` of period ``k`` starts at
``t0 + k + s/steps_per_period``), built on the exact piecewise-linear flow of ``reference.flow``
(the ε-forced eq. (10), λ = 0). Readable and vectorised over the states, not fast; tests compare
the Taichi kernels against these.
"""
from __future__ import annotations

import numpy as np

from taichi_gear.params import GearParams
from taichi_gear.reference.flow import flow_exact, flow_exact_events

__all__ = ["ensemble", "basin"]


def ensemble(theta0, phi0, t0: float, n_periods: int, n_record: int, steps_per_period: int, p: GearParams):
    """Advance N states over ``n_periods`` forcing periods; record the last ``n_record`` periods.

    Parameters
    ----------
    theta0, phi0 : (N,) arrays
        Start states at time ``t0`` (phase ``t0 mod 1``).
    t0 : float
        Start time; the stroboscopic section is the phase of ``t0``.
    n_periods : int
        Periods to integrate (>= n_record).
    n_record : int
        Periods recorded at the end (>= 1); the first ``n_periods - n_record`` are transient.
    steps_per_period : int
        Exact-flow steps per period (the exact map is exact for any step; more steps only
        bound the number of crossings per step).
    p : GearParams

    Returns
    -------
    theta, phi : (N, n_record + 1) arrays
        Stroboscopic states at ``t0 + n_periods - n_record + j``, j = 0..n_record.
    n_plus, n_minus : (N, n_record) int32 arrays
        Entries into Θ > β and into Θ < −β during recorded period j.
    """
    th = np.array(theta0, dtype=float).ravel().copy()
    ph = np.array(phi0, dtype=float).ravel().copy()

    n = th.size
    R = int(n_record)
    skip = int(n_periods) - R
    h = 1.0 / int(steps_per_period)
    out_th = np.empty((n, R + 1))
    out_ph = np.empty((n, R + 1))
    out_np = np.zeros((n, R), dtype=np.int32)
    out_nm = np.zeros((n, R), dtype=np.int32)
    for k in range(int(n_periods)):
        rec = k - skip
        if rec >= 0:
            out_th[:, rec] = th
            out_ph[:, rec] = ph
        for s in range(int(steps_per_period)):
            th, ph, a, b = flow_exact_events(th, ph, t0 + k + s * h, h, p)
            if rec >= 0:
                out_np[:, rec] += np.asarray(a, dtype=np.int32)
                out_nm[:, rec] += np.asarray(b, dtype=np.int32)
    out_th[:, R] = th
    out_ph[:, R] = ph
    return out_th, out_ph, out_np, out_nm


def basin(theta0, phi0, t0: float, n_periods: int, att_theta, att_phi, att_id, att_tol, att_hold,
          scale_theta: float, scale_phi: float, steps_per_period: int, p: GearParams):
    """Which attractor each start converges to: the basin-map twin of ``kernels.det.basin_kernel``.

    After each period the stroboscopic state is compared with all attractor points (scaled distance
    ``sqrt((ΔΘ/scale_theta)² + (ΔΦ/scale_phi)²)``); the nearest point ``j`` is a hit if the distance is
    below ``att_tol[j]``. A start is captured by attractor ``a`` once ``att_hold[j]`` consecutive periods
    are hits on points of ``a``; it then stops.

    Parameters
    ----------
    theta0, phi0 : (N,) arrays
        Starts at time ``t0``.
    att_theta, att_phi, att_id, att_tol, att_hold : (K,) arrays
        The stroboscopic points of all attractors, the attractor index (0..A-1) of each point,
        the capture radius of each point (scaled units) and the consecutive hits required.

    Returns
    -------
    label : (N,) int32
        Attractor index, or −1 when not captured within ``n_periods``.
    periods : (N,) int32
        Periods integrated until capture (``n_periods`` when not captured).
    theta, phi : (N,) arrays
        Final states.
    """

    th = np.array(theta0, dtype=float).ravel().copy()
    ph = np.array(phi0, dtype=float).ravel().copy()
    at = np.asarray(att_theta, dtype=float)
    ap = np.asarray(att_phi, dtype=float)
    aid = np.asarray(att_id, dtype=np.int32)
    atol = np.asarray(att_tol, dtype=float)
    ahold = np.asarray(att_hold, dtype=np.int32)
    n = th.size
    label = np.full(n, -1, dtype=np.int32)
    periods = np.full(n, int(n_periods), dtype=np.int32)
    cur = np.full(n, -1, dtype=np.int32)
    hold = np.zeros(n, dtype=np.int32)
    active = np.ones(n, dtype=bool)
    h = 1.0 / int(steps_per_period)
    for k in range(int(n_periods)):
        idx = np.nonzero(active)[0]
        if idx.size == 0:
            break
        a, b = th[idx], ph[idx]
        for s in range(int(steps_per_period)):
            a, b = flow_exact(a, b, t0 + k + s * h, h, p)
        th[idx], ph[idx] = a, b
        if at.size == 0:
            continue
        d2 = ((a[:, None] - at[None, :]) / scale_theta) ** 2 + ((b[:, None] - ap[None, :]) / scale_phi) ** 2
        j = np.argmin(d2, axis=1)
        hit = d2[np.arange(idx.size), j] < atol[j] ** 2
        cand = np.where(hit, aid[j], -1)
        same = hit & (cand == cur[idx])
        hold[idx] = np.where(same, hold[idx] + 1, np.where(hit, 1, 0))
        cur[idx] = cand
        done = hit & (hold[idx] >= ahold[j])
        label[idx[done]] = cand[done]
        periods[idx[done]] = k + 1
        active[idx[done]] = False
    return label, periods, th, ph
