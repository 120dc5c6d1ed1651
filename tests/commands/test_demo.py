"""Smoke run of the README's main job (`taichi-gear demo`) on a tiny grid."""
from taichi_gear import cli
from taichi_gear.io import load_result


def test_demo_smoke(tmp_path, capsys):
    out = tmp_path / "demo"
    assert cli.main(["demo", "--out", str(out), "--periods", "2", "--grid", "48x24", "--quiet"]) == 0
    for f in ("pi/result.npz", "pi/pdf.gif", "pi/pdf.mp4", "stationary/result.npz", "summary.png"):
        assert (out / f).exists(), f
    a, m = load_result(out / "stationary")
    assert m["kind"] == "stationary" and a["pdf"].shape == (48, 24)
    assert "stationary P(theta > beta)" in capsys.readouterr().out
    assert cli.main(["demo", "--periods", "0", "--out", str(out)]) == 2
