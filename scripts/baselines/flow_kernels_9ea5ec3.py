# FROZEN COPY of taichi_gear/kernels/flow.py at commit 9ea5ec3 (before the fast crossing search, issue 12):
# the 'old' solver: scripts/bench_crossing.py times it as its baseline, scripts/write_golden.py computes the
# golden arrays of tests/golden/ from it. No test module imports it (the bench's smoke test runs it via the bench).
# Not part of the package; do not edit.
"""Taichi flow maps of the deterministic gear equation: ``@ti.func`` twins of ``reference.flow``.

Same algorithms, same tuning constants (both import ``taichi_gear.numerics``), same
conventions; see that module's docstring for the closed forms of eq. (11) in the three regions of
eq. (3), the crossing search, the start-on-boundary rule and the forward-time counting of entries.
All arguments are plain f64 scalars, so the funcs can be called from any ``@ti.kernel``:

    flow_exact(th, ph, t0, dt, beta, delta, eps, kappa)         -> vec2f64 (Θ, Φ) at t0 + dt
    flow_exact_events(th, ph, t0, dt, beta, delta, eps, kappa)  -> vec4f64 (Θ, Φ, n_plus, n_minus)
    flow_rk4(th, ph, t0, dt, beta, delta, eps, kappa)           -> vec2f64 (Sect. 5.2 RK4 + Newton switch)
    flow_kt_events(th, ph, t0, dt, beta, delta, eps, kappa, a, ψ) -> vec4f64, stiffness κ(1 + a cos(2πt + ψ)):
                                                                   RK4 + switch in substeps (``kt_substeps``)
    flow_events(..., kappa, a, ψ)                               -> vec4f64: exact for a = 0, else flow_kt_events
    flow_step(scheme, th, ph, t0, dt, beta, delta, eps, kappa, a, ψ) -> vec2f64, scheme SCHEME_EXACT / SCHEME_RK4
                                                                   (a != 0: flow_kt_events whatever the scheme)

Differences from the numpy twin: no exceptions inside a kernel. A step needing more than
``MAX_SEGMENTS`` segments returns NaN; a resonant forcing (2κ = 4π², δ = 0, ε > 0) gives inf/NaN:
``taichi_gear.dynamics.flowmap.flow`` checks the parameters (ParamError) before launching the kernel.
The vector types are f64 whatever ``default_fp`` is (``ti.math.vec2`` is fixed at import to f32).

References
----------
Naess, A., Kolnes, F. E., Mo, E. (2007). Stochastic spur gear dynamics by numerical path integration.
Journal of Sound and Vibration 302(4-5), 936-950. Equation, section and figure numbers are the paper's.
"""

import math

import taichi as ti

from taichi_gear.numerics import (CERT_MARGIN, FREE, H_CONTACT, H_FREE, KT_OMEGA_H, LOWER, MAX_SEGMENTS, PHI_SERIES,
                                  PHI_TERMS, RK4_MAXITER, RK4_XTOL, ROOT_MAXITER, ROOT_XTOL, SINH_SERIES, UPPER)

__all__ = ["flow_exact", "flow_exact_events", "flow_rk4", "flow_kt_events", "flow_events", "kt_substeps", "flow_step",
           "flow_kernel", "flow_events_kernel",
           "SCHEME_EXACT", "SCHEME_RK4", "vec2f64", "vec3f64", "vec4f64"]

SCHEME_EXACT = 0
SCHEME_RK4 = 1

TWO_PI = 2.0 * math.pi
FOUR_PI = 4.0 * math.pi
PI = math.pi
# root-finding modes of _fdf
_MODE_GAP, _MODE_PHI, _MODE_RK4 = 0, 1, 2
# coefficients 1/k! of the phi2 series, k = 2 .. PHI_TERMS + 1
_INV_FACT = [1.0 / math.factorial(k) for k in range(PHI_TERMS + 2)]

vec2f64 = ti.types.vector(2, ti.f64)
vec3f64 = ti.types.vector(3, ti.f64)
vec4f64 = ti.types.vector(4, ti.f64)
# derived constants (reference.flow._Consts), one vector
_NK = 15
_K = ti.types.vector(_NK, ti.f64)
_W2, _GAM, _DISC, _OFF, _AC, _BC, _AF, _BF, _AMPC, _AMPF, _HC, _HF, _WD, _KA, _KP = range(_NK)


@ti.func
def _consts(beta: ti.f64, delta: ti.f64, eps: ti.f64, kappa: ti.f64) -> _K:
    om = TWO_PI
    w2 = 2.0 * kappa
    gam = 0.5 * delta
    disc = gam * gam - w2
    off = FOUR_PI * delta / w2
    dw = w2 - om * om
    dres = dw * dw + (delta * om) ** 2
    if dres <= 0.0:
        dres = 1.0
    ac = eps * dw / dres
    bc = eps * delta * om / dres
    df = om * om + delta * delta
    af = eps * delta / df
    bf = eps * om / df
    hf = H_FREE / ti.max(1.0, delta)
    wd = ti.sqrt(ti.abs(disc))
    return _K([w2, gam, disc, off, ac, bc, af, bf, ti.sqrt(ac * ac + bc * bc), ti.sqrt(af * af + bf * bf),
               H_CONTACT / ti.sqrt(w2), hf, wd, 0.0, 0.0])


@ti.func
def _phi12(z: ti.f64) -> vec2f64:
    """(phi1, phi2) = ((e^z − 1)/z, (e^z − 1 − z)/z²), as reference.flow._phi12."""
    p1 = 0.0
    p2 = 0.0
    if ti.abs(z) < PHI_SERIES:
        s2 = _INV_FACT[PHI_TERMS + 1]
        for k in ti.static(range(PHI_TERMS, 1, -1)):
            s2 = s2 * z + _INV_FACT[k]
        p1 = 1.0 + z * s2
        p2 = s2
    else:
        p1 = (ti.exp(z) - 1.0) / z
        p2 = (p1 - 1.0) / z
    return vec2f64([p1, p2])


@ti.func
def _sinh(y: ti.f64) -> ti.f64:
    r = 0.0
    if ti.abs(y) < SINH_SERIES:
        y2 = y * y
        r = y * (1.0 + y2 / 6.0 * (1.0 + y2 / 20.0 * (1.0 + y2 / 42.0)))
    else:
        e = ti.exp(y)
        r = 0.5 * (e - 1.0 / e)
    return r


@ti.func
def _cs(K: _K, s: ti.f64) -> vec2f64:
    C = 1.0
    S = s
    if K[_DISC] < 0.0:
        C = ti.cos(K[_WD] * s)
        S = ti.sin(K[_WD] * s) / K[_WD]
    elif K[_DISC] > 0.0:
        e = ti.exp(K[_WD] * s)
        C = 0.5 * (e + 1.0 / e)
        S = _sinh(K[_WD] * s) / K[_WD]
    return vec2f64([C, S])


@ti.func
def _closed_form(reg: ti.i32, tau: ti.f64, th0: ti.f64, ph0: ti.f64, beta: ti.f64, K: _K) -> vec2f64:
    """(c1, c2) of a segment, as reference.flow.closed_form."""
    cf = ti.cos(TWO_PI * tau)
    sf = ti.sin(TWO_PI * tau)
    c1 = 0.0
    c2 = 0.0
    if reg != FREE:
        thstar = (beta if reg > 0 else -beta) + K[_OFF]
        up = K[_AC] * cf + K[_BC] * sf
        upd = TWO_PI * (K[_BC] * cf - K[_AC] * sf)
        c1 = (th0 - thstar) - up
        c2 = ph0 - upd
    else:
        c1 = ph0 - (K[_AF] * cf + K[_BF] * sf)
    return vec2f64([c1, c2])


@ti.func
def _seg_eval(reg: ti.i32, tau: ti.f64, c1: ti.f64, c2: ti.f64, s: ti.f64,
              delta: ti.f64, eps: ti.f64, K: _K) -> vec3f64:
    """(q, Φ, dΦ/dt) at signed elapsed time s, as reference.flow.segment_eval."""
    t = tau + s
    cf = ti.cos(TWO_PI * t)
    sf = ti.sin(TWO_PI * t)
    q = 0.0
    ph = 0.0
    acc = 0.0
    if reg != FREE:
        cs = _cs(K, s)
        E = ti.exp(-K[_GAM] * s)
        w = E * (c1 * cs[0] + (c2 + K[_GAM] * c1) * cs[1])
        wv = E * (c2 * cs[0] - (K[_W2] * c1 + K[_GAM] * c2) * cs[1])
        up = K[_AC] * cf + K[_BC] * sf
        upd = TWO_PI * (K[_BC] * cf - K[_AC] * sf)
        q = up + w
        ph = upd + wv
        acc = -delta * ph - K[_W2] * q + eps * cf
    else:
        vp = K[_AF] * cf + K[_BF] * sf
        z = -delta * s
        pp = _phi12(z)
        e = ti.exp(z)
        ph = vp + e * c1 + FOUR_PI * delta * s * pp[0]
        half = PI * s
        m = TWO_PI * (tau + 0.5 * s)
        ip = (ti.sin(half) / PI) * (K[_AF] * ti.cos(m) + K[_BF] * ti.sin(m))
        q = ip + c1 * s * pp[0] + FOUR_PI * delta * s * s * pp[1]
        acc = FOUR_PI * delta - delta * ph + eps * cf
    return vec3f64([q, ph, acc])


@ti.func
def _start_region(th: ti.f64, ph: ti.f64, tau: ti.f64, sgn: ti.f64,
                  beta: ti.f64, delta: ti.f64, eps: ti.f64) -> ti.i32:
    acc = FOUR_PI * delta - delta * ph + eps * ti.cos(TWO_PI * tau)
    d = ph * sgn
    reg = FREE
    if th > beta:
        reg = UPPER
    elif th < -beta:
        reg = LOWER
    if th == beta:
        up_on = (d > 0.0) if d != 0.0 else (acc > 0.0)
        if up_on:
            reg = UPPER
    if th == -beta:
        lo_on = (d < 0.0) if d != 0.0 else (acc < 0.0)
        if lo_on:
            reg = LOWER
    return reg


@ti.func
def _outside(reg: ti.i32, q: ti.f64, th0: ti.f64, beta: ti.f64, K: _K) -> ti.i32:
    """0: still inside; +1: out through Θ = β; −1: out through Θ = −β (reference.flow._outside)."""
    res = 0
    g_c = K[_OFF] + q
    if reg == UPPER:
        if g_c <= 0.0:
            res = 1
    elif reg == LOWER:
        if g_c >= 0.0:
            res = -1
    else:
        if (th0 - beta) + q >= 0.0:
            res = 1
        elif (th0 + beta) + q <= 0.0:
            res = -1
    return res


@ti.func
def _gap(reg: ti.i32, q: ti.f64, th0: ti.f64, bsign: ti.i32, beta: ti.f64, K: _K) -> ti.f64:
    g = K[_OFF] + q
    if reg == FREE:
        g = ((th0 - beta) + q) if bsign > 0 else ((th0 + beta) + q)
    return g


@ti.func
def _rhs(reg: ti.i32, t: ti.f64, th: ti.f64, ph: ti.f64, beta: ti.f64, delta: ti.f64, eps: ti.f64,
         K: _K) -> ti.f64:
    """dΦ/dt of region reg's linear right-hand side (reference.flow._rhs); in contact the stiffness is
    2κ(1 + a cos(2πt + ψ)) with a = K[_KA], ψ = K[_KP] (a = 0: exactly 2κ)."""
    k = 0.0
    f = FOUR_PI * delta
    if reg == UPPER:
        k = K[_W2] * (1.0 + K[_KA] * ti.cos(TWO_PI * t + K[_KP]))
        f += k * beta
    elif reg == LOWER:
        k = K[_W2] * (1.0 + K[_KA] * ti.cos(TWO_PI * t + K[_KP]))
        f += -k * beta
    return f - delta * ph - k * th + eps * ti.cos(TWO_PI * t)


@ti.func
def _rk4(reg: ti.i32, t: ti.f64, th: ti.f64, ph: ti.f64, h: ti.f64, beta: ti.f64, delta: ti.f64,
         eps: ti.f64, K: _K) -> vec3f64:
    """(θ1, φ1, mθ) of one classical RK4 step (reference.flow._rk4)."""
    a1 = ph
    b1 = _rhs(reg, t, th, ph, beta, delta, eps, K)
    a2 = ph + 0.5 * h * b1
    b2 = _rhs(reg, t + 0.5 * h, th + 0.5 * h * a1, ph + 0.5 * h * b1, beta, delta, eps, K)
    a3 = ph + 0.5 * h * b2
    b3 = _rhs(reg, t + 0.5 * h, th + 0.5 * h * a2, ph + 0.5 * h * b2, beta, delta, eps, K)
    a4 = ph + h * b3
    b4 = _rhs(reg, t + h, th + h * a3, ph + h * b3, beta, delta, eps, K)
    mth = (a1 + 2.0 * a2 + 2.0 * a3 + a4) / 6.0
    mph = (b1 + 2.0 * b2 + 2.0 * b3 + b4) / 6.0
    return vec3f64([th + h * mth, ph + h * mph, mth])


@ti.func
def _fdf(mode: ti.template(), reg: ti.i32, tau: ti.f64, a: ti.f64, b: ti.f64, th0: ti.f64, bnd: ti.f64,
         sgn: ti.f64, x: ti.f64, beta: ti.f64, delta: ti.f64, eps: ti.f64, K: _K) -> vec2f64:
    """(f, df/dx) of the three root problems (mode is compile-time); x = |elapsed time| in the segment.

    _MODE_GAP: Θ − bnd (closed form, a, b = c1, c2), derivative sgn·Φ;
    _MODE_PHI: Φ (turning point), derivative sgn·dΦ/dt;
    _MODE_RK4: Θ_RK4(x) − bnd (a = Φ0), derivative ≈ sgn·Φ_RK4(x); on the boundary (th0 == bnd)
               the mean slope sgn·mθ(x) instead, derivative ≈ sgn·(Φ_RK4 − mθ)/x.
    """
    f = 0.0
    df = 0.0
    if ti.static(mode == _MODE_RK4):
        r = _rk4(reg, tau, th0, a, sgn * x, beta, delta, eps, K)
        if th0 == bnd:
            xs = x if x > 0.0 else 1.0
            f = sgn * r[2]
            df = (sgn * r[1] - sgn * r[2]) / xs
        else:
            f = r[0] - bnd
            df = sgn * r[1]
    else:
        e = _seg_eval(reg, tau, a, b, sgn * x, delta, eps, K)
        if ti.static(mode == _MODE_GAP):
            f = _gap(reg, e[0], th0, 1 if bnd > 0.0 else -1, beta, K)
            df = sgn * e[1]
        else:
            f = e[1]
            df = sgn * e[2]
    return vec2f64([f, df])


@ti.func
def _rtsafe(mode: ti.template(), reg: ti.i32, tau: ti.f64, a: ti.f64, b: ti.f64, th0: ti.f64, bnd: ti.f64,
            sgn: ti.f64, lo: ti.f64, hi: ti.f64, flo: ti.f64, fhi: ti.f64, xtol: ti.f64, maxiter: ti.template(),
            beta: ti.f64, delta: ti.f64, eps: ti.f64, K: _K) -> ti.f64:
    """Safeguarded Newton (rtsafe) on [lo, hi], f(lo)·f(hi) <= 0; control flow of reference.flow._rtsafe.

    One evaluation site (the funcs are inlined: code size matters for compile time).
    """
    out = hi
    if flo == 0.0:
        out = lo
    elif fhi != 0.0:
        xl = lo
        xh = hi
        if flo > 0.0:
            xl = hi
            xh = lo
        rts = 0.5 * (lo + hi)
        dxold = ti.abs(hi - lo)
        dx = dxold
        for it in range(maxiter + 1):
            fd = _fdf(mode, reg, tau, a, b, th0, bnd, sgn, rts, beta, delta, eps, K)
            f = fd[0]
            df = fd[1]
            if f == 0.0:
                break
            if f < 0.0:
                xl = rts
            else:
                xh = rts
            if it == maxiter:
                break
            bis = (((rts - xh) * df - f) * ((rts - xl) * df - f) > 0.0) or (ti.abs(2.0 * f) > ti.abs(dxold * df))
            dx_new = 0.0
            if bis:
                dx_new = 0.5 * (xh - xl)
                rts = xl + dx_new
            else:
                dx_new = f / df
                rts = rts - dx_new
            dxold = dx
            dx = dx_new
            if ti.abs(dx) <= xtol:
                break
        out = rts
    return out


@ti.func
def _certified(reg: ti.i32, th0: ti.f64, ph0: ti.f64, c1: ti.f64, c2: ti.f64, S: ti.f64, sgn: ti.f64,
               beta: ti.f64, delta: ti.f64, K: _K) -> ti.i32:
    """1 where the segment provably stays in its region over [0, S] (reference.flow._certified)."""
    ok = 0
    if reg != FREE:
        if K[_DISC] < 0.0:
            grow = ti.exp(K[_GAM] * S) if sgn < 0.0 else 1.0
            bw = (c2 + K[_GAM] * c1) / K[_WD]
            aw = ti.sqrt(c1 * c1 + bw * bw) * grow
            reach = (K[_AMPC] + aw) * (1.0 + CERT_MARGIN)
            bv = (K[_W2] * c1 + K[_GAM] * c2) / K[_WD]
            vw = ti.sqrt(c2 * c2 + bv * bv) * grow
            travel = (TWO_PI * K[_AMPC] + vw) * S * (1.0 + CERT_MARGIN)
            if reg == UPPER:
                ok = 1 if (K[_OFF] - reach > 0.0) or ((th0 - beta) - travel > 0.0) else 0
            else:
                ok = 1 if (K[_OFF] + reach < 0.0) or ((th0 + beta) + travel < 0.0) else 0
    else:
        fgrow = ti.exp(delta * S) if sgn < 0.0 else 1.0
        phib = (ti.abs(ph0) + 2.0 * K[_AMPF] + delta * S * fgrow * ti.abs(c1 - FOUR_PI)) * (1.0 + CERT_MARGIN)
        ok = 1 if (th0 + phib * S < beta) and (th0 - phib * S > -beta) else 0
    return ok


@ti.func
def _entries(sgn: ti.f64, r_from: ti.i32, r_to: ti.i32) -> vec2f64:
    """(entries into Θ > β, entries into Θ < −β) of a crossing r_from -> r_to in the integration direction sgn,
    counted in forward time (reference.flow._entries): free -> contact forward, contact -> free backward."""
    npl = 0.0
    nmi = 0.0
    if sgn > 0.0:
        if r_from == FREE:
            npl = 1.0 if r_to == UPPER else 0.0
            nmi = 1.0 if r_to == LOWER else 0.0
    else:
        if r_to == FREE:
            npl = 1.0 if r_from == UPPER else 0.0
            nmi = 1.0 if r_from == LOWER else 0.0
    return vec2f64([npl, nmi])


@ti.func
def flow_exact_events(th_in: ti.f64, ph_in: ti.f64, t0: ti.f64, dt: ti.f64, beta: ti.f64, delta: ti.f64,
                      eps: ti.f64, kappa: ti.f64) -> vec4f64:
    """Exact flow map with crossing counts; returns (Θ, Φ, n_plus, n_minus) at t0 + dt.

    Closed form of eq. (11) in each region of eq. (3); crossings of Θ = ±β by sampling and
    safeguarded Newton; counts of entries into Θ > β / Θ < −β in forward time (reference.flow).
    The values sampled in the search are reused (the numpy twin re-evaluates them: same numbers).
    """
    K = _consts(beta, delta, eps, kappa)
    th = th_in
    ph = ph_in
    npl = 0.0
    nmi = 0.0
    finite = (th == th) and (ph == ph) and ti.abs(th) < 1e308 and ti.abs(ph) < 1e308
    if not finite:
        th = ti.math.nan
        ph = ti.math.nan
    elif dt != 0.0:
        sgn = 1.0 if dt > 0.0 else -1.0
        tau = t0 - ti.floor(t0)
        rem = ti.abs(dt)
        reg = _start_region(th, ph, tau, sgn, beta, delta, eps)
        active = 1
        for _seg in range(MAX_SEGMENTS):
            c = _closed_form(reg, tau, th, ph, beta, K)
            c1 = c[0]
            c2 = c[1]
            cert = _certified(reg, th, ph, c1, c2, rem, sgn, beta, delta, K)
            crossed = 0
            lo = 0.0
            hi = 0.0
            glo = 0.0
            ghi = 0.0
            bs = 0
            hmax = K[_HC] if reg != FREE else K[_HF]
            ns = ti.max(ti.ceil(rem / hmax), 1.0)
            if cert == 1:
                ns = 1.0          # provably no crossing: only the end point
            hsamp = rem / ns
            nsi = ti.cast(ns, ti.i32)
            sp = 0.0
            dp = ph * sgn
            qp = 0.0              # q at σ = 0 (contact: Θ0 − Θ*, free: 0)
            if reg != FREE:
                qp = th - ((beta if reg > 0 else -beta) + K[_OFF])
            q_end = 0.0
            ph_end = 0.0
            for k in range(1, nsi + 1):
                sk = rem if k == nsi else k * hsamp
                e = _seg_eval(reg, tau, c1, c2, sgn * sk, delta, eps, K)
                q_end = e[0]
                ph_end = e[1]
                if cert == 0:
                    dk = e[1] * sgn
                    bs_k = _outside(reg, e[0], th, beta, K)
                    if dk * dp < 0.0:
                        se = _rtsafe(_MODE_PHI, reg, tau, c1, c2, th, 0.0, sgn, sp, sk, dp * sgn, e[1],
                                     ROOT_XTOL * hsamp, ROOT_MAXITER, beta, delta, eps, K)
                        ee = _seg_eval(reg, tau, c1, c2, sgn * se, delta, eps, K)
                        bs_e = _outside(reg, ee[0], th, beta, K)
                        if bs_e != 0:
                            crossed = 1
                            lo = sp
                            hi = se
                            bs = bs_e
                            glo = _gap(reg, qp, th, bs, beta, K)
                            ghi = _gap(reg, ee[0], th, bs, beta, K)
                        elif bs_k != 0:
                            crossed = 1
                            lo = se
                            hi = sk
                            bs = bs_k
                            glo = _gap(reg, ee[0], th, bs, beta, K)
                            ghi = _gap(reg, e[0], th, bs, beta, K)
                    elif bs_k != 0:
                        crossed = 1
                        lo = sp
                        hi = sk
                        bs = bs_k
                        glo = _gap(reg, qp, th, bs, beta, K)
                        ghi = _gap(reg, e[0], th, bs, beta, K)
                    if crossed == 1:
                        break
                    sp = sk
                    dp = dk
                    qp = e[0]
            if crossed == 1:
                bnd = beta if bs > 0 else -beta
                interior = 1.0
                if reg == LOWER:
                    interior = -1.0
                elif reg == FREE:
                    interior = -1.0 if bs > 0 else 1.0
                if glo * interior < 0.0:
                    glo = 0.0
                if ghi * interior > 0.0:
                    ghi = 0.0
                sx = _rtsafe(_MODE_GAP, reg, tau, c1, c2, th, bnd, sgn, lo, hi, glo, ghi,
                             ROOT_XTOL * hsamp, ROOT_MAXITER, beta, delta, eps, K)
                ex = _seg_eval(reg, tau, c1, c2, sgn * sx, delta, eps, K)
                th = bnd
                ph = ex[1]
                tau += sgn * sx
                rem = rem - sx
                r_new = FREE
                if reg == FREE:
                    r_new = UPPER if bs > 0 else LOWER
                e = _entries(sgn, reg, r_new)
                npl += e[0]
                nmi += e[1]
                reg = r_new
                if not rem > 0.0:
                    active = 0
                    break
            else:
                if reg != FREE:
                    th = (beta if reg > 0 else -beta) + K[_OFF] + q_end
                else:
                    th = th + q_end
                ph = ph_end
                active = 0
                break
        if active == 1:
            th = ti.math.nan
            ph = ti.math.nan
    return vec4f64([th, ph, npl, nmi])


@ti.func
def flow_exact(th: ti.f64, ph: ti.f64, t0: ti.f64, dt: ti.f64, beta: ti.f64, delta: ti.f64,
               eps: ti.f64, kappa: ti.f64) -> vec2f64:
    """Exact flow map (Θ, Φ)(t0) -> (Θ, Φ)(t0 + dt) of eq. (11) without noise (reference.flow.flow_exact)."""
    r = flow_exact_events(th, ph, t0, dt, beta, delta, eps, kappa)
    return vec2f64([r[0], r[1]])


@ti.func
def _rk4_switching(th_in: ti.f64, ph_in: ti.f64, t0: ti.f64, dt: ti.f64, beta: ti.f64, delta: ti.f64,
                   eps: ti.f64, K: _K) -> vec4f64:
    """One RK4 step with Newton switch-time location, Sect. 5.2 / Fig. 5 (reference.flow._rk4_switching);
    returns (Θ, Φ, n_plus, n_minus) with the entries counted in forward time as ``flow_exact_events``."""
    th = th_in
    ph = ph_in
    npl = 0.0
    nmi = 0.0
    finite = (th == th) and (ph == ph) and ti.abs(th) < 1e308 and ti.abs(ph) < 1e308
    if not finite:
        th = ti.math.nan
        ph = ti.math.nan
    elif dt != 0.0:
        sgn = 1.0 if dt > 0.0 else -1.0
        t = t0 - ti.floor(t0)
        rem = ti.abs(dt)
        reg = _start_region(th, ph, t, sgn, beta, delta, eps)
        active = 1
        for _seg in range(MAX_SEGMENTS):
            r = _rk4(reg, t, th, ph, sgn * rem, beta, delta, eps, K)
            r1 = FREE
            if r[0] > beta:
                r1 = UPPER
            elif r[0] < -beta:
                r1 = LOWER
            if r1 == reg:
                th = r[0]
                ph = r[1]
                active = 0
                break
            bnd = 0.0
            if reg == FREE:
                bnd = beta if r1 == UPPER else -beta
            else:
                bnd = beta if reg == UPPER else -beta
            glo = (sgn * ph) if th == bnd else (th - bnd)
            ghi = (sgn * r[2]) if th == bnd else (r[0] - bnd)     # = _fdf(_MODE_RK4, ..., rem)[0]
            tau = _rtsafe(_MODE_RK4, reg, t, ph, 0.0, th, bnd, sgn, 0.0, rem, glo, ghi, RK4_XTOL * rem,
                          RK4_MAXITER, beta, delta, eps, K)
            rs = _rk4(reg, t, th, ph, sgn * tau, beta, delta, eps, K)
            th = bnd
            ph = rs[1]
            t = t + sgn * tau
            rem = rem - tau
            r_new = FREE
            if reg == FREE:
                r_new = UPPER if bnd > 0.0 else LOWER
            e = _entries(sgn, reg, r_new)
            npl += e[0]
            nmi += e[1]
            reg = r_new
            if not rem > 0.0:
                active = 0
                break
        if active == 1:
            th = ti.math.nan
            ph = ti.math.nan
    return vec4f64([th, ph, npl, nmi])


@ti.func
def flow_rk4(th: ti.f64, ph: ti.f64, t0: ti.f64, dt: ti.f64, beta: ti.f64, delta: ti.f64,
             eps: ti.f64, kappa: ti.f64) -> vec2f64:
    """The paper's RK4 step with Newton switch-time location, Sect. 5.2 / Fig. 5 (reference.flow.flow_rk4):
    one RK4 step per segment, constant stiffness."""
    r = _rk4_switching(th, ph, t0, dt, beta, delta, eps, _consts(beta, delta, eps, kappa))
    return vec2f64([r[0], r[1]])


@ti.func
def kt_substeps(dt: ti.f64, kappa: ti.f64, kamp: ti.f64) -> ti.i32:
    """Substeps of a step dt with time-varying stiffness: ω_max·h <= KT_OMEGA_H, ω_max = sqrt(2κ(1 + |a|))."""
    return ti.max(1, ti.cast(ti.ceil(ti.abs(dt) * ti.sqrt(2.0 * kappa * (1.0 + ti.abs(kamp))) / KT_OMEGA_H), ti.i32))


@ti.func
def flow_kt_events(th_in: ti.f64, ph_in: ti.f64, t0: ti.f64, dt: ti.f64, beta: ti.f64, delta: ti.f64,
                   eps: ti.f64, kappa: ti.f64, kamp: ti.f64, kph: ti.f64) -> vec4f64:
    """Flow with time-varying mesh stiffness k(t) = κ(1 + a cos(2πt + ψ)) (reference.flow.flow_kt_events):
    ``kt_substeps`` RK4 steps with switch location; returns (Θ, Φ, n_plus, n_minus) at t0 + dt."""
    K = _consts(beta, delta, eps, kappa)
    K[_KA] = kamp
    K[_KP] = kph
    n = kt_substeps(dt, kappa, kamp)
    h = dt / ti.cast(n, ti.f64)
    th = th_in
    ph = ph_in
    npl = 0.0
    nmi = 0.0
    for j in range(n):
        r = _rk4_switching(th, ph, t0 + ti.cast(j, ti.f64) * h, h, beta, delta, eps, K)
        th = r[0]
        ph = r[1]
        npl += r[2]
        nmi += r[3]
    return vec4f64([th, ph, npl, nmi])


@ti.func
def flow_events(th: ti.f64, ph: ti.f64, t0: ti.f64, dt: ti.f64, beta: ti.f64, delta: ti.f64, eps: ti.f64,
                kappa: ti.f64, kamp: ti.f64, kph: ti.f64) -> vec4f64:
    """The deterministic map with entry counts: exact (a = 0) or ``flow_kt_events`` (a != 0)."""
    r = vec4f64([0.0, 0.0, 0.0, 0.0])
    if kamp == 0.0:
        r = flow_exact_events(th, ph, t0, dt, beta, delta, eps, kappa)
    else:
        r = flow_kt_events(th, ph, t0, dt, beta, delta, eps, kappa, kamp, kph)
    return r


@ti.func
def flow_step(scheme: ti.template(), th: ti.f64, ph: ti.f64, t0: ti.f64, dt: ti.f64, beta: ti.f64, delta: ti.f64,
              eps: ti.f64, kappa: ti.f64, kamp: ti.f64, kph: ti.f64) -> vec2f64:
    """One deterministic step with the chosen scheme: SCHEME_EXACT (0) or SCHEME_RK4 (1); with a time-varying
    stiffness (kamp != 0) both are ``flow_kt_events`` (no closed form exists in contact).

    A Python int ``scheme`` (e.g. ``SCHEME_EXACT``, or a kernel's ``ti.template()`` argument)
    selects at compile time, so only that scheme is compiled; a runtime i32 compiles both.
    """
    r = vec2f64([0.0, 0.0])
    if kamp != 0.0:
        e = flow_kt_events(th, ph, t0, dt, beta, delta, eps, kappa, kamp, kph)
        r = vec2f64([e[0], e[1]])
    else:
        if ti.static(isinstance(scheme, int)):
            if ti.static(scheme == SCHEME_RK4):
                r = flow_rk4(th, ph, t0, dt, beta, delta, eps, kappa)
            else:
                r = flow_exact(th, ph, t0, dt, beta, delta, eps, kappa)
        else:
            if scheme == SCHEME_RK4:
                r = flow_rk4(th, ph, t0, dt, beta, delta, eps, kappa)
            else:
                r = flow_exact(th, ph, t0, dt, beta, delta, eps, kappa)
    return r


@ti.kernel
def flow_kernel(theta: ti.types.ndarray(dtype=ti.f64, ndim=1), phi: ti.types.ndarray(dtype=ti.f64, ndim=1),
                t0: ti.f64, dt: ti.f64, beta: ti.f64, delta: ti.f64, eps: ti.f64, kappa: ti.f64, kamp: ti.f64,
                kph: ti.f64, scheme: ti.template()):
    """In place: (theta[i], phi[i]) <- flow_step(scheme, ...) over one step dt from t0. Arrays (n,) f64.

    ``scheme`` (SCHEME_EXACT or SCHEME_RK4, a Python int) is a compile-time argument: one compiled
    kernel per scheme, each containing only its scheme.
    """
    for i in range(theta.shape[0]):
        r = flow_step(scheme, theta[i], phi[i], t0, dt, beta, delta, eps, kappa, kamp, kph)
        theta[i] = r[0]
        phi[i] = r[1]


@ti.kernel
def flow_events_kernel(theta: ti.types.ndarray(dtype=ti.f64, ndim=1), phi: ti.types.ndarray(dtype=ti.f64, ndim=1),
                       n_plus: ti.types.ndarray(dtype=ti.i32, ndim=1), n_minus: ti.types.ndarray(dtype=ti.i32, ndim=1),
                       t0: ti.f64, dt: ti.f64, beta: ti.f64, delta: ti.f64, eps: ti.f64, kappa: ti.f64,
                       kamp: ti.f64, kph: ti.f64):
    """In place map with entry counts (``flow_events``): theta, phi (n,) f64 updated; n_plus, n_minus (n,) i32
    written."""
    for i in range(theta.shape[0]):
        r = flow_events(theta[i], phi[i], t0, dt, beta, delta, eps, kappa, kamp, kph)
        theta[i] = r[0]
        phi[i] = r[1]
        n_plus[i] = ti.cast(r[2], ti.i32)
        n_minus[i] = ti.cast(r[3], ti.i32)
