import numpy as np
import pytest

from taichi_gear import cli
from taichi_gear.viz.animation import animate_result
from taichi_gear.grid import default_grid
from taichi_gear.io import save_result
from taichi_gear.params import preset


def _fake_run(tmp_path):
    """A result directory with moving-Gaussian snapshots (a stand-in for a PI run: the animation never computes)."""
    p = preset("table1")
    g = default_grid(p, (40, 30))
    T, P = g.mesh()
    times = np.arange(5) * 0.5
    snaps = np.stack([np.exp(-((T - 1e-4 * t) ** 2) / (2 * (2e-4) ** 2) - P**2 / (2 * (1e-3) ** 2)) for t in times])
    d = tmp_path / "run"
    save_result(d, dict(theta=g.theta, phi=g.phi, pdf=snaps[-1], pdf_mean=snaps.mean(0), snapshots=snaps,
                        snapshot_times=times), dict(params=p.to_dict()))
    return d


def test_animation_gif_and_mp4(tmp_path):
    import imageio.v2 as imageio
    d = _fake_run(tmp_path)
    paths = animate_result(d)
    assert [x.name for x in paths] == ["pdf.gif", "pdf.mp4"]
    gif = imageio.mimread(paths[0])
    assert len(gif) == 5
    # frames differ (the blob moves): the animation is not one repeated image
    assert np.abs(gif[0].astype(float) - gif[-1].astype(float)).mean() > 0.1
    assert paths[1].stat().st_size > 1000


def test_animate_cli(tmp_path, capsys):
    d = _fake_run(tmp_path)
    assert cli.main(["animate", str(d), "--log", "--format", "gif"]) == 0
    assert (d / "pdf_log.gif").exists()
    assert cli.main(["animate", str(tmp_path / "missing")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "result_dir" in err[0]
