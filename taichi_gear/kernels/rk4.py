"""The paper's RK4 scheme with switch location (Sect. 5.2, Fig. 5) as ``@ti.func``: the twin of ``reference.rk4``.

    flow_rk4(th, ph, t0, dt, beta, delta, eps, kappa)             -> vec2f64 (Θ, Φ) at t0 + dt, constant κ
    flow_kt_events(th, ph, t0, dt, beta, delta, eps, kappa, a, ψ) -> vec4f64 (Θ, Φ, n_plus, n_minus), stiffness
                                                                     κ(1 + a cos(2πt + ψ)): ``kt_substeps`` steps
    kt_substeps(dt, kappa, a)                                     -> i32

One classical RK4 step of eq. (11) in the current region of eq. (3) and, where its end point lies in another
region, the switch time by safeguarded Newton on the RK4 polynomial (``_switch_time``), then the rest of the step
in the new region (``reference.rk4`` module docstring). ``kernels.flow.flow_step`` and ``flow_events`` dispatch
here. Start region, entry counts and the NaN beyond MAX_SEGMENTS as the exact map (``kernels.regions``). A
segment that starts on Θ = ±β at rest has its switch bracket lifted off the boundary (``_lift_off``): the switch
is its exit, never a zero-length switch at its start, so a state cannot chatter between two regions.

References
----------
Naess, A., Kolnes, F. E., Mo, E. (2007). Stochastic spur gear dynamics by numerical path integration.
Journal of Sound and Vibration 302(4-5), 936-950. Equation, section and figure numbers are the paper's.
"""

import math

import taichi as ti

from taichi_gear.kernels.elementary import safeguarded_step, vec2f64
from taichi_gear.kernels.regions import KA, KP, W2, KVec, consts, entries, start_region, vec3f64, vec4f64
from taichi_gear.numerics import FREE, KT_OMEGA_H, LOWER, MAX_SEGMENTS, RK4_MAXITER, RK4_XTOL, UPPER

__all__ = ["flow_rk4", "flow_kt_events", "kt_substeps"]

TWO_PI = 2.0 * math.pi
FOUR_PI = 4.0 * math.pi


@ti.func
def _rhs(reg: ti.i32, t: ti.f64, th: ti.f64, ph: ti.f64, beta: ti.f64, delta: ti.f64, eps: ti.f64,
         K: KVec) -> ti.f64:
    """dΦ/dt of region reg's linear right-hand side (reference.rk4._rhs); in contact the stiffness is
    2κ(1 + a cos(2πt + ψ)) with a = K[KA], ψ = K[KP] (a = 0: exactly 2κ)."""
    k = 0.0
    f = FOUR_PI * delta
    if reg == UPPER:
        k = K[W2] * (1.0 + K[KA] * ti.cos(TWO_PI * t + K[KP]))
        f += k * beta
    elif reg == LOWER:
        k = K[W2] * (1.0 + K[KA] * ti.cos(TWO_PI * t + K[KP]))
        f += -k * beta
    return f - delta * ph - k * th + eps * ti.cos(TWO_PI * t)


@ti.func
def _rk4(reg: ti.i32, t: ti.f64, th: ti.f64, ph: ti.f64, h: ti.f64, beta: ti.f64, delta: ti.f64,
         eps: ti.f64, K: KVec) -> vec3f64:
    """(θ1, φ1, mθ) of one classical RK4 step (reference.rk4._rk4)."""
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
def _switch_gap(reg: ti.i32, t: ti.f64, th0: ti.f64, ph0: ti.f64, bnd: ti.f64, sgn: ti.f64, x: ti.f64, beta: ti.f64,
                delta: ti.f64, eps: ti.f64, K: KVec) -> vec2f64:
    """(f, f') in x = |elapsed time| of the switch-time problem: Θ_RK4(x) − bnd, derivative ≈ sgn·Φ_RK4(x); on the
    boundary (th0 == bnd) the mean slope sgn·mθ(x) = (Θ_RK4(x) − bnd)/x instead (its root 0 divided out),
    derivative ≈ sgn·(Φ_RK4 − mθ)/x."""
    r = _rk4(reg, t, th0, ph0, sgn * x, beta, delta, eps, K)
    f = r[0] - bnd
    df = sgn * r[1]
    if th0 == bnd:
        xs = x if x > 0.0 else 1.0
        f = sgn * r[2]
        df = (sgn * r[1] - sgn * r[2]) / xs
    return vec2f64([f, df])


@ti.func
def _switch_time(reg: ti.i32, t: ti.f64, th0: ti.f64, ph0: ti.f64, bnd: ti.f64, sgn: ti.f64, lo: ti.f64,
                 hi: ti.f64, flo: ti.f64, fhi: ti.f64, xtol: ti.f64, beta: ti.f64, delta: ti.f64, eps: ti.f64,
                 K: KVec) -> ti.f64:
    """Root of ``_switch_gap`` on [lo, hi], f(lo)·f(hi) <= 0: safeguarded Newton from the midpoint, to a step below
    xtol or RK4_MAXITER steps (the control flow of reference.elementary.rtsafe)."""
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
        for it in range(RK4_MAXITER + 1):
            fd = _switch_gap(reg, t, th0, ph0, bnd, sgn, rts, beta, delta, eps, K)
            f = fd[0]
            if f == 0.0:
                break
            if f < 0.0:
                xl = rts
            else:
                xh = rts
            if it == RK4_MAXITER:
                break
            sf = safeguarded_step(f, fd[1], rts, xl, xh, dx, dxold)
            rts = sf[0]
            dxold = dx
            dx = sf[1]
            if ti.abs(dx) <= xtol:
                break
        out = rts
    return out


@ti.func
def _lift_off(reg: ti.i32, t: ti.f64, th: ti.f64, ph: ti.f64, bnd: ti.f64, sgn: ti.f64, rem: ti.f64, ghi: ti.f64,
              beta: ti.f64, delta: ti.f64, eps: ti.f64, K: KVec) -> vec4f64:
    """(lo, g(lo), hi, g(hi)) of the switch bracket of a segment that starts on its boundary at rest, g(0) = sgn·Φ
    = 0 (reference.rk4._lift_off, _switch_time): the root 0 of ``_switch_gap`` is the start itself, and a switch
    there would leave the state at rest on the boundary of the other region, to chatter between the two. So x is
    halved from rem until g(x) has the interior sign (lo there, hi at the last point outside). Without a point inside
    above RK4_XTOL·rem the bracket stays [0, ...] with g(0) = 0, so τ = 0: the RK4 step of this region leaves it at
    once, and that zero-length switch corrects the region (in the other one the same small-x gap is inside)."""
    interior = 1.0 if (reg == UPPER or (reg == FREE and bnd < 0.0)) else -1.0
    lo = 0.0
    glo = 0.0
    hi = rem
    gh = ghi
    a = rem
    for _ in range(RK4_MAXITER):
        a = 0.5 * a
        if a <= RK4_XTOL * rem:
            break
        g = _switch_gap(reg, t, th, ph, bnd, sgn, a, beta, delta, eps, K)[0]
        if g * interior > 0.0:
            lo = a
            glo = g
            break
        hi = a
        gh = g
    return vec4f64([lo, glo, hi, gh])


@ti.func
def _rk4_switching(th_in: ti.f64, ph_in: ti.f64, t0: ti.f64, dt: ti.f64, beta: ti.f64, delta: ti.f64,
                   eps: ti.f64, K: KVec) -> vec4f64:
    """One RK4 step with Newton switch-time location, Sect. 5.2 / Fig. 5 (reference.rk4._rk4_switching);
    returns (Θ, Φ, n_plus, n_minus) with the entries counted in forward time as
    ``kernels.flow.flow_exact_events``."""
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
        reg = start_region(th, ph, t, sgn, beta, delta, eps)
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
            ghi = (sgn * r[2]) if th == bnd else (r[0] - bnd)     # = _switch_gap(..., rem)[0]
            lo = 0.0
            hi = rem
            if th == bnd and glo == 0.0:     # on the boundary at rest: g(0) = 0 is the start, the exit lies after it
                br = _lift_off(reg, t, th, ph, bnd, sgn, rem, ghi, beta, delta, eps, K)
                lo, glo, hi, ghi = br[0], br[1], br[2], br[3]
            tau = _switch_time(reg, t, th, ph, bnd, sgn, lo, hi, glo, ghi, RK4_XTOL * rem, beta, delta, eps, K)
            rs = _rk4(reg, t, th, ph, sgn * tau, beta, delta, eps, K)
            th = bnd
            ph = rs[1]
            t = t + sgn * tau
            rem = rem - tau
            r_new = FREE
            if reg == FREE:
                r_new = UPPER if bnd > 0.0 else LOWER
            e = entries(sgn, reg, r_new)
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
    """The paper's RK4 step with Newton switch-time location, Sect. 5.2 / Fig. 5 (reference.rk4.flow_rk4):
    one RK4 step per segment, constant stiffness."""
    r = _rk4_switching(th, ph, t0, dt, beta, delta, eps, consts(beta, delta, eps, kappa))
    return vec2f64([r[0], r[1]])


@ti.func
def kt_substeps(dt: ti.f64, kappa: ti.f64, kamp: ti.f64) -> ti.i32:
    """Substeps of a step dt with time-varying stiffness: ω_max·h <= KT_OMEGA_H, ω_max = sqrt(2κ(1 + |a|))."""
    return ti.max(1, ti.cast(ti.ceil(ti.abs(dt) * ti.sqrt(2.0 * kappa * (1.0 + ti.abs(kamp))) / KT_OMEGA_H), ti.i32))


@ti.func
def flow_kt_events(th_in: ti.f64, ph_in: ti.f64, t0: ti.f64, dt: ti.f64, beta: ti.f64, delta: ti.f64,
                   eps: ti.f64, kappa: ti.f64, kamp: ti.f64, kph: ti.f64) -> vec4f64:
    """Flow with time-varying mesh stiffness k(t) = κ(1 + a cos(2πt + ψ)) (reference.rk4.flow_kt_events):
    ``kt_substeps`` RK4 steps with switch location; returns (Θ, Φ, n_plus, n_minus) at t0 + dt."""
    K = consts(beta, delta, eps, kappa)
    K[KA] = kamp
    K[KP] = kph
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
