"""Taichi kernels of the deterministic analysis: many trajectories of eq. (10) (λ = 0) in parallel.

* ``ensemble_kernel`` — N states over M forcing periods with the exact flow (``kernels.flow.flow_events``: the
  substepped RK4 of ``kernels.rk4.flow_kt_events`` with a time-varying stiffness);
  records the stroboscopic states at the start phase and the entries into Θ > β / Θ < −β per period.
* ``basin_kernel`` — N starts integrated until they are captured by one of the known attractors
  (stroboscopic points within the attractor's capture radius for its hold time of consecutive periods)
  or until T periods.

One thread per state; the loop over periods is serial inside the thread. Parameters are scalar
kernel arguments (no recompilation when they change). Plain-numpy twins: ``taichi_gear.reference.det``.
Time of step ``s`` of period ``k``: ``t0 + k + s/steps`` (the same arithmetic as the twin).
"""

import taichi as ti

from taichi_gear.kernels.flow import flow_events

__all__ = ["ensemble_kernel", "basin_kernel"]

f64arr1 = ti.types.ndarray(dtype=ti.f64, ndim=1)
f64arr2 = ti.types.ndarray(dtype=ti.f64, ndim=2)
i32arr1 = ti.types.ndarray(dtype=ti.i32, ndim=1)
i32arr2 = ti.types.ndarray(dtype=ti.i32, ndim=2)


@ti.kernel
def ensemble_kernel(th0: f64arr1, ph0: f64arr1, out_th: f64arr2, out_ph: f64arr2, out_np: i32arr2, out_nm: i32arr2,
                    t0: ti.f64, n_periods: ti.i32, n_record: ti.i32, steps: ti.i32,
                    beta: ti.f64, delta: ti.f64, eps: ti.f64, kappa: ti.f64, kamp: ti.f64, kph: ti.f64):
    """Stroboscopic ensemble of eq. (10); see ``reference.det.ensemble`` for the meaning of the outputs.

    th0, ph0 : (N,) start states at time t0.  out_th, out_ph : (N, n_record + 1) stroboscopic states of
    the last n_record periods (and the final state).  out_np, out_nm : (N, n_record) entries into
    Θ > β / Θ < −β per recorded period.
    """
    for i in range(th0.shape[0]):
        th = th0[i]
        ph = ph0[i]
        skip = n_periods - n_record
        h = 1.0 / ti.cast(steps, ti.f64)
        for k in range(n_periods):
            rec = k - skip
            if rec >= 0:
                out_th[i, rec] = th
                out_ph[i, rec] = ph
                out_np[i, rec] = 0
                out_nm[i, rec] = 0
            tk = t0 + ti.cast(k, ti.f64)
            for s in range(steps):
                r = flow_events(th, ph, tk + ti.cast(s, ti.f64) * h, h, beta, delta, eps, kappa, kamp, kph)
                th = r[0]
                ph = r[1]
                if rec >= 0:
                    out_np[i, rec] += ti.cast(r[2] + 0.5, ti.i32)
                    out_nm[i, rec] += ti.cast(r[3] + 0.5, ti.i32)
        out_th[i, n_record] = th
        out_ph[i, n_record] = ph


@ti.kernel
def basin_kernel(th0: f64arr1, ph0: f64arr1, att_th: f64arr1, att_ph: f64arr1, att_id: i32arr1, att_tol: f64arr1,
                 att_hold: i32arr1,
                 out_label: i32arr1, out_periods: i32arr1, out_th: f64arr1, out_ph: f64arr1,
                 t0: ti.f64, n_periods: ti.i32, steps: ti.i32,
                 scale_th: ti.f64, scale_ph: ti.f64,
                 beta: ti.f64, delta: ti.f64, eps: ti.f64, kappa: ti.f64, kamp: ti.f64, kph: ti.f64):
    """Basin of attraction of each start; see ``reference.det.basin`` (identical rules).

    att_th, att_ph, att_id, att_tol, att_hold : (K,) attractor points, their attractor index, capture radius
    (scaled distance) and the consecutive hits needed.  out_label : (N,) attractor index or −1; out_periods : (N,) periods used;
    out_th, out_ph : (N,) final states.
    """
    n_att = att_th.shape[0]
    for i in range(th0.shape[0]):
        th = th0[i]
        ph = ph0[i]
        h = 1.0 / ti.cast(steps, ti.f64)
        cur = -1
        hold = 0
        label = -1
        used = n_periods
        k = 0
        while k < n_periods and label < 0:
            tk = t0 + ti.cast(k, ti.f64)
            for s in range(steps):
                r = flow_events(th, ph, tk + ti.cast(s, ti.f64) * h, h, beta, delta, eps, kappa, kamp, kph)
                th = r[0]
                ph = r[1]
            if n_att > 0:
                best = 1e300
                jbest = 0
                for j in range(n_att):
                    dt_ = (th - att_th[j]) / scale_th
                    dp_ = (ph - att_ph[j]) / scale_ph
                    d2 = dt_ * dt_ + dp_ * dp_
                    if d2 < best:
                        best = d2
                        jbest = j
                cand = -1
                if best < att_tol[jbest] * att_tol[jbest]:
                    cand = att_id[jbest]
                if cand >= 0 and cand == cur:
                    hold += 1
                elif cand >= 0:
                    hold = 1
                else:
                    hold = 0
                cur = cand
                if cand >= 0 and hold >= att_hold[jbest]:
                    label = cur
                    used = k + 1
            k += 1
        out_label[i] = label
        out_periods[i] = used
        out_th[i] = th
        out_ph[i] = ph
