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


def test_a_later_pilot_starts_from_the_last_ones_fixed_point(ti_cpu, monkeypatch):
    """The pilots of a growing box (TAIL_LOG 3, as above) chained, each from the one before prolonged onto its box,
    and cold (each from the Boltzmann start): the same box and P(Θ > β). (At this δ = 3e-2 every pilot costs the
    solver's floor of ~110 applications either way; at Table 1 the chained check pilots take 344 + 224 instead of
    940 + 432.)"""
    import numpy as np
    from taichi_gear.density import autogrid, checked
    monkeypatch.setattr(autogrid, "TAIL_LOG", 3.0)
    monkeypatch.setattr(checked, "CHAIN_PILOTS", True)    # off by default (see checked.CHAIN_PILOTS)
    solve, starts = checked._solve, []

    def spy(params, grid, dt, interp, flow, init, *a, **k):
        r = solve(params, grid, dt, interp, flow, init, *a, **k)
        starts.append((init, grid, r.arrays["pdf_fixed"]))
        return r
    monkeypatch.setattr(checked, "_solve", spy)
    chained = checked.run_stationary_checked(FORCED, max_nodes=5000, estimate=False)
    n = sum(st["stage"] == "pilot" for st in chained.meta["stages"])
    assert n >= 2 and starts[0][0] is None
    for (_, g0, p0), (init, g1, _) in zip(starts[:n - 1], starts[1:n]):
        assert np.allclose(init, checked.warm_start(p0, g0, g1))
    monkeypatch.setattr(checked._Pilots, "last", property(lambda self: None, lambda self, v: None), raising=False)
    cold = checked.run_stationary_checked(FORCED, max_nodes=5000, estimate=False)
    assert sum(st["stage"] == "pilot" for st in cold.meta["stages"]) == n
    g0, g1 = chained.meta["grid"], cold.meta["grid"]
    assert (g0["n_theta"], g0["n_phi"]) == (g1["n_theta"], g1["n_phi"])
    for k in ("theta_min", "theta_max", "phi_max"):
        assert g0[k] == pytest.approx(g1[k], rel=1e-3)
    assert chained.meta["metrics"]["mass_upper"] == pytest.approx(cold.meta["metrics"]["mass_upper"], abs=1e-4)


def test_an_estimate_above_half_tol_refines_once(ti_cpu, monkeypatch):
    """With REFINE_ABOVE 0 every estimate refines: the grid gets 1/0.75 the cells per axis on the same box, the
    estimate is redone there and is smaller; an explicit grid is never refined."""
    from taichi_gear.density import autogrid, checked
    monkeypatch.setattr(checked, "REFINE_ABOVE", 0.0)
    monkeypatch.setattr(checked, "MAX_REFINES", 1)        # one refinement's mechanics (the later ones: below)
    monkeypatch.setattr(autogrid, "out_of_reach", lambda *a: "")   # a target of 0 is out of every reach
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
    if checked.PILOT_PROXY:     # the pilot on the first grid's box refines it before its error-estimate solve
        assert "pilot" in ref[0]["rule"]
    n_est = (0 if reused else 1) + (0 if checked.PILOT_PROXY else 1)
    assert names.count("fine") == 2 and names.count("error estimate") == n_est and names[0] == "pilot"
    assert [st for st in r.meta["stages"] if st["stage"] == "fine"][-1]["grid"] == [g["n_theta"], g["n_phi"]]
    assert all(st["applications"] > 0 for st in r.meta["stages"])
    fixed = checked.run_stationary_checked(FORCED, shape=(first["n_theta"], first["n_phi"]), max_nodes=20000)
    assert "refined" not in fixed.meta["choice"]


def test_a_first_refinement_needs_an_estimate_within_reach():
    """The first refinement is made only where the refinements that fit the node budget could, at the fastest fall
    measured (BEST_SHRINK per refinement), bring the estimate to the target: (δ 3e-5, ε 1e-3) began at 8.86 on
    115 368 nodes and ended at 7.76 after a refinement; (3e-4, 3.16e-4) began at 0.0704 and was ok after two."""
    from taichi_gear.density.autogrid import BEST_SHRINK, refinements_within, within_reach
    from taichi_gear.grid import Grid
    g = Grid(theta_min=-1e-3, theta_max=2e-3, n_theta=473, n_phi=244, phi_min=-1e-2, phi_max=1e-2)
    assert refinements_within(g, 4 * 160000, 3) == 3 and refinements_within(g, 4 * 160000, 1) == 1
    assert refinements_within(g, g.n_theta * g.n_phi, 3) == 0
    assert not within_reach(8.86, 0.01, 3) and within_reach(0.0704, 0.01, 2) and within_reach(0.759, 0.01, 3)
    assert within_reach(0.01 * BEST_SHRINK, 0.01, 1) and not within_reach(0.01 * BEST_SHRINK * 1.01, 0.01, 1)
    assert not within_reach(0.02, 0.01, 0)
    from taichi_gear.density.autogrid import out_of_reach
    assert out_of_reach(g, 0.0704, 0.01, 160000, 3, 6e-4) == ""
    assert out_of_reach(g, 8.86, 0.01, 160000, 3, 6e-4).startswith("error estimate L1 8.86: the 3 refinements")


def test_a_later_refinement_needs_a_converging_estimate():
    """A refinement after the first is made only where the last one shrank the estimate at least as the cells per
    axis grew (first order) and fast enough that one more at that rate, l1² / l1_before, reaches the target
    (REFINE_ABOVE x tol in the run)."""
    from taichi_gear.density.autogrid import converging
    assert converging(0.108, 0.0218, 0.01)          # (δ 3e-5, ε 1e-4): predicted 0.0044; the next grid gave 0.0136
    assert not converging(0.112, 0.0397, 0.01)      # (δ 3e-5, ε 3.16e-4): predicted 0.0141; the next gave 0.0204
    assert not converging(0.02, 0.03, 0.01)         # growing: no order of convergence to go by
    assert not converging(0.05, 0.05, 0.01)
    assert not converging(0.0078, 0.0077, 0.01)     # a plateau (the box or Δt term, not the cells): no gain


def test_refinements_continue_while_the_estimate_converges(ti_cpu):
    """At tol 0.01 (refinement above 0.005) the forced case refines twice: 0.0139 -> 0.0078 is the converging
    successor (predicted 0.0044 <= 0.005), 0.0078 -> 0.0077 is not, and the run stops there with the status of
    the last grid. Each refinement after the first is one that ``converging`` allowed."""
    from taichi_gear.density import autogrid, checked
    tol = 0.01
    r = checked.run_stationary_checked(FORCED, n_sigma=3.0, max_nodes=20000, tol=tol)
    ref = r.meta["choice"]["refined"]
    l1 = [x["l1"] for x in ref] + [r.meta["error_estimate"]["l1"]]     # measured 0.0139, 0.0078, 0.0077
    target = checked.REFINE_ABOVE * tol
    assert 2 <= len(ref) <= checked.MAX_REFINES, l1
    assert all(autogrid.converging(a, b, target) for a, b in zip(l1[:-2], l1[1:-1])), l1
    more = autogrid.refine_within(r.grid, int(autogrid.REFINE_HEADROOM * 20000), beta=FORCED.beta)
    assert (len(ref) == checked.MAX_REFINES or more is None or l1[-1] <= target
            or not autogrid.converging(l1[-2], l1[-1], target)), l1
    assert f"refined {'twice' if len(ref) == 2 else f'{len(ref)} times'}" in r.meta["choice"]["reason"]
    g = r.meta["grid"]
    assert g["n_theta"] * g["n_phi"] <= autogrid.REFINE_HEADROOM * 20000
    assert (g["n_theta"], g["n_phi"]) != (ref[-1]["grid"]["n_theta"], ref[-1]["grid"]["n_phi"])
    assert r.status == ("ok" if l1[-1] <= tol / 2 else "warning" if l1[-1] <= tol else "unreliable")


@pytest.mark.parametrize("above", [0.5, 0.9])   # 36x38: the pilot refines at 0.5 (its estimate 0.017), not at 0.9
def test_the_pilot_refines_only_where_the_estimate_solve_would(ti_cpu, monkeypatch, above):
    """The pilot's estimate (PROXY_SCALE x its L1 to the fine solve on the same box, plus the bounds) against the
    first grid's error-estimate solve (the pilot's estimate turned off): where the pilot refines, that solve's estimate
    is above REFINE_ABOVE x tol too; the result is the same (grid, PDF, estimate) either way."""
    import numpy as np
    from taichi_gear.density import checked
    monkeypatch.setattr(checked, "REFINE_ABOVE", above)
    monkeypatch.setattr(checked, "PILOT_PROXY", True)     # off by default (see checked.PILOT_PROXY)
    kw = dict(n_sigma=3.0, max_nodes=20000, tol=0.02)
    r = checked.run_stationary_checked(FORCED, **kw)
    pe = r.meta["choice"]["pilot_estimate"]
    assert pe["l1_pilot"] > 0 and pe["l1_resolution"] == pytest.approx(checked.PROXY_SCALE * pe["l1_pilot"])
    monkeypatch.setattr(checked, "_pilot_proxy", lambda *a: None)
    off = checked.run_stationary_checked(FORCED, **kw)
    fired = "rule" in (r.meta["choice"].get("refined") or [{}])[0]
    if fired:
        assert off.meta["choice"]["refined"][0]["l1"] > above * 0.02
    assert r.meta["grid"] == off.meta["grid"]
    assert np.abs(r.arrays["pdf"] - off.arrays["pdf"]).sum() / np.abs(off.arrays["pdf"]).sum() < 1e-6
    assert r.meta["error_estimate"]["l1"] == pytest.approx(off.meta["error_estimate"]["l1"], rel=1e-3)
    n = [sum(st["stage"] == "error estimate" for st in x.meta["stages"]) for x in (r, off)]
    assert n[0] == n[1] - (1 if fired else 0)


def test_the_edge_band_of_the_pilot_is_physical_not_a_cell_count():
    """A side is reached when the pilot's support comes within EDGE_CELLS cells of it or EDGE_SIGMAS σ (before the
    refit's 2.5-cell pad), whichever is wider: the default pilot (8 cells per σ) keeps its 3 cells, a finer pilot
    (Table 1 at 26.7 cells per σ: 13.35 per σ for its pilot) tests the same physical band instead of 3 of its
    smaller cells (which missed the resonant layer and cut it from the box)."""
    from taichi_gear.density import autogrid
    from taichi_gear.density.checked import EDGE_CELLS, EDGE_SIGMAS, reaches_edges
    from taichi_gear.params import preset
    p = preset("table1")
    sth, sph = autogrid.stationary_sigmas(p)
    for cells_per_sigma in (8.0, 13.35):
        pg = autogrid.coarse_of(autogrid.stationary_choice(p, n_sigma=2 * cells_per_sigma, max_nodes=10**8).grid, 0.5)
        pad = autogrid.REFIT_PAD_CELLS + 0.5                               # refit_box's pad, cells
        n_band = max(EDGE_CELLS, EDGE_SIGMAS * sth / pg.dtheta - pad)     # the band in pilot cells
        if cells_per_sigma == 8.0:
            assert n_band == pytest.approx(EDGE_CELLS, abs=0.2)
        else:
            assert n_band > 6.0 and n_band * pg.dtheta == pytest.approx(EDGE_SIGMAS * sth - pad * pg.dtheta)
        inside = (pg.theta_min + (n_band + 0.3) * pg.dtheta, pg.theta_max - (n_band + 0.3) * pg.dtheta)
        at_lo = (pg.theta_min + (n_band - 0.3) * pg.dtheta, inside[1])
        phi_in = (-(pg.phi_max - 10 * pg.dphi), pg.phi_max - 10 * pg.dphi)
        assert not any(reaches_edges(inside, phi_in, pg, p).values())
        assert reaches_edges(at_lo, phi_in, pg, p) == dict(theta_lo=True, theta_hi=False, phi=False)
        assert not reaches_edges(at_lo, phi_in, pg, p, free_theta=False)["theta_lo"]    # a given range never grows
        # 4.5 cells from the side: inside the default pilot's band only for the finer pilot
        four = (pg.theta_min + 4.5 * pg.dtheta, inside[1])
        assert reaches_edges(four, phi_in, pg, p)["theta_lo"] == (cells_per_sigma > 8.0)
