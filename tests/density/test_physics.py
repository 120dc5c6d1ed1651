"""stationary_physics (density.physics): the maxima and the mixing time of a stationary result as one JSON-able
dict, equal to what pdf_maxima and second_eigenvalue give on their own."""
import json

import numpy as np
import pytest


@pytest.fixture(scope="module")
def solved(ti_cpu):
    from taichi_gear.density.pathint import PIOperator
    from taichi_gear.density.stationary import solve_pi_stationary
    from taichi_gear.grid import Grid
    from taichi_gear.params import preset
    g = Grid(theta_min=3e-4, theta_max=8e-4, n_theta=24, phi_min=-2.5e-3, phi_max=2.5e-3, n_phi=16)
    op = PIOperator(preset("table1"), g, 0.25, "bspline", "exact")
    return op, solve_pi_stationary(op, method="direct")


def test_physics_dict_is_json_and_matches_the_parts(solved):
    from taichi_gear.peaks import pdf_maxima
    from taichi_gear.density.physics import stationary_physics
    from taichi_gear.density.mixing import second_eigenvalue
    op, r = solved
    g, p = op.grid, op.params
    d = stationary_physics(p, g, r.phases, op)
    json.dumps(d, allow_nan=False)
    m = pdf_maxima(r.phases[-1], g.theta, g.phi)
    assert d["n_maxima"] == m.n_maxima and np.allclose(d["maxima_masses"], m.masses)
    assert len(d["n_maxima_by_phase"]) == op.K and d["n_maxima_max"] >= d["n_maxima"]
    assert set(d["maxima_regions"]) <= {"upper", "free", "lower"}
    mix = second_eigenvalue(op, r.phases[-1])
    assert d["mu2_abs"] == pytest.approx(abs(mix.mu2), abs=1e-12)
    assert d["mixing_periods"] == pytest.approx(mix.mixing_periods, rel=1e-9)
    assert d["linear_periods"] == pytest.approx(2 / p.delta)
    assert d["mixing_converged"] is True and d["status"] in ("ok", "warning")


def test_the_operators_own_fixed_point_deflates_post_processed_phases(solved):
    """Phases changed after the solve (as by the half-noise correction) deflate badly; ``p_fixed`` restores μ₂."""
    from taichi_gear.density.physics import stationary_physics
    from taichi_gear.density.mixing import second_eigenvalue
    op, r = solved
    T, _ = op.grid.mesh()
    bent = r.phases * (1 + 0.05 * (T - T.mean()) / T.std())
    exact = second_eigenvalue(op, r.pdf)
    d = stationary_physics(op.params, op.grid, bent, op, p_fixed=r.pdf)
    assert d["mu2_abs"] == pytest.approx(abs(exact.mu2), abs=1e-12)
    with pytest.warns(RuntimeWarning, match="eigen-residual"):
        bad = stationary_physics(op.params, op.grid, bent, op)
    assert bad["status"] == "warning" and abs(bad["mu2_abs"] - abs(exact.mu2)) > 1e-6


def test_without_the_operator_only_the_maxima(solved):
    from taichi_gear.density.physics import region_of, stationary_physics
    op, r = solved
    d = stationary_physics(op.params, op.grid, r.pdf)
    assert d["n_maxima_by_phase"] == [d["n_maxima"]]
    assert d["mu2"] is None and d["mixing_periods"] is None and d["mixing_applications"] == 0
    json.dumps(d, allow_nan=False)
    assert [region_of(t, 6e-4) for t in (7e-4, 0.0, -7e-4, 6e-4)] == ["upper", "free", "lower", "free"]
    with pytest.raises(ValueError, match="shape"):
        stationary_physics(op.params, op.grid, r.pdf[:, :-1])
