"""The README's generated blocks match the curated data they come from (scripts/readme_tables.py), and its first
two commands are the ones CI runs."""
import json
from pathlib import Path

from tests.problems import load_script

ROOT = Path(__file__).resolve().parents[1]


def test_generated_blocks_match_their_data():
    mod = load_script("readme_tables")
    text = (ROOT / "README.md").read_text()
    assert mod.PATTERN.findall(text), "the README has no generated block"
    assert mod.render(text) == text, "run python scripts/readme_tables.py"


def test_the_first_two_commands_are_install_and_run_and_the_ci_test_command():
    lines = (ROOT / "README.md").read_text().splitlines()
    block = lines[lines.index("```bash") + 1: lines.index("```bash") + 3]
    assert block[0].startswith("pip install -e '.[test]' && taichi-gear demo")
    assert block[1].split("#")[0].strip() == "python -m pytest -q"
    assert "python3 -m pytest -q" in (ROOT / ".ci" / "run").read_text()


def _checked_row(ratio):
    stage = lambda name, n, apps: dict(stage=name, grid=[n, n], applications=apps, wall_s=1.0, deflated=False,
                                       status="ok")
    return dict(case="checked:table1", status="ok", grid=[688, 235], dt=0.25, wall_s=10.0 * ratio,
                ratio_to_100_periods=ratio, baseline_100_periods_s=10.0, applications=1111, fine_equivalents=321.4,
                other_s=2.5, upper=0.57, upper_pm=0.001, l1_estimate=0.002, l1_resolution=0.001, box=0.0002,
                stages=[stage("pilot", 100, 400), stage("pilot", 120, 300), stage("fine", 200, 250),
                        stage("error estimate", 150, 161)])


def test_the_stationary_cost_line_reads_what_bench_stationary_prints(tmp_path, monkeypatch, capsys):
    """The README's stationary-cost item parses the text that ``bench_stationary._print_checked`` writes: a change
    of that format fails here instead of rendering wrong numbers."""
    bench, mod = load_script("bench_stationary"), load_script("readme_tables")
    monkeypatch.setattr(mod, "BENCH", tmp_path)
    for ratio, verdict in ((19.66, "not met"), (1.4, "met")):
        bench._print_checked(_checked_row(ratio))
        (tmp_path / "bench_stationary_table1.txt").write_text("$ command\n" + capsys.readouterr().out)
        line = mod._stationary_cost()
        assert f"{ratio:.1f}× the wall of 100 stepped periods" in line and f"target ≤ 1.5×: {verdict}" in line
    bench._print_checked(_checked_row(19.66))
    (tmp_path / "bench_stationary_table1.txt").write_text(capsys.readouterr().out)
    line = mod._stationary_cost()
    assert "1111 applications of P, 321 periods" in line and "the box (700)" in line and "solves (250)" in line
    assert "error-estimate solve (161)" in line and "2.5 s to the orbit search" in line


def test_the_atlas_block_names_every_point_that_differs_from_its_solve_alone(tmp_path, monkeypatch):
    """The sentence on ``scripts/sweep_vs_alone.py``'s JSON counts the agreeing points and names each one that
    does not, with both statuses, estimates and node counts."""
    mod = load_script("readme_tables")
    side = lambda st, est, nodes, p: dict(status=st, estimate=est, nodes=nodes, p=p)   # noqa: E731
    rows = [dict(delta=3e-4, eps=1e-4, agrees=True, map=side("ok", 0.002, 100, 0.57), alone=side("ok", 0.002, 100, 0.57)),
            dict(delta=3e-5, eps=3e-5, agrees=False, map=side("warning", 0.0109, 137216, 0.0907),
                 alone=side("ok", 0.0093, 177840, 0.0906))]
    f = tmp_path / "alone_check.json"
    f.write_text(json.dumps(dict(points=2, agree=1, rows=rows)))
    monkeypatch.setattr(mod, "ALONE", f)
    text = mod._alone_check()
    assert "Its 2 PI points solved again alone" in text and ": 1 agree" in text
    assert "δ 3e-05, ε 3e-05: map warning (estimate 0.0109 on 137216 nodes), alone ok (0.0093 on 177840)" in text
    assert "δ 0.0003" not in text
    f.write_text(json.dumps(dict(points=1, agree=1, rows=rows[:1])))
    assert "docs/numerics.md" not in mod._alone_check()
