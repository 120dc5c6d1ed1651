"""An output directory that a command may write: ours (or empty), and written by one run at a time.

``claim(path, force)`` is the context a writing command runs in:
* a directory the tool writes carries the marker MARKER (it is written on the first claim); a non-empty directory
  without it that holds nothing the tool writes (KNOWN_FILES, KNOWN_DIRS) is the user's and is refused
  (``ParamError``: exit 2, one line) unless ``force``;
* a lock file LOCK made with O_EXCL holds the pid, the host and the command; a second run into the same directory is
  refused while the first runs; a lock whose process is gone (same host) is stale: it is named on stderr and
  replaced. The lock is removed when the command ends, whatever the outcome.
"""
from __future__ import annotations

import contextlib
import json
import os
import socket
import sys
import time
from pathlib import Path

from taichi_gear.commands.common import check_out_dir
from taichi_gear.io import atomic_write_text, version
from taichi_gear.params import ParamError

__all__ = ["claim", "MARKER", "LOCK", "KNOWN_FILES", "KNOWN_DIRS"]

MARKER = ".taichi-gear"
LOCK = ".taichi-gear.lock"
KNOWN_FILES = {"meta.json", "result.npz", "checkpoint.npz", "sweep.nc", "summary.png", "REPORT.md", "check.json",
               MARKER, LOCK}
KNOWN_DIRS = {"points", "pi", "stationary", "stationary_state", "mc", "landscape"}


def _ours(d: Path) -> bool:
    if (d / MARKER).exists():
        return True
    names = {p.name for p in d.iterdir()}
    return not names or bool(names & (KNOWN_FILES | KNOWN_DIRS))


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _take_lock(d: Path, option: str, command: str) -> Path:
    lock = d / LOCK
    me = dict(pid=os.getpid(), host=socket.gethostname(), command=command, started=time.time())
    for _ in range(2):
        try:
            fd = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
        except FileExistsError:
            try:
                other = json.loads(lock.read_text())
                pid, host = int(other["pid"]), str(other["host"])
            except (OSError, ValueError, KeyError, TypeError):
                other, pid, host = {}, -1, "?"
            if host == me["host"] and not _alive(pid):
                print(f"taichi-gear: note: removed the stale lock {lock} of pid {pid} on {host} (no longer running)",
                      file=sys.stderr)
                lock.unlink(missing_ok=True)
                continue
            raise ParamError(f"{option} {str(d)!r}: another run (pid {pid} on {host}, "
                             f"{other.get('command', '?')}) is writing there; allowed: a directory no other run "
                             f"uses (or remove {lock} if that run is gone)") from None
        with os.fdopen(fd, "w") as f:
            json.dump(me, f)
        return lock
    raise ParamError(f"{option} {str(d)!r}: could not take the lock {lock}; allowed: a directory no other run uses")


@contextlib.contextmanager
def claim(path, *, force: bool = False, option: str = "--out", command: str = ""):
    """Run the body with ``path`` checked as ours (or empty, or ``force``), marked and locked; see the module
    docstring."""
    d = check_out_dir(path, option)          # a file or an unwritable place: one line, before anything is made
    if d.is_dir() and not force and not _ours(d):
        raise ParamError(f"{option} {str(d)!r} holds files that taichi-gear did not write; allowed: an empty or "
                         f"new directory, one of taichi-gear's, or the same with --force")
    created = []            # the folders this claim makes: removed again if the command leaves them empty
    a = d.absolute()
    while not a.exists():
        created.append(a)
        a = a.parent
    d.mkdir(parents=True, exist_ok=True)
    lock = _take_lock(d, option, command)
    marker = d / MARKER
    try:
        if not marker.exists():
            atomic_write_text(marker, json.dumps(dict(tool="taichi_gear", version=version())) + "\n")
        yield d
    finally:
        lock.unlink(missing_ok=True)
        if created and [p.name for p in d.iterdir()] == [MARKER]:     # refused before it wrote anything
            marker.unlink(missing_ok=True)
            for f in created:
                with contextlib.suppress(OSError):
                    f.rmdir()
