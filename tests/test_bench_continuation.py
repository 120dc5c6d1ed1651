"""scripts/bench_continuation.py: a row of any one parameter, warm against cold."""
import pytest

from problems import load_script


def test_a_delta_row_is_the_same_solve_warm_and_cold_and_a_given_box_takes_the_neighbour(ti_cpu, capsys):
    """At ε = 0 the cold start is the exact PDF, so warm and cold are one solve (the same applications and P); on a
    given box a forced row's warm solve ends at the cold fixed point to the solver tolerance."""
    mod = load_script("bench_continuation")
    mod.main(["--row", "delta=3e-3,2.5e-3", "--lam", "3e-4"])
    out = capsys.readouterr().out.splitlines()
    assert out[0].startswith("eps 0, lam 0.0003; first point delta 0.003:")
    row = out[2].split()
    assert row[0] == "0.0025" and row[1] == row[2] and row[-3] == row[-1]
    assert out[-1].startswith("total: applications")
    mod.main(["--row", "eps=2e-4,3e-4", "--delta", "3e-3", "--lam", "3e-4", "--given-box"])
    out = capsys.readouterr().out.splitlines()
    assert "every point on its grid" in out[0]
    row = out[2].split()
    assert abs(float(row[-3]) - float(row[-1])) < 1e-4


def test_a_row_names_eps_delta_or_lam():
    mod = load_script("bench_continuation")
    assert mod.parse_row("lam=1e-5,2e-5") == ("lam", [1e-5, 2e-5])
    with pytest.raises(SystemExit, match="--row"):
        mod.parse_row("kappa=100")
