"""Tabulated Monte Carlo steps of eq. (16): the exact flow of eq. (11) as a per-phase affine map, with the
crossing solver of ``kernels/flow.py`` only on the steps where a crossing of Θ = ±β cannot be ruled out.

Dead-zone coordinates. With b = Θ − clamp(Θ, −β, β) (= B(Θ) of eq. (3); b = Θ ∓ β in contact, 0 in free
play) the linear dynamics of each region of eq. (3) read b' = Φ, Φ' = 4πδ − δΦ − 2κb + ε cos 2πt, the same
for the upper and the lower contact. For a fixed step Δt = 1/K the exact flow over one step *inside* a
region is therefore affine,

    Θ1 = Θ0 + P11_r b0 + P12_r Φ0 + D1_r(k),   Φ1 = P21_r b0 + P22_r Φ0 + D2_r(k),

with r = 0 (free play) or 1 (contact, both sides) and the forcing phase k = s mod K of step s. P_r is
e^{A_r Δt} (minus the identity in the Θ row), D_r(k) the forced response from b = Φ = 0 at phase kΔt:
tabulated once (``build_tables``), 2 × 4 + 2 × K × 2 numbers in f64.

Certificate (a step uses the table only where it provably stays in its region). Let g(s) be the signed
distance to the boundary along the region's *linear* trajectory (free: β − |Θ|; contact: |Θ| − β, sign
fixed by the start), a C² function on [0, Δt]. With |g''| <= M on [0, Δt] the interpolation bound gives
g(s) >= min(g(0), g(Δt)) − M Δt²/8, so min(g0, g1) > M Δt²/8 proves that the linear trajectory never
reaches the boundary: it is the true one. The bounds M (δ >= 0, κ > 0):

* free play: Φ' = −δ(Φ − 4π) + ε cos 2πt with Φ − 4π − v_p(t) decaying, so
  M_f = ε + δ (2 A_f + 4π + |Φ0|), A_f the amplitude of the free particular velocity v_p;
* contact: with w = u − u_p (u = b − 4πδ/2κ, u_p the forced response, amplitude A_c) the energy
  E = 2κ w² + w'² does not grow (dE/dt = −2δ w'²), so |Φ'| = |u_p'' + w''| <= 4π² A_c + (ω + δ) √E0,
  ω = √(2κ). E0 needs u_p(kΔt), u_p'(kΔt): the table ``U`` (K × 2).

Time-varying mesh stiffness k(t) = κ(1 + a cos(2πt + ψ)): the contact flow is still affine over a
step but its matrix depends on the phase, so the contact entries become per-phase tables PK (K, 4), D[1],
U and W (K,) = 2k(t_k), computed once by ``linear.contact_tables`` (Gauss-Legendre order 8, to
round-off) and written over the constant-κ ones. The energy of w = z − z_p (z_p the periodic orbit of
permanent contact) then obeys dE/dt <= G E with G = 2πa/(1 − a), so the contact bound becomes
M_c = max|Φ_p'| + (√(2κ(1 + a)) + δ) e^{GΔt/2} √E0 with E0 = 2k(t_k) w0² + w0'². Free play does not depend
on k(t).

Crossing steps with k(t) (``kt_sub_events``) run on sub-step tables: the step is split into the n sub-steps of
the direct stepper's RK4 (``sub_steps``: ω_max h <= KT_OMEGA_H, so both look at the regions at the same times),
and for each (phase k, sub-step j) the exact affine maps of free play (SF, ``build_sub_tables``) and of the
k(t) contact (SC, ``linear.step_maps`` with K·n phases) are tabulated. A sub-step whose map ends in its start
region is that map (exact, a few flops); only a sub-step that ends elsewhere locates its switch, with the
region's Taylor polynomial of degree KT_SEG_DEGREE about the segment start (eq. (11) in that region; ω_tot h
<= KT_SEG_OMEGA_H makes it exact to rounding) and Newton on it, then the next region from Θ = ±β. This is the
decision rule of the direct stepper's RK4 with switch location (Sect. 5.2) on the exact flow instead of RK4,
so a path agrees with the direct one to the direct's RK4 error (~3e-8 β over 1.5 periods) and is closer to an
independent DOP853 solution; a crossing step costs ~9 table sub-steps and one or two Taylor segments instead
of ~9 RK4 substeps with Newton. Without the sub-step tables (``advance_tab(..., sub=None)``) the crossing solver
is ``rk4.flow_kt_events`` (RK4 in every substep).

Both bounds carry a relative margin TAB_MARGIN plus an absolute TAB_ULPS ulps of the state (round-off of
the affine image). The test costs a few flops (the contact bound h > mc1 √E0 is tested as h > 0 and
h² > mc1² E0, no sqrt: 0.3-0.9 ns less of the ~9 ns CPU per path-step, the same fallbacks and states over
2e8 path-steps of Table 1); a step that fails it (near a boundary, or NaN) is done by
``flow.flow_exact_events`` (``kt_sub_events`` with k(t)), so a path equals today's exact flow map to
round-off whatever its number of crossings. The interpolation bound needs no assumption on ωΔt (unlike a test on the sign
of Φ, which sees one extremum per step and so is exact only for ωΔt < π).

Counters per path and side (column 0: drive side Θ > β, column 1: back side Θ < −β): impacts (entries into the
contact, from ``flow_exact_events``) and separations (exits), the latter from entries + [start in that contact]
− [end in that contact] of each fallback step.

State precision: ``real`` (a compile-time ti.f64 or ti.f32) is the type of the state arrays and of the
tabulated step; the tables, the noise draw and the fallback crossing solver stay f64, the histograms are
i64 counts. The numpy twin of every kernel here is ``taichi_gear.reference.mc_tab``.
"""

import math

import numpy as np
import taichi as ti

from taichi_gear.kernels import rng
from taichi_gear.kernels.elementary import phi12, safeguarded_step, sinh, vec2f64
from taichi_gear.kernels.flow import (AC, AF, AMPC, AMPF, BC, BF, DISC, GAM, OFF, W2, consts, flow_events_k,
                                      start_region, vec4f64)
from taichi_gear.kernels.mc import bin_sample
from taichi_gear.numerics import (FREE, KT_OMEGA_H, KT_SEG_DEGREE, KT_SEG_OMEGA_H, LOWER, MAX_SEGMENTS, RK4_MAXITER,
                                  RK4_XTOL, UPPER)

__all__ = ["build_tables", "build_sub_tables", "sub_steps", "advance_tab", "init_paths_real", "histogram_real",
           "TAB_MARGIN", "TAB_ULPS", "N_CONST", "LANES_CPU", "lanes_for"]

from taichi_gear.numerics import N_CONST, TAB_MARGIN, TAB_ULPS  # noqa: E402,F401  (shared with the twin)
LANES_CPU = 4         # paths per thread on CPUs (independent dependency chains); 1 on GPUs
CPU_BLOCK = 512       # Taichi's CPU range-for gives each thread one block of at least this many iterations


def lanes_for(n_paths: int, cpu: bool, threads: int) -> int:
    """Paths per iteration of ``_advance_tab``'s loop: LANES_CPU on a CPU where the n_paths / LANES_CPU iterations
    still reach every thread (more than CPU_BLOCK x (threads − 1)), else 1. Measured at δ = 3e-5, ε = 1e-4 on 2
    threads: 1000 paths 2.1e7 path-steps/s at 4 lanes (one thread), 3.5e7 at 1; 4000 paths 4.4e7 at 4, 3.3e7 at 1."""
    if not cpu:
        return 1
    return LANES_CPU if -(-n_paths // LANES_CPU) > CPU_BLOCK * (max(1, threads) - 1) else 1

TWO_PI = 2.0 * math.pi
FOUR_PI = 4.0 * math.pi
PI = math.pi

_DEG = KT_SEG_DEGREE
_TP = [TWO_PI ** n / math.factorial(n) for n in range(_DEG + 1)]   # (2π)^n / n!: Taylor of cos(2π(t + σ))
vecc = ti.types.vector(_DEG + 1, ti.f64)                           # Taylor coefficients of one segment

f64_1d = ti.types.ndarray(dtype=ti.f64, ndim=1)
f64_2d = ti.types.ndarray(dtype=ti.f64, ndim=2)
f64_3d = ti.types.ndarray(dtype=ti.f64, ndim=3)
i32_1d = ti.types.ndarray(dtype=ti.i32, ndim=1)
i32_2d = ti.types.ndarray(dtype=ti.i32, ndim=2)
i64_1d = ti.types.ndarray(dtype=ti.i64, ndim=1)
i64_3d = ti.types.ndarray(dtype=ti.i64, ndim=3)


@ti.kernel
def build_tables(P: f64_2d, D: f64_3d, U: f64_2d, Q: f64_1d, PK: f64_2d, W: f64_1d, dt: ti.f64,
                 beta: ti.f64, delta: ti.f64, eps: ti.f64, kappa: ti.f64):
    """Fill the step tables for Δt = dt, K = D.shape[1] phases (twin: ``reference.mc_tab.build_tables``).

    P (2, 4): (P11, P12, P21, P22) of free play (row 0) and contact (row 1);
    D (2, K, 2): forced response (ΔΘ, Φ) over the step from phase k·dt;
    U (K, 2): (4πδ/2κ + u_p, u_p') at phase k·dt (contact certificate);
    Q (N_CONST,): mf0, mf1 (M_f Δt²/8 = mf0 + mf1 |Φ0|), mc0, mc1 (M_c Δt²/8 = mc0 + mc1 √E0), 2κ;
    PK (K, 4): the contact step matrix P[1] of each phase; W (K,): the energy weight 2κ of each phase.
    These are the constant-κ tables; with k(t) the caller overwrites the contact entries (PK, D[1], U, W,
    Q[2], Q[3]) by ``linear.contact_tables(p, K).fill`` (numpy).
    """
    ti.loop_config(serialize=True)
    for _ in range(1):
        h = dt
        c = consts(beta, delta, eps, kappa)      # the constants of the exact flow map (kernels.flow)
        w2, gam, disc, off = c[W2], c[GAM], c[DISC], c[OFF]
        ac, bc, af, bf, amp_c, amp_f = c[AC], c[BC], c[AF], c[BF], c[AMPC], c[AMPF]
        # contact: E = exp(A_c h) from the damped-oscillator functions C(h), S(h)
        C = 1.0
        S = h
        if disc < 0.0:
            wd = ti.sqrt(-disc)
            C = ti.cos(wd * h)
            S = ti.sin(wd * h) / wd
        elif disc > 0.0:
            mu = ti.sqrt(disc)
            em = ti.exp(mu * h)
            C = 0.5 * (em + 1.0 / em)
            S = sinh(mu * h) / mu
        e = ti.exp(-gam * h)
        E11 = e * (C + gam * S)
        E12 = e * S
        E21 = -e * w2 * S
        E22 = e * (C - gam * S)
        P[1, 0] = E11 - 1.0
        P[1, 1] = E12
        P[1, 2] = E21
        P[1, 3] = E22
        # free play
        z = -delta * h
        pp = phi12(z)
        ef = ti.exp(z)
        P[0, 0] = 0.0
        P[0, 1] = h * pp[0]
        P[0, 2] = 0.0
        P[0, 3] = ef
        nk = D.shape[1]
        for k in range(nk):
            t0 = ti.cast(k, ti.f64) * h
            t1 = t0 + h
            c0 = ti.cos(TWO_PI * t0)
            s0 = ti.sin(TWO_PI * t0)
            c1 = ti.cos(TWO_PI * t1)
            s1 = ti.sin(TWO_PI * t1)
            # contact: b = off + u_p + w; b1 = E b0 + D  with  D = y(t1) − E y(t0), y = (off + u_p, u_p')
            y0a = off + (ac * c0 + bc * s0)
            y0b = TWO_PI * (bc * c0 - ac * s0)
            y1a = off + (ac * c1 + bc * s1)
            y1b = TWO_PI * (bc * c1 - ac * s1)
            D[1, k, 0] = y1a - (E11 * y0a + E12 * y0b)
            D[1, k, 1] = y1b - (E21 * y0a + E22 * y0b)
            U[k, 0] = y0a
            U[k, 1] = y0b
            PK[k, 0] = E11 - 1.0
            PK[k, 1] = E12
            PK[k, 2] = E21
            PK[k, 3] = E22
            W[k] = w2
            # free: Φ1 = v_p(t1) + e^{−δh}(Φ0 − v_p(t0)) + 4πδ h φ1;  ΔΘ = ∫v_p + h φ1 (Φ0 − v_p(t0)) + 4πδ h² φ2
            vp0 = af * c0 + bf * s0
            vp1 = af * c1 + bf * s1
            m = TWO_PI * (t0 + 0.5 * h)
            ip = (ti.sin(PI * h) / PI) * (af * ti.cos(m) + bf * ti.sin(m))
            D[0, k, 0] = ip - h * pp[0] * vp0 + FOUR_PI * delta * h * h * pp[1]
            D[0, k, 1] = vp1 - ef * vp0 + FOUR_PI * delta * h * pp[0]
        q = 0.125 * h * h * (1.0 + TAB_MARGIN)
        Q[0] = (eps + delta * (2.0 * amp_f + FOUR_PI)) * q
        Q[1] = delta * q
        Q[2] = 4.0 * PI * PI * amp_c * q
        Q[3] = (ti.sqrt(w2) + delta) * q
        Q[4] = w2
        Q[5] = 0.0


def sub_steps(dt: float, kappa: float, kamp: float, delta: float) -> int:
    """Sub-steps per step of the k(t) crossing solver (``kt_sub_events``): as many as the direct stepper's RK4
    (``rk4.kt_substeps``: ω_max h <= KT_OMEGA_H, the same partition, so both test the regions at the same times),
    more where needed for the Taylor segments (ω_tot h <= KT_SEG_OMEGA_H, ω_tot = ω_max + δ + 2π)."""
    w = math.sqrt(2.0 * kappa * (1.0 + abs(kamp)))
    n_rk4 = max(1, math.ceil(abs(dt) * w / KT_OMEGA_H))
    return max(n_rk4, math.ceil(abs(dt) * (w + delta + TWO_PI) / KT_SEG_OMEGA_H))


@ti.kernel
def build_sub_tables(SF: f64_3d, dt: ti.f64, beta: ti.f64, delta: ti.f64, eps: ti.f64, kappa: ti.f64):
    """Free-play sub-step tables of the k(t) crossing solver (twin: ``reference.mc_tab.substep_tables``).

    SF (K, n, 2): forced response (ΔΘ, Φ) of free play, eq. (11) with B = 0, over the sub-step h = dt/n from
    t = k dt + j h (the closed form of ``build_tables``'s row 0 for the step h). The sub-step matrix
    (h φ1(−δh), e^{−δh}) is recomputed by ``advance_tab`` from h; the contact sub-step maps of k(t) come
    from the caller (``linear.step_maps`` with K·n phases).
    """
    nk = SF.shape[0]
    ns = SF.shape[1]
    h = dt / ti.cast(ns, ti.f64)
    c = consts(beta, delta, eps, kappa)
    af, bf = c[AF], c[BF]
    pp = phi12(-delta * h)
    ef = ti.exp(-delta * h)
    for k, j in ti.ndrange(nk, ns):
        t0 = ti.cast(k, ti.f64) * dt + ti.cast(j, ti.f64) * h
        t1 = t0 + h
        vp0 = af * ti.cos(TWO_PI * t0) + bf * ti.sin(TWO_PI * t0)
        vp1 = af * ti.cos(TWO_PI * t1) + bf * ti.sin(TWO_PI * t1)
        m = TWO_PI * (t0 + 0.5 * h)
        ip = (ti.sin(PI * h) / PI) * (af * ti.cos(m) + bf * ti.sin(m))
        SF[k, j, 0] = ip - h * pp[0] * vp0 + FOUR_PI * delta * h * h * pp[1]
        SF[k, j, 1] = vp1 - ef * vp0 + FOUR_PI * delta * h * pp[0]


@ti.func
def _cos_shift(n: ti.template(), c: ti.f64, s: ti.f64) -> ti.f64:
    """cos(x + nπ/2) from c = cos x, s = sin x (n compile-time: the n-th derivative of cos, over 1)."""
    r = c
    if ti.static(n % 4 == 1):
        r = -s
    elif ti.static(n % 4 == 2):
        r = -c
    elif ti.static(n % 4 == 3):
        r = s
    return r


@ti.func
def _seg_poly(contact: ti.i32, t: ti.f64, u0: ti.f64, v0: ti.f64, delta: ti.f64, eps: ti.f64, kappa: ti.f64,
              kamp: ti.f64, kph: ti.f64) -> vecc:
    """Taylor coefficients U_n of u(t + σ) = Σ U_n σ^n, n <= KT_SEG_DEGREE, of eq. (11) in one region of eq. (3):
    u' = v, v' = 4πδ − δv − 2k(t)u + ε cos 2πt with u = B(Θ) in contact (``contact`` = 1, k(t) = κ(1 + a cos(2πt + ψ)))
    or u = Θ in free play (k = 0), from u(t) = u0, v(t) = v0. Φ(t + σ) is the derivative Σ n U_n σ^{n−1}
    (U_{n+1} = V_n/(n + 1) term by term); twin: ``reference.mc_tab._seg_poly``."""
    w = TWO_PI * t
    cf = ti.cos(w)
    sf = ti.sin(w)
    kk = 0.0
    ck = 0.0
    sk = 0.0
    if contact != 0:
        kk = 2.0 * kappa
        ck = ti.cos(w + kph)
        sk = ti.sin(w + kph)
    ka = kk * kamp
    k2 = vecc(0.0)                      # Taylor coefficients of 2k(t + σ) (0 in free play)
    k2[0] = kk + ka * ck
    for j in ti.static(range(1, _DEG)):
        k2[j] = ka * _TP[j] * _cos_shift(j, ck, sk)
    U = vecc(0.0)
    V = vecc(0.0)
    U[0] = u0
    V[0] = v0
    for m in ti.static(range(_DEG)):
        U[m + 1] = V[m] * (1.0 / (m + 1))
        if ti.static(m + 1 < _DEG):
            f = eps * _TP[m] * _cos_shift(m, cf, sf)
            if ti.static(m == 0):
                f += FOUR_PI * delta
            conv = k2[0] * U[m]
            for j in ti.static(range(1, m + 1)):
                conv += k2[j] * U[m - j]
            V[m + 1] = (f - delta * V[m] - conv) * (1.0 / (m + 1))
    return U


@ti.func
def _poly(c: vecc, x: ti.f64) -> ti.f64:
    r = c[_DEG]
    for n in ti.static(range(_DEG - 1, -1, -1)):
        r = r * x + c[n]
    return r


@ti.func
def _dpoly(c: vecc, x: ti.f64) -> ti.f64:
    r = _DEG * c[_DEG]
    for n in ti.static(range(_DEG - 1, 0, -1)):
        r = r * x + n * c[n]
    return r


@ti.func
def _poly_root(A: vecc, hi: ti.f64, flo: ti.f64, fhi: ti.f64) -> ti.f64:
    """Root of the polynomial A on [0, hi] with A(0) = flo, A(hi) = fhi of opposite signs: safeguarded Newton
    (the control flow of ``rk4._switch_time``, tolerance RK4_XTOL·hi as the direct stepper's switch time) from the
    secant point; 0 when the signs agree (a graze that leaves the region at once)."""
    out = hi
    if flo == 0.0 or flo * fhi > 0.0:
        out = 0.0
    elif fhi != 0.0:
        xl = 0.0
        xh = hi
        if flo > 0.0:
            xl = hi
            xh = 0.0
        rts = hi * flo / (flo - fhi)
        dxold = hi
        dx = dxold
        for it in range(RK4_MAXITER + 1):
            f = _poly(A, rts)
            df = _dpoly(A, rts)
            if f == 0.0:
                break
            if f < 0.0:
                xl = rts
            else:
                xh = rts
            if it == RK4_MAXITER:
                break
            sf = safeguarded_step(f, df, rts, xl, xh, dx, dxold)
            rts = sf[0]
            dxold = dx
            dx = sf[1]
            if ti.abs(dx) <= RK4_XTOL * hi:
                break
        out = rts
    return out


@ti.func
def _region(x: ti.f64, beta: ti.f64) -> ti.i32:
    r = FREE
    if x > beta:
        r = UPPER
    elif x < -beta:
        r = LOWER
    return r


@ti.func
def _switching_substep(x_in: ti.f64, v_in: ti.f64, reg_in: ti.i32, tj: ti.f64, h: ti.f64, beta: ti.f64, delta: ti.f64,
                       eps: ti.f64, kappa: ti.f64, kamp: ti.f64, kph: ti.f64) -> vec4f64:
    """A k(t) sub-step of length h from tj that ends in another region than its start region ``reg_in``: segments
    by the regions' Taylor polynomials (``_seg_poly``), the switch time at Θ = ±β by Newton on the gap polynomial,
    Φ there from its derivative; (Θ, Φ, entries into Θ > β, entries into Θ < −β), NaN after MAX_SEGMENTS."""
    x = x_in
    v = v_in
    reg = reg_in
    npl = 0.0
    nmi = 0.0
    t = tj
    rem = h
    active = 1
    for _seg in range(MAX_SEGMENTS):
        off = 0.0
        if reg == UPPER:
            off = beta
        elif reg == LOWER:
            off = -beta
        c = _seg_poly(0 if reg == FREE else 1, t, x - off, v, delta, eps, kappa, kamp, kph)
        xe = off + _poly(c, rem)
        ve = _dpoly(c, rem)
        r1 = _region(xe, beta)
        if r1 == reg:
            x = xe
            v = ve
            active = 0
            break
        bnd = off
        if reg == FREE:
            bnd = beta if r1 == UPPER else -beta
        # gap Θ − bnd along the segment; from the boundary itself its quotient by σ (the next root)
        onb = x == bnd
        A = vecc(0.0)
        for n in ti.static(range(_DEG)):
            A[n] = ti.select(onb, c[n + 1], c[n])
        A[_DEG] = ti.select(onb, 0.0, c[_DEG])
        flo = v
        fhi = (xe - bnd) / rem
        if not onb:
            A[0] = x - bnd
            flo = x - bnd
            fhi = xe - bnd
        tau = _poly_root(A, rem, flo, fhi)
        v = _dpoly(c, tau)
        x = bnd
        t += tau
        rem -= tau
        if reg == FREE:
            if bnd > 0.0:
                npl += 1.0
                reg = UPPER
            else:
                nmi += 1.0
                reg = LOWER
        else:
            reg = FREE
        if not rem > 0.0:
            active = 0
            break
    if active == 1:
        x = ti.math.nan
        v = ti.math.nan
    return vec4f64([x, v, npl, nmi])


@ti.func
def kt_sub_events(x_in: ti.f64, v_in: ti.f64, k: ti.i32, dt: ti.f64, beta: ti.f64, delta: ti.f64, eps: ti.f64,
                  kappa: ti.f64, kamp: ti.f64, kph: ti.f64, pf0: ti.f64, pf1: ti.f64, SF: ti.template(),
                  SC: ti.template()) -> vec4f64:
    """Crossing step of phase k with k(t) = κ(1 + a cos(2πt + ψ)) from sub-step tables: (Θ, Φ, n_plus, n_minus).

    The step is split into the n = SF.shape[1] sub-steps of ``sub_steps`` (the direct stepper's RK4 substeps).
    A sub-step whose tabulated exact map of its start region (free play: (pf0, pf1) = (h φ1(−δh), e^{−δh}) and
    SF (K, n, 2); contact: SC (K, n, 6) = (E11 − 1, E12, E21, E22, c1, c2) of the k(t) contact map in b = B(Θ),
    eq. (3)) ends in that region is taken as it is; where it ends in another region the sub-step runs in
    segments: the region's Taylor polynomial (``_seg_poly``) from the segment start, the switch time at Θ = ±β by
    Newton on it, Φ there from its derivative, then the next region from the switch. This is the decision rule
    of the direct stepper's ``rk4._rk4_switching`` (the region at each sub-step end) on the exact flow of
    eq. (11) instead of RK4; entries are counted in forward time as ``flow_kt_events`` counts them.
    """
    x = x_in
    v = v_in
    npl = 0.0
    nmi = 0.0
    ns = SF.shape[1]
    h = dt / ti.cast(ns, ti.f64)
    tk = ti.cast(k, ti.f64) * dt
    if not ((x == x) and (v == v) and ti.abs(x) < 1e308 and ti.abs(v) < 1e308):
        x = ti.math.nan
        v = ti.math.nan
    else:
        for j in range(ns):
            tj = tk + ti.cast(j, ti.f64) * h
            reg = start_region(x, v, tj, 1.0, beta, delta, eps)
            x1 = 0.0
            v1 = 0.0
            if reg == FREE:
                x1 = x + pf0 * v + SF[k, j, 0]
                v1 = pf1 * v + SF[k, j, 1]
            else:
                b = x - (beta if reg == UPPER else -beta)
                x1 = x + SC[k, j, 0] * b + SC[k, j, 1] * v + SC[k, j, 4]
                v1 = SC[k, j, 2] * b + SC[k, j, 3] * v + SC[k, j, 5]
            if _region(x1, beta) == reg:
                x = x1
                v = v1
            else:                                        # a switch in this sub-step: segments by Taylor polynomials
                r = _switching_substep(x, v, reg, tj, h, beta, delta, eps, kappa, kamp, kph)
                x = r[0]
                v = r[1]
                npl += r[2]
                nmi += r[3]
    return vec4f64([x, v, npl, nmi])


@ti.func
def tab_step(real: ti.template(), L: ti.template(), x, v, k: ti.i32, beta, Pf, PK: ti.template(), D: ti.template(),
             U: ti.template(), W: ti.template(), q, ulp):
    """Affine step of phase k for L paths (L-vectors x, v) and its certificate: (Θ1, Φ1, ok) L-vectors.

    ok[l] = 1 where path l provably stays in its region over the step (0 for NaN). Arithmetic in ``real``:
    x, v, beta, ulp and the hoisted tables Pf (P of free play, a 4-vector) and q (Q[0:4]) are ``real``;
    PK (K, 4) (the contact matrix of phase k), D (2, K, 2), U (K, 2) and W (K,) are f64 ndarrays, cast on load.
    """
    one = ti.cast(1.0, real)
    Pc = ti.Vector([PK[k, 0], PK[k, 1], PK[k, 2], PK[k, 3]], dt=real)
    b = x - ti.math.clamp(x, -beta, beta)              # B(Θ) of eq. (3)
    c = b != 0.0
    p0 = ti.select(c, Pc[0], Pf[0])
    p1 = ti.select(c, Pc[1], Pf[1])
    p2 = ti.select(c, Pc[2], Pf[2])
    p3 = ti.select(c, Pc[3], Pf[3])
    d1 = ti.Vector([ti.cast(D[ti.select(c[l], 1, 0), k, 0], real) for l in ti.static(range(L))], dt=real)
    d2 = ti.Vector([ti.cast(D[ti.select(c[l], 1, 0), k, 1], real) for l in ti.static(range(L))], dt=real)
    x1 = x + p0 * b + p1 * v + d1
    v1 = p2 * b + p3 * v + d2
    ax = ti.abs(x)
    # free: β − max(|Θ0|, |Θ1|) > M_f Δt²/8;  contact: min(|Θ0|, σΘ1) − β > M_c Δt²/8
    sig = ti.select(x > 0.0, one, -one)
    w0 = b - ti.cast(U[k, 0], real)
    wv0 = v - ti.cast(U[k, 1], real)
    en = ti.cast(W[k], real) * w0 * w0 + wv0 * wv0
    g_f = beta - ti.max(ax, ti.abs(x1))
    g_c = ti.min(ax, sig * x1) - beta
    # h = g − (the bound's constant part) − ulps; contact: h > q3 √E0 tested as h > 0 and h² > q3² E0 (no sqrt)
    h = ti.select(c, g_c, g_f) - ti.select(c, q[2], q[0] + q[1] * ti.abs(v)) - ulp * (ax + ti.abs(x1))
    ok = ti.select(h > 0.0, ti.select(c, ti.select(h * h > q[4] * en, 1, 0), 1), 0)
    return x1, v1, ok


def advance_tab(th, ph, imp, sep, seed, path0, n_total, s0, nsteps, dt, P, D, U, Q, PK, W, beta, delta, eps, kappa,
                kamp, kph, lam, hist_from, hist_stride, counts, outside, fallback, th_min, inv_hth, ph_min, inv_hph, Z,
                real, L, zig, sub=None):
    """Advance every path by ``nsteps`` steps of eq. (16) from step index ``s0`` (tabulated exact flow).

    The arguments of ``_advance_tab`` (see there), and ``sub``: None, or with k(t) (kamp != 0) the sub-step
    tables (SF (K, n, 2) of ``build_sub_tables``, SC (K, n, 6) the contact sub-step maps) of ``kt_sub_events``,
    the crossing solver then. Without them the k(t) crossing solver is ``rk4.flow_kt_events`` (RK4 in every
    substep); with constant κ the tables are not used (the exact closed-form solver).
    """
    kt = 0 if sub is None or kamp == 0.0 else 1
    SF, SC = sub if kt else _NO_SUB
    _advance_tab(th, ph, imp, sep, seed, path0, n_total, s0, nsteps, dt, P, D, U, Q, PK, W, SF, SC, beta, delta, eps,
                 kappa, kamp, kph, lam, hist_from, hist_stride, counts, outside, fallback, th_min, inv_hth, ph_min,
                 inv_hph, Z, real, L, zig, kt)


_NO_SUB = (np.zeros((1, 1, 2)), np.zeros((1, 1, 6)))     # placeholders where the crossing solver needs no sub-steps


@ti.func
def _crossing_step(xd: ti.f64, vd: ti.f64, k: ti.i32, t: ti.f64, acc0: ti.f64, dt: ti.f64, beta: ti.f64,
                   delta: ti.f64, eps: ti.f64, kappa: ti.f64, kamp: ti.f64, kph: ti.f64, pf0: ti.f64, pf1: ti.f64,
                   SF: ti.template(), SC: ti.template(), Kf: ti.template(), kt: ti.template()):
    """One path's step by the crossing solver (``kt_sub_events`` with k(t) sub-step tables, else
    ``flow.flow_events_k``): (Θ1, Φ1, entries into and exits from Θ > β, entries into and exits from Θ < −β); the
    exits from the region at the start (start-region rule of flow.py on Θ = ±β: where the path moves to), the
    entries and the region at the end."""
    c_start = 1 if ti.abs(xd) > beta else 0
    if ti.abs(xd) == beta:
        sg = 1.0 if xd > 0.0 else -1.0
        d = vd * sg
        a = (acc0 - delta * vd) * sg
        c_start = 1 if (d > 0.0 or (d == 0.0 and a > 0.0)) else 0
    c_up = c_start if xd > 0.0 else 0
    e = vec4f64([0.0, 0.0, 0.0, 0.0])
    if ti.static(kt == 1):
        e = kt_sub_events(xd, vd, k, dt, beta, delta, eps, kappa, kamp, kph, pf0, pf1, SF, SC)
    else:
        e = flow_events_k(xd, vd, t, dt, beta, delta, eps, kappa, kamp, kph, Kf)
    ent_up = ti.cast(e[2], ti.i32)
    ent_lo = ti.cast(e[3], ti.i32)
    e_up = 1 if e[0] > beta else 0
    e_lo = 1 if e[0] < -beta else 0
    return ti.Vector([e[0], e[1], ti.cast(ent_up, ti.f64), ti.cast(ent_up + c_up - e_up, ti.f64),
                      ti.cast(ent_lo, ti.f64), ti.cast(ent_lo + (c_start - c_up) - e_lo, ti.f64)], dt=ti.f64)


@ti.func
def _lane_noise(real: ti.template(), L: ti.template(), zig: ti.template(), key, s, sq: ti.f64, Z: ti.template()):
    """The L lanes' noise increments λ√Δt·Z of step s (one counter hash shared by the lanes; with ``zig`` the L
    ziggurat draws at once, the slow path out of line)."""
    ch = rng.counter_hash(s, rng.DRAW_NOISE)
    z = ti.Vector([0.0 for l in ti.static(range(L))], dt=real)
    if ti.static(zig):
        zl = rng.zig_lanes(L, ti.Vector([rng.mix64(key[l] ^ ch) for l in ti.static(range(L))], dt=ti.u64), Z)
        z = ti.Vector([ti.cast(sq * zl[l], real) for l in ti.static(range(L))], dt=real)
    else:
        z = ti.Vector([ti.cast(sq * rng.normal_hashed(zig, key[l], ch, Z), real) for l in ti.static(range(L))],
                      dt=real)
    return z


@ti.func
def _tab_ulp(real: ti.template()):
    """TAB_ULPS ulps of 1 in ``real``: the absolute margin of the certificate (``tab_step``) per unit of |Θ|."""
    ulp = ti.cast(TAB_ULPS * 2.220446049250313e-16, real)
    if ti.static(real == ti.f32):
        ulp = ti.cast(TAB_ULPS * 1.1920929e-07, real)
    return ulp


@ti.func
def _free_substep(dt: ti.f64, delta: ti.f64, ns: ti.i32) -> vec2f64:
    """(h φ1(−δh), e^{−δh}): the free-play matrix of the k(t) sub-step h = dt/ns (``kt_sub_events``)."""
    hs = dt / ti.cast(ns, ti.f64)
    pfs = phi12(-delta * hs)
    return vec2f64([hs * pfs[0], ti.exp(-delta * hs)])


@ti.func
def _first_hist_step(s0: ti.i64, hist_from: ti.i64, hist_stride: ti.i64) -> ti.i64:
    """The first step end k >= s0 + 1 that is histogrammed (k >= hist_from, (k − hist_from) % stride == 0);
    −1 where none is (stride 0)."""
    nxt = ti.i64(-1)
    if hist_stride > 0:
        nxt = hist_from
        if s0 + 1 > hist_from:
            nxt = hist_from + ((s0 + 1 - hist_from + hist_stride - 1) // hist_stride) * hist_stride
    return nxt


@ti.func
def _load_lanes(real: ti.template(), L: ti.template(), th: ti.template(), ph: ti.template(), seed: ti.u64,
                path0: ti.i64, n_total: ti.i64, n_lanes: ti.i32, i0: ti.i32, n: ti.i32):
    """The L lanes of the paths i0, i0 + 1, ...: (valid, RNG key, histogram lane, Θ, Φ) L-vectors; a lane past the
    last path n − 1 is not valid and carries that path's state (it is never stored)."""
    valid = ti.Vector([1 if i0 + l < n else 0 for l in ti.static(range(L))], dt=ti.i32)
    key = ti.Vector([rng.path_key(seed, path0 + i0 + l) for l in ti.static(range(L))], dt=ti.u64)
    lane = ti.Vector([ti.cast((path0 + i0 + l) * n_lanes // n_total, ti.i32) for l in ti.static(range(L))],
                     dt=ti.i32)
    x = ti.Vector([ti.cast(th[ti.min(i0 + l, n - 1)], real) for l in ti.static(range(L))], dt=real)
    v = ti.Vector([ti.cast(ph[ti.min(i0 + l, n - 1)], real) for l in ti.static(range(L))], dt=real)
    return valid, key, lane, x, v


@ti.func
def _bin_lanes(L: ti.template(), x, v, valid, lane, counts: ti.template(), outside: ti.template(), th_min: ti.f64,
               inv_hth: ti.f64, ph_min: ti.f64, inv_hph: ti.f64):
    """The valid lanes' states (x, v) into their histograms ``counts[lane]`` (``mc.bin_sample``)."""
    for l in ti.static(range(L)):
        if valid[l] == 1:
            bin_sample(ti.cast(x[l], ti.f64), ti.cast(v[l], ti.f64), lane[l], counts, outside, th_min, inv_hth,
                       counts.shape[1], ph_min, inv_hph, counts.shape[2])


@ti.func
def _store_lanes(L: ti.template(), th: ti.template(), ph: ti.template(), imp: ti.template(), sep: ti.template(),
                 i0: ti.i32, valid, x, v, n_imp, n_sep, n_imp_b, n_sep_b):
    """The valid lanes' states into th, ph and their impacts and separations (drive side n_imp, n_sep; back side
    n_imp_b, n_sep_b) added to imp, sep."""
    for l in ti.static(range(L)):
        if valid[l] == 1:
            th[i0 + l] = x[l]
            ph[i0 + l] = v[l]
            imp[i0 + l, 0] += n_imp[l]
            sep[i0 + l, 0] += n_sep[l]
            imp[i0 + l, 1] += n_imp_b[l]
            sep[i0 + l, 1] += n_sep_b[l]


@ti.kernel
def _advance_tab(th: ti.types.ndarray(ndim=1), ph: ti.types.ndarray(ndim=1), imp: i32_2d, sep: i32_2d,
                 seed: ti.u64, path0: ti.i64, n_total: ti.i64, s0: ti.i64, nsteps: ti.i32, dt: ti.f64,
                 P: f64_2d, D: f64_3d, U: f64_2d, Q: f64_1d, PK: f64_2d, W: f64_1d, SF: f64_3d, SC: f64_3d,
                 beta: ti.f64, delta: ti.f64, eps: ti.f64, kappa: ti.f64, kamp: ti.f64, kph: ti.f64, lam: ti.f64,
                 hist_from: ti.i64, hist_stride: ti.i64, counts: i64_3d, outside: i64_1d, fallback: i64_1d,
                 th_min: ti.f64, inv_hth: ti.f64, ph_min: ti.f64, inv_hph: ti.f64, Z: f64_2d, real: ti.template(),
                 L: ti.template(), zig: ti.template(), kt: ti.template()):
    """Advance every path by ``nsteps`` steps of eq. (16) from step index ``s0`` (tabulated exact flow).

    Same contract as ``kernels.mc.advance`` with ``SCHEME_EXACT`` (same noise draws, same histogram rule,
    same lanes), plus: imp, sep (N, 2) i32 accumulate the impacts (entries) and separations (exits) of each path
    into the drive-side (column 0, Θ > β) and the back-side contact (column 1, Θ < −β); ``fallback`` (1,)
    i64 accumulates the steps that needed the crossing solver. th, ph: (N,) arrays of dtype ``real``.
    The tables come from ``build_tables`` with the same dt and K = D.shape[1] = 1/dt (with a time-varying
    stiffness kamp != 0 their contact entries from ``linear.contact_tables``, and the crossing solver is
    ``rk4.flow_kt_events``: RK4 with switch location in substeps instead of the closed form; with ``kt`` = 1
    ``kt_sub_events`` on the sub-step tables SF, SC instead, unused otherwise). Each thread runs
    ``L`` paths side by side (independent dependency chains: instruction-level parallelism on CPUs;
    L = 1 on GPUs); the result does not depend on L.
    """
    nk = D.shape[1]
    n = th.shape[0]
    sq = lam * ti.sqrt(dt)
    ulp = _tab_ulp(real)
    rbeta = ti.cast(beta, real)
    Pf = ti.Vector([P[0, 0], P[0, 1], P[0, 2], P[0, 3]], dt=real)
    q = ti.Vector([Q[0], Q[1], Q[2], Q[3], Q[3] * Q[3]], dt=real)      # q[4] = q3²: the contact test without sqrt
    Kf = consts(beta, delta, eps, kappa)      # derived constants of the fallback solver, once per launch
    pf = _free_substep(dt, delta, SF.shape[1])
    nxt0 = _first_hist_step(s0, hist_from, hist_stride)      # the next step end that is histogrammed
    for grp in range(n // L + (1 if n % L != 0 else 0)):
        i0 = grp * L
        valid, key, lane, x, v = _load_lanes(real, L, th, ph, seed, path0, n_total, counts.shape[0], i0, n)
        k = ti.cast(s0 % nk, ti.i32)
        n_imp = ti.Vector([0 for l in ti.static(range(L))], dt=ti.i32)     # drive side
        n_sep = ti.Vector([0 for l in ti.static(range(L))], dt=ti.i32)
        n_imp_b = ti.Vector([0 for l in ti.static(range(L))], dt=ti.i32)   # back side
        n_sep_b = ti.Vector([0 for l in ti.static(range(L))], dt=ti.i32)
        n_fb = ti.i64(0)
        nxt = nxt0
        for j in range(nsteps):
            s = s0 + j
            x1, v1, ok = tab_step(real, L, x, v, k, rbeta, Pf, PK, D, U, W, q, ulp)
            if ok.min() == 0:
                t = ti.cast(s, ti.f64) * dt
                acc0 = FOUR_PI * delta + eps * ti.cos(TWO_PI * (t - ti.floor(t)))
                # inline, not a func returning the lane vectors: that one spills registers (docs/performance.md)
                for l in range(ti.min(L, n - i0)):      # runtime bound: one copy of the solver (no unrolling)
                    # lane l by static selects (no dynamic indexing: the lane vectors stay in registers)
                    xl = x[0]
                    vl = v[0]
                    okl = ok[0]
                    for m in ti.static(range(1, L)):
                        if l == m:
                            xl = x[m]
                            vl = v[m]
                            okl = ok[m]
                    if okl == 0:
                        r = _crossing_step(ti.cast(xl, ti.f64), ti.cast(vl, ti.f64), k, t, acc0, dt, beta, delta,
                                           eps, kappa, kamp, kph, pf[0], pf[1], SF, SC, Kf, kt)
                        n_fb += 1
                        for m in ti.static(range(L)):
                            if l == m:
                                n_imp[m] += ti.cast(r[2], ti.i32)
                                n_sep[m] += ti.cast(r[3], ti.i32)
                                n_imp_b[m] += ti.cast(r[4], ti.i32)
                                n_sep_b[m] += ti.cast(r[5], ti.i32)
                                x1[m] = ti.cast(r[0], real)
                                v1[m] = ti.cast(r[1], real)
            x = x1
            v = v1 + _lane_noise(real, L, zig, key, s, sq, Z)
            k += 1
            if k == nk:
                k = 0
            if s + 1 == nxt:
                nxt += hist_stride
                _bin_lanes(L, x, v, valid, lane, counts, outside, th_min, inv_hth, ph_min, inv_hph)
        _store_lanes(L, th, ph, imp, sep, i0, valid, x, v, n_imp, n_sep, n_imp_b, n_sep_b)
        ti.atomic_add(fallback[0], n_fb)


@ti.kernel
def init_paths_real(th: ti.types.ndarray(ndim=1), ph: ti.types.ndarray(ndim=1), seed: ti.u64, path0: ti.i64,
                    mt: ti.f64, mp: ti.f64, st: ti.f64, sp: ti.f64, Z: f64_2d, real: ti.template(),
                    zig: ti.template()):
    """``kernels.mc.init_paths`` for state arrays of dtype ``real`` (the draws in f64, then rounded)."""
    for i in range(th.shape[0]):
        key = rng.path_key(seed, path0 + i)
        th[i] = ti.cast(mt + st * rng.normal_of(zig, key, 0, rng.DRAW_INIT, Z), real)
        ph[i] = ti.cast(mp + sp * rng.normal_of(zig, key, 0, rng.DRAW_INIT + 1, Z), real)


@ti.kernel
def histogram_real(th: ti.types.ndarray(ndim=1), ph: ti.types.ndarray(ndim=1), path0: ti.i64, n_total: ti.i64,
                   lane0: ti.i32, n_lanes: ti.i32, counts: i64_3d, outside: i64_1d,
                   th_min: ti.f64, inv_hth: ti.f64, ph_min: ti.f64, inv_hph: ti.f64):
    """``kernels.mc.histogram`` for state arrays of any float dtype (binned in f64)."""
    n_th = counts.shape[1]
    n_ph = counts.shape[2]
    for i in range(th.shape[0]):
        lane = lane0 + ti.cast((path0 + i) * n_lanes // n_total, ti.i32)
        bin_sample(ti.cast(th[i], ti.f64), ti.cast(ph[i], ti.f64), lane, counts, outside, th_min, inv_hth, n_th,
                   ph_min, inv_hph, n_ph)
