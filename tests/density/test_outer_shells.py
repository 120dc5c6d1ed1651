"""The outer shells of the two-level solve (issue 11): nodes beyond the mass quantiles, the coarse correction in
units of the current iterate, the second build and its fallback. The fixed point never depends on them."""
import numpy as np
import pytest


def test_outer_nodes_follow_the_tail():
    """Nodes every ``spacing`` scale units beyond the last node while the mass beyond the new node is >= ``tail``."""
    from taichi_gear.density import aggregation as agg
    h = np.linspace(0.0, 30.0, 30001)
    x = np.exp(-h)                                   # tail mass beyond u: exp(-u) of the total (to 1e-13)
    E = np.array([0.5, 1.0, 3.0])
    got = agg.outer_nodes(h, x, E, scale=1.0, spacing=1.0, tail=1e-4)
    beyond = got[len(E):]
    np.testing.assert_allclose(beyond, 3.0 + np.arange(1, len(beyond) + 1))
    assert np.exp(-beyond[-1]) >= 1e-4 > np.exp(-(beyond[-1] + 1.0))    # 4, ..., 9: exp(-9) = 1.2e-4
    np.testing.assert_array_equal(got[:len(E)], E)
    # the energy unit is the scale: twice the scale, half as many nodes
    assert len(agg.outer_nodes(2.0 * h, x, 2.0 * E, scale=2.0, spacing=2.0, tail=1e-4)) == len(E) + len(beyond) // 2
    # no mass beyond the last node: nothing added
    np.testing.assert_array_equal(agg.outer_nodes(h, np.where(h < 3.0, x, 0.0), E, 1.0, 1.0, 1e-4), E)


def test_correction_is_rescaled_to_the_current_iterate():
    """The coarse model is for perturbations Σ g_J x_b φ_J; an iterate whose shells hold c times the built one's
    mass takes the coefficients g/c (else a grown outer shell is over-corrected c-fold)."""
    from taichi_gear.density import aggregation as agg
    rng = np.random.default_rng(0)
    H = rng.uniform(0.0, 5.0, 4000)
    xb = np.exp(-H) * rng.uniform(0.5, 1.5, H.size)
    E = np.array([0.0, 1.0, 2.0, 3.5])
    k, t = agg.hat_weights(H, E)
    n = len(E)
    B = agg.coarse_operators(lambda v: v, xb, k, t, n)[1]
    np.testing.assert_allclose(agg._rescale(B, 3.0 * xb, k, t, n), 1.0 / 3.0)
    c = np.array([1.0, 2.0, 4.0, 8.0])
    y = xb * c[np.clip(np.searchsorted(E, H) - 1, 0, n - 1)]
    s = agg._rescale(B, y, k, t, n)
    assert np.all(s > 1.0 / 8.0 - 1e-12) and np.all(s <= 1.0 + 1e-12) and s[0] > s[-1]


@pytest.fixture(scope="module")
def forced_8(ti_cpu):
    """δ = 1e-3, λ = 3e-5, ε = 2e-4 on its automatic box at 8 cells per σ (110×74): the outer shells resolved."""
    from taichi_gear.params import preset
    from taichi_gear.density.pathint import PIOperator
    from taichi_gear.density import aggregation as agg
    from taichi_gear.density.autogrid import stationary_choice
    p = preset("table1").replace(delta=1e-3, lam=3e-5, eps=2e-4)
    c = stationary_choice(p, n_sigma=8.0)
    op = PIOperator(p, c.grid, c.dt, "bspline", "exact")
    H = agg.averaged_energy(op, agg.unperturbed_energy(c.grid, p), agg.OUTER_AVERAGE_PERIODS)
    kw = dict(weights=c.grid.cell_area, tol=1e-10, progress=False)
    plain = agg.solve_twolevel(op.period, agg.boltzmann_start(c.grid, p), H, **kw)
    return op, H, kw, plain


def test_outer_scale_needs_resolved_shells(forced_8):
    """The outer build is made on grids with at least half the stationary cells per σ, not on coarser ones."""
    from taichi_gear.grid import Grid
    from taichi_gear.params import preset
    from taichi_gear.density.pathint import PIOperator
    from taichi_gear.density import aggregation as agg
    op = forced_8[0]
    assert agg.outer_scale(op) == pytest.approx(op.params.lam**2 / (2 * op.params.delta))
    p = preset("table1")               # 3.5 cells per σ_Θ: the outer operator stalled there (602 vs 424 applications)
    g = Grid(theta_min=3e-4, theta_max=8e-4, n_theta=64, phi_min=-2.5e-3, phi_max=2.5e-3, n_phi=48)
    assert agg.outer_scale(PIOperator(p, g, 0.25, "bspline", "exact")) is None


def test_outer_build_keeps_the_fixed_point(forced_8):
    """The second build on outer nodes is made, and the solve reaches the fixed point of the solve without it (in fewer
    applications: measured 280 against 388)."""
    from taichi_gear.density import aggregation as agg
    op, H, kw, plain = forced_8
    p = op.params
    r = agg.solve_twolevel(op.period, agg.boltzmann_start(op.grid, p), H, energy_scale=agg.outer_scale(op), **kw)
    assert plain["status"] == r["status"] == "ok"
    assert "in the outer shells" in r["message"] and r["coarse_builds"] == 2
    assert len(r["energy_nodes"]) > agg.N_HATS
    assert r["applications"] < plain["applications"]                                 # measured 280 vs 388
    assert np.abs(r["p"] - plain["p"]).sum() / np.abs(plain["p"]).sum() < 1e-6       # measured 7e-10


def test_outer_build_that_diverges_is_undone(forced_8, monkeypatch):
    """Should the outer operator's residual grow past OUTER_GIVE_UP times the residual at its build, the first
    operator and the best iterate are restored, and the solve still reaches the same fixed point."""
    from taichi_gear.density import aggregation as agg
    op, H, kw, plain = forced_8
    p = op.params
    monkeypatch.setattr(agg, "OUTER_GIVE_UP", 0.0)          # any residual counts as divergence
    r = agg.solve_twolevel(op.period, agg.boltzmann_start(op.grid, p), H, energy_scale=agg.outer_scale(op), **kw)
    assert r["status"] == "ok"
    assert "outer shells' coarse operator diverged" in r["message"] and "restored the first one" in r["message"]
    assert len(r["energy_nodes"]) < len(agg.outer_nodes(H, plain["p"], r["energy_nodes"], agg.outer_scale(op)))
    assert np.abs(r["p"] - plain["p"]).sum() / np.abs(plain["p"]).sum() < 1e-6


def test_solve_pi_stationary_makes_the_outer_build_where_resolved(forced_8):
    """``solve_pi_stationary`` averages H over OUTER_AVERAGE_PERIODS and makes the outer build on a resolved grid;
    on an under-resolved one it keeps the first operator and AVERAGE_PERIODS."""
    from taichi_gear.grid import Grid
    from taichi_gear.density.pathint import PIOperator
    from taichi_gear.density import aggregation as agg
    from taichi_gear.density.stationary import solve_pi_stationary
    op = forced_8[0]
    r = solve_pi_stationary(op, method="twolevel", tol=1e-8)
    assert r.status == "ok" and "in the outer shells" in r.message
    assert f"averaged over {agg.OUTER_AVERAGE_PERIODS} periods" in r.message
    g = Grid(theta_min=3e-4, theta_max=9e-4, n_theta=40, phi_min=-3.5e-3, phi_max=3.5e-3, n_phi=32)
    r = solve_pi_stationary(PIOperator(op.params, g, op.dt, "bspline", "exact"), method="twolevel", tol=1e-6)
    assert "outer shells" not in r.message and f"averaged over {agg.AVERAGE_PERIODS} periods" in r.message


def test_outer_phase_resumes_to_the_same_bits(forced_8, tmp_path):
    """A solve stopped while the outer shells' operator is in use resumes from its checkpoint (both operators, the
    residual at the outer build, the best iterate) to the uninterrupted answer."""
    from taichi_gear.density import aggregation as agg
    op, H, kw, plain = forced_8
    p0 = agg.boltzmann_start(op.grid, op.params)
    kw = dict(kw, energy_scale=agg.outer_scale(op), fingerprint="forced_8")
    full = agg.solve_twolevel(op.period, p0, H, **kw)
    ck = tmp_path / agg.CHECKPOINT_NAME
    part = agg.solve_twolevel(op.period, p0, H, max_applications=agg.OUTER_BUILD_AT + 40, checkpoint=ck, **kw)
    assert part["status"] == "not-converged" and "in the outer shells" in part["message"]
    rest = agg.solve_twolevel(op.period, p0, H, checkpoint=ck, resume=True, **kw)
    assert rest["resumed"] and rest["status"] == "ok"
    assert rest["applications"] == full["applications"]
    np.testing.assert_array_equal(rest["energy_nodes"], full["energy_nodes"])
    np.testing.assert_allclose(rest["p"], full["p"], rtol=1e-9, atol=1e-9 * np.abs(full["p"]).max())
