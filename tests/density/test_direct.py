"""Route 3 of issue 11: the period map's fixed point from one sparse LU of the block-cyclic system (density.direct).

Checked against long time stepping (another code path: the kernels only), against the two-level default within
the error bound it reports, against the exact ε = 0 PDF on a medium grid, and for its refusal of large grids."""
import numpy as np
import pytest


@pytest.fixture(scope="module")
def small_op(ti_cpu):
    """Table 1 on a small box around the contact blob, 32x24, Δt 0.25 (3 072 unknowns)."""
    from taichi_gear.grid import Grid
    from taichi_gear.params import preset
    from taichi_gear.density.pathint import PIOperator
    p = preset("table1")
    g = Grid(theta_min=3e-4, theta_max=8e-4, n_theta=32, phi_min=-2.5e-3, phi_max=2.5e-3, n_phi=24)
    return PIOperator(p, g, 0.25, "bspline", "exact")


@pytest.mark.parametrize("K", [4, 1])
def test_block_cyclic_system_is_the_kernels_period_map(small_op, K):
    """y = (σI − P)⁻¹ x from the sparse system satisfies σy − P y = x with P applied by the Taichi kernels (K steps
    per period, and the one-block case K = 1)."""
    import scipy.sparse.linalg as spla
    from taichi_gear.density.direct import block_cyclic
    from taichi_gear.density.pathint import PIOperator
    op = small_op if K == 4 else PIOperator(small_op.params, small_op.grid, 1.0, "bspline", "exact")
    assert op.K == K
    n = op.grid.n_theta * op.grid.n_phi
    sigma = 1.01
    M, B = block_cyclic(op, sigma)
    assert M.shape == (op.K * n, op.K * n)
    x = np.random.default_rng(7).random(op.grid.shape)
    rhs = np.zeros(M.shape[0])
    rhs[:n] = x.ravel()
    y = (B @ spla.spsolve(M, rhs)[:n]).reshape(op.grid.shape)
    back = sigma * y - op.period(y)
    assert np.abs(back - x).max() < 1e-9 * np.abs(x).max()


def test_direct_fixed_point_is_that_of_long_stepping(small_op):
    """The direct fixed point equals plain time stepping run to a residual of 1e-12 (power iteration)."""
    from taichi_gear.density import aggregation as agg
    from taichi_gear.density.direct import solve_direct
    from taichi_gear.density.stationary import power_iterate
    op, g = small_op, small_op.grid
    r = solve_direct(op, agg.boltzmann_start(g, op.params), tol=1e-12)
    assert r["status"] == "ok" and r["residual"] < 1e-12
    assert r["fill"] > 0 and r["unknowns"] == op.K * g.n_theta * g.n_phi
    ps, n, res, _ = power_iterate(op.period, r["p"] * 0 + agg.boltzmann_start(g, op.params), weights=g.cell_area,
                                  tol=1e-12, max_applications=200_000)
    assert res < 1e-12
    d = np.abs(ps - r["p"]).sum() * g.cell_area
    assert d < 1e-8, (d, n)
    assert abs(r["mu"] - float(np.sum(op.period(ps) * g.cell_area))) < 1e-10
    # the slow eigenvectors it returns beside the dominant one are eigenvectors of the kernels' P
    r3 = solve_direct(op, agg.boltzmann_start(g, op.params), k=3)
    assert len(r3["vectors"]) >= 2 and abs(r3["eigenvalues"][0] - r3["mu"]) < 1e-9
    real = [(v, mu.real) for v, mu in zip(r3["vectors"], r3["eigenvalues"][1:]) if abs(mu.imag) < 1e-12]
    assert real, r3["eigenvalues"]        # at least one real slow pair, so the check below is made (here both are)
    for v, mu in real:
        assert np.abs(op.period(v) - mu * v).sum() < 1e-8 * np.abs(v).sum()


def test_twolevel_default_is_within_its_reported_bound_of_the_direct_one(small_op):
    """The two-level default's solver bound (residual x relaxation periods, what the error estimate adds) holds
    against the exact fixed point; and the direct route through solve_pi_stationary reports its method."""
    from taichi_gear.density.checked import _solver_bound
    from taichi_gear.density.stationary import solve_pi_stationary
    op, g = small_op, small_op.grid
    rd = solve_pi_stationary(op, method="direct")
    rt = solve_pi_stationary(op, method="twolevel", tol=1e-6)
    assert rd.method == "direct-period" and rd.status == "ok" and rd.residual < 1e-10
    bound = _solver_bound(dict(residual=rt.residual, relaxation_periods=rt.relaxation_periods),
                          op.params.delta)
    d = np.abs(rt.pdf - rd.pdf).sum() * g.cell_area
    assert 0 < d <= bound, (d, bound)     # measured 2.4e-5 against a bound of 2.3e-3 (tol 1e-6)


def test_direct_eps0_matches_exact_pdf_as_the_twolevel_route(ti_cpu):
    """ε = 0, λ = 1e-4 on the anchor box, 64², Δt 0.25 (16 384 unknowns): the direct fixed point is the two-level
    one, and as close to the exact Boltzmann PDF (the grid's error)."""
    from taichi_gear.metrics import l1_distance
    from taichi_gear.grid import Grid
    from taichi_gear.model import exact_stationary_pdf
    from taichi_gear.params import preset
    from taichi_gear.density.pathint import PIOperator
    from taichi_gear.density.stationary import solve_pi_stationary
    p = preset("unforced").replace(lam=1e-4)
    g = Grid(theta_min=-2.25e-3, theta_max=2.25e-3, n_theta=64, phi_min=-0.0245, phi_max=0.0245, n_phi=64)
    op = PIOperator(p, g, 0.25, "bspline", "exact")
    ex = exact_stationary_pdf(g.theta, g.phi, p)
    rd = solve_pi_stationary(op, method="direct")
    rt = solve_pi_stationary(op, method="twolevel", tol=1e-9)
    assert rd.status == "ok"
    e_d = l1_distance(rd.pdf, ex, g.theta, g.phi)["joint"]
    e_t = l1_distance(rt.pdf, ex, g.theta, g.phi)["joint"]
    assert l1_distance(rd.pdf, rt.pdf, g.theta, g.phi)["joint"] < 1e-5
    assert abs(e_d - e_t) < 1e-5
    assert e_d < E0_BOUND, e_d


E0_BOUND = 0.07   # the 64² grid's own error to the exact PDF at Δt 0.25: measured 0.0551 for both routes


def test_direct_refuses_a_large_grid_before_any_kernel(no_kernels):
    """K x cells above MAX_UNKNOWNS: a ParamError naming `method` and the allowed range, from run_stationary, the
    checked pipeline and a sweep's job check, before the backend is touched."""
    from taichi_gear.density.checked import run_stationary_checked
    from taichi_gear.density.direct import MAX_UNKNOWNS
    from taichi_gear.density.stationary import run_stationary
    from taichi_gear.grid import Grid
    from taichi_gear.params import ParamError, preset
    p = preset("table1")
    g = Grid(theta_min=3e-4, theta_max=8e-4, n_theta=100, phi_min=-2.5e-3, phi_max=2.5e-3, n_phi=80)
    with pytest.raises(ParamError, match=rf"method.*direct.*at most {MAX_UNKNOWNS}"):
        run_stationary(p, g, dt=0.25, method="direct")
    with pytest.raises(ParamError, match=rf"method.*direct.*at most {MAX_UNKNOWNS}"):
        run_stationary_checked(p, method="direct")
    from taichi_gear.sweep.jobs import check_stationary
    with pytest.raises(ParamError, match=rf"method.*direct.*at most {MAX_UNKNOWNS}"):
        check_stationary(p, dict(method="direct"))             # the sweep's default 256x128 grid
    check_stationary(p, dict(method="direct", grid=(64, 48)))  # 4 x 3072 unknowns: accepted
