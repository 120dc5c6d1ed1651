"""Plain-numpy twin of the path-integration step in ``taichi_gear.kernels.pi`` (eqs. 12-18).

One PI step from phase t to t + Δt on a cell-centred grid (``taichi_gear.grid.Grid``):

    q(y)      = exp(δΔt) · p_old(F⁻¹(y))              backward flow of every node over −Δt
    p_new(Θ, Φ) = Σ_k g_k q(Θ, Φ − k hΦ)              Gaussian noise of eq. (18), convolution in Φ

F is the deterministic flow over one step (``reference.flow``: exact piecewise-linear or RK4 with
switch location, Sect. 5.2); its Jacobian is exp(−δΔt), hence the factor exp(δΔt). p_old is read at the
pre-images by bilinear ('linear') or prefiltered cubic B-spline ('bspline') interpolation. Outside the
grid box the PDF is zero: interpolation uses zero padding, and a pre-image outside the box gives 0.

Readable and vectorised, not fast: tests compare the Taichi kernels against it node by node.

Index coordinates: a point x on an axis with lower edge ``lo`` and cell width ``h`` has the fractional
node index ``u = (x − lo)/h − 1/2`` (node i sits at u = i); the box is ``−1/2 <= u <= n − 1/2``.

References
----------
Naess, A., Kolnes, F. E., Mo, E. (2007). Stochastic spur gear dynamics by numerical path integration.
Journal of Sound and Vibration 302(4-5), 936-950. Equation, section and figure numbers are the paper's.
"""
from __future__ import annotations

import numpy as np
from scipy.linalg import solve_banded

__all__ = ["INTERPS", "STENCIL_SIZE", "INVALID", "index_coord", "stencil", "bspline_coefficients",
           "interpolate", "preimages", "forward_outside", "transport", "convolve_phi", "noise_leak",
           "pi_step"]

from taichi_gear.numerics import INTERPS, STENCIL_SIZE  # noqa: E402
from taichi_gear.density.noise import noise_leak  # noqa: E402
from taichi_gear.numerics import INVALID  # noqa: E402  (base index of a pre-image outside the box)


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


def _flow_fn(flow):
    from taichi_gear.reference import flow as rflow
    try:
        return {"exact": rflow.flow_exact, "rk4": rflow.flow_rk4}[flow]
    except KeyError:
        raise ValueError(f"flow {flow!r}; allowed: exact, rk4") from None


def preimages(grid, params, t0, dt, flow="exact"):
    """Pre-images F⁻¹(y) of all nodes: the flow from phase t0 + Δt backward over −Δt.

    Returns
    -------
    theta, phi : (Nθ, NΦ) arrays
    """
    TH, PH = grid.mesh()
    return _flow_fn(flow)(TH, PH, t0 + dt, -dt, params)


def forward_outside(grid, params, t0, dt, flow="exact"):
    """Boolean (Nθ, NΦ): the forward image F(y_j) over [t0, t0 + Δt] of node j lies outside the grid box."""
    TH, PH = grid.mesh()
    th, ph = _flow_fn(flow)(TH, PH, t0, dt, params)
    ut = index_coord(th, grid.theta_min, grid.dtheta)
    up = index_coord(ph, grid.phi_min, grid.dphi)
    inside = (ut >= -0.5) & (ut <= grid.n_theta - 0.5) & (up >= -0.5) & (up <= grid.n_phi - 0.5)
    return ~inside


def transport(p_old, grid, params, t0, dt, interp="bspline", flow="exact"):
    """Deterministic part of the step: q = exp(δΔt) p_old(F⁻¹(y)) on the nodes, shape (Nθ, NΦ)."""
    src = bspline_coefficients(p_old) if interp == "bspline" else np.asarray(p_old, dtype=np.float64)
    th, ph = preimages(grid, params, t0, dt, flow)
    ut = index_coord(th, grid.theta_min, grid.dtheta)
    up = index_coord(ph, grid.phi_min, grid.dphi)
    return np.exp(params.delta * dt) * interpolate(src, ut, up, interp)


def convolve_phi(q, g):
    """p[i, j] = Σ_k g[k + K] q[i, j − k], k = −K..K, with zero padding in Φ (eq. 18 on the grid).

    Parameters
    ----------
    q : (Nθ, NΦ) array
    g : (2K + 1,) weights
    """
    q = np.asarray(q, dtype=np.float64)
    K = (len(g) - 1) // 2
    n = q.shape[1]
    out = np.zeros_like(q)
    for k in range(-K, K + 1):
        lo, hi = max(0, k), min(n, n + k)        # destination columns j with 0 <= j - k < n
        if hi > lo:
            out[:, lo:hi] += g[k + K] * q[:, lo - k:hi - k]
    return out


def pi_step(p_old, grid, params, t0, dt, g, interp="bspline", flow="exact", clip_negative=False):
    """One PI step (eqs. 12-18) and its bookkeeping.

    Parameters
    ----------
    p_old : (Nθ, NΦ) array, PDF at phase t0
    grid : Grid
    params : GearParams
    t0, dt : float, phase and step (Δt > 0)
    g : (2K + 1,) noise weights (``taichi_gear.density.pathint.noise_weights``)
    interp, flow : str
    clip_negative : bool
        Zero the negative values of the result (the mass this adds is reported).

    Returns
    -------
    p_new : (Nθ, NΦ) array, PDF at phase t0 + Δt
    stats : dict
        mass (after the step), out_transport (node mass whose forward image leaves the box),
        out_noise (mass the noise carries over the Φ edges), min_value, neg_mass (>= 0, before clipping),
        clip_added (mass added by clipping).
    """
    area = grid.cell_area
    q = transport(p_old, grid, params, t0, dt, interp, flow)
    p_new = convolve_phi(q, g)
    out_t = float(np.sum(np.asarray(p_old)[forward_outside(grid, params, t0, dt, flow)]) * area)
    out_n = float(np.sum(q * noise_leak(grid.n_phi, g)[None, :]) * area)
    neg = float(np.sum(np.maximum(-p_new, 0.0)) * area)
    mn = float(p_new.min())
    if clip_negative:
        p_new = np.maximum(p_new, 0.0)
    stats = dict(mass=float(p_new.sum() * area), out_transport=out_t, out_noise=out_n,
                 min_value=mn, neg_mass=neg, clip_added=neg if clip_negative else 0.0)
    return p_new, stats
