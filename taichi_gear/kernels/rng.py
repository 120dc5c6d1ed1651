"""Counter-based random numbers as ``@ti.func``: the same numbers on every arch and thread schedule.

A uniform is a pure function of the tuple (seed, path index, counter, draw index); no generator state
exists, so a Monte Carlo run is reproducible regardless of how threads are scheduled or how the steps are
split into kernel launches, can be resumed from a checkpoint exactly, and the numpy twin
(``taichi_gear.reference.mc``) reproduces every uniform bit for bit (uint64 arithmetic with wraparound on
both sides).

Construction (all arithmetic mod 2^64):

    mix(x)           = SplitMix64 finaliser (Stafford's "Mix13": xor-shift-multiply, 3 rounds)
    key(seed, path)  = mix(mix(seed ^ SEED_SALT) + (path + 1) · GOLDEN)
    bits(key, c, d)  = mix(key ^ mix(c · DRAWS_PER_COUNTER + d + COUNTER_SALT))
    uniform          = ((bits >> 12) + 1/2) · 2^-52             in (0, 1), symmetric: [2^-53, 1 − 2^-53]
    normal(key, c, d) = Φ⁻¹(uniform(key, c, d))                 inverse normal CDF, Wichura's AS241 (PPND16)

``mix`` applied to a counter is the SplitMix64 generator, which passes BigCrush; chaining two ``mix``
rounds decorrelates neighbouring paths and counters. AS241 is a rational approximation of Φ⁻¹ with
relative error < 1e-16 (measured against scipy.special.ndtri: 1.2e-15 including rounding); one uniform
gives one normal, and 85 % of the draws (|u − 1/2| <= 0.425) need no transcendental function, which makes
it about 2.5x cheaper than Box–Muller (log, sqrt, cos, sin) here (10 vs 26 ns per normal on one core).
52 random bits per uniform: (bits >> 12) + 1/2 < 2^52 is exact, so the uniform is exact under any
evaluation order the compiler picks (fast-math may distribute the product), and 1 − u is exact too; the
tails are symmetric and |Z| <= 8.2. The normals agree with numpy to a few ulp (fused multiply-adds).

Counter use in the ensemble (``kernels/mc.py``): the noise of step s (from t = s·Δt to (s + 1)·Δt) is
``normal(key, s, DRAW_NOISE)``; the initial state of a path uses counter 0, draws DRAW_INIT (Θ0) and
DRAW_INIT + 1 (Φ0). Noise and initial state never share a draw index.
"""

import taichi as ti

__all__ = ["mix64", "path_key", "bits64", "uniform", "normal", "inv_normal_cdf", "fill_bits", "fill_uniforms",
           "fill_normals",
           "GOLDEN", "SEED_SALT", "COUNTER_SALT", "DRAWS_PER_COUNTER", "DRAW_NOISE", "DRAW_INIT", "SEED_MAX"]

from taichi_gear.numerics import (AS241_A, AS241_B, AS241_C, AS241_CONST1, AS241_CONST2, AS241_D, AS241_E,  # noqa: F401
                            AS241_F, AS241_SPLIT1, AS241_SPLIT2, COUNTER_SALT, DRAW_INIT, DRAW_NOISE,
                            DRAWS_PER_COUNTER, GOLDEN, INV_2_52, MIX_M1, MIX_M2, SEED_MAX, SEED_SALT)


@ti.func
def mix64(x):
    """SplitMix64 finaliser of a u64 (bijective on 64-bit words)."""
    x = (x ^ (x >> ti.u64(30))) * ti.u64(MIX_M1)
    x = (x ^ (x >> ti.u64(27))) * ti.u64(MIX_M2)
    return x ^ (x >> ti.u64(31))


@ti.func
def path_key(seed, path):
    """Per-path key (u64) from the run seed (u64) and the global path index (any integer)."""
    return mix64(mix64(ti.cast(seed, ti.u64) ^ ti.u64(SEED_SALT)) + (ti.cast(path, ti.u64) + ti.u64(1)) * ti.u64(GOLDEN))


@ti.func
def bits64(key, counter, draw):
    """64 random bits for (key, counter, draw); counter and draw are integers, draw < DRAWS_PER_COUNTER."""
    c = ti.cast(counter, ti.u64) * ti.u64(DRAWS_PER_COUNTER) + ti.cast(draw, ti.u64) + ti.u64(COUNTER_SALT)
    return mix64(key ^ mix64(c))


@ti.func
def uniform(key, counter, draw):
    """Uniform f64 in the open interval (0, 1) with 52 random bits (exact; see the module docstring)."""
    return (ti.cast(bits64(key, counter, draw) >> ti.u64(12), ti.f64) + 0.5) * INV_2_52


@ti.func
def _poly7(c0, c1, c2, c3, c4, c5, c6, c7, x):
    return ((((((c7 * x + c6) * x + c5) * x + c4) * x + c3) * x + c2) * x + c1) * x + c0


@ti.func
def inv_normal_cdf(p):
    """Φ⁻¹(p) for p in (0, 1), Wichura's AS241 PPND16 (relative error < 1e-16)."""
    q = p - 0.5
    out = 0.0
    if ti.abs(q) <= AS241_SPLIT1:
        r = AS241_CONST1 - q * q
        out = q * _poly7(*AS241_A, r) / _poly7(*AS241_B, r)
    else:
        r = p
        if q > 0.0:
            r = 1.0 - p
        r = ti.sqrt(-ti.log(r))
        v = 0.0
        if r <= AS241_SPLIT2:
            r -= AS241_CONST2
            v = _poly7(*AS241_C, r) / _poly7(*AS241_D, r)
        else:
            r -= AS241_SPLIT2
            v = _poly7(*AS241_E, r) / _poly7(*AS241_F, r)
        out = v
        if q < 0.0:
            out = -v
    return out


@ti.func
def normal(key, counter, draw):
    """Standard normal f64: Φ⁻¹ of the uniform of (key, counter, draw)."""
    return inv_normal_cdf(uniform(key, counter, draw))


# ---- kernels that expose the generator (tests, diagnostics) --------------------------------------
@ti.kernel
def fill_bits(out: ti.types.ndarray(dtype=ti.u64, ndim=2), seed: ti.u64, path0: ti.i64, counter0: ti.i64, draw: ti.i32):
    """out[i, k] = bits64(key(seed, path0 + i), counter0 + k, draw); out (n_paths, n_counters) u64."""
    for i, k in out:
        out[i, k] = bits64(path_key(seed, path0 + i), counter0 + k, draw)


@ti.kernel
def fill_uniforms(out: ti.types.ndarray(dtype=ti.f64, ndim=2), seed: ti.u64, path0: ti.i64, counter0: ti.i64, draw: ti.i32):
    """out[i, k] = uniform(key(seed, path0 + i), counter0 + k, draw); out (n_paths, n_counters) f64."""
    for i, k in out:
        out[i, k] = uniform(path_key(seed, path0 + i), counter0 + k, draw)


@ti.kernel
def fill_normals(out: ti.types.ndarray(dtype=ti.f64, ndim=2), seed: ti.u64, path0: ti.i64, counter0: ti.i64, draw0: ti.i32):
    """out[i, k] = normal(key(seed, path0 + i), counter0 + k, draw0); out (n_paths, n_counters) f64."""
    for i, k in out:
        out[i, k] = normal(path_key(seed, path0 + i), counter0 + k, draw0)

