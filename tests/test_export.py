"""taichi_gear.export and `taichi-gear export`: a result of each kind (pi, pi --stationary, mc; tiny runs of a few
seconds) opens as a labelled Dataset whose values are the npz arrays, whose attrs carry the status and the
parameters, and which comes back identical from netCDF; the command writes it and refuses zarr without the package."""
import importlib.util
import json

import numpy as np
import pytest

from taichi_gear.cli import main
from taichi_gear.export import (DEFAULT_SUFFIX, PARAM_SYMBOLS, _NAMES, netcdf_engine, open_result, require_zarr,
                                write_dataset)
from taichi_gear.io import read_result
from taichi_gear.params import PARAM_NAMES, ParamError

xr = pytest.importorskip("xarray")

# tiny runs: these tests are about the layout of the dataset, not about resolved PDFs
RUNS = {
    "pi": ["pi", "--grid", "24x16", "--dt", "0.25", "--periods", "2", "--set", "lam=1e-4", "--snapshot-every", "1",
           "--accept-unreliable", "--quiet"],
    "stationary": ["pi", "--stationary", "--grid", "24x16", "--set", "lam=1e-3", "--set", "delta=3e-2", "--set",
                   "eps=0", "--accept-unreliable", "--quiet"],
    "mc": ["mc", "--grid", "24x16", "--dt", "0.05", "--periods", "2", "--paths", "500", "--batches", "4", "--quiet"],
}
KINDS = tuple(RUNS)


@pytest.fixture(scope="module")
def results(tmp_path_factory, ti_cpu):
    """{kind: result directory} of one tiny run of each kind, made through the command line."""
    out = {}
    for kind, argv in RUNS.items():
        d = tmp_path_factory.mktemp(kind) / "run"
        assert main(argv + ["--out", str(d)]) == 0, kind
        out[kind] = d
    return out


def _reopened(path, engine):
    with xr.open_dataset(path, engine=engine) as ds:
        return ds.load()


@pytest.mark.parametrize("kind", KINDS)
def test_netcdf_round_trip_is_identical(results, tmp_path, kind):
    ds = open_result(results[kind])
    path, engine = write_dataset(ds, tmp_path / "r.nc")
    assert engine == netcdf_engine() and path.exists()
    back = _reopened(path, engine)
    assert back.equals(ds)
    xr.testing.assert_identical(back, ds)          # values, coords and attrs


@pytest.mark.parametrize("kind", KINDS)
def test_values_are_the_npz_arrays(results, kind):
    arrays, meta = read_result(results[kind])
    ds = open_result(results[kind])
    assert ds.attrs["kind"] == kind
    np.testing.assert_array_equal(ds["theta"].values, arrays["theta"])
    np.testing.assert_array_equal(ds["phi"].values, arrays["phi"])
    np.testing.assert_array_equal(ds["pdf"].values, arrays["pdf"])
    assert ds["pdf"].dims == ("theta", "phi")
    seen = 0
    for key, (name, dims, *_rest) in _NAMES.items():
        if key in arrays:
            np.testing.assert_array_equal(ds[name].values, arrays[key], err_msg=key)
            assert ds[name].dims == dims, key
            seen += 1
    assert seen >= 5
    # the sweep's names: pdf_mean and the marginals of it
    np.testing.assert_array_equal(ds["marg_theta"].values, arrays["marg_theta_mean"])
    np.testing.assert_array_equal(ds["marg_phi"].values, arrays["marg_phi_mean"])
    if kind == "stationary":
        K = len(arrays["phases"])
        assert ds["pdf_phases"].dims == ("phase", "theta", "phi")
        np.testing.assert_allclose(ds["phase"].values, (np.arange(K) + 1) / K)
        dphi = arrays["phi"][1] - arrays["phi"][0]
        np.testing.assert_allclose(ds["marg_theta_phases"].values, arrays["phases"].sum(2) * dphi)
        z = arrays["eigenvalues"]
        np.testing.assert_array_equal(ds["eigenvalues_real"].values + 1j * ds["eigenvalues_imag"].values, z)
        for k, v in meta["metrics"].items():      # the landscape metrics of pdf_mean, under their own names
            assert ds[k].item() == v, k
    else:
        assert ds["pdf_snapshots"].dims == ("time", "theta", "phi")
        np.testing.assert_array_equal(ds["time"].values, arrays["snapshot_times"])
    if kind == "pi":
        np.testing.assert_array_equal(ds["step_time"].values, arrays["step_times"])
        assert ds["mass"].dims == ("step_time",)
    if kind == "mc":
        assert list(ds["region"].values) == ["lower", "free", "upper"]
        assert ds["pdf_batches"].dims == ("batch", "theta", "phi")
    for k, v in meta["gear"].items():
        if isinstance(v, (int, float)) and not isinstance(v, bool):
            assert ds[f"gear_{k}"].item() == pytest.approx(float(v)), k


@pytest.mark.parametrize("kind", KINDS)
def test_attrs_carry_status_parameters_and_are_netcdf_safe(results, kind):
    _, meta = read_result(results[kind])
    a = open_result(results[kind]).attrs
    assert a["status"] == meta["status"] and a["message"] == meta["message"]
    assert a["package_version"] == meta["package_version"]
    for n in PARAM_NAMES:
        assert a[n] == meta["params"][n] and a[f"{n}_symbol"] == PARAM_SYMBOLS[n]
    assert a["beta_symbol"] == "β" and a["lam_units"] == "dimensionless, eq. (9)-(11)"
    assert a["dt"] == meta["dt"] and a["grid_n_theta"] == 24 and a["grid_n_phi"] == 16
    assert json.loads(a["meta_json"]) == meta
    for k, v in a.items():
        assert isinstance(v, (str, int, float, np.ndarray)) and not isinstance(v, bool), (k, v)


def test_single_results_share_the_sweep_names(results):
    from taichi_gear.sweep.config import ARRAY_DIMS
    from taichi_gear.sweep.jobs import job_metric_names
    for kind in KINDS:
        ds = open_result(results[kind])
        for name, dims in ARRAY_DIMS.items():
            assert ds[name].dims == dims, (kind, name)
    ds = open_result(results["stationary"])
    shared = [m for m in job_metric_names("stationary") if m in ds]
    assert {"mass_upper", "mass_lower", "mass_free", "force_mean"} <= set(shared)
    assert any(m.startswith("gear_") for m in shared)


def test_engine_falls_back_to_scipy(monkeypatch):
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a: None if name in ("h5netcdf", "netCDF4") else real(name, *a))
    assert netcdf_engine() == "scipy"
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: object() if name == "h5netcdf" else None)
    assert netcdf_engine() == "h5netcdf"


def test_zarr_without_the_package_names_it(monkeypatch):
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None)
    with pytest.raises(ParamError, match="'zarr' package"):
        require_zarr()


def test_export_command_writes_netcdf(results, tmp_path, capsys):
    d = results["mc"]
    assert main(["export", str(d)]) == 0
    line = capsys.readouterr().out.strip()
    assert line.startswith(f"export: wrote {d / 'result.nc'}") and "status ok" in line
    xr.testing.assert_identical(_reopened(d / "result.nc", netcdf_engine()), open_result(d))
    out = tmp_path / "sub" / "s.nc"
    assert main(["export", str(results["stationary"]), "--to", "netcdf", "--out", str(out)]) == 0
    assert _reopened(out, netcdf_engine()).attrs["kind"] == "stationary"


def test_export_command_refuses_bad_input(results, tmp_path, capsys, monkeypatch):
    assert main(["export", str(tmp_path)]) == 2
    assert "no result.npz" in capsys.readouterr().err
    assert main(["export", str(results["pi"]), "--to", "hdf"]) == 2
    assert "--to" in capsys.readouterr().err
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "zarr" else real(name, *a))
    out = tmp_path / "z.zarr"
    assert main(["export", str(results["pi"]), "--to", "zarr", "--out", str(out)]) == 2
    err = [s for s in capsys.readouterr().err.splitlines() if s.strip()]
    assert len(err) == 1 and "'zarr' package" in err[0] and not out.exists()


@pytest.mark.skipif(importlib.util.find_spec("zarr") is None, reason="the zarr package is not installed")
def test_export_command_writes_zarr(results, tmp_path, capsys):
    out = tmp_path / f"r{DEFAULT_SUFFIX['zarr']}"
    assert main(["export", str(results["pi"]), "--to", "zarr", "--out", str(out)]) == 0
    with xr.open_zarr(out) as back:
        assert back.load().equals(open_result(results["pi"]))


def test_open_result_is_public_api():
    import taichi_gear
    assert "open_result" in taichi_gear.__all__ and taichi_gear.open_result is open_result
