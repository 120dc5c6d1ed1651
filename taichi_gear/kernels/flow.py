"""Taichi flow maps of the deterministic gear equation: ``@ti.func`` twins of ``reference.flow``.

Same algorithms, same tuning constants (both import ``taichi_gear.numerics``), same
conventions; see that module's docstring for the closed forms of eq. (11) in the three regions of
eq. (3), the crossing search (and what makes a crossing cheap: Hermite start, residual stop, Taylor Φ,
carried phase, ``kernels.elementary``), the start-on-boundary rule and the forward-time counting of entries.
The RK4 scheme of Sect. 5.2 (``flow_rk4``) and the flow with a time-varying stiffness (``flow_kt_events``, RK4
in substeps) are ``kernels.rk4``; the derived constants, start-region rule and entry counting both maps share
are ``kernels.regions``. All arguments are plain f64 scalars, so the funcs can be called from any ``@ti.kernel``:

    flow_exact(th, ph, t0, dt, beta, delta, eps, kappa)         -> vec2f64 (Θ, Φ) at t0 + dt
    flow_exact_events(th, ph, t0, dt, beta, delta, eps, kappa)  -> vec4f64 (Θ, Φ, n_plus, n_minus)
    flow_exact_events_k(th, ph, t0, dt, beta, delta, eps, K)    -> the same with K = consts(β, δ, ε, κ) hoisted
    flow_events(..., kappa, a, ψ)                               -> vec4f64: exact for a = 0, else flow_kt_events
    flow_events_k(..., kappa, a, ψ, K)                          -> the same with K = consts(β, δ, ε, κ) hoisted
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

from taichi_gear.kernels.elementary import (exp_small, hermite_guess, phi12, safeguarded_step, sincos, sincos_turns,
                                            sinh, vec2f64)
from taichi_gear.kernels.regions import (AC, AF, AMPC, AMPF, BC, BF, DISC, GAM, HC, HF, KA, KP, OFF,  # noqa: F401
                                         W2, WD, KVec, consts, entries, start_region, vec3f64, vec4f64)
from taichi_gear.kernels.rk4 import flow_kt_events, flow_rk4
from taichi_gear.numerics import (CERT_MARGIN, FREE, GAP_RTOL, GRAZE_RTOL, LOWER, MAX_SEGMENTS, NEWTON_DXMAX,
                                  PHI_SERIES, ROOT_MAXITER, ROOT_XTOL, TAIL_RTOL, UPPER)

__all__ = ["flow_exact", "flow_exact_events", "flow_exact_events_k", "flow_events",
           "flow_events_k", "flow_step", "flow_kernel", "flow_events_kernel", "consts", "start_region",
           "SCHEME_EXACT", "SCHEME_RK4", "vec2f64", "vec3f64", "vec4f64",
           "W2", "GAM", "DISC", "OFF", "AC", "BC", "AF", "BF", "AMPC", "AMPF", "HC", "HF", "WD", "KA", "KP"]

SCHEME_EXACT = 0
SCHEME_RK4 = 1

TWO_PI = 2.0 * math.pi
FOUR_PI = 4.0 * math.pi
PI = math.pi
# root-finding modes of _fdf
_MODE_GAP, _MODE_PHI = 0, 1


@ti.func
def _advance_phase(ct: ti.f64, st: ti.f64, s: ti.f64) -> vec2f64:
    """(cos 2π(τ+s), sin 2π(τ+s)) from (cos 2πτ, sin 2πτ) by angle addition (reference.flow._advance_phase)."""
    sc = sincos(TWO_PI * s)
    return vec2f64([ct * sc[1] - st * sc[0], st * sc[1] + ct * sc[0]])


@ti.func
def _cs(K: KVec, s: ti.f64) -> vec2f64:
    C = 1.0
    S = s
    if K[DISC] < 0.0:
        sc = sincos(K[WD] * s)
        C = sc[1]
        S = sc[0] / K[WD]
    elif K[DISC] > 0.0:
        e = ti.exp(K[WD] * s)
        C = 0.5 * (e + 1.0 / e)
        S = sinh(K[WD] * s) / K[WD]
    return vec2f64([C, S])


@ti.func
def _closed_form(reg: ti.i32, cf: ti.f64, sf: ti.f64, th0: ti.f64, ph0: ti.f64, beta: ti.f64, K: KVec) -> vec2f64:
    """(c1, c2) of a segment starting at phase τ, cf = cos 2πτ, sf = sin 2πτ, as reference.flow.closed_form."""
    c1 = 0.0
    c2 = 0.0
    if reg != FREE:
        thstar = (beta if reg > 0 else -beta) + K[OFF]
        up = K[AC] * cf + K[BC] * sf
        upd = TWO_PI * (K[BC] * cf - K[AC] * sf)
        c1 = (th0 - thstar) - up
        c2 = ph0 - upd
    else:
        c1 = ph0 - (K[AF] * cf + K[BF] * sf)
    return vec2f64([c1, c2])


@ti.func
def _seg_eval(reg: ti.i32, ct: ti.f64, st: ti.f64, c1: ti.f64, c2: ti.f64, s: ti.f64,
              delta: ti.f64, eps: ti.f64, K: KVec) -> vec4f64:
    """(q, Φ, dΦ/dt, d²Φ/dt²) at signed elapsed time s of a segment starting at phase τ, ct = cos 2πτ,
    st = sin 2πτ (carried from segment to segment, ``_advance_phase``), as reference.flow.segment_eval and ``_jerk``.

    The forcing phases from one sincos of πs by angle addition (reference.flow._phases)."""
    sch = sincos(PI * s)
    sh = sch[0]
    ch = sch[1]
    c2s = 1.0 - 2.0 * sh * sh             # cos 2πs
    s2s = 2.0 * sh * ch                   # sin 2πs
    cf = ct * c2s - st * s2s              # cos 2π(τ + s)
    sf = st * c2s + ct * s2s
    q = 0.0
    ph = 0.0
    acc = 0.0
    jerk = 0.0
    if reg != FREE:
        cs = _cs(K, s)
        E = exp_small(-K[GAM] * s)
        w = E * (c1 * cs[0] + (c2 + K[GAM] * c1) * cs[1])
        wv = E * (c2 * cs[0] - (K[W2] * c1 + K[GAM] * c2) * cs[1])
        up = K[AC] * cf + K[BC] * sf
        upd = TWO_PI * (K[BC] * cf - K[AC] * sf)
        q = up + w
        ph = upd + wv
        acc = -delta * ph - K[W2] * q + eps * cf
        jerk = -delta * acc - K[W2] * ph - TWO_PI * eps * sf
    else:
        vp = K[AF] * cf + K[BF] * sf
        z = -delta * s
        pp = phi12(z)
        e = 1.0 + z * pp[0] if ti.abs(z) < PHI_SERIES else ti.exp(z)     # e^z = 1 + z phi1(z)
        ph = vp + e * c1 + FOUR_PI * delta * s * pp[0]
        cm = ct * ch - st * sh            # cos 2π(τ + s/2)
        sm = st * ch + ct * sh
        ip = (sh / PI) * (K[AF] * cm + K[BF] * sm)
        q = ip + c1 * s * pp[0] + FOUR_PI * delta * s * s * pp[1]
        acc = FOUR_PI * delta - delta * ph + eps * cf
        jerk = -delta * acc - TWO_PI * eps * sf
    return vec4f64([q, ph, acc, jerk])


@ti.func
def _outside(reg: ti.i32, q: ti.f64, th0: ti.f64, beta: ti.f64, K: KVec) -> ti.i32:
    """0: still inside; +1: out through Θ = β; −1: out through Θ = −β (reference.flow._outside)."""
    res = 0
    g_c = K[OFF] + q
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
def _gap(reg: ti.i32, q: ti.f64, th0: ti.f64, bsign: ti.i32, beta: ti.f64, K: KVec) -> ti.f64:
    g = K[OFF] + q
    if reg == FREE:
        g = ((th0 - beta) + q) if bsign > 0 else ((th0 + beta) + q)
    return g


@ti.func
def _fdf(mode: ti.template(), reg: ti.i32, tau: ti.f64, ct: ti.f64, st: ti.f64, a: ti.f64, b: ti.f64, th0: ti.f64,
         bnd: ti.f64,
         sgn: ti.f64, x: ti.f64, beta: ti.f64, delta: ti.f64, eps: ti.f64, K: KVec) -> vec4f64:
    """(f, f', f'', f''') in x of the two root problems of the closed form (mode is compile-time, a, b = c1, c2);
    x = |elapsed time| in the segment (the RK4 switch time has its own finder, ``kernels.rk4``).

    _MODE_GAP: Θ − bnd, derivatives sgn·Φ, dΦ/dt, sgn·d²Φ/dt²;
    _MODE_PHI: Φ (turning point), derivative sgn·dΦ/dt (f'', f''' = 0: not used).
    """
    f = 0.0
    df = 0.0
    d2f = 0.0
    d3f = 0.0
    e = _seg_eval(reg, ct, st, a, b, sgn * x, delta, eps, K)
    if ti.static(mode == _MODE_GAP):
        f = _gap(reg, e[0], th0, 1 if bnd > 0.0 else -1, beta, K)
        df = sgn * e[1]
        d2f = e[2]
        d3f = sgn * e[3]
    else:
        f = e[1]
        df = sgn * e[2]
    return vec4f64([f, df, d2f, d3f])


@ti.func
def _rtsafe(mode: ti.template(), reg: ti.i32, tau: ti.f64, ct: ti.f64, st: ti.f64, a: ti.f64, b: ti.f64, th0: ti.f64,
            bnd: ti.f64,
            sgn: ti.f64, lo: ti.f64, hi: ti.f64, flo: ti.f64, fhi: ti.f64, x0: ti.f64, xtol: ti.f64, rtol_f: ti.f64,
            dxmax: ti.f64, maxiter: ti.template(), beta: ti.f64, delta: ti.f64, eps: ti.f64, K: KVec) -> vec3f64:
    """Safeguarded Newton (rtsafe) on [lo, hi] from x0, f(lo)·f(hi) <= 0; control flow of reference.elementary.rtsafe.

    Stops on f = 0, on a step below xtol, or (``_MODE_GAP`` only) on a Newton step dx <= dxmax whose predicted
    residual r = |f''| dx²/2 + |f'''| |dx|³/6 is <= rtol_f and whose predicted next step r/|f'| is <= xtol
    (the root then is as accurate as after the step that the xtol rule alone would still take).
    Returns (root x, f'(x), evaluated): f'(x) by the Taylor
    polynomial f' + f'' Δ + f''' Δ²/2 from the last evaluated point (Δ <= dxmax: exact to rounding);
    evaluated = 0 where f(lo) or f(hi) was 0 (no evaluation: f' unknown).
    One evaluation site (the funcs are inlined: code size matters for compile time).
    """
    out = hi
    dfo = 0.0
    evaluated = 0.0
    if flo == 0.0:
        out = lo
    elif fhi != 0.0:
        xl = lo
        xh = hi
        if flo > 0.0:
            xl = hi
            xh = lo
        rts = x0
        dxold = ti.abs(hi - lo)
        dx = dxold
        xe = rts
        f1 = 0.0
        f2 = 0.0
        f3 = 0.0
        for it in range(maxiter + 1):
            fd = _fdf(mode, reg, tau, ct, st, a, b, th0, bnd, sgn, rts, beta, delta, eps, K)
            f = fd[0]
            df = fd[1]
            xe = rts
            f1 = df
            f2 = fd[2]
            f3 = fd[3]
            if f == 0.0:
                break
            if f < 0.0:
                xl = rts
            else:
                xh = rts
            if it == maxiter:
                break
            sf = safeguarded_step(f, df, rts, xl, xh, dx, dxold)
            bis = sf[2] != 0.0
            rts = sf[0]
            dxold = dx
            dx = sf[1]
            if ti.abs(dx) <= xtol:
                break
            if ti.static(mode == _MODE_GAP):
                adx = ti.abs(dx)
                res = (0.5 * ti.abs(f2) + ti.abs(f3) * adx / 6.0) * adx * adx
                if (not bis) and adx <= dxmax and res <= rtol_f and res <= xtol * ti.abs(f1):
                    break
        out = rts
        d = out - xe
        dfo = f1 + d * (f2 + 0.5 * d * f3)
        evaluated = 1.0
    return vec3f64([out, dfo, evaluated])


@ti.func
def _certified(reg: ti.i32, th0: ti.f64, ph0: ti.f64, c1: ti.f64, c2: ti.f64, S: ti.f64, sgn: ti.f64,
               beta: ti.f64, delta: ti.f64, K: KVec) -> ti.i32:
    """1 where the segment provably stays in its region over [0, S] (reference.flow._certified)."""
    ok = 0
    if reg != FREE:
        if K[DISC] < 0.0:
            grow = ti.exp(K[GAM] * S) if sgn < 0.0 else 1.0
            bw = (c2 + K[GAM] * c1) / K[WD]
            aw = ti.sqrt(c1 * c1 + bw * bw) * grow
            reach = (K[AMPC] + aw) * (1.0 + CERT_MARGIN)
            bv = (K[W2] * c1 + K[GAM] * c2) / K[WD]
            vw = ti.sqrt(c2 * c2 + bv * bv) * grow
            travel = (TWO_PI * K[AMPC] + vw) * S * (1.0 + CERT_MARGIN)
            if reg == UPPER:
                ok = 1 if (K[OFF] - reach > 0.0) or ((th0 - beta) - travel > 0.0) else 0
            else:
                ok = 1 if (K[OFF] + reach < 0.0) or ((th0 + beta) + travel < 0.0) else 0
    else:
        fgrow = ti.exp(delta * S) if sgn < 0.0 else 1.0
        phib = (ti.abs(ph0) + 2.0 * K[AMPF] + delta * S * fgrow * ti.abs(c1 - FOUR_PI)) * (1.0 + CERT_MARGIN)
        ok = 1 if (th0 + phib * S < beta) and (th0 - phib * S > -beta) else 0
    return ok


@ti.func
def flow_exact_events(th_in: ti.f64, ph_in: ti.f64, t0: ti.f64, dt: ti.f64, beta: ti.f64, delta: ti.f64,
                      eps: ti.f64, kappa: ti.f64) -> vec4f64:
    """Exact flow map with crossing counts; returns (Θ, Φ, n_plus, n_minus) at t0 + dt.

    Closed form of eq. (11) in each region of eq. (3); crossings of Θ = ±β by sampling and
    safeguarded Newton; counts of entries into Θ > β / Θ < −β in forward time (reference.flow).
    The values sampled in the search are reused (the numpy twin re-evaluates them: same numbers).
    """
    return flow_exact_events_k(th_in, ph_in, t0, dt, beta, delta, eps, consts(beta, delta, eps, kappa))


@ti.func
def flow_exact_events_k(th_in: ti.f64, ph_in: ti.f64, t0: ti.f64, dt: ti.f64, beta: ti.f64, delta: ti.f64,
                        eps: ti.f64, K: KVec) -> vec4f64:
    """``flow_exact_events`` with the derived constants K = consts(β, δ, ε, κ) computed once by the caller,
    outside its loops (a few divisions and square roots per call saved). Each segment: its closed form, the scan
    for a bracketed crossing (``_scan``), then the crossing's root (``_crossing``) or the segment's end point."""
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
        reg = start_region(th, ph, tau, sgn, beta, delta, eps)
        sct = sincos_turns(tau)        # forcing phase cos 2πτ, sin 2πτ of the segment start
        ct = sct[1]
        st = sct[0]
        active = 1
        for _seg in range(MAX_SEGMENTS):
            c = _closed_form(reg, ct, st, th, ph, beta, K)
            c1 = c[0]
            c2 = c[1]
            cert = _certified(reg, th, ph, c1, c2, rem, sgn, beta, delta, K)
            sc = _scan(reg, tau, ct, st, c1, c2, th, ph, rem, sgn, cert, beta, delta, eps, K)
            if sc[_S_CROSSED] == 1.0:
                bs = ti.cast(sc[_S_SIDE], ti.i32)
                rx = _crossing(reg, tau, ct, st, c1, c2, th, sgn, sc, beta, delta, eps, K)
                sx = rx[0]
                ph = rx[1]
                th = beta if bs > 0 else -beta
                tau += sgn * sx
                cs = _advance_phase(ct, st, sgn * sx)
                ct = cs[0]
                st = cs[1]
                rem = rem - sx
                r_new = FREE
                if reg == FREE:
                    r_new = UPPER if bs > 0 else LOWER
                e = entries(sgn, reg, r_new)
                npl += e[0]
                nmi += e[1]
                reg = r_new
                if not rem > TAIL_RTOL * ti.abs(dt):     # a tail below round-off: the step ends here
                    active = 0
                    break
            else:
                if reg != FREE:
                    th = (beta if reg > 0 else -beta) + K[OFF] + sc[_S_QEND]
                else:
                    th = th + sc[_S_QEND]
                ph = sc[_S_PHEND]
                active = 0
                break
        if active == 1:
            th = ti.math.nan
            ph = ti.math.nan
    return vec4f64([th, ph, npl, nmi])


# _scan's result: crossed (1.0 or 0.0), the bracket [lo, hi] with the side bs (±1) and, at lo and hi, the gap, its
# slope sgn·Φ and its curvature dΦ/dt (the Hermite start), the segment's end q and Φ (no crossing), the sample step
_S_CROSSED, _S_LO, _S_HI, _S_SIDE, _S_GLO, _S_GHI, _S_DLO, _S_DHI, _S_SLO, _S_SHI, _S_QEND, _S_PHEND, _S_H = range(13)
_Scan = ti.types.vector(13, ti.f64)


@ti.func
def _scan(reg: ti.i32, tau: ti.f64, ct: ti.f64, st: ti.f64, c1: ti.f64, c2: ti.f64, th: ti.f64, ph: ti.f64,
          rem: ti.f64, sgn: ti.f64, cert: ti.i32, beta: ti.f64, delta: ti.f64, eps: ti.f64, K: KVec) -> _Scan:
    """Sample the segment in steps below the region's sampling bound (one step where ``cert`` proves no crossing)
    until the first sample outside the region, or an extremum of Θ (a sign change of Φ, located by rtsafe) that lies
    outside: the bracket of the crossing (reference.flow's sampling, the same numbers)."""
    out = _Scan(0.0)
    hmax = K[HC] if reg != FREE else K[HF]
    ns = ti.max(ti.ceil(rem / hmax), 1.0)
    if cert == 1:
        ns = 1.0          # provably no crossing: only the end point
    hsamp = rem / ns
    nsi = ti.cast(ns, ti.i32)
    sp = 0.0
    dp = ph * sgn
    qp = 0.0              # q at σ = 0 (contact: Θ0 − Θ*, free: 0)
    if reg != FREE:
        qp = th - ((beta if reg > 0 else -beta) + K[OFF])
    ap = eps * ct - delta * ph      # dΦ/dt and d²Φ/dt² at σ_prev (here σ = 0, reference.flow._start_acc)
    ap += (-K[W2] * qp) if reg != FREE else FOUR_PI * delta
    jp = -delta * ap - TWO_PI * eps * st
    if reg != FREE:
        jp = -delta * ap - K[W2] * ph - TWO_PI * eps * st
    q_end = 0.0
    ph_end = 0.0
    for k in range(1, nsi + 1):
        sk = rem if k == nsi else k * hsamp
        e = _seg_eval(reg, ct, st, c1, c2, sgn * sk, delta, eps, K)
        q_end = e[0]
        ph_end = e[1]
        if cert == 0:
            dk = e[1] * sgn
            bs_k = _outside(reg, e[0], th, beta, K)
            if dk * dp < 0.0:
                tp = _turning_point(reg, tau, ct, st, c1, c2, th, sgn, sp, sk, dp, ap, jp, e, hsamp, beta, delta,
                                    eps, K)
                bs_e = ti.cast(tp[_T_SIDE_E], ti.i32)
                if bs_e != 0:       # out and back before the sample: the bracket ends at the extremum
                    out = _bracket(reg, th, sp, tp[_T_SE], bs_e, qp, tp[_T_QE], dp, sgn * tp[_T_PHE], ap,
                                   tp[_T_AE], beta, K)
                elif bs_k != 0:     # the extremum is inside, the sample outside: it starts there
                    out = _bracket(reg, th, tp[_T_SE], sk, bs_k, tp[_T_QE], e[0], sgn * tp[_T_PHE], dk, tp[_T_AE],
                                   e[2], beta, K)
            elif bs_k != 0:
                out = _bracket(reg, th, sp, sk, bs_k, qp, e[0], dp, dk, ap, e[2], beta, K)
            if out[_S_CROSSED] == 1.0:
                break
            sp = sk
            dp = dk
            ap = e[2]
            jp = e[3]
            qp = e[0]
    out[_S_QEND] = q_end
    out[_S_PHEND] = ph_end
    out[_S_H] = hsamp
    return out


@ti.func
def _bracket(reg: ti.i32, th: ti.f64, lo: ti.f64, hi: ti.f64, bs: ti.i32, q_lo: ti.f64, q_hi: ti.f64, dlo: ti.f64,
             dhi: ti.f64, slo: ti.f64, shi: ti.f64, beta: ti.f64, K: KVec) -> _Scan:
    """``_scan``'s result for a crossing of side bs in [lo, hi]: the gap at both ends from the segment's q there,
    the slopes sgn·Φ and curvatures dΦ/dt given (the Hermite start of ``_crossing``)."""
    return _Scan([1.0, lo, hi, ti.cast(bs, ti.f64), _gap(reg, q_lo, th, bs, beta, K), _gap(reg, q_hi, th, bs, beta, K),
                  dlo, dhi, slo, shi, 0.0, 0.0, 0.0])


# _turning_point's result: σ of the extremum of Θ (Φ = 0) between two samples, the segment's q, Φ and dΦ/dt there,
# and the side (±1) on which it lies outside the region (0: inside, or outside by less than the gap's round-off)
_T_SE, _T_QE, _T_PHE, _T_AE, _T_SIDE_E = range(5)
_Turn = ti.types.vector(5, ti.f64)


@ti.func
def _turning_point(reg: ti.i32, tau: ti.f64, ct: ti.f64, st: ti.f64, c1: ti.f64, c2: ti.f64, th: ti.f64, sgn: ti.f64,
                   sp: ti.f64, sk: ti.f64, dp: ti.f64, ap: ti.f64, jp: ti.f64, e: vec4f64, hsamp: ti.f64, beta: ti.f64,
                   delta: ti.f64, eps: ti.f64, K: KVec) -> _Turn:
    """The extremum of Θ between the samples sp and sk where Φ changes sign (rtsafe on Φ from the Hermite guess)
    and whether it lies outside the region: a crossing and back within one sample step (reference.flow)."""
    x0 = hermite_guess(sp, sk, dp * sgn, sgn * ap, jp, e[1], sgn * e[2], e[3])
    se = _rtsafe(_MODE_PHI, reg, tau, ct, st, c1, c2, th, 0.0, sgn, sp, sk, dp * sgn, e[1], x0,
                 ROOT_XTOL * hsamp, 0.0, 0.0, ROOT_MAXITER, beta, delta, eps, K)[0]
    ee = _seg_eval(reg, ct, st, c1, c2, sgn * se, delta, eps, K)
    bs_e = _outside(reg, ee[0], th, beta, K)
    if bs_e != 0 and ti.abs(_gap(reg, ee[0], th, bs_e, beta, K)) <= GRAZE_RTOL * beta:
        bs_e = 0      # outside by less than the gap's round-off: a graze, counted as inside
    return _Turn([se, ee[0], ee[1], ee[2], ti.cast(bs_e, ti.f64)])


@ti.func
def _crossing(reg: ti.i32, tau: ti.f64, ct: ti.f64, st: ti.f64, c1: ti.f64, c2: ti.f64, th: ti.f64, sgn: ti.f64,
              sc: _Scan, beta: ti.f64, delta: ti.f64, eps: ti.f64, K: KVec) -> vec2f64:
    """(σ, Φ) at the crossing of Θ = ±β that ``_scan`` bracketed: rtsafe on the gap from the Hermite guess, the gap
    values at the bracket's ends clipped to their sides of the boundary (round-off), Φ by the Taylor polynomial of
    the last Newton point (exact to rounding) or, without one, from the closed form.

    A bracket [0, hi] of a segment that starts on this boundary moving into its region (the start-region rule)
    holds no sign change of Φ that the sampling saw (Φ = 0 at the start, or two turning points in one sampling
    interval), and its root σ = 0 is the start itself: a segment of zero length, after which the state would
    chatter between the two regions. So σ is halved from hi until the gap is inside (the lift-off,
    reference.flow._lift_off), and the exit is bracketed between there and the last point outside."""
    bs = ti.cast(sc[_S_SIDE], ti.i32)
    lo, hi, glo, ghi = sc[_S_LO], sc[_S_HI], sc[_S_GLO], sc[_S_GHI]
    dlo, slo, dhi, shi = sc[_S_DLO], sc[_S_SLO], sc[_S_DHI], sc[_S_SHI]
    bnd = beta if bs > 0 else -beta
    interior = -1.0 if (reg == LOWER or (reg == FREE and bs > 0)) else 1.0
    if lo == 0.0 and th == bnd and (dlo * interior > 0.0 or (dlo == 0.0 and slo * interior > 0.0)):
        a = hi
        for _ in range(ROOT_MAXITER):
            a = 0.5 * a
            if a <= ROOT_XTOL * sc[_S_H]:      # none inside above the root's tolerance: the crossing is the start
                break
            e = _seg_eval(reg, ct, st, c1, c2, sgn * a, delta, eps, K)
            g = _gap(reg, e[0], th, bs, beta, K)
            if g * interior > 0.0:
                lo, glo, dlo, slo = a, g, sgn * e[1], e[2]
                break
            hi, ghi, dhi, shi = a, g, sgn * e[1], e[2]
    if glo * interior < 0.0:
        glo = 0.0
    if ghi * interior > 0.0:
        ghi = 0.0
    x0 = hermite_guess(lo, hi, glo, dlo, slo, ghi, dhi, shi)
    hsamp = sc[_S_H]
    rx = _rtsafe(_MODE_GAP, reg, tau, ct, st, c1, c2, th, bnd, sgn, lo, hi, glo, ghi, x0, ROOT_XTOL * hsamp,
                 GAP_RTOL * beta, NEWTON_DXMAX * hsamp, ROOT_MAXITER, beta, delta, eps, K)
    sx = rx[0]
    ph = sgn * rx[1]
    if rx[2] == 0.0:
        ph = _seg_eval(reg, ct, st, c1, c2, sgn * sx, delta, eps, K)[1]
    return vec2f64([sx, ph])


@ti.func
def flow_exact(th: ti.f64, ph: ti.f64, t0: ti.f64, dt: ti.f64, beta: ti.f64, delta: ti.f64,
               eps: ti.f64, kappa: ti.f64) -> vec2f64:
    """Exact flow map (Θ, Φ)(t0) -> (Θ, Φ)(t0 + dt) of eq. (11) without noise (reference.flow.flow_exact)."""
    r = flow_exact_events(th, ph, t0, dt, beta, delta, eps, kappa)
    return vec2f64([r[0], r[1]])


@ti.func
def flow_events(th: ti.f64, ph: ti.f64, t0: ti.f64, dt: ti.f64, beta: ti.f64, delta: ti.f64, eps: ti.f64,
                kappa: ti.f64, kamp: ti.f64, kph: ti.f64) -> vec4f64:
    """The deterministic map with entry counts: exact (a = 0) or ``kernels.rk4.flow_kt_events`` (a != 0)."""
    return flow_events_k(th, ph, t0, dt, beta, delta, eps, kappa, kamp, kph, consts(beta, delta, eps, kappa))


@ti.func
def flow_events_k(th: ti.f64, ph: ti.f64, t0: ti.f64, dt: ti.f64, beta: ti.f64, delta: ti.f64, eps: ti.f64,
                  kappa: ti.f64, kamp: ti.f64, kph: ti.f64, K: KVec) -> vec4f64:
    """``flow_events`` with the derived constants K = consts(β, δ, ε, κ) of the exact map computed once by the
    caller, outside its loops (``flow_exact_events_k``; unused with a != 0)."""
    r = vec4f64([0.0, 0.0, 0.0, 0.0])
    if kamp == 0.0:
        r = flow_exact_events_k(th, ph, t0, dt, beta, delta, eps, K)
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
    K = consts(beta, delta, eps, kappa)
    for i in range(theta.shape[0]):
        r = flow_events_k(theta[i], phi[i], t0, dt, beta, delta, eps, kappa, kamp, kph, K)
        theta[i] = r[0]
        phi[i] = r[1]
        n_plus[i] = ti.cast(r[2], ti.i32)
        n_minus[i] = ti.cast(r[3], ti.i32)
