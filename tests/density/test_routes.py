"""The stationary-solver routes besides the two-level solve (issue 11): the Strang splitting as the shipped
half-noise correction, the stochastic-averaging fast model, the splitting error of a linear region."""
import numpy as np
import pytest

from problems import load_script


@pytest.fixture(scope="module")
def fast_op(ti_cpu):
    from taichi_gear.grid import default_grid
    from taichi_gear.params import preset
    from taichi_gear.density.pathint import PIOperator
    p = preset("fast-relax")
    return PIOperator(p, default_grid(p, (48, 48), (0.6e-3, 4.0e-3), (-0.025, 0.025)), 0.25, "bspline", "exact")


def test_strang_fixed_point_is_the_half_noise_corrected_one(fast_op):
    """Route 4: the fixed point of N½ T N½ (built with numpy half steps) is the PI (Lie, T then N) fixed point with
    half a noise step removed, which is what run_stationary_checked ships (checked.half_noise_correction)."""
    from taichi_gear.metrics import l1_distance
    from taichi_gear.density import aggregation as agg
    from taichi_gear.density.checked import half_noise_correction
    from taichi_gear.density.stationary import solve_pi_stationary
    op, g, p = fast_op, fast_op.grid, fast_op.params
    bench = load_script("bench_stationary")
    lie = solve_pi_stationary(op, method="twolevel", tol=1e-11).pdf
    st = agg.solve_twolevel(bench._strang_apply(op), agg.boltzmann_start(g, p), agg.unperturbed_energy(g, p),
                            weights=g.cell_area, tol=1e-11, progress=False)
    assert st["status"] == "ok"
    d_lie = l1_distance(lie, st["p"], g.theta, g.phi)["joint"]
    d_cor = l1_distance(half_noise_correction(lie, p, g, op.dt), st["p"], g.theta, g.phi)["joint"]
    assert d_lie > 1e-3                      # half a noise step is visible at this δ, λ and Δt
    assert d_cor < 0.5 * d_lie               # measured 0.0016 against 0.0044: the rest is the discrete kernels'
    #                                          semigroup defect (N½ N½ ≠ N at O(a²), a = λ²Δt/2hΦ² = 0.12 here)


def test_averaging_model_is_the_exact_eps0_pdf_and_blind_to_eps():
    """Route 2: the fast model is exp(−2δH/λ²) (model.exact_stationary_pdf, another code) whatever ε."""
    from taichi_gear.density.aggregation import averaging_model
    from taichi_gear.grid import default_grid
    from taichi_gear.model import exact_stationary_pdf
    from taichi_gear.params import preset
    p0 = preset("unforced").replace(lam=1e-4)
    g = default_grid(p0, (64, 48))
    exact = exact_stationary_pdf(g.theta, g.phi, p0)
    a0 = averaging_model(exact, g, p0)
    assert a0["l1"] < 1e-10 and a0["error_upper"] < 1e-12
    a1 = averaging_model(exact, g, p0.replace(eps=1e-3))
    assert a1["mass_upper"] == pytest.approx(a0["mass_upper"], abs=1e-14)
    shifted = np.roll(exact, 3, axis=0)      # another PDF: the model's distance to it is measured, not assumed
    a2 = averaging_model(shifted, g, p0)
    assert a2["l1"] > 0.05 and a2["error_upper"] > 1e-3


def test_linear_region_splitting_errors():
    """Route 4 in a linear region: the exact-transition scheme has no splitting error, the PI's splitting (flow,
    then the step's noise in Φ) inflates var Φ by δΔt, the Strang splitting by O(δ²Δt²)."""
    sl = load_script("splitting_linear")
    delta, kappa, lam = 3e-3, 110.0, 1e-5
    S = sl.continuous_cov(delta, kappa, lam)
    assert S[1, 1] == pytest.approx(lam**2 / (2 * delta), rel=1e-12)
    assert S[0, 0] == pytest.approx(lam**2 / (4 * delta * kappa), rel=1e-12)
    for dt in (0.1, 0.25):
        ex = sl.scheme_cov("exact", delta, kappa, lam, dt)
        assert np.allclose(ex, S, rtol=1e-8, atol=1e-8 * S[1, 1])
        lie = sl.scheme_cov("lie", delta, kappa, lam, dt)
        assert lie[1, 1] / S[1, 1] - 1 == pytest.approx(delta * dt, rel=0.02)
        st = sl.scheme_cov("strang", delta, kappa, lam, dt)
        assert abs(st[1, 1] / S[1, 1] - 1) < 0.02 * delta * dt
    assert sl.gaussian_l1(S, S) < 1e-10
    assert sl.gaussian_l1(1.1 * S, S) == pytest.approx(0.0698, abs=0.002)   # 2-D: 2·(…) for a 10 % scale


def test_deflation_by_a_slow_vector_keeps_the_fixed_point(fast_op):
    """A solve returns its slow error (the iterate kept at KEEP_RESIDUAL minus the fixed point: no mass, unit L1); a
    second solve deflated by it (and by an arbitrary vector) reaches the same fixed point: the correction is
    computed from the residual, so any extra coarse vector leaves the fixed points of P alone."""
    from taichi_gear.density import aggregation as agg
    g, p = fast_op.grid, fast_op.params
    H = agg.unperturbed_energy(g, p)
    kw = dict(weights=g.cell_area, tol=1e-10, progress=False)
    r1 = agg.solve_twolevel(fast_op.period, agg.boltzmann_start(g, p), H, **kw)
    d = r1["slow"]
    assert d is not None and abs(float(np.sum(d) * g.cell_area)) < 1e-6
    assert float(np.sum(np.abs(d)) * g.cell_area) == pytest.approx(1.0)
    rng = np.random.default_rng(3)
    for extra in ([d], [d, rng.standard_normal(d.shape)]):
        r2 = agg.solve_twolevel(fast_op.period, agg.boltzmann_start(g, p), H, extra=extra, **kw)
        assert r2["status"] == "ok"
        assert np.abs(r2["p"] - r1["p"]).sum() / np.abs(r1["p"]).sum() < 1e-8
    # other test vectors than the trial ones (Petrov-Galerkin, extra_tests): the same fixed point
    tests = [d / np.maximum(np.abs(r1["p"]) / np.abs(r1["p"]).max(), 1e-3), rng.standard_normal(d.shape)]
    r3 = agg.solve_twolevel(fast_op.period, agg.boltzmann_start(g, p), H, extra=[d, rng.standard_normal(d.shape)],
                            extra_tests=tests, **kw)
    assert r3["status"] == "ok"
    assert np.abs(r3["p"] - r1["p"]).sum() / np.abs(r1["p"]).sum() < 1e-8
    with pytest.raises(ValueError, match="extra_tests"):
        agg.solve_twolevel(fast_op.period, agg.boltzmann_start(g, p), H, extra=[d], extra_tests=tests, **kw)


def test_coarse_deflated_route_reaches_the_same_fixed_point(fast_op):
    """The bench route coarse-deflated (slow eigenvectors of a direct solve on 0.1x the cells as trial vectors,
    divided by the coarse fixed point as tests) changes the cost, not the fixed point."""
    from taichi_gear.density.stationary import solve_pi_stationary
    bench = load_script("bench_stationary")
    op, g = fast_op, fast_op.grid
    r0 = solve_pi_stationary(op, method="twolevel", tol=1e-10)
    r1 = bench._coarse_deflated(op.params, g, op.dt, op, 1e-10)
    assert r1["status"] == "ok"
    assert np.abs(r1["pdf"] - r0.pdf).sum() / np.abs(r0.pdf).sum() < 1e-7


@pytest.mark.parametrize("eps", [1e-4, 3e-4, 0.0])
def test_averaged_energy_is_the_better_invariant_of_the_forced_period_map(ti_cpu, eps):
    """The two-level shells of a forced operator are level sets of H averaged over AVERAGE_PERIODS periods of the
    flow: on the blob it changes per period 7x less than H (Table 1, 64x48: 0.0099 against 0.069 in units of
    2δH/λ² at ε = 1e-4; 0.028 against 0.19 at 3e-4). At ε = 0, H is itself invariant and the average keeps it."""
    from taichi_gear.grid import Grid
    from taichi_gear.params import preset
    from taichi_gear.density.pathint import PIOperator
    from taichi_gear.density import aggregation as agg
    p = preset("table1").replace(eps=eps)
    g = Grid(theta_min=3e-4, theta_max=8e-4, n_theta=64, phi_min=-2.5e-3, phi_max=2.5e-3, n_phi=48)
    op = PIOperator(p, g, 0.25, "bspline", "exact")
    H, a = agg.unperturbed_energy(g, p), 2 * p.delta / p.lam**2
    w = agg.boltzmann_start(g, p)
    one, back = np.ones_like(H), agg.back_period
    inner = (np.abs(back(op, one) - 1) < 1e-3) & (np.abs(back(op, back(op, one)) - 1) < 1e-3)
    assert inner.sum() > 200                      # nodes whose backward orbits stay in the box for two periods
    Hb = agg.averaged_energy(op, H)

    def change(f):                                # weighted rms change per period on the blob, units of u
        d = (back(op, f) - f) * a
        return float(np.sqrt(np.sum((w * d**2)[inner]) / w[inner].sum()))

    if eps == 0.0:
        assert np.sqrt(np.sum(w * (a * (Hb - H))**2) / w.sum()) < 0.02      # measured 0.006
        assert change(H) < 0.005 and change(Hb) < 0.005                      # damping and interpolation only
    else:
        assert change(Hb) < 0.25 * change(H)                                 # measured 0.14-0.15


def test_averaged_energy_shells_keep_the_fixed_point(ti_cpu):
    """Shells of the averaged energy change the cost of the two-level solve, not its fixed point (a defect
    correction); solve_pi_stationary uses them for a forced operator and counts their transports."""
    from taichi_gear.grid import Grid
    from taichi_gear.params import preset
    from taichi_gear.density.pathint import PIOperator
    from taichi_gear.density import aggregation as agg
    from taichi_gear.density.stationary import solve_pi_stationary
    p = preset("table1")
    g = Grid(theta_min=3e-4, theta_max=8e-4, n_theta=64, phi_min=-2.5e-3, phi_max=2.5e-3, n_phi=48)
    op = PIOperator(p, g, 0.25, "bspline", "exact")
    H = agg.unperturbed_energy(g, p)
    kw = dict(weights=g.cell_area, tol=1e-10, progress=False)
    r1 = agg.solve_twolevel(op.period, agg.boltzmann_start(g, p), H, **kw)
    r2 = agg.solve_twolevel(op.period, agg.boltzmann_start(g, p), agg.averaged_energy(op, H), **kw)
    assert r1["status"] == r2["status"] == "ok"
    assert np.abs(r2["p"] - r1["p"]).sum() / np.abs(r1["p"]).sum() < 1e-6        # measured 5e-8
    r = solve_pi_stationary(op, method="twolevel", tol=1e-8)
    assert f"averaged over {agg.AVERAGE_PERIODS} periods" in r.message
    assert r.periods_applied == r.applications and r.applications > agg.AVERAGE_PERIODS
    op0 = PIOperator(p.replace(eps=0.0), g, 0.25, "bspline", "exact")
    assert "averaged" not in solve_pi_stationary(op0, method="twolevel", tol=1e-6).message


def test_bench_checked_case_smoke(ti_cpu, tmp_path, capsys):
    """The bench case 'checked:...' (the whole run_stationary_checked, its stages and the ratio to 100 periods of
    stepping on its final grid) runs, saves, and compares with its saved run (the same PDF: L1 0)."""
    bench = load_script("bench_stationary")
    case = "checked:fast-relax:eps=1e-3"
    rows = bench.main(["--cases", case, "--save-dir", str(tmp_path)])
    assert rows[0]["stages"] and rows[0]["ratio_to_100_periods"] > 0
    assert [s["stage"] for s in rows[0]["stages"]][0] == "pilot"
    again = bench.main(["--cases", case, "--compare-dir", str(tmp_path)])
    assert again[0]["same_grid"] and again[0]["l1_to_old"] < 1e-12
    assert "x 100 periods of stepping" in capsys.readouterr().out
