"""The one place that calls ``ti.init``: arch, precision, seed. Never called at import.

The arch comes from the argument, else the environment variable ``TAICHI_GEAR_ARCH``,
else ``cpu``. ``init`` is idempotent for the same settings; a second call with other
settings re-initialises Taichi (kernels recompile) and says so in the log.
"""
from __future__ import annotations

import os

from taichi_gear.params import ParamError

__all__ = ["ARCHES", "init", "ensure", "info", "ENV_ARCH"]

ENV_ARCH = "TAICHI_GEAR_ARCH"
ARCHES = ("cpu", "gpu", "cuda", "vulkan", "auto")
PRECISIONS = ("f64", "f32")

_state: dict = {}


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
        None takes ``$TAICHI_GEAR_ARCH`` or 'cpu'. 'auto' and 'gpu' fall back to the CPU
        when no GPU exists (Taichi's own rule); the arch actually used is reported.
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
    import taichi as ti

    if _state:
        ti.reset()
    ti_arch = {"cpu": ti.cpu, "gpu": ti.gpu, "cuda": ti.cuda, "vulkan": ti.vulkan, "auto": ti.gpu}[arch]
    fp = ti.f64 if precision == "f64" else ti.f32
    ti.init(arch=ti_arch, default_fp=fp, random_seed=int(seed), offline_cache=True, log_level=ti.WARN)
    actual = str(ti.lang.impl.current_cfg().arch).split(".")[-1]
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


def info() -> dict:
    """Settings in force: ``{'arch', 'requested', 'precision', 'seed'}`` (empty before init)."""
    return {k: _state[k] for k in ("arch", "requested", "precision", "seed")} if _state else {}
