"""The time-stepping trust rules on evidence (density.transient.run_pi_checked, scripts/calibrate_transient.py):
the negative mass that counts, and an estimate that bounds a true error above the tolerance."""
import pytest

from taichi_gear import trust
from taichi_gear.density.transient import transient_negative


def test_the_final_pdf_negative_mass_counts_when_estimated():
    """An early dip (0.018 at some step, Table 1 from gauss:0,0,2e-4,1e-3) with an estimate: the final PDF's
    negative mass is judged and the dip is a warning; without an estimate the dip is judged."""
    neg, why = transient_negative(7e-7, 0.018, estimated=True)
    assert neg == 7e-7 and len(why) == 1 and "0.018" in why[0]
    assert trust.assess(lam=1e-5, neg_mass=neg, error_estimate=0.005, extra_warnings=why).status == "warning"
    neg, why = transient_negative(7e-7, 0.018, estimated=False)
    assert neg == 0.018 and why == []
    assert trust.assess(lam=1e-5, neg_mass=neg, error_estimate=None).status == "unreliable"
    assert transient_negative(1e-6, 5e-4, estimated=True) == (1e-6, [])


def _true_l1(p, res, init, periods, dt):
    """L1 of the final PDF against the same run on twice the cells per axis (same box)."""
    from taichi_gear.metrics import l1_distance
    from taichi_gear.density.pathint import run_pi
    from taichi_gear.stencils import prolong
    from taichi_gear.grid import Grid
    g = Grid(**res.meta["choice"]["grid"])
    rg = Grid(theta_min=g.theta_min, theta_max=g.theta_max, n_theta=2 * g.n_theta, phi_min=g.phi_min,
              phi_max=g.phi_max, n_phi=2 * g.n_phi)
    ref = run_pi(p, rg, dt=dt, periods=periods, init=init, progress=False)
    return l1_distance(prolong(res.arrays["pdf"], g, rg), ref.arrays["pdf"], rg.theta, rg.phi)["joint"]


@pytest.mark.parametrize("init_text, periods, above_tol", [
    ("fig9", 5, True),                      # σΘ = β/20, σΦ = 1e-4: measured true 0.11, estimate 0.47
    ("gauss:0,0,1e-4,5e-4", 10, False),     # measured true 0.009 (near tol/2), estimate 0.033
])
def test_the_transient_estimate_bounds_a_true_error_near_or_above_tol(ti_cpu, init_text, periods, above_tol):
    """λ = 1e-4, Δt = 0.25 on defaults from narrow starts: the estimate is at least the true error (against twice
    the cells per axis), the true error is on the side of tol the case was chosen for, and the status follows the
    estimate (unreliable above tol)."""
    from taichi_gear.density.transient import run_pi_checked
    from taichi_gear.initial import parse_init
    from taichi_gear.params import preset
    p = preset("table1").replace(lam=1e-4)
    init = parse_init(init_text, p)
    res, v = run_pi_checked(p, periods=periods, dt=0.25, init=init, estimate=True, progress=False,
                            refine=False)      # the rule on the first grid (a refinement would be judged anew)
    true = _true_l1(p, res, init, periods, 0.25)
    est = res.meta["error_estimate"]["l1"]
    assert (true > trust.DEFAULT_TOL) == above_tol
    assert est >= true
    assert (v.status == "unreliable") == (est > trust.DEFAULT_TOL)


@pytest.mark.slow
def test_table1_from_a_narrow_start_is_not_called_unreliable(ti_cpu):
    """Table 1 from gauss:0,0,2e-4,1e-3 over 100 periods on defaults (the issue's false alarm): negative mass 0.018
    at some step, true L1 error 0.014 against twice the cells (<= tol): the status is warning, not unreliable, and
    the estimate (0.0197) bounds the true error."""
    from taichi_gear.density.transient import run_pi_checked
    from taichi_gear.initial import parse_init
    from taichi_gear.params import preset
    p = preset("table1")
    init = parse_init("gauss:0,0,2e-4,1e-3", p)
    res, v = run_pi_checked(p, periods=100, dt=0.05, init=init, estimate=True, progress=False, refine=False)
    true = _true_l1(p, res, init, 100, 0.05)
    assert true <= trust.DEFAULT_TOL
    assert res.meta["error_estimate"]["l1"] >= true
    assert v.status == "warning" and any("during the run" in r for r in v.reasons)
