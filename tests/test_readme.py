"""The README's generated blocks match the curated data they come from (scripts/readme_tables.py), and its first
two commands are the ones CI runs."""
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
