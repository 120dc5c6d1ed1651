"""Check the package layout: every module on a floor of ``FLOORS`` and importing only from its own floor and the
floors below (no arrow up the floors: the data flows one way, parameters -> kernels and twins -> stages -> analysis
-> figures -> commands), no import cycle between modules, no module over MAX_LINES lines, no import between
``kernels/`` and ``reference/`` (a twin that imports its kernel is no independent check; both stand on the problem
and numerics floor alone, so a twin never imports the stages either), and no production module that imports
``reference/`` (the numpy twins the tests compare against) unless it is one of the ``REFERENCE_USERS``, whose
numpy engine is the twin by design.

Computes: the static import graph of ``taichi_gear`` (every ``import``/``from ... import`` in every module,
including the ones inside functions) and its strongly connected components (Tarjan).
Run time: about a second.  Command: ``python scripts/check_layout.py [--max-lines 800]``; exit 1 on a violation.
"""
from __future__ import annotations

import argparse
import ast
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PKG = "taichi_gear"
MAX_LINES = 800
SEPARATED = ("taichi_gear.kernels", "taichi_gear.reference")   # neither may import the other
REFERENCE = "taichi_gear.reference"
# The floors, from the bottom: (name, rooms, what they hold). A room is a module or a package of ``taichi_gear``
# ("" is the package's own ``__init__``, the public API); a module may import its own floor and the floors below.
FLOORS = (
    ("problem and numerics", ("_version", "params", "params_cli", "numerics", "model", "grid", "initial", "physical",
                              "linear", "noise", "stencils", "metrics", "peaks", "trust", "io", "backend", "runs",
                              "progress", "timings"),
     "the frozen parameters (and their command-line face), the drift, grids and initial PDFs; what kernels, twins and "
     "stages share: constants, the permanent-contact linear model, the noise kernel, the interpolation stencils, the "
     "measures of a PDF on a grid, the status rules; results on disk, the backend, what every long run shares"),
    ("kernels and twins", ("kernels", "reference"),
     "every @ti.kernel and @ti.func, and their plain-numpy twins (never importing each other)"),
    ("dynamics", ("dynamics",), "flow map, deterministic ensembles, periodic orbits and Floquet, basins"),
    ("density", ("density",), "path integration, the stationary solvers, the mixing time, the automatic box and grid "
     "(`autogrid`), the checked stationary and time-stepping runs (`checked`, `transient`), diagnostics"),
    ("ensemble", ("ensemble",), "Monte Carlo, its stationary check, crossing counts"),
    ("analysis", ("analysis",), "comparisons of results with their noise level, fatigue, summaries"),
    ("outputs", ("viz", "sweep", "export"), "figures and animations, parameter sweeps and their datasets, exports"),
    ("public API", ("",), "the names that `taichi_gear` re-exports"),
    ("paper", ("paper",), "the paper end to end, through the public API"),
    ("command line", ("cli", "commands"), "the argument parsers and the commands that run the stages"),
)
TWIN_FLOORS = ("problem and numerics",)   # the only floor that kernels/ and reference/ stand on
# production modules that may import reference/ (module: what for); every other module outside reference/ may not
REFERENCE_USERS = {
    "taichi_gear.dynamics.flowmap": "flow(engine='numpy') and the flow's parameter check",
    "taichi_gear.dynamics.deterministic": "ensemble(engine='numpy')",
    "taichi_gear.dynamics.basins": "basins(engine='numpy')",
    "taichi_gear.dynamics.orbits": "orbit_path: a dense trajectory by the numpy exact flow",
    "taichi_gear.ensemble.montecarlo": "the exact flow's resonance check before any kernel runs",
}


def modules(root: Path = ROOT) -> dict:
    """{dotted module name: path} of every module of the package."""
    out = {}
    for p in sorted((root / PKG).rglob("*.py")):
        parts = list(p.relative_to(root).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = p
    return out


def _resolve(mod: str, is_pkg: bool, level: int, name: str | None) -> str:
    base = mod.split(".") if is_pkg else mod.split(".")[:-1]
    if level > 1:
        base = base[: len(base) - (level - 1)]
    return ".".join(base + ([name] if name else []))


def imports_of(mod: str, path: Path, known: dict) -> set:
    """Package modules imported by ``mod`` (an imported name that is a submodule counts as that module)."""
    tree = ast.parse(path.read_text())
    is_pkg = path.name == "__init__.py"
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                if a.name.startswith(PKG):
                    out.add(a.name)
        elif isinstance(node, ast.ImportFrom):
            target = _resolve(mod, is_pkg, node.level, node.module) if node.level else (node.module or "")
            if not target.startswith(PKG):
                continue
            for a in node.names:
                sub = f"{target}.{a.name}"
                out.add(sub if sub in known else target)
    return {m for m in out if m in known and m != mod}


def graph(root: Path = ROOT) -> dict:
    known = modules(root)
    return {m: imports_of(m, p, known) for m, p in known.items()}


def cycles(g: dict) -> list:
    """Strongly connected components with more than one module (Tarjan's algorithm, iterative)."""
    index, low, on, stack, out, counter = {}, {}, set(), [], [], [0]

    def visit(v):
        work = [(v, iter(sorted(g[v])))]
        index[v] = low[v] = counter[0]; counter[0] += 1
        stack.append(v); on.add(v)
        while work:
            node, it = work[-1]
            for w in it:
                if w not in index:
                    index[w] = low[w] = counter[0]; counter[0] += 1
                    stack.append(w); on.add(w)
                    work.append((w, iter(sorted(g[w]))))
                    break
                if w in on:
                    low[node] = min(low[node], index[w])
            else:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[node])
                if low[node] == index[node]:
                    comp = []
                    while True:
                        w = stack.pop(); on.discard(w); comp.append(w)
                        if w == node:
                            break
                    if len(comp) > 1:
                        out.append(sorted(comp))

    for v in sorted(g):
        if v not in index:
            visit(v)
    return out


def _in(mod: str, pkg: str) -> bool:
    return mod == pkg or mod.startswith(pkg + ".")


def floor_of(mod: str, floors=FLOORS):
    """Index into ``floors`` of the floor that holds ``mod`` (a dotted module name), or None when no floor does."""
    for i, (_, rooms, _) in enumerate(floors):
        for r in rooms:
            if (mod == PKG) if r == "" else _in(mod, f"{PKG}.{r}"):
                return i
    return None


def upward(g: dict, floors=FLOORS) -> list:
    """(module, imported module) of every import that runs up the floors."""
    return [(m, d) for m in sorted(g) for d in sorted(g[m])
            if floor_of(m, floors) is not None and floor_of(d, floors) is not None
            and floor_of(d, floors) > floor_of(m, floors)]


def violations(root: Path = ROOT, max_lines: int = MAX_LINES, reference_users=None, floors=FLOORS) -> list:
    """One line per violation of the layout rules (empty: the layout is clean); ``reference_users`` (default
    ``REFERENCE_USERS``) are the production modules allowed to import ``reference/``."""
    g = graph(root)
    bad = [f"import cycle: {' -> '.join(c)}" for c in cycles(g)]
    names = [f[0] for f in floors]
    for m in sorted(g):
        if floor_of(m, floors) is None:
            bad.append(f"{m}: on no floor (add it to a floor of FLOORS in scripts/check_layout.py)")
    twin_top = max(names.index(f) for f in TWIN_FLOORS if f in names) if any(f in names for f in TWIN_FLOORS) else 0
    for m, d in upward(g, floors):
        fm, fd = floor_of(m, floors), floor_of(d, floors)
        bad.append(f"{m} ({names[fm]}) imports {d} ({names[fd]}): an import up the floors")
    for m in sorted(g):
        if not any(_in(m, s) for s in SEPARATED):
            continue
        for d in sorted(g[m]):
            fd = floor_of(d, floors)
            if fd is not None and fd > twin_top and not any(_in(d, s) for s in SEPARATED):
                bad.append(f"{m} imports {d}: kernels/ and reference/ import only the {' and '.join(TWIN_FLOORS)} "
                           "floor")
    for m, p in modules(root).items():
        n = len(p.read_text().splitlines())
        if n > max_lines:
            bad.append(f"{m}: {n} lines (> {max_lines})")
    a, b = SEPARATED
    for m, deps in g.items():
        for d in deps:
            if (_in(m, a) and _in(d, b)) or (_in(m, b) and _in(d, a)):
                bad.append(f"{m} imports {d}: kernels/ and reference/ must not import each other")
    allowed = REFERENCE_USERS if reference_users is None else reference_users
    for m, deps in g.items():
        if _in(m, REFERENCE) or m in allowed:
            continue
        for d in sorted(deps):
            if _in(d, REFERENCE):
                bad.append(f"{m} imports {d}: production code must not depend on the numpy twins in reference/")
    return bad


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--max-lines", type=int, default=MAX_LINES)
    args = ap.parse_args(argv)
    g = graph()
    bad = violations(max_lines=args.max_lines)
    print(f"{len(g)} modules, {sum(len(v) for v in g.values())} internal imports, {len(FLOORS)} floors, "
          f"{len(upward(g))} import(s) up the floors")
    for line in bad:
        print("VIOLATION:", line)
    print("layout ok" if not bad else f"{len(bad)} violation(s)")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
