"""The automatic stationary choice repairs itself: a box the pilot's PDF reaches grows, an estimate above tol/2
refines the grid once (density.checked.run_stationary_checked)."""
import pytest

from taichi_gear.params import GearParams

FORCED = GearParams(eps=1e-3, delta=3e-2, lam=1e-3)      # fast relaxation, forced: the pilot path runs


def test_a_cut_box_grows_until_the_pilot_is_inside(ti_cpu, monkeypatch):
    """Narrow the ε = 0 box in Φ to ±2.4 σΦ (TAIL_LOG 3): the pilot's PDF reaches the Φ edges, the box grows, and
    the final P(Θ > β) is that of the default box."""
    from taichi_gear.density import autogrid, checked
    ref = checked.run_stationary_checked(FORCED, max_nodes=5000, estimate=False)
    monkeypatch.setattr(autogrid, "TAIL_LOG", 3.0)
    cut = checked.run_stationary_checked(FORCED, max_nodes=5000, estimate=False)
    pilot = cut.meta["choice"]["pilot"]
    assert pilot["growths"] and "phi" in pilot["growths"][0]["sides"]
    assert not pilot["still_at_edge"]
    sp = FORCED.lam / (2 * FORCED.delta) ** 0.5
    assert cut.meta["grid"]["phi_max"] > 4.0 * sp          # grown back beyond the cut at 2.4 σΦ
    assert cut.meta["metrics"]["mass_upper"] == pytest.approx(ref.meta["metrics"]["mass_upper"], abs=0.01)


def test_an_estimate_above_half_tol_refines_once(ti_cpu, monkeypatch):
    """With REFINE_ABOVE 0 every estimate refines: the grid gets 1/0.75 the cells per axis on the same box, the
    estimate is redone there and is smaller; an explicit grid is never refined."""
    from taichi_gear.density import autogrid, checked
    monkeypatch.setattr(checked, "REFINE_ABOVE", 0.0)
    r = checked.run_stationary_checked(FORCED, n_sigma=3.0, max_nodes=20000)   # 49x51: L1 0.0038 -> 0.0006
    ref = r.meta["choice"]["refined"]
    assert len(ref) == 1
    first = ref[0]["grid"]
    g = r.meta["grid"]
    assert (g["n_theta"], g["n_phi"]) == (round(first["n_theta"] / autogrid.COARSE_FACTOR),
                                          round(first["n_phi"] / autogrid.COARSE_FACTOR))
    assert (g["theta_min"], g["phi_max"]) == (first["theta_min"], first["phi_max"])
    assert r.meta["error_estimate"]["coarse_grid"]["n_theta"] == round(g["n_theta"] * autogrid.COARSE_FACTOR)
    assert r.meta["error_estimate"]["l1_resolution"] < ref[0]["l1_resolution"]
    names = [st["stage"] for st in r.meta["stages"]]
    est = r.meta["error_estimate"]
    # the refined grid's second solve is the first fine solve when coarse_of gives back its grid exactly
    reused = est["coarse_grid"] == first
    assert est["coarse_reused"] == reused
    assert names.count("fine") == 2 and names.count("error estimate") == (1 if reused else 2) and names[0] == "pilot"
    assert [st for st in r.meta["stages"] if st["stage"] == "fine"][-1]["grid"] == [g["n_theta"], g["n_phi"]]
    assert all(st["applications"] > 0 for st in r.meta["stages"])
    fixed = checked.run_stationary_checked(FORCED, shape=(first["n_theta"], first["n_phi"]), max_nodes=20000)
    assert "refined" not in fixed.meta["choice"]
