"""Executors of sweep points: serial, local processes, or a Dask cluster; each calls back per finished point.
"""
from __future__ import annotations

import multiprocessing
import os
import re
import sys
import uuid
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

from taichi_gear.params import ParamError
from taichi_gear.sweep.config import SCHEDULER_TIMEOUT_S
from taichi_gear.sweep.dataset import call_job


# --------------------------------------------------------------------------------------------------
# executors
# --------------------------------------------------------------------------------------------------
def run_serial(fn, calls, on_done):
    """Run the calls [(point, options)] in this process; ``on_done(pt, out)`` returns the calls that follow."""
    queue = list(calls)
    while queue:
        pt, opts = queue.pop(0)
        queue.extend(on_done(pt, call_job(fn, pt.params, opts)) or ())


def spawn_can_import_main() -> bool:
    """False where spawned workers could not re-import ``__main__`` (code piped to ``python -``)."""
    main = sys.modules.get("__main__")
    if main is None or getattr(main, "__spec__", None) is not None:
        return True
    path = getattr(main, "__file__", None)
    return path is None or os.path.exists(path)


def run_processes(fn, calls, workers, on_done):
    """Run the calls [(point, options)] on ``workers`` spawned processes; the calls ``on_done`` returns are
    submitted as their predecessors finish."""
    ex = ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn"))
    try:
        futs = {ex.submit(call_job, fn, pt.params, opts): pt for pt, opts in calls}
        while futs:
            done, _ = wait(list(futs), return_when=FIRST_COMPLETED)
            for f in done:
                pt = futs.pop(f)
                try:
                    out = f.result()
                except Exception as e:  # a worker died (BrokenProcessPool) or the result did not unpickle
                    out = dict(ok=False, error=f"{type(e).__name__}: {e}", wall_s=float("nan"))
                for pt2, opts in on_done(pt, out) or ():
                    futs[ex.submit(call_job, fn, pt2.params, opts)] = pt2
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


def connect(scheduler):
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


def run_dask(client, fn, calls, on_done):
    """Run the calls [(point, options)] as Dask tasks; the calls ``on_done`` returns are submitted as their
    predecessors finish."""
    from distributed import as_completed  # lazy: Dask (~0.7 s), with a scheduler only

    tag = uuid.uuid4().hex[:8]
    count = iter(range(1 << 62))

    def submit(pt, opts):
        return client.submit(call_job, fn, pt.params, opts, key=f"taichi-gear-sweep-{tag}-{next(count)}",
                             pure=False)
    futs = {submit(pt, opts): pt for pt, opts in calls}
    try:
        queue = as_completed(list(futs), loop=client.loop)
        for f in queue:
            try:
                out = f.result()
            except Exception as e:  # worker lost, deserialisation failed
                out = dict(ok=False, error=f"{type(e).__name__}: {e}", wall_s=float("nan"))
            for pt2, opts in on_done(futs[f], out) or ():
                g = submit(pt2, opts)
                futs[g] = pt2
                queue.add(g)
    except BaseException:
        client.cancel(list(futs))
        raise
