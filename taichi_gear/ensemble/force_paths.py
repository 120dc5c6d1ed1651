"""Monte Carlo paths of the mesh force F(t) = 2κ(t)B(Θ(t)) of eq. (11), kept as time series for fatigue counting.

``run_mc`` keeps histograms and the final states only; rainflow counting (``analysis.fatigue``) needs each path's
force history with its peaks and valleys. Here N paths take the exact-flow step of eq. (16) (``flowmap.flow_events``:
the deterministic flow over Δt, every entry into contact counted exactly) followed by the noise kick
Φ += λ√Δt Z. Between the step ends the path is the deterministic flow; it is drawn as the cubic Hermite curve
through (Θ, Φ = dΘ/dt) at both ends (the kick comes after the end point), sampled S times per step with S chosen
so that one sample spans at most MAX_SAMPLE_ANGLE radians of the fastest contact oscillation √(2κ(1 + a)): a
sampled peak then lies within 1 − cos(MAX_SAMPLE_ANGLE/2) ≈ 3e-4 of the curve's (the counter of
tests/analysis/test_rice.py, there at fixed S).

Only what fatigue and exceedance need is kept, per path: the samples of F that can be reversals (a sample inside a
strictly monotone run is dropped: rainflow counting and level crossings are the same without it), the maximum of F
in each period (a mesh cycle is one forcing period), whether drive-side contact was lost in that period, the
entries into either contact, and F at the gear phases of every period (``runs.gear_phase_steps``) for the
quantiles.

References
----------
Naess, A., Kolnes, F. E., Mo, E. (2007). Stochastic spur gear dynamics by numerical path integration.
Journal of Sound and Vibration 302(4-5), 936-950. Equation numbers are the paper's.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from taichi_gear.dynamics.flowmap import flow_events
from taichi_gear.model import backlash, stiffness
from taichi_gear.params import GearParams, ParamError
from taichi_gear.runs import GEAR_PHASES, gear_phase_steps, steps_per_period, whole_number

__all__ = ["ForcePaths", "force_paths", "hermite_weights", "MAX_SAMPLE_ANGLE", "MIN_SAMPLES"]

MAX_SAMPLE_ANGLE = 0.05   # radians of the fastest contact oscillation per sample of the Hermite curve
MIN_SAMPLES = 2           # samples per step at least (the step's interior is always looked at)


@dataclass(frozen=True)
class ForcePaths:
    """Force histories of N Monte Carlo paths over ``periods`` counted periods (after ``burn_in`` uncounted ones).

    Attributes
    ----------
    reversals : list of N (R_i,) arrays — the samples of F(t) of each path that can be reversals, in time order
    period_max : (N, P) the largest sample of F in each counted period
    contact_lost : (N, P) bool — Θ <= β at some time of the period (at its start, at its end, or an entry into
        Θ > β during it: exact, from the flow's entry counts)
    entries_drive, entries_back : (N,) entries into Θ > β and into Θ < −β over the counted periods (per path)
    gear_forces : (N, P, G) F at the gear phases ``gear_times`` (G,) of every counted period
    theta_end, phi_end : (N,) the final states (phase 0)
    periods, burn_in, dt, samples_per_step, wall_s : the run
    """

    reversals: list
    period_max: np.ndarray
    contact_lost: np.ndarray
    entries_drive: np.ndarray
    entries_back: np.ndarray
    gear_forces: np.ndarray
    gear_times: np.ndarray
    theta_end: np.ndarray
    phi_end: np.ndarray
    periods: int
    burn_in: int
    dt: float
    samples_per_step: int
    wall_s: float

    @property
    def paths(self) -> int:
        return int(self.period_max.shape[0])


def hermite_weights(samples: int) -> np.ndarray:
    """(4, S + 1) weights of the cubic Hermite curve on s = 0, 1/S, ..., 1: Θ(s) = w0 Θ₀ + w1 ΔtΦ₀ + w2 Θ₁ + w3 ΔtΦ₁."""
    s = np.linspace(0.0, 1.0, int(samples) + 1)
    return np.stack([2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s, -2 * s**3 + 3 * s**2, s**3 - s**2])


def _force(theta, t, p):
    return 2.0 * stiffness(t, p) * backlash(theta, p.beta)


def _keep(block):
    """Mask of the samples of ``block`` (N, M) that can be reversals: not strictly inside a monotone run (d_prev·d_next
    > 0), the two ends always kept."""
    d = np.diff(block, axis=1)
    keep = np.ones(block.shape, bool)
    keep[:, 1:-1] = d[:, :-1] * d[:, 1:] <= 0
    return keep


def force_paths(params: GearParams, theta0, phi0, *, dt: float, periods: int, rng, burn_in: int = 0,
                samples_per_step: int | None = None, phases: int = GEAR_PHASES, engine: str = "taichi") -> ForcePaths:
    """Simulate N paths of eq. (11) from the phase-0 states (theta0, phi0) and keep their mesh-force histories.

    Parameters
    ----------
    params : GearParams (κ(t) = κ(1 + a cos(2πt + ψ)) allowed: the flow then steps it by RK4 with switch location)
    theta0, phi0 : (N,) start states at phase 0 (e.g. ``crossings.sample_pdf`` of a stationary PDF)
    dt : step 1/K; periods : counted periods P >= 1; burn_in : uncounted periods first (>= 0)
    rng : numpy Generator of the noise
    samples_per_step : S (None: enough for MAX_SAMPLE_ANGLE, at least MIN_SAMPLES)
    phases : gear phases per period at which F is kept (``runs.gear_phase_steps(1/dt, phases)``)
    engine : 'taichi' or 'numpy' (``flowmap.flow_events``)

    Returns
    -------
    ForcePaths
    """
    if not isinstance(params, GearParams):
        raise ParamError(f"params must be a GearParams, got {type(params).__name__}")
    K = steps_per_period(dt)
    dt = 1.0 / K
    periods = whole_number("periods", periods, 1, strict=True)
    burn_in = whole_number("burn_in", burn_in, 0, strict=True)
    th = np.array(theta0, dtype=float).ravel()
    ph = np.array(phi0, dtype=float).ravel()
    if th.size == 0 or th.shape != ph.shape:
        raise ParamError(f"`theta0`, `phi0`: one or more start states of equal length, got {th.shape}, {ph.shape}")
    omega = math.sqrt(2.0 * params.kappa * (1.0 + params.kappa_amp))
    S = (max(MIN_SAMPLES, math.ceil(omega * dt / MAX_SAMPLE_ANGLE)) if samples_per_step is None
         else whole_number("samples_per_step", samples_per_step, 1, strict=True))
    hw = hermite_weights(S)
    frac = np.linspace(0.0, 1.0, S + 1)[1:]
    gsteps = gear_phase_steps(K, whole_number("phases", phases, 1, strict=True))
    N, sd = th.size, params.lam * math.sqrt(dt)
    t_wall = time.perf_counter()
    for s in range(burn_in * K):
        th, ph, _, _ = flow_events(th, ph, (s % K) * dt, dt, params, engine=engine)
        ph = ph + sd * rng.standard_normal(N)
    pmax = np.empty((N, periods))
    lost = np.zeros((N, periods), bool)
    e_drive = np.zeros(N, np.int64)
    e_back = np.zeros(N, np.int64)
    gear = np.empty((N, periods, len(gsteps)))
    pieces, counts = [], []
    for q in range(periods):
        block = np.empty((N, K * S + 1))
        block[:, 0] = _force(th, 0.0, params)
        start_free = th <= params.beta
        n_in = np.zeros(N, np.int64)
        for s in range(K):
            th1, ph1, a, b = flow_events(th, ph, s * dt, dt, params, engine=engine)
            curve = hw[0][1:, None] * th + hw[1][1:, None] * (dt * ph) + hw[2][1:, None] * th1 \
                + hw[3][1:, None] * (dt * ph1)
            block[:, s * S + 1:(s + 1) * S + 1] = _force(curve, ((s + frac) * dt)[:, None], params).T
            n_in += a
            e_back += b
            if s + 1 in gsteps:
                gear[:, q, gsteps.index(s + 1)] = _force(th1, (s + 1) * dt, params)
            th, ph = th1, ph1 + sd * rng.standard_normal(N)
        e_drive += n_in
        pmax[:, q] = block.max(axis=1)
        lost[:, q] = start_free | (n_in > 0) | (th <= params.beta)
        keep = _keep(block)
        pieces.append(block[keep])
        counts.append(keep.sum(axis=1))
    offsets = [np.concatenate([[0], np.cumsum(c)]) for c in counts]
    reversals = [np.concatenate([v[o[i]:o[i + 1]] for v, o in zip(pieces, offsets)]) for i in range(N)]
    return ForcePaths(reversals=reversals, period_max=pmax, contact_lost=lost, entries_drive=e_drive,
                      entries_back=e_back, gear_forces=gear, gear_times=np.array(gsteps, float) * dt,
                      theta_end=th, phi_end=ph, periods=periods, burn_in=burn_in, dt=dt, samples_per_step=S,
                      wall_s=time.perf_counter() - t_wall)
