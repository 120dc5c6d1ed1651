"""Crossing counts of Monte Carlo paths through the contact boundaries Θ = ±β, started from samples of
a PDF on the grid: the independent check of the impact rates that PI gives as a probability flux.
"""
from __future__ import annotations

import math

import numpy as np

from taichi_gear.density.pathint import steps_per_period
from taichi_gear.dynamics.flowmap import flow_events
from taichi_gear.params import GearParams, ParamError


def sample_pdf(pdf, grid, n: int, rng):
    """``n`` states drawn from the node values ``pdf`` (Nθ, NΦ) (negative values clipped): a cell by its mass,
    then uniformly inside the cell. Returns (theta (n,), phi (n,))."""
    w = np.clip(np.asarray(pdf, dtype=float), 0, None).ravel()
    if not w.sum() > 0:
        raise ParamError("sample_pdf: the PDF has no positive mass")
    idx = rng.choice(w.size, size=int(n), p=w / w.sum())
    i, j = np.unravel_index(idx, grid.shape)
    th = grid.theta[i] + (rng.random(n) - 0.5) * grid.dtheta
    ph = grid.phi[j] + (rng.random(n) - 0.5) * grid.dphi
    return th, ph


def mc_crossing_rates(p: GearParams, theta, phi, *, dt: float, periods: int, rng, engine="taichi",
                      burn_in: int = 0) -> dict:
    """Entries per period into Θ > β and Θ < −β of Monte Carlo paths from the given phase-0 states.

    The paths take the exact-flow RKM step of eq. (16) (``flowmap.flow_events``: the deterministic flow over Δt
    with every entry into contact counted) followed by Φ += λ√Δt Z: ``burn_in`` whole periods uncounted, then
    ``periods`` counted. For states sampled from a periodic stationary PDF the expected count per period is the
    probability flux across ±β of that PDF (``analysis.impact_rates`` of its period average), which this measures
    independently.

    Returns dict(upper, lower, upper_se, lower_se (standard errors over paths), mass_upper, mass_lower (fractions
    of the paths in each contact, averaged over the K counted phases of every counted period), paths, periods,
    burn_in, dt, steps, theta_end, phi_end).
    """

    K = steps_per_period(dt)
    dt = 1.0 / K
    th = np.array(theta, dtype=float)
    ph = np.array(phi, dtype=float)
    n = th.size
    cp = np.zeros(n)
    cm = np.zeros(n)
    occ = np.zeros(2)
    sd = p.lam * math.sqrt(dt)
    n0 = int(burn_in) * K
    for s in range(n0 + int(periods) * K):
        th, ph, a, b = flow_events(th, ph, (s % K) * dt, dt, p, engine=engine)
        if s >= n0:
            cp += a
            cm += b
        if sd > 0:
            ph = ph + sd * rng.standard_normal(n)
        if s >= n0:
            occ += (np.mean(th > p.beta), np.mean(th < -p.beta))
    T = float(periods)
    up, lo = cp / T, cm / T
    occ /= max(int(periods) * K, 1)
    return dict(upper=float(up.mean()), lower=float(lo.mean()), upper_se=float(up.std(ddof=1) / math.sqrt(n)),
                lower_se=float(lo.std(ddof=1) / math.sqrt(n)), mass_upper=float(occ[0]), mass_lower=float(occ[1]),
                paths=int(n), periods=int(periods), burn_in=int(burn_in), dt=dt, steps=n0 + int(periods) * K,
                theta_end=th, phi_end=ph)
