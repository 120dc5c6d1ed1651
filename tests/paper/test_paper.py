"""The paper end to end (taichi_gear.paper, `taichi-gear paper`) and the sweep job 'stationary'."""
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from taichi_gear import cli, paper, sweep
from taichi_gear.metrics import impact_rates
from taichi_gear.grid import default_grid
from taichi_gear.model import exact_stationary_pdf
from taichi_gear.params import ParamError, preset

ROOT = Path(__file__).resolve().parents[2]
FAST = preset("fast-relax")   # ε = 0, δ = 3e-2, λ = 1e-3: relaxes in ~30 periods, exact PDF known (all in contact)
# ε = 0, 10x damping and 30x noise of Table 1: relaxes in ~700 periods; P(Θ > β) = 0.61, 1.55 entries per period into
# the upper and 0.076 into the lower contact (exact PDF): impacts on both sides
WARM = preset("table1").replace(eps=0.0, delta=3e-3, lam=3e-4)


# ---- the 'stationary' sweep job ------------------------------------------------------------------------------
def test_stationary_job_against_the_exact_pdf(ti_cpu):
    """ε = 0: the job's PDF and landscape metrics against the exact (Boltzmann) PDF on the job's own grid (its box
    chosen from the physics), and its status earned by the rules of ``pi --stationary``."""
    opts = dict(grid=[128, 96], dt=0.25)
    res = sweep.checked_result(sweep.stationary_job(WARM, opts))      # on contract
    th, ph = res["coords"]["theta"], res["coords"]["phi"]
    g = res["meta"]["grid"]
    assert (g["n_theta"], g["n_phi"]) == (128, 96)
    # the auto box sits on the stationary support: narrower than the orbits box of grid.default_ranges
    wide = default_grid(WARM, (128, 96))
    assert th[-1] - th[0] < wide.theta_max - wide.theta_min
    from taichi_gear.metrics import l1_distance, landscape_metrics
    ex = exact_stationary_pdf(th, ph, WARM)
    l1 = l1_distance(res["arrays"]["pdf_mean"], ex, th, ph)["joint"]
    m, e = res["metrics"], landscape_metrics(ex, th, ph, WARM.beta, WARM.kappa)
    # measured on 128x96 (about 10 cells per sigma): L1 0.0034, estimate 0.0077, masses within 8e-5, impact rates
    # within 0.5 %; limits about twice to three times those
    assert l1 < 0.007 and m["error_estimate"] >= l1
    for k in ("mass_upper", "mass_lower", "mass_free"):
        assert m[k] == pytest.approx(e[k], abs=3e-4), k
    for k in ("impacts_upper", "impacts_lower"):
        assert m[k] == pytest.approx(e[k], rel=0.012), k
    assert m["residual"] < 1e-7 and m["solver_status"] == "ok" and m["edge_mass"] < 1e-3
    assert 0.5 / WARM.delta < m["relaxation_periods"] < 3 / WARM.delta   # ~ the 1/δ energy relaxation
    assert res["meta"]["status"] in ("ok", "warning"), res["meta"]["message"]
    assert sweep.result_status(res["meta"])[0] == res["meta"]["status"]
    assert "pdf" in res["arrays"] and "phases" not in res["arrays"]
    assert isinstance(res["meta"]["warnings"], list)


def test_a_sweep_point_is_solved_as_pi_stationary_alone(ti_cpu):
    """Without a grid option a point chooses its own box, cells, refinement and step (the rules of
    ``run_stationary_checked``): the same grid, status and bits as the single-point solve; ``grid`` overrides the cells
    and the point is then not refined."""
    from taichi_gear.density.checked import run_stationary_checked
    forced = preset("fast-relax").replace(eps=1e-3)
    res = sweep.checked_result(sweep.stationary_job(forced, dict(max_nodes=6000)))
    alone = run_stationary_checked(forced, max_nodes=6000)
    assert res["meta"]["grid"] == alone.meta["grid"] and res["meta"]["status"] == alone.status
    assert np.array_equal(res["arrays"]["pdf_mean"], alone.arrays["pdf_mean"])
    m = res["metrics"]
    assert m["mass_upper"] == alone.meta["metrics"]["mass_upper"]
    assert m["nodes"] == alone.meta["grid"]["n_theta"] * alone.meta["grid"]["n_phi"] and m["wall_s"] > 0
    assert m["applications"] == alone.meta["applications"] and m["box_term"] == alone.meta["error_estimate"]["box"]
    fixed = sweep.stationary_job(forced, dict(grid=[40, 30], max_nodes=6000))
    assert (fixed["meta"]["grid"]["n_theta"], fixed["meta"]["grid"]["n_phi"]) == (40, 30)
    assert fixed["metrics"]["refined"] == 0.0 and "refined" not in fixed["meta"]["choice"]
    with pytest.raises(ParamError, match="max_nodes"):
        sweep.check_stationary(forced, dict(max_nodes=10))


def test_stationary_job_status_is_earned_per_point(ti_cpu):
    """The status of a point is trust.assess's, not the eigen-solver's: without the error-estimate solve a converged
    point is at best 'warning'; on a grid far too coarse the reasons name the negative mass and the impossible
    metrics, not only the solver."""
    res = sweep.checked_result(sweep.stationary_job(WARM, dict(grid=[48, 32], box="orbits", estimate=False)))
    assert res["metrics"]["solver_status"] == "ok"
    assert res["meta"]["status"] == "warning" and "no error estimate" in res["meta"]["message"]
    assert math.isnan(res["metrics"]["error_estimate"])
    bad = sweep.checked_result(sweep.stationary_job(WARM, dict(grid=[32, 24], box="orbits", estimate=False, standin="none")))
    assert sweep.result_status(bad["meta"])[0] == "unreliable"
    assert "negative mass" in bad["meta"]["message"] and "not a probability" in bad["meta"]["message"]


def test_stationary_job_refuses_bad_options_before_work():
    for opts, word in (({"grid": [48, 48], "bogus": 1}, "bogus"), ({"dt": 0.3}, "dt"), ({"interp": "cubic"}, "interp"),
                       ({"tol": 2.0}, "tol"), ({"flow": "euler"}, "flow"), ({"grid": [4, 4]}, "n_theta"),
                       ({"box": "tight"}, "box"), ({"method": "power"}, "method"), ({"estimate": 1}, "estimate")):
        with pytest.raises(ParamError, match=word):
            sweep.check_stationary(FAST, opts)
    with pytest.raises(ParamError, match="point delta"):
        sweep.run_sweep(FAST, {"delta": [3e-2]}, job="stationary", options={"dt": 0.3}, out_dir="/nonexistent/x",
                        workers=0, progress=False)


def test_sweep_cli_passes_the_pi_options():
    from taichi_gear.commands.sweep import job_options
    args = cli.build_parser().parse_args(["sweep", "--vary", "delta=3e-4", "--job", "stationary", "--out", "x",
                                          "--grid", "64x32", "--dt", "0.5", "--interp", "linear", "--tol", "1e-7"])
    assert job_options(args) == {"grid": (64, 32), "dt": 0.5, "interp": "linear", "tol": 1e-7}
    args = cli.build_parser().parse_args(["sweep", "--vary", "delta=3e-4", "--out", "x"])
    assert job_options(args) == {}
    args = cli.build_parser().parse_args(["sweep", "--vary", "delta=3e-4", "--job", "stationary", "--out", "x",
                                          "--box", "orbits", "--method", "twolevel", "--no-estimate"])
    assert job_options(args) == {"box": "orbits", "method": "twolevel", "estimate": False}


# ---- analysis helpers ----------------------------------------------------------------------------------------
def test_theta_peaks():
    x = np.linspace(-1, 1, 401)
    two = np.exp(-(x + 0.4) ** 2 / 0.01) + 0.5 * np.exp(-(x - 0.5) ** 2 / 0.005)
    assert paper.theta_peaks(x, two) == pytest.approx([-0.4, 0.5], abs=0.006)
    assert paper.theta_peaks(x, np.exp(-x**2 / 0.1)) == pytest.approx([0.0], abs=1e-12)
    # a small separate bump counts only above min_fraction; a shoulder on a flank only above min_prominence
    bump = np.exp(-(x + 0.4) ** 2 / 0.01) + 0.03 * np.exp(-(x - 0.6) ** 2 / 0.002)
    assert len(paper.theta_peaks(x, bump)) == 1
    assert len(paper.theta_peaks(x, bump, min_fraction=0.01, min_prominence=0.01)) == 2
    shoulder = np.exp(-x**2 / 0.05) + 0.05 * np.exp(-(x - 0.3) ** 2 / 0.0002)   # prominence 0.006
    assert len(paper.theta_peaks(x, shoulder)) == 1
    assert len(paper.theta_peaks(x, shoulder, min_prominence=1e-4)) == 2
    assert paper.theta_peaks(x, x + 1.0) == pytest.approx([1.0])         # a maximum on the edge node
    plateau = np.minimum(np.exp(-x**2 / 0.1), 0.8)
    assert paper.theta_peaks(x, plateau) == pytest.approx([0.0], abs=0.006)
    assert paper.theta_peaks(x, np.zeros_like(x)) == []
    with pytest.raises(ParamError):
        paper.theta_peaks(x[:2], two[:2])


def _pt(d, e, regime, mu, up=1.0, low=0.0):
    return dict(delta=d, eps=e, regime=regime, mass_upper=mu, impacts_upper=up, impacts_lower=low)


def test_design_advice_threshold_and_diagonals():
    pts = [_pt(3e-3, 1e-5, "permanent contact", 0.99), _pt(3e-4, 1e-5, "one-sided impacts (upper)", 0.6),
           _pt(3e-4, 1e-4, "one-sided impacts (upper)", 0.55), _pt(3e-5, 1e-5, "one-sided impacts (upper)", 0.5, 1, .1),
           _pt(3e-5, 1e-4, "two-sided impacts", 0.1, 1.0, 0.8), _pt(3e-4, 1e-3, "two-sided impacts", 0.2, 1.0, 0.6),
           _pt(3e-5, 1e-3, "one-sided impacts (upper)", 0.3)]   # a well-behaved point below the threshold
    a = paper.design_advice(pts)
    assert a["n"] == 7
    assert a["ratio_threshold"] == pytest.approx(3.0)     # ratios 0.03, 0.3, 0.3 bad, 3, 3, 30, 300
    assert a["n_above"] == 4 and a["n_below"] == 3 and a["bad_below"] == 2 and a["good_below"] == 1
    diag = {round(d["ratio"], 9): d for d in a["diagonals"]}
    assert set(diag) == {0.3, 3.0}
    assert diag[3.0]["spread_mass_upper"] == pytest.approx(0.05) and diag[3.0]["same_regime"]
    assert diag[0.3]["same_regime"] and diag[0.3]["spread_two_sided"] == pytest.approx(0.2)
    assert a["spread_all"]["mass_upper"] == pytest.approx(0.89)
    assert a["spearman_mass_upper"]["rho"] > 0.7
    # a bad point at a ratio shared with good ones (3e-5/1e-5 = 3.0000000000000004, 3e-4/1e-4 = 2.9999999999999996)
    c = paper.design_advice(pts[:3] + [_pt(3e-5, 1e-5, "two-sided impacts", 0.1, 1, 1)])
    assert c["ratio_threshold"] == pytest.approx(30.0) and c["bad_below"] == 1 and c["n_above"] == 2
    # the advice fails when the largest ratio is not well behaved
    b = paper.design_advice([_pt(3e-3, 1e-5, "two-sided impacts", 0.1, 1, 1), _pt(3e-5, 1e-5, "permanent contact", 1)])
    assert b["ratio_threshold"] is None


def test_regime_codes_and_orbit_labels():
    assert [paper.regime_code(k) for k in paper.REGIME_CODES] == [0, 1, 2, 3]
    assert paper.regime_code("chaos") == -1
    orbits = [dict(m=1, n_plus=1, n_minus=0, stable=True), dict(m=1, n_plus=1, n_minus=0, stable=True),
              dict(m=2, n_plus=1, n_minus=1, stable=False), dict(m=1, n_plus=0, n_minus=0, stable=True)]
    assert paper.orbit_labels(orbits) == ["P(1,0,0)", "P(1,1,0)"]
    assert paper.orbit_labels(orbits, stable_only=False) == ["P(1,0,0)", "P(1,1,0)", "P(2,1,1)"]


def test_mc_crossing_rates_equal_the_flux_of_the_exact_pdf(ti_cpu):
    """ε = 0: paths drawn from the exact stationary PDF enter each contact at the rate given by the probability
    flux of that PDF (Rice's formula, ``analysis.impact_rates``), an independent check of both."""
    g = default_grid(WARM, (256, 256))
    p = exact_stationary_pdf(g.theta, g.phi, WARM)
    flux = impact_rates(p, g.theta, g.phi, WARM.beta)
    rng = np.random.default_rng(7)
    th, ph = paper.sample_pdf(p, g, 8000, rng)
    r = paper.mc_crossing_rates(WARM, th, ph, dt=0.05, periods=2, rng=rng)
    assert r["steps"] == 40 and r["paths"] == 8000
    assert flux["upper"] > 1.0 and flux["lower"] > 0.05     # entries on both sides: a real test
    for side in ("upper", "lower"):
        assert abs(r[side] - flux[side]) < 4 * r[f"{side}_se"] + 0.01 * flux[side], (side, r[side], flux[side])
    # without noise and from rest in the free play nothing enters contact
    z = paper.mc_crossing_rates(WARM.replace(lam=0.0, delta=0.0), np.zeros(10), np.zeros(10), dt=0.5, periods=1,
                                rng=rng)
    assert z["upper"] == 0 and z["lower"] == 0


def test_exact_eps0_masses_by_quadrature_match_the_gridded_exact_pdf():
    for p in (WARM, preset("unforced"), preset("table1").replace(eps=0.0, delta=3e-5)):
        q = paper.exact_eps0_masses(p)
        e = sweep.exact_job(p, dict(grid=[2048, 64]))["metrics"]    # fine in Θ: cell-fraction masses converge
        assert q["upper"] + q["lower"] + q["free"] == pytest.approx(1.0, abs=1e-12)
        for k in ("upper", "lower", "free"):
            assert q[k] == pytest.approx(e[f"mass_{k}"], abs=2e-3), (p, k)
        assert q["std_phi"] == pytest.approx(p.lam / math.sqrt(2 * p.delta), rel=1e-12)
    # λ -> 0 at ε = 0: all mass at the bottom of the tilted contact well (Boltzmann at low temperature)
    assert paper.exact_eps0_masses(preset("unforced").replace(lam=1e-6))["upper"] > 0.999


def test_sample_pdf_follows_the_pdf(rng):
    g = default_grid(FAST, (64, 64))
    p = exact_stationary_pdf(g.theta, g.phi, FAST)
    th, ph = paper.sample_pdf(p, g, 40000, rng)
    w = p * g.cell_area
    assert np.mean(th > FAST.beta) == pytest.approx(w[g.theta > FAST.beta].sum() / w.sum(), abs=0.01)
    assert th.min() >= g.theta_min and th.max() <= g.theta_max
    with pytest.raises(ParamError):
        paper.sample_pdf(np.zeros(g.shape), g, 10, rng)


# ---- the whole pipeline --------------------------------------------------------------------------------------
FIGURES = ("fig6_snapshots", "fig7_marginals", "fig8_mc_vs_pi", "fig9_snapshots", "fig10_long_runs", "fig11_eps",
           "fig12_delta", "lambda_check", "map_mass_upper", "map_impacts_lower", "map_regime", "masses_vs_time")


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("paper") / "tiny"
    assert cli.main(["paper", "--tiny", "--out", str(out), "--quiet"]) == 0
    return out


def test_paper_tiny_writes_every_figure_and_the_report(tiny_run):
    out = tiny_run
    for name in FIGURES:
        f = out / f"{name}.png"
        assert f.exists() and f.stat().st_size > 5000, name
    for name in ("fig2_backlash", "fig3_orbits_table1", "fig4_orbits_low_damping"):
        assert (out / "deterministic" / f"{name}.png").exists(), name
    for run in ("pi_fig6", "pi_fig9", "pi_fig6_long", "pi_fig9_long"):
        assert (out / run / "pdf.gif").exists(), run
    cfg = paper.CONFIGS["tiny"]
    from taichi_gear.sweep import load_sweep
    ds = load_sweep(out / "landscape")
    assert ds.sizes["delta"] == len(cfg.deltas) and ds.sizes["eps"] == len(cfg.epss)
    assert list(ds["status"].values.ravel()) == ["ok"] * ds["status"].size
    assert {"mass_upper", "impacts_lower", "regime", "relaxation_periods", "residual", "diffusion_r"} <= set(ds)
    orbits = json.loads((out / "landscape_orbits.json").read_text())["points"]
    assert len(orbits) == len(cfg.deltas) * len(cfg.epss)
    t1 = orbits[sweep.point_key(preset("table1"))]
    assert "P(1,1,0)" in t1["stable"]
    flux = json.loads((out / "flux_check.json").read_text())["points"]
    assert len(flux) == len(cfg.flux_points)
    rep = (out / "REPORT.md").read_text()
    for head in ("## Figs. 2-4", "## Fig. 6", "## Fig. 7", "## Fig. 8", "## Fig. 9", "## Fig. 10", "## Fig. 11",
                 "## Fig. 12", "## The noise-intensity check", "## Impact rates", "## Landscape map",
                 "## The design advice"):
        assert head in rep, head
    assert "tiny' configuration" in rep
    # the numbers in the report are those on disk: the Table 1 row of the map (PI, or its Monte Carlo stand-in
    # where the point earned 'unreliable'), with the status it shows
    from taichi_gear.paper.data import map_dataset
    shown, src = map_dataset(out, ds)
    c = shown.sel(delta=3e-4, eps=1e-4)
    import re
    row = re.escape(f"| 0.0003 | 0.0001 | 3 | {c['regime'].item()}") + r"( †)?" + re.escape(
        f" | {c['mass_upper'].item():.3f} |")
    assert re.search(row, rep), row
    assert re.search(re.escape(f"| {src[(3e-4, 1e-4)]} | {c['result_status'].item()} |"), rep)
    assert (out / "long_mc.json").exists() and len(json.loads((out / "long_mc.json").read_text())["t"]) == 2
    # the λ = base point of the B-spline λ sweep was reused from the map, not recomputed
    lam = load_sweep(out / "lambda_bspline")
    assert lam.attrs["n_reused"] == 1


def test_paper_rerun_reuses_everything_and_plot_only(tiny_run, capsys):
    out = tiny_run
    before = (out / "landscape" / "sweep.nc").stat().st_mtime
    assert cli.main(["paper", "--tiny", "--out", str(out), "--quiet", "--no-animations"]) == 0
    runs = json.loads((out / "timings.json").read_text())["runs"]
    assert set(runs[-1]) == {"config", "started", "finished", "compute_total"}     # nothing computed again
    assert (out / "landscape" / "sweep.nc").stat().st_mtime == before
    assert cli.main(["paper", "--tiny", "--out", str(out), "--plot-only", "--quiet"]) == 0
    assert "REPORT.md" in capsys.readouterr().out


def test_curate_copies_small_files(tiny_run, tmp_path):
    done = paper.curate(tiny_run, tmp_path / "cur")
    names = {p.name for p in done}
    assert "REPORT.md" in names and "fig11_eps.png" in names
    total = sum(p.stat().st_size for p in done)
    assert total < 3e6 and all(p.stat().st_size <= paper.CURATED_MAX_BYTES for p in done if p.suffix == ".png")


def test_paper_bad_input_is_one_line_exit_2(tmp_path, capsys):
    f = tmp_path / "file"
    f.write_text("x")
    assert cli.main(["paper", "--tiny", "--out", str(f)]) == 2
    assert cli.main(["paper", "--tiny", "--out", str(tmp_path / "empty"), "--plot-only"]) == 2
    assert cli.main(["paper", "--tiny", "--workers", "0", "--out", str(tmp_path / "w")]) == 2
    assert cli.main(["paper", "--quick", "--tiny"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 4 and all(e.startswith("taichi-gear: error:") for e in err)


def test_configs_are_consistent():
    for name, c in paper.CONFIGS.items():
        assert 1 / c.dt == round(1 / c.dt)
        assert max(c.fig10_times) <= c.long_periods and all(t % c.long_snapshot_every == 0 for t in c.fig10_times)
        base = preset("table1")
        assert base.delta in c.deltas and base.eps in c.epss, name   # Figs. 11-12 are the map's cross
        assert all(d in c.deltas and e in c.epss for d, e in c.flux_points), name
    full = paper.CONFIGS["full"]
    assert full.deltas == (3e-5, 1.5e-4, 3e-4, 1.5e-3, 3e-3) and full.epss == (1e-5, 5e-5, 1e-4, 5e-4, 1e-3)
    assert full.lams == (1e-4, 1e-5, 1e-6) and full.long_periods == 3000 and full.dt == 0.25


def test_reproduce_script_header_and_help():
    script = ROOT / "scripts" / "reproduce_paper.py"
    text = script.read_text()
    assert "Run time" in text and "Run:" in text and '__name__ == "__main__"' in text
    r = subprocess.run([sys.executable, str(script), "--help"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and "--quick" in r.stdout and "--scheduler" in r.stdout


def test_flux_check_skips_a_monte_carlo_stand_in(tmp_path):
    """The flux check samples the PI PDF of a map point: at a point the map shows by its Monte Carlo stand-in the
    arrays are the stand-in's histogram on its own grid (not the PI grid of meta['grid']), so the point is recorded
    as a stand-in and reported so, with no PI flux (it once indexed the histogram with the PI grid and crashed)."""
    from taichi_gear.paper import compute, report
    from taichi_gear.paper.config import CONFIGS
    from taichi_gear.sweep.dataset import save_point
    from taichi_gear.sweep.points import sweep_points
    cfg = CONFIGS["tiny"]
    d, e = cfg.flux_points[0]
    pt = next(p for p in sweep_points(compute.table1_params(), {"delta": [d], "eps": [e]}))
    h = np.ones((7, 5))
    rec = dict(arrays=dict(pdf=h, pdf_mean=h, marg_theta=h.sum(1), marg_phi=h.sum(0)),
               coords=dict(theta=np.linspace(0, 1, 7), phi=np.linspace(-1, 1, 5)),
               metrics=dict(method="MC", mass_upper=0.5, mass_lower=0.0), wall_s=1.0,
               meta=dict(grid=default_grid(pt.params, (64, 32)).to_dict(), status="ok"))
    (tmp_path / "landscape" / "points").mkdir(parents=True)
    save_point(tmp_path / "landscape" / "points" / f"{pt.key}.npz", pt, "stationary", {}, rec)
    said = []
    compute._compute_flux(tmp_path, cfg, None, said.append, {})
    got = json.loads((tmp_path / "flux_check.json").read_text())["points"][pt.key]
    assert got["standin"] is True and "stand-in" in said[0]
    lines = []
    report._section_flux(tmp_path, lines)
    assert "Monte Carlo stand-in on the map (no PI flux to test)" in "".join(lines)


def test_map_summary_counts_the_pi_status_behind_a_stand_in():
    """map_summary.json's 'solved' statuses are those of path integration: a point shown by its Monte Carlo
    stand-in (status ok) counts with its PI attempt's status (unreliable), the others with their own."""
    import xarray as xr
    from taichi_gear.paper.report import solved_statuses
    jm = np.array([[json.dumps(dict(status="ok", pi=dict(status="unreliable"))), json.dumps(dict(status="warning"))]],
                  dtype=object)
    ds = xr.Dataset(dict(job_meta=(("delta", "eps"), jm),
                         result_status=(("delta", "eps"), np.array([["ok", "warning"]], dtype=object))))
    assert solved_statuses(ds) == ["unreliable", "warning"]


def test_stage_times_survive_an_interrupted_run(tmp_path):
    """compute_paper writes its timings.json entry after every stage (keyed by its start): an invocation that
    stops in a later stage keeps the times of the stages it finished, and a finished one has its end time."""
    from taichi_gear.paper import compute
    from taichi_gear.paper.config import CONFIGS
    cfg = CONFIGS["tiny"]
    compute._record_timings(tmp_path, cfg, "t0", dict(landscape=10.0), finished=False)
    compute._record_timings(tmp_path, cfg, "t0", dict(landscape=10.0, flux_check=1.0), finished=False)
    runs = json.loads((tmp_path / "timings.json").read_text())["runs"]
    assert len(runs) == 1 and runs[0]["landscape"] == 10.0 and runs[0]["finished"] is None
    compute._record_timings(tmp_path, cfg, "t1", dict(long_mc=2.0), finished=True)
    runs = json.loads((tmp_path / "timings.json").read_text())["runs"]
    assert [r["started"] for r in runs] == ["t0", "t1"] and runs[1]["finished"] is not None
