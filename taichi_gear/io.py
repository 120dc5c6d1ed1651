"""Results <-> ``DIR/result.npz`` + ``DIR/meta.json``; one layout for PI, Monte Carlo and stationary runs.

``result.npz`` holds arrays (at least ``theta`` (Nθ,), ``phi`` (NΦ,), ``pdf`` (Nθ, NΦ), ``pdf_mean``);
``meta.json`` holds parameters, grid, scheme, arch, dtype, timings, diagnostics, package version.
The metadata is also stored inside the npz under ``__meta__`` so a lone npz is self-describing.
Writes are atomic (temporary file + rename): a crash never leaves a half-written result.
"""
from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

__all__ = ["save_result", "load_result", "atomic_save_npz", "version", "RunResult"]


@dataclass(frozen=True)
class RunResult:
    """Outcome of a run (``run_pi``, ``run_mc``): status 'ok' or 'warning', a one-line message, the saved
    arrays and metadata, and the directory written (None when nothing was saved)."""

    status: str
    message: str
    arrays: dict = field(repr=False)
    meta: dict = field(repr=False)
    out_dir: str | None = None


def version() -> str:
    from . import __version__
    return __version__


def _jsonable(o):
    if isinstance(o, dict):
        return {str(k): _jsonable(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_jsonable(v) for v in o]
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, float) and not np.isfinite(o):
        return str(o)
    return o


def atomic_save_npz(path, **arrays):
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp.npz")
    np.savez_compressed(tmp, **arrays)
    os.replace(tmp, path)


def save_result(out_dir, arrays: dict, meta: dict) -> Path:
    """Write ``out_dir/result.npz`` and ``out_dir/meta.json``; returns the directory."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    meta = _jsonable(dict(meta, package_version=version()))
    text = json.dumps(meta, indent=2, sort_keys=True)
    atomic_save_npz(out / "result.npz", __meta__=np.array(text), **arrays)
    tmp = out / "meta.json.tmp"
    tmp.write_text(text)
    os.replace(tmp, out / "meta.json")
    return out


def load_result(path):
    """(arrays: dict of np.ndarray, meta: dict) from a result directory or its result.npz."""
    path = Path(path)
    npz = path / "result.npz" if path.is_dir() else path
    if not npz.exists():
        raise FileNotFoundError(f"no result.npz at {path}")
    with np.load(npz, allow_pickle=False) as f:
        arrays = {k: f[k] for k in f.files if k != "__meta__"}
        meta = json.loads(str(f["__meta__"])) if "__meta__" in f.files else {}
    return arrays, meta
