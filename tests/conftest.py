import os

import matplotlib
import numpy as np
import pytest

matplotlib.use("Agg")

# Tolerances keyed by dtype: tests look them up rather than scattering literals. Only f64 is tested on the CPU
# (an f32 entry would be a tolerance no test uses; add one together with the first f32 test).
TOL = {
    "f64": dict(kernel_vs_reference=1e-11, roundtrip=1e-12, mass=1e-12),
}


@pytest.fixture(scope="session")
def ti_cpu():
    """Taichi initialised once on the CPU backend, f64 (the default test backend)."""
    from taichi_gear import backend
    return backend.init("cpu", "f64", seed=0)


@pytest.fixture
def no_kernels(monkeypatch):
    """Fail the test if anything sets up Taichi: every kernel path goes through ``backend.ensure`` (or ``init``), so
    an error path that reaches a kernel fails here instead of passing on an already-initialised backend."""
    from taichi_gear import backend

    def refuse(*a, **k):
        raise AssertionError("a kernel path was entered (backend.ensure/init called) before the input was refused")
    monkeypatch.setattr(backend, "ensure", refuse)
    monkeypatch.setattr(backend, "init", refuse)


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


@pytest.fixture(scope="session")
def tol():
    return TOL["f64"]


def pytest_collection_modifyitems(config, items):
    skip_gpu = pytest.mark.skip(reason="no GPU here (set TAICHI_GEAR_GPU_TESTS=1 on a GPU machine)")
    if not os.environ.get("TAICHI_GEAR_GPU_TESTS"):
        for it in items:
            if "gpu" in it.keywords:
                it.add_marker(skip_gpu)
