"""scripts/atlas.py: its grid, maps and generated summary from a small hand-made sweep dataset."""
import numpy as np
import xarray as xr

from problems import load_script


def _dataset(n=4):
    atlas = load_script("atlas")
    deltas, epss = atlas.grid_values(n)
    dims = ("delta", "eps")
    up = np.linspace(0.1, 0.9, n * n).reshape(n, n)
    st = np.full((n, n), "ok", dtype=object)
    st[0, 0], st[0, 1] = "unreliable", "warning"
    meth = np.full((n, n), "PI", dtype=object)
    meth[0, 0] = "MC"
    nmax = np.ones((n, n))
    nmax[2, 3] = 2.0
    ds = xr.Dataset(dict(mass_upper=(dims, up), result_status=(dims, st), method=(dims, meth),
                         n_maxima=(dims, nmax), wall_s=(dims, np.full((n, n), 10.0)),
                         standin_wall_s=(dims, np.zeros((n, n))), error_estimate=(dims, np.full((n, n), 0.004)),
                         regime=(dims, np.full((n, n), "one-sided impacts (upper)", dtype=object))),
                    coords=dict(delta=deltas, eps=epss),
                    attrs=dict(job="stationary", varied="delta,eps", base_beta=6e-4, base_kappa=110.0, base_lam=1e-5))
    return atlas, ds


def test_grid_values_span_the_map():
    atlas = load_script("atlas")
    d, e = atlas.grid_values(20)
    assert len(d) == len(e) == 20 and d[0] == 3e-5 and abs(d[-1] - 3e-3) < 1e-18 and e[0] == 1e-5
    assert np.allclose(np.diff(np.log(d)), np.log(100) / 19)


def test_summary_counts_the_statuses_by_method_and_names_the_two_peak_point(tmp_path):
    atlas, ds = _dataset()
    text = atlas.summary(ds)
    assert "| MC | 0 | 0 | 1 |" in text and "| PI | 14 | 1 | 0 |" in text
    assert "Sum of the point wall times 160 s" in text and "the sweep took" not in text
    assert "the sweep took 90 s (1.5 min) wall" in atlas.summary(ds, 90.0)
    rec = atlas.record(ds, 90.0, 2)
    assert rec["by_method"]["PI"] == dict(ok=14, warning=1, unreliable=0) and rec["by_method"]["MC"]["unreliable"] == 1
    assert rec["shown"] == dict(ok=14, warning=1, unreliable=1) and rec["points"] == 16 and rec["point_wall_s"] == 160
    part = ds.assign(standin_wall_s=ds["standin_wall_s"] + 4.0)        # a stand-in's time is inside its job's wall_s
    assert atlas.record(part, 90.0, 2)["point_wall_s"] == 160
    d, e = float(ds.delta[2]), float(ds.eps[3])
    assert f"more than one maximum (trusted PI points): 1: (δ {d:.2g}, ε {e:.2g})" in text
    paths = atlas.draw(ds, tmp_path)
    assert {p.name for p in paths} == {"atlas_mass_upper.png", "atlas_n_maxima.png", "atlas_regime.png"}
    assert all(p.stat().st_size > 1000 for p in paths)


def test_summary_lists_every_point_with_its_method_status_and_value():
    atlas, ds = _dataset(4)
    ds = ds.assign(mass_upper_error=(("delta", "eps"), np.full((4, 4), 0.002)))
    rows = [r for r in atlas.summary(ds).splitlines() if r.startswith("| ") and r.count("|") == 7][1:]
    assert len(rows) == 16
    first = rows[0].split(" | ")
    assert first[2:4] == ["MC", "unreliable"] and first[4] == f"{float(ds.mass_upper[0, 0]):.4f} ± 0.0020"
    assert "stand-in for PI (its estimate L1 0.004)" in rows[0] and "stand-in" not in rows[1]
    assert rows[1].split(" | ")[2:4] == ["PI", "warning"]


def test_the_time_split_puts_a_stand_in_point_s_pi_attempt_and_monte_carlo_apart():
    atlas, ds = _dataset()
    st = ds["standin_wall_s"].values.copy()
    st[0, 0] = 4.0                                  # the MC point's job: 10 s, of which 4 s the stand-in
    t = atlas.time_split(ds.assign(standin_wall_s=(("delta", "eps"), st)))
    assert t == dict(pi_points=150.0, pi_attempts=6.0, standins=4.0)
    assert sum(t.values()) == atlas.record(ds, None, 2)["point_wall_s"]


def test_the_record_lists_each_stand_in_run_and_the_readme_sentence_reads_it():
    """atlas.json keeps every stand-in's paths, relaxation, window and wall time from its job_meta; the README's
    atlas paragraph groups them by δ."""
    import json
    atlas, ds = _dataset(4)
    meta = np.full((4, 4), json.dumps(dict(status="ok")), dtype=object)
    meta[0, 0] = json.dumps(dict(standin=dict(paths=64, wall_s=170.5, stationary_mc=dict(relax_periods=333334,
                                                                                         window_periods=833334))))
    rec = atlas.record(ds.assign(job_meta=(("delta", "eps"), meta)), 90.0, 2)
    assert rec["standins"] == [dict(delta=float(ds.delta[0]), eps=float(ds.eps[0]), paths=64, relax_periods=333334,
                                    window_periods=833334, wall_s=170.5)]
    assert atlas.record(ds, 90.0, 2)["standins"] == []
    text = load_script("readme_tables")._standin_runs(rec)
    assert text == f" per start: δ {float(ds.delta[0]):.3g}: 64 paths x 333334 + 833334 periods, 170 s"
