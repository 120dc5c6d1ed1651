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
on k(t). The crossing solver is then ``flow.flow_kt_events`` (RK4 with switch location in substeps), so a path is
as accurate as the direct k(t) stepper or more (the tabulated steps are exact).

Both bounds carry a relative margin TAB_MARGIN plus an absolute TAB_ULPS ulps of the state (round-off of
the affine image). The test costs a few flops (the contact bound h > mc1 √E0 is tested as h > 0 and
h² > mc1² E0, no sqrt: 0.3-0.9 ns less of the ~9 ns CPU per path-step, the same fallbacks and states over
2e8 path-steps of Table 1); a step that fails it (near a boundary, or NaN) is done by
``flow.flow_exact_events`` (``flow.flow_kt_events`` with k(t)), so a path equals today's exact flow map to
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

import taichi as ti

from taichi_gear.kernels import rng
from taichi_gear.kernels.flow import (_AC, _AF, _AMPC, _AMPF, _BC, _BF, _DISC, _GAM, _OFF, _W2, _consts, _phi12, _sinh,
                                      flow_events_k)
from taichi_gear.kernels.mc import _bin

__all__ = ["build_tables", "advance_tab", "init_paths_real", "histogram_real", "TAB_MARGIN", "TAB_ULPS", "N_CONST",
           "LANES_CPU"]

from taichi_gear.numerics import N_CONST, TAB_MARGIN, TAB_ULPS  # noqa: E402,F401  (shared with the twin)
LANES_CPU = 4         # paths per thread on CPUs (independent dependency chains); 1 on GPUs

TWO_PI = 2.0 * math.pi
FOUR_PI = 4.0 * math.pi
PI = math.pi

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
        c = _consts(beta, delta, eps, kappa)      # the constants of the exact flow map (kernels.flow)
        w2, gam, disc, off = c[_W2], c[_GAM], c[_DISC], c[_OFF]
        ac, bc, af, bf, amp_c, amp_f = c[_AC], c[_BC], c[_AF], c[_BF], c[_AMPC], c[_AMPF]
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
            S = _sinh(mu * h) / mu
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
        pp = _phi12(z)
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


@ti.kernel
def advance_tab(th: ti.types.ndarray(ndim=1), ph: ti.types.ndarray(ndim=1), imp: i32_2d, sep: i32_2d,
                seed: ti.u64, path0: ti.i64, n_total: ti.i64, s0: ti.i64, nsteps: ti.i32, dt: ti.f64,
                P: f64_2d, D: f64_3d, U: f64_2d, Q: f64_1d, PK: f64_2d, W: f64_1d,
                beta: ti.f64, delta: ti.f64, eps: ti.f64, kappa: ti.f64, kamp: ti.f64, kph: ti.f64, lam: ti.f64,
                hist_from: ti.i64, hist_stride: ti.i64, counts: i64_3d, outside: i64_1d, fallback: i64_1d,
                th_min: ti.f64, inv_hth: ti.f64, ph_min: ti.f64, inv_hph: ti.f64, Z: f64_2d, real: ti.template(),
                L: ti.template(), zig: ti.template()):
    """Advance every path by ``nsteps`` steps of eq. (16) from step index ``s0`` (tabulated exact flow).

    Same contract as ``kernels.mc.advance`` with ``SCHEME_EXACT`` (same noise draws, same histogram rule,
    same lanes), plus: imp, sep (N, 2) i32 accumulate the impacts (entries) and separations (exits) of each path
    into the drive-side (column 0, Θ > β) and the back-side contact (column 1, Θ < −β); ``fallback`` (1,)
    i64 accumulates the steps that needed the crossing solver. th, ph: (N,) arrays of dtype ``real``.
    The tables come from ``build_tables`` with the same dt and K = D.shape[1] = 1/dt (with a time-varying
    stiffness kamp != 0 their contact entries from ``stiffness.contact_tables``, and the crossing solver is
    ``flow.flow_kt_events``: RK4 with switch location in substeps instead of the closed form). Each thread runs
    ``L`` paths side by side (independent dependency chains: instruction-level parallelism on CPUs;
    L = 1 on GPUs); the result does not depend on L.
    """
    n_lanes = counts.shape[0]
    n_th = counts.shape[1]
    n_ph = counts.shape[2]
    nk = D.shape[1]
    n = th.shape[0]
    sq = lam * ti.sqrt(dt)
    ulp = ti.cast(TAB_ULPS * 2.220446049250313e-16, real)
    if ti.static(real == ti.f32):
        ulp = ti.cast(TAB_ULPS * 1.1920929e-07, real)
    rbeta = ti.cast(beta, real)
    Pf = ti.Vector([P[0, 0], P[0, 1], P[0, 2], P[0, 3]], dt=real)
    q = ti.Vector([Q[0], Q[1], Q[2], Q[3], Q[3] * Q[3]], dt=real)      # q[4] = q3²: the contact test without sqrt
    Kf = _consts(beta, delta, eps, kappa)      # derived constants of the fallback solver, once per launch
    # next step end k = s + 1 that is histogrammed (k >= hist_from, (k − hist_from) % stride == 0)
    nxt0 = ti.i64(-1)
    if hist_stride > 0:
        nxt0 = hist_from
        if s0 + 1 > hist_from:
            nxt0 = hist_from + ((s0 + 1 - hist_from + hist_stride - 1) // hist_stride) * hist_stride
    for grp in range(n // L + (1 if n % L != 0 else 0)):
        i0 = grp * L
        valid = ti.Vector([1 if i0 + l < n else 0 for l in ti.static(range(L))], dt=ti.i32)
        key = ti.Vector([rng.path_key(seed, path0 + i0 + l) for l in ti.static(range(L))], dt=ti.u64)
        lane = ti.Vector([ti.cast((path0 + i0 + l) * n_lanes // n_total, ti.i32) for l in ti.static(range(L))],
                         dt=ti.i32)
        x = ti.Vector([ti.cast(th[ti.min(i0 + l, n - 1)], real) for l in ti.static(range(L))], dt=real)
        v = ti.Vector([ti.cast(ph[ti.min(i0 + l, n - 1)], real) for l in ti.static(range(L))], dt=real)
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
                        xd = ti.cast(xl, ti.f64)
                        vd = ti.cast(vl, ti.f64)
                        # in contact at the start (start-region rule of flow.py on Θ = ±β: where it moves to)
                        c_start = 1 if ti.abs(xd) > beta else 0
                        if ti.abs(xd) == beta:
                            sg = 1.0 if xd > 0.0 else -1.0
                            d = vd * sg
                            a = (acc0 - delta * vd) * sg
                            c_start = 1 if (d > 0.0 or (d == 0.0 and a > 0.0)) else 0
                        c_up = c_start if xd > 0.0 else 0
                        e = flow_events_k(xd, vd, t, dt, beta, delta, eps, kappa, kamp, kph, Kf)
                        ent_up = ti.cast(e[2], ti.i32)
                        ent_lo = ti.cast(e[3], ti.i32)
                        e_up = 1 if e[0] > beta else 0
                        e_lo = 1 if e[0] < -beta else 0
                        n_fb += 1
                        for m in ti.static(range(L)):
                            if l == m:
                                n_imp[m] += ent_up
                                n_sep[m] += ent_up + c_up - e_up
                                n_imp_b[m] += ent_lo
                                n_sep_b[m] += ent_lo + (c_start - c_up) - e_lo
                                x1[m] = ti.cast(e[0], real)
                                v1[m] = ti.cast(e[1], real)
            ch = rng.counter_hash(s, rng.DRAW_NOISE)       # shared by the L lanes
            z = ti.Vector([0.0 for l in ti.static(range(L))], dt=real)
            if ti.static(zig):                              # the L draws at once, the slow path out of line
                zl = rng.zig_lanes(L, ti.Vector([rng.mix64(key[l] ^ ch) for l in ti.static(range(L))], dt=ti.u64), Z)
                z = ti.Vector([ti.cast(sq * zl[l], real) for l in ti.static(range(L))], dt=real)
            else:
                z = ti.Vector([ti.cast(sq * rng.normal_hashed(zig, key[l], ch, Z), real) for l in ti.static(range(L))],
                              dt=real)
            x = x1
            v = v1 + z
            k += 1
            if k == nk:
                k = 0
            if s + 1 == nxt:
                nxt += hist_stride
                for l in ti.static(range(L)):
                    if valid[l] == 1:
                        _bin(ti.cast(x[l], ti.f64), ti.cast(v[l], ti.f64), lane[l], counts, outside, th_min, inv_hth,
                             n_th, ph_min, inv_hph, n_ph)
        for l in ti.static(range(L)):
            if valid[l] == 1:
                th[i0 + l] = x[l]
                ph[i0 + l] = v[l]
                imp[i0 + l, 0] += n_imp[l]
                sep[i0 + l, 0] += n_sep[l]
                imp[i0 + l, 1] += n_imp_b[l]
                sep[i0 + l, 1] += n_sep_b[l]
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
        _bin(ti.cast(th[i], ti.f64), ti.cast(ph[i], ti.f64), lane, counts, outside, th_min, inv_hth, n_th,
             ph_min, inv_hph, n_ph)
