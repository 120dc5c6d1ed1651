"""The curated time-varying stiffness study: its text is generated from its saved data (provenance), and the
saved data hold what the text and the README claim."""
import json
import math
import shutil
from pathlib import Path
from problems import load_script

from taichi_gear.trust import DEFAULT_TOL, STATUSES

Z_MAX = 4.5   # |z| bound of a statistical comparison (as tests/ensemble/test_montecarlo.py)

ROOT = Path(__file__).resolve().parents[2]
CURATED = ROOT / "outputs" / "curated" / "stiffness"


def _script():
    return load_script("stiffness_study")


def test_study_text_is_generated_from_its_data(tmp_path):
    shutil.copy(CURATED / "study.json", tmp_path / "study.json")
    data = json.loads((tmp_path / "study.json").read_text())
    text = _script().report(tmp_path, data)
    assert text == (CURATED / "STUDY.md").read_text()
    assert "outputs/curated/stiffness/study.png" in (ROOT / "README.md").read_text()


def test_study_data_are_complete_and_flagged():
    data = json.loads((CURATED / "study.json").read_text())
    pts = data["points"]
    assert len(pts) == 9
    tol = DEFAULT_TOL                  # the study ran on the default tolerance (data["tol"] is the solver's residual)
    for p in pts:      # an unreliable point is one whose own error estimate exceeds the tolerance, or a failed check
        # the least severe status its error estimate allows (trust.assess): > tol unreliable, > tol/2 warning
        least = "unreliable" if p["error_estimate"] > tol else "warning" if p["error_estimate"] > tol / 2 else "ok"
        assert STATUSES.index(p["status"]) >= STATUSES.index(least), (p["kappa"], p["a"], p["status"], least)
        assert (p["status"] == "ok") == (p["message"] == "all checks passed"), (p["kappa"], p["a"])
        assert 0.0 <= p["p_separated"] <= 1.0 and p["dynamic_factor"] > 1.0


def test_flagged_points_have_their_monte_carlo():
    """Every point PI flags has a stationary MC (two starts) whose starts agree, and the generated text says how
    each compares with PI."""
    data = json.loads((CURATED / "study.json").read_text())
    flagged = [p for p in data["points"] if p["status"] != "ok"]
    assert flagged and all(p.get("mc") for p in flagged)
    for p in flagged:
        m = p["mc"]
        assert len(m["per_start"]) == 2
        a, b = m["per_start"]
        # the two starts bracket the stationary value from either side: they agree within their own sampling
        # error (4.5 standard errors of the difference) and no path left the grid, so the MC status is ok
        assert abs(a["p_upper"] - b["p_upper"]) <= Z_MAX * math.hypot(a["p_upper_se"], b["p_upper_se"]), p["kappa"]
        assert a["outside"] == b["outside"] == m["outside"] == 0.0
        assert m["status"] == "ok", m["reason"]
        assert 0.0 <= m["p_upper"] <= 1.0 and m["p_upper_se"] > 0
    assert "## Monte Carlo where PI is flagged" in (CURATED / "STUDY.md").read_text()
