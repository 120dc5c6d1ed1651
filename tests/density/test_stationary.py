"""The Arnoldi stationary solver on operators whose fixed point is known exactly."""
import numpy as np
import pytest

from taichi_gear.density.stationary import dominant_eigenpair, power_iterate


def _slow_chain(n, gap, rng):
    """A column-stochastic matrix with a known stationary vector and a slow mode: A = (1-gap) I + gap M,
    M = Metropolis chain reversible w.r.t. pi. Its second eigenvalue is 1 - gap(1 - m2)."""
    pi = rng.random(n) + 0.5
    pi /= pi.sum()
    M = np.zeros((n, n))
    for i in range(n):
        for j in (i - 1, i + 1):
            if 0 <= j < n:
                M[j, i] = 0.5 * min(1.0, pi[j] / pi[i])
        M[i, i] = 1.0 - M[:, i].sum()
    A = (1 - gap) * np.eye(n) + gap * M
    return A, pi


def test_arnoldi_finds_known_stationary_vector_and_gap(rng):
    A, pi = _slow_chain(200, 0.05, rng)
    r = dominant_eigenpair(lambda x: A @ x, 200, tol=1e-12)
    assert r.status == "ok"
    assert abs(r.mu - 1) < 1e-12
    np.testing.assert_allclose(r.p / r.p.sum(), pi, rtol=1e-9)
    ev = np.sort(np.abs(np.linalg.eigvals(A)))[::-1]
    assert r.relaxation == pytest.approx(-1 / np.log(ev[1]), rel=1e-6)
    assert r.residual < 1e-11


def test_arnoldi_beats_power_iteration_on_a_slow_operator(rng):
    A, pi = _slow_chain(40, 0.2, rng)
    r = dominant_eigenpair(lambda x: A @ x, 40, tol=1e-10)
    p, n, res, _ = power_iterate(lambda x: A @ x, np.ones(40), tol=1e-12, max_applications=400000)
    assert res < 1e-10
    np.testing.assert_allclose(p / p.sum(), pi, rtol=1e-6)
    np.testing.assert_allclose(r.p / r.p.sum(), pi, rtol=1e-8)
    assert n > 5 * r.applications  # the whole point of the solver


def test_mass_defect_reported():
    """An operator that loses mass: the dominant eigenvalue is < 1 and is reported, p still found."""
    rng = np.random.default_rng(3)
    A, pi = _slow_chain(80, 0.3, rng)
    r = dominant_eigenpair(lambda x: 0.999 * (A @ x), 80, tol=1e-12)
    assert r.mu.real == pytest.approx(0.999, abs=1e-12)
    np.testing.assert_allclose(r.p / r.p.sum(), pi, rtol=1e-9)


# ---- on the PI operator -------------------------------------------------------------------------
@pytest.fixture(scope="module")
def fast_op(ti_cpu):
    from taichi_gear.grid import default_grid
    from taichi_gear.params import preset
    from taichi_gear.density.pathint import PIOperator
    p = preset("fast-relax")
    # a box around the contact blob (centre β + 4πδ/2κ = 2.3e-3, σΘ = 2.75e-4, σΦ = 4.1e-3)
    return PIOperator(p, default_grid(p, (48, 48), (0.6e-3, 4.0e-3), (-0.025, 0.025)), 0.1, "bspline", "exact")


@pytest.mark.parametrize("method,tol", [("arnoldi", 1e-12), ("twolevel", 1e-11)])
def test_pi_stationary_equals_long_stepping_and_exact(fast_op, method, tol):
    """Same operator, two routes: each solver and plain (renormalised) time stepping agree; all near the exact PDF."""
    from taichi_gear.metrics import l1_distance
    from taichi_gear.model import exact_stationary_pdf
    from taichi_gear.density.stationary import solve_pi_stationary
    g = fast_op.grid
    r = solve_pi_stationary(fast_op, tol=tol, method=method)
    assert r.status == "ok" and r.residual < 1e-10
    shape = g.shape
    p_step, n, res, _ = power_iterate(lambda x: fast_op.period(x.reshape(shape)).ravel(),
                                      np.ones(shape).ravel(), weights=g.cell_area, tol=1e-13, max_applications=3000)
    assert res < 1e-13
    d = l1_distance(r.pdf, p_step.reshape(shape), g.theta, g.phi)["joint"]
    assert d < 1e-8
    # fast-relax relaxes in ~67 periods, so Arnoldi's advantage is small here (measured 1652 vs 657 periods);
    # at the paper's δ it is 10-15x (scripts/stationary_study.py)
    assert n > r.periods_applied
    exact = exact_stationary_pdf(g.theta, g.phi, fast_op.params)
    assert l1_distance(r.pdf, exact, g.theta, g.phi)["joint"] < 0.15  # 48² grid, measured 0.09
    # the slowest transient of a lightly damped oscillator decays at δ/2: 2/δ = 67 periods (contact only here)
    assert r.relaxation_periods == pytest.approx(2 / fast_op.params.delta, rel=0.2)


def test_pi_stationary_cli(ti_cpu, tmp_path, capsys):
    from taichi_gear import cli
    from taichi_gear.io import read_result
    out = tmp_path / "st"
    from taichi_gear.trust import exit_code
    rc = cli.main(["pi", "--preset", "fast-relax", "--grid", "32x32", "--dt", "0.1", "--stationary",
                   "--out", str(out)])
    a, m = read_result(out)
    assert m["kind"] == "stationary" and m["residual"] < 1e-7   # the two-level default tol
    assert a["pdf"].shape == (32, 32) and a["phases"].shape == (10, 32, 32)
    text = capsys.readouterr().out
    assert "slowest transient 1/e in" in text and "error estimate: L1" in text
    assert text.strip().splitlines()[-1].startswith(m["status"] + ": ")
    assert rc == exit_code(m["status"])
    assert m["error_estimate"]["coarse_grid"]["n_theta"] == 24
    assert cli.main(["pi", "--stationary", "--tol", "2", "--out", str(out)]) == 2


def test_under_resolved_fixed_point_is_flagged(ti_cpu):
    """λ = 1e-5 at 2.7 cells per σΘ: the dominant eigenvector is dominated by interpolation error; it must be
    reported as 'suspect', not passed off as a PDF."""
    from taichi_gear.grid import Grid
    from taichi_gear.params import preset
    from taichi_gear.density.pathint import PIOperator
    from taichi_gear.density.stationary import solve_pi_stationary
    p = preset("unforced")
    g = Grid(theta_min=3e-4, theta_max=8e-4, n_theta=48, phi_min=-2.5e-3, phi_max=2.5e-3, n_phi=48)
    op = PIOperator(p, g, 0.5, "bspline", "exact")
    with pytest.warns(RuntimeWarning, match="negative mass"):
        r = solve_pi_stationary(op, method="arnoldi")
    assert r.status == "suspect" and r.negative_fraction > 0.05
    # the operator gains 16 % mass per period here; the two-level route must not call any answer ok either
    r2 = solve_pi_stationary(op, method="twolevel")
    assert r2.status in ("suspect", "not-converged")


# ---- the two-level (energy-shell) route ---------------------------------------------------------------------
@pytest.fixture(scope="module")
def fast_arnoldi(fast_op):
    from taichi_gear.density.stationary import solve_pi_stationary
    return solve_pi_stationary(fast_op, tol=1e-12)


def test_twolevel_reaches_the_arnoldi_fixed_point(fast_op, fast_arnoldi):
    """Same operator, two routes: the two-level solve agrees with Arnoldi (which agrees with long stepping, above)."""
    from taichi_gear.metrics import l1_distance
    from taichi_gear.density.stationary import solve_pi_stationary
    g = fast_op.grid
    ra = fast_arnoldi
    rt = solve_pi_stationary(fast_op, tol=1e-9, method="twolevel")
    assert rt.status == "ok" and rt.method == "twolevel-period"
    assert rt.residual < 2e-9  # measured on the returned vector (the phase loop), not taken from the solver
    assert l1_distance(rt.pdf, ra.pdf, g.theta, g.phi)["joint"] < 1e-7  # measured 3e-10
    assert rt.periods_applied < ra.periods_applied  # measured 352 vs 657
    # the relaxation that bounds the solver's error is never shorter than the phase transients' 2/δ (the coarse
    # operator's slowest energy transient, measured 30 periods here, is about 1/δ)
    assert rt.relaxation_periods >= 2 / fast_op.params.delta


def test_twolevel_cap_is_reported_and_resume_continues(fast_op, tmp_path):
    """A solve stopped at its cap says so (not 'ok'); resuming from its checkpoint gives the uninterrupted answer."""
    from taichi_gear.density import aggregation as agg
    g = fast_op.grid
    H = agg.unperturbed_energy(g, fast_op.params)
    p0 = agg.boltzmann_start(g, fast_op.params)
    kw = dict(weights=g.cell_area, tol=1e-9, progress=False, fingerprint="fast-relax 48x48")
    full = agg.solve_twolevel(fast_op.period, p0, H, **kw)
    ck = tmp_path / agg.CHECKPOINT_NAME
    part = agg.solve_twolevel(fast_op.period, p0, H, max_applications=full["applications"] // 2, checkpoint=ck, **kw)
    assert part["status"] == "not-converged" and "cap" in part["message"] and ck.exists()
    assert part["residual"] > 1e-9
    rest = agg.solve_twolevel(fast_op.period, p0, H, checkpoint=ck, resume=True, **kw)
    assert rest["resumed"] and rest["status"] == "ok"
    assert rest["applications"] == full["applications"]
    np.testing.assert_allclose(rest["p"], full["p"], rtol=1e-9, atol=1e-9 * np.abs(full["p"]).max())
    from taichi_gear.params import ParamError
    with pytest.raises(ParamError, match="another solve"):
        agg.solve_twolevel(fast_op.period, p0, H, checkpoint=ck, resume=True, **{**kw, "fingerprint": "other"})


def test_coarse_step_removes_an_energy_profile_error_in_one_cycle(fast_op, fast_arnoldi):
    """The coarse space is functions of H: an error p*(1 + a tanh(H)) is removed by one coarse correction."""
    from taichi_gear.density import aggregation as agg
    from taichi_gear.metrics import l1_distance
    g = fast_op.grid
    ref = fast_arnoldi.pdf
    H = agg.unperturbed_energy(g, fast_op.params)
    kT = fast_op.params.lam**2 / (2 * fast_op.params.delta)
    x = ref * (1 + 0.3 * np.tanh((H - H.min()) / kT - 1.5))
    E = agg.energy_nodes(H, x, agg.N_HATS)
    k, t = agg.hat_weights(H, E)
    A, B, images, px = agg.coarse_operators(fast_op.period, x, k, t, len(E))
    np.testing.assert_allclose(px, fast_op.period(x), rtol=1e-10, atol=1e-12 * np.abs(px).max())
    f, mu, _ = agg.coarse_vector(A, B, px.sum() / x.sum())
    y = np.tensordot(f, images, axes=1)
    before = l1_distance(x, ref, g.theta, g.phi)["joint"]
    after = l1_distance(y, ref, g.theta, g.phi)["joint"]
    assert after < 0.05 * before


def test_twolevel_cli_where_the_galerkin_cycle_stalled(ti_cpu, tmp_path):
    """32² on the default box of fast-relax, where the operator gains 0.6 % mass per period: the earlier cycle (the
    Galerkin operator rebuilt every cycle) had a spurious fixed point there (residual 2.8e-3) and had to fall back to
    plain periods. The defect correction is consistent (its fixed points are those of P), so it converges."""
    from taichi_gear import cli
    from taichi_gear.io import read_result
    out = tmp_path / "st2"
    from taichi_gear.grid import default_ranges
    from taichi_gear.params import preset
    (a, b), (c, d) = default_ranges(preset("fast-relax"))      # the old default box, where the cycle stalls
    assert cli.main(["pi", "--preset", "fast-relax", "--grid", "32x32", "--dt", "0.1", "--stationary",
                     f"--theta-range={a},{b}", f"--phi-range={c},{d}",
                     "--method", "twolevel", "--arnoldi-tol", "1e-8", "--error-estimate", "off", "--quiet",
                     "--accept-unreliable", "--out", str(out)]) == 0
    a, m = read_result(out)
    # the residual is that of the stored PDF, after the half-noise correction of density.checked (measured 2.3e-7)
    assert m["method"] == "twolevel-period" and m["solver_status"] == "ok" and m["residual"] < 1e-6
    assert "stalled" not in m["solver_message"]
    assert cli.main(["pi", "--stationary", "--method", "multigrid", "--out", str(out)]) == 2


@pytest.mark.slow
def test_twolevel_eps0_exact_pdf_medium_grid(ti_cpu):
    """ε = 0, λ = 1e-4 on the anchor box, 96², Δt 0.1: the two-level fixed point is the Arnoldi one and as close to
    the exact Boltzmann PDF."""
    from taichi_gear.metrics import l1_distance
    from taichi_gear.grid import Grid
    from taichi_gear.model import exact_stationary_pdf
    from taichi_gear.params import preset
    from taichi_gear.density.pathint import PIOperator
    from taichi_gear.density.stationary import solve_pi_stationary
    p = preset("unforced").replace(lam=1e-4)
    g = Grid(theta_min=-2.25e-3, theta_max=2.25e-3, n_theta=96, phi_min=-0.0245, phi_max=0.0245, n_phi=96)
    op = PIOperator(p, g, 0.1, "bspline", "exact")
    ex = exact_stationary_pdf(g.theta, g.phi, p)
    rt = solve_pi_stationary(op, tol=1e-8, method="twolevel")
    ra = solve_pi_stationary(op, tol=1e-10)
    assert rt.status == "ok"
    d = l1_distance(rt.pdf, ra.pdf, g.theta, g.phi)["joint"]
    e_t = l1_distance(rt.pdf, ex, g.theta, g.phi)["joint"]
    e_a = l1_distance(ra.pdf, ex, g.theta, g.phi)["joint"]
    assert d < 1e-4
    assert abs(e_t - e_a) < 1e-4
    assert e_t < 0.06  # the grid's error (measured 0.0505 for both routes at 96²; 0.0085 at 128², README table)


def test_twolevel_stops_and_says_stalled_on_a_rotation():
    """A period operator with no real eigenvalue (a quarter turn, eigenvalues ±i) has no fixed point to converge to:
    the solve must end 'not-converged', say 'stalled', and stop long before its cap."""
    from taichi_gear.density import aggregation as agg
    rng = np.random.default_rng(3)
    H = rng.random((2, 8))
    p0 = 1.0 + rng.random((2, 8))
    r = agg.solve_twolevel(lambda x: np.stack([-x[1], x[0]]), p0, H, tol=1e-9, progress=False)
    assert r["status"] == "not-converged" and "stalled" in r["message"]
    assert r["applications"] < agg.MAX_APPLICATIONS / 4


def test_solve_pi_stationary_checks_before_any_route():
    """An unknown method, and autonomous=True with forcing or outside Arnoldi, are refused before any route runs
    (a stand-in operator without kernels)."""
    from types import SimpleNamespace
    from taichi_gear.params import ParamError, preset
    from taichi_gear.density.stationary import solve_pi_stationary
    op = SimpleNamespace(params=preset("unforced"), K=4, grid=SimpleNamespace(shape=(8, 8)))
    with pytest.raises(ParamError, match="allowed: arnoldi, twolevel, direct"):
        solve_pi_stationary(op, method="power")
    for method, name in (("twolevel", "two-level"), ("direct", "direct")):
        with pytest.raises(ValueError, match=f"an Arnoldi option; the {name} solver works on the period"):
            solve_pi_stationary(op, method=method, autonomous=True)
    with pytest.raises(ValueError, match="needs eps = 0"):
        solve_pi_stationary(SimpleNamespace(params=preset("table1"), K=4, grid=op.grid), autonomous=True)
