"""`taichi-gear orbits`: bad input is one line on stderr and exit code 2; a small run prints the table and
writes the JSON list (keys m, n_plus, n_minus, theta0, phi0, floquet, stable)."""
import json

import pytest

from taichi_gear import cli


@pytest.mark.parametrize("argv, word", [
    (["orbits", "--set", "kappa=-1"], "kappa"),
    (["orbits", "--set", "foo=1"], "foo"),
    (["orbits", "--preset", "nope"], "preset"),
    (["orbits", "--max-period", "0"], "max-period"),
    (["orbits", "--max-period", "x"], "max-period"),
    (["orbits", "--search-grid", "2x9"], "search-grid"),
])
def test_bad_input_exit_2_one_line(argv, word, capsys):
    assert cli.main(argv) == 2
    out, err = capsys.readouterr()
    assert out == ""
    assert err.count("\n") == 1 and err.startswith("taichi-gear: error:") and word in err


def test_small_run_writes_json(ti_cpu, tmp_path, capsys):
    path = tmp_path / "sub" / "orbits.json"
    rc = cli.main(["orbits", "--max-period", "1", "--json", str(path), "--search-grid", "40x56", "--quiet"])
    assert rc == 0
    out, _ = capsys.readouterr()
    assert "P(1,1,0)" in out and "|floquet|" in out
    data = json.loads(path.read_text())
    assert isinstance(data, list) and data
    assert all(set(d) == {"m", "n_plus", "n_minus", "theta0", "phi0", "floquet", "stable"} for d in data)
    assert any((d["m"], d["n_plus"], d["n_minus"], d["stable"]) == (1, 1, 0, True) for d in data)
    assert all(d["m"] == 1 and len(d["floquet"]) == 2 for d in data)
