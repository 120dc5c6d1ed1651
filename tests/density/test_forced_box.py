"""The box of a forced stationary solve holds where the forcing sends probability, and the box term enters the ±
(density.checked._forced_box, checked.box_term, diagnostics.side_leaks)."""

import numpy as np
import pytest

from taichi_gear.density.checked import BOX_LEAK_TARGET
from taichi_gear.grid import Grid
from taichi_gear.params import GearParams

# ε/δ = 0.36: the forcing carries probability on long flights into the free play; the refit of the Θ marginal
# (exp(-10) of its contact peak) used to cut the box at Θ = 2e-5, inside the free play (issue 33's first case)
FREE_PLAY = GearParams(delta=7e-4, lam=3e-5, eps=2.5e-4)
NODES = 30_000


def test_side_leaks_match_the_numpy_flow_and_the_step_bookkeeping(ti_cpu):
    """Per side, the mass whose forward image leaves the box equals the numpy twin's exact flow (reference.flow),
    and the sides add up to the operator's own out_transport of the step."""
    from taichi_gear.density.diagnostics import SIDES, exit_sides, side_leaks
    from taichi_gear.density.pathint import PIOperator
    from taichi_gear.reference.flow import flow_exact
    p = FREE_PLAY
    g = Grid(theta_min=2e-4, theta_max=8e-4, n_theta=60, phi_min=-2e-3, phi_max=2e-3, n_phi=40)
    dt = 0.25
    op = PIOperator(p, g, dt, cache=False)
    TH, PH = g.mesh()
    q = np.exp(-0.5 * (((TH - 5e-4) / 1.5e-4) ** 2 + (PH / 1e-3) ** 2))       # mass at every side
    got = side_leaks(op, [q])
    fth, fph = flow_exact(TH, PH, 0.0, dt, p)
    want = {k: float(q[m].sum() / q.sum()) for k, m in exit_sides(fth, fph, g).items()}
    assert all(want[k] > 1e-3 for k in SIDES)            # the case exercises each side
    for k in SIDES:
        assert got[k] == pytest.approx(want[k], rel=1e-9, abs=1e-15)
    op.step(q, 0)
    out = op.last_stats["out_transport"] / (q.sum() * g.cell_area)
    assert sum(got.values()) == pytest.approx(out, rel=1e-9)


CUT = dict(theta_range=(2.6e-5, 8.7e-4), phi_range=(-3.36e-3, 3.36e-3))   # the box the marginal's refit chose


@pytest.fixture(scope="module")
def free_play_runs(ti_cpu):
    """The default rules; a solve on the box the marginal's support gave (it cut the free play); a reference on a
    box that holds the whole free play."""
    from taichi_gear.density import checked
    new = checked.run_stationary_checked(FREE_PLAY, max_nodes=NODES)
    old = checked.run_stationary_checked(FREE_PLAY, max_nodes=NODES, **CUT)
    wide = checked.run_stationary_checked(FREE_PLAY, theta_range=(-8e-4, 1e-3), phi_range=(-5e-3, 5e-3),
                                          max_nodes=4 * NODES, estimate=False)
    return new, old, wide


def test_the_forced_box_holds_the_free_play_and_agrees_with_a_wide_box(free_play_runs):
    new, old, wide = free_play_runs
    ref = wide.meta["metrics"]["mass_upper"]
    assert new.meta["grid"]["theta_min"] < -FREE_PLAY.beta / 2          # the flights into the free play are held
    pilot = new.meta["choice"]["pilot"]
    assert pilot["check"] is not None and all(c["box_terms"] for c in pilot["check"])
    est = new.meta["error_estimate"]
    assert est["box"] < BOX_LEAK_TARGET
    assert abs(new.meta["metrics"]["mass_upper"] - ref) <= est["metrics"]["mass_upper"]
    assert abs(old.meta["metrics"]["mass_upper"] - ref) > 0.005      # what the cut box gave: off by 0.007


def test_a_leaking_narrowed_side_moves_back_out(ti_cpu, monkeypatch):
    """A refit that cuts into the free play (here the marginal's support at exp(-3) of its peak instead of exp(-10),
    and no mass test): the check pilot sees the narrowed side leak and moves it back out."""
    from taichi_gear.density import autogrid, checked
    refit = autogrid.refit_box
    monkeypatch.setattr(autogrid, "refit_box", lambda pdf, grid: refit(pdf, grid, tail_log=3.0))
    monkeypatch.setattr(checked, "REFIT_MASS_CUT", 1.0)
    r = checked.run_stationary_checked(FREE_PLAY, max_nodes=NODES, estimate=False)
    checks = r.meta["choice"]["pilot"]["check"]
    assert checks and "theta_lo" in checks[0]["moved_out"]
    assert checks[0]["box_terms"]["theta_lo"] > BOX_LEAK_TARGET
    assert r.meta["grid"]["theta_min"] < checks[0]["grid"]["theta_min"]
    assert checked.box_term(r.meta, FREE_PLAY.delta) < 2 * BOX_LEAK_TARGET


def test_the_box_term_is_in_the_estimate_and_flags_a_cut_box(free_play_runs):
    """The cut box's answer is off by 0.007: its box term (leak per period x slowest transient) covers that in the
    ± of P(θ > β), doubles into the L1 estimate, and the result is not ok."""
    from taichi_gear.density.checked import box_term
    _, old, wide = free_play_runs
    m, est = old.meta, old.meta["error_estimate"]
    assert est["box"] == pytest.approx(m["leak_per_period"] * m["relaxation_periods"], rel=1e-12)
    assert est["box"] == pytest.approx(box_term(m, FREE_PLAY.delta), rel=1e-12)
    err = abs(m["metrics"]["mass_upper"] - wide.meta["metrics"]["mass_upper"])
    assert est["box"] > err and est["metrics"]["mass_upper"] > err
    assert est["l1"] >= est["l1_resolution"] + 2.0 * est["box"]
    assert old.status != "ok"
