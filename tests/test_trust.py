"""Earned status (trust), the box/grid/step chosen from the physics (autogrid), the error estimate (checked)."""
import json
import math

import numpy as np
import pytest

from taichi_gear import trust
from taichi_gear.params import GearParams


# ---- status rules ------------------------------------------------------------------------------------
def test_clean_diagnostics_are_ok():
    v = trust.assess(lam=1e-4, mass_left=1e-5, neg_mass=1e-6, r=0.01, solver_status="ok", error_estimate=0.001)
    assert v.status == "ok" and v.reasons == []


@pytest.mark.parametrize("kw, word", [
    (dict(lam=0.0), "lam = 0"),
    (dict(mass_left=0.02), "left the grid"),
    (dict(neg_mass=0.05), "negative mass"),
    (dict(r=1.0), "numerical diffusion"),
    (dict(r=-1.5), "numerical diffusion"),
    (dict(r=math.inf), "numerical diffusion"),
    (dict(solver_status="suspect"), "suspect"),
    (dict(solver_status="not-converged"), "not-converged"),
    (dict(error_estimate=0.03), "error estimate"),
    (dict(metrics=dict(mass_upper=7.97)), "not a probability"),
    (dict(metrics=dict(mass_free=-6.97)), "not a probability"),
    (dict(metrics=dict(impacts_upper=-69.5)), "negative rate"),
])
def test_each_rule_makes_a_result_unreliable(kw, word):
    base = dict(lam=1e-4, mass_left=0.0, neg_mass=0.0, r=0.01, solver_status="ok", error_estimate=0.001)
    base.update(kw)
    v = trust.assess(**base)
    assert v.status == "unreliable"
    assert word in v.reason


@pytest.mark.parametrize("kw", [dict(mass_left=5e-3), dict(neg_mass=5e-3), dict(r=0.3), dict(error_estimate=0.015),
                                dict(error_estimate=None)])
def test_warnings(kw):
    base = dict(lam=1e-4, mass_left=0.0, neg_mass=0.0, r=0.01, error_estimate=0.001)
    base.update(kw)
    assert trust.assess(**base).status == "warning"


def test_tol_sets_the_threshold():
    assert trust.assess(lam=1e-4, error_estimate=0.03, tol=0.1).status == "ok"
    assert trust.assess(lam=1e-4, error_estimate=0.03, tol=0.02).status == "unreliable"


def test_impossible_and_unreliable_values_are_never_printed_as_numbers():
    assert trust.format_value("mass_upper", 7.9665, "ok") == "n/a (impossible value)"
    assert trust.format_value("impacts_upper", -69.554, "warning") == "n/a (impossible value)"
    assert trust.format_value("mass_upper", 0.56, "unreliable") == "n/a (unreliable)"
    assert trust.format_value("mass_upper", 0.5634, "ok", 0.004) == "0.5634 ± 0.0040"
    assert trust.format_value("impacts_lower", -1e-9, "ok") == "0.0000"   # ringing on an empty region


def test_exit_codes():
    assert trust.exit_code("ok") == 0 and trust.exit_code("warning") == 0
    assert trust.exit_code("unreliable") == trust.EXIT_UNRELIABLE == 3
    assert trust.exit_code("unreliable", accept_unreliable=True) == 0


# ---- the box from the physics ------------------------------------------------------------------------
CASES = [dict(lam=1e-5), dict(lam=1e-4), dict(delta=3e-2, lam=1e-3), dict(delta=1e-4, lam=1e-3, kappa=50.0),
         dict(delta=3e-3, lam=3e-5, beta=3e-4, kappa=300.0)]


@pytest.mark.parametrize("kw", CASES)
def test_stationary_box_holds_the_exact_pdf_and_resolves_it(kw):
    from taichi_gear.density.autogrid import N_SIGMA_MIN_RULE, stationary_choice
    from taichi_gear.model import exact_stationary_pdf
    p = GearParams(eps=0.0, **kw)
    c = stationary_choice(p)
    g = c.grid
    # the exact PDF on a box 3x as wide: the chosen box holds all but 1e-4 of its mass
    cth, cph = 0.5 * (g.theta_min + g.theta_max), 0.5 * (g.phi_min + g.phi_max)
    wth, wph = g.theta_max - g.theta_min, g.phi_max - g.phi_min
    th = np.linspace(cth - 1.5 * wth, cth + 1.5 * wth, 3001)
    ph = np.linspace(cph - 1.5 * wph, cph + 1.5 * wph, 1501)
    pex = exact_stationary_pdf(th, ph, p)
    inside = ((th >= g.theta_min) & (th <= g.theta_max))[:, None] & ((ph >= g.phi_min) & (ph <= g.phi_max))[None, :]
    assert 1 - pex[inside].sum() / pex.sum() < 1e-4
    # and it is not a needlessly wide box: the outer 10 % of each axis holds some mass
    assert c.why["cells_per_sigma_theta"] >= N_SIGMA_MIN_RULE - 0.5
    assert c.why["cells_per_sigma_phi"] >= N_SIGMA_MIN_RULE - 0.5
    assert g.n_theta * g.n_phi <= c.why["max_nodes"]


def test_node_cap_coarsens_both_axes():
    from taichi_gear.density.autogrid import stationary_choice
    p = GearParams(eps=0.0, delta=1e-4, lam=1e-5, kappa=300.0, beta=1e-3)
    c = stationary_choice(p, max_nodes=20000)
    assert c.grid.n_theta * c.grid.n_phi <= 20000 and c.why["node_cap_factor"] < 1
    assert "node limit" in c.why["reason"]


def test_explicit_ranges_and_shape_override():
    from taichi_gear.density.autogrid import stationary_choice
    c = stationary_choice(GearParams(eps=0.0), theta_range=(-1e-3, 1e-3), shape=(40, 30))
    assert (c.grid.theta_min, c.grid.theta_max, c.grid.shape) == (-1e-3, 1e-3, (40, 30))


def test_transient_box_holds_an_independent_ensemble(ti_cpu):
    """fast-relax from the Fig. 6 start: the first impacts carry the PDF far out of the old default box.
    An independent ensemble (other seed, numpy flow, the PI step's dt) stays inside the chosen box."""
    from taichi_gear.density.autogrid import transient_choice
    from taichi_gear.grid import default_ranges
    from taichi_gear.initial import default_init
    from taichi_gear.reference.flow import flow_exact
    p = GearParams(eps=0.0, delta=3e-2, lam=1e-3)
    init = default_init(p)
    g = transient_choice(p, init, 3, 0.05, max_nodes=20000).grid
    rng = np.random.default_rng(7)
    th, ph = init.sample(400, rng)
    (a, b), _ = default_ranges(p)
    out_old, out_new = 0.0, 0.0
    for k in range(60):
        th, ph = flow_exact(th, ph, k * 0.05, 0.05, p)
        ph = ph + p.lam * math.sqrt(0.05) * rng.standard_normal(th.size)
        out_old = max(out_old, np.mean((th < a) | (th > b)))
        out_new = max(out_new, np.mean((th < g.theta_min) | (th > g.theta_max) | (ph < g.phi_min) | (ph > g.phi_max)))
    assert out_old > 0.3      # the old default box loses most of it
    assert out_new <= 0.0025  # at most one sample of 400


# ---- the half-noise correction -----------------------------------------------------------------------
def test_half_noise_correction_removes_half_a_noise_step():
    """A Gaussian in Φ of variance s² + λ²Δt/2 becomes one of variance s² (to O(λ⁴Δt²))."""
    from taichi_gear.density.checked import half_noise_correction
    from taichi_gear.grid import Grid
    p = GearParams(lam=1e-3, delta=3e-2)
    dt, s = 0.25, 4e-3
    g = Grid(theta_min=0, theta_max=1, n_theta=8, phi_min=-0.03, phi_max=0.03, n_phi=600)
    v = s**2 + p.lam**2 * dt / 2
    q = np.exp(-0.5 * g.phi**2 / v)[None, :] * np.ones((8, 1))
    c = half_noise_correction(q, p, g, dt)
    var = float((c[0] * g.phi**2).sum() / c[0].sum())
    assert var == pytest.approx(s**2, rel=1e-4)
    assert abs(float(((q[0] * g.phi**2).sum() / q[0].sum())) - s**2) > 1e-3 * s**2


# ---- the CLI ---------------------------------------------------------------------------------------------
def test_lam0_is_unreliable_exit_3_unless_accepted(ti_cpu, tmp_path, capsys):
    from taichi_gear import cli
    out = tmp_path / "l0"
    args = ["pi", "--set", "lam=0", "--periods", "1", "--dt", "0.25", "--quiet", "--grid", "32x32", "--out", str(out)]
    assert cli.main(args) == 3
    lines = capsys.readouterr().out.strip().splitlines()
    assert lines[-1].startswith("unreliable: ") and "lam = 0" in lines[-1]
    m = json.loads((out / "meta.json").read_text())
    assert m["status"] == "unreliable" and "lam = 0" in m["message"]
    assert cli.main(args + ["--accept-unreliable"]) == 0


def test_time_stepping_status_line_and_choice_in_meta(ti_cpu, tmp_path, capsys):
    from taichi_gear import cli
    out = tmp_path / "fr"
    rc = cli.main(["pi", "--preset", "fast-relax", "--periods", "2", "--dt", "0.25", "--quiet", "--out", str(out),
                   "--error-estimate", "off"])
    m = json.loads((out / "meta.json").read_text())
    lines = capsys.readouterr().out.strip().splitlines()
    assert lines[-1].startswith(m["status"] + ": ")
    assert rc == trust.exit_code(m["status"])
    assert m["choice"]["auto_box"] and "samples of the initial PDF" in m["choice"]["reason"]
    assert m["bookkeeping"]["mass_lost_total"] < 1e-3   # the box holds the first impacts


def test_the_mean_time_between_events_never_seen_is_possible():
    """1/rate is infinite where the rate is 0 (a gear that never separates); anywhere else it is not a value."""
    inf = float("inf")
    assert trust.impossible_metrics(dict(separations_per_period=0.0, mean_time_between_separations=inf)) == []
    assert trust.impossible_metrics(dict(separations_per_period=0.2, mean_time_between_separations=inf))
    assert trust.impossible_metrics(dict(mean_time_between_separations=inf))
    assert trust.impossible_metrics(dict(separations_per_period=0.0, mean_time_between_separations=-inf))
