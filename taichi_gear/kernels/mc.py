"""Monte Carlo ensemble kernels: N paths of eq. (11), one Taichi thread per path, f64 state.

One step of a path, from t = s·Δt to (s + 1)·Δt (the RKM scheme of eq. (16), as in path integration):

    (Θ, Φ) <- flow_step(scheme, Θ, Φ, s·Δt, Δt)        deterministic part: exact flow map or RK4 with
                                                      switch location (kernels/flow.py, Sect. 5.2)
    Φ      <- Φ + λ √Δt · Z_s,   Z_s ~ N(0, 1)         Z_s = rng.normal(key(seed, path), s, DRAW_NOISE)

or, for ``SCHEME_EM``, the Euler–Maruyama step of eq. (15) (guarded in montecarlo.py: it amplifies
the contact oscillation by sqrt(1 + ω²Δt² − δΔt) per step).

Histograms are accumulated on the grid cells with atomic adds, never by copying paths to the host:
cell (i, j) holds the samples with ``i = floor((Θ − θmin)/hθ)``, ``j = floor((Φ − φmin)/hΦ)``; samples
off the grid (or NaN) are counted in ``outside``. Paths are split into ``lanes`` contiguous blocks
(lane = path·lanes // N) with a histogram each: the independent batches from which compare.py
estimates the sampling noise.

The plain-numpy twin of every kernel is ``taichi_gear.reference.mc``.
"""

import math

import taichi as ti

from taichi_gear.kernels import rng
from taichi_gear.kernels.flow import SCHEME_EXACT, SCHEME_RK4, flow_step

__all__ = ["init_paths", "advance", "histogram", "bin_sample", "SCHEME_EXACT", "SCHEME_RK4", "SCHEME_EM"]

SCHEME_EM = 2  # Euler–Maruyama, eq. (15); handled here, not by flow_step
assert SCHEME_EM not in (SCHEME_EXACT, SCHEME_RK4)

FOUR_PI = 4.0 * math.pi
TWO_PI = 2.0 * math.pi

f64_1d = ti.types.ndarray(dtype=ti.f64, ndim=1)
f64_2d = ti.types.ndarray(dtype=ti.f64, ndim=2)
i64_1d = ti.types.ndarray(dtype=ti.i64, ndim=1)
i64_3d = ti.types.ndarray(dtype=ti.i64, ndim=3)


@ti.func
def _em_step(th, ph, t, dt, beta, delta, eps, kappa, kamp, kph):
    """Deterministic part of the Euler–Maruyama step, eq. (15): y + g(y, t) Δt (stiffness κ(1 + a cos(2πt + ψ)))."""
    b = 0.0
    if th > beta:
        b = th - beta
    elif th < -beta:
        b = th + beta
    g = FOUR_PI * delta - delta * ph - 2.0 * kappa * (1.0 + kamp * ti.cos(TWO_PI * t + kph)) * b + eps * ti.cos(TWO_PI * t)
    return ti.Vector([th + ph * dt, ph + g * dt], dt=ti.f64)


@ti.func
def bin_sample(th, ph, lane, counts: ti.template(), outside: ti.template(),
               th_min, inv_hth, n_th, ph_min, inv_hph, n_ph):
    """Add one sample to cell (i, j) of ``counts[lane]`` or to ``outside[lane]``."""
    a = (th - th_min) * inv_hth
    b = (ph - ph_min) * inv_hph
    if a >= 0.0 and a < n_th and b >= 0.0 and b < n_ph:  # False for NaN
        i = ti.min(ti.cast(ti.floor(a), ti.i32), n_th - 1)
        j = ti.min(ti.cast(ti.floor(b), ti.i32), n_ph - 1)
        ti.atomic_add(counts[lane, i, j], ti.i64(1))
    else:
        ti.atomic_add(outside[lane], ti.i64(1))


@ti.kernel
def init_paths(th: f64_1d, ph: f64_1d, seed: ti.u64, path0: ti.i64,
               mt: ti.f64, mp: ti.f64, st: ti.f64, sp: ti.f64, Z: f64_2d, zig: ti.template()):
    """Initial states Θ0 = mt + st·Z, Φ0 = mp + sp·Z' from the counter RNG (counter 0, draws DRAW_INIT, DRAW_INIT + 1).

    th, ph : (N,) f64, written. ``path0`` is the global index of path 0 of these arrays. Z: the ziggurat
    tables (``rng.zig_tables()``); zig: 1 for ziggurat normals, 0 for AS241 inverse-CDF normals (compile time).
    """
    for i in range(th.shape[0]):
        key = rng.path_key(seed, path0 + i)
        th[i] = mt + st * rng.normal_of(zig, key, 0, rng.DRAW_INIT, Z)
        ph[i] = mp + sp * rng.normal_of(zig, key, 0, rng.DRAW_INIT + 1, Z)


@ti.kernel
def advance(th: f64_1d, ph: f64_1d, seed: ti.u64, path0: ti.i64, n_total: ti.i64,
            s0: ti.i64, nsteps: ti.i32, dt: ti.f64, scheme: ti.i32,
            beta: ti.f64, delta: ti.f64, eps: ti.f64, kappa: ti.f64, kamp: ti.f64, kph: ti.f64, lam: ti.f64,
            hist_from: ti.i64, hist_stride: ti.i64, counts: i64_3d, outside: i64_1d,
            th_min: ti.f64, inv_hth: ti.f64, ph_min: ti.f64, inv_hph: ti.f64, Z: f64_2d, zig: ti.template()):
    """Advance every path by ``nsteps`` steps of eq. (16) from step index ``s0``.

    th, ph : (N,) f64, updated in place. The state after step s (at time (s + 1)·Δt, s + 1 =: k) is
    added to ``counts[lane]`` (L, Nθ, NΦ) i64 when ``hist_stride > 0``, ``k >= hist_from`` and
    ``(k − hist_from) % hist_stride == 0`` (the period-averaged histogram); off-grid samples go to
    ``outside`` (L,) i64. lane = (path0 + i)·L // n_total. Time is s·Δt recomputed each step (no
    accumulated round-off, so a resumed run is identical). Z, zig: the normal generator as in ``init_paths``.
    """
    n_lanes = counts.shape[0]
    n_th = counts.shape[1]
    n_ph = counts.shape[2]
    sq = lam * ti.sqrt(dt)
    for i in range(th.shape[0]):
        gi = path0 + i
        key = rng.path_key(seed, gi)
        lane = ti.cast(gi * n_lanes // n_total, ti.i32)
        x = th[i]
        v = ph[i]
        for k in range(nsteps):
            s = s0 + k
            t = ti.cast(s, ti.f64) * dt
            y = ti.Vector([x, v], dt=ti.f64)
            if scheme == SCHEME_EM:
                y = _em_step(x, v, t, dt, beta, delta, eps, kappa, kamp, kph)
            else:
                y = flow_step(scheme, x, v, t, dt, beta, delta, eps, kappa, kamp, kph)
            x = y[0]
            v = y[1]
            v += sq * rng.normal_of(zig, key, s, rng.DRAW_NOISE, Z)
            s1 = s + 1
            if hist_stride > 0 and s1 >= hist_from and (s1 - hist_from) % hist_stride == 0:
                bin_sample(x, v, lane, counts, outside, th_min, inv_hth, n_th, ph_min, inv_hph, n_ph)
        th[i] = x
        ph[i] = v


@ti.kernel
def histogram(th: f64_1d, ph: f64_1d, path0: ti.i64, n_total: ti.i64, lane0: ti.i32, n_lanes: ti.i32,
              counts: i64_3d, outside: i64_1d,
              th_min: ti.f64, inv_hth: ti.f64, ph_min: ti.f64, inv_hph: ti.f64):
    """Add the current states to ``counts[lane0 + (path0 + i)·n_lanes // n_total]`` (a snapshot or the final
    batched histogram). counts (L, Nθ, NΦ) i64, outside (L,) i64, both accumulated (not cleared)."""
    n_th = counts.shape[1]
    n_ph = counts.shape[2]
    for i in range(th.shape[0]):
        lane = lane0 + ti.cast((path0 + i) * n_lanes // n_total, ti.i32)
        bin_sample(th[i], ph[i], lane, counts, outside, th_min, inv_hth, n_th, ph_min, inv_hph, n_ph)
