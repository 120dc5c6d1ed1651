"""Parameter sweeps (taichi_gear.sweep, `taichi-gear sweep`): local processes, Dask, resume, dataset, map, CLI."""
import math
import os
import uuid
import warnings
from pathlib import Path

import numpy as np
import pytest
import xarray as xr
from problems import stationary_masses_eps0

from taichi_gear import cli, sweep
from taichi_gear.sweep import jobs as sweep_jobs
from taichi_gear.metrics import PERMANENT_CONTACT, marginals
from taichi_gear.grid import default_grid
from taichi_gear.io import read_result
from taichi_gear.model import exact_stationary_pdf
from taichi_gear.params import GearParams, ParamError, preset

LOG_ENV = "TAICHI_GEAR_TEST_SWEEP_LOG"  # directory where counting_exact leaves one file per call
BASE = preset("unforced")
VARY = {"delta": [3e-5, 3e-4], "lam": [1e-5, 3e-5]}
OPTIONS = {"grid": (48, 24)}


def counting_exact(params, options):
    """The 'exact' job, leaving a file per call in $LOG_ENV (works in spawned worker processes too)."""
    d = os.environ.get(LOG_ENV)
    if d:
        (Path(d) / uuid.uuid4().hex).touch()
    return sweep.exact_job(params, options)


def sized_by_delta(params, options):
    """The 'exact' job on a grid whose size grows with δ (as the stationary job sizes each point's grid)."""
    n = 24 if params.delta < 1e-4 else 36
    return sweep.exact_job(params, dict(options, grid=(n, n // 2 + 4)))


def failing_at_low_delta(params, options):
    if params.delta < 1e-4:
        raise FloatingPointError("solver diverged (test)")
    return sweep.exact_job(params, options)


def off_contract_at_low_delta(params, options):
    res = sweep.exact_job(params, options)
    if params.delta < 1e-4:
        res["arrays"]["marg_phi"] = res["arrays"]["marg_phi"][:-1]
    return res


def _calls(log):
    return len(list(Path(log).iterdir()))


@pytest.fixture(scope="module")
def local_run(tmp_path_factory):
    """The 2x2 sweep with the 'exact' job (counting) in 2 spawned local processes."""
    out = tmp_path_factory.mktemp("sweep_local")
    log = tmp_path_factory.mktemp("calls")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv(LOG_ENV, str(log))
        mp.setitem(sweep.JOBS, "exact", counting_exact)
        ds = sweep.run_sweep(BASE, VARY, job="exact", options=OPTIONS, out_dir=out, workers=2, progress=False)
    return ds, out, log


def test_local_sweep_dataset(local_run):
    ds, out, log = local_run
    assert _calls(log) == 4  # each point once, in the worker processes
    assert ds.attrs["n_computed"] == 4 and ds.attrs["n_reused"] == 0 and ds.attrs["job"] == "exact"
    assert ds["pdf_mean"].dims == ("delta", "lam", "theta", "phi")
    assert ds["pdf_mean"].shape == (2, 2, 48, 24)
    assert ds["marg_theta"].dims == ("delta", "lam", "theta") and ds["marg_phi"].dims == ("delta", "lam", "phi")
    np.testing.assert_array_equal(ds["delta"].values, VARY["delta"])
    np.testing.assert_array_equal(ds["lam"].values, VARY["lam"])
    assert list(ds["status"].values.ravel()) == ["ok"] * 4
    assert "theta" not in ds.coords  # the default grid depends on delta and lam: no common grid
    assert float(ds.attrs["base_kappa"]) == BASE.kappa

    # one point against a direct job call and against the model
    p = BASE.replace(delta=3e-4, lam=3e-5)
    direct = sweep.exact_job(p, dict(OPTIONS))
    pt = ds.sel(delta=3e-4, lam=3e-5)
    np.testing.assert_array_equal(pt["pdf_mean"].values, direct["arrays"]["pdf_mean"])
    np.testing.assert_array_equal(pt["theta_nodes"].values, direct["coords"]["theta"])
    np.testing.assert_array_equal(pt["phi_nodes"].values, direct["coords"]["phi"])
    for k, v in direct["metrics"].items():
        assert pt[k].item() == v, k
    g = default_grid(p, OPTIONS["grid"])
    np.testing.assert_allclose(pt["pdf_mean"].values, exact_stationary_pdf(g.theta, g.phi, p), rtol=1e-14)
    mt, mp = marginals(pt["pdf_mean"].values, g.theta, g.phi)
    np.testing.assert_allclose(pt["marg_theta"].values, mt, rtol=1e-14)
    assert float(pt["marg_phi"].sum()) * g.dphi == pytest.approx(1.0, abs=1e-12)

    # the file on disk is the same dataset; a point file is a readable result
    xr.testing.assert_identical(sweep.load_sweep(out), ds)
    arrays, meta = read_result(out / "points" / f"{sweep.point_key(p)}.npz")
    np.testing.assert_array_equal(arrays["pdf_mean"], direct["arrays"]["pdf_mean"])
    assert meta["job"] == "exact" and meta["params"] == p.to_dict()


def test_rerun_skips_finished_points(local_run, monkeypatch, tmp_path):
    ds, out, _ = local_run
    log = tmp_path / "calls"
    log.mkdir()
    monkeypatch.setenv(LOG_ENV, str(log))
    monkeypatch.setitem(sweep.JOBS, "exact", counting_exact)
    files = sorted((out / "points").glob("*.npz"))
    stamp = {f: f.stat().st_mtime_ns for f in files}
    again = sweep.run_sweep(BASE, VARY, job="exact", options=OPTIONS, out_dir=out, workers=2, progress=False)
    assert _calls(log) == 0
    assert again.attrs["n_computed"] == 0 and again.attrs["n_reused"] == 4
    assert {f: f.stat().st_mtime_ns for f in files} == stamp  # not rewritten
    xr.testing.assert_equal(again, ds)
    assert list(again.data_vars) == list(ds.data_vars)  # same metric order from the point files

    # a lost point is computed again, alone (in this process)
    lost = out / "points" / f"{sweep.point_key(BASE.replace(delta=3e-5, lam=3e-5))}.npz"
    lost.unlink()
    third = sweep.run_sweep(BASE, VARY, job="exact", options=OPTIONS, out_dir=out, workers=0, progress=False)
    assert _calls(log) == 1 and lost.exists()
    assert third.attrs["n_computed"] == 1 and third.attrs["n_reused"] == 3
    xr.testing.assert_equal(third.drop_vars("wall_s"), ds.drop_vars("wall_s"))


def test_a_point_of_another_version_is_computed_again_unless_asked(local_run, monkeypatch, tmp_path, capsys):
    """A finished point written by another taichi_gear version is not reused silently: computed again and said so,
    or reused with reuse_older=True."""
    import taichi_gear.sweep.runner as runner
    _, out, _ = local_run
    monkeypatch.setattr(runner, "version", lambda: "99.0")
    kept = sweep.run_sweep(BASE, VARY, job="exact", options=OPTIONS, out_dir=out, workers=0, progress=False,
                           reuse_older=True)
    assert kept.attrs["n_reused"] == 4 and kept.attrs["n_computed"] == 0
    again = sweep.run_sweep(BASE, VARY, job="exact", options=OPTIONS, out_dir=out, workers=0, progress=True)
    assert again.attrs["n_reused"] == 0 and again.attrs["n_computed"] == 4
    assert "this is 99.0" in capsys.readouterr().err


def test_other_options_in_same_out_dir_refused(local_run):
    _, out, _ = local_run
    with pytest.raises(ParamError, match="another --out"):
        sweep.run_sweep(BASE, VARY, options={"grid": (32, 16)}, out_dir=out, workers=0, progress=False)


def test_dask_cluster_equals_local(local_run, tmp_path):
    distributed = pytest.importorskip("distributed")
    ds, _, _ = local_run
    # threads in this process (fast, reliable), but a real TCP scheduler on the loopback address
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False, protocol="tcp",
                                  host="127.0.0.1", dashboard_address=None) as cluster:
        assert cluster.scheduler_address.startswith("tcp://127.0.0.1:")
        dd = sweep.run_sweep(BASE, VARY, options=OPTIONS, out_dir=tmp_path, scheduler=cluster.scheduler_address,
                             progress=False)
    assert dd.attrs["n_computed"] == 4
    xr.testing.assert_equal(dd.drop_vars("wall_s"), ds.drop_vars("wall_s"))
    assert len(list((tmp_path / "points").glob("*.npz"))) == 4


def test_unreachable_scheduler_is_param_error(tmp_path, monkeypatch):
    from taichi_gear.sweep import executors
    monkeypatch.setattr(executors, "SCHEDULER_TIMEOUT_S", 1.0)
    with pytest.raises(ParamError, match="scheduler = "):
        sweep.run_sweep(BASE, {"delta": [3e-4]}, options=OPTIONS, out_dir=tmp_path / "o",
                        scheduler="tcp://127.0.0.1:9", progress=False)
    assert not (tmp_path / "o").exists()


def test_failed_point_reported_and_retried(tmp_path):
    vary = {"delta": [3e-5, 3e-4]}
    with pytest.warns(RuntimeWarning, match="solver diverged"):
        ds = sweep.run_sweep(BASE, vary, job=failing_at_low_delta, options=OPTIONS, out_dir=tmp_path, workers=0,
                             progress=False)
    assert ds.attrs["n_failed"] == 1 and ds.attrs["n_computed"] == 1
    assert ds["status"].sel(delta=3e-5).item().startswith("failed: FloatingPointError")
    assert np.isnan(ds["mass_upper"].sel(delta=3e-5).item()) and ds["regime"].sel(delta=3e-5).item() == ""
    assert ds["status"].sel(delta=3e-4).item() == "ok" and ds["mass_upper"].sel(delta=3e-4).item() > 0.1
    assert ds.attrs["job"] == f"{__name__}.failing_at_low_delta"
    with pytest.warns(RuntimeWarning):  # the failed point is tried again, the good one reused
        again = sweep.run_sweep(BASE, vary, job=failing_at_low_delta, options=OPTIONS, out_dir=tmp_path,
                                workers=0, progress=False)
    assert again.attrs["n_reused"] == 1 and again.attrs["n_failed"] == 1


def test_validation_before_any_work(tmp_path):
    out = tmp_path / "never"
    cases = [
        ({"gamma": [1.0]}, {}, "valid names: beta, delta, eps, kappa, lam"),
        ({"delta": []}, {}, "empty"),
        ({"delta": ["x"]}, {}, "not a number"),
        ({"delta": [float("nan")]}, {}, "finite"),
        ({"delta": [1e-4, 1e-4]}, {}, "repeated"),
        ({"kappa": [-1.0]}, {}, "kappa"),
        ({"delta": [1e-4]}, dict(workers=-1), "workers = -1"),
        ({"delta": [1e-4]}, dict(workers=1, scheduler="tcp://127.0.0.1:1"), "not both"),
        ({"delta": [1e-4]}, dict(job="nosuch"), "valid jobs: exact"),
        ({"delta": [1e-4]}, dict(job=lambda p, o: None), "module-level"),
        ({"delta": [1e-4]}, dict(options={"grid": (4, 4)}), "n_theta"),
        ({"delta": [1e-4]}, dict(options={"dt": 0.1}), "no option 'dt'"),
    ]
    for vary, kw, msg in cases:
        with pytest.raises(ParamError, match=msg):
            sweep.run_sweep(BASE, vary, out_dir=out, progress=False, **kw)
    with pytest.raises(ParamError, match="eps = 0"):  # the exact job refuses forced points
        sweep.run_sweep(BASE, {"eps": [0.0, 1e-4]}, out_dir=out, progress=False)
    assert not out.exists()


def test_parse_vary():
    assert sweep.parse_vary(["delta=3e-5, 1.5e-4,3e-4", "eps=0"]) == {"delta": (3e-5, 1.5e-4, 3e-4), "eps": (0.0,)}
    for bad, msg in [(["delta"], "NAME=V1"), (["delta=1,,2"], "empty entry"), (["delta=1", "delta=2"], "twice")]:
        with pytest.raises(ParamError, match=msg):
            sweep.parse_vary(bad)


@pytest.mark.parametrize("vary", ["delta=abc", "foo=1,2", "delta=", "delta=-1", "delta=1e-4,1e-4", "delta"])
def test_cli_bad_vary_exit_2_one_line(vary, tmp_path, capsys):
    out = tmp_path / "o"
    rc = cli.main(["sweep", "--preset", "unforced", "--vary", vary, "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 2
    assert len(err.strip().splitlines()) == 1 and err.startswith("taichi-gear: error:") and "--vary" in err
    assert not out.exists()


def test_cli_exact_needs_eps_0(tmp_path, capsys):
    rc = cli.main(["sweep", "--vary", "delta=1e-4,3e-4", "--out", str(tmp_path / "o")])  # table1: eps = 1e-4
    err = capsys.readouterr().err
    assert rc == 2 and len(err.strip().splitlines()) == 1 and "eps = 0" in err


def test_cli_runs_prints_table_and_map(tmp_path, capsys):
    out = tmp_path / "o"
    rc = cli.main(["sweep", "--preset", "unforced", "--vary", "delta=3e-5,3e-4", "--vary", "kappa=50,110",
                   "--grid", "32x16", "--workers", "0", "--quiet", "--out", str(out), "--map", "impacts_upper"])
    text = capsys.readouterr().out
    assert rc == 0
    lines = text.splitlines()
    assert lines[0].split()[:4] == ["delta", "kappa", "mass_upper", "mass_lower"]
    assert sum(ln.rstrip().endswith("ok") for ln in lines) == 4
    ds = sweep.load_sweep(out)
    assert ds.attrs["options"] == '{"grid": [32, 16]}' and ds["pdf_mean"].shape == (2, 2, 32, 16)
    assert (out / "map_impacts_upper.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_plot_map_png_with_overlay(local_run, tmp_path):
    ds, _, _ = local_run
    path = tmp_path / "map.png"
    labels = {(3e-5, 1e-5): "P(1,1,1)", (3e-4, 3e-5): "P(1,1,0)"}
    fig = sweep.plot_map(ds, x="delta", y="lam", metric="mass_upper", path=path, overlay=labels)
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and path.stat().st_size > 5000
    ax = fig.axes[0]
    assert ax.get_xscale() == "log" and ax.get_yscale() == "linear"  # delta spans a decade, lam a factor 3
    texts = [t.get_text() for t in ax.texts]
    assert len(texts) == 4
    want = f"{ds['mass_upper'].sel(delta=3e-4, lam=3e-5).item():.3g}\nP(1,1,0)"
    assert want in texts
    fig2 = sweep.plot_map(ds, x="lam", y="delta", metric="impacts_upper", overlay="regime")
    assert any("impacts" in t.get_text().split("\n")[-1] for t in fig2.axes[0].texts)
    with pytest.raises(ParamError, match="numeric"):
        sweep.plot_map(ds, x="delta", y="lam", metric="regime")
    with pytest.raises(ParamError, match="not a varied parameter"):
        sweep.plot_map(ds, x="delta", y="eps")


def test_exact_job_contract():
    p = GearParams(eps=0.0)
    res = sweep.exact_job(p, {"grid": (64, 32)})
    pdf, th, ph = res["arrays"]["pdf_mean"], res["coords"]["theta"], res["coords"]["phi"]
    assert pdf.shape == (64, 32) and th.shape == (64,) and ph.shape == (32,)
    assert pdf.sum() * (th[1] - th[0]) * (ph[1] - ph[0]) == pytest.approx(1.0, abs=1e-12)
    m = res["metrics"]
    assert m["mass_upper"] + m["mass_lower"] + m["mass_free"] == pytest.approx(1.0, abs=1e-12)
    # against the closed-form masses of the exact PDF (0.581 upper; the 64x32 node sums are 1.4e-3 off it): the back
    # side lies 4πδ·2β·2δ/λ² = 27 (in units of the noise temperature) uphill, never reached, and the upper contact
    # holds less than PERMANENT_CONTACT: one-sided impacts on the drive side
    exact = stationary_masses_eps0(p)
    assert m["mass_upper"] == pytest.approx(exact["upper"], abs=3e-3) and m["mass_lower"] < 1e-9
    assert exact["upper"] < PERMANENT_CONTACT and exact["lower"] < 1e-9
    assert m["regime"] == "one-sided impacts (upper)"
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sweep.check_exact(p, {"grid": [64, 32], "arch": "cpu"})


def test_common_grid_gives_index_coords(tmp_path):
    """With fixed ranges every point has the same grid: theta, phi become 1-D coordinates (ds.sel works)."""
    opts = {"grid": (40, 20), "theta_range": (-1.2e-3, 1.2e-3), "phi_range": (-4e-3, 4e-3)}
    ds = sweep.run_sweep(BASE, {"lam": [1e-5, 2e-5]}, options=opts, out_dir=tmp_path, workers=0, progress=False)
    assert ds["theta"].dims == ("theta",) and ds["phi"].dims == ("phi",)
    np.testing.assert_array_equal(ds["theta"].values, ds["theta_nodes"].isel(lam=1).values)
    assert ds["theta"][0].item() == pytest.approx(-1.2e-3 + 1.2e-3 / 40)
    xr.testing.assert_identical(sweep.load_sweep(tmp_path / "sweep.nc"), ds)
    # more noise spreads the PDF: std of Θ grows with λ
    th = ds["theta"]
    mean = (ds["marg_theta"] * th).sum("theta") / ds["marg_theta"].sum("theta")
    var = (ds["marg_theta"] * (th - mean) ** 2).sum("theta") / ds["marg_theta"].sum("theta")
    assert float(var.sel(lam=2e-5)) > float(var.sel(lam=1e-5))


def test_stdin_main_falls_back_to_this_process(tmp_path, monkeypatch):
    """Spawned workers cannot re-import a __main__ that is no file (``python -``): warn, run here, succeed."""
    import sys
    import types
    fake = types.ModuleType("__main__")
    fake.__file__ = "<stdin>"
    fake.__spec__ = None
    monkeypatch.setitem(sys.modules, "__main__", fake)
    with pytest.warns(RuntimeWarning, match="running in this process"):
        ds = sweep.run_sweep(BASE, {"delta": [3e-4]}, options=OPTIONS, out_dir=tmp_path, workers=2, progress=False)
    assert ds.attrs["n_computed"] == 1 and ds.attrs["n_failed"] == 0


def test_off_contract_result_is_a_failed_point(tmp_path):
    with pytest.warns(RuntimeWarning, match="marg_phi has shape"):
        ds = sweep.run_sweep(BASE, {"delta": [3e-5, 3e-4]}, job=off_contract_at_low_delta, options=OPTIONS,
                             out_dir=tmp_path, workers=0, progress=False)
    assert ds["status"].values.tolist() == [ds["status"].values[0], "ok"] and ds.attrs["n_failed"] == 1
    assert len(list((tmp_path / "points").glob("*.npz"))) == 1
    with pytest.raises(RuntimeError, match="all 1 points failed"), pytest.warns(RuntimeWarning):
        sweep.run_sweep(BASE, {"delta": [3e-5]}, job=off_contract_at_low_delta, options=OPTIONS,
                        out_dir=tmp_path / "b", workers=0, progress=False)


def test_exact_job_gear_metrics_balance_the_drive_torque():
    """ε = 0: the stationary mean of dΦ/dt vanishes and E[Φ] = 0, so the mean mesh force equals 4πδ (force balance)
    on the exact PDF; the gear metrics are sweep metrics of the exact job too."""
    p = GearParams(eps=0.0, delta=3e-2, lam=1e-2)            # P(Θ > β) = 0.69: the gear rattles
    res = sweep.exact_job(p, {"grid": (256, 128)})
    g, m = res["meta"]["gear"], res["metrics"]
    assert abs(g["force_mean"] / (4 * math.pi * p.delta) - 1) < 1e-3
    assert g["separations_per_period"] > 0.1 and m["gear_dynamic_factor"] == g["dynamic_factor"]
    assert {f"gear_{k}" for k in sweep_jobs.GEAR_MAP_METRICS} <= set(sweep_jobs.job_metric_names("exact"))


@pytest.mark.parametrize("address", ["not a url", "http://127.0.0.1:8786", "tcp://host:99999", "tcp//127.0.0.1:1"])
def test_a_bad_scheduler_address_is_refused_before_any_work(address, capsys):
    from taichi_gear import cli
    assert cli.main(["sweep", "--vary", "lam=1e-5,2e-5", "--preset", "unforced", "--scheduler", address,
                     "--out", "/tmp/never-written"]) == 2
    err = [s for s in capsys.readouterr().err.splitlines() if s.strip()]
    assert len(err) == 1 and "--scheduler" in err[0] and "tcp://127.0.0.1:8786" in err[0]


def test_points_of_different_grid_sizes_make_one_dataset(tmp_path):
    """Each point keeps its own grid: the dataset's theta/phi dims are the largest, a smaller point is padded with
    NaN, and its own nodes and PDF come back unchanged."""
    ds = sweep.run_sweep(BASE, {"delta": [3e-5, 3e-4]}, job=sized_by_delta, options={}, out_dir=tmp_path, workers=0,
                         progress=False)
    assert ds.sizes["theta"] == 36 and ds.sizes["phi"] == 22
    small = ds.sel(delta=3e-5)
    th = small["theta_nodes"].values
    assert np.isfinite(th[:24]).all() and np.isnan(th[24:]).all()
    pdf = small["pdf_mean"].values
    assert np.isnan(pdf[24:, :]).all() and np.isnan(pdf[:, 16:]).all() and np.isfinite(pdf[:24, :16]).all()
    pt = sweep.load_point(tmp_path / "points" / f"{sweep.point_key(BASE.replace(delta=3e-5))}.npz")
    assert np.array_equal(pdf[:24, :16], pt["arrays"]["pdf_mean"]) and np.array_equal(th[:24], pt["coords"]["theta"])
    assert "theta" not in ds.coords                       # no common grid
