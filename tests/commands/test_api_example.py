"""The README's Python example (scripts/api_example.py) runs, and the README shows exactly its code."""
from pathlib import Path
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
    st, mc = _example().main(out=str(tmp_path), shape=(32, 16), paths=2000, periods=2)
    assert st.status in ("ok", "warning", "unreliable") and st.status == st.verdict.status
    assert st.meta["status"] == st.status and st.message == st.meta["message"] == st.verdict.reason
    assert abs(sum(mc.arrays["region_mass"]) - 1.0) < 1e-9 + mc.meta.get("mass_off_grid", 1.0)
    assert (tmp_path / "stationary.png").exists()
