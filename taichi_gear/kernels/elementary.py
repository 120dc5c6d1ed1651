"""Elementary functions of the closed-form flow, written for the crossing search: ``@ti.func`` twins of
``taichi_gear.reference.elementary`` (same series, same cut-offs from ``taichi_gear.numerics``).

* ``phi12``: phi1(z) = (e^z − 1)/z, phi2(z) = (e^z − 1 − z)/z² without cancellation (free-play closed form);
* ``sinh``: sinh y with its Taylor series near 0 (overdamped contact);
* ``exp_small``, ``sincos``: e^x and (sin x, cos x) by Taylor polynomials for the small arguments of a
  sampling interval (|x| < EXP_SERIES, SINCOS_SERIES; libm beyond), exact to rounding;
* ``sincos_turns``: (sin 2πt, cos 2πt) by quadrant reduction and Taylor polynomials (the forcing phase);
* ``hermite_guess``: the inverse quintic Hermite interpolant of a bracket at f = 0, the start of the crossing Newton.

References
----------
Naess, A., Kolnes, F. E., Mo, E. (2007). Stochastic spur gear dynamics by numerical path integration.
Journal of Sound and Vibration 302(4-5), 936-950. Equation, section and figure numbers are the paper's.
"""

import math

import taichi as ti

from taichi_gear.numerics import (EXP_SERIES, PHI_SERIES, PHI_SMALL, PHI_TERMS, PHI_TERMS_SMALL, PHI_TERMS_TINY,
                                  PHI_TINY, SINCOS_SERIES, SINCOS_TINY, SINH_SERIES)

vec2f64 = ti.types.vector(2, ti.f64)
_vec3 = ti.types.vector(3, ti.f64)


@ti.func
def safeguarded_step(f: ti.f64, df: ti.f64, rts: ti.f64, xl: ti.f64, xh: ti.f64, dx: ti.f64,
                     dxold: ti.f64) -> _vec3:
    """One step of safeguarded Newton (rtsafe; Press et al., Numerical Recipes, Sect. 9.4) inside the bracket
    [xl, xh] after f(rts), f'(rts): bisection where the Newton step leaves the bracket or does not halve the step
    before last, else the Newton step. Returns (the new rts, its step dx, 1.0 for a bisection else 0.0); the root
    finders of flow.py and mc_tab.py share it (and reference.elementary.rtsafe mirrors it)."""
    bis = (((rts - xh) * df - f) * ((rts - xl) * df - f) > 0.0) or (ti.abs(2.0 * f) > ti.abs(dxold * df))
    dx_new = 0.0
    r = rts
    if bis:
        dx_new = 0.5 * (xh - xl)
        r = xl + dx_new
    else:
        dx_new = f / df
        r = rts - dx_new
    return _vec3([r, dx_new, 1.0 if bis else 0.0])
# coefficients 1/k! of the phi2 series, k = 2 .. PHI_TERMS + 1
_INV_FACT = [1.0 / math.factorial(k) for k in range(PHI_TERMS + 2)]
# Taylor coefficients of sin x / x and cos x in x² (reference.elementary.sincos)
_SIN_C = [(-1.0) ** j / math.factorial(2 * j + 1) for j in range(1, 7)]
_COS_C = [(-1.0) ** j / math.factorial(2 * j) for j in range(1, 8)]
# ... to x¹⁷ and x¹⁸ for |x| <= π/4 (``sincos_turns``)
_SIN_L = [(-1.0) ** j / math.factorial(2 * j + 1) for j in range(1, 9)]
_COS_L = [(-1.0) ** j / math.factorial(2 * j) for j in range(1, 10)]
TWO_PI = 2.0 * math.pi


@ti.func
def phi12(z: ti.f64) -> vec2f64:
    """(phi1, phi2) = ((e^z − 1)/z, (e^z − 1 − z)/z²), as reference.elementary.phi12."""
    p1 = 0.0
    p2 = 0.0
    if ti.abs(z) < PHI_TINY:
        s2 = _INV_FACT[PHI_TERMS_TINY + 1]
        for k in ti.static(range(PHI_TERMS_TINY, 1, -1)):
            s2 = s2 * z + _INV_FACT[k]
        p1 = 1.0 + z * s2
        p2 = s2
    elif ti.abs(z) < PHI_SMALL:
        s2 = _INV_FACT[PHI_TERMS_SMALL + 1]
        for k in ti.static(range(PHI_TERMS_SMALL, 1, -1)):
            s2 = s2 * z + _INV_FACT[k]
        p1 = 1.0 + z * s2
        p2 = s2
    elif ti.abs(z) < PHI_SERIES:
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
def sinh(y: ti.f64) -> ti.f64:
    r = 0.0
    if ti.abs(y) < SINH_SERIES:
        y2 = y * y
        r = y * (1.0 + y2 / 6.0 * (1.0 + y2 / 20.0 * (1.0 + y2 / 42.0)))
    else:
        e = ti.exp(y)
        r = 0.5 * (e - 1.0 / e)
    return r


@ti.func
def exp_small(x: ti.f64) -> ti.f64:
    """e^x; |x| < EXP_SERIES by its Taylor polynomial to x⁶/6! (error < x⁷/7! < 1e-25), as
    reference.elementary.exp_small."""
    r = 0.0
    if ti.abs(x) < EXP_SERIES:
        r = 1.0 + x * (1.0 + x * (0.5 + x * (1.0 / 6.0 + x * (1.0 / 24.0 + x * (1.0 / 120.0 + x / 720.0)))))
    else:
        r = ti.exp(x)
    return r


@ti.func
def sincos(x: ti.f64) -> vec2f64:
    """(sin x, cos x); |x| < SINCOS_SERIES by Taylor polynomials to x¹³ and x¹⁴ (to x⁹, x¹⁰ where |x| < SINCOS_TINY;
    error < 3e-21 relative),
    as reference.elementary.sincos (the short steps of the crossing search need no argument reduction)."""
    r = vec2f64([0.0, 0.0])
    if ti.abs(x) < SINCOS_TINY:
        y = x * x
        r[0] = x * (1.0 + y * (_SIN_C[0] + y * (_SIN_C[1] + y * (_SIN_C[2] + y * _SIN_C[3]))))
        r[1] = 1.0 + y * (_COS_C[0] + y * (_COS_C[1] + y * (_COS_C[2] + y * (_COS_C[3] + y * _COS_C[4]))))
    elif ti.abs(x) < SINCOS_SERIES:
        y = x * x
        r[0] = x * (1.0 + y * (_SIN_C[0] + y * (_SIN_C[1] + y * (_SIN_C[2] + y * (_SIN_C[3] + y * (_SIN_C[4]
                    + y * _SIN_C[5]))))))
        r[1] = 1.0 + y * (_COS_C[0] + y * (_COS_C[1] + y * (_COS_C[2] + y * (_COS_C[3] + y * (_COS_C[4]
                    + y * (_COS_C[5] + y * _COS_C[6]))))))
    else:
        r = vec2f64([ti.sin(x), ti.cos(x)])
    return r


@ti.func
def sincos_turns(t: ti.f64) -> vec2f64:
    """(sin 2πt, cos 2πt) without libm, as reference.elementary.sincos_turns: t = k/4 + r with k = round(4t)
    (r exact, |r| <= 1/8), x = 2πr, Taylor polynomials to x¹⁷ and x¹⁸ (error < 1e-19 relative), quadrant k mod 4."""
    k = ti.round(4.0 * t)
    x = TWO_PI * (t - 0.25 * k)
    y = x * x
    sn = x * (1.0 + y * (_SIN_L[0] + y * (_SIN_L[1] + y * (_SIN_L[2] + y * (_SIN_L[3] + y * (_SIN_L[4] + y * (_SIN_L[5]
              + y * (_SIN_L[6] + y * _SIN_L[7]))))))))
    cs = 1.0 + y * (_COS_L[0] + y * (_COS_L[1] + y * (_COS_L[2] + y * (_COS_L[3] + y * (_COS_L[4] + y * (_COS_L[5]
              + y * (_COS_L[6] + y * (_COS_L[7] + y * _COS_L[8]))))))))
    q = ti.cast(k - 4.0 * ti.floor(0.25 * k), ti.i32)       # k mod 4
    r = vec2f64([sn, cs])
    if q == 1:
        r = vec2f64([cs, -sn])
    elif q == 2:
        r = vec2f64([-sn, -cs])
    elif q == 3:
        r = vec2f64([-cs, sn])
    return r


@ti.func
def hermite_guess(lo: ti.f64, hi: ti.f64, flo: ti.f64, dlo: ti.f64, slo: ti.f64, fhi: ti.f64, dhi: ti.f64,
                  shi: ti.f64) -> ti.f64:
    """Start of the root search on [lo, hi], f(lo)·f(hi) < 0: the inverse quintic Hermite interpolant of x(f) at
    f = 0 from the end values, slopes and curvatures (f, f', f'') (reference.elementary.hermite_guess).

    x(f) has x' = 1/f', x'' = −f''/f'³ at both ends; with L = fhi − flo, u = −flo/L: X(u) = Σ a_j u^j,
    a0 = lo, a1 = L x'(lo), a2 = L² x''(lo)/2 and, with A = hi − a0 − a1 − a2, B = L x'(hi) − a1 − 2a2,
    C = L² x''(hi) − 2a2: a3 = 10A − 4B + C/2, a4 = −15A + 7B − C, a5 = 6A − 3B + C/2 (error ~ x⁽⁶⁾ L⁶/46080).
    No iteration; where X(u) is not strictly inside the bracket (f' ~ 0 at an end: a graze) the secant point,
    else the midpoint. A guess only: the safeguarded Newton that follows decides.
    """
    x0 = 0.5 * (lo + hi)
    if flo != fhi:
        L = fhi - flo
        u = -flo / L
        xs = lo + u * (hi - lo)               # secant
        if xs > ti.min(lo, hi) and xs < ti.max(lo, hi):
            x0 = xs
        if dlo != 0.0 and dhi != 0.0:
            ilo = 1.0 / dlo
            ihi = 1.0 / dhi
            a1 = L * ilo
            a2 = -0.5 * L * L * slo * ilo * ilo * ilo
            A = hi - lo - a1 - a2
            B = L * ihi - a1 - 2.0 * a2
            C = -L * L * shi * ihi * ihi * ihi - 2.0 * a2
            a3 = 10.0 * A - 4.0 * B + 0.5 * C
            a4 = -15.0 * A + 7.0 * B - C
            a5 = 6.0 * A - 3.0 * B + 0.5 * C
            xh = lo + u * (a1 + u * (a2 + u * (a3 + u * (a4 + u * a5))))
            if xh > ti.min(lo, hi) and xh < ti.max(lo, hi):
                x0 = xh
    return x0
