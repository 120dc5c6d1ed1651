import numpy as np
import pytest

from taichi_gear.metrics import (classify, contact_force, impact_rates, l1_distance, landscape_metrics, moments,
                                  region_masses)
from taichi_gear.model import exact_stationary_pdf
from taichi_gear.params import preset


def _grid(n=(801, 201)):
    return np.linspace(-1e-3, 1e-3, n[0]), np.linspace(-3e-3, 3e-3, n[1])


def test_region_masses_of_exact_pdf():
    p = preset("unforced")
    th, ph = _grid((4001, 201))
    m = region_masses(exact_stationary_pdf(th, ph, p), th, ph, p.beta)
    assert m["upper"] == pytest.approx(0.581, abs=2e-3)
    assert m["lower"] < 1e-10
    assert m["upper"] + m["lower"] + m["free"] == pytest.approx(1.0, abs=1e-12)


def test_impact_rate_flux_of_uniform_rotation():
    """Gaussian in Φ independent of Θ with density c at Θ = β: the flux is c·E[Φ⁺] = c σ/sqrt(2π)."""
    th, ph = np.linspace(-1e-3, 1e-3, 801), np.linspace(-8e-3, 8e-3, 801)
    s = 1e-3
    pdf = np.ones((len(th), 1)) * np.exp(-ph**2 / (2 * s * s))[None, :]
    r = impact_rates(pdf, th, ph, 6e-4)
    c = 1.0 / (th[-1] - th[0] + th[1] - th[0])  # normalised density in Θ
    assert r["upper"] == pytest.approx(c * s / np.sqrt(2 * np.pi), rel=2e-3)
    assert r["lower"] == pytest.approx(r["upper"], rel=1e-9)


def test_l1_distance_properties():
    th, ph = _grid((81, 61))
    T, P = np.meshgrid(th, ph, indexing="ij")
    a = np.exp(-(T / 2e-4) ** 2 - (P / 1e-3) ** 2)
    b = np.exp(-((T - 9e-4) / 2e-5) ** 2 - (P / 1e-4) ** 2)
    assert l1_distance(a, 3 * a, th, ph)["joint"] == pytest.approx(0.0, abs=1e-13)
    assert l1_distance(a, b, th, ph)["joint"] == pytest.approx(2.0, abs=1e-3)


def test_force_classification_and_moments():
    p = preset("unforced")
    th, ph = _grid((4001, 201))
    pdf = exact_stationary_pdf(th, ph, p)
    f = contact_force(pdf, th, ph, p.beta, p.kappa)
    assert f["mean"] == pytest.approx(4 * np.pi * p.delta, rel=2e-2)  # balance of the mean torque 4πδ at rest
    mo = moments(pdf, th, ph)
    assert mo["std_phi"] == pytest.approx(p.sigma_phi, rel=1e-3)
    assert classify(dict(upper=0.99, lower=0), dict(upper=0, lower=0)) == "permanent contact"
    assert classify(dict(upper=0.4, lower=0.3), dict(upper=1.0, lower=0.5)) == "two-sided impacts"
    assert landscape_metrics(pdf, th, ph, p.beta, p.kappa)["regime"].startswith("one-sided")
