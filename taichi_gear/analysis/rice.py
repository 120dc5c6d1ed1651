"""Level-crossing rates of Θ and of the mesh force from the joint PDF (Rice's formula).

Θ is differentiable with dΘ/dt = Φ (eq. (11)), so the expected number of up-crossings of a level x per unit
time (per forcing period) is Rice's flux

    ν⁺(x, t) = ∫ max(Φ, 0) p(x, Φ, t) dΦ,          ν⁻(x, t) = ∫ max(−Φ, 0) p(x, Φ, t) dΦ,

with p(x, ·, t) the PDF interpolated linearly in Θ to the level. The impact rates at Θ = ±β
(``metrics.impact_rates``) are the special case x = ±β; both use the one flux ``metrics.level_flux``.

For a level that moves, x(t), the rate of crossings is the flux of the velocity relative to the level,
∫ max(±(Φ − ẋ), 0) p(x, Φ, t) dΦ. That is how mesh-force levels enter: F = 2κ(t)B(Θ) is zero in free play and
monotone on each contact side (on the drive side Θ > β it rises with Θ, on the back side Θ < −β its magnitude
rises as Θ falls), so a force magnitude F >= 0 is exceeded from below when Θ up-crosses x₊(t) = β + F/(2κ(t))
or down-crosses x₋(t) = −β − F/(2κ(t)) (with κ(t) = κ(1 + a cos(2πt + ψ)) these levels move; for a = 0 they
are fixed).

Three kinds of PDF:

* one PDF (a stationary PDF at one phase, or any snapshot): ``crossing_rates``, ``force_crossing_rates``;
* the phases of a periodic stationary PDF: ``period_crossing_rates`` gives the rate at every phase and its period
  mean (every phase weighted equally, as ``metrics.gear_metrics``);
* the snapshots of a time-stepped PDF: ``window_crossings`` gives the rate at every snapshot and the expected
  number of crossings in the window, ∫ ν dt by the trapezoidal rule over the snapshot times (the snapshots must
  resolve the forcing period; over whole periods of a periodic rate the rule converges fast).

References
----------
Rice, S. O. (1944). Mathematical analysis of random noise. Bell System Technical Journal 23, 282-332.
Naess, A., Kolnes, F. E., Mo, E. (2007). Stochastic spur gear dynamics by numerical path integration.
Journal of Sound and Vibration 302(4-5), 936-950. Equation numbers are the paper's.
"""
from __future__ import annotations

import math

import numpy as np

from taichi_gear.metrics import level_flux, normalise
from taichi_gear.params import GearParams, ParamError

__all__ = ["crossing_rates", "force_levels", "force_crossing_rates", "period_crossing_rates", "window_crossings",
           "UP", "DOWN"]

UP, DOWN = 1.0, -1.0   # direction of a crossing: Θ increasing through the level, or decreasing


def _direction(direction) -> float:
    if direction not in (UP, DOWN):
        raise ParamError(f"`direction` = {direction!r}; allowed: +1 (up-crossings) or -1 (down-crossings)")
    return float(direction)


def _levels(levels, name="levels") -> np.ndarray:
    x = np.atleast_1d(np.asarray(levels, dtype=float))
    if x.ndim != 1 or x.size == 0 or not np.all(np.isfinite(x)):
        raise ParamError(f"`{name}` must be one or more finite numbers, got {levels!r}")
    return x


def _rates(p, theta, phi, levels, direction, speeds=None) -> np.ndarray:
    """Rice fluxes of the normalised PDF ``p`` at the levels (moving at ``speeds``, default 0)."""
    speeds = np.zeros(levels.size) if speeds is None else speeds
    return np.array([level_flux(p, theta, phi - v, x, direction) for x, v in zip(levels, speeds)])


def crossing_rates(pdf, theta, phi, levels, direction=UP) -> np.ndarray:
    """Crossings of the Θ levels per unit time (per forcing period) of one PDF: ν±(x) = ∫ max(±Φ, 0) p(x, Φ) dΦ.

    Parameters
    ----------
    pdf : (Nθ, NΦ) node values on the uniform cell-centred grid ``theta`` (Nθ,), ``phi`` (NΦ,); normalised here
    levels : float or (L,) Θ levels; p is interpolated linearly in Θ to each (zero beyond the box)
    direction : UP (+1, Θ increasing through x) or DOWN (−1)

    Returns
    -------
    (L,) array of rates; at x = ±β these are ``metrics.impact_rates`` (UP at β, DOWN at −β).
    """
    d = _direction(direction)
    return _rates(normalise(pdf, theta, phi), theta, phi, _levels(levels), d)


def force_levels(forces, params: GearParams, t=0.0) -> dict:
    """The Θ levels of the mesh-force magnitudes F >= 0 (F = 2κ(t)B(Θ), eq. (11); B of eq. (3)) at time ``t``.

    Returns dict(drive, back, drive_speed, back_speed), each (L,): x₊ = β + F/(2κ(t)) on the drive side and
    x₋ = −β − F/(2κ(t)) on the back side, and their rates of change dx±/dt (zero for a constant stiffness).
    """
    f = _levels(forces, "forces")
    if np.any(f < 0):
        raise ParamError(f"`forces` are magnitudes of the mesh force 2κB(Θ); allowed: F >= 0, got {forces!r}")
    w = 2.0 * math.pi
    kt = params.kappa * (1.0 + params.kappa_amp * math.cos(w * t + params.kappa_phase))
    dkt = -params.kappa * params.kappa_amp * w * math.sin(w * t + params.kappa_phase)
    dx = f / (2.0 * kt)
    speed = -dx * dkt / kt                     # d/dt of F/(2κ(t))
    return dict(drive=params.beta + dx, back=-params.beta - dx, drive_speed=speed, back_speed=-speed)


def force_crossing_rates(pdf, theta, phi, forces, params: GearParams, t=0.0) -> dict:
    """Up-crossings of mesh-force magnitudes F >= 0 per period of one PDF at time ``t``, on each contact side.

    The force F = 2κ(t)B(Θ) rises through F on the drive side when Θ up-crosses x₊ = β + F/(2κ(t)), and its
    magnitude on the back side when Θ down-crosses x₋ = −β − F/(2κ(t)) (``force_levels``); a moving level
    counts the velocity relative to it. F = 0 gives the impact rates into each contact.

    Returns dict(drive, back (L,) rates; theta_drive, theta_back (L,) the levels).
    """
    lv = force_levels(forces, params, t)
    p = normalise(pdf, theta, phi)
    return dict(drive=_rates(p, theta, phi, lv["drive"], UP, lv["drive_speed"]),
                back=_rates(p, theta, phi, lv["back"], DOWN, lv["back_speed"]),
                theta_drive=lv["drive"], theta_back=lv["back"])


def _per_time(pdfs, times, theta, phi, levels, forces, params, direction) -> dict:
    pdfs = np.asarray(pdfs, dtype=float)
    times = np.atleast_1d(np.asarray(times, dtype=float))
    if pdfs.ndim != 3 or pdfs.shape[0] != times.size:
        raise ParamError(f"`pdfs` of shape {pdfs.shape} with {times.size} `times`; allowed: (K, Nθ, NΦ) with K times")
    if (levels is None) == (forces is None):
        raise ParamError("give exactly one of `levels` (Θ) or `forces` (mesh-force magnitudes, with `params`)")
    if levels is not None:
        d = _direction(direction)
        lv = _levels(levels)
        return dict(rates=np.stack([_rates(normalise(q, theta, phi), theta, phi, lv, d) for q in pdfs]),
                    levels=lv)
    if params is None:
        raise ParamError("`forces` need `params` (β, κ and the stiffness modulation)")
    out = [force_crossing_rates(q, theta, phi, forces, params, t) for q, t in zip(pdfs, times)]
    return dict(drive=np.stack([o["drive"] for o in out]), back=np.stack([o["back"] for o in out]),
                forces=_levels(forces))


def period_crossing_rates(phases, times, theta, phi, *, levels=None, forces=None, params=None,
                          direction=UP) -> dict:
    """Rates of a periodic stationary PDF at each of its K phases and their period mean.

    Parameters
    ----------
    phases : (K, Nθ, NΦ) the PDF at the equally spaced times ``times`` (K,) of one period (``run_stationary``'s
        ``phases`` at times (j + 1)/K); a single (Nθ, NΦ) PDF for ε = 0 is K = 1
    levels : Θ levels (with ``direction``), or
    forces : mesh-force magnitudes (with ``params``): drive and back side as in ``force_crossing_rates``

    Returns
    -------
    dict: for levels, rates (K, L) and mean (L,); for forces, drive, back (K, L) and drive_mean, back_mean (L,)
    (per period; every phase weighted equally).
    """
    phases = np.asarray(phases, dtype=float)
    if phases.ndim == 2:
        phases = phases[None]
    r = _per_time(phases, times, theta, phi, levels, forces, params, direction)
    for k in [k for k in ("rates", "drive", "back") if k in r]:
        r["mean" if k == "rates" else f"{k}_mean"] = r[k].mean(axis=0)
    return r


def window_crossings(pdfs, times, theta, phi, *, levels=None, forces=None, params=None, direction=UP) -> dict:
    """Rates of a time-stepped PDF at its snapshots and the expected crossings in [times[0], times[-1]].

    Parameters
    ----------
    pdfs : (S, Nθ, NΦ) snapshots at increasing ``times`` (S,), S >= 2 (``run_pi``'s ``snapshots``)
    levels, forces, params, direction : as ``period_crossing_rates``

    Returns
    -------
    dict: the per-snapshot rates (``rates`` or ``drive``/``back``, (S, L)), ``expected`` (or ``drive_expected``,
    ``back_expected``) = ∫ ν dt over the window by the trapezoidal rule, and the window mean rate
    ``mean`` (``drive_mean``, ``back_mean``) = expected / (t_S − t_1), per period.
    """
    times = np.atleast_1d(np.asarray(times, dtype=float))
    if times.size < 2 or not np.all(np.diff(times) > 0):
        raise ParamError(f"`times` must be S >= 2 increasing snapshot times, got {times.size}")
    r = _per_time(pdfs, times, theta, phi, levels, forces, params, direction)
    span = times[-1] - times[0]
    for k in [k for k in ("rates", "drive", "back") if k in r]:
        e = (0.5 * (r[k][1:] + r[k][:-1]) * np.diff(times)[:, None]).sum(axis=0)   # trapezoidal rule
        r["expected" if k == "rates" else f"{k}_expected"] = e
        r["mean" if k == "rates" else f"{k}_mean"] = e / span
    return r
