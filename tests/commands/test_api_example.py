"""The README's Python example (scripts/api_example.py) runs, and the README shows exactly its code."""
from pathlib import Path

import numpy as np
from problems import load_script

ROOT = Path(__file__).resolve().parents[2]
SUBS = [(", shape=shape", ""), ('f"{out}/', '"outputs/api/'), ("periods=periods", "periods=100"), ("paths=paths", "paths=100_000")]


def _example():
    return load_script("api_example")


def test_readme_shows_the_example():
    src = (ROOT / "scripts" / "api_example.py").read_text()
    body = src.split("# --8<-- README example\n")[1].split("    # --8<--")[0]
    code = "\n".join(line[4:] for line in body.splitlines())
    for a, b in SUBS:          # the README shows the defaults of main() written out
        code = code.replace(a, b)
    assert code.strip() in (ROOT / "README.md").read_text()


def test_example_runs_small(tmp_path, ti_cpu):
    """The example on a 32x16 grid: ε = 0, so its PDF is checked against the exact (Boltzmann) PDF; that coarse grid
    misses it by more than the tolerance, and the status must say so (unreliable), not merely be a status."""
    from taichi_gear.metrics import l1_distance
    from taichi_gear.model import exact_stationary_pdf
    from taichi_gear.params import GearParams
    from taichi_gear.trust import DEFAULT_TOL
    st, mc = _example().main(out=str(tmp_path), shape=(32, 16), paths=2000, periods=2)
    th, ph = st.arrays["theta"], st.arrays["phi"]
    exact = exact_stationary_pdf(th, ph, GearParams(eps=0.0, delta=3e-3, lam=1e-4))   # the example's parameters
    l1 = l1_distance(st.arrays["pdf_mean"], exact, th, ph)["joint"]
    assert l1 > DEFAULT_TOL, l1                     # measured 0.17: the smoke grid under-resolves the PDF
    assert st.status == "unreliable" and st.status == st.verdict.status, st.message
    assert st.meta["status"] == st.status and st.message == st.meta["message"] == st.verdict.reason
    from taichi_gear.io import load_result
    saved = load_result(tmp_path / "stationary")          # what the example reads back: the same status, grid, PDF
    assert saved.status == st.status and saved.grid == st.grid and saved.params == st.params
    assert np.array_equal(saved.arrays["pdf_mean"], st.arrays["pdf_mean"])
    # every path ends in one of the three regions of eq. (3) (a NaN path, past MAX_SEGMENTS, would be in none)
    assert int(mc.arrays["nan_paths"]) == 0
    assert abs(float(np.sum(mc.arrays["region_mass"])) - 1.0) < 1e-12
    assert (tmp_path / "stationary.png").exists()
