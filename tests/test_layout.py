"""The package layout (scripts/check_layout.py): every module on a floor and no import up the floors (the twins
stand on the problem and numerics floor alone), no import cycle, no module over 800 lines, no import between
kernels/ and reference/ (a twin that imports its kernel would not be an independent check), no production module
outside the listed numpy engines that imports reference/; and importing the package starts neither Taichi nor
the heavy optional dependencies (the measured cost that the function-level imports avoid)."""
import subprocess
import sys
from pathlib import Path

from problems import load_script


def test_layout_is_clean():
    cl = load_script("check_layout")
    assert cl.violations() == []


def test_checker_finds_a_cycle_and_a_crossing_import(tmp_path):
    """The checker itself: a planted cycle, an oversized module, a kernels -> reference import and a production
    module that imports reference/ are found; an allowed user of reference/ is not reported."""
    cl = load_script("check_layout")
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


def test_checker_finds_arrows_up_the_floors(tmp_path):
    """A twin that imports a stage, a stage that imports a later stage or the figures, and a module on no floor are
    found; imports down the floors and within a floor are not."""
    cl = load_script("check_layout")
    pkg = tmp_path / "taichi_gear"
    for d in ("reference", "density", "analysis", "viz", "commands"):
        (pkg / d).mkdir(parents=True)
        (pkg / d / "__init__.py").write_text("")
    (pkg / "__init__.py").write_text("")
    (pkg / "params.py").write_text("")
    (pkg / "stray.py").write_text("")
    (pkg / "reference" / "pi.py").write_text("from taichi_gear.density.noise import w\nfrom taichi_gear import params\n")
    (pkg / "density" / "noise.py").write_text("from taichi_gear.params import x\n")
    (pkg / "density" / "run.py").write_text("def f():\n    from taichi_gear.analysis.metrics import m\n")
    (pkg / "analysis" / "metrics.py").write_text("from taichi_gear.density import noise\n")
    (pkg / "analysis" / "compare.py").write_text("from taichi_gear.viz.pdf import draw\n")
    (pkg / "viz" / "pdf.py").write_text("")
    (pkg / "commands" / "run.py").write_text("from taichi_gear.cli import main\n")
    (pkg / "cli.py").write_text("from taichi_gear.commands import run\n")
    bad = cl.violations(tmp_path)
    up = [b for b in bad if "up the floors" in b]
    assert any("taichi_gear.reference.pi (kernels and twins) imports taichi_gear.density.noise" in b for b in up)
    assert any("taichi_gear.reference.pi imports taichi_gear.density.noise" in b and "only the" in b for b in bad)
    assert any(b.startswith("taichi_gear.density.run (density) imports taichi_gear.analysis.metrics") for b in up)
    assert any(b.startswith("taichi_gear.analysis.compare (analysis) imports taichi_gear.viz.pdf") for b in up)
    assert any(b.startswith("taichi_gear.stray: on no floor") for b in bad)
    assert len(up) == 3, up          # density -> params, analysis -> density, cli <-> commands are allowed


def test_import_starts_no_heavy_dependency():
    """``import taichi_gear`` (and the command line's module) import neither Taichi nor matplotlib, xarray, Dask,
    scipy.sparse, scipy.special or tqdm: the imports kept inside functions are there for this (each says so)."""
    code = ("import sys, taichi_gear, taichi_gear.cli\n"
            "heavy = ('taichi', 'matplotlib', 'xarray', 'dask', 'distributed', 'scipy.sparse', 'scipy.special', 'tqdm')\n"
            "print(sorted({m for m in sys.modules for h in heavy if m == h or m.startswith(h + '.')}))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         cwd=Path(__file__).resolve().parents[1]).stdout.strip()
    assert out == "[]", out


def test_longest_functions_parses_the_package(tmp_path, capsys):
    """scripts/longest_functions.py: every module of the package parsed, lengths from ``def`` to the last line
    (nested functions and methods by their qualified names), and the table it prints."""
    lf = load_script("longest_functions")
    fs = lf.functions()
    pkg = Path(__file__).resolve().parents[1] / "taichi_gear"
    assert {w.split(":")[0] for _, _, w in fs} == {p.relative_to(pkg.parent).as_posix() for p in pkg.rglob("*.py")
                                                  if "def " in p.read_text()}
    assert [n for n, _, _ in fs] == sorted((n for n, _, _ in fs), reverse=True)
    assert any(name == "taichi_gear.grid:Grid.mesh" for _, name, _ in fs)
    (tmp_path / "pkg").mkdir()
    (tmp_path / "pkg" / "m.py").write_text("def f():\n    def g():\n        pass\n    return 1\n\n\n"
                                           "class C:\n    def h(self):\n        return 2\n")
    assert lf.functions(tmp_path / "pkg") == [(4, "pkg.m:f", "pkg/m.py:1"), (2, "pkg.m:f.g", "pkg/m.py:2"),
                                              (2, "pkg.m:C.h", "pkg/m.py:8")]
    assert lf.main(["--top", "3", "--limit", "80"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert len(lines) == 4 and f"of {len(fs)} functions are longer than 80 lines, " in lines[-1]
    assert lines[0].split()[2] == fs[0][1] and lines[0].split()[3] == fs[0][2]
    assert lf.docstring_lines(tmp_path / "pkg") == {"pkg.m:f": 0, "pkg.m:f.g": 0, "pkg.m:C.h": 0}
    (tmp_path / "pkg" / "m.py").write_text('def f():\n    """One\n    two."""\n    return 1\n')
    assert lf.docstring_lines(tmp_path / "pkg") == {"pkg.m:f": 2}
