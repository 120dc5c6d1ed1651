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

# SplitMix64 / Mix13 constants (Steele, Lea & Flood 2014; Stafford 2011).
MIX_M1 = 0xBF58476D1CE4E5B9
MIX_M2 = 0x94D049BB133111EB
GOLDEN = 0x9E3779B97F4A7C15          # 2^64 / golden ratio: Weyl increment between paths
SEED_SALT = 0x5851F42D4C957F2D       # separates seed 0 from the all-zero state
COUNTER_SALT = 0x2545F4914F6CDD1D    # separates counter 0 from key collisions
DRAWS_PER_COUNTER = 8                # draw indices 0..7 per counter value
DRAW_NOISE = 0                       # the noise increment of step s: counter s, draw 0
DRAW_INIT = 2                        # initial state: counter 0, draws 2 (Θ0) and 3 (Φ0)
SEED_MAX = 2**63 - 1                 # seeds are 0..SEED_MAX (a u64 kernel argument, kept signed-safe)
INV_2_52 = 1.0 / 4503599627370496.0  # 2^-52

# Wichura (1988), Algorithm AS241 PPND16: Φ⁻¹(p) = q·A(r)/B(r), r = 0.180625 − q², for |q| = |p − 1/2| <= 0.425;
# else r = sqrt(−ln min(p, 1 − p)) and C(r − 1.6)/D(r − 1.6) (r <= 5) or E(r − 5)/F(r − 5), sign of q.
AS241_SPLIT1, AS241_SPLIT2, AS241_CONST1, AS241_CONST2 = 0.425, 5.0, 0.180625, 1.6
AS241_A = (3.3871328727963666080e0, 1.3314166789178437745e+2, 1.9715909503065514427e+3, 1.3731693765509461125e+4,
           4.5921953931549871457e+4, 6.7265770927008700853e+4, 3.3430575583588128105e+4, 2.5090809287301226727e+3)
AS241_B = (1.0, 4.2313330701600911252e+1, 6.8718700749205790830e+2, 5.3941960214247511077e+3,
           2.1213794301586595867e+4, 3.9307895800092710610e+4, 2.8729085735721942674e+4, 5.2264952788528545610e+3)
AS241_C = (1.42343711074968357734e0, 4.63033784615654529590e0, 5.76949722146069140550e0, 3.64784832476320460504e0,
           1.27045825245236838258e0, 2.41780725177450611770e-1, 2.27238449892691845833e-2, 7.74545014278341407640e-4)
AS241_D = (1.0, 2.05319162663775882187e0, 1.67638483018380384940e0, 6.89767334985100004550e-1,
           1.48103976427480074590e-1, 1.51986665636164571966e-2, 5.47593808499534494600e-4, 1.05075007164441684324e-9)
AS241_E = (6.65790464350110377720e0, 5.46378491116411436990e0, 1.78482653991729133580e0, 2.96560571828504891230e-1,
           2.65321895265761230930e-2, 1.24266094738807843860e-3, 2.71155556874348757815e-5, 2.01033439929228813265e-7)
AS241_F = (1.0, 5.99832206555887937690e-1, 1.36929880922735805310e-1, 1.48753612908506148525e-2,
           7.86869131145613259100e-4, 1.84631831751005468180e-5, 1.42151175831644588870e-7, 2.04426310338993978564e-15)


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

