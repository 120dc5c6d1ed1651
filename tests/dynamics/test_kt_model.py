"""Time-varying mesh stiffness κ(t) = κ(1 + a cos(2πt + ψ)) through the whole model: kernels vs numpy twin,
the substepped RK4 flow vs the exact affine maps of permanent contact (``linear``), the orbit finder's
contact orbit and Floquet multipliers vs the monodromy matrix, and a = 0 giving today's numbers."""
import math

import numpy as np
import pytest

from taichi_gear.dynamics import flowmap
from taichi_gear.dynamics import orbits as orb
from taichi_gear import linear as stf
from taichi_gear.params import GearParams, ParamError, preset
from problems import contact_grid, gauss_on as _gauss_on

# permanent contact: the mean penetration 2πδ/κ(t) is > 6 σΘ from the free play (fast-relax damping)
CONTACT = GearParams(delta=3e-2, eps=1e-3, lam=1e-3, kappa_amp=0.3, kappa_phase=0.7)
T1A = preset("mesh-stiffness")


def test_parameters_are_checked():
    with pytest.raises(ParamError, match="kappa_amp"):
        GearParams(kappa_amp=1.0)
    with pytest.raises(ParamError, match="kappa_amp"):
        GearParams(kappa_amp=-0.1)
    with pytest.raises(ParamError, match="kappa_phase"):
        GearParams(kappa_phase=float("nan"))
    assert GearParams().kernel_args[-2:] == (0.0, 0.0) and not GearParams().time_varying
    assert T1A.time_varying and T1A.kappa_amp == 0.2


def test_kernel_equals_numpy_twin_with_crossings(ti_cpu, rng):
    n = 400
    th = rng.uniform(-1.2e-3, 1.2e-3, n)
    ph = rng.uniform(-3e-3, 3e-3, n)
    for dt in (0.1, -0.1, 0.37):
        a = flowmap.flow_events(th, ph, 0.3, dt, T1A, engine="taichi")
        b = flowmap.flow_events(th, ph, 0.3, dt, T1A, engine="numpy")
        scale = np.abs(b[0]).max(), np.abs(b[1]).max()
        assert np.abs(a[0] - b[0]).max() < 1e-12 * scale[0] and np.abs(a[1] - b[1]).max() < 1e-12 * scale[1]
        assert np.array_equal(a[2], b[2]) and np.array_equal(a[3], b[3])
        assert (a[2] + a[3]).sum() > 20           # the states do cross Θ = ±β


def test_flow_matches_the_exact_affine_map_in_contact(ti_cpu):
    """Deep in contact the step map is affine: z(1) = M z(0) + m (Gauss-Legendre order 8, round-off)."""
    mono = stf.monodromy(CONTACT)
    z0 = mono.fixed_point + np.array([[2e-4, 0.0], [0.0, 3e-3], [-1.5e-4, -2e-3]])
    th0, ph0 = z0[:, 0] + CONTACT.beta, z0[:, 1]
    th1, ph1 = flowmap.flow(th0, ph0, 0.0, 1.0, CONTACT)
    ref = z0 @ mono.M.T + mono.m
    dev = np.abs(z0 - mono.fixed_point).max(axis=0)      # size of the excursion that the map acts on
    err_u = np.abs(th1 - CONTACT.beta - ref[:, 0]).max() / dev[0]
    err_v = np.abs(ph1 - ref[:, 1]).max() / dev[1]
    print(f"\nRK4 substeps vs exact affine map over one period: {err_u:.2e} (Θ), {err_v:.2e} (Φ), relative")
    assert err_u < 1e-6 and err_v < 1e-6


def test_a_zero_is_the_constant_stiffness_flow(ti_cpu, rng):
    p0 = GearParams(kappa_amp=0.0, kappa_phase=1.3)
    th, ph = rng.uniform(-1e-3, 1e-3, 50), rng.uniform(-2e-3, 2e-3, 50)
    a = flowmap.flow(th, ph, 0.2, 0.25, p0)
    b = flowmap.flow(th, ph, 0.2, 0.25, GearParams())
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])     # the phase does not matter at a = 0


def test_contact_orbit_and_its_floquet_multipliers(ti_cpu):
    """The orbit finder on a time-varying contact: the period-1 contact orbit P(1, 0, 0) and the multipliers of
    the exact monodromy matrix (issue's accuracy 1e-6)."""
    res = orb.find_orbits(CONTACT, 1, shape=(24, 24), wall_shape=None)
    mono = stf.monodromy(CONTACT)
    contact = [o for o in res.orbits if (o.n_plus, o.n_minus) == (0, 0) and o.theta0 > CONTACT.beta]
    assert contact, orb.format_table(res.orbits)
    o = contact[0]
    assert abs(o.theta0 - CONTACT.beta - mono.fixed_point[0]) < 1e-8
    assert abs(o.phi0 - mono.fixed_point[1]) < 1e-7
    got = np.sort_complex(np.asarray(o.multipliers))
    ref = np.sort_complex(mono.multipliers)
    print(f"\nFloquet multipliers {got} vs monodromy {ref}")
    assert np.max(np.abs(got - ref)) < 1e-6
    assert o.stable == mono.stable


def test_exact_pdf_refuses_a_time_varying_stiffness():
    from taichi_gear.model import exact_stationary_pdf
    with pytest.raises(ValueError, match="kappa_amp"):
        exact_stationary_pdf(np.linspace(0, 1e-3, 8), np.linspace(-1e-3, 1e-3, 8), GearParams(eps=0.0, kappa_amp=0.1))


def _mathieu_multipliers_dop853(p):
    """Floquet multipliers of u'' + δu' + 2κ(1 + a cos(2πt + ψ))u = 0 over one period by scipy's DOP853 (the
    variational equation of permanent contact), independent of the package's flows."""
    from scipy.integrate import solve_ivp

    def rhs(t, y):
        k = 2 * p.kappa * (1 + p.kappa_amp * math.cos(2 * math.pi * t + p.kappa_phase))
        return [y[1], -p.delta * y[1] - k * y[0], y[3], -p.delta * y[3] - k * y[2]]
    s = solve_ivp(rhs, (0.0, 1.0), [1.0, 0.0, 0.0, 1.0], method="DOP853", rtol=1e-12, atol=1e-14)
    M = np.array([[s.y[0, -1], s.y[2, -1]], [s.y[1, -1], s.y[3, -1]]])
    return np.linalg.eigvals(M)


@pytest.mark.parametrize("kappa, inside", [(math.pi**2 / 2, True), (30.0, False), (110.0, False)])
def test_orbit_finder_stability_chart_matches_solve_ivp(ti_cpu, kappa, inside):
    """The damped Mathieu chart from the orbit finder: the contact orbit's multipliers (finite differences of the
    package's period map) against DOP853 on a point inside the first instability tongue (2κ ≈ π², period doubling)
    and outside. (Inside the second tongue the periodic contact orbit swings into the free play: it is no longer
    the Mathieu problem.)"""
    p = GearParams(beta=6e-4, delta=3e-2, eps=1e-4, lam=0.0, kappa=kappa, kappa_amp=0.3, kappa_phase=0.4)
    assert stf.monodromy(p).in_region                       # the periodic orbit stays in contact
    res = orb.find_orbits(p, 1, shape=(12, 12), wall_shape=None)
    contact = [o for o in res.orbits if (o.n_plus, o.n_minus) == (0, 0) and o.theta0 > p.beta]
    assert contact, orb.format_table(res.orbits)
    got = np.sort(np.abs(contact[0].multipliers))
    ref = np.sort(np.abs(_mathieu_multipliers_dop853(p)))
    print(f"\nκ = {kappa:.3f}: |μ| orbit finder {got}, DOP853 {ref}")
    assert np.max(np.abs(got - ref) / ref) < 1e-6
    assert contact[0].stable == (not inside) == bool(ref.max() < 1)


def _grid_moments(pdf, g):
    p = pdf / (pdf.sum() * g.cell_area)
    T, F = np.meshgrid(g.theta, g.phi, indexing="ij")
    a = g.cell_area
    m = np.array([(p * T).sum() * a, (p * F).sum() * a])
    dT, dF = T - m[0], F - m[1]
    C = np.array([[(p * dT * dT).sum(), (p * dT * dF).sum()], [(p * dT * dF).sum(), (p * dF * dF).sum()]]) * a
    return m, C



def test_stationary_pi_matches_the_periodic_gaussian(ti_cpu):
    """Permanent contact with κ(t): the stationary PI (``pi --stationary`` rules) at every phase against the exact
    periodic Gaussian (periodic orbit + periodic Lyapunov): means within 0.05 σ, variances within 3 %, L1 <= 0.03,
    and the earned status is not unreliable."""
    from taichi_gear.density.checked import run_stationary_checked
    from taichi_gear.grid import Grid
    r = run_stationary_checked(CONTACT, dt=0.25, shape=(96, 84))
    g = Grid.from_dict(r.meta["grid"])
    K = r.meta["steps_per_period"]
    pg = stf.periodic_gaussian(CONTACT, K=K)
    worst = np.zeros(3)
    for k in range(K):
        pdf = r.arrays["pdf"] if k == 0 else r.arrays["phases"][k - 1]
        m, C = _grid_moments(pdf, g)
        sd = np.sqrt(np.diag(pg.cov[k]))
        l1 = np.abs(pdf / (pdf.sum() * g.cell_area) - _gauss_on(g, pg.mean[k], pg.cov[k])).sum() * g.cell_area
        worst = np.maximum(worst, [np.max(np.abs(m - pg.mean[k]) / sd), np.max(np.abs(np.diag(C) / sd**2 - 1)), l1])
    print(f"\nPI vs periodic Gaussian, worst phase: mean {worst[0]:.2g} σ, variance {worst[1]:.2%}, L1 {worst[2]:.4f}; "
          f"status {r.status} ({r.message}); estimate {r.meta['error_estimate']['l1']:.4f}")
    assert worst[0] < 0.05 and worst[1] < 0.03 and worst[2] <= 0.03
    assert r.status != "unreliable" and r.meta["error_estimate"]["l1"] >= worst[2] * 0.5
    gm = r.meta["gear"]                      # force balance of a stationary periodic state: mean force = 4πδ
    assert abs(gm["force_mean"] / gm["force_static"] - 1) < 0.01, gm


def test_monte_carlo_keeps_the_periodic_gaussian(ti_cpu):
    """MC with κ(t) started from the periodic Gaussian at phase 0 (the correlation, 0.017, left out) is the periodic
    Gaussian again after 3 periods: means within 0.05 σ, variances within 3 % (2e4 paths: noise 1 %)."""
    from taichi_gear.ensemble.montecarlo import run_mc
    from taichi_gear.grid import Grid
    pg = stf.periodic_gaussian(CONTACT, K=4)
    m0, sd = pg.mean[0], np.sqrt(np.diag(pg.cov[0]))
    g = Grid(theta_min=m0[0] - 8 * sd[0], theta_max=m0[0] + 8 * sd[0], n_theta=32,
             phi_min=m0[1] - 8 * sd[1], phi_max=m0[1] + 8 * sd[1], n_phi=32)
    r = run_mc(CONTACT, g, dt=0.1, periods=3, paths=20000, init=f"gauss:{m0[0]},{m0[1]},{sd[0]},{sd[1]}",
               keep_paths=True, seed=3, progress=False)
    x, v = r.arrays["theta_paths"], r.arrays["phi_paths"]
    m = np.array([x.mean(), v.mean()])
    var = np.array([x.var(), v.var()])
    print(f"\nMC vs periodic Gaussian after 3 periods: mean {(m - m0) / sd} σ, variance {var / sd**2 - 1}")
    assert np.all(np.abs(m - m0) / sd < 0.05) and np.all(np.abs(var / sd**2 - 1) < 0.03)
    assert r.meta["stepper"] == "table"          # the k(t) contact maps tabulated per phase


@pytest.mark.parametrize("scheme", ["exact", "rk4", "em"])
def test_mc_kernel_equals_numpy_twin_with_kt(ti_cpu, scheme):
    """The MC kernel and its numpy twin on the same counter-based noise, with κ(t) (every scheme)."""
    from taichi_gear.kernels import mc as K
    from taichi_gear.reference import mc as R
    from taichi_gear.grid import default_grid
    p = T1A.replace(lam=1e-4)
    n, steps, dt = 64, 20, 0.05
    g = default_grid(p, (16, 12))
    rng = np.random.default_rng(7)
    th0, ph0 = rng.uniform(-9e-4, 9e-4, n), rng.uniform(-3e-3, 3e-3, n)
    th, ph = th0.copy(), ph0.copy()
    c = np.zeros((1,) + g.shape, np.int64)
    o = np.zeros(1, np.int64)
    ga = (g.theta_min, 1.0 / g.dtheta, g.phi_min, 1.0 / g.dphi)
    from taichi_gear.kernels import rng as KR
    K.advance(th, ph, 5, 0, n, 0, steps, dt, R.SCHEMES[scheme], *p.kernel_args, p.lam, 0, 0, c, o, *ga,
              KR.zig_tables().to_numpy(), 0)
    tr, pr, _, _ = R.advance(th0, ph0, p, seed=5, s0=0, nsteps=steps, dt=dt, scheme=scheme)
    assert np.abs(th - tr).max() < 1e-12 * np.abs(tr).max() and np.abs(ph - pr).max() < 1e-12 * np.abs(pr).max()


def test_gear_metrics_of_the_periodic_gaussian():
    """Gear metrics on the exact periodic Gaussian of permanent contact: the period-mean mesh force equals the
    drive torque 4πδ (force balance of a stationary periodic state), nothing separates, and the transmission
    error's mean and rms are those of the Gaussian."""
    from taichi_gear.metrics import gear_metrics
    K = 16
    pg = stf.periodic_gaussian(CONTACT, K=K)
    g = contact_grid(pg, (400, 200))
    phases = np.stack([_gauss_on(g, pg.mean[k], pg.cov[k]) for k in range(K)])
    gm = gear_metrics(phases, np.arange(K) / K, g.theta, g.phi, CONTACT)
    assert abs(gm["force_mean"] / gm["force_static"] - 1) < 2e-3     # trapezoid-in-time of a smooth periodic mean
    th_s = CONTACT.beta + 2 * np.pi * CONTACT.delta / CONTACT.kappa
    dte = pg.mean[:, 0] - th_s
    assert abs(gm["dte_mean"] - dte.mean()) < 1e-3 * np.sqrt(pg.cov[:, 0, 0].mean())
    assert abs(gm["dte_rms"] ** 2 / (dte**2 + pg.cov[:, 0, 0]).mean() - 1) < 1e-3
    # the Gaussian's tail reaches β (2.3e-6 of its mass lies below it): a tiny flux, and none at −β
    assert 0 < gm["separations_per_period"] < 1e-4 and gm["backside_impacts_per_period"] < 1e-30
    assert gm["force_q999"] > gm["force_q99"] > gm["force_q50"] > 0 and gm["dynamic_factor"] > 1


def test_cli_takes_the_stiffness_parameters(tmp_path, capsys):
    """--set kappa_amp / kappa_phase on a command, bad values exit 2 naming the parameter, and a = 0 with any
    phase gives the numbers of the constant-stiffness model bit for bit."""
    from taichi_gear import cli
    from taichi_gear.io import read_result
    assert cli.main(["mc", "--out", str(tmp_path / "bad"), "--set", "kappa_amp=1.5", "--paths", "100"]) == 2
    assert "kappa_amp" in capsys.readouterr().err
    base = ["mc", "--paths", "2000", "--periods", "2", "--grid", "24x16", "--quiet"]
    assert cli.main(base + ["--out", str(tmp_path / "a")]) == 0
    assert cli.main(base + ["--out", str(tmp_path / "b"), "--set", "kappa_amp=0", "--set", "kappa_phase=2.0"]) == 0
    a, ma = read_result(tmp_path / "a")
    b, mb = read_result(tmp_path / "b")
    assert np.array_equal(a["pdf"], b["pdf"]) and mb["params"]["kappa_phase"] == 2.0
    assert cli.main(base + ["--out", str(tmp_path / "c"), "--preset", "mesh-stiffness"]) == 0
    c, mc_ = read_result(tmp_path / "c")
    assert mc_["params"]["kappa_amp"] == 0.2 and not np.array_equal(a["pdf"], c["pdf"])
