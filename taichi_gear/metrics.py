"""Analysis of PDFs on a grid: marginals, distances, region masses, impact rates, contact force, gear metrics.

All functions take node values ``pdf`` (Nθ, NΦ) on a uniform cell-centred grid (``theta`` (Nθ,), ``phi`` (NΦ,)).

Landscape metrics of a (stationary or period-averaged) PDF:
* masses of upper contact (Θ > β), lower contact (Θ < −β) and free play (|Θ| <= β), from cell fractions;
* impact rate into each contact per period: the probability flux across Θ = ±β from the PDF,
  J₊ = ∫_{Φ>0} Φ p(β, Φ) dΦ (entries into Θ > β per unit time, the forcing period is 1), J₋ = ∫_{Φ<0} |Φ| p(−β, Φ) dΦ,
  with p(±β, Φ) linearly interpolated in Θ;
* mean and standard deviation of the contact force 2κB(Θ);
* a classification with the rule stated in ``classify``.

References
----------
Naess, A., Kolnes, F. E., Mo, E. (2007). Stochastic spur gear dynamics by numerical path integration.
Journal of Sound and Vibration 302(4-5), 936-950. Equation, section and figure numbers are the paper's.
"""
from __future__ import annotations

import numpy as np

from taichi_gear.model import backlash, stiffness

__all__ = ["normalise", "marginals", "l1_distance", "region_masses", "impact_rates", "level_flux", "contact_force",
           "landscape_metrics", "gear_metrics", "gear_summary", "cycle_start_index", "contact_loss_per_cycle",
           "mesh_force", "static_deflection", "sample_quantiles", "GEAR_QUANTILES", "classify", "moments",
           "PERMANENT_CONTACT", "TWO_SIDED_RATIO", "metric_errors", "gear_errors",
           "FORCE_QUANTILE_KEYS"]

PERMANENT_CONTACT = 0.95  # mass in one contact above which the state is "permanent contact"
TWO_SIDED_RATIO = 0.2     # lower/upper impact-rate ratio above which impacts are "two-sided"


def _h(x):
    return float(x[1] - x[0])


def normalise(pdf, theta, phi):
    """pdf / (Σ pdf hθ hΦ)."""
    m = float(np.sum(pdf, dtype=np.float64)) * _h(theta) * _h(phi)
    return pdf / m


def marginals(pdf, theta, phi):
    """(p(Θ), p(Φ)) of the joint node values (not renormalised)."""
    return pdf.sum(1) * _h(phi), pdf.sum(0) * _h(theta)


def l1_distance(pa, pb, theta, phi):
    """L1 distances of two PDFs on the same grid, each normalised on the grid first.

    Returns dict(joint=Σ|pa−pb| hθhΦ, theta=∫|pa(Θ)−pb(Θ)|dΘ, phi=∫|pa(Φ)−pb(Φ)|dΦ); 0 <= each <= 2.
    """
    pa, pb = normalise(pa, theta, phi), normalise(pb, theta, phi)
    ht, hp = _h(theta), _h(phi)
    mta, mpa = marginals(pa, theta, phi)
    mtb, mpb = marginals(pb, theta, phi)
    return dict(joint=float(np.abs(pa - pb).sum() * ht * hp), theta=float(np.abs(mta - mtb).sum() * ht),
                phi=float(np.abs(mpa - mpb).sum() * hp))


def moments(pdf, theta, phi):
    """Means, standard deviations and correlation of Θ and Φ."""
    p = normalise(pdf, theta, phi) * _h(theta) * _h(phi)
    T, P = np.meshgrid(theta, phi, indexing="ij")
    mt, mp = (p * T).sum(), (p * P).sum()
    vt, vp = (p * (T - mt) ** 2).sum(), (p * (P - mp) ** 2).sum()
    c = (p * (T - mt) * (P - mp)).sum()
    return dict(mean_theta=float(mt), mean_phi=float(mp), std_theta=float(np.sqrt(vt)), std_phi=float(np.sqrt(vp)),
                corr=float(c / np.sqrt(vt * vp)) if vt > 0 and vp > 0 else 0.0)


def _cell_fraction_above(theta, level):
    """Fraction of each Θ-cell [θ−h/2, θ+h/2] lying above ``level``."""
    h = _h(theta)
    return np.clip((theta + 0.5 * h - level) / h, 0.0, 1.0)


def region_masses(pdf, theta, phi, beta):
    """Probability of upper contact (Θ > β), lower contact (Θ < −β), free play; of the normalised PDF."""
    mt = marginals(normalise(pdf, theta, phi), theta, phi)[0] * _h(theta)
    up = float((mt * _cell_fraction_above(theta, beta)).sum())
    low = float((mt * (1.0 - _cell_fraction_above(theta, -beta))).sum())
    return dict(upper=up, lower=low, free=float(mt.sum() - up - low))


def _at_theta(pdf, theta, level):
    """p(level, Φ) by linear interpolation between the Θ nodes (zero beyond the outer nodes, as outside the box)."""
    h = _h(theta)
    if level < theta[0] or level > theta[-1]:
        # between the outer node and the box edge: towards zero at the edge; beyond the box: zero
        edge = pdf[0] if level < theta[0] else pdf[-1]
        f = 1.0 - abs(level - (theta[0] if level < theta[0] else theta[-1])) / (0.5 * h)
        return edge * max(f, 0.0)
    x = (level - theta[0]) / h
    i = int(np.clip(np.floor(x), 0, len(theta) - 2))
    f = x - i
    return (1 - f) * pdf[i] + f * pdf[i + 1]


def level_flux(p, theta, phi, level, direction):
    """Probability flux of the normalised PDF p across Θ = level in one direction: ∫_{±Φ>0} |Φ| p(level, Φ) dΦ."""
    speed = np.where(direction * phi > 0, direction * phi, 0.0)
    return float(np.sum(speed * _at_theta(p, theta, level)) * _h(phi))


def impact_rates(pdf, theta, phi, beta):
    """Entries per period into upper (Θ > β) and lower (Θ < −β) contact: probability flux across ±β."""
    p = normalise(pdf, theta, phi)
    return dict(upper=level_flux(p, theta, phi, beta, 1.0), lower=level_flux(p, theta, phi, -beta, -1.0))


def contact_force(pdf, theta, phi, beta, kappa):
    """Mean and standard deviation of the contact force 2κB(Θ)."""
    mt = marginals(normalise(pdf, theta, phi), theta, phi)[0] * _h(theta)
    f = 2 * kappa * backlash(theta, beta)
    m = float((mt * f).sum())
    return dict(mean=m, std=float(np.sqrt(max((mt * (f - m) ** 2).sum(), 0.0))))


def classify(masses, rates):
    """Rule: 'permanent contact' if one contact holds > PERMANENT_CONTACT of the mass; else 'two-sided impacts'
    (like P(m,1,1)) if the smaller impact rate is > TWO_SIDED_RATIO × the larger; else 'one-sided impacts'
    (like P(m,1,0) for upper, P(m,0,1) for lower)."""
    if masses["upper"] > PERMANENT_CONTACT or masses["lower"] > PERMANENT_CONTACT:
        return "permanent contact"
    hi, lo = max(rates["upper"], rates["lower"]), min(rates["upper"], rates["lower"])
    if hi > 0 and lo > TWO_SIDED_RATIO * hi:
        return "two-sided impacts"
    return "one-sided impacts (upper)" if rates["upper"] >= rates["lower"] else "one-sided impacts (lower)"


def landscape_metrics(pdf, theta, phi, beta, kappa):
    """All landscape metrics of one PDF as a flat dict (see the module docstring)."""
    m = region_masses(pdf, theta, phi, beta)
    r = impact_rates(pdf, theta, phi, beta)
    f = contact_force(pdf, theta, phi, beta, kappa)
    return dict(mass_upper=m["upper"], mass_lower=m["lower"], mass_free=m["free"], impacts_upper=r["upper"],
                impacts_lower=r["lower"], force_mean=f["mean"], force_std=f["std"], regime=classify(m, r))


def _weighted_quantiles(values, weights, qs):
    order = np.argsort(values, kind="stable")
    v, w = values[order], np.clip(weights[order], 0.0, None)
    c = np.cumsum(w)
    c = c / c[-1] if c[-1] > 0 else c
    return [float(v[min(int(np.searchsorted(c, q)), v.size - 1)]) for q in qs]


def static_deflection(params) -> float:
    """Θ_s = β + 2πδ/κ: the static deflection of drive-side contact under the mean drive torque 4πδ."""
    return params.beta + 2.0 * np.pi * params.delta / params.kappa


def mesh_force(theta, t, params):
    """The dynamic mesh force F = 2κ(t)B(Θ) of eq. (11) at the states ``theta`` and the time(s) ``t``."""
    return 2.0 * stiffness(t, params) * backlash(theta, params.beta)


def cycle_start_index(times) -> int:
    """The phase at the start of a mesh cycle among ``times``: the time nearest 0 mod 1."""
    d = np.abs(((np.asarray(times, dtype=float) + 0.5) % 1.0) - 0.5)
    return int(np.argmin(d))


def contact_loss_per_cycle(separations, free_start, cycle: float = 1.0):
    """P(contact loss) per mesh cycle of ``cycle`` periods, Poisson in the separations (exits from Θ > β, per
    period): 1 − (1 − P(Θ(0) <= β)) exp(−ν_sep T). None where either is not measured. Separations in clumps (one per
    oscillation at a resonance) make it conservative where it is small (``analysis.fatigue`` module docstring)."""
    if separations is None or free_start is None:
        return None
    return float(1.0 - (1.0 - free_start) * np.exp(-separations * cycle))


def gear_summary(params, *, force_mean, force_rms, force_quantiles, dte_mean, dte_rms, separations, backside,
                 free_start=None) -> dict:
    """The dict of ``gear_metrics`` from its period means: force mean/rms, the (q50, q99, q999) force quantiles,
    transmission-error mean/rms, separations and back-side impacts per period, P(Θ <= β) at the start of a mesh
    cycle ``free_start`` (phase 0) and from it and the separations the contact loss per mesh cycle
    (``contact_loss_per_cycle``; None: not measured)."""
    q50, q99, q999 = force_quantiles
    static = 4.0 * np.pi * params.delta
    sep = separations
    return dict(force_mean=force_mean, force_rms=force_rms, force_q50=q50, force_q99=q99, force_q999=q999,
                force_static=static, dynamic_factor=q999 / static if static > 0 else float("nan"),
                dte_mean=dte_mean, dte_rms=dte_rms, separations_per_period=sep,
                backside_impacts_per_period=backside,
                mean_time_between_separations=None if sep is None else (1.0 / sep if sep > 0 else float("inf")),
                free_at_cycle_start=free_start, contact_loss_per_cycle=contact_loss_per_cycle(sep, free_start))


GEAR_QUANTILES = (0.5, 0.99, 0.999)   # the levels of ...
FORCE_QUANTILE_KEYS = ("force_q50", "force_q99", "force_q999")   # ... these gear metrics (a node's value on a grid)


def sample_quantiles(values, weights=None, qs=GEAR_QUANTILES):
    """Quantiles of a (weighted) sample: the smallest value whose cumulative weight reaches q (the inverse of the
    empirical CDF, no interpolation; for equal weights numpy's 'inverted_cdf')."""
    values = np.asarray(values, dtype=float)
    return _weighted_quantiles(values, np.ones(values.size) if weights is None else np.asarray(weights, float), qs)


def gear_metrics(phases, times, theta, phi, params) -> dict:
    """What a gear engineer asks of a periodic PDF: mesh force, transmission error, separations, back-side impacts.

    Parameters
    ----------
    phases : (K, Nθ, NΦ) PDFs at the times ``times`` (K,) of one period (e.g. a stationary solve's phases)
    theta, phi : grid nodes
    params : GearParams (β, δ, κ and the stiffness modulation κ(t) = κ(1 + a cos(2πt + ψ)))

    Returns
    -------
    dict of floats, the period average (every phase weighted equally):
      force_mean, force_rms, force_q50, force_q99, force_q999 — the dynamic mesh force F = 2κ(t)B(Θ) of eq. (11);
      force_static = 4πδ, the mean drive torque (in a stationary state the period-mean force equals it: the
      period mean of dΦ/dt is 0 and ε cos 2πt averages out); dynamic_factor = force_q999 / force_static;
      dte_mean, dte_rms — the dynamic transmission error Θ − Θ_s, Θ_s = β + 2πδ/κ the static deflection;
      separations_per_period — exits from drive-side contact Θ > β (flux ∫_{Φ<0} |Φ| p(β, Φ) dΦ, period mean);
      backside_impacts_per_period — entries into Θ < −β; mean_time_between_separations = 1/separations (periods).
      free_at_cycle_start — P(Θ <= β) at the phase nearest 0 of ``times``; contact_loss_per_cycle — P(contact
      lost within a mesh cycle) from it and the separations (``contact_loss_per_cycle``).
    """
    phases = np.asarray(phases, dtype=float)
    times = np.asarray(times, dtype=float)
    K = phases.shape[0]
    ht = _h(theta)
    th_s = static_deflection(params)
    forces, weights, sep, back = [], [], 0.0, 0.0
    j0 = cycle_start_index(times)
    free0 = None
    dte1 = dte2 = 0.0
    for k in range(K):
        p = normalise(phases[k], theta, phi)
        mt = marginals(p, theta, phi)[0] * ht
        forces.append(mesh_force(theta, times[k], params))
        weights.append(mt / K)
        dte1 += float((mt * (theta - th_s)).sum()) / K
        dte2 += float((mt * (theta - th_s) ** 2).sum()) / K
        sep += level_flux(p, theta, phi, params.beta, -1.0) / K
        back += level_flux(p, theta, phi, -params.beta, -1.0) / K
        if k == j0:
            free0 = 1.0 - region_masses(p, theta, phi, params.beta)["upper"]
    F, W = np.concatenate(forces), np.concatenate(weights)
    return gear_summary(params, force_mean=float((F * W).sum() / W.sum()),
                        force_rms=float(np.sqrt((F * F * W).sum() / W.sum())),
                        force_quantiles=sample_quantiles(F, W), dte_mean=dte1, dte_rms=float(np.sqrt(max(dte2, 0.0))),
                        separations=sep, backside=back, free_start=free0)


def metric_errors(m_fine: dict, m_coarse: dict) -> dict:
    """|fine − coarse| of every numeric landscape metric."""
    return {k: abs(float(m_fine[k]) - float(m_coarse[k])) for k in m_fine
            if isinstance(m_fine.get(k), (int, float)) and isinstance(m_coarse.get(k), (int, float))}



def gear_errors(g_fine: dict, g_coarse: dict, grid, params) -> dict:
    """|fine − coarse| of every gear metric, the force quantiles and the dynamic factor at least the force step of
    one Θ cell, 2κ(1 + |a|)ΔΘ (over 4πδ): a quantile of the gridded PDF is the force at a node, so it can sit a cell
    from the true one however well the two solves agree (β 1e-3, κ 60, δ 1e-3, ε 2e-4, λ 3e-5: |fine − coarse| of the
    dynamic factor 0.0072 on 180x141, against 0.033 to a 400x300 wide-box solve; the cell's step is 0.043)."""
    e = metric_errors(g_fine, g_coarse)
    step = 2.0 * params.kappa * (1.0 + abs(params.kappa_amp)) * grid.dtheta
    for k in FORCE_QUANTILE_KEYS:
        if k in e:
            e[k] = max(e[k], step)
    static = 4.0 * np.pi * params.delta
    if "dynamic_factor" in e and static > 0:
        e["dynamic_factor"] = max(e["dynamic_factor"], step / static)
    return e
