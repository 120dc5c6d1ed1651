"""Smoke run of the deterministic figures (``taichi-gear figures --quick`` = scripts/deterministic_figures.py)."""
import json
import subprocess
import sys
from pathlib import Path

from taichi_gear import cli

ROOT = Path(__file__).resolve().parents[2]


def test_figures_quick(ti_cpu, tmp_path, capsys):
    out = tmp_path / "det"
    assert cli.main(["figures", "--quick", "--out", str(out), "--quiet"]) == 0
    for name in ("fig2_backlash", "fig3_orbits_table1", "fig4_orbits_low_damping", "strobe_table1",
                 "strobe_low-damping", "basin_table1"):
        f = out / f"{name}.png"
        assert f.exists() and f.stat().st_size > 5000, name
    orbits = json.loads((out / "orbits_table1.json").read_text())
    assert any((o["m"], o["n_plus"], o["n_minus"], o["stable"]) == (1, 1, 0, True) for o in orbits)
    # re-plot only, from the saved results
    assert cli.main(["figures", "--plot-only", "--out", str(out), "--quiet"]) == 0


def test_script_header_and_help():
    script = ROOT / "scripts" / "deterministic_figures.py"
    text = script.read_text()
    assert "Run time" in text and "Run:" in text
    r = subprocess.run([sys.executable, str(script), "--help"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and "--quick" in r.stdout
