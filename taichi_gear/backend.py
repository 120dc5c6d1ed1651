"""The one place that calls ``ti.init``: arch, precision, seed. Never called at import.

The arch comes from the argument, else the environment variable ``TAICHI_GEAR_ARCH``,
else ``cpu``. ``init`` is idempotent for the same settings; a second call with other
settings re-initialises Taichi (kernels recompile) and says so in the log.

GPU arches are checked before ``ti.init`` (``resolve_arch``): Taichi's own ``ti.gpu`` fallback can
crash the process (segmentation fault) on a machine without a GPU, and ``ti.cuda`` silently runs on
the CPU. So a GPU arch is tried only when its driver library loads, and then first in a child
process. ``auto`` takes the first GPU arch that starts (cuda, vulkan) and otherwise the CPU, saying so
in one line; ``gpu``, ``cuda`` and ``vulkan`` that cannot start are a ``ParamError`` (exit code 2).
"""
from __future__ import annotations

import ctypes
import os
import subprocess
import sys

from taichi_gear.params import ParamError

__all__ = ["ARCHES", "init", "ensure", "info", "ENV_ARCH", "resolve_arch", "gpu_probe", "available_memory"]

ENV_ARCH = "TAICHI_GEAR_ARCH"
ARCHES = ("cpu", "gpu", "cuda", "vulkan", "auto")
PRECISIONS = ("f64", "f32")

_state: dict = {}
_probe_cache: dict = {}
_resolved: dict = {}

GPU_ARCHES = ("cuda", "vulkan")   # tried in this order by 'gpu' and 'auto'
_DRIVER_LIBS = {"cuda": ("libcuda.so.1", "libcuda.so", "nvcuda.dll"),
                "vulkan": ("libvulkan.so.1", "libvulkan.so", "vulkan-1.dll", "libvulkan.1.dylib")}
PROBE_TIMEOUT_S = 120


def _driver_loads(arch) -> str | None:
    """None when a driver library of ``arch`` loads, else the reason."""
    for name in _DRIVER_LIBS[arch]:
        try:
            ctypes.CDLL(name)
            return None
        except OSError:
            continue
    return f"{_DRIVER_LIBS[arch][0]} not found"


def gpu_probe(arch: str) -> str | None:
    """None when Taichi starts on ``arch`` ('cuda' or 'vulkan'), else the reason (one phrase).

    The driver library must load; then ``ti.init`` is tried in a child process, so a crash there
    cannot take this process down. Results are cached per process.
    """
    if arch in _probe_cache:
        return _probe_cache[arch]
    why = _driver_loads(arch)
    if why is None:
        code = ("import taichi as ti; ti.init(arch=ti.%s, log_level=ti.ERROR); "
                "print('ARCH=' + str(ti.lang.impl.current_cfg().arch).split('.')[-1])" % arch)
        try:
            r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                               timeout=PROBE_TIMEOUT_S)
            got = [ln[5:] for ln in r.stdout.splitlines() if ln.startswith("ARCH=")]
            if r.returncode != 0:
                why = f"Taichi could not start on {arch} (exit code {r.returncode})"
            elif not got or got[0] != arch:
                why = f"Taichi fell back to {got[0] if got else '?'}"
        except subprocess.TimeoutExpired:
            why = f"Taichi did not start on {arch} within {PROBE_TIMEOUT_S} s"
    _probe_cache[arch] = why
    return why


def resolve_arch(arch: str | None = None, say=None) -> str:
    """The concrete arch ('cpu', 'cuda' or 'vulkan') that ``arch`` stands for, checked to start.

    None takes ``$TAICHI_GEAR_ARCH`` or 'cpu'. 'auto' falls back to 'cpu' and reports that in one line
    through ``say`` (default: stderr); 'gpu', 'cuda', 'vulkan' raise ParamError when they cannot start.
    """
    from_env = arch is None and os.environ.get(ENV_ARCH)
    arch = arch or os.environ.get(ENV_ARCH, "cpu")
    if arch not in ARCHES:
        src = f"${ENV_ARCH}" if from_env else "--arch"
        raise ParamError(f"{src} {arch!r} is not supported; allowed: {', '.join(ARCHES)}")
    if arch == "cpu":
        return "cpu"
    if arch in _resolved:
        return _resolved[arch]
    cands = GPU_ARCHES if arch in ("gpu", "auto") else (arch,)
    reasons = []
    for a in cands:
        why = gpu_probe(a)
        if why is None:
            _resolved[arch] = a
            return a
        reasons.append(f"{a}: {why}")
    if arch != "auto":
        raise ParamError(f"`arch` = {arch}: no usable GPU ({'; '.join(reasons)}); allowed here: `arch` cpu or auto")
    msg = f"taichi-gear: --arch auto: no usable GPU ({'; '.join(reasons)}); running on the CPU"
    (say or (lambda m: print(m, file=sys.stderr, flush=True)))(msg)
    _resolved[arch] = "cpu"
    return "cpu"


def _check(arch, precision):
    if arch not in ARCHES:
        raise ParamError(f"arch {arch!r} is not supported; allowed: {', '.join(ARCHES)}")
    if precision not in PRECISIONS:
        raise ParamError(f"precision {precision!r} is not supported; allowed: {', '.join(PRECISIONS)}")


def init(arch: str | None = None, precision: str = "f64", seed: int = 0) -> dict:
    """Initialise Taichi once. Returns ``info()``: requested and actual arch, dtype, seed.

    Parameters
    ----------
    arch : {'cpu', 'gpu', 'cuda', 'vulkan', 'auto'} or None
        None takes ``$TAICHI_GEAR_ARCH`` or 'cpu'. Resolved by ``resolve_arch``: 'auto' falls back
        to the CPU (one line on stderr), an explicit GPU arch that cannot start raises ParamError.
        The arch actually used is reported.
    precision : {'f64', 'f32'}
        Default float type of kernels.
    seed : int
        Taichi's random seed (``ti.random``), for reproducible Monte Carlo on one arch.
    """
    arch = arch or os.environ.get(ENV_ARCH, "cpu")
    _check(arch, precision)
    want = (arch, precision, int(seed))
    if _state.get("want") == want:
        return info()
    import taichi as ti  # lazy: Taichi (~0.4 s)

    concrete = resolve_arch(arch)
    if _state:
        ti.reset()
    ti_arch = {"cpu": ti.cpu, "cuda": ti.cuda, "vulkan": ti.vulkan}[concrete]
    fp = ti.f64 if precision == "f64" else ti.f32
    ti.init(arch=ti_arch, default_fp=fp, random_seed=int(seed), offline_cache=True, log_level=ti.WARN)
    actual = str(ti.lang.impl.current_cfg().arch).split(".")[-1]
    if concrete != "cpu" and actual != concrete:
        raise ParamError(f"`arch` = {arch}: Taichi started on {actual}, not {concrete}; allowed here: `arch` cpu or auto")
    _state.clear()
    _state.update(want=want, arch=actual, requested=arch, precision=precision, seed=int(seed))
    return info()


def ensure(arch: str | None = None, precision: str = "f64") -> dict:
    """Initialise on first use with the given (or default) settings; keep an existing init.

    An explicit ``arch`` different from the current one re-initialises.
    """
    if _state and (arch is None or arch == _state["requested"]) and precision == _state["precision"]:
        return info()
    return init(arch, precision, _state.get("seed", 0))


def available_memory() -> int:
    """Bytes of memory available to a new allocation now (Linux ``MemAvailable``, else the free pages): what the PI
    grids and the Monte Carlo path arrays are sized against before anything is allocated."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")


def info() -> dict:
    """Settings in force: ``{'arch', 'requested', 'precision', 'seed'}`` (empty before init)."""
    return {k: _state[k] for k in ("arch", "requested", "precision", "seed")} if _state else {}
