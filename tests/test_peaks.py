"""Maxima of a 2-D PDF and their masses (peaks): known one- and two-peak PDFs (sums of Gaussians).

The tolerances come from the discrete watershed itself. For a product PDF p = F(Θ)·H(Φ) with F, H > 0, the
highest of the 3×3 neighbours is the product of the highest along each axis, so the ascent moves in Θ by F alone:
the basin boundary is the grid column at the discrete minimum of F, and the mass misattributed is at most that one
column's mass. The continuous boundary of two Gaussians with the same Φ profile is the plane Θ = Θ_s through the
saddle (∂p/∂Θ = 0 there for every Φ), so each basin's exact mass is w₁Φ_N((Θ_s − Θ₁)/σ) + w₂Φ_N((Θ_s − Θ₂)/σ).
"""
import json

import numpy as np
import pytest
from scipy.optimize import brentq, minimize_scalar
from scipy.stats import norm

from taichi_gear.peaks import PROMINENCE_FRACTION, pdf_maxima

S_TH, S_PH = 1e-4, 1e-3          # σ of each Gaussian in Θ and Φ (anisotropic on purpose)


def _grid(n_th=401, n_ph=121, half_th=20 * S_TH, half_ph=6 * S_PH):
    """Node coordinates; odd counts put a node on Θ = 0, Φ = 0 (the midpoint of the symmetric pairs)."""
    return np.linspace(-half_th, half_th, n_th), np.linspace(-half_ph, half_ph, n_ph)


def _gauss_sum(th, ph, centres, weights, s_th=S_TH, s_ph=S_PH):
    T, P = np.meshgrid(th, ph, indexing="ij")
    return sum(w * np.exp(-((T - c) / s_th) ** 2 / 2 - (P / s_ph) ** 2 / 2) / (2 * np.pi * s_th * s_ph)
               for c, w in zip(centres, weights))


def test_one_gaussian_is_one_maximum_with_all_the_mass():
    th, ph = _grid()
    c = 3.3e-5                                   # between nodes: the parabola refines the node
    T, P = np.meshgrid(th, ph, indexing="ij")
    p = np.exp(-((T - c) / S_TH) ** 2 / 2 - ((P + 2e-4) / S_PH) ** 2 / 2)
    m = pdf_maxima(p, th, ph)
    assert (m.n_maxima, m.status) == (1, "ok")
    assert m.masses[0] == pytest.approx(1.0, abs=1e-12)
    h = th[1] - th[0]
    assert abs(m.locations[0, 0] - c) < 0.05 * h
    assert abs(m.locations[0, 1] + 2e-4) < 0.05 * (ph[1] - ph[0])
    assert np.all(m.labels == 0)
    json.dumps(m.to_dict(), allow_nan=False)


def test_two_gaussians_masses_within_one_column():
    """w = 0.3 and 0.7, 8σ apart: the masses are the exact watershed ones to within one column (module
    docstring), and the weights to within that plus the Gaussian tails across the saddle plane."""
    th, ph = _grid()
    c1, c2, w1, w2 = -4 * S_TH, 4 * S_TH, 0.3, 0.7
    p = _gauss_sum(th, ph, (c1, c2), (w1, w2))
    m = pdf_maxima(p, th, ph)
    assert m.n_maxima == 2 and m.status == "ok"
    big, small = (0, 1) if m.locations[0, 0] > 0 else (1, 0)
    assert abs(m.locations[big, 0] - c2) < 0.05 * (th[1] - th[0])

    def f1(x):                                  # the normalised Θ marginal
        return (w1 * norm.pdf(x, c1, S_TH) + w2 * norm.pdf(x, c2, S_TH))
    xs = minimize_scalar(f1, bounds=(c1, c2), method="bounded", options=dict(xatol=1e-12)).x
    exact1 = w1 * norm.cdf(xs, c1, S_TH) + w2 * norm.cdf(xs, c2, S_TH)
    column = f1(xs) * (th[1] - th[0])
    assert abs(m.masses[small] - exact1) <= column
    assert abs(m.masses[big] - (1 - exact1)) <= column
    assert abs(m.masses[small] - w1) <= abs(exact1 - w1) + column
    assert m.masses.sum() == pytest.approx(1.0, abs=1e-12)
    assert np.all(m.heights > 0) and m.masses[0] >= m.masses[1]      # by decreasing mass


@pytest.mark.parametrize("kind", ["noise", "ringing"])
def test_noise_floor_or_ringing_leaves_one_maximum(kind):
    """A Gaussian plus a random floor of 1e-4 of its peak, or plus B-spline-like ringing (an oscillation of 5e-4
    of the peak at 2.5 cells, with negative lobes): hundreds of raw local maxima, one significant one."""
    th, ph = _grid()
    T, P = np.meshgrid(th, ph, indexing="ij")
    g = np.exp(-(T / (2 * S_TH)) ** 2 / 2 - (P / S_PH) ** 2 / 2)
    if kind == "noise":
        p = g + 1e-4 * np.random.default_rng(3).random(g.shape)
    else:
        h = th[1] - th[0]
        p = g + 5e-4 * np.cos(2 * np.pi * T / (2.5 * h)) * np.cos(2 * np.pi * P / (2.5 * (ph[1] - ph[0])))
    m = pdf_maxima(p, th, ph)
    raw = pdf_maxima(p, th, ph, prominence=0, floor=0, min_mass=0)
    assert raw.n_maxima > 100
    assert m.n_maxima == 1 and m.raw_maxima == raw.raw_maxima >= raw.n_maxima
    assert m.masses[0] == pytest.approx(1.0, abs=1e-12)
    assert abs(m.locations[0, 0]) < th[1] - th[0]


def test_a_small_second_peak_counts_only_above_the_mass_threshold():
    """A narrow second Gaussian far out: with 5e-3 of the mass it is a maximum, with 5e-4 (below MIN_MASS = 1e-3)
    it is merged, though its prominence passes at both."""
    th, ph = _grid()
    for w, n in ((5e-3, 2), (5e-4, 1)):
        p = _gauss_sum(th, ph, (-5 * S_TH,), (1 - w,)) + _gauss_sum(th, ph, (12 * S_TH,), (w,), s_th=S_TH / 3)
        m = pdf_maxima(p, th, ph)
        assert m.n_maxima == n, w
        if n == 2:
            assert m.masses[1] == pytest.approx(w, rel=1e-3)


def _relative_prominence(d):
    """1 − p(midpoint)/p(peak) of two equal unit Gaussians a distance d apart (0 for d <= 2: unimodal)."""
    a = d / 2
    if a <= 1:
        return 0.0
    xp = brentq(lambda x: x - a * np.tanh(a * x), 1e-12, a + 1)     # p'(x) = 0 away from the midpoint
    f = lambda x: np.exp(-(x - a) ** 2 / 2) + np.exp(-(x + a) ** 2 / 2)   # noqa: E731
    return 1 - f(0) / f(xp)


def test_two_equal_gaussians_merge_at_the_analytic_separation():
    """Without the significance rule the count goes 2 -> 1 at d = 2σ (the midpoint's curvature changes sign);
    with the default rule at the d* where the relative prominence reaches PROMINENCE_FRACTION (2.287σ for 5 %).
    A node at the midpoint gives the exact saddle; the grid (σ/20) moves the peak height by < 1e-3 relative; that
    node's column goes to one basin whole, so the masses are 1/2 to within half a column."""
    th, ph = _grid(n_th=801, half_th=20 * S_TH)
    off = dict(prominence=0, floor=0, min_mass=0)
    d_star = brentq(lambda d: _relative_prominence(d) - PROMINENCE_FRACTION, 2 + 1e-9, 6)
    assert d_star == pytest.approx(2.2866, abs=1e-4)
    for d, n_off, n_rule in ((1.95, 1, 1), (2.05, 2, 1), (0.98 * d_star, 2, 1), (1.02 * d_star, 2, 2), (3, 2, 2)):
        p = _gauss_sum(th, ph, (-d / 2 * S_TH, d / 2 * S_TH), (0.5, 0.5))
        assert pdf_maxima(p, th, ph, **off).n_maxima == n_off, d
        m = pdf_maxima(p, th, ph)
        assert m.n_maxima == n_rule, d
        if n_rule == 2:
            column = p[len(th) // 2].sum() / p.sum()          # the midpoint column goes to one side whole
            assert np.allclose(m.masses, 0.5, atol=column / 2 + 1e-12)
            assert m.prominences[1] / m.heights[1] == pytest.approx(_relative_prominence(d), abs=1e-3)


def test_every_phase_and_the_refusals():
    th, ph = _grid(n_th=101, n_ph=41)
    one = _gauss_sum(th, ph, (0.0,), (1.0,))
    two = _gauss_sum(th, ph, (-5 * S_TH, 5 * S_TH), (0.5, 0.5))
    out = pdf_maxima(np.stack([one, two, one]), th, ph)
    assert [m.n_maxima for m in out] == [1, 2, 1]
    edge = pdf_maxima(_gauss_sum(th, ph, (th[0],), (1.0,)), th, ph)
    assert edge.n_maxima == 1 and edge.status == "warning" and "edge" in edge.message
    empty = pdf_maxima(np.zeros_like(one), th, ph)
    assert (empty.n_maxima, empty.status) == (0, "unreliable")
    with pytest.raises(ValueError, match="shape"):
        pdf_maxima(one[:, :-1], th, ph)
    with pytest.raises(ValueError, match="prominence"):
        pdf_maxima(one, th, ph, prominence=1.5)
    with pytest.raises(ValueError, match="dimensions"):
        pdf_maxima(one[0], th, ph)
