"""Smoke test of scripts/bench_mc.py (--quick): it runs, prints both ratios (table/numpy, table/direct) and the
table and direct steppers agree on the final states of the same seed."""
from problems import load_script


def test_bench_mc_quick(ti_cpu, capsys):
    mod = load_script("bench_mc")
    assert mod.main(["--quick"]) == 0
    out = capsys.readouterr().out
    assert "ratio table/numpy" in out and "ratio table/direct" in out and "path-steps/s" in out
    line = [l for l in out.splitlines() if "table vs direct" in l][0]
    d_theta = float(line.split("max |dΘ|")[1].split("(")[0])
    d_phi = float(line.split("max |dΦ|")[1].split(";")[0])
    assert d_theta < 1e-15 and d_phi < 1e-13          # β = 6e-4, |Φ| ~ 1e-3: round-off
    assert "histograms equal: True" in line
