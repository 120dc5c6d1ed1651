"""Result files: the format version and a saved result read back as a RunResult."""
import json

import numpy as np
import pytest

from taichi_gear.io import FORMAT_VERSION, RunResult, Status, read_result, load_result, save_result
from taichi_gear.params import ParamError


def _saved(tmp_path, **meta):
    return save_result(tmp_path / "r", dict(pdf=np.arange(6.0).reshape(2, 3)), dict(meta))


def test_a_saved_result_reads_back_as_a_run_result(tmp_path):
    out = _saved(tmp_path, status="warning", message="error estimate L1 0.012 > tol/2 = 0.01")
    r = load_result(out)
    assert isinstance(r, RunResult) and r.status == Status.WARNING and r.ok and r.out_dir == str(out)
    assert r.status_line == "warning: error estimate L1 0.012 > tol/2 = 0.01"
    assert np.array_equal(r.arrays["pdf"], np.arange(6.0).reshape(2, 3))
    assert r.meta["format_version"] == FORMAT_VERSION == load_result(out / "result.npz").meta["format_version"]


def test_a_result_without_a_status_is_unreliable(tmp_path):
    r = load_result(_saved(tmp_path))
    assert r.status == Status.UNRELIABLE and not r.ok and "no status" in r.message


def test_a_newer_format_is_refused_by_name(tmp_path):
    out = _saved(tmp_path, status="ok", message="")
    arrays, meta = read_result(out)
    meta["format_version"] = FORMAT_VERSION + 1
    np.savez(out / "result.npz", __meta__=np.array(json.dumps(meta)), **arrays)
    with pytest.raises(ParamError, match="format_version"):
        read_result(out)
    meta.pop("format_version")          # written before the version was recorded: format 0, read as before
    np.savez(out / "result.npz", __meta__=np.array(json.dumps(meta)), **arrays)
    assert load_result(out).status == Status.OK


def test_a_run_result_gives_its_grid_and_parameters_typed(tmp_path):
    """``RunResult.grid`` and ``.params`` rebuild the meta's sections as the objects that wrote them (the same
    cell area and parameters), and are None where the meta has no such section."""
    from taichi_gear.grid import Grid
    from taichi_gear.params import preset
    g = Grid(theta_min=-1e-3, theta_max=2e-3, n_theta=30, phi_min=-4e-3, phi_max=4e-3, n_phi=20)
    p = preset("table1").replace(eps=2e-4)
    r = load_result(_saved(tmp_path, status="ok", message="", grid=g.to_dict(), params=p.to_dict()))
    assert r.grid == g and r.grid.cell_area == g.cell_area
    assert r.params == p
    bare = load_result(save_result(tmp_path / "bare", dict(x=np.zeros(1)), dict(status="ok", message="")))
    assert bare.grid is None and bare.params is None
