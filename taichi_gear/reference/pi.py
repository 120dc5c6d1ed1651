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

# the numerics floor only: the shared constants, the noise weights' edge leak and the interpolation stencils
# (numerics, noise, stencils); never kernels/ nor the stages (density/, ensemble/)
from taichi_gear.noise import noise_leak
from taichi_gear.numerics import INTERPS, INVALID, STENCIL_SIZE  # noqa: F401  (INVALID: a pre-image outside the box)
from taichi_gear.reference import flow as rflow
from taichi_gear.reference import rk4 as rrk4
from taichi_gear.stencils import bspline_coefficients, index_coord, interpolate, stencil  # noqa: F401

__all__ = ["INTERPS", "STENCIL_SIZE", "INVALID", "index_coord", "stencil", "bspline_coefficients",
           "interpolate", "preimages", "forward_outside", "transport", "convolve_phi", "noise_leak",
           "pi_step"]


def _flow_fn(flow):
    try:
        return {"exact": rflow.flow_exact, "rk4": rrk4.flow_rk4}[flow]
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
    g : (2K + 1,) noise weights (``taichi_gear.noise.noise_weights``)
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
