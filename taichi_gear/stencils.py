"""Interpolation of node values between grids (numpy): the cubic B-spline and bilinear stencils of the PI step.

The PI step reads p_old at the pre-images of the nodes (eqs. 12 and 17) by bilinear ('linear') or prefiltered
cubic B-spline ('bspline') interpolation with zero padding outside the grid box. The same interpolation carries
a PDF from one grid onto another (``prolong``): the coarse solve of an error estimate onto the fine grid, a
coarse fixed point as the warm start of a fine one. The Taichi kernels (``kernels/pi.py``) implement the same
stencils; the numpy twin ``reference/pi.py`` uses the functions here.

Index coordinates: a point x on an axis with lower edge ``lo`` and cell width ``h`` has the fractional node
index ``u = (x − lo)/h − 1/2`` (node i sits at u = i); the box is ``−1/2 <= u <= n − 1/2``.
"""
from __future__ import annotations

import numpy as np
from scipy.linalg import solve_banded

from taichi_gear.numerics import INTERPS, INVALID

__all__ = ["index_coord", "stencil", "bspline_coefficients", "interpolate", "prolong"]


def index_coord(x, lo, h):
    """Fractional node index ``u = (x − lo)/h − 1/2`` of coordinates ``x`` (node i at u = i)."""
    return (np.asarray(x, dtype=np.float64) - lo) / h - 0.5


def stencil(u, n, interp):
    """Separable 1-D interpolation stencil at fractional indices ``u``.

    Parameters
    ----------
    u : array, any shape
        Fractional node indices (see ``index_coord``).
    n : int
        Number of nodes on the axis.
    interp : {'linear', 'bspline'}

    Returns
    -------
    base : int64 array, shape of u
        Index of the first stencil node; ``INVALID`` where u is outside the box [−1/2, n − 1/2].
    w : float array, shape u.shape + (S,)
        Weights of nodes base .. base + S − 1 (S = 2 linear, 4 cubic B-spline); zero where invalid.
    """
    u = np.asarray(u, dtype=np.float64)
    valid = (u >= -0.5) & (u <= n - 0.5)
    uc = np.where(valid, u, 0.0)
    f = np.floor(uc)
    t = uc - f
    if interp == "linear":
        base = f.astype(np.int64)
        w = np.stack([1.0 - t, t], axis=-1)
    elif interp == "bspline":
        base = f.astype(np.int64) - 1
        s = 1.0 - t
        w = np.stack([s * s * s / 6.0,
                      ((3.0 * t - 6.0) * t * t + 4.0) / 6.0,
                      (((-3.0 * t + 3.0) * t + 3.0) * t + 1.0) / 6.0,
                      t * t * t / 6.0], axis=-1)
    else:
        raise ValueError(f"interp {interp!r}; allowed: {', '.join(INTERPS)}")
    base = np.where(valid, base, INVALID)
    w = np.where(valid[..., None], w, 0.0)
    return base, w


def _banded_141(n):
    """(1/6)·tridiag(1, 4, 1) of size n in solve_banded's (1, 1) layout."""
    ab = np.empty((3, n))
    ab[0, :] = 1.0 / 6.0
    ab[1, :] = 4.0 / 6.0
    ab[2, :] = 1.0 / 6.0
    return ab


def bspline_coefficients(p):
    """Cubic B-spline coefficients c of node values p with zero padding (c = 0 outside the grid).

    Solves (c[i−1] + 4 c[i] + c[i+1]) / 6 = p[i] along axis 0, then along axis 1, with c[−1] = c[n] = 0,
    so that the spline s(u) = Σ c[i] β3(u − i) interpolates p at every node.

    Parameters
    ----------
    p : (Nθ, NΦ) array

    Returns
    -------
    c : (Nθ, NΦ) array
    """
    p = np.asarray(p, dtype=np.float64)
    c = solve_banded((1, 1), _banded_141(p.shape[0]), p)
    c = solve_banded((1, 1), _banded_141(p.shape[1]), c.T).T
    return np.ascontiguousarray(c)


def interpolate(src, ut, up, interp):
    """Interpolate at fractional indices (ut, up); zero outside the box and zero padding.

    Parameters
    ----------
    src : (Nθ, NΦ) array
        Node values p ('linear') or B-spline coefficients ``bspline_coefficients(p)`` ('bspline').
    ut, up : arrays of one shape
        Fractional node indices in Θ and Φ.
    interp : {'linear', 'bspline'}

    Returns
    -------
    values : array, shape of ut
    """
    nth, nph = src.shape
    bt, wt = stencil(ut, nth, interp)
    bp, wp = stencil(up, nph, interp)
    valid = (bt != INVALID) & (bp != INVALID)
    S = wt.shape[-1]
    out = np.zeros(np.shape(ut))
    for a in range(S):
        ia = bt + a
        oka = valid & (ia >= 0) & (ia < nth)
        row = np.zeros(np.shape(ut))
        for b in range(S):
            jb = bp + b
            ok = oka & (jb >= 0) & (jb < nph)
            vals = src[np.where(ok, ia, 0), np.where(ok, jb, 0)]
            row += wp[..., b] * np.where(ok, vals, 0.0)
        out += wt[..., a] * row
    return out


def prolong(p, coarse, fine):
    """Cubic B-spline interpolation of node values ``p`` on ``coarse`` at the nodes of ``fine`` (zero outside).

    Parameters
    ----------
    p : (Nθ, NΦ) array on ``coarse``
    coarse, fine : Grid

    Returns
    -------
    (Nθ', NΦ') array on ``fine``
    """
    TH, PH = fine.mesh()
    ut = index_coord(TH, coarse.theta_min, coarse.dtheta)
    up = index_coord(PH, coarse.phi_min, coarse.dphi)
    return interpolate(bspline_coefficients(np.asarray(p, dtype=np.float64)), ut, up, "bspline")
