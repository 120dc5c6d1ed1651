"""``taichi-gear mc --like DIR``: Monte Carlo on the box, cells and parameters of a saved result, compared cell by
cell; a bad DIR is one line that names --like."""
import numpy as np
import pytest

from taichi_gear import cli
from taichi_gear.grid import default_grid
from taichi_gear.io import read_result, save_result
from taichi_gear.params import GearParams


def _pi_like(path, params, grid, **meta):
    """A stand-in for a saved PI result (``mc --like`` reads only its metadata)."""
    pdf = np.ones(grid.shape) / (grid.n_theta * grid.n_phi * grid.cell_area)
    save_result(path, dict(theta=grid.theta, phi=grid.phi, pdf=pdf, pdf_mean=pdf),
                dict(kind="pi", params=params.to_dict(), grid=grid.to_dict(), **meta))
    return path


def test_mc_like_takes_grid_params_start_and_periods(ti_cpu, tmp_path, capsys):
    p = GearParams(lam=1e-4, delta=3e-3)
    d = default_grid(p, (24, 16))
    g = default_grid(p, (24, 16), (1.07 * d.theta_min, 1.03 * d.theta_max), (1.11 * d.phi_min, 1.05 * d.phi_max))
    src = _pi_like(tmp_path / "pi", p, g, init="gauss:0,0,0.0002,0.001", periods=2)
    out = tmp_path / "mc"
    rc = cli.main(["mc", "--like", str(src), "--set", "eps=2e-4", "--paths", "2000", "--dt", "0.1", "--quiet",
                   "--out", str(out)])
    assert rc == 0
    _, meta = read_result(out)
    assert meta["grid"] == g.to_dict()                                  # the same box and cells, to the bit
    assert meta["params"] == dict(p.to_dict(), eps=2e-4)               # its parameters, --set on top
    assert meta["periods"] == 2 and meta["init"] == "gauss:0.0,0.0,0.0002,0.001"
    assert "like" in capsys.readouterr().out
    assert cli.main(["compare", str(src), str(out), "--boot", "20"]) == 0
    text = capsys.readouterr().out
    assert "regridded" not in text and "eps 0.0001 vs 0.0002" in text


@pytest.mark.parametrize("case", ["missing", "empty", "garbage", "nogrid", "grid_option"])
def test_mc_like_bad_dir_is_one_line_naming_like(tmp_path, capsys, no_kernels, case):
    d = tmp_path / "src"
    argv = []
    if case == "empty":
        d.mkdir()
    elif case == "garbage":
        d.mkdir()
        (d / "result.npz").write_bytes(b"not a zip")
    elif case == "nogrid":
        save_result(d, dict(pdf=np.zeros((8, 8))), dict(kind="pi"))
    elif case == "grid_option":
        _pi_like(d, GearParams(), default_grid(GearParams(), (16, 16)))
        argv = ["--theta-range", "-1e-3,1e-3"]
    rc = cli.main(["mc", "--like", str(d), "--paths", "100", "--out", str(tmp_path / "out")] + argv)
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "--like" in err[0], err
    assert not (tmp_path / "out").exists()
