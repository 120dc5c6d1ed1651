"""scripts/dynamic_factor_curve.py: a 2-point smoke run on a tiny grid (--quick) writes and curates its json, text
and figure, the text generated from the json; the curated sweep's text is its json's, and its data hold what the
text claims (statuses, Monte Carlo beside PI, rainflow within the narrow-band bound)."""
import json
import math
from pathlib import Path

from problems import load_script

from taichi_gear.trust import STATUSES

ROOT = Path(__file__).resolve().parents[2]
CURATED = ROOT / "outputs" / "curated" / "dynamic_factor"
PNG_MAX_BYTES = 300_000
Z_MAX = 3.0


def test_quick_run_writes_and_curates(tmp_path, ti_cpu):
    mod = load_script("dynamic_factor_curve")
    out, cur = tmp_path / "run", tmp_path / "curated"
    assert mod.main(["--quick", "--out", str(out), "--curate", str(cur)]) == 0
    data = json.loads((cur / "curve.json").read_text())
    assert [p["kappa"] for p in data["points"]] == list(mod.QUICK_KAPPAS)
    assert (cur / "curve.md").read_text() == mod.report(data)
    assert 0 < (cur / "curve.png").stat().st_size < PNG_MAX_BYTES
    for p in data["points"]:
        assert p["status"] in STATUSES and len(p["dynamic_factor"]) == 3
        assert p["exceedance"]["status"] in STATUSES
    mc = [p for p in data["points"] if p.get("mc")]
    assert len(mc) == 1 and mc[0]["mc"]["paths"] == 100
    assert 0.0 <= mc[0]["mc"]["p_contact_loss"] <= 1.0
    # --report-only regenerates the same text from the json
    assert mod.main(["--report-only", "--out", str(out)]) == 0
    assert (out / "curve.md").read_text() == mod.report(data)


def test_curated_curve_text_is_its_data():
    mod = load_script("dynamic_factor_curve")
    data = json.loads((CURATED / "curve.json").read_text())
    assert (CURATED / "curve.md").read_text() == mod.report(data)
    assert (CURATED / "curve.png").stat().st_size < PNG_MAX_BYTES
    pts = data["points"]
    ks = [p["kappa"] for p in pts]
    assert min(ks) < 2 * math.pi ** 2 < max(ks)                    # the sweep crosses ω = 2π
    for p in pts:
        assert p["status"] in STATUSES
        assert (p["status"] == "ok") == (p["message"] == "all checks passed"), p["kappa"]
        assert 0.0 <= p["p_contact_loss"] <= 1.0 and p["dynamic_factor"][0] <= p["dynamic_factor"][2]
    mcs = [p for p in pts if p.get("mc")]
    assert len(mcs) >= 3
    for p in mcs:      # Rychlik: rainflow <= narrow band up to the Monte Carlo error and the PI's own ±
        assert p["damage_ratio"] <= 1 + Z_MAX * p["damage_ratio_se"] + (p["damage_tail_loss"] or 0.0), p["kappa"]
