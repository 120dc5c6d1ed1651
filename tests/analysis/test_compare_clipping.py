"""``compare`` clips negative PI values (B-spline undershoot) before normalising, and says how much it clipped."""
import numpy as np
import pytest

from taichi_gear.analysis import compare as C
from taichi_gear.grid import Grid
from taichi_gear.io import save_result

GRID = Grid(theta_min=-1.0, theta_max=1.0, n_theta=8, phi_min=-1.0, phi_max=1.0, n_phi=8)


def _pi(path, mass):
    pdf = mass / GRID.cell_area
    save_result(path, dict(theta=GRID.theta, phi=GRID.phi, pdf=pdf, pdf_mean=pdf), dict(method="pi", grid=GRID.to_dict()))
    return path


def test_clipped_mass_is_recorded_and_reported(tmp_path):
    m = np.full(GRID.shape, 1.0 / 64)
    m[0, 0] -= 0.03           # one cell negative: value 1/64 − 0.03 = −0.00917
    m[0, 1] += 0.03           # net mass stays 1
    neg = -(1.0 / 64 - 0.03)
    a = C.load_field(_pi(tmp_path / "a", m), "pdf")
    assert a.clipped_mass == pytest.approx(neg, rel=1e-12)
    assert a.mass.min() == 0.0 and a.mass.sum() == pytest.approx(1.0)
    b = C.load_field(_pi(tmp_path / "b", np.full(GRID.shape, 1.0 / 64)), "pdf")
    assert b.clipped_mass == 0.0
    c = C.compare_results(a, b, "pdf")
    text = C.format_comparison(c)
    assert f"clipped before normalising: {neg:.3g}" in text and "clipped before normalising: 0 of" in text


def test_clipped_fraction_of_nonfinite_is_inf():
    x = np.ones((3, 3))
    x[1, 1] = np.nan
    assert C.clipped_fraction(x) == np.inf
