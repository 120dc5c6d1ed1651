"""Smoke run of the README's main job (`taichi-gear demo`) on a tiny grid."""
from taichi_gear import cli
from taichi_gear.io import read_result


def test_demo_smoke(tmp_path, capsys):
    out = tmp_path / "demo"
    # a 48x24 grid under-resolves both parts: the demo says so (trust.assess) and exits 0 only when told to
    assert cli.main(["demo", "--out", str(out), "--periods", "2", "--grid", "48x24", "--quiet",
                     "--accept-unreliable"]) == 0
    for f in ("pi/result.npz", "pi/pdf.gif", "pi/pdf.mp4", "stationary/result.npz", "summary.png"):
        assert (out / f).exists(), f
    a, m = read_result(out / "stationary")
    assert m["kind"] == "stationary" and a["pdf"].shape == (48, 24)
    text = capsys.readouterr().out
    assert "stationary period means: P(theta > beta)" in text and "at phase 0: P(theta > beta)" in text and "demo: stationary error estimate: L1" in text
    last = text.strip().splitlines()[-1]
    assert last.startswith("unreliable: demo done in") and "stationary solve unreliable" in last
    assert m["status"] == "unreliable" and m["error_estimate"]["l1"] > 0.02
    assert cli.main(["demo", "--periods", "0", "--out", str(out)]) == 2
