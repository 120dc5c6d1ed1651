"""Smoke runs of the PI scripts (scripts/bench_pi.py, scripts/accuracy_eps0.py) with --quick."""

import pytest
from problems import load_script


def _load(name):
    return load_script(name)


def test_bench_pi_quick(ti_cpu, capsys):
    pytest.importorskip("numba")                               # its baseline is a numba step
    rows = _load("bench_pi").main(["--quick", "--numpy"])
    out = capsys.readouterr().out
    assert "numba/taichi" in out and len(rows) == 2
    for r in rows:
        assert r["cache_s"] > 0 and r["fly_s"] > 0 and r["numba_s"] > 0 and r["numpy_s"] > 0
        assert r["max_rel_diff"] < 1e-13                       # the numba step is the same step


def test_accuracy_eps0_quick(ti_cpu, capsys, tmp_path):
    rows = _load("accuracy_eps0").main(["--quick", "--json", str(tmp_path / "acc.json")])
    assert (tmp_path / "acc.json").exists() and len(rows) == 2
    by = {r["interp"]: r for r in rows}
    assert by["bspline"]["status"] == "ok" and by["linear"]["status"] == "ok"
    assert by["bspline"]["L1"] < 0.3 * by["linear"]["L1"]    # 64² at λ = 1e-4: measured 0.167 vs 1.15
    assert "L1" in capsys.readouterr().out


def test_lambda_check_script_quick():
    """Smoke run of scripts/lambda_check.py --quick: six r values printed, bilinear above B-spline for each λ."""
    import re
    import subprocess
    import sys
    from pathlib import Path
    out = subprocess.run([sys.executable, str(Path(__file__).parents[2] / "scripts" / "lambda_check.py"), "--quick"],
                         capture_output=True, text=True, timeout=600, check=True).stdout
    r = {(m[0], m[1]): float(m[2]) for m in re.findall(r"lam=(\S+) (\w+)\s+box.*? r=(\S+)", out)}
    assert len(r) == 6
    for lam in ("0.0001", "1e-05", "1e-06"):
        assert r[(lam, "linear")] > r[(lam, "bspline")]
