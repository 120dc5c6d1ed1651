"""Executors of sweep points: serial, local processes, or a Dask cluster; each calls back per finished point.
"""
from __future__ import annotations

import multiprocessing
import os
import re
import sys
import uuid
from concurrent.futures import ProcessPoolExecutor, as_completed

from taichi_gear.params import ParamError
from taichi_gear.sweep.config import SCHEDULER_TIMEOUT_S
from taichi_gear.sweep.dataset import _call_job


# --------------------------------------------------------------------------------------------------
# executors
# --------------------------------------------------------------------------------------------------
def _run_serial(fn, todo, options, on_done):
    for pt in todo:
        on_done(pt, _call_job(fn, pt.params, options))


def _spawn_can_import_main() -> bool:
    """False where spawned workers could not re-import ``__main__`` (code piped to ``python -``)."""
    main = sys.modules.get("__main__")
    if main is None or getattr(main, "__spec__", None) is not None:
        return True
    path = getattr(main, "__file__", None)
    return path is None or os.path.exists(path)


def _run_processes(fn, todo, options, workers, on_done):

    ex = ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn"))
    try:
        futs = {ex.submit(_call_job, fn, pt.params, options): pt for pt in todo}
        for f in as_completed(futs):
            try:
                out = f.result()
            except Exception as e:  # a worker died (BrokenProcessPool) or the result did not unpickle
                out = dict(ok=False, error=f"{type(e).__name__}: {e}", wall_s=float("nan"))
            on_done(futs[f], out)
    except BaseException:
        ex.shutdown(wait=False, cancel_futures=True)
        raise
    ex.shutdown(wait=True)


SCHEDULER_SCHEMES = ("tcp", "tls", "ucx", "inproc", "ws", "wss")


def check_scheduler_address(address) -> None:
    """Refuse (``ParamError``, before any connection) an address that is not SCHEME://HOST:PORT with a scheme Dask
    speaks: a typo otherwise costs the connection timeout and a long traceback."""
    m = re.fullmatch(r"([a-z]+)://(\[[0-9a-fA-F:]+\]|[A-Za-z0-9_.-]+)(?::(\d{1,5}))?", str(address))
    if not m or m.group(1) not in SCHEDULER_SCHEMES or (m.group(3) is not None and not 0 < int(m.group(3)) < 65536):
        raise ParamError(f"`scheduler` = {str(address)!r} is not a Dask scheduler address; allowed: "
                         f"SCHEME://HOST:PORT with SCHEME one of {', '.join(SCHEDULER_SCHEMES)} "
                         f"(e.g. tcp://127.0.0.1:8786)")


def _connect(scheduler):
    """(client, owned) for an address string or an existing ``distributed.Client``."""
    if hasattr(scheduler, "submit"):
        return scheduler, False
    check_scheduler_address(scheduler)
    from distributed import Client  # lazy: Dask (~0.7 s), with a scheduler only

    try:
        return Client(str(scheduler), timeout=SCHEDULER_TIMEOUT_S, set_as_default=False), True
    except (OSError, TimeoutError) as e:
        raise ParamError(f"`scheduler` = {scheduler!r}: cannot reach a Dask scheduler there "
                         f"(within {SCHEDULER_TIMEOUT_S:g} s): {e}") from None


def _run_dask(client, fn, todo, options, on_done):
    from distributed import as_completed  # lazy: Dask (~0.7 s), with a scheduler only

    tag = uuid.uuid4().hex[:8]
    futs = {client.submit(_call_job, fn, pt.params, options, key=f"taichi-gear-sweep-{tag}-{i}", pure=False): pt
            for i, pt in enumerate(todo)}
    try:
        for f in as_completed(list(futs), loop=client.loop):
            try:
                out = f.result()
            except Exception as e:  # worker lost, deserialisation failed
                out = dict(ok=False, error=f"{type(e).__name__}: {e}", wall_s=float("nan"))
            on_done(futs[f], out)
    except BaseException:
        client.cancel(list(futs))
        raise
