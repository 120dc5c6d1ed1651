"""The gear model in plain numpy: backlash B (eq. 3) and drift g (eqs. 10, 14).

State y = (Θ, Φ); ``g(y, t) = (Φ, 4πδ − δΦ − 2κB(Θ) + ε cos 2πt)`` and the noise enters Φ only,
``b = (0, λ)`` (eq. 14). Also the exact stationary PDF for ε = 0 (Boltzmann form of the
Fokker-Planck equation with additive noise on Φ and linear damping).

References
----------
Naess, A., Kolnes, F. E., Mo, E. (2007). Stochastic spur gear dynamics by numerical path integration.
Journal of Sound and Vibration 302(4-5), 936-950. Equation, section and figure numbers are the paper's.
"""
from __future__ import annotations

import numpy as np

from taichi_gear.params import GearParams

__all__ = ["backlash", "stiffness", "drift", "region", "potential", "exact_stationary_pdf", "FREE", "UPPER", "LOWER"]

from taichi_gear.numerics import FREE, LOWER, UPPER  # noqa: F401  (region codes)


def backlash(y, beta):
    """Dead-zone backlash function B(y) of eq. (3): y − β above β, y + β below −β, 0 between."""
    y = np.asarray(y, dtype=float)
    return np.where(y > beta, y - beta, np.where(y < -beta, y + beta, 0.0))


def region(theta, beta):
    """Region code of Θ: UPPER (+1) for Θ > β, LOWER (−1) for Θ < −β, FREE (0) otherwise."""
    theta = np.asarray(theta, dtype=float)
    return np.where(theta > beta, UPPER, np.where(theta < -beta, LOWER, FREE)).astype(np.int8)


def stiffness(t, p: GearParams):
    """Mesh stiffness κ(t) = κ (1 + a cos(2πt + ψ)) (a = ``kappa_amp``, ψ = ``kappa_phase``; a = 0: κ)."""
    return p.kappa * (1.0 + p.kappa_amp * np.cos(2 * np.pi * np.asarray(t, dtype=float) + p.kappa_phase))


def drift(theta, phi, t, p: GearParams):
    """Drift g(Θ, Φ, t) of eq. (14), with the mesh stiffness κ(t) of ``stiffness``; returns (dΘ/dt, dΦ/dt)."""
    theta = np.asarray(theta, dtype=float)
    phi = np.asarray(phi, dtype=float)
    dphi = 4 * np.pi * p.delta - p.delta * phi - 2 * stiffness(t, p) * backlash(theta, p.beta) + p.eps * np.cos(2 * np.pi * t)
    return phi, dphi


def potential(theta, p: GearParams):
    """Potential V(Θ) = κ·max(|Θ|−β, 0)² − 4πδΘ of the ε = 0 dynamics (dV/dΘ = 2κB − 4πδ)."""
    theta = np.asarray(theta, dtype=float)
    pen = np.maximum(np.abs(theta) - p.beta, 0.0)
    return p.kappa * pen**2 - 4 * np.pi * p.delta * theta


def exact_stationary_pdf(theta, phi, p: GearParams, normalise_on_grid: bool = True):
    """Exact stationary PDF for ε = 0: p ∝ exp(−(2δ/λ²)(Φ²/2 + V(Θ))), on the grid theta × phi.

    Parameters
    ----------
    theta, phi : 1-D arrays, uniform grids
    normalise_on_grid : bool
        Normalise so that Σ p ΔΘ ΔΦ = 1 on the given grid (as the L1 metric requires).

    Returns
    -------
    pdf : (len(theta), len(phi)) array
    """
    if p.forced:
        raise ValueError("the exact stationary PDF exists for eps = 0 and kappa_amp = 0 only")
    if p.delta <= 0 or p.lam <= 0:
        raise ValueError("the exact stationary PDF needs delta > 0 and lam > 0")
    theta = np.asarray(theta, dtype=float)
    phi = np.asarray(phi, dtype=float)
    a = 2 * p.delta / p.lam**2
    e = 0.5 * phi[None, :] ** 2 + potential(theta, p)[:, None]
    logp = -a * (e - e.min())
    pdf = np.exp(logp)
    if normalise_on_grid:
        dth = theta[1] - theta[0]
        dph = phi[1] - phi[0]
        pdf /= pdf.sum() * dth * dph
    return pdf
