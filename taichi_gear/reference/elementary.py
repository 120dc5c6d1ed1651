"""Elementary functions of the closed-form flow, written as the kernels write them (numpy twins of
``taichi_gear.kernels.elementary``; cut-offs and series lengths from ``taichi_gear.numerics``).

* ``_phi12``: phi1(z) = (e^z − 1)/z, phi2(z) = (e^z − 1 − z)/z² without cancellation (free-play closed form);
* ``_sinh``: sinh y with its Taylor series near 0 (overdamped contact);
* ``_exp_small``, ``_sincos``: e^x and (sin x, cos x) by Taylor polynomials for the small arguments of a
  sampling interval (|x| < EXP_SERIES, SINCOS_SERIES; numpy's libm beyond), exact to rounding;
* ``_hermite_guess``: root of the quintic Hermite model of f on a bracket, the start of the crossing Newton.
"""
from __future__ import annotations

import math

import numpy as np

from taichi_gear.numerics import (EXP_SERIES, HERMITE_ITERS, HERMITE_UTOL, PHI_SERIES, PHI_SMALL, PHI_TERMS,
                                  PHI_TERMS_SMALL, SINCOS_SERIES, SINH_SERIES)

_SIN_C = [(-1.0) ** j / math.factorial(2 * j + 1) for j in range(1, 7)]   # sin x / x and cos x in powers of x²
_COS_C = [(-1.0) ** j / math.factorial(2 * j) for j in range(1, 8)]


def _phi12(z):
    """phi1(z) = (e^z − 1)/z and phi2(z) = (e^z − 1 − z)/z², cancellation-free (exact at z = 0).

    |z| < PHI_SERIES: Taylor series of phi2 (PHI_TERMS terms, error < 1e-22; PHI_TERMS_SMALL terms where
    |z| < PHI_SMALL), phi1 = 1 + z·phi2; otherwise phi1 = (e^z − 1)/z and phi2 = (phi1 − 1)/z.
    """
    z = np.asarray(z, dtype=float)
    small = np.abs(z) < PHI_SERIES
    zs = np.where(small, z, 0.0)
    s2 = np.full(z.shape, 1.0 / math.factorial(PHI_TERMS + 1))
    for k in range(PHI_TERMS, 1, -1):
        s2 = s2 * zs + 1.0 / math.factorial(k)
    tiny = np.abs(z) < PHI_SMALL
    if tiny.any():
        s2t = np.full(z.shape, 1.0 / math.factorial(PHI_TERMS_SMALL + 1))
        for k in range(PHI_TERMS_SMALL, 1, -1):
            s2t = s2t * zs + 1.0 / math.factorial(k)
        s2 = np.where(tiny, s2t, s2)
    zl = np.where(small, 1.0, z)
    p1 = (np.exp(zl) - 1.0) / zl
    phi1 = np.where(small, 1.0 + zs * s2, p1)
    phi2 = np.where(small, s2, (p1 - 1.0) / zl)
    return phi1, phi2


def _sinh(y):
    y = np.asarray(y, dtype=float)
    y2 = y * y
    series = y * (1.0 + y2 / 6.0 * (1.0 + y2 / 20.0 * (1.0 + y2 / 42.0)))
    e = np.exp(y)
    return np.where(np.abs(y) < SINH_SERIES, series, 0.5 * (e - 1.0 / e))


def _exp_small(x):
    """e^x; |x| < EXP_SERIES by its Taylor polynomial to x⁶/6! (error < x⁷/7! < 1e-25)."""
    x = np.asarray(x, dtype=float)
    poly = 1.0 + x * (1.0 + x * (0.5 + x * (1.0 / 6.0 + x * (1.0 / 24.0 + x * (1.0 / 120.0 + x / 720.0)))))
    return np.where(np.abs(x) < EXP_SERIES, poly, np.exp(x))


def _sincos(x):
    """(sin x, cos x); |x| < SINCOS_SERIES by Taylor polynomials to x¹³ and x¹⁴ (error < 3e-21 relative)."""
    x = np.asarray(x, dtype=float)
    y = x * x
    sp = x * (1.0 + y * (_SIN_C[0] + y * (_SIN_C[1] + y * (_SIN_C[2] + y * (_SIN_C[3] + y * (_SIN_C[4]
              + y * _SIN_C[5]))))))
    cp = 1.0 + y * (_COS_C[0] + y * (_COS_C[1] + y * (_COS_C[2] + y * (_COS_C[3] + y * (_COS_C[4]
              + y * (_COS_C[5] + y * _COS_C[6]))))))
    small = np.abs(x) < SINCOS_SERIES
    return np.where(small, sp, np.sin(x)), np.where(small, cp, np.cos(x))


def _hermite_guess(lo, hi, flo, dlo, slo, fhi, dhi, shi):
    """Start of the root search on [lo, hi]: root of the quintic Hermite model of f from the end values, slopes
    and curvatures (f, f', f'').

    With L = hi − lo, u = (x − lo)/L: H(u) = Σ a_j u^j, a0 = flo, a1 = L dlo, a2 = L² slo/2 and, with
    A = fhi − a0 − a1 − a2, B = L dhi − a1 − 2a2, C = L² shi − 2a2: a3 = 10A − 4B + C/2, a4 = −15A + 7B − C,
    a5 = 6A − 3B + C/2 (error ~ f⁽⁶⁾ L⁶/46080). Secant start u = flo/(flo − fhi), then at most HERMITE_ITERS
    Newton steps on H (until a step <= HERMITE_UTOL), bisecting where a step leaves the bracket of H's sign
    change. A guess only: the search that follows is safeguarded. Same arithmetic per element as the kernel.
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
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        u = np.where(flo != fhi, flo / np.where(flo != fhi, flo - fhi, 1.0), 0.5)
        u = np.where((u > 0.0) & (u < 1.0), u, 0.5)
        ua = np.zeros_like(u)
        ub = np.ones_like(u)
        go = np.ones(u.shape, dtype=bool)
        for _ in range(HERMITE_ITERS):
            hv = flo + u * (a1 + u * (a2 + u * (a3 + u * (a4 + u * a5))))
            hd = a1 + u * (2.0 * a2 + u * (3.0 * a3 + u * (4.0 * a4 + u * 5.0 * a5)))
            same = hv * flo > 0.0
            ua = np.where(go & same, u, ua)
            ub = np.where(go & ~same, u, ub)
            un = np.where(hd != 0.0, u - hv / np.where(hd != 0.0, hd, 1.0), 0.5 * (ua + ub))
            un = np.where((un > ua) & (un < ub), un, 0.5 * (ua + ub))
            du = un - u
            u = np.where(go, un, u)
            go = go & ~(np.abs(du) <= HERMITE_UTOL)
            if not go.any():
                break
    return lo + u * L
