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
    normal_zig(key, c, d) = ziggurat of bits(key, c, d)        (see below; the Monte Carlo default)

``mix`` applied to a counter is the SplitMix64 generator, which passes BigCrush; chaining two ``mix``
rounds decorrelates neighbouring paths and counters. AS241 is a rational approximation of Φ⁻¹ with
relative error < 1e-16 (measured against scipy.special.ndtri: 1.2e-15 including rounding); one uniform
gives one normal, and 85 % of the draws (|u − 1/2| <= 0.425) need no transcendental function, which makes
it about 2.5x cheaper than Box–Muller (log, sqrt, cos, sin) here (10 vs 26 ns per normal on one core).
52 random bits per uniform: (bits >> 12) + 1/2 < 2^52 is exact, so the uniform is exact under any
evaluation order the compiler picks (fast-math may distribute the product), and 1 − u is exact too; the
tails are symmetric and |Z| <= 8.2. The normals agree with numpy to a few ulp (fused multiply-adds).

Ziggurat normals (``normal_zig``, the Monte Carlo default; Marsaglia & Tsang 2000, ZIG_LAYERS = 1024 layers
of the half-normal, tables ZIG_X, ZIG_F computed in ``numerics``): from one word b = bits(key, c, d), layer
i = b & 1023 (bits 0-9), sign = bit 10, abscissa x = (b >> 12)·2^-52·X[i] (bits 12-63; bit 11 unused);
x < X[i+1] accepts at once (99.57 % of the draws: one table load, one multiply, one compare, instead of
AS241's two degree-7 polynomials and a division). Otherwise the wedge test (layers 1..1023: a uniform height,
exp) or the tail x > r = 4.039 (layer 0, Marsaglia 1964: two logs per try), then on rejection a fresh layer
and abscissa. The further words these take are w_j = mix(b + j · ZIG_RETRY), j = 1, 2, ... (SplitMix64 seeded
by b: a pure function of (key, c, d), equal to another draw's word only by a 2^-64 chance). Exact N(0, 1) in
distribution (up to the 52-bit abscissa and the 4e-12 relative round-off of the box areas), |Z| unbounded.
The numpy twin (``reference.mc.zig_from_bits``) takes the same decisions; its normals are bit for bit those
of the kernel but in the tail and the wedges (libm log/exp: none of 1e6 draws differed, forced slow-path
words within 8 ulp).
Measured (one core of the 2-core EPYC, CPU time, a kernel summing normals in 4 lanes): AS241 10.6 ns per normal,
the ziggurat 3.7 ns with 256 layers drawn lane by lane, 2.2 ns with the fast test of the 4 lanes at once and
the slow path out of line (``zig_lanes``), 1.5 ns with 1024 layers (fewer slow paths; 16 KiB of tables);
the 64 random bits alone 0.4 ns. The per-counter half of ``bits`` (``counter_hash``) is the same for all paths:
the table stepper computes it once per step for its L lanes; precomputing it per launch for all threads would
save less than 0.1 ns of those 0.4 ns, so it is not done.

Draw-index map (DRAWS_PER_COUNTER = 8 per counter value): 0 = DRAW_NOISE (the noise of step s: counter s),
2, 3 = DRAW_INIT, DRAW_INIT + 1 (Θ0, Φ0 at counter 0); 1, 4-7 unused. A ziggurat's retry words are not draw
indices (they hang off the word b itself), so the map is the same for both generators.

Counter use in the ensemble (``kernels/mc.py``, ``kernels/mc_tab.py``): the noise of step s (from t = s·Δt
to (s + 1)·Δt) is ``normal_of(zig, key, s, DRAW_NOISE, Z)`` (ziggurat or AS241 by the compile-time ``zig``); the initial state of a path uses counter 0, draws DRAW_INIT (Θ0) and
DRAW_INIT + 1 (Φ0). Noise and initial state never share a draw index.
"""

import numpy as np
import taichi as ti

__all__ = ["mix64", "path_key", "bits64", "counter_hash", "uniform", "normal", "inv_normal_cdf", "fill_bits",
           "fill_uniforms", "fill_normals", "fill_normals_zig", "zig_of_bits", "zig_tables", "zig_from_bits",
           "zig_lanes", "normal_zig", "normal_of", "normal_hashed", "NORMALS",
           "GOLDEN", "SEED_SALT", "COUNTER_SALT", "DRAWS_PER_COUNTER", "DRAW_NOISE", "DRAW_INIT", "SEED_MAX"]

from taichi_gear.numerics import (AS241_A, AS241_B, AS241_C, AS241_CONST1, AS241_CONST2, AS241_D, AS241_E,  # noqa: F401
                                  AS241_F, AS241_SPLIT1, AS241_SPLIT2, COUNTER_SALT, DRAW_INIT, DRAW_NOISE,
                                  DRAWS_PER_COUNTER, GOLDEN, INV_2_52, MIX_M1, MIX_M2, SEED_MAX, SEED_SALT, ZIG_F,
                                  ZIG_LAYERS, ZIG_R, ZIG_RETRY, ZIG_X)

NORMALS = ("ziggurat", "icdf")      # normal generators: ziggurat (Marsaglia–Tsang) or AS241 inverse CDF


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
def counter_hash(counter, draw):
    """mix(counter · DRAWS_PER_COUNTER + draw + COUNTER_SALT): the half of ``bits64`` that all paths share."""
    c = ti.cast(counter, ti.u64) * ti.u64(DRAWS_PER_COUNTER) + ti.cast(draw, ti.u64) + ti.u64(COUNTER_SALT)
    return mix64(c)


@ti.func
def bits64(key, counter, draw):
    """64 random bits for (key, counter, draw); counter and draw are integers, draw < DRAWS_PER_COUNTER."""
    return mix64(key ^ counter_hash(counter, draw))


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


def zig_tables():
    """The ziggurat tables as a (2, ZIG_LAYERS + 1) f64 ``ti.ndarray``: row 0 ZIG_X, row 1 ZIG_F (after ti.init)."""
    z = ti.ndarray(ti.f64, shape=(2, ZIG_LAYERS + 1))
    z.from_numpy(np.array([ZIG_X, ZIG_F], dtype=np.float64))
    return z


@ti.func
def _word(b, j):
    """The j-th further 64-bit word of a draw whose first word is b: mix(b + j · ZIG_RETRY) (SplitMix64 from b)."""
    return mix64(b + ti.cast(j, ti.u64) * ti.u64(ZIG_RETRY))


@ti.func
def _unit(w):
    """Uniform in (0, 1) from a 64-bit word, as ``uniform``."""
    return (ti.cast(w >> ti.u64(12), ti.f64) + 0.5) * INV_2_52


@ti.func
def _zig_slow(b, i0, x0, Z: ti.template()):
    """|Z| after the fast test failed for layer i0, abscissa x0: wedge test or tail, then fresh tries from the
    further words of b until one is accepted (Marsaglia & Tsang 2000)."""
    i = i0
    x = x0
    j = 1
    while True:
        if i == 0:                                     # tail x > r (Marsaglia 1964): r + e1/r, e1, e2 ~ Exp(1)
            xt = 0.0
            while True:
                xt = -ti.log(_unit(_word(b, j))) / ZIG_R
                y = -ti.log(_unit(_word(b, j + 1)))
                j += 2
                if 2.0 * y > xt * xt:
                    break
            x = ZIG_R + xt
            break
        fy = Z[1, i] + (ti.cast(_word(b, j) >> ti.u64(12), ti.f64) * INV_2_52) * (Z[1, i + 1] - Z[1, i])
        j += 1
        if fy < ti.exp(-0.5 * x * x):                  # wedge: under the curve
            break
        w = _word(b, j)                                # rejected: a fresh layer and abscissa
        j += 1
        i = ti.cast(w & ti.u64(ZIG_LAYERS - 1), ti.i32)
        x = ti.cast(w >> ti.u64(12), ti.f64) * INV_2_52 * Z[0, i]
        if x < Z[0, i + 1]:
            break
    return x


@ti.func
def zig_from_bits(b, Z: ti.template()):
    """Standard normal f64 from the 64 bits b by the ziggurat: layer i = bits 0-9, sign = bit 10, abscissa
    x = (b >> 12) · 2^-52 · X[i] (bits 12-63); accepted at once when x < X[i+1] (99.57 %), else ``_zig_slow``.
    Z: the (2, ZIG_LAYERS + 1) tables of ``zig_tables``."""
    i = ti.cast(b & ti.u64(ZIG_LAYERS - 1), ti.i32)
    x = ti.cast(ti.cast(b >> ti.u64(12), ti.i64), ti.f64) * INV_2_52 * Z[0, i]     # < 2^52: exact via i64
    if x >= Z[0, i + 1]:
        x = _zig_slow(b, i, x, Z)
    return ti.select((b & ti.u64(ZIG_LAYERS)) != ti.u64(0), -x, x)


@ti.func
def zig_lanes(L: ti.template(), b, Z: ti.template()):
    """``zig_from_bits`` of the L words of the u64 L-vector b, an f64 L-vector: the fast test for all lanes at
    once (branch-free, vectorisable), the slow path out of line in a runtime loop over the lanes that need it
    (one copy of its code; 0.43 % of the draws). The same numbers as ``zig_from_bits`` lane by lane."""
    i = ti.Vector([ti.cast(b[l] & ti.u64(ZIG_LAYERS - 1), ti.i32) for l in ti.static(range(L))], dt=ti.i32)
    x = ti.Vector([ti.cast(ti.cast(b[l] >> ti.u64(12), ti.i64), ti.f64) * INV_2_52 * Z[0, i[l]]
                   for l in ti.static(range(L))], dt=ti.f64)
    slow = ti.Vector([ti.select(x[l] >= Z[0, i[l] + 1], 1, 0) for l in ti.static(range(L))], dt=ti.i32)
    if slow.max() == 1:
        for l in range(L):                  # runtime bound: one copy of the slow path; lanes by static selects
            bl = b[0]
            il = i[0]
            xl = x[0]
            sl = slow[0]
            for m in ti.static(range(1, L)):
                if l == m:
                    bl = b[m]
                    il = i[m]
                    xl = x[m]
                    sl = slow[m]
            if sl == 1:
                xl = _zig_slow(bl, il, xl, Z)
                for m in ti.static(range(L)):
                    if l == m:
                        x[m] = xl
    return ti.Vector([ti.select((b[l] & ti.u64(ZIG_LAYERS)) != ti.u64(0), -x[l], x[l]) for l in ti.static(range(L))],
                     dt=ti.f64)


@ti.func
def normal_zig(key, counter, draw, Z: ti.template()):
    """Standard normal f64 of (key, counter, draw) by the ziggurat (``zig_from_bits`` of ``bits64``)."""
    return zig_from_bits(bits64(key, counter, draw), Z)


@ti.func
def normal_hashed(zig: ti.template(), key, ch, Z: ti.template()):
    """The normal of (key, counter, draw) from ch = counter_hash(counter, draw) (hoisted out of a loop over
    paths or lanes: the same bits as ``normal_of``), by the generator ``zig`` picks."""
    b = mix64(key ^ ch)
    out = 0.0
    if ti.static(zig):
        out = zig_from_bits(b, Z)
    else:
        out = inv_normal_cdf((ti.cast(b >> ti.u64(12), ti.f64) + 0.5) * INV_2_52)
    return out


@ti.func
def normal_of(zig: ti.template(), key, counter, draw, Z: ti.template()):
    """The normal of (key, counter, draw) by the generator the compile-time ``zig`` (0/1) picks."""
    out = 0.0
    if ti.static(zig):
        out = normal_zig(key, counter, draw, Z)
    else:
        out = normal(key, counter, draw)
    return out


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


@ti.kernel
def fill_normals_zig(out: ti.types.ndarray(dtype=ti.f64, ndim=2), seed: ti.u64, path0: ti.i64, counter0: ti.i64,
                     draw0: ti.i32, Z: ti.types.ndarray(dtype=ti.f64, ndim=2)):
    """``fill_normals`` by the ziggurat (Z: ``zig_tables()``)."""
    for i, k in out:
        out[i, k] = normal_zig(path_key(seed, path0 + i), counter0 + k, draw0, Z)


@ti.kernel
def zig_of_bits(out: ti.types.ndarray(dtype=ti.f64, ndim=1), bits: ti.types.ndarray(dtype=ti.u64, ndim=1),
                Z: ti.types.ndarray(dtype=ti.f64, ndim=2)):
    """out[i] = zig_from_bits(bits[i]): the ziggurat of given words (tests drive its wedge and tail paths)."""
    for i in out:
        out[i] = zig_from_bits(bits[i], Z)

