"""Smoke test of scripts/bench_mc.py (--quick): it runs and prints the Taichi/numpy ratio."""
import importlib.util
from pathlib import Path

SCRIPT = Path(__file__).resolve().parents[2] / "scripts" / "bench_mc.py"


def test_bench_mc_quick(ti_cpu, capsys):
    spec = importlib.util.spec_from_file_location("bench_mc", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    assert mod.main(["--quick"]) == 0
    out = capsys.readouterr().out
    assert "ratio taichi/numpy" in out and "path-steps/s" in out
    # the kernel and its numpy twin agree on the states (printed max |dΘ|, |dΦ|)
    line = [l for l in out.splitlines() if "ratio" in l][0]
    d_theta = float(line.split("max |dΘ|")[1].split(",")[0])
    assert d_theta < 1e-12
