"""Elementary functions of the closed-form flow, written as the kernels write them (numpy twins of
``taichi_gear.kernels.elementary``; cut-offs and series lengths from ``taichi_gear.numerics``).

* ``phi12``: phi1(z) = (e^z − 1)/z, phi2(z) = (e^z − 1 − z)/z² without cancellation (free-play closed form);
* ``sinh``: sinh y with its Taylor series near 0 (overdamped contact);
* ``exp_small``, ``sincos``: e^x and (sin x, cos x) by Taylor polynomials for the small arguments of a
  sampling interval (|x| < EXP_SERIES, SINCOS_SERIES; numpy's libm beyond), exact to rounding;
* ``sincos_turns``: (sin 2πt, cos 2πt) by quadrant reduction and Taylor polynomials (the forcing phase);
* ``hermite_guess``: the inverse quintic Hermite interpolant of a bracket at f = 0, the start of the crossing Newton;
* ``rtsafe``: safeguarded Newton on a bracket, vectorised, with the control flow of the kernels' root finders
  (``kernels.elementary.safeguarded_step``).
"""
from __future__ import annotations

import math

import numpy as np

from taichi_gear.numerics import (EXP_SERIES, PHI_SERIES, PHI_SMALL, PHI_TERMS, PHI_TERMS_SMALL, PHI_TERMS_TINY,
                                  PHI_TINY, SINCOS_SERIES, SINCOS_TINY, SINH_SERIES)

_SIN_C = [(-1.0) ** j / math.factorial(2 * j + 1) for j in range(1, 7)]   # sin x / x and cos x in powers of x²
_COS_C = [(-1.0) ** j / math.factorial(2 * j) for j in range(1, 8)]
_SIN_L = [(-1.0) ** j / math.factorial(2 * j + 1) for j in range(1, 9)]   # ... to x¹⁷, x¹⁸ (``sincos_turns``)
_COS_L = [(-1.0) ** j / math.factorial(2 * j) for j in range(1, 10)]


def phi12(z):
    """phi1(z) = (e^z − 1)/z and phi2(z) = (e^z − 1 − z)/z², cancellation-free (exact at z = 0).

    |z| < PHI_SERIES: Taylor series of phi2 (PHI_TERMS terms, error < 1e-22; PHI_TERMS_SMALL terms where
    |z| < PHI_SMALL, PHI_TERMS_TINY where |z| < PHI_TINY), phi1 = 1 + z·phi2; otherwise phi1 = (e^z − 1)/z and phi2 = (phi1 − 1)/z.
    """
    z = np.asarray(z, dtype=float)
    small = np.abs(z) < PHI_SERIES
    zs = np.where(small, z, 0.0)
    s2 = np.full(z.shape, 1.0 / math.factorial(PHI_TERMS + 1))
    for k in range(PHI_TERMS, 1, -1):
        s2 = s2 * zs + 1.0 / math.factorial(k)
    for cut, terms in ((PHI_SMALL, PHI_TERMS_SMALL), (PHI_TINY, PHI_TERMS_TINY)):   # shorter where |z| is small
        tiny = np.abs(z) < cut
        if tiny.any():
            s2t = np.full(z.shape, 1.0 / math.factorial(terms + 1))
            for k in range(terms, 1, -1):
                s2t = s2t * zs + 1.0 / math.factorial(k)
            s2 = np.where(tiny, s2t, s2)
    zl = np.where(small, 1.0, z)
    p1 = (np.exp(zl) - 1.0) / zl
    phi1 = np.where(small, 1.0 + zs * s2, p1)
    phi2 = np.where(small, s2, (p1 - 1.0) / zl)
    return phi1, phi2


def sinh(y):
    y = np.asarray(y, dtype=float)
    y2 = y * y
    series = y * (1.0 + y2 / 6.0 * (1.0 + y2 / 20.0 * (1.0 + y2 / 42.0)))
    e = np.exp(y)
    return np.where(np.abs(y) < SINH_SERIES, series, 0.5 * (e - 1.0 / e))


def exp_small(x):
    """e^x; |x| < EXP_SERIES by its Taylor polynomial to x⁶/6! (error < x⁷/7! < 1e-25)."""
    x = np.asarray(x, dtype=float)
    poly = 1.0 + x * (1.0 + x * (0.5 + x * (1.0 / 6.0 + x * (1.0 / 24.0 + x * (1.0 / 120.0 + x / 720.0)))))
    return np.where(np.abs(x) < EXP_SERIES, poly, np.exp(x))


def sincos(x):
    """(sin x, cos x); |x| < SINCOS_SERIES by Taylor polynomials to x¹³ and x¹⁴ (to x⁹, x¹⁰ where
    |x| < SINCOS_TINY; error < 3e-21 relative)."""
    x = np.asarray(x, dtype=float)
    y = x * x
    sp = x * (1.0 + y * (_SIN_C[0] + y * (_SIN_C[1] + y * (_SIN_C[2] + y * (_SIN_C[3] + y * (_SIN_C[4]
              + y * _SIN_C[5]))))))
    cp = 1.0 + y * (_COS_C[0] + y * (_COS_C[1] + y * (_COS_C[2] + y * (_COS_C[3] + y * (_COS_C[4]
              + y * (_COS_C[5] + y * _COS_C[6]))))))
    spt = x * (1.0 + y * (_SIN_C[0] + y * (_SIN_C[1] + y * (_SIN_C[2] + y * _SIN_C[3]))))
    cpt = 1.0 + y * (_COS_C[0] + y * (_COS_C[1] + y * (_COS_C[2] + y * (_COS_C[3] + y * _COS_C[4]))))
    tiny = np.abs(x) < SINCOS_TINY
    sp, cp = np.where(tiny, spt, sp), np.where(tiny, cpt, cp)
    small = np.abs(x) < SINCOS_SERIES
    return np.where(small, sp, np.sin(x)), np.where(small, cp, np.cos(x))


def sincos_turns(t):
    """(sin 2πt, cos 2πt) without libm, as the kernel: t = k/4 + r with k = round(4t) (r exact, |r| <= 1/8),
    x = 2πr, Taylor polynomials to x¹⁷ and x¹⁸ (error < 1e-19 relative), quadrant k mod 4."""
    t = np.asarray(t, dtype=float)
    k = np.round(4.0 * t)
    x = 2.0 * math.pi * (t - 0.25 * k)
    y = x * x
    sn = x * (1.0 + y * (_SIN_L[0] + y * (_SIN_L[1] + y * (_SIN_L[2] + y * (_SIN_L[3] + y * (_SIN_L[4] + y * (_SIN_L[5]
              + y * (_SIN_L[6] + y * _SIN_L[7]))))))))
    cs = 1.0 + y * (_COS_L[0] + y * (_COS_L[1] + y * (_COS_L[2] + y * (_COS_L[3] + y * (_COS_L[4] + y * (_COS_L[5]
              + y * (_COS_L[6] + y * (_COS_L[7] + y * _COS_L[8]))))))))
    q = (k - 4.0 * np.floor(0.25 * k)).astype(np.int64)
    s = np.choose(q, [sn, cs, -sn, -cs])
    c = np.choose(q, [cs, -sn, -cs, sn])
    return s, c


def hermite_guess(lo, hi, flo, dlo, slo, fhi, dhi, shi):
    """Start of the root search on [lo, hi], f(lo)·f(hi) < 0: the inverse quintic Hermite interpolant of x(f) at
    f = 0 from the end values, slopes and curvatures (f, f', f'').

    x(f) has x' = 1/f', x'' = −f''/f'³ at both ends; with L = fhi − flo, u = −flo/L: X(u) = Σ a_j u^j,
    a0 = lo, a1 = L x'(lo), a2 = L² x''(lo)/2 and, with A = hi − a0 − a1 − a2, B = L x'(hi) − a1 − 2a2,
    C = L² x''(hi) − 2a2: a3 = 10A − 4B + C/2, a4 = −15A + 7B − C, a5 = 6A − 3B + C/2 (error ~ x⁽⁶⁾ L⁶/46080).
    No iteration; where X(u) is not strictly inside the bracket (f' ~ 0 at an end: a graze) the secant point,
    else the midpoint. A guess only: the safeguarded Newton that follows decides. Same arithmetic as the kernel.
    """
    lo, hi, flo, dlo, slo, fhi, dhi, shi = np.broadcast_arrays(*(np.asarray(v, dtype=float) for v in
                                                                  (lo, hi, flo, dlo, slo, fhi, dhi, shi)))
    a, b = np.minimum(lo, hi), np.maximum(lo, hi)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        L = fhi - flo
        u = -flo / np.where(L != 0.0, L, 1.0)
        xs = lo + u * (hi - lo)
        ok = (dlo != 0.0) & (dhi != 0.0)
        ilo = 1.0 / np.where(ok, dlo, 1.0)
        ihi = 1.0 / np.where(ok, dhi, 1.0)
        a1 = L * ilo
        a2 = -0.5 * L * L * slo * ilo * ilo * ilo
        A = hi - lo - a1 - a2
        B = L * ihi - a1 - 2.0 * a2
        C = -L * L * shi * ihi * ihi * ihi - 2.0 * a2
        a3 = 10.0 * A - 4.0 * B + 0.5 * C
        a4 = -15.0 * A + 7.0 * B - C
        a5 = 6.0 * A - 3.0 * B + 0.5 * C
        xh = lo + u * (a1 + u * (a2 + u * (a3 + u * (a4 + u * a5))))
    x0 = 0.5 * (lo + hi)
    x0 = np.where((L != 0.0) & (xs > a) & (xs < b), xs, x0)
    return np.where((L != 0.0) & ok & (xh > a) & (xh < b), xh, x0)


def rtsafe(fun, lo, hi, flo, fhi, xtol, maxiter, x0=None, rtol_f=None, dxmax=None):
    """Safeguarded Newton (Numerical Recipes ``rtsafe``), vectorised; f(lo)·f(hi) <= 0.

    ``fun(x) -> (f, f')`` or, with ``rtol_f``, ``(f, f', f'', f''')``. Starts at ``x0`` (default: the
    midpoint); each evaluation narrows the bracket; a Newton step leaving the bracket or not halving it
    becomes a bisection; stops on f = 0, on a step below ``xtol`` (then the error is ~ step², Newton being
    quadratic), with ``rtol_f`` also on a Newton step dx <= ``dxmax`` whose predicted residual
    r = |f''| dx²/2 + |f'''| |dx|³/6 is <= ``rtol_f`` and whose predicted next step r/|f'| is <= ``xtol``, or
    after ``maxiter`` steps. Returns (x, f'(x), evaluated):
    f'(x) by the Taylor polynomial f' + f'' Δ + f''' Δ²/2 from the last evaluated point; evaluated False where
    f(lo) or f(hi) was 0 (nothing evaluated). Same control flow per element as the kernel's scalar version.
    """
    lo = np.asarray(lo, dtype=float)
    hi = np.asarray(hi, dtype=float)
    out = np.where(flo == 0.0, lo, hi)
    done = (flo == 0.0) | (fhi == 0.0)
    evaluated = ~done
    xl = np.where(flo < 0.0, lo, hi)
    xh = np.where(flo < 0.0, hi, lo)
    rts = 0.5 * (lo + hi) if x0 is None else np.asarray(x0, dtype=float).copy()
    dxold = np.abs(hi - lo)
    dx = dxold.copy()
    xe = rts.copy()
    f1 = np.zeros_like(rts)
    f2 = np.zeros_like(rts)
    f3 = np.zeros_like(rts)
    for it in range(maxiter + 1):
        act = ~done
        if not act.any():
            break
        r = fun(rts)
        f, df = r[0], r[1]
        xe = np.where(act, rts, xe)
        f1 = np.where(act, df, f1)
        if rtol_f is not None:
            f2 = np.where(act, r[2], f2)
            f3 = np.where(act, r[3], f3)
        hit = act & (f == 0.0)
        out = np.where(hit, rts, out)
        done = done | hit
        act = act & ~hit
        xl = np.where(act & (f < 0.0), rts, xl)
        xh = np.where(act & (f > 0.0), rts, xh)
        if it == maxiter:
            break
        bis = (((rts - xh) * df - f) * ((rts - xl) * df - f) > 0.0) | (np.abs(2.0 * f) > np.abs(dxold * df))
        dfs = np.where(df == 0.0, 1.0, df)
        dx_new = np.where(bis, 0.5 * (xh - xl), f / dfs)
        rts_new = np.where(bis, xl + dx_new, rts - dx_new)
        dxold = np.where(act, dx, dxold)
        dx = np.where(act, dx_new, dx)
        rts = np.where(act, rts_new, rts)
        adx = np.abs(dx)
        conv = act & (adx <= xtol)
        if rtol_f is not None:
            res = (0.5 * np.abs(f2) + np.abs(f3) * adx / 6.0) * adx * adx
            conv = conv | (act & ~bis & (adx <= dxmax) & (res <= rtol_f) & (res <= xtol * np.abs(f1)))
        done = done | conv
        out = np.where(conv, rts, out)
    out = np.where(done, out, rts)  # not converged in maxiter: last iterate (inside the bracket)
    d = out - xe
    return out, f1 + d * (f2 + 0.5 * d * f3), evaluated
