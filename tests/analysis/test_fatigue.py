"""Exceedance and fatigue of the mesh force (analysis.fatigue): at ε = 0 against Rice's closed-form rate of the exact
stationary PDF with a tolerance from the grid, the resolution's end at the box edge and at an injected numerical
floor; Rychlik's narrow-band damage against Bendat's closed form for Gaussian spectra and for the exact PDF; and
against Monte Carlo force paths (ensemble.force_paths): rainflow within the narrow-band bound, the crossing rates,
the per-cycle exceedance and contact loss within their standard errors and Boole's bound."""
import math

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.special import gammaincc

from problems import exact_theta_marginal, rice_rate_tolerance, stationary_masses_eps0
from taichi_gear.analysis import fatigue as fa
from taichi_gear.grid import Grid
from taichi_gear.model import exact_stationary_pdf
from taichi_gear.params import GearParams, ParamError

P0 = GearParams(eps=0.0, delta=3e-2, lam=1e-3)   # σΘ = 2.75e-4, offset 6.2 σΘ: F is Gaussian up to 1e-10, ~30 periods
P_LOSS = P0.replace(lam=2e-3)                     # offset 3.1 σΘ: about 0.02 separations per period
SIGMAS_THETA, SIGMAS_PHI = 8.0, 7.0               # box beyond the contact blob and in Φ: mass outside < 1e-12
SAFETY = 1.5                                      # the grid bounds hold the leading terms; this covers the next
Z_MAX = 3.0                                       # Monte Carlo agreement: within this many standard errors
MC_DT = 0.05                                      # Monte Carlo step (exact flow; the step spaces the noise kicks)
STATIC = 4 * math.pi * P0.delta


def _box(p, n_theta, n_phi, top=SIGMAS_THETA):
    b, st, sp = p.beta, p.sigma_theta, p.sigma_phi
    return Grid(theta_min=-b - SIGMAS_THETA * st, theta_max=b + p.contact_offset + top * st, n_theta=n_theta,
                phi_min=-SIGMAS_PHI * sp, phi_max=SIGMAS_PHI * sp, n_phi=n_phi)


# ---- the exact ε = 0 rates: ν⁺(F) = p_Θ(β + F/2κ) σΦ/√(2π), p_Θ ∝ exp(−(2δ/λ²) V(Θ)) ---------------------------
def _exact_rates(p, forces):
    p_theta = exact_theta_marginal(p)[0]
    return np.array([p_theta(p.beta + f / (2 * p.kappa)) for f in forces]) * p.sigma_phi / math.sqrt(2 * math.pi)


def test_eps0_exceedance_matches_rice_in_closed_form():
    p = P0
    g = _box(p, 400, 200)
    pdf = exact_stationary_pdf(g.theta, g.phi, p)
    ex = fa.exceedance(pdf, [0.0], g.theta, g.phi, p)
    p_theta, w, curvature, z = exact_theta_marginal(p)
    x = p.beta + ex.levels / (2 * p.kappa)
    exact = _exact_rates(p, ex.levels)
    tol = np.array([rice_rate_tolerance(g, xi, w, curvature, p.sigma_phi, safety=SAFETY, samples=101) for xi in x])
    err = np.abs(ex.rates / exact - 1)
    assert np.all(err <= tol), (err.max(), tol[np.argmax(err / tol)])
    # the start term q₀(F) = P(Θ > x) at phase 0: the cell-fraction rule errs by at most the partial cell's mass
    q0 = np.array([quad(w, xi, p.beta + 40 * p.sigma_theta, epsabs=0)[0] / z for xi in x])
    part = np.array([g.dtheta * max(p_theta(y) for y in np.linspace(xi - g.dtheta, xi + g.dtheta, 21)) for xi in x])
    assert np.all(np.abs(ex.p_start - q0) <= SAFETY * part)
    # P(F_max > F) = 1 − (1 − q₀) exp(−ν⁺): the same formula on the exact ν⁺ and q₀, within the propagated bounds
    p_exact = 1 - (1 - q0) * np.exp(-exact)
    bound = tol * exact * (1 - q0) * np.exp(-exact) * 1.01 + SAFETY * part
    assert np.all(np.abs(ex.p_cycle - p_exact) <= bound)
    # the 8σ box resolves the tail below p_min: the curve stops at the first level under it, status ok
    assert ex.end == "p_min reached" and ex.status == "ok"
    assert ex.p_cycle[-1] < fa.EXCEEDANCE_MIN <= ex.p_cycle[-2]
    assert ex.resolved_to > ex.levels[-1]


def test_the_box_edge_ends_the_resolution():
    """A box that ends 3.5 σΘ above the static deflection: the tail is cut there, so the rates are resolved while
    they exceed FLOOR_MARGIN times the rate at the outermost node, and the curve stops short of p_min (warning).
    For the Gaussian contact rates that level F* solves (F_N − μ)² − (F* − μ)² = 2σ_F² ln FLOOR_MARGIN."""
    p = P0
    g = _box(p, 300, 200, top=3.5)
    pdf = exact_stationary_pdf(g.theta, g.phi, p)
    ex = fa.exceedance(pdf, [0.0], g.theta, g.phi, p)
    assert ex.limit == "box edge" and ex.end == "box edge" and ex.status == "warning"
    assert ex.p_cycle[-1] > fa.EXCEEDANCE_MIN and ex.levels[-1] == ex.resolved_to
    mu, sf = STATIC, 2 * p.kappa * p.sigma_theta
    f_node = 2 * p.kappa * (g.theta[-1] - p.beta)
    f_star = mu + math.sqrt((f_node - mu) ** 2 - 2 * sf**2 * math.log(fa.FLOOR_MARGIN))
    h = float(ex.levels[1] - ex.levels[0])
    assert abs(ex.resolved_to - f_star) <= 2 * h, (ex.resolved_to, f_star, h)


def test_negative_values_set_the_numerical_floor():
    """An undershoot −η·max p on the Φ > 0 half of every column: the rates it spoils by up to its flux are cut where
    they fall to FLOOR_MARGIN times that flux; every level kept is within 1/FLOOR_MARGIN of the clean rate."""
    p = P0
    g = _box(p, 400, 200)
    pdf = exact_stationary_pdf(g.theta, g.phi, p)
    clean = fa.crossing_spectrum(pdf, [0.0], g.theta, g.phi, p)
    bad = pdf - 1e-8 * pdf.max() * (g.phi > 0)[None, :]
    spec = fa.crossing_spectrum(bad, [0.0], g.theta, g.phi, p)
    assert spec.limits == dict(low="numerical floor", high="numerical floor")
    r = spec.resolved
    assert np.all(np.abs(spec.rates[r] / clean.rates[r] - 1) <= 1 / fa.FLOOR_MARGIN)
    assert spec.resolved_range[1] < clean.resolved_range[1]
    ex = fa.exceedance(bad, [0.0], g.theta, g.phi, p, spectrum=spec)
    assert ex.end == "numerical floor" and ex.status == "warning" and ex.p_cycle[-1] > fa.EXCEEDANCE_MIN


# ---- narrow-band damage -----------------------------------------------------------------------------------
@pytest.mark.parametrize("m", [1.0, 3.0, 6.0, 8.7])
def test_rychlik_damage_of_a_gaussian_spectrum_is_bendats(m):
    """ν⁺(u) = ν₀ exp(−u²/2σ²) on uniform levels: the trapezoidal D_NB against ν₀(2√2σ)^m Γ(1 + m/2)/K, within
    the Richardson estimate of its O(h²) error (the difference from the rule on twice the spacing, x 4/3)."""
    sn = fa.SNCurve(m=m, s_ref=0.7, n_ref=3.0)
    sigma, nu0 = 0.3, 2.5
    exact = fa.gaussian_damage(sigma, nu0, sn)
    u = np.linspace(-9 * sigma, 9 * sigma, 721)
    d = fa.crossing_damage(u, nu0 * np.exp(-u**2 / (2 * sigma**2)), sn)
    d2 = fa.crossing_damage(u[::2], nu0 * np.exp(-u[::2]**2 / (2 * sigma**2)), sn)
    assert abs(d - exact) <= SAFETY * 4 / 3 * abs(d - d2) + 1e-12 * exact, (d, exact, d2)


@pytest.mark.parametrize("m", [3.0, 6.0])
def test_eps0_narrow_band_damage_is_the_gaussian_closed_form(m):
    """At ε = 0 the drive-side force 2κ(Θ − β) of the exact PDF is Gaussian (σ_F = 2κσΘ, mean 4πδ, ν₀ = ω/2π) above
    F = 0, 6.2 σ_F below its mean. D_NB is monotone and homogeneous in ν⁺, so rates within a factor 1 ± tol(u) of
    the exact ones give a damage within D(ν(1 ± tol)) of the exact one; add the trapezoidal error (the same rule on
    the exact Gaussian rates) and the cycles beyond F = 0 (a Gaussian tail fraction)."""
    p = P0
    g = _box(p, 400, 200)
    pdf = exact_stationary_pdf(g.theta, g.phi, p)
    sn = fa.SNCurve(m=m, s_ref=STATIC)
    spec = fa.crossing_spectrum(pdf, [0.0], g.theta, g.phi, p)
    nb = fa.narrow_band_damage(spec, sn)
    sf, nu0 = 2 * p.kappa * p.sigma_theta, p.omega / (2 * math.pi)
    exact = fa.gaussian_damage(sf, nu0, sn)
    u = spec.levels[spec.resolved]
    _, w, curvature, _ = exact_theta_marginal(p)
    nu_ex = _exact_rates(p, u)
    tol = np.array([rice_rate_tolerance(g, p.beta + f / (2 * p.kappa), w, curvature, p.sigma_phi, safety=SAFETY,
                                        samples=101) for f in u])
    grid_err = fa.crossing_damage(u, nu_ex * (1 + tol), sn) - fa.crossing_damage(u, nu_ex, sn)
    c = stationary_masses_eps0(p)["upper"]          # the contact rates are c·ν₀ exp(−(F − μ)²/2σ_F²)
    trap = abs(fa.crossing_damage(u, c * nu0 * np.exp(-(u - STATIC) ** 2 / (2 * sf**2)), sn) - exact)
    cut = exact * gammaincc(1 + m / 2, (STATIC / sf) ** 2 / 2)
    assert abs(nb.damage - exact) <= grid_err + trap + cut, (nb.damage / exact - 1, grid_err / exact)
    assert nb.status == "ok" and nb.tail_loss < 1e-4
    assert nb.cycles_per_period == pytest.approx(nu0, rel=float(tol.min()) + 1e-3)


def test_bad_input_is_named():
    g = _box(P0, 40, 20)
    pdf = exact_stationary_pdf(g.theta, g.phi, P0)
    with pytest.raises(ParamError, match="S-N curve m = 0.5"):
        fa.SNCurve(m=0.5, s_ref=1.0)
    with pytest.raises(ParamError, match="S-N curve s_ref"):
        fa.SNCurve(m=3.0, s_ref=0.0)
    with pytest.raises(ParamError, match="cycle"):
        fa.exceedance(pdf, [0.0], g.theta, g.phi, P0, cycle=0.0)
    with pytest.raises(ParamError, match="p_min"):
        fa.exceedance(pdf, [0.0], g.theta, g.phi, P0, p_min=1.5)
    with pytest.raises(ParamError, match="uniformly"):
        fa.crossing_damage([0.0, 1.0, 3.0], [1.0, 1.0, 1.0], fa.SNCurve(m=3.0, s_ref=1.0))
    with pytest.raises(ParamError, match="times"):
        fa.crossing_spectrum(np.stack([pdf] * 2), [0.5], g.theta, g.phi, P0)


# ---- Monte Carlo -----------------------------------------------------------------------------------------
def _mc(p, g, pdf, paths, periods, seed):
    from taichi_gear.ensemble.crossings import sample_pdf
    from taichi_gear.ensemble.force_paths import force_paths
    rng = np.random.default_rng(seed)
    th, ph = sample_pdf(pdf, g, paths, rng)          # the exact stationary PDF: the paths stay stationary
    return force_paths(p, th, ph, dt=MC_DT, periods=periods, rng=rng)


def test_monte_carlo_rainflow_within_the_narrow_band_bound(ti_cpu):
    """4000 paths x 40 periods from the exact ε = 0 PDF. Rainflow damage against the narrow band of the PDF: a
    narrow-band force (δ/ω = 0.002), so the ratio is 1 within its standard error; Rychlik's bound holds path by
    path against the paths' own crossing spectrum; the crossing rates of force levels match the closed form; the
    per-cycle exceedance obeys Boole's bound q₀ + ν⁺ and the Poisson formula overestimates it (conservative)."""
    p = P0
    g = _box(p, 400, 200)
    pdf = exact_stationary_pdf(g.theta, g.phi, p)
    periods = 40
    fp = _mc(p, g, pdf, 4000, periods, seed=11)
    spec = fa.crossing_spectrum(pdf, [0.0], g.theta, g.phi, p)
    for m in (3.0, 6.0):
        sn = fa.SNCurve(m=m, s_ref=STATIC)
        c = fa.compare_damage(fa.narrow_band_damage(spec, sn), fa.rainflow_damage(fp.reversals, sn, periods))
        assert abs(c["ratio"] - 1) <= Z_MAX * c["ratio_se"], c
        # Rychlik's inequality on the same series: every rainflow cycle of range > v − u up-crosses [u, v]
        lv = np.linspace(-0.1, 1.0, 2201)
        own = fa.crossing_damage(lv, fa.path_crossing_rates(fp.reversals, lv, periods)[0], sn)
        assert c["rainflow"] <= own * (1 + 1e-2), (c["rainflow"], own)
    sf = 2 * p.kappa * p.sigma_theta
    levels = STATIC + sf * np.array([0.0, 1.0, 2.0, 3.0])     # each with thousands of crossings in the run
    rate, se = fa.path_crossing_rates(fp.reversals, levels, periods)
    exact = _exact_rates(p, levels)
    assert np.all(np.abs(rate - exact) <= Z_MAX * se + 1e-3 * exact), ((rate - exact) / se)
    ex = fa.exceedance(pdf, [0.0], g.theta, g.phi, p)
    pc, pse = fa.cycle_exceedance(fp.period_max, levels)
    idx = np.searchsorted(ex.levels, levels)
    assert np.all(pc <= ex.p_start[idx] + ex.rates[idx] + Z_MAX * pse)     # Boole: P(max > F) <= q₀ + E N⁺
    high = levels > STATIC + 1.5 * sf
    assert np.all(ex.p_cycle[idx][high] >= pc[high] - Z_MAX * pse[high])   # Poisson: conservative at high levels


def _aligned(p, n_theta, n_phi):
    """``_box`` moved so that Θ = β is a cell edge (the first-passage solve absorbs whole cells)."""
    g = _box(p, n_theta, n_phi)
    lo = p.beta - math.ceil((p.beta - g.theta_min) / g.dtheta) * g.dtheta
    return Grid(theta_min=lo, theta_max=lo + n_theta * g.dtheta, n_theta=n_theta, phi_min=g.phi_min,
                phi_max=g.phi_max, n_phi=n_phi)


def test_monte_carlo_contact_loss_and_separations(ti_cpu):
    """λ = 2e-3: the static deflection 3.1 σΘ above β, about 0.02 separations per period. 4000 paths x 40 periods:
    entries into drive contact per period against PI's separations (equal rates in a stationary state); the
    fraction of cycles with a contact loss within Boole's bound P(Θ(0) <= β) + ν_sep, below the Poisson form
    (separations cluster), and equal to the PI first passage within the standard error plus its monitoring bias
    (the change from 32 to 64 looks per period); rainflow <= narrow band."""
    p = P_LOSS
    g = _aligned(p, 400, 200)
    pdf = exact_stationary_pdf(g.theta, g.phi, p)
    periods = 40
    fp = _mc(p, g, pdf, 4000, periods, seed=13)
    cl = fa.contact_loss(pdf, [0.0], g.theta, g.phi, p)
    sep = fp.entries_drive / periods
    assert abs(sep.mean() - cl["separations_per_period"]) <= Z_MAX * sep.std(ddof=1) / math.sqrt(sep.size)
    lost = fp.contact_lost.mean(axis=1)
    se = lost.std(ddof=1) / math.sqrt(lost.size)
    assert 0 < lost.mean() <= cl["p_free_start"] + cl["separations_per_period"] + Z_MAX * se
    assert cl["p_cycle"] >= lost.mean() - Z_MAX * se                          # Poisson: conservative
    fp64 = fa.contact_loss_first_passage(p, g, pdf, steps=64)
    fp32 = fa.contact_loss_first_passage(p, g, pdf, steps=32)
    assert fp32["p_cycle"] <= fp64["p_cycle"] < cl["p_cycle"]                 # more looks find more excursions
    bias = fp64["p_cycle"] - fp32["p_cycle"]
    assert abs(lost.mean() - fp64["p_cycle"]) <= Z_MAX * se + bias, (lost.mean(), se, fp64["p_cycle"], bias)
    assert fp64["p_free_start"] == pytest.approx(cl["p_free_start"], rel=1e-9)
    sn = fa.SNCurve(m=3.0, s_ref=4 * math.pi * p.delta)
    spec = fa.crossing_spectrum(pdf, [0.0], g.theta, g.phi, p)
    c = fa.compare_damage(fa.narrow_band_damage(spec, sn), fa.rainflow_damage(fp.reversals, sn, periods))
    assert c["ratio"] <= 1 + Z_MAX * c["ratio_se"], c


def test_gear_metrics_contact_loss_per_cycle_is_the_poisson_form():
    """meta['gear']'s contact loss per mesh cycle (``metrics.gear_metrics``: the flux at β and the region masses)
    equals ``fatigue.contact_loss`` (Rice's rates and the cell-fraction masses, another path through the code) on
    the exact ε = 0 PDF, lies between P(Θ(0) <= β) and Boole's bound, and is None for a run without separations."""
    from taichi_gear.metrics import contact_loss_per_cycle, gear_metrics
    p = P_LOSS
    g = _aligned(p, 400, 200)
    pdf = exact_stationary_pdf(g.theta, g.phi, p)
    gm = gear_metrics(pdf[None], [0.0], g.theta, g.phi, p)
    cl = fa.contact_loss(pdf, [0.0], g.theta, g.phi, p)
    assert gm["free_at_cycle_start"] == pytest.approx(cl["p_free_start"], rel=1e-9)
    assert gm["contact_loss_per_cycle"] == pytest.approx(cl["p_cycle"], rel=1e-6)
    q, s = gm["free_at_cycle_start"], gm["separations_per_period"]
    assert q < gm["contact_loss_per_cycle"] < q + s
    assert contact_loss_per_cycle(None, q) is None and contact_loss_per_cycle(s, None) is None


def test_dropping_monotone_samples_keeps_cycles_and_crossings(rng):
    """force_paths keeps only the samples that can be reversals (plateaus of F = 0 in free play included): the
    rainflow cycles and the level crossings of the kept samples are those of the whole series."""
    import rainflow
    from taichi_gear.ensemble.force_paths import _keep
    x = np.cumsum(rng.standard_normal((3, 400)), axis=1)
    x[:, 100:130] = 0.0                               # a plateau, as F in free play
    keep = _keep(x)
    assert keep.sum() < 0.8 * x.size
    levels = np.linspace(x.min(), x.max(), 57)
    for row, k in zip(x, keep):
        full = sorted((round(r, 12), c) for r, _, c, _, _ in rainflow.extract_cycles(row))
        kept = sorted((round(r, 12), c) for r, _, c, _, _ in rainflow.extract_cycles(row[k]))
        assert full == kept
        counts = ((row[:-1, None] < levels) & (row[1:, None] >= levels)).sum(axis=0)
        np.testing.assert_array_equal(fa.path_crossing_rates([row[k]], levels, 1)[0], counts)
