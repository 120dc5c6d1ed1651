"""Slow: Monte Carlo against itself at Δt = 0.5 vs 0.05, against path integration at ε > 0 through switching, and
against the exact ε = 0 region masses after a long run. The noise level is the one of ``analysis.compare``
(batch permutation for MC vs MC, parametric bootstrap for PI vs MC), as ``taichi-gear compare`` reports it.

Parameters (ε > 0 tests): Table 1 with δ = 3e-3 and λ = 1e-4 (10x the damping, 10x the noise), from the Fig. 6
start: within ten periods about 40 % of the paths have entered the upper contact, so every comparison goes through
the switching at Θ = β.

Run with ``python -m pytest -m slow tests/ensemble/test_slow_mc.py``.
"""
import math

import numpy as np
import pytest
from scipy.integrate import quad

from taichi_gear.analysis.compare import compare_dirs, format_comparison
from taichi_gear.density.pathint import run_pi
from taichi_gear.ensemble.montecarlo import run_mc
from taichi_gear.grid import Grid, default_grid
from taichi_gear.initial import GaussInit
from taichi_gear.model import potential
from taichi_gear.params import GearParams

pytestmark = pytest.mark.slow

P = GearParams(delta=3e-3, lam=1e-4, eps=1e-4)
Z_MAX = 5.0


def _two_sample_z(m1, m2, n1, n2):
    """z-scores of the difference of two region-mass vectors (fractions of n1 and n2 independent paths)."""
    pool = (m1 * n1 + m2 * n2) / (n1 + n2)
    sd = np.sqrt(np.maximum(pool * (1 - pool), 1e-12) * (1 / n1 + 1 / n2))
    return (m1 - m2) / sd


def test_mc_long_step_matches_short_step(ti_cpu, tmp_path):
    """Exact flow, Δt = 0.5 (two steps per period, used by the landscape and the long MC) vs Δt = 0.05, 10 periods,
    10 000 paths each: final histogram and period mean (at the same two phases) within the MC noise level; region
    masses within 5 binomial standard deviations. Measured: L1 joint 0.205 vs noise 0.218 ± 0.009 (pdf),
    0.151 vs 0.160 ± 0.007 (pdf_mean); masses upper 0.431 vs 0.425."""
    g = default_grid(P, shape=(64, 32))
    n = 10000
    res = {}
    for dt, seed in ((0.5, 1), (0.05, 2)):
        r = run_mc(P, g, dt=dt, periods=10, paths=n, seed=seed, mean_phases=2, out_dir=tmp_path / f"dt{dt}",
                   progress=False)
        assert r.status == "ok" and float(r.arrays["mass_outside"]) == 0.0
        res[dt] = r
    m1, m2 = res[0.5].arrays["region_mass"], res[0.05].arrays["region_mass"]
    assert m1[2] > 0.3                                  # the comparison goes through the switching
    z = _two_sample_z(m1, m2, n, n)
    print("\nregion masses dt 0.5", np.round(m1, 4), "dt 0.05", np.round(m2, 4), "z", np.round(z, 2))
    assert np.abs(z).max() < Z_MAX
    for field in ("pdf", "pdf_mean"):
        c = compare_dirs(tmp_path / "dt0.5", tmp_path / "dt0.05", field=field)
        print(format_comparison(c))
        assert c.noise_method == "batch permutation"
        assert c.verdict == "within MC noise", field


def test_pi_matches_mc_through_switching(ti_cpu, tmp_path):
    """PI (B-spline, exact flow, Δt = 0.1, 256x128) vs MC (exact flow, Δt = 0.1, 20 000 paths, histogram 64x32 on the
    same box, PI block-summed onto it), 20 periods from the Fig. 6 start, ε = 1e-4: the final PDF and the period mean
    (the same ten phases on both sides) within the MC noise level."""
    n = 20000
    mc = run_mc(P, default_grid(P, shape=(64, 32)), dt=0.1, periods=20, paths=n, seed=3, out_dir=tmp_path / "mc",
                progress=False)
    assert mc.status == "ok"
    pi = run_pi(P, default_grid(P, shape=(256, 128)), dt=0.1, periods=20, out_dir=tmp_path / "pi", progress=False)
    assert pi.status in ("ok", "warning")
    assert mc.arrays["region_mass"][2] > 0.3
    for field in ("pdf", "pdf_mean"):
        c = compare_dirs(tmp_path / "pi", tmp_path / "mc", field=field)
        print("\n" + format_comparison(c))
        assert c.noise_method == "parametric bootstrap (PI density)"
        assert c.verdict == "within MC noise", field


def _exact_masses(p):
    a = 2 * p.delta / p.lam**2
    c = p.beta + p.contact_offset
    v0 = float(potential(c, p))
    w = lambda t: math.exp(-a * (float(potential(t, p)) - v0))  # noqa: E731
    far = p.beta + 40 * p.sigma_theta
    z = np.array([quad(w, -far, -p.beta, limit=200)[0], quad(w, -p.beta, p.beta, limit=200)[0],
                  quad(w, p.beta, far, limit=200)[0]])
    return z / z.sum()


def test_mc_long_run_reaches_exact_masses(ti_cpu):
    """ε = 0, δ = 3e-3, λ = 3e-4 (impacts on both sides; exact P(Θ > β) = 0.61): 4000 paths, Δt = 0.2 (ωΔt = 3.0 < π,
    the tabulated steps stay exact), 800 periods (2.4 relaxation times 1/δ) from a Gaussian N(6e-4, (4e-4)²) ×
    N(0, (3.9e-3)²) (near the exact mean and spread, not its shape): the final region masses within 5 binomial
    standard deviations of the exact ones (quadrature). Measured: MC 0.0102 / 0.3970 / 0.5928 vs exact
    0.0103 / 0.3812 / 0.6086, |z| <= 2.06 (with 1500 periods from a start at the origin, 608 s on 2 heavily shared
    cores: 0.0092 / 0.3808 / 0.6100, |z| <= 0.63)."""
    p = GearParams(eps=0.0, delta=3e-3, lam=3e-4)
    ex = _exact_masses(p)
    assert ex.min() > 0.01
    g = Grid(theta_min=-4e-3, theta_max=4e-3, n_theta=32, phi_min=-0.05, phi_max=0.05, n_phi=16)
    n = 4000
    r = run_mc(p, g, dt=0.2, periods=800, paths=n, seed=11, init=GaussInit(mt=6e-4, mp=0.0, st=4e-4, sp=3.9e-3),
               progress=False)
    m = np.asarray(r.arrays["region_mass"], float)
    z = (m - ex) / np.sqrt(ex * (1 - ex) / n)
    print("\nlower/free/upper: MC", np.round(m, 4), "exact", np.round(ex, 4), "z", np.round(z, 2))
    assert np.abs(z).max() < Z_MAX
