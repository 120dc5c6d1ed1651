"""The documentation site: docs/generated/ matches its sources (scripts/docs_pages.py --check), and the site builds
with ``mkdocs build --strict`` (every link, anchor, include and docstring resolves). A few seconds."""
import os
import subprocess
import sys
from pathlib import Path

from tests.problems import load_script

ROOT = Path(__file__).resolve().parents[1]


def test_generated_pages_are_up_to_date(capsys):
    assert load_script("docs_pages").main(["--check"]) == 0, capsys.readouterr().out


def test_site_builds_strictly(tmp_path):
    """mkdocs and its plugins come with the test extra (pip install -e '.[test]'), so CI builds the site too."""
    site = tmp_path / "site"
    r = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "-d", str(site)], cwd=ROOT,
                       capture_output=True, text=True, timeout=300, env={**os.environ, "NO_MKDOCS_2_WARNING": "1"})
    assert r.returncode == 0, r.stdout[-4000:] + r.stderr[-4000:]
    for page in ("index.html", "trust/index.html", "generated/commands/index.html", "generated/api/index.html"):
        assert (site / page).exists(), page
    # the curated figures the pages show are in the site (the hook of scripts/docs_pages.py serves them)
    assert (site / "outputs" / "curated" / "demo_summary.png").exists()
