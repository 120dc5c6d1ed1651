"""Elementary functions of the closed-form flow, written for the crossing search: ``@ti.func`` twins of
``taichi_gear.reference.elementary`` (same series, same cut-offs from ``taichi_gear.numerics``).

* ``_phi12``: phi1(z) = (e^z − 1)/z, phi2(z) = (e^z − 1 − z)/z² without cancellation (free-play closed form);
* ``_sinh``: sinh y with its Taylor series near 0 (overdamped contact);
* ``_exp_small``, ``_sincos``: e^x and (sin x, cos x) by Taylor polynomials for the small arguments of a
  sampling interval (|x| < EXP_SERIES, SINCOS_SERIES; libm beyond), exact to rounding;
* ``_hermite_guess``: root of the quintic Hermite model of f on a bracket, the start of the crossing Newton.

References
----------
Naess, A., Kolnes, F. E., Mo, E. (2007). Stochastic spur gear dynamics by numerical path integration.
Journal of Sound and Vibration 302(4-5), 936-950. Equation, section and figure numbers are the paper's.
"""

import math

import taichi as ti

from taichi_gear.numerics import (EXP_SERIES, HERMITE_ITERS, HERMITE_UTOL, PHI_SERIES, PHI_SMALL, PHI_TERMS,
                                  PHI_TERMS_SMALL, SINCOS_SERIES, SINH_SERIES)

vec2f64 = ti.types.vector(2, ti.f64)
# coefficients 1/k! of the phi2 series, k = 2 .. PHI_TERMS + 1
_INV_FACT = [1.0 / math.factorial(k) for k in range(PHI_TERMS + 2)]
# Taylor coefficients of sin x / x and cos x in x² (reference.elementary._sincos)
_SIN_C = [(-1.0) ** j / math.factorial(2 * j + 1) for j in range(1, 7)]
_COS_C = [(-1.0) ** j / math.factorial(2 * j) for j in range(1, 8)]


@ti.func
def _phi12(z: ti.f64) -> vec2f64:
    """(phi1, phi2) = ((e^z − 1)/z, (e^z − 1 − z)/z²), as reference.elementary._phi12."""
    p1 = 0.0
    p2 = 0.0
    if ti.abs(z) < PHI_SMALL:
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
def _exp_small(x: ti.f64) -> ti.f64:
    """e^x; |x| < EXP_SERIES by its Taylor polynomial to x⁶/6! (error < x⁷/7! < 1e-25), as
    reference.elementary._exp_small."""
    r = 0.0
    if ti.abs(x) < EXP_SERIES:
        r = 1.0 + x * (1.0 + x * (0.5 + x * (1.0 / 6.0 + x * (1.0 / 24.0 + x * (1.0 / 120.0 + x / 720.0)))))
    else:
        r = ti.exp(x)
    return r


@ti.func
def _sincos(x: ti.f64) -> vec2f64:
    """(sin x, cos x); |x| < SINCOS_SERIES by Taylor polynomials to x¹³ and x¹⁴ (error < 3e-21 relative),
    as reference.elementary._sincos (the short steps of the crossing search need no argument reduction)."""
    r = vec2f64([0.0, 0.0])
    if ti.abs(x) < SINCOS_SERIES:
        y = x * x
        r[0] = x * (1.0 + y * (_SIN_C[0] + y * (_SIN_C[1] + y * (_SIN_C[2] + y * (_SIN_C[3] + y * (_SIN_C[4]
                    + y * _SIN_C[5]))))))
        r[1] = 1.0 + y * (_COS_C[0] + y * (_COS_C[1] + y * (_COS_C[2] + y * (_COS_C[3] + y * (_COS_C[4]
                    + y * (_COS_C[5] + y * _COS_C[6]))))))
    else:
        r = vec2f64([ti.sin(x), ti.cos(x)])
    return r


@ti.func
def _hermite_guess(lo: ti.f64, hi: ti.f64, flo: ti.f64, dlo: ti.f64, slo: ti.f64, fhi: ti.f64, dhi: ti.f64,
                   shi: ti.f64) -> ti.f64:
    """Start of the root search on [lo, hi]: the root of the quintic Hermite model of f from the end values,
    slopes and curvatures (f, f', f'') (reference.elementary._hermite_guess).

    With L = hi − lo, u = (x − lo)/L: H(u) = Σ a_j u^j, a0 = flo, a1 = L dlo, a2 = L² slo/2 and, with
    A = fhi − a0 − a1 − a2, B = L dhi − a1 − 2a2, C = L² shi − 2a2: a3 = 10A − 4B + C/2, a4 = −15A + 7B − C,
    a5 = 6A − 3B + C/2 (error ~ f⁽⁶⁾ L⁶/46080). Secant start u = flo/(flo − fhi), then at most HERMITE_ITERS
    Newton steps on H (until a step <= HERMITE_UTOL), bisecting where a step leaves the bracket of H's sign
    change. A guess only: the search that follows is safeguarded.
    """
    L = hi - lo
    a1 = L * dlo
    a2 = 0.5 * L * L * slo
    A = fhi - flo - a1 - a2
    B = L * dhi - a1 - 2.0 * a2
    C = L * L * shi - 2.0 * a2
    a3 = 10.0 * A - 4.0 * B + 0.5 * C
    a4 = -15.0 * A + 7.0 * B - C
    a5 = 6.0 * A - 3.0 * B + 0.5 * C
    ua = 0.0
    ub = 1.0
    u = 0.5
    if flo != fhi:
        u = flo / (flo - fhi)
    if not (u > 0.0 and u < 1.0):
        u = 0.5
    for _ in range(HERMITE_ITERS):
        hv = flo + u * (a1 + u * (a2 + u * (a3 + u * (a4 + u * a5))))
        hd = a1 + u * (2.0 * a2 + u * (3.0 * a3 + u * (4.0 * a4 + u * 5.0 * a5)))
        if hv * flo > 0.0:
            ua = u
        else:
            ub = u
        un = u - hv / hd if hd != 0.0 else 0.5 * (ua + ub)
        if not (un > ua and un < ub):
            un = 0.5 * (ua + ub)
        du = un - u
        u = un
        if ti.abs(du) <= HERMITE_UTOL:
            break
    return lo + u * L
