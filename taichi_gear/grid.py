"""Uniform (Θ, Φ) grid shared by path integration, Monte Carlo histograms and analysis.

Nodes are cell centres: ``theta[i] = a + (i + 1/2) hθ`` with ``hθ = (b − a)/Nθ``; a PDF is stored as
node values ``pdf[i, j]`` and its mass is ``Σ pdf hθ hΦ``. A Monte Carlo histogram uses the same
cells, so PI and MC results compare node by node.

Default ranges (``default_grid``) follow the scales of the model:
* Φ: half-width ``max(PHI_ORBIT_FACTOR · v_orbit + ε/(2π), PHI_SIGMAS · σΦ)``, where
  ``v_orbit = sqrt(2 · 4πδ · 2β)`` is the speed gained by the mean torque 4πδ over the whole free play
  (the impact speed of the P(m, 1, 1)-like orbits), ``ε/(2π)`` the velocity amplitude of the forcing,
  and σΦ = λ/sqrt(2δ) the noise spread of the exact ε = 0 PDF.
* Θ: the free play ``[−β, β]`` plus a contact margin ``max(Φmax/ω, THETA_SIGMAS · σΘ)`` on each side:
  a path entering contact at speed Φmax penetrates by at most Φmax/ω, ω = sqrt(2κ).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from taichi_gear.params import GearParams, ParamError

__all__ = ["Grid", "default_grid", "parse_grid", "parse_range", "MIN_CELLS"]

PHI_ORBIT_FACTOR = 1.75   # margin on the orbit speed scale: the stable P(1,1,1) orbit of Table 1 reaches 1.55 v_orbit
PHI_SIGMAS = 6.0          # noise standard deviations kept in Φ
THETA_SIGMAS = 6.0        # contact standard deviations kept beyond ±β
MIN_CELLS = 8             # fewest cells per axis (the cubic stencil needs 4)
MAX_NODES = 2**27         # ~1e8 nodes: beyond this a single f64 field is > 1 GB


@dataclass(frozen=True, kw_only=True)
class Grid:
    """Uniform cell-centred grid. ``theta``/``phi`` are the node coordinates, shapes (Nθ,), (NΦ,)."""

    theta_min: float
    theta_max: float
    n_theta: int
    phi_min: float
    phi_max: float
    n_phi: int

    def __post_init__(self):
        for ax, lo, hi, n in (("theta", self.theta_min, self.theta_max, self.n_theta),
                              ("phi", self.phi_min, self.phi_max, self.n_phi)):
            if not (math.isfinite(lo) and math.isfinite(hi)) or not hi > lo:
                raise ParamError(f"{ax}-range [{lo}, {hi}] is empty or inverted; allowed: A < B, finite")
            if int(n) != n or n < MIN_CELLS:
                raise ParamError(f"grid size n_{ax} = {n} is too small; allowed: integer >= {MIN_CELLS}")
        if self.n_theta * self.n_phi > MAX_NODES:
            raise ParamError(f"grid {self.n_theta}x{self.n_phi} has too many nodes; allowed: at most {MAX_NODES}")

    @property
    def shape(self):
        return (int(self.n_theta), int(self.n_phi))

    @property
    def dtheta(self) -> float:
        return (self.theta_max - self.theta_min) / self.n_theta

    @property
    def dphi(self) -> float:
        return (self.phi_max - self.phi_min) / self.n_phi

    @property
    def cell_area(self) -> float:
        return self.dtheta * self.dphi

    @property
    def theta(self) -> np.ndarray:
        return self.theta_min + (np.arange(self.n_theta) + 0.5) * self.dtheta

    @property
    def phi(self) -> np.ndarray:
        return self.phi_min + (np.arange(self.n_phi) + 0.5) * self.dphi

    def mesh(self):
        """(Θ, Φ) node coordinates as two (Nθ, NΦ) arrays (indexing 'ij')."""
        return np.meshgrid(self.theta, self.phi, indexing="ij")

    def mass(self, pdf) -> float:
        return float(np.sum(pdf, dtype=np.float64) * self.cell_area)

    def to_dict(self) -> dict:
        return dict(theta_min=self.theta_min, theta_max=self.theta_max, n_theta=int(self.n_theta),
                    phi_min=self.phi_min, phi_max=self.phi_max, n_phi=int(self.n_phi))

    @classmethod
    def from_dict(cls, d) -> "Grid":
        return cls(**{k: d[k] for k in ("theta_min", "theta_max", "n_theta", "phi_min", "phi_max", "n_phi")})


def default_ranges(p: GearParams):
    """(theta_range, phi_range) from the model scales; see the module docstring."""
    v_orbit = math.sqrt(2 * 4 * math.pi * p.delta * 2 * p.beta)
    sig_phi = p.sigma_phi if math.isfinite(p.sigma_phi) else 0.0
    phimax = max(PHI_ORBIT_FACTOR * v_orbit + p.eps / (2 * math.pi), PHI_SIGMAS * sig_phi)
    if phimax <= 0:
        phimax = 1e-3
    margin = max(phimax / p.omega, THETA_SIGMAS * sig_phi / p.omega)
    return (-p.beta - margin, p.beta + margin), (-phimax, phimax)


def default_grid(p: GearParams, shape=(256, 128), theta_range=None, phi_range=None) -> Grid:
    """Grid with the default ranges of ``p`` where a range is not given."""
    tr, pr = default_ranges(p)
    tr = theta_range or tr
    pr = phi_range or pr
    return Grid(theta_min=float(tr[0]), theta_max=float(tr[1]), n_theta=int(shape[0]),
                phi_min=float(pr[0]), phi_max=float(pr[1]), n_phi=int(shape[1]))


def parse_grid(text: str):
    """'NTHxNPHI' -> (nθ, nΦ); a bad string names --grid and the allowed form."""
    try:
        a, b = text.lower().split("x")
        shape = (int(a), int(b))
    except ValueError:
        raise ParamError(f"`grid` = {text!r} is not of the form NTHxNPHI (e.g. 256x128)") from None
    for n in shape:
        if n < MIN_CELLS:
            raise ParamError(f"`grid` = {text!r}: each size must be an integer >= {MIN_CELLS}")
    return shape


def parse_range(text: str, name: str):
    """'A,B' -> (A, B) with A < B; ``name`` is the option named in the error."""
    try:
        a, b = (float(x) for x in text.split(","))
    except ValueError:
        raise ParamError(f"{name} {text!r} is not of the form A,B (two numbers)") from None
    if not (math.isfinite(a) and math.isfinite(b)) or not b > a:
        raise ParamError(f"{name} {text!r} is empty or inverted; allowed: A < B, finite")
    return (a, b)
