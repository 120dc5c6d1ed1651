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


def _dimming_run(tmp_path, status="warning"):
    """A narrow, tall start that spreads: the first frame's peak is 36x the last frame's (as from the Fig. 6 start)."""
    p = preset("table1")
    g = default_grid(p, (80, 60))
    T, P = g.mesh()
    times = np.arange(24) * 0.5
    snaps = []
    for t in times:
        s = (1 + 5 * t / times[-1]) * 1e-4
        snaps.append(np.exp(-(T**2 + (P * 0.1) ** 2) / (2 * s**2)) / s**2)
    snaps = np.stack(snaps)
    d = tmp_path / "dim"
    save_result(d, dict(theta=g.theta, phi=g.phi, pdf=snaps[-1], pdf_mean=snaps[-1], snapshots=snaps,
                        snapshot_times=times), dict(params=p.to_dict(), status=status, kind="pi"))
    return d, g, snaps, times


def test_robust_scale_is_not_the_initial_peak(tmp_path):
    from taichi_gear.viz.animation import frame_scale
    _, _, snaps, _ = _dimming_run(tmp_path)
    v, note = frame_scale(snaps, "robust")
    assert v < 0.5 * snaps[0].max() and "percentile" in note
    assert frame_scale(snaps, "max")[0] == snaps[0].max()
    assert frame_scale(snaps, "frame")[0] is None and frame_scale(snaps)[0] is None   # the default


def test_later_frames_reach_the_top_of_the_default_scale(tmp_path):
    """The last frame shows the top colours of the map (viridis yellow) on the default scale, not on the old
    largest-of-all scale; the status is drawn in its colour."""
    from taichi_gear.viz.animation import render_frames
    d, g, snaps, times = _dimming_run(tmp_path)
    pick = [0, len(snaps) - 1]

    def yellow(f):   # viridis' top colours inside the heat map (the colour bar, right of it, always has them)
        H, W, _ = f.shape
        f = f[int(0.15 * H):int(0.85 * H), int(0.14 * W):int(0.68 * W)].astype(int)
        return int(((f[..., 0] > 200) & (f[..., 1] > 200) & (f[..., 2] < 90)).sum())
    robust = render_frames(g.theta, g.phi, snaps[pick], times[pick], 6e-4, status="warning")
    old = render_frames(g.theta, g.phi, snaps[pick], times[pick], 6e-4, scale="max", status="warning")
    assert yellow(robust[-1]) > 200 and yellow(old[-1]) == 0 and yellow(old[0]) > 0
    orange = (np.abs(robust[0].astype(int) - [255, 127, 14]).sum(-1) < 40).sum()   # tab:orange status box
    assert orange > 50


def test_animate_cli_scales(tmp_path, capsys):
    d, *_ = _dimming_run(tmp_path)
    assert cli.main(["animate", str(d), "--scale", "frame", "--format", "gif", "--max-frames", "3"]) == 0
    assert cli.main(["animate", str(d), "--free-scale", "--format", "gif", "--max-frames", "3"]) == 0
    assert cli.main(["animate", str(d), "--scale", "bogus"]) == 2
    assert "--scale" in capsys.readouterr().err
