"""Slow: the stationary PDF at the paper's damping δ = 3e-4 against the exact ε = 0 PDF, with real free-play mass.

ε = 0 and Table 1 otherwise (β = 6e-4, κ = 110, λ = 1e-5): the exact PDF p ∝ exp(−(2δ/λ²)(Φ²/2 + V(Θ))) puts 0.419 of
its mass in the free play |Θ| <= β and 0.581 in the upper contact (the tilt 4πδΘ of V in the free play decays over
λ²/(8πδ²) = 4.4e-5, comparable to the contact width σΘ = 2.8e-5), so the backlash is exercised (the fast-relax
preset has free-play mass 2.5e-10). References by 1-D quadrature of the exact PDF (the Φ integrals are Gaussian):

    P(region) = ∫_region e^{−aV} dΘ / Z,     rate into Θ > β = ∫_{Φ>0} Φ p(β, Φ) dΦ = e^{−aV(β)} / (a √(2π/a) Z).

Run with ``python -m pytest -m slow tests/density/test_slow_stationary.py``.
"""
import math

import numpy as np
import pytest
from scipy.integrate import quad

from taichi_gear.metrics import impact_rates, l1_distance, region_masses
from taichi_gear.grid import Grid
from taichi_gear.initial import GaussInit
from taichi_gear.model import exact_stationary_pdf, potential
from taichi_gear.params import GearParams
from problems import load_script

pytestmark = pytest.mark.slow

P = GearParams(eps=0.0, lam=1e-5)


def exact_masses_and_rate(p):
    """(P(Θ < −β), P(|Θ| <= β), P(Θ > β)), entries per period into Θ > β, by quadrature of the exact PDF."""
    a = 2 * p.delta / p.lam**2
    v0 = float(potential(p.beta, p))
    w = lambda t: math.exp(-a * (float(potential(t, p)) - v0))  # noqa: E731
    far = p.beta + 40 * p.sigma_theta + 4 * math.pi * p.delta / p.kappa
    z = np.array([quad(w, -far, -p.beta, limit=200)[0], quad(w, -p.beta, p.beta, limit=200)[0],
                  quad(w, p.beta, far, limit=200)[0]])
    rate = (1.0 / a) / (math.sqrt(2 * math.pi / a) * z.sum())
    return z / z.sum(), rate


def test_exact_reference_has_free_play_mass():
    m, rate = exact_masses_and_rate(P)
    assert 0.1 < m[1] < 0.5 and m[0] < 1e-10
    assert rate == pytest.approx(1.542, rel=1e-3)        # fast check of the quadrature (value printed by the slow test)


def test_stationary_pdf_vs_exact_at_paper_damping(ti_cpu):
    """``run_stationary`` (its default route, B-spline, Δt = 0.5, 128² on the blob) vs the exact PDF.

    Measured (2 shared cores), Arnoldi: L1 0.0160, P(Θ > β) 0.5843 vs 0.5814, impacts 1.5432 vs 1.5421 per period,
    3007 periods of the operator, 584 s under heavy load; the two-level default: the same four numbers in 400 periods.
    Limits: L1 <= 0.03, masses ± 0.005, impact rate ± 2 %; residual below 1e-7 (the two-level target is 3e-8)."""
    from taichi_gear.density.stationary import run_stationary
    b = P.beta
    g = Grid(theta_min=b - 3e-4, theta_max=b + 2e-4, n_theta=128, phi_min=-2.5e-3, phi_max=2.5e-3, n_phi=128)
    # start: a Gaussian on the contact edge (not the answer)
    r = run_stationary(P, g, dt=0.5, init=GaussInit(mt=b, mp=0.0, st=1e-4, sp=1e-3))
    meta, arr = r.meta, r.arrays
    assert meta["status"] == "ok" and meta["residual"] < 1e-7
    pex = exact_stationary_pdf(g.theta, g.phi, P)
    l1 = l1_distance(arr["pdf"], pex, g.theta, g.phi)["joint"]
    m = region_masses(arr["pdf"], g.theta, g.phi, b)
    rate = impact_rates(arr["pdf"], g.theta, g.phi, b)["upper"]
    (ml, mf, mu), rate_ex = exact_masses_and_rate(P)
    print(f"\nL1 {l1:.4f} (<= 0.03); P(upper) {m['upper']:.4f} vs {mu:.4f}, P(free) {m['free']:.4f} vs {mf:.4f} "
          f"(± 0.005); impacts {rate:.4f} vs {rate_ex:.4f} ({rate / rate_ex - 1:+.2%}, ± 2 %); "
          f"{meta['periods_applied']:.0f} periods")
    assert l1 <= 0.03
    assert abs(m["upper"] - mu) <= 0.005 and abs(m["free"] - mf) <= 0.005 and m["lower"] <= 0.005
    assert abs(rate / rate_ex - 1) <= 0.02


def _accuracy_script():
    return load_script("accuracy_eps0")


def test_accuracy_table_lam1e4_at_paper_damping(ti_cpu):
    """The README's accuracy table, λ = 1e-4 row, 128², B-spline, Δt = 0.1: L1 = 0.0089 (scripts/accuracy_eps0.py,
    inverse iteration with one sparse LU). Limit 0.0105 (the measured value + 18 %: the box edge and the position of
    ±β relative to the nodes move L1 by ~1 %, a regression of the operator moves it by far more)."""
    acc = _accuracy_script()
    row, _ = acc.measure("lam1e-4", 128, "bspline", 0.1)
    print(f"\nlam1e-4 128^2 bspline dt 0.1: L1 {row['L1']:.5f} (<= 0.0105), mu-1 {row['mu_minus_1']:.2e}, "
          f"{row['wall_s']:.0f} s")
    assert row["status"] == "ok"
    assert row["L1"] <= 0.0105
