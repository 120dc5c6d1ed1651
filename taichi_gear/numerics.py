"""Numerical constants shared by the Taichi kernels (``kernels/``) and their numpy twins (``reference/``).

Both sides import this module and never each other, so a twin is an independent implementation of the
same algorithm with the same tuning. Nothing here imports Taichi or numpy.

* region codes of the piecewise-linear vector field (free play and the two contacts of eq. (3));
* tuning of the exact flow map's crossing search and of the paper's RK4 switch location (Sect. 5.2);
* interpolation stencil sizes of the PI step (eqs. (12)-(17));
* constants of the counter-based RNG and of the normal quantile (Monte Carlo, Sect. 6.1).

References
----------
Naess, A., Kolnes, F. E., Mo, E. (2007). Stochastic spur gear dynamics by numerical path integration.
Journal of Sound and Vibration 302(4-5), 936-950. Equation, section and figure numbers are the paper's.
"""

import math

# ---- regions of the dead-zone function B, eq. (3) ---------------------------------------------------
FREE, UPPER, LOWER = 0, 1, -1        # |Θ| <= β, Θ > β, Θ < −β

# ---- exact flow map: crossing search and closed forms ------------------------------------------------
H_CONTACT = 0.1        # sampling interval in contact <= H_CONTACT / ω  (≈ 1/63 of the contact period)
H_FREE = 0.05          # sampling interval in free play <= H_FREE (forcing period 1) and <= H_FREE / δ
MAX_SEGMENTS = 256     # most region segments (crossings + 1) in one step; beyond: NaN
ROOT_MAXITER = 60      # safeguarded-Newton iterations for a crossing / turning point
ROOT_XTOL = 1e-13      # stop when the Newton step < ROOT_XTOL · sampling interval (quadratic: error ~ step²)
RESONANCE_RTOL = 1e-12 # (ω²−Ω²)² + (δΩ)² below this · (ω²+Ω²)² : forcing resonant with the contact oscillator
PHI_SERIES = 0.5       # |z| below this: (e^z − 1)/z and (e^z − 1 − z)/z² by Taylor series
PHI_TERMS = 19         # series of phi2 = Σ_{j=0}^{PHI_TERMS-1} z^j/(j+2)!  (next term 0.5^19/21! < 1e-25)
PHI_SMALL = 1e-2       # |z| below this: the same series with PHI_TERMS_SMALL terms
PHI_TERMS_SMALL = 8    # (next term 1e-16/10! < 1e-22)
PHI_TINY = 1e-5        # |z| below this: PHI_TERMS_TINY terms (next term 1e-20/6! < 1e-22)
PHI_TERMS_TINY = 4
SINCOS_SERIES = 0.25   # |x| below this: sin x, cos x (phases πs, ω_d s of a segment point) by Taylor polynomials
SINCOS_TINY = 0.05     # |x| below this: the polynomials to x⁹ and x¹⁰ only (next terms < 1.2e-22)
EXP_SERIES = 1e-3      # |x| below this: e^x (contact decay e^{−γs}) by its Taylor polynomial, degree 6 (error < 1e-25)
SINH_SERIES = 1e-2     # |y| below this: sinh y by its Taylor series (overdamped contact only)
CERT_MARGIN = 1e-9     # relative safety margin of the no-crossing certificates
GRAZE_RTOL = 1e-14     # a turning point outside its region by less than GRAZE_RTOL·β (round-off of the gap, up to
                       # ~1e-15 β) is a graze counted as inside: no sub-round-off excursion, no chatter of empty segments
TAIL_RTOL = 1e-15      # after a crossing, a rest of the step below TAIL_RTOL·|Δt| (the round-off of summing the
                       # segment times) is not integrated: the step ends on the crossing (no chatter of empty segments)
GAP_RTOL = 0.0         # crossing Newton may stop early when the predicted gap after the step is below GAP_RTOL·β
                       # (and r/|g'| below ROOT_XTOL·h). Off: at 1e-17 the early stop cost the orbit finder's
                       # Jacobians accuracy (det D S^4 off by 1.9e-8 instead of < 3e-9 for a P(4,1,1) orbit at
                       # δ = 5e-5, tests/dynamics/test_orbits.py), so Newton converges as before
NEWTON_DXMAX = 1e-5    # ... and that step is below NEWTON_DXMAX · sampling interval (Taylor of Φ to the root exact)

# ---- the paper's RK4 step with switch location (Sect. 5.2, Fig. 5) -----------------------------------
RK4_MAXITER = 60       # Newton iterations for the RK4 switch time
RK4_XTOL = 1e-14       # relative (to the step) tolerance of the RK4 switch time

# ---- time-varying mesh stiffness k(t) = κ(1 + a cos(2πt + ψ)): no closed form in contact --------------
KT_OMEGA_H = 0.02      # with a != 0 every flow is RK4 with switch location in substeps of ω_max·h <= KT_OMEGA_H
                       # (ω_max = sqrt(2κ(1 + a)); global error ≈ (ωh)^4/120 · ω per period ≈ 2e-8 at κ = 110)
KT_SEG_DEGREE = 8      # table stepper's k(t) crossing steps: a region's flow inside a sub-step by its Taylor
                       # polynomial of this degree about the segment start ...
KT_SEG_OMEGA_H = 0.05  # ... on sub-steps with ω_tot·h <= this (ω_tot = sqrt(2κ(1 + a)) + δ + 2π): next term
                       # 0.05^9/9! < 6e-18 of the state's scale

# ---- path integration, eqs. (12)-(17) -----------------------------------------------------------------
INTERPS = ("linear", "bspline")
STENCIL_SIZE = {"linear": 2, "bspline": 4}   # points per axis of the interpolation stencil
INVALID = -(1 << 30)   # base index of a pre-image outside the grid box

# ---- tabulated Monte Carlo steps (kernels/mc_tab.py and its twin) -----------------------------------------
TAB_MARGIN = 1e-6     # relative safety margin on the curvature bounds M of the stays-in-region certificate
TAB_ULPS = 64.0       # absolute margin: this many ulps of |Θ0| + |Θ1| (round-off of the affine image)
N_CONST = 6           # entries of the scalar table Q: mf0, mf1, mc0, mc1, 2κ, unused

# ---- counter-based RNG (Monte Carlo) ---------------------------------------------------------------------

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

# Ziggurat normal (Marsaglia & Tsang 2000, "The ziggurat method for generating random variables", J. Stat.
# Softw. 5(8)): the half-normal f(x) = exp(−x²/2) covered by ZIG_LAYERS boxes of equal area ZIG_V. Box i >= 1
# spans [0, ZIG_X[i]] × [ZIG_F[i], ZIG_F[i+1]] (ZIG_F[i] = f(ZIG_X[i])); box 0 is [0, ZIG_R] × [0, f(ZIG_R)]
# plus the tail x > ZIG_R, drawn as the box [0, ZIG_X[0]] with ZIG_X[0] = ZIG_V / f(ZIG_R). ZIG_X[1] = ZIG_R,
# ZIG_X[ZIG_LAYERS] = 0, ZIG_F[0] = 0 (unused), ZIG_F[ZIG_LAYERS] = 1. Computed here in plain floats (ZIG_R by
# bisection to the last bit: the top box closes at x = 0; the box areas then agree to 4e-12 relative, the
# round-off of the recursion); kernels and twins get the same tuples.
ZIG_LAYERS = 1024                    # boxes: 10 bits of a word for the layer index, the next bit the sign
ZIG_RETRY = GOLDEN                   # further 64-bit words of a draw: mix(bits + j · ZIG_RETRY), j = 1, 2, ...


def _ziggurat_tables(n):

    def f(x):
        return math.exp(-0.5 * x * x)

    def layers(r):
        v = r * f(r) + math.sqrt(0.5 * math.pi) * math.erfc(r / math.sqrt(2.0))
        xs = [v / f(r), r]
        for _ in range(2, n):
            y = f(xs[-1]) + v / xs[-1]
            if y >= 1.0:
                return None, v
            xs.append(math.sqrt(-2.0 * math.log(y)))
        return xs, v

    lo, hi = 2.0, 5.0          # the top box overshoots (layers None) for r < ZIG_R, stays below 1 for r > ZIG_R
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if mid in (lo, hi):
            break
        xs, v = layers(mid)
        if xs is None or f(xs[-1]) + v / xs[-1] >= 1.0:
            lo = mid
        else:
            hi = mid
    xs, v = layers(hi)
    xs.append(0.0)
    return hi, v, tuple(xs), (0.0,) + tuple(f(x) for x in xs[1:])


ZIG_R, ZIG_V, ZIG_X, ZIG_F = _ziggurat_tables(ZIG_LAYERS)
del _ziggurat_tables
