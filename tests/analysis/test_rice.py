"""Level-crossing rates from the joint PDF (analysis.rice): against the closed form of the exact ε = 0 PDF with a
tolerance from the grid, against the impact rates (the same flux), and against Monte Carlo crossing counts at
ε = 0 and ε > 0 (stationary and time-stepped)."""
import math

import numpy as np
import pytest
from scipy.stats import norm

from problems import exact_theta_marginal, rice_rate_tolerance
from taichi_gear.analysis import rice
from taichi_gear.metrics import impact_rates
from taichi_gear.grid import Grid
from taichi_gear.model import exact_stationary_pdf
from taichi_gear.params import GearParams, ParamError

P0 = GearParams(eps=0.0, lam=1e-4)   # σΘ = 2.75e-4, σΦ = 4.08e-3: a fast, well-resolved case
SIGMAS_THETA, SIGMAS_PHI = 8.0, 7.0  # box beyond the contacts and in Φ: the mass outside is below 1e-12
MC_DT = 0.05                          # Monte Carlo step (the exact flow: the step only spaces the noise kicks)
HERMITE_SAMPLES = 8                   # samples of the cubic Hermite path per Monte Carlo step for the counter
Z_MAX = 3.0                           # Monte Carlo agreement: within this many standard errors


def _box(p, n_theta, n_phi):
    b, st, sp = p.beta, p.sigma_theta, p.sigma_phi
    return Grid(theta_min=-b - SIGMAS_THETA * st, theta_max=b + p.contact_offset + SIGMAS_THETA * st, n_theta=n_theta,
                phi_min=-SIGMAS_PHI * sp, phi_max=SIGMAS_PHI * sp, n_phi=n_phi)


def _levels(p):
    b, st = p.beta, p.sigma_theta
    return np.array([-b - st, -b, 0.0, b, b + st, b + 2 * st])


# ---- the exact ε = 0 rate: ν⁺(x) = p_Θ(x) σΦ/√(2π), p_Θ ∝ exp(−(2δ/λ²) V(Θ)) ---------------------------------
@pytest.mark.parametrize("n", [100, 200, 400])
def test_eps0_rates_match_the_closed_form_within_the_grid_error(n):
    p = P0
    g = _box(p, n, n // 2)          # an even Φ count: Φ = 0 is a cell edge
    pdf = exact_stationary_pdf(g.theta, g.phi, p)
    levels = _levels(p)
    p_theta, w, curvature, _ = exact_theta_marginal(p)
    exact = np.array([p_theta(x) for x in levels]) * p.sigma_phi / math.sqrt(2 * math.pi)
    up = rice.crossing_rates(pdf, g.theta, g.phi, levels)
    down = rice.crossing_rates(pdf, g.theta, g.phi, levels, rice.DOWN)
    tol = np.array([rice_rate_tolerance(g, x, w, curvature, p.sigma_phi) for x in levels])
    err = np.abs(up / exact - 1)
    assert np.all(err <= tol), (err, tol)
    np.testing.assert_allclose(down, up, rtol=1e-12)   # p even in Φ: as many down- as up-crossings
    # period mean of K equal phases, and a window over constant snapshots: the same rate
    per = rice.period_crossing_rates(np.stack([pdf] * 4), np.arange(1, 5) / 4, g.theta, g.phi, levels=levels)
    np.testing.assert_allclose(per["mean"], up, rtol=1e-14)
    win = rice.window_crossings(np.stack([pdf] * 3), [0.0, 0.5, 2.0], g.theta, g.phi, levels=levels)
    np.testing.assert_allclose(win["expected"], 2.0 * up, rtol=1e-14)


def test_impact_rates_are_the_rates_at_plus_minus_beta():
    p = P0.replace(eps=1e-3)
    g = _box(p, 120, 60)
    rng = np.random.default_rng(1)
    pdf = exact_stationary_pdf(g.theta, g.phi, P0) * (1 + 0.2 * rng.random(g.shape))    # not symmetric in Φ
    imp = impact_rates(pdf, g.theta, g.phi, p.beta)
    assert rice.crossing_rates(pdf, g.theta, g.phi, p.beta)[0] == imp["upper"]
    assert rice.crossing_rates(pdf, g.theta, g.phi, -p.beta, rice.DOWN)[0] == imp["lower"]
    f = rice.force_crossing_rates(pdf, g.theta, g.phi, [0.0, 1e-2], p)
    assert (f["drive"][0], f["back"][0]) == (imp["upper"], imp["lower"])
    np.testing.assert_allclose(f["theta_drive"], [p.beta, p.beta + 1e-2 / (2 * p.kappa)], rtol=1e-15)
    assert f["drive"][1] == rice.crossing_rates(pdf, g.theta, g.phi, p.beta + 1e-2 / (2 * p.kappa))[0]
    assert f["back"][1] == rice.crossing_rates(pdf, g.theta, g.phi, -p.beta - 1e-2 / (2 * p.kappa), rice.DOWN)[0]


def test_a_moving_force_level_counts_the_relative_velocity():
    """κ(t) = κ(1 + a cos(2πt + ψ)) moves the Θ level of a force; on a PDF uniform in Θ and N(0, σ²) in Φ the
    up-crossing rate of a level moving at v is σ φ(v/σ) − v (1 − Φ(v/σ)) times the density in Θ."""
    p = GearParams(kappa_amp=0.5, kappa_phase=0.3, lam=1e-4)
    s = 4e-3
    g = Grid(theta_min=-3e-3, theta_max=3e-3, n_theta=64, phi_min=-10 * s, phi_max=10 * s, n_phi=4000)
    pdf = np.ones(g.n_theta)[:, None] * norm.pdf(g.phi / s)[None, :]
    F, t = 0.25, 0.2
    lv = rice.force_levels([F], p, t)
    h = 1e-7                                          # the level's speed against a numerical derivative
    speed = (rice.force_levels([F], p, t + h)["drive"] - rice.force_levels([F], p, t - h)["drive"]) / (2 * h)
    np.testing.assert_allclose(lv["drive_speed"], speed, rtol=1e-6)
    v = lv["drive_speed"][0]
    assert abs(v) > 0.3 * s
    r = rice.force_crossing_rates(pdf, g.theta, g.phi, [F], p, t)["drive"][0]
    exact = (s * norm.pdf(v / s) - v * norm.sf(v / s)) / (g.theta_max - g.theta_min)
    assert r == pytest.approx(exact, rel=1e-5)


@pytest.mark.parametrize("call,match", [
    (lambda pdf, g: rice.crossing_rates(pdf, g.theta, g.phi, 0.0, direction=0), "direction"),
    (lambda pdf, g: rice.crossing_rates(pdf, g.theta, g.phi, [0.0, math.nan]), "levels"),
    (lambda pdf, g: rice.force_crossing_rates(pdf, g.theta, g.phi, [-1.0], P0), "F >= 0"),
    (lambda pdf, g: rice.period_crossing_rates(np.stack([pdf] * 2), [0.5], g.theta, g.phi, levels=[0.0]), "times"),
    (lambda pdf, g: rice.period_crossing_rates(pdf, [1.0], g.theta, g.phi, levels=[0.0], forces=[0.0]), "exactly one"),
    (lambda pdf, g: rice.period_crossing_rates(pdf, [1.0], g.theta, g.phi, forces=[0.0]), "params"),
    (lambda pdf, g: rice.window_crossings(np.stack([pdf] * 2), [1.0, 1.0], g.theta, g.phi, levels=[0.0]),
     "increasing"),
])
def test_bad_input_is_named(call, match):
    g = _box(P0, 32, 16)
    with pytest.raises(ParamError, match=match):
        call(exact_stationary_pdf(g.theta, g.phi, P0), g)


# ---- Monte Carlo ----------------------------------------------------------------------------------------
def _hermite_weights(m=HERMITE_SAMPLES):
    s = np.linspace(0.0, 1.0, m + 1)
    return np.stack([2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s, -2 * s**3 + 3 * s**2, s**3 - s**2])


def mc_level_crossings(p, theta, phi, levels, *, periods, rng, dt=MC_DT):
    """Up-crossings per period of Θ levels by Monte Carlo paths from the phase-0 states (theta, phi), an
    independent counter: the exact deterministic flow over each step (``flowmap.flow``), then Φ += λ√Δt Z, and
    between the step ends the path is the cubic Hermite curve through (Θ, Φ = dΘ/dt) at both ends, sampled
    HERMITE_SAMPLES times. Returns (rates (L,), standard errors over paths (L,))."""
    from taichi_gear.dynamics.flowmap import flow
    K = round(1 / dt)
    hw = _hermite_weights()
    th, ph = np.array(theta, float), np.array(phi, float)
    counts = np.zeros((len(levels), th.size))
    sd = p.lam * math.sqrt(dt)
    for s in range(K * periods):
        th1, ph1 = flow(th, ph, (s % K) * dt, dt, p)
        path = hw[0][:, None] * th + hw[1][:, None] * (dt * ph) + hw[2][:, None] * th1 + hw[3][:, None] * (dt * ph1)
        for k, x in enumerate(levels):
            counts[k] += ((path[:-1] < x) & (path[1:] >= x)).sum(axis=0)
        th, ph = th1, ph1 + sd * rng.standard_normal(th.size)
    counts /= periods
    return counts.mean(axis=1), counts.std(axis=1, ddof=1) / math.sqrt(th.size)


def _check(rate, mc, se, what):
    z = (mc - rate) / se
    assert np.all(np.abs(z) < Z_MAX), f"{what}: PI {rate}, MC {mc} +- {se}, z {np.round(z, 2)}"


def test_eps0_rates_match_monte_carlo(ti_cpu):
    """Paths from the exact stationary PDF (it stays stationary): 10 000 paths over 10 periods."""
    from taichi_gear.ensemble.crossings import mc_crossing_rates, sample_pdf
    p = P0
    g = _box(p, 400, 200)
    pdf = exact_stationary_pdf(g.theta, g.phi, p)
    levels = _levels(p)
    rng = np.random.default_rng(7)
    th, ph = sample_pdf(pdf, g, 10_000, rng)
    up = rice.crossing_rates(pdf, g.theta, g.phi, levels)
    mc, se = mc_level_crossings(p, th, ph, levels, periods=10, rng=rng)
    _check(up, mc, se, "levels")
    c = mc_crossing_rates(p, th, ph, dt=MC_DT, periods=10, rng=rng)     # the package's own counts at ±β
    _check(np.array([up[3], rice.crossing_rates(pdf, g.theta, g.phi, -p.beta, rice.DOWN)[0]]),
           np.array([c["upper"], c["lower"]]), np.array([c["upper_se"], c["lower_se"]]), "impacts")


def test_time_stepped_eps_positive_rates_match_monte_carlo(ti_cpu):
    """ε = 5e-3 switched on at t = 0 on the ε = 0 stationary PDF: the expected crossings over 5 periods from the
    PI snapshots (every step) against 10 000 Monte Carlo paths from the same start."""
    from taichi_gear.density.pathint import run_pi
    from taichi_gear.ensemble.crossings import mc_crossing_rates, sample_pdf
    p = P0.replace(eps=5e-3)
    g = _box(p, 200, 100)
    pdf0 = exact_stationary_pdf(g.theta, g.phi, P0)
    levels = _levels(p)
    periods = 5
    r = run_pi(p, g, dt=MC_DT, periods=periods, init=pdf0, snapshots_per_period=round(1 / MC_DT), progress=False,
               diagnostics=False)
    a = r.arrays
    win = rice.window_crossings(a["snapshots"], a["snapshot_times"], g.theta, g.phi, levels=levels)
    assert a["snapshot_times"][0] == 0.0 and a["snapshot_times"][-1] == pytest.approx(periods)
    eps0 = rice.crossing_rates(pdf0, g.theta, g.phi, levels)
    assert np.all(win["mean"][[0, 5]] > 1.3 * eps0[[0, 5]])      # the forcing raises the contact crossings
    rng = np.random.default_rng(3)
    th, ph = sample_pdf(pdf0, g, 10_000, rng)
    mc, se = mc_level_crossings(p, th, ph, levels, periods=periods, rng=rng)
    _check(win["mean"], mc, se, "levels")
    c = mc_crossing_rates(p, th, ph, dt=MC_DT, periods=periods, rng=rng)
    _check(win["mean"][3], c["upper"], c["upper_se"], "upper impacts")


@pytest.mark.slow
def test_stationary_eps_positive_period_rates_match_monte_carlo(ti_cpu):
    """The periodic stationary PDF at ε = 5e-3 (two-level solver, 200x100, ~12 s): the period-mean rates at Θ
    and force levels against Monte Carlo paths from its phase 0 over 10 periods."""
    from taichi_gear.density.stationary import run_stationary
    from taichi_gear.ensemble.crossings import mc_crossing_rates, sample_pdf
    p = P0.replace(eps=5e-3)
    g = _box(p, 200, 100)
    r = run_stationary(p, g, dt=MC_DT, progress=False)
    assert r.ok, r.message
    a = r.arrays
    K = a["phases"].shape[0]
    times = (np.arange(K) + 1.0) / K
    levels = _levels(p)
    per = rice.period_crossing_rates(a["phases"], times, g.theta, g.phi, levels=levels)
    forces = np.array([0.0, 2 * p.kappa * p.sigma_theta])
    fr = rice.period_crossing_rates(a["phases"], times, g.theta, g.phi, forces=forces, params=p)
    assert fr["drive_mean"][0] == pytest.approx(r.meta["metrics"]["impacts_upper"], rel=1e-12)
    rng = np.random.default_rng(5)
    th, ph = sample_pdf(a["pdf"], g, 10_000, rng)
    theta_drive = rice.force_levels(forces, p)["drive"]                 # constant κ: fixed levels
    mc, se = mc_level_crossings(p, th, ph, np.concatenate([levels, theta_drive]), periods=10, rng=rng)
    _check(np.concatenate([per["mean"], fr["drive_mean"]]), mc, se, "levels and drive-side forces")
    c = mc_crossing_rates(p, th, ph, dt=MC_DT, periods=10, rng=rng)
    _check(np.array([per["mean"][3], fr["back_mean"][0]]), np.array([c["upper"], c["lower"]]),
           np.array([c["upper_se"], c["lower_se"]]), "impacts")
