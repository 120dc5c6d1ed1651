"""The package layout (scripts/check_layout.py): no import cycle, no module over 800 lines, no import
between kernels/ and reference/ (a twin that imports its kernel would not be an independent check), and no
production module outside the listed numpy engines that imports reference/."""
import importlib.util
import sys
from pathlib import Path

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "check_layout.py"


def _load():
    spec = importlib.util.spec_from_file_location("check_layout", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    sys.modules["check_layout"] = mod
    spec.loader.exec_module(mod)
    return mod


def test_layout_is_clean():
    cl = _load()
    assert cl.violations() == []


def test_checker_finds_a_cycle_and_a_crossing_import(tmp_path):
    """The checker itself: a planted cycle, an oversized module, a kernels -> reference import and a production
    module that imports reference/ are found; an allowed user of reference/ is not reported."""
    cl = _load()
    pkg = tmp_path / "taichi_gear"
    for d in ("kernels", "reference", "density"):
        (pkg / d).mkdir(parents=True)
        (pkg / d / "__init__.py").write_text("")
    (pkg / "__init__.py").write_text("")
    (pkg / "a.py").write_text("from taichi_gear import b\n")
    (pkg / "b.py").write_text("def f():\n    from taichi_gear.a import x\n" + "\n" * 900)
    (pkg / "kernels" / "k.py").write_text("from ..reference import r\n")
    (pkg / "reference" / "r.py").write_text("")
    (pkg / "reference" / "twin.py").write_text("from taichi_gear.reference import r\n")
    (pkg / "density" / "prod.py").write_text("def f():\n    from taichi_gear.reference import r\n")
    (pkg / "density" / "engine.py").write_text("from taichi_gear.reference.r import x\n")
    bad = cl.violations(tmp_path, reference_users={"taichi_gear.density.engine": "its numpy engine"})
    assert any("cycle" in b and "taichi_gear.a" in b and "taichi_gear.b" in b for b in bad)
    assert any("taichi_gear.b:" in b and "lines" in b for b in bad)
    assert any("taichi_gear.kernels.k imports taichi_gear.reference.r" in b for b in bad)
    assert any("taichi_gear.density.prod imports taichi_gear.reference.r" in b and "production" in b for b in bad)
    assert not any(b.startswith("taichi_gear.density.engine") or b.startswith("taichi_gear.reference.twin")
                   for b in bad)
