"""REPORT.md quotes no hand-written numbers: the fixed text of the report holds only figure/section references and
the model's formulas; every number comes from the generated sections (read back from disk)."""
import re

from taichi_gear.paper import report


def _numbers(text):
    text = re.sub(r"\b(Figs?|Sects?)\. \d+(-\d+)?(,? and \d+)?", "", text)   # references to the paper
    for f in ("λ²/(2δ)", "4πδ", "L1"):                                        # formulas and names
        text = text.replace(f, "")
    return re.findall(r"\d+(?:\.\d+)?(?:e-?\d+)?", text)


def test_full_commentary_has_no_numbers():
    assert _numbers(report.FULL_COMMENTARY) == []


def test_number_finder_finds_numbers():
    assert _numbers("P(Θ > β) = 0.63 after 3000 periods (Fig. 7)") == ["0.63", "3000"]
