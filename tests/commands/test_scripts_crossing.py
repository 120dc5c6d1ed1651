"""Smoke test of scripts/bench_crossing.py (--quick): it runs, prints the old/new ratios of the crossing solver,
and the new solver equals the frozen 9ea5ec3 one to round-off with the same entry counts."""
from problems import load_script


def test_bench_crossing_quick(ti_cpu, capsys):
    mod = load_script("bench_crossing")
    assert mod.main(["--quick", "--skip-twin"]) == 0
    out = capsys.readouterr().out
    assert "(a) crossing steps" in out and "old/new" in out
    line = [l for l in out.splitlines() if l.strip().startswith("kernel:")][0]
    assert line.rstrip().endswith(" 0 differing counts")
    d_theta = float(line.split("max|dTheta|/beta")[1].split(",")[0])
    d_phi = float(line.split("max|dPhi| rel")[1].split(",")[0])
    assert d_theta < 1e-13 and d_phi < 1e-13
