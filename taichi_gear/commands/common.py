"""Small helpers shared by the ``taichi-gear`` commands: integer options written as 1e4, output paths checked
(and created) before any kernel runs, the grid and progress options, warnings printed once. The parameters'
own command-line helpers (``--set``, ``--physical``, the glossary, the flag names) are ``taichi_gear.params_cli``.
"""
from __future__ import annotations

import argparse
import math
import os
import tempfile
import warnings
from pathlib import Path

from taichi_gear.grid import Grid, default_grid, parse_grid, parse_range
from taichi_gear.params import GearParams, ParamError
from taichi_gear.progress import MODES, resolve

__all__ = ["int_arg", "check_out_dir", "check_out_file", "warnings_once", "add_grid_arguments", "grid_from_args",
           "add_progress_argument", "progress_mode", "check_result_dir"]


def int_arg(text: str) -> int:
    """argparse type: an integer, also written as an integer-valued float (1e4, 2e5, 100000.0)."""
    try:
        return int(text)
    except ValueError:
        pass
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer (e.g. 100000 or 1e5)") from None
    if not math.isfinite(v) or v != int(v):
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number (e.g. 100000 or 1e5)")
    return int(v)


def _why(e: OSError) -> str:
    return e.strerror or type(e).__name__


def _probe_dir(d: Path, option: str, path) -> None:
    """Create and remove a scratch directory in the existing directory ``d``: the honest writability test
    (permission bits say nothing for root or on special file systems)."""
    try:
        os.rmdir(tempfile.mkdtemp(prefix=".write-test-", dir=d))
    except OSError as e:
        raise ParamError(f"{option} {str(path)!r}: cannot write in {str(d)!r} ({_why(e)}); "
                         f"allowed: a writable location") from None


def _existing_ancestor(p: Path, option: str, path) -> Path:
    a = p
    while not a.exists():
        if a.parent == a:
            break
        a = a.parent
    if not a.is_dir():
        raise ParamError(f"{option} {str(path)!r}: {str(a)!r} is a file, not a directory; allowed: a writable location")
    return a


def check_out_dir(path, option: str = "--out", create: bool = False, shown=None) -> Path:
    """Check that the output directory ``path`` exists or can be created, and can be written; ParamError naming
    ``option`` (and ``shown``, default ``path``) otherwise. Nothing is left behind unless ``create``."""
    d = Path(path)
    if d.exists() and not d.is_dir():
        where = "" if shown is None else f": {str(d)!r}"
        raise ParamError(f"{option} {str(shown if shown is not None else path)!r}{where} exists and is not a "
                         f"directory; allowed: a writable directory")
    path = path if shown is None else shown
    if create:
        try:
            d.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise ParamError(f"{option} {str(path)!r}: cannot create the directory ({_why(e)}); "
                             f"allowed: a writable directory") from None
    _probe_dir(_existing_ancestor(d.absolute(), option, path), option, path)
    return d


def check_out_file(path, option: str, create_parent: bool = False) -> Path:
    """Check that the output file ``path`` can be written (its directory exists or can be created)."""
    f = Path(path)
    if f.is_dir():
        raise ParamError(f"{option} {str(path)!r} is a directory; allowed: a file path")
    if f.exists() and not os.access(f, os.W_OK):
        raise ParamError(f"{option} {str(path)!r}: the file is not writable; allowed: a writable file path")
    check_out_dir(f.absolute().parent, option, create=create_parent, shown=path)
    return f


class _Caught(list):
    def new(self, already: str = "") -> list:
        """The distinct warning texts caught, less those that ``already`` (printed text) contains."""
        out = []
        for w in self:
            if not issubclass(w.category, (RuntimeWarning, UserWarning)):
                continue
            msg = str(w.message)
            if msg not in out and msg not in already:
                out.append(msg)
        return out


class warnings_once:
    """Context manager: collect the warnings of a run instead of printing them as Python warnings, so a
    command prints each once, in its own words, after its final line (``caught.new(final_text)``)."""

    def __enter__(self):
        self._cm = warnings.catch_warnings(record=True)
        rec = self._cm.__enter__()
        warnings.simplefilter("always", RuntimeWarning)
        warnings.simplefilter("always", UserWarning)
        self.caught = _Caught()
        self._rec = rec
        return self.caught

    def __exit__(self, *exc):
        self.caught.extend(self._rec)
        return self._cm.__exit__(*exc)


# ---- options shared by several commands ------------------------------------------------------------
def add_grid_arguments(parser, default_shape: str, what: str = "cells in theta x phi"):
    """The CLI options --grid, --theta-range, --phi-range shared by pi, mc and the other grid commands."""
    parser.add_argument("--grid", default=default_shape, metavar="NTHxNPHI", help=f"{what} (default {default_shape})")
    parser.add_argument("--theta-range", default=None, metavar="A,B", help="theta box (default: from the model scales)")
    parser.add_argument("--phi-range", default=None, metavar="A,B", help="phi box (default: from the model scales)")


def grid_from_args(args, p: GearParams) -> Grid:
    """The Grid of parsed ``add_grid_arguments`` options (validated; ParamError names the option)."""
    tr = parse_range(args.theta_range, "--theta-range") if args.theta_range else None
    pr = parse_range(args.phi_range, "--phi-range") if args.phi_range else None
    return default_grid(p, parse_grid(args.grid), tr, pr)


def add_progress_argument(parser) -> None:
    """The ``--progress bar|lines|none`` option of the commands that run long (pi, mc, demo, sweep, paper)."""
    parser.add_argument("--progress", default=None, choices=MODES,
                        help="bar (a tqdm bar with period, mass or rate, elapsed and ETA), lines (a line every few "
                             "seconds) or none; default: bar when stderr is a terminal, else lines")


def progress_mode(args) -> str:
    """The progress mode of parsed ``add_progress_argument`` options: 'none' with --quiet, else ``--progress`` or,
    without it, 'bar' on a terminal and 'lines' otherwise (``taichi_gear.progress.resolve``)."""
    if getattr(args, "quiet", False):
        return "none"
    return resolve(getattr(args, "progress", None) or "auto")


def check_result_dir(text: str) -> Path:
    """The directory ``result_dir`` of a command that reads a result: it must hold result.npz (ParamError naming
    the subdirectories that do, e.g. a demo's pi/ and stationary/)."""
    d = Path(text)
    if not (d / "result.npz").exists():
        hint = [s for s in ("pi", "stationary") if (d / s / "result.npz").exists()]
        raise ParamError(f"result_dir {text!r} has no result.npz"
                         + (f"; it holds {', '.join(str(d / s) for s in hint)}" if hint else ""))
    return d


def add_keep_checkpoint(parser) -> None:
    """``--keep-checkpoint`` of the commands that checkpoint a time-stepped run."""
    parser.add_argument("--keep-checkpoint", action="store_true",
                        help="keep DIR/checkpoint.npz when the run finishes, to extend it later with --resume and "
                             "more periods (by default a finished run removes it: it is as large as the result)")


def drop_checkpoint(path: Path, keep: bool, say=print, prefix="") -> None:
    """Remove a finished run's checkpoint ``path`` (the tool wrote it in a folder it owns) unless ``keep``."""
    if keep or not path.exists():
        return
    size = path.stat().st_size
    path.unlink()
    say(f"{prefix}removed {path.name} of the finished run ({size / 1e6:.0f} MB; --keep-checkpoint keeps it)")


NO_CHECKPOINT_HINT = "a finished run removes its checkpoint unless --keep-checkpoint"
