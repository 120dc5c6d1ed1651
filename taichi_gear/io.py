"""Results <-> ``DIR/result.npz`` + ``DIR/meta.json``; one layout for PI, Monte Carlo and stationary runs.

``result.npz`` holds arrays (at least ``theta`` (Nθ,), ``phi`` (NΦ,), ``pdf`` (Nθ, NΦ), ``pdf_mean``);
``meta.json`` holds parameters, grid, scheme, arch, dtype, timings, diagnostics, package version.
The metadata is also stored inside the npz under ``__meta__`` so a lone npz is self-describing.
Writes are atomic (temporary file + rename): a crash never leaves a half-written result.
"""
from __future__ import annotations

import enum
import json
import os
import secrets
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from taichi_gear._version import __version__
from taichi_gear.grid import Grid
from taichi_gear.params import GearParams, ParamError

__all__ = ["save_result", "load_result", "read_result", "FORMAT_VERSION", "atomic_save_npz", "atomic_write_text", "temp_path", "version", "jsonable",
           "RunResult", "Status", "EXIT_CODES"]


class Status(str, enum.Enum):
    """How far a result can be trusted (a ``str``: ``Status.OK == "ok"``, and it serialises as its value).

    * ``OK``: every check passed;
    * ``WARNING``: the result is usable, but a diagnostic is near its limit (the message says which);
    * ``UNRELIABLE``: a check failed (mass off the grid, negative mass, numerical diffusion, an error estimate
      over the tolerance, a suspect eigenpair): the numbers must not be used as they are;
    * ``FAILED``: nothing usable was computed.
    """

    OK = "ok"
    WARNING = "warning"
    UNRELIABLE = "unreliable"
    FAILED = "failed"

    def __str__(self) -> str:
        return self.value

    @classmethod
    def parse(cls, value) -> "Status":
        """A Status from itself or its value; the legacy words 'suspect'/'not-converged' are unreliable."""
        if isinstance(value, cls):
            return value
        legacy = {"suspect": cls.UNRELIABLE, "not-converged": cls.UNRELIABLE}
        try:
            return legacy.get(str(value)) or cls(str(value))
        except ValueError:
            raise ValueError(f"status {value!r}; allowed: {', '.join(s.value for s in cls)}") from None

    @classmethod
    def worst(cls, *statuses) -> "Status":
        """The least trustworthy of the given statuses (OK when none is given)."""
        order = list(cls)
        return max((cls.parse(s) for s in statuses), key=order.index, default=cls.OK)

    @property
    def exit_code(self) -> int:
        """Process exit code of a command whose result has this status (``EXIT_CODES``)."""
        return EXIT_CODES[self]


EXIT_CODES = {Status.OK: 0, Status.WARNING: 0, Status.UNRELIABLE: 3, Status.FAILED: 1}


@dataclass(frozen=True)
class RunResult:
    """Outcome of a run (PI time stepping, the stationary solver, Monte Carlo, a sweep point).

    ``status`` (a ``Status``) and a one-line ``message`` that gives the reason; the saved ``arrays`` and
    ``meta`` (meta.json carries ``status`` and ``message`` at its top level too); ``out_dir``, the directory
    written (None when nothing was saved); ``verdict``, the ``trust.Verdict`` behind an earned status (the checked
    runs), else None.
    """

    status: Status
    message: str
    arrays: dict = field(repr=False)
    meta: dict = field(repr=False)
    out_dir: str | None = None
    verdict: object = field(default=None, repr=False, compare=False)

    def __post_init__(self):
        object.__setattr__(self, "status", Status.parse(self.status))

    @property
    def ok(self) -> bool:
        """True for OK and WARNING (the numbers may be used)."""
        return self.status in (Status.OK, Status.WARNING)

    @property
    def params(self):
        """The run's parameters (``meta['params']``) as a ``params.GearParams``; None where the meta records none."""
        d = self.meta.get("params")
        return None if d is None else GearParams(**d)

    @property
    def grid(self):
        """The result's grid (``meta['grid']``) as a ``grid.Grid``; None where the meta records none."""
        d = self.meta.get("grid")
        return None if d is None else Grid.from_dict(d)

    @property
    def status_line(self) -> str:
        """'status: reason', the final line every command prints for a result."""
        return f"{self.status}: {self.message}"


def version() -> str:
    return __version__


def jsonable(o):
    """``o`` with numpy scalars and arrays, ``Status`` values and non-finite floats as plain JSON values (dict keys as
    strings, tuples as lists)."""
    if isinstance(o, dict):
        return {str(k): jsonable(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [jsonable(v) for v in o]
    if isinstance(o, Status):
        return o.value
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, float) and not np.isfinite(o):
        return str(o)
    return o


def temp_path(path, suffix: str = ".tmp") -> Path:
    """A temporary file beside ``path`` whose name no other process uses (pid and a random tag): two runs that
    write the same file never write each other's temporary file, and the last complete one wins."""
    path = Path(path)
    return path.with_name(f".{path.name}.{os.getpid()}.{secrets.token_hex(4)}{suffix}")


def atomic_write_text(path, text: str) -> Path:
    """Write ``text`` to ``path`` through a temporary file beside it (``temp_path``) and an atomic rename."""
    path = Path(path)
    tmp = temp_path(path)
    try:
        tmp.write_text(text)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path


def atomic_save_npz(path, compress=True, **arrays):
    """Write arrays to ``path`` (.npz) through a temporary file, so a crash never leaves a half-written file.
    ``compress=False`` for solver state rewritten every few seconds: zlib on an Anderson history costs about a
    fifth of a stationary solve's wall time."""
    path = Path(path)
    tmp = temp_path(path, ".tmp.npz")
    try:
        (np.savez_compressed if compress else np.savez)(tmp, **arrays)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


FORMAT_VERSION = 1     # of result.npz + meta.json; a reader refuses a newer one (its keys may mean other things)


def save_result(out_dir, arrays: dict, meta: dict) -> Path:
    """Write ``out_dir/result.npz`` and ``out_dir/meta.json`` (with ``format_version``); returns the directory."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    meta = jsonable(dict(meta, package_version=version(), format_version=FORMAT_VERSION))
    text = json.dumps(meta, indent=2, sort_keys=True)
    atomic_save_npz(out / "result.npz", __meta__=np.array(text), **arrays)
    atomic_write_text(out / "meta.json", text)
    return out


def read_npz(path, what: str = "result") -> dict:
    """All arrays of the .npz file ``path``; a file that is not a readable .npz (truncated, another format) is a
    ``ParamError`` of one line that names it and ``what`` it should be, not a traceback."""
    try:
        with np.load(path, allow_pickle=False) as f:
            return {k: f[k] for k in f.files}
    except FileNotFoundError:
        raise
    except (zipfile.BadZipFile, EOFError, OSError, ValueError, KeyError) as e:
        raise ParamError(f"{str(path)!r} is not a readable {what} ({type(e).__name__}: {e}); allowed: a complete "
                         f"file that taichi-gear wrote") from None


def read_result(path):
    """(arrays: dict of np.ndarray, meta: dict) from a result directory or its result.npz: the file as it is, for
    readers that want its arrays and metadata alone (``load_result`` gives the RunResult)."""
    path = Path(path)
    npz = path / "result.npz" if path.is_dir() else path
    if not npz.exists():
        raise FileNotFoundError(f"no result.npz at {path}")
    arrays = read_npz(npz, "taichi-gear result")
    text = arrays.pop("__meta__", None)
    try:
        meta = json.loads(str(text)) if text is not None else {}
    except ValueError as e:
        raise ParamError(f"{str(npz)!r}: its metadata is not JSON ({e}); allowed: a result that taichi-gear wrote") \
            from None
    fmt = meta.get("format_version", 0)      # results written before the version was recorded are format 0
    if not isinstance(fmt, int) or fmt > FORMAT_VERSION:
        raise ParamError(f"{str(npz)!r} has format_version {fmt!r}; allowed: <= {FORMAT_VERSION} (written by a newer "
                         f"taichi-gear, {meta.get('package_version', '?')}: upgrade to read it)")
    return arrays, meta


def load_result(path) -> RunResult:
    """The saved result at ``path`` as a ``RunResult``: its arrays, meta, the status and message it earned (a result
    that records no status is unreliable) and its directory."""
    arrays, meta = read_result(path)
    path = Path(path)
    status, message = meta.get("status"), meta.get("message", "")
    if status is None:
        status, message = Status.UNRELIABLE, "the result records no status"
    return RunResult(status=status, message=message, arrays=arrays, meta=meta,
                     out_dir=str(path if path.is_dir() else path.parent))
