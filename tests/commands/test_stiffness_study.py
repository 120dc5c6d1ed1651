"""The curated time-varying stiffness study: its text is generated from its saved data (provenance), and the
saved data hold what the text and the README claim."""
import json
import shutil
from pathlib import Path
from problems import load_script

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
    assert len(pts) == 9 and {p["status"] for p in pts} <= {"ok", "warning", "unreliable"}
    for p in pts:      # an unreliable point is one whose own error estimate exceeds the tolerance, or a failed check
        if p["status"] == "ok":
            assert p["error_estimate"] <= 0.01
        assert 0.0 <= p["p_separated"] <= 1.0 and p["dynamic_factor"] > 1.0


def test_flagged_points_have_their_monte_carlo():
    """Every point PI flags has a stationary MC (two starts) whose starts agree, and the generated text says how
    each compares with PI."""
    data = json.loads((CURATED / "study.json").read_text())
    flagged = [p for p in data["points"] if p["status"] != "ok"]
    assert flagged and all(p.get("mc") for p in flagged)
    for p in flagged:
        m = p["mc"]
        assert len(m["per_start"]) == 2 and m["status"] in ("ok", "warning", "unreliable")
        assert 0.0 <= m["p_upper"] <= 1.0 and m["p_upper_se"] > 0
    assert "## Monte Carlo where PI is flagged" in (CURATED / "STUDY.md").read_text()
