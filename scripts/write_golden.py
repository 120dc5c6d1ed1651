#!/usr/bin/env python
"""Golden arrays of the crossing solver of commit 9ea5ec3 (the solver before issue 12), the reference that
tests/dynamics/test_crossing_fast.py compares today's solver against.

Computes: one step of the exact flow with entry counts, eq. (11) in the regions of eq. (3) with the crossings of
Θ = ±β located by Newton iteration, by the frozen copies in ``scripts/baselines/``: the Taichi kernel
``flow_events_kernel`` (CPU, f64) and the numpy twin ``flow_exact_events``, Table 1 parameters (``GearParams()``),
Δt = 0.01, +0.25, −0.25 and 1.0, on crossing-rich states (``crossing_states``: Θ within 2.5β of the origin,
Φ ~ N(0, V²); a quarter on Θ = ±β moving slowly, the grazes). Two cases, inputs and outputs both stored:

* ``kernel``: seed 12, 2000 states, t0 = 0.81, the frozen kernel;
* ``twin``:   seed 3, 1000 states, t0 = 0.37, the frozen numpy twin.

Writes ``tests/golden/crossing_9ea5ec3.npz`` (compressed, about 230 KB): per case ``<case>_theta0``,
``<case>_phi0`` (n,) f64 and per step k (the k-th Δt) ``<case>_theta_k``, ``<case>_phi_k`` (n,) f64,
``<case>_nplus_k``, ``<case>_nminus_k`` (n,) int8; and ``meta``, a JSON string: the seeds, sizes, t0, Δt, the
kernel parameter arguments, the values of the ``taichi_gear.numerics`` constants the frozen code imports
(its outputs depend on them; the test refuses a golden file written with other values), the numpy and Taichi
versions. The frozen code does not change, so this runs once; rerun it only when the cases or those constants do.

Run time: about 2 s on 2 shared CPU cores with Taichi's offline cache warm, up to ~15 s when the frozen kernel compiles.
Command:  python scripts/write_golden.py [--out tests/golden]
"""
from __future__ import annotations

import argparse
import ast
import importlib.util
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
BASELINES = ROOT / "scripts" / "baselines"
FROZEN = "9ea5ec3"
NAME = f"crossing_{FROZEN}"
V = 3e-3                              # contact speed scale of the crossing states (as test_crossing_fast.V)
DTS = (0.01, 0.25, -0.25, 1.0)
# case: (engine of the frozen code, seed, number of states, t0)
CASES = {"kernel": ("kernels", 12, 2000, 0.81), "twin": ("reference", 3, 1000, 0.37)}


def load_frozen(kind):
    """The frozen module scripts/baselines/flow_<kind>_9ea5ec3.py (kind: 'kernels' or 'reference')."""
    name = f"flow_{kind}_{FROZEN}"
    spec = importlib.util.spec_from_file_location(name, BASELINES / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def numerics_used():
    """Names the frozen copies import from ``taichi_gear.numerics`` (read from their source), sorted."""
    names = set()
    for kind in ("kernels", "reference"):
        tree = ast.parse((BASELINES / f"flow_{kind}_{FROZEN}.py").read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and node.module == "taichi_gear.numerics":
                names.update(a.name for a in node.names)
    return sorted(names)


def crossing_states(rng, n, beta):
    """Θ within 2.5β of the origin, Φ ~ N(0, V²); a quarter of them on Θ = ±β moving slowly (grazes with
    |Φ| 1e-10 .. 1e-5). The generator of test_crossing_fast.crossing_states; the states are stored, so the test
    does not depend on numpy's random streams."""
    th = rng.uniform(-2.5 * beta, 2.5 * beta, n)
    ph = rng.normal(0.0, V, n)
    m = n // 4
    th[:m] = rng.choice([-1.0, 1.0], m) * beta
    ph[:m] = rng.choice([-1.0, 1.0], m) * 10.0 ** rng.uniform(-10, -5, m)
    return th, ph


def frozen_step(kind, mod, th, ph, t0, dt, p):
    """(Θ, Φ, n_plus, n_minus) of one step of the frozen kernel or twin from copies of th, ph."""
    if kind == "reference":
        return mod.flow_exact_events(th.copy(), ph.copy(), t0, dt, p)
    x, y = th.copy(), ph.copy()
    a = np.zeros(x.size, dtype=np.int32)
    b = np.zeros(x.size, dtype=np.int32)
    mod.flow_events_kernel(x, y, a, b, t0, dt, *p.kernel_args)
    return x, y, a, b


def compute():
    """(arrays, meta) of the golden file."""
    import taichi as ti

    from taichi_gear import backend, numerics
    from taichi_gear.params import GearParams

    info = backend.init("cpu", "f64", seed=0)
    p = GearParams()
    arrays = {}
    for case, (kind, seed, n, t0) in CASES.items():
        mod = load_frozen(kind)
        th, ph = crossing_states(np.random.default_rng(seed), n, p.beta)
        arrays[f"{case}_theta0"], arrays[f"{case}_phi0"] = th, ph
        for k, dt in enumerate(DTS):
            x, y, a, b = frozen_step(kind, mod, th, ph, t0, dt, p)
            # entry counts of one step are a few at most: int8 keeps the file small and the check exact
            assert max(np.max(a), np.max(b)) < 127, (case, dt)
            arrays[f"{case}_theta_{k}"], arrays[f"{case}_phi_{k}"] = np.asarray(x), np.asarray(y)
            arrays[f"{case}_nplus_{k}"] = np.asarray(a).astype(np.int8)
            arrays[f"{case}_nminus_{k}"] = np.asarray(b).astype(np.int8)
    meta = dict(frozen_commit=FROZEN, script="scripts/write_golden.py", dts=list(DTS),
                cases={c: dict(engine=f"scripts/baselines/flow_{k}_{FROZEN}.py", seed=s, n=n, t0=t0,
                               generator="numpy.random.default_rng(seed), write_golden.crossing_states")
                       for c, (k, s, n, t0) in CASES.items()},
                params=dict(zip(("beta", "delta", "eps", "kappa", "kappa_amp", "kappa_phase"), p.kernel_args)),
                numerics={name: getattr(numerics, name) for name in numerics_used()},
                arch=info["arch"], numpy=np.__version__, taichi=ti.__version__)
    return arrays, meta


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=ROOT / "tests" / "golden", help="folder of the golden file")
    a = ap.parse_args(argv)
    arrays, meta = compute()
    a.out.mkdir(parents=True, exist_ok=True)
    path = a.out / f"{NAME}.npz"
    np.savez_compressed(path, meta=np.array(json.dumps(meta, sort_keys=True)), **arrays)
    n_entries = {c: int(sum(arrays[f"{c}_nplus_{k}"].sum() + arrays[f"{c}_nminus_{k}"].sum()
                            for k in range(len(DTS)))) for c in CASES}
    print(f"write_golden: {path.relative_to(ROOT) if path.is_relative_to(ROOT) else path}: "
          f"{path.stat().st_size / 1024:.0f} KB; entries over the {len(DTS)} steps {n_entries}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
