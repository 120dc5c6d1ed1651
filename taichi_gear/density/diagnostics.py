"""Diagnostics of the PI operator: noise resolution and the numerical diffusion of the interpolation.

The noise of eq. (18) injects λ²Δt/2 of energy H = Φ²/2 + V(Θ) per step (V from ``model.potential``).
Interpolating the PDF at the pre-images smears it and injects energy as well. ``numerical_diffusion``
MEASURES that on the actual flow and PDF: with node masses m_j = p_j hθhΦ, it compares the moments of
the interpolated transport q = exp(δΔt) p(F⁻¹(y)) (no noise) with those of the exact push-forward
Σ m_j δ(y − F(y_j)) of the node masses (nodes whose image leaves the grid are left out of both):

    r = (E_q[H] − E_push[H]) / (λ²Δt/2)

r ≪ 1 means the interpolation's diffusion is small against the physical one. For bilinear interpolation
the expected value is ``predicted_r_bilinear``: averaged over the sub-cell position of the pre-images,
linear interpolation adds the variance h²/6 per axis and step, hence the energy hΦ²/12 + κ hθ² P_c/6
(P_c: mass in contact, where V = κ(|Θ| − β)²); with n cells per σ on both axes this is
r ≈ (1 + P_c)/(12 n² δΔt), the rule r ≈ 0.13/(n²δΔt) at P_c ≈ 0.58.

References
----------
Naess, A., Kolnes, F. E., Mo, E. (2007). Stochastic spur gear dynamics by numerical path integration.
Journal of Sound and Vibration 302(4-5), 936-950. Equation, section and figure numbers are the paper's.
"""
from __future__ import annotations

import math
import warnings

import numpy as np

from taichi_gear.model import potential

__all__ = ["R_WARN", "noise_width_cells", "energy", "numerical_diffusion", "predicted_r_bilinear",
           "contact_mass", "side_leaks", "exit_sides", "SIDES"]

SIDES = ("theta_lo", "theta_hi", "phi")

R_WARN = 0.1   # r above this: "numerical diffusion not small against the physical one"


def noise_width_cells(params, grid, dt) -> float:
    """Standard deviation of the noise of one step in Φ cells, λ√Δt / hΦ."""
    return params.lam * math.sqrt(dt) / grid.dphi


def energy(theta, phi, params):
    """H = Φ²/2 + V(Θ), the energy of the ε = 0 dynamics (any matching shapes)."""
    return 0.5 * np.asarray(phi) ** 2 + potential(theta, params)


def contact_mass(pdf, grid, params) -> float:
    """Fraction of the mass of pdf (Nθ, NΦ) in contact, |Θ| > β."""
    w = np.clip(pdf, 0, None).sum(axis=1)
    tot = w.sum()
    return float(w[np.abs(grid.theta) > params.beta].sum() / tot) if tot > 0 else 0.0


def predicted_r_bilinear(params, grid, dt, pdf) -> float:
    """Expected r of bilinear interpolation: (hΦ²/12 + κ hθ² P_c/6) / (λ²Δt/2); inf for λ = 0."""
    inj = (grid.dphi**2 / 12.0 + params.kappa * grid.dtheta**2 * contact_mass(pdf, grid, params) / 6.0)
    phys = 0.5 * params.lam**2 * dt
    return inj / phys if phys > 0 else math.inf


def numerical_diffusion(op, pdf, k: int = 0, warn: bool = True) -> dict:
    """Measure the numerical diffusion of one transport step k of ``op`` (a ``PIOperator``) on ``pdf``.

    Parameters
    ----------
    op : PIOperator
    pdf : (Nθ, NΦ) array
    k : int, the step of the period (phase k·Δt → (k + 1)·Δt)
    warn : bool
        ``warnings.warn`` when r > R_WARN.

    Returns
    -------
    dict
        r (energy excess over λ²Δt/2; inf/nan for λ = 0), excess_H, excess_phi2 (excess of E[Φ²]),
        excess_theta2 (of E[Θ²]), excess_phi2_rel / excess_theta2_rel (over λ²Δt resp. over the
        Θ-variance the noise drives per step, λ²Δt/(2κ)), physical = λ²Δt/2, r_pred_bilinear, warn.
    """
    grid, p = op.grid, op.params
    pdf = np.asarray(pdf, dtype=np.float64)
    TH, PH = grid.mesh()
    fth, fph = op.forward_images(k)
    inside = ((fth >= grid.theta_min) & (fth <= grid.theta_max) & (fph >= grid.phi_min) & (fph <= grid.phi_max))
    m = np.where(inside, pdf, 0.0)
    q = op.transport(pdf, k)
    sm, sq = m.sum(), q.sum()
    if not (sm > 0 and sq > 0):
        return dict(r=float("nan"), warn=False, note="no mass")

    def moments(w, th, ph, tot):
        return (float(np.sum(w * energy(th, ph, p)) / tot), float(np.sum(w * ph**2) / tot),
                float(np.sum(w * th**2) / tot))
    e_push = moments(m, fth, fph, sm)
    e_q = moments(q, TH, PH, sq)
    ex = [a - b for a, b in zip(e_q, e_push)]
    phys = 0.5 * p.lam**2 * op.dt
    r = ex[0] / phys if phys > 0 else (math.inf if ex[0] > 0 else float("nan"))
    out = dict(r=float(r), excess_H=ex[0], excess_phi2=ex[1], excess_theta2=ex[2], physical=phys,
               excess_phi2_rel=ex[1] / (2 * phys) if phys > 0 else float("nan"),
               excess_theta2_rel=ex[2] * 2 * p.kappa / (2 * phys) if phys > 0 else float("nan"),
               r_pred_bilinear=predicted_r_bilinear(p, grid, op.dt, pdf), k=int(k),
               noise_width_cells=noise_width_cells(p, grid, op.dt),
               warn=bool(phys > 0 and r > R_WARN))
    if warn and out["warn"]:
        warnings.warn(f"numerical diffusion not small against the physical one: r = {r:.3g} > R_WARN = {R_WARN}",
                      RuntimeWarning, stacklevel=2)
    return out


def exit_sides(fth, fph, grid) -> dict:
    """Boolean masks of the forward images (fth, fph) that leave ``grid``, by the side they leave through: below
    θ_min, above θ_max, or (inside the Θ range) beyond a Φ edge."""
    lo, hi = fth < grid.theta_min, fth > grid.theta_max
    ph = ~(lo | hi) & ((fph < grid.phi_min) | (fph > grid.phi_max))
    return dict(theta_lo=lo, theta_hi=hi, phi=ph)


def side_leaks(op, before) -> dict:
    """Mass carried out of the box per period through each side, as a fraction of the mass (``SIDES``).

    The box of a PI solve absorbs: a node whose forward image F(y) over a step leaves the grid loses its mass.
    ``before`` holds the K PDFs at the start of the K steps of one period (phase k·Δt, k = 0..K−1); the mass of
    the nodes whose image leaves through a side, over the mass, is summed over the period. The total is the
    transport part of a stationary solve's ``leak_per_period`` (the noise over the Φ edges is a tail of it).
    """
    out = dict.fromkeys(SIDES, 0.0)
    for k, q in enumerate(before):
        q = np.clip(np.asarray(q, dtype=np.float64), 0.0, None)
        tot = q.sum()
        if not tot > 0:
            continue
        fth, fph = op.forward_images(k)
        for side, mask in exit_sides(fth, fph, op.grid).items():
            out[side] += float(q[mask].sum() / tot)
    return out
