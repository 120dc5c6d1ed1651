"""Smoke test of scripts/bench_mc.py (--quick): it runs, prints both ratios (table/numpy, table/direct) and the
table and direct steppers agree on the final states of the same seed."""
import importlib.util
from pathlib import Path

SCRIPT = Path(__file__).resolve().parents[2] / "scripts" / "bench_mc.py"


def test_bench_mc_quick(ti_cpu, capsys):
    spec = importlib.util.spec_from_file_location("bench_mc", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    assert mod.main(["--quick"]) == 0
    out = capsys.readouterr().out
    assert "ratio table/numpy" in out and "ratio table/direct" in out and "path-steps/s" in out
    line = [l for l in out.splitlines() if "table vs direct" in l][0]
    d_theta = float(line.split("max |dΘ|")[1].split("(")[0])
    d_phi = float(line.split("max |dΦ|")[1].split(";")[0])
    assert d_theta < 1e-15 and d_phi < 1e-13          # β = 6e-4, |Φ| ~ 1e-3: round-off
    assert "histograms equal: True" in line
