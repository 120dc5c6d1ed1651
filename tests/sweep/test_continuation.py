"""Continuation along a map (``sweep.continuation``) and the Monte Carlo stand-in of an unreliable point
(``sweep.standin``)."""
import math

import numpy as np
import pytest

from problems import stationary_masses_eps0
from taichi_gear import sweep
from taichi_gear.density.checked import run_stationary_checked
from taichi_gear.grid import Grid
from taichi_gear.params import ParamError, preset
from taichi_gear.sweep.continuation import Chains, chains, grid_of_nodes, take_warm, warm_of, WARM_KEY
from taichi_gear.sweep.points import sweep_points
from taichi_gear.sweep.standin import MAX_PATHS, MIN_PATHS, WINDOW_PATH_FOLDS, plan

# ε = 0, 10x damping and 30x noise of Table 1 (exact PDF known: P(Θ > β) = 0.61), relaxes in ~700 periods
WARM = preset("table1").replace(eps=0.0, delta=3e-3, lam=3e-4)
FORCED = preset("fast-relax").replace(eps=1e-3)     # δ = 3e-2: a stationary solve in a few seconds
# ε = 0, δ = 1e-2, λ = 2e-3: exact P(Θ > β) = 0.63, P(Θ < −β) = 0.11; a stand-in relaxes in 450 + 150 periods
QUICK = preset("table1").replace(eps=0.0, delta=1e-2, lam=2e-3)


# ---- chains ------------------------------------------------------------------------------------------------------
def test_chains_run_along_the_last_axis_and_resume_from_the_saved_neighbour():
    pts = sweep_points(WARM, {"delta": [1e-3, 3e-3], "eps": [0.0, 1e-4, 2e-4]})
    ch = chains(pts)
    assert [[p.index for p in c] for c in ch] == [[(0, 0), (0, 1), (0, 2)], [(1, 0), (1, 1), (1, 2)]]
    # (0, 0) and (0, 1) are saved: the first row starts at (0, 2), warm from (0, 1); the second row starts cold
    pdf = np.ones((20, 18))
    rec = dict(arrays=dict(pdf=pdf), coords=dict(theta=np.arange(20.0), phi=np.arange(18.0)))
    todo = [p for p in pts if p.index not in ((0, 0), (0, 1))]
    plan = Chains(pts, todo, {(0, 0): rec, (0, 1): rec}, {"a": 1})
    first = plan.first()
    assert [p.index for p, _ in first] == [(0, 2), (1, 0)]
    assert WARM_KEY in first[0][1] and WARM_KEY not in first[1][1] and first[1][1] == {"a": 1}
    assert plan.after(first[0][0], rec) == []                         # the end of its chain
    (nxt, opts), = plan.after(first[1][0], rec)
    assert nxt.index == (1, 1) and opts[WARM_KEY][1] == grid_of_nodes(np.arange(20.0), np.arange(18.0)).to_dict()
    assert plan.after(nxt, None) == [(pts[5], {"a": 1})]              # after a failed point: cold
    opts2, (p2, g2) = take_warm(opts)
    assert opts2 == {"a": 1} and np.array_equal(p2, pdf) and isinstance(g2, Grid)


def test_grid_of_nodes_inverts_the_cell_centred_nodes():
    g = Grid(theta_min=-1e-3, theta_max=2e-3, n_theta=30, phi_min=-4e-3, phi_max=4e-3, n_phi=16)
    h = grid_of_nodes(g.theta, g.phi)
    for k, v in g.to_dict().items():
        assert getattr(h, k) == pytest.approx(v, rel=1e-12, abs=1e-18), k
    assert warm_of(dict(arrays=dict(pdf=np.zeros((30, 16))), coords=dict(theta=g.theta, phi=g.phi))) is None


# ---- the warm start ----------------------------------------------------------------------------------------------
def _apps(r):
    return sum(s["applications"] for s in r.meta["stages"])


def _fine_apps(r):
    return sum(s["applications"] for s in r.meta["stages"] if s["stage"] == "fine")


def _given_box(g: Grid) -> dict:
    return dict(shape=(g.n_theta, g.n_phi), theta_range=(g.theta_min, g.theta_max), phi_range=(g.phi_min, g.phi_max))


def test_a_warm_start_gives_the_cold_fixed_point_where_it_is_taken(ti_cpu):
    """Forced on a given box (no pilot): started from its own fixed point a solve finds the same fixed point (to the
    solver tolerance: residual x relaxation time), its fine solve in no more periods; started from a neighbour (another ε), the
    same fixed point and status as cold. Unforced, the cold start is the exact stationary PDF: a warm start is not
    taken, and the run is the cold one bit for bit."""
    box = _given_box(Grid.from_dict(run_stationary_checked(WARM, max_nodes=6000).meta["grid"]))
    p = WARM.replace(eps=3e-4)
    cold = run_stationary_checked(p, **box)
    g = Grid.from_dict(cold.meta["grid"])
    same = run_stationary_checked(p, warm=(cold.arrays["pdf"], g), **box)
    assert same.meta["warm_start"] and not cold.meta["warm_start"]
    tol = 10 * cold.meta["residual"] * cold.meta["relaxation_periods"]
    l1 = lambda r: np.abs(r.arrays["pdf_mean"] - cold.arrays["pdf_mean"]).sum() * g.cell_area   # noqa: E731
    assert l1(same) < max(tol, 1e-6), (l1(same), tol)
    assert _fine_apps(same) <= _fine_apps(cold), (_fine_apps(same), _fine_apps(cold))
    nb = run_stationary_checked(p.replace(eps=2e-4), **box)
    cont = run_stationary_checked(p, warm=(nb.arrays["pdf"], g), **box)
    assert cont.meta["warm_start"] and cont.status == cold.status
    assert l1(cont) < max(tol, 1e-6), (l1(cont), tol)
    free = run_stationary_checked(WARM, warm=(nb.arrays["pdf"], g), **box)
    free_cold = run_stationary_checked(WARM, **box)
    assert not free.meta["warm_start"] and np.array_equal(free.arrays["pdf"], free_cold.arrays["pdf"])


def test_a_forced_run_on_its_own_box_does_not_depend_on_the_warm_start(ti_cpu):
    """A forced run chooses its box from pilots solved from the Boltzmann density, and its fine solve starts from its
    pilot: the neighbour's PDF changes nothing, so a map point is the point solved alone, bit for bit."""
    cold = run_stationary_checked(FORCED, max_nodes=6000)
    nb = run_stationary_checked(FORCED.replace(eps=8e-4), max_nodes=6000)
    cont = run_stationary_checked(FORCED, max_nodes=6000, warm=(nb.arrays["pdf"], Grid.from_dict(nb.meta["grid"])))
    assert cont.meta["grid"] == cold.meta["grid"] and not cont.meta["warm_start"]
    assert np.array_equal(cont.arrays["pdf"], cold.arrays["pdf"]) and cont.status == cold.status
    assert cont.meta["error_estimate"]["l1"] == cold.meta["error_estimate"]["l1"]


def test_a_continued_sweep_equals_a_cold_one(ti_cpu, tmp_path):
    """Asked for, continuation along ε on a given box starts the second point from the first one's PDF, which ends
    where its cold solve ends; by default every point starts cold."""
    vary = {"eps": [2e-4, 3e-4]}
    opts = dict(grid=[40, 32], box="orbits", estimate=False, standin="none")
    warm = sweep.run_sweep(WARM, vary, job="stationary", options=opts, out_dir=tmp_path / "w", workers=0,
                           progress=False, continuation=True)
    cold = sweep.run_sweep(WARM, vary, job="stationary", options=opts, out_dir=tmp_path / "c", workers=0,
                           progress=False)
    import json
    starts = [json.loads(str(warm.job_meta.values[i]))["warm_start"] for i in range(2)]
    assert starts == [False, True]
    assert not json.loads(str(cold.job_meta.values[1]))["warm_start"]
    np.testing.assert_allclose(warm.mass_upper.values, cold.mass_upper.values, atol=1e-4)
    assert list(warm.result_status.values) == list(cold.result_status.values)


# ---- the Monte Carlo stand-in ------------------------------------------------------------------------------------
def test_standin_plan_spends_the_budget_on_the_window_then_on_paths():
    """The window holds WINDOW_PATH_FOLDS/δ path-periods per start (never shorter than 1.5/δ), the rest of the budget
    buys paths within [MIN_PATHS, MAX_PATHS]; the relaxation is max(4.5/δ, five mixing times)."""
    p, spp = WARM, 20
    paths, relax, window = plan(p, None)
    assert relax == math.ceil(4.5 / p.delta) and run_lengths_relax(p, 1e4) == 5 * 10**4
    assert paths == MAX_PATHS and window == math.ceil(1.5 / p.delta)       # a large δ: many paths, the short window
    target = WINDOW_PATH_FOLDS / p.delta
    for n in (100, 3000):                                                   # the budget of n paths beside the window
        budget = 2 * spp * (n * relax + target)
        paths, relax, window = plan(p, None, budget=budget)
        assert window >= math.ceil(1.5 / p.delta) and paths * window >= 0.98 * target       # to rounding
        assert 0.9 * budget <= 2 * spp * paths * (relax + window) <= 1.0001 * budget, (n, paths, window)
    paths, relax, window = plan(p, None, budget=1.0)                        # nothing to spend: the floor of paths,
    assert paths == MIN_PATHS and window == math.ceil(target / MIN_PATHS)   # the window's path-periods kept


def run_lengths_relax(p, mix):
    return plan(p, mix)[1]


def test_an_unreliable_point_is_replaced_by_its_monte_carlo_stand_in(ti_cpu):
    """A grid far too coarse makes the PI point unreliable; the stand-in carries method 'MC', its own status and ±,
    agrees with the exact ε = 0 mass, and keeps the PI attempt in meta['pi']; PDF metrics it does not measure are
    NaN (not the unreliable PI's)."""
    opts = dict(grid=[16, 12], box="orbits", estimate=False, standin_budget=1e8)
    res = sweep.checked_result(sweep.stationary_job(QUICK, opts))
    m, meta = res["metrics"], res["meta"]
    assert m["method"] == "MC" and meta["pi"]["status"] == "unreliable"
    assert "negative mass" in meta["message"] and meta["message"].startswith("Monte Carlo stand-in")
    assert meta["status"] == sweep.result_status(meta)[0] or meta["status"] == "unreliable"
    exact = stationary_masses_eps0(QUICK)["upper"]
    assert 0 < m["mass_upper_error"] < 0.05
    assert abs(m["mass_upper"] - exact) <= 3 * m["mass_upper_error"] + 0.005, (m["mass_upper"], m["mass_upper_error"], exact)
    assert m["pi_mass_upper"] == meta["pi"]["metrics"]["mass_upper"]       # the PI attempt's value is kept
    assert math.isnan(m["gear_dynamic_factor"]) and math.isnan(m["n_maxima"])
    assert m["error_estimate"] != m["error_estimate"] and m["standin_wall_s"] > 0   # the PI attempt's (NaN: none made)
    assert meta["standin"]["stationary_mc"]["settled"] and "first_run" not in meta["standin"]   # agreed: one run
    off = sweep.checked_result(sweep.stationary_job(QUICK, dict(opts, standin="none")))
    assert off["metrics"]["method"] == "PI" and off["meta"]["status"] == "unreliable"
    with pytest.raises(ParamError, match="standin"):
        sweep.check_stationary(QUICK, dict(standin="long"))
    with pytest.raises(ParamError, match="standin_budget"):
        sweep.check_stationary(QUICK, dict(standin_budget=10))


def test_a_standin_whose_starts_disagree_runs_once_more_relaxed_longer(ti_cpu, monkeypatch):
    """Relaxed 1 period (WARM forgets its start in ~700) the two starts disagree: the stand-in runs again relaxed
    RETRY_RELAX times as long with new seeds, keeps the first run's verdict in meta['first_run'] and reports the
    second's, which brackets the exact ε = 0 mass; without the retry the point stays unreliable."""
    from taichi_gear.sweep import standin
    monkeypatch.setattr(standin, "RETRY_RELAX", 2000.0)
    split = (1024, 1, 10)
    once = standin.mc_standin(WARM, None, split=split, retry=False)
    assert once["status"] == "unreliable" and "not yet stationary" in once["message"], once["message"]
    assert not once["meta"]["stationary_mc"]["settled"] and "first_run" not in once["meta"]
    s = standin.mc_standin(WARM, None, split=split)
    first, est = s["meta"]["first_run"], s["meta"]["stationary_mc"]
    assert first["status"] == "unreliable" and first["relax_periods"] == 1 and first["spread"] > first["spread_limit"]
    assert est["relax_periods"] == 2000 and est["window_periods"] == 10 and est["paths"] == 1024
    assert est["settled"] and s["status"] != "unreliable" and "a second run" in s["message"]
    exact = stationary_masses_eps0(WARM)["upper"]
    assert abs(est["p_upper"] - exact) <= 3 * est["p_upper_bound"] + 0.005, (est["p_upper"], exact)


@pytest.mark.parametrize("args, word", [(["--standin-budget", "10"], "standin_budget"),
                                        (["--standin", "long"], "--standin")])
def test_cli_refuses_a_bad_standin_before_any_work(tmp_path, capsys, args, word):
    from taichi_gear import cli
    out = tmp_path / "o"
    rc = cli.main(["sweep", "--job", "stationary", "--vary", "eps=1e-4,2e-4", "--out", str(out)] + args)
    assert rc == 2
    err = capsys.readouterr().err
    assert word in err and not (out / "points").exists()


def test_cli_passes_continuation_and_standin_to_the_sweep(monkeypatch, tmp_path):
    from taichi_gear import cli
    from taichi_gear.commands import sweep as cmd
    seen = {}

    def fake(base, vary, **kw):
        seen.update(kw)
        raise SystemExit(0)
    monkeypatch.setattr(cmd, "run_sweep", fake)
    with pytest.raises(SystemExit):
        cli.main(["sweep", "--job", "stationary", "--vary", "eps=1e-4,2e-4", "--out", str(tmp_path / "o"),
                  "--no-continuation", "--standin", "none", "--standin-budget", "1e8"])
    assert seen["continuation"] is False
    assert seen["options"]["standin"] == "none" and seen["options"]["standin_budget"] == 1e8
    for flag, want in (["--continuation"], True), ([], None):       # None: run_sweep's default, off
        with pytest.raises(SystemExit):
            cli.main(["sweep", "--job", "stationary", "--vary", "eps=1e-4", "--out", str(tmp_path / "o"), *flag])
        assert seen["continuation"] is want
    from taichi_gear.sweep.runner import CONTINUED_JOBS
    assert "stationary" not in CONTINUED_JOBS
