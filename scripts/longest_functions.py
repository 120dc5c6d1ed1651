#!/usr/bin/env python
"""The longest functions of the package: the drivers that still need splitting into named steps.

Computes: every function and method of ``taichi_gear`` (ast), its length in lines from ``def`` to its last line,
docstring included; prints the ``--top`` longest (default 10: lines, the lines without the docstring, qualified name,
file:line of the ``def``) and how many exceed ``--limit`` (default 80) with and without their docstrings.
Run time: about a second.  Command: ``python scripts/longest_functions.py [--top 10] [--limit 80]``; exit 0.
"""
from __future__ import annotations

import argparse
import ast
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PKG = ROOT / "taichi_gear"


def _walk(root: Path):
    """(module, qualified name, function node, file) of every function and method under ``root``."""
    for path in sorted(root.rglob("*.py")):
        tree = ast.parse(path.read_text())
        mod = ".".join(path.relative_to(root.parent).with_suffix("").parts)
        todo = [(tree, "")]
        while todo:
            node, prefix = todo.pop(0)
            for child in ast.iter_child_nodes(node):
                if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)):
                    yield mod, f"{prefix}{child.name}", child, path
                    todo.append((child, f"{prefix}{child.name}."))
                elif isinstance(child, ast.ClassDef):
                    todo.append((child, f"{prefix}{child.name}."))


def functions(root: Path = PKG):
    """[(lines, 'module:qualname', 'file:line')] of every function and method under ``root``, longest first; the
    file is relative to the parent of ``root`` (the repository)."""
    out = [(fn.end_lineno - fn.lineno + 1, f"{mod}:{name}", f"{path.relative_to(root.parent).as_posix()}:{fn.lineno}")
           for mod, name, fn, path in _walk(root)]
    return sorted(out, reverse=True)


def docstring_lines(root: Path = PKG) -> dict:
    """'module:qualname' -> the lines of its docstring (0 without one), for every function of ``functions``."""
    out = {}
    for mod, name, fn, _ in _walk(root):
        first = fn.body[0] if fn.body else None
        doc = (isinstance(first, ast.Expr) and isinstance(getattr(first, "value", None), ast.Constant)
               and isinstance(first.value.value, str))
        out[f"{mod}:{name}"] = first.end_lineno - first.lineno + 1 if doc else 0
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--top", type=int, default=10)
    ap.add_argument("--limit", type=int, default=80)
    a = ap.parse_args(argv)
    fs = functions()
    doc = docstring_lines()
    width = max((len(name) for _, name, _ in fs[:a.top]), default=0)
    for n, name, where in fs[:a.top]:
        print(f"{n:5d} {n - doc.get(name, 0):5d}  {name:<{width}}  {where}")
    code = sum(n - doc.get(name, 0) > a.limit for n, name, _ in fs)
    print(f"{sum(n > a.limit for n, _, _ in fs)} of {len(fs)} functions are longer than {a.limit} lines, "
          f"{code} without their docstrings")
    return 0


if __name__ == "__main__":
    sys.exit(main())
