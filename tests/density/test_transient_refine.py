"""The automatic time-stepping grid refines past its first choice while its error estimate asks
(density.transient.run_pi_checked, autogrid.transient_refinement): within a node budget (memory) and a work budget
(node-steps), the grid before as the coarse run of the next, and only an automatic grid."""
import pytest

from taichi_gear.density import autogrid
from taichi_gear.grid import Grid

# λ = 1e-4 (Table 1 otherwise) from a narrow start, 4 periods of Δt = 0.25: a few seconds per run on tiny grids
CASE = dict(lam=1e-4)
INIT = "gauss:0,0,1e-4,5e-4"
PERIODS, DT = 4, 0.25
FIRST = 4000                 # nodes of the first grid (autogrid.MAX_NODES_TRANSIENT patched)


def _run(monkeypatch, cap=None, budget=None, **kw):
    from taichi_gear.density.transient import run_pi_checked
    from taichi_gear.initial import parse_init
    from taichi_gear.params import preset
    monkeypatch.setattr(autogrid, "MAX_NODES_TRANSIENT", FIRST)
    if cap is not None:
        monkeypatch.setattr(autogrid, "transient_node_budget", lambda K, snaps=0: cap)
    if budget is not None:
        monkeypatch.setattr(autogrid, "TRANSIENT_WORK_BUDGET", budget)
    p = preset("table1").replace(**CASE)
    return run_pi_checked(p, periods=PERIODS, dt=DT, init=parse_init(INIT, p), estimate=True, progress=False, **kw)


def test_refines_once_then_stops_at_the_node_budget(ti_cpu, monkeypatch):
    """A node budget that holds one refinement (1/0.75 per axis, 1.78x the nodes) and not a second: the grid is
    refined once on the same box, the first grid is the coarse run of the refined one's estimate, the estimate
    falls, and the refinement says that the node budget stopped it."""
    res, v = _run(monkeypatch, cap=int(1.9 * FIRST))
    ch, est = res.meta["choice"], res.meta["error_estimate"]
    assert len(ch["refined"]) == 1
    first, last = Grid(**ch["refined"][0]["grid"]), Grid(**res.meta["grid"])
    assert first.n_theta * first.n_phi <= FIRST < last.n_theta * last.n_phi <= 1.9 * FIRST
    assert (last.theta_min, last.theta_max, last.phi_min, last.phi_max) == \
           (first.theta_min, first.theta_max, first.phi_min, first.phi_max)
    assert Grid(**est["coarse_grid"]) == first
    assert est["l1"] < ch["refined"][0]["l1"]
    assert "node budget" in ch["refine_stop"]
    assert ch["cells_per_sigma_theta"] > 1.3 * first.n_theta / (first.theta_max - first.theta_min) \
        * ch["resolve_sigma_theta"]
    assert (v.status == "unreliable") == (est["l1"] > 0.02)       # the refined grid's estimate is what is judged


def test_the_work_budget_stops_the_refinement_before_it_starts(ti_cpu, monkeypatch):
    """A work budget below what the first grid and its coarse rerun took: no refinement, and the choice says why."""
    res, v = _run(monkeypatch, cap=10**6, budget=1.0)
    ch = res.meta["choice"]
    assert not ch["refined"] and "budget" in ch["refine_stop"]
    assert res.meta["grid"]["n_theta"] * res.meta["grid"]["n_phi"] <= FIRST


def test_an_explicit_grid_or_refine_false_is_not_refined(ti_cpu, monkeypatch):
    res, _ = _run(monkeypatch, cap=10**6, refine=False)
    assert "refined" not in res.meta["choice"]
    res, _ = _run(monkeypatch, cap=10**6, shape=(60, 50))
    assert "refined" not in res.meta["choice"] and res.meta["grid"]["n_theta"] == 60


def test_transient_refinement_reuses_the_grid_before_and_counts_the_uncached_steps():
    g = Grid(theta_min=-1e-3, theta_max=1e-3, n_theta=120, phi_min=-1e-2, phi_max=1e-2, n_phi=90)
    nxt, cost, reuse, why = autogrid.transient_refinement(g, 10**6, 0.0, 100, 4, None)
    assert (nxt.n_theta, nxt.n_phi) == (160, 120) and reuse and why == ""
    assert cost == 160 * 120 * 100                          # the grid before is its coarse run: no rerun
    _, cost_nc, _, _ = autogrid.transient_refinement(g, 10**6, 0.0, 100, 4, None, cache=False)
    assert cost_nc == pytest.approx(autogrid.UNCACHED_COST * cost)
    capped, cost_c, reuse_c, _ = autogrid.transient_refinement(g, 15000, 0.0, 100, 4, None)
    assert capped.n_theta * capped.n_phi <= 15000 and not reuse_c     # capped: a coarse rerun of its own
    assert cost_c > capped.n_theta * capped.n_phi * 100
    none, _, _, why = autogrid.transient_refinement(g, 10**6, 0.0, 100, 4, 1e5)
    assert none is None and "budget" in why
    none, _, _, why = autogrid.transient_refinement(g, 120 * 90, 0.0, 100, 4, None)
    assert none is None and "node budget" in why


def test_the_node_budget_is_the_memory_over_the_arrays_and_the_cache():
    from taichi_gear.density.pathint import FIELD_ARRAYS, cache_bytes
    avail = 8 * 2**30
    n = autogrid.transient_node_budget(20, avail=avail)
    assert n == int(autogrid.TRANSIENT_MEMORY_SHARE * avail / (8 * FIELD_ARRAYS))   # beyond the cache: arrays only
    small = autogrid.transient_node_budget(20, avail=2**20)
    assert small == int(autogrid.TRANSIENT_MEMORY_SHARE * 2**20 / (8 * FIELD_ARRAYS))
    assert cache_bytes(1, 20, "bspline") == 20 * 17
    with_snaps = autogrid.transient_node_budget(20, 9, avail=avail)     # 9 snapshots, and the grid before's
    assert with_snaps == int(autogrid.TRANSIENT_MEMORY_SHARE * avail / (8 * (FIELD_ARRAYS + 9 * (1 + 0.75**2))))
