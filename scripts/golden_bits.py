"""Golden bits: SHA-256 of the arrays of a few small fixed computations, to show that a refactor changes no bit.

Computes (CPU backend, f64):
  pi          ``density.pathint.run_pi``: 2 periods of PI steps (dt 1/4, bspline, exact flow) on a 24 x 20 grid
  stationary  ``density.checked.run_stationary_checked(GearParams(eps=1e-3, delta=3e-2, lam=1e-3), max_nodes=5000)``
  mc          ``ensemble.montecarlo.run_mc``: 3000 paths, 2 periods, dt 0.05, seed 1, table stepper (constant κ)
  mc_kt       the same with a time-varying stiffness k(t) (kappa_amp 0.3): the contact tables of ``contact_tables``
  compare     ``analysis.compare.compare_dirs`` of the saved pi and mc results (distances, noise level, verdicts)
  twin_pi     ``reference.pi.pi_step`` (the numpy twin: noise weights, B-spline stencils) on the pi grid
  twin_tab    ``reference.mc_tab.advance_tab`` (the table-stepper twin), constant κ, 130 paths x 40 steps
  twin_tab_kt the same with k(t) (its contact tables are the twin's own; not a production result)
  linear      ``periodic_gaussian`` and ``contact_tables`` of the permanent-contact linear model (k(t))

Each entry hashes its arrays (name, dtype, shape and bytes, names sorted) and, separately, its status and the
metadata without the fields that change from run to run (times, paths, versions, host). Prints one line per
entry and writes them to ``--out`` (JSON); ``--check FILE`` compares with an earlier output (exit 1 on a change).
The hashes hold on one machine and build: compare two outputs made there (before and after a change). It also runs
on the tree before issue 28's moves (``density.noise``, ``dynamics.stiffness``), to make the "before" file.
Run time: about 15 s on two CPU cores.  Command: ``python scripts/golden_bits.py --out bits.json``
(``--check bits.json`` afterwards; ``tests/test_golden_bits.py`` checks only its hashing).
"""
from __future__ import annotations

import argparse
import hashlib
import json
import re
import sys
import tempfile
from pathlib import Path

import numpy as np

VOLATILE = ("time", "elapsed", "seconds", "wall", "date", "host", "pid", "version", "out_dir", "path", "dir",
            "cache", "created", "started", "finished", "rate", "eta")


SECONDS = re.compile(r"\d+(\.\d+)?(e[-+]?\d+)? ?s\b")   # "in 2.1 s" in a message


def _volatile(key: str) -> bool:
    k = str(key).lower()
    return k.endswith("_s") or any(v in k for v in VOLATILE)


def _clean(o):
    if isinstance(o, dict):
        return {str(k): _clean(v) for k, v in sorted(o.items(), key=lambda kv: str(kv[0])) if not _volatile(k)}
    if isinstance(o, (list, tuple)):
        return [_clean(v) for v in o]
    if isinstance(o, np.ndarray):
        return {"__array__": hash_arrays({"a": o})}
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, float):
        return repr(o)
    if isinstance(o, str):
        return SECONDS.sub("# s", o)
    if isinstance(o, (int, bool)) or o is None:
        return o
    return repr(o)


def hash_arrays(arrays: dict) -> str:
    h = hashlib.sha256()
    for name in sorted(arrays):
        a = np.ascontiguousarray(np.asarray(arrays[name]))
        h.update(f"{name}|{a.dtype.str}|{a.shape}|".encode())
        h.update(a.tobytes())
    return h.hexdigest()


def hash_json(o) -> str:
    return hashlib.sha256(json.dumps(_clean(o), sort_keys=True).encode()).hexdigest()


DUMP = {}   # entry name -> cleaned metadata (``--dump-meta``)


def entry(arrays: dict, status=None, meta=None) -> dict:
    DUMP[len(DUMP)] = _clean(meta)
    return {"arrays": hash_arrays(arrays), "n_arrays": len(arrays),
            "status": None if status is None else str(getattr(status, "value", status)),
            "meta": None if meta is None else hash_json(meta)}


def compute(tmp: Path) -> dict:
    from taichi_gear import backend
    from taichi_gear.analysis.compare import compare_dirs
    from taichi_gear.density.checked import run_stationary_checked
    from taichi_gear.density.pathint import run_pi
    from taichi_gear.ensemble.montecarlo import run_mc
    from taichi_gear.grid import Grid, default_grid
    from taichi_gear.initial import GaussInit
    from taichi_gear.params import GearParams, preset
    from taichi_gear.reference import mc as R
    from taichi_gear.reference import mc_tab as RT
    from taichi_gear.reference import pi as RP

    backend.init("cpu", "f64", seed=0)
    out = {}
    p1 = preset("table1")
    # PI time stepping
    grid = Grid(theta_min=-1.2e-3, theta_max=1.2e-3, n_theta=24, phi_min=-6e-3, phi_max=6e-3, n_phi=20)
    pp = GearParams(lam=3e-4)
    init = GaussInit(mt=0.0, mp=0.0, st=2e-4, sp=1e-3)
    r = run_pi(pp, grid, dt=0.25, periods=2, init=init, snapshots_per_period=4, progress=False,
               out_dir=tmp / "pi")
    out["pi"] = entry(r.arrays, r.status, r.meta)
    # stationary solve
    r = run_stationary_checked(GearParams(eps=1e-3, delta=3e-2, lam=1e-3), max_nodes=5000, progress="none")
    out["stationary"] = entry(r.arrays, r.status, r.meta)
    # Monte Carlo: table stepper, constant κ and k(t)
    gm = default_grid(p1, (32, 24))
    small = dict(dt=0.05, paths=3000, flow="exact", progress=False, batches=4)
    r = run_mc(p1, gm, periods=2, seed=1, out_dir=tmp / "mc", **small)
    out["mc"] = entry(r.arrays, r.status, r.meta)
    pkt = p1.replace(kappa_amp=0.3, kappa_phase=0.7)
    r = run_mc(pkt, gm, periods=2, seed=1, **small)
    out["mc_kt"] = entry(r.arrays, r.status, r.meta)
    # comparison of two saved results (PI on the MC grid against MC)
    r = run_pi(p1, gm, dt=0.05, periods=2, progress=False, out_dir=tmp / "pi_mc")
    c = compare_dirs(tmp / "pi_mc", tmp / "mc", field="pdf_mean", n_boot=60)
    out["compare"] = entry({"a": c.a.mass, "b": c.b.mass}, c.verdict,
                           dict(l1=c.l1, noise=c.noise, verdicts=c.verdicts, calibration=c.calibration,
                                regridded=c.regridded, noise_method=c.noise_method, param_diff=list(c.param_diff)))
    # the numpy PI twin: one step from the Gaussian start
    try:
        from taichi_gear.noise import noise_weights
    except ImportError:
        from taichi_gear.density.noise import noise_weights
    p0 = init.pdf(grid)
    g = noise_weights(pp.lam ** 2 * 0.25, grid.dphi).weights
    twin = {}
    for interp in ("bspline", "linear"):
        q, stats = RP.pi_step(p0, grid, pp, 0.0, 0.25, g, interp=interp, flow="exact")
        twin[f"{interp}_pdf"] = q
        twin.update({f"{interp}_{k}": np.float64(v) for k, v in stats.items()})
    out["twin_pi"] = entry(twin)
    # the table-stepper twin
    edge = GaussInit(mt=p1.beta, mp=0.0, st=4e-4, sp=3e-3)
    for name, p in (("twin_tab", p1), ("twin_tab_kt", pkt)):
        n, dt, steps, seed = 130, 0.05, 40, 5
        th0, ph0 = R.init_paths(n, seed, edge, gen="ziggurat")
        res = RT.advance_tab(th0, ph0, p, seed=seed, s0=0, nsteps=steps, dt=dt, grid=gm, hist_from=3,
                             hist_stride=2, counts=np.zeros((4, gm.n_theta, gm.n_phi), np.int64),
                             outside=np.zeros(4, np.int64), gen="ziggurat")
        arrs = {f"out{i}": np.asarray(v) for i, v in enumerate(res)}
        arrs.update({f"table{i}": t for i, t in enumerate(RT.build_tables(p, dt, 20))})
        out[name] = entry(arrs)
    # the permanent-contact linear model
    try:
        from taichi_gear.linear import contact_tables, periodic_gaussian
    except ImportError:
        from taichi_gear.dynamics.stiffness import contact_tables, periodic_gaussian
    pg = periodic_gaussian(pkt, K=64)
    ct = contact_tables(pkt, 20)
    out["linear"] = entry({"mean": pg.mean, "cov": pg.cov, "M": pg.monodromy.M, "E1": ct.E1, "c": ct.c,
                           "orbit": ct.orbit, "w2": ct.w2, "mp": np.float64(ct.mp), "mw": np.float64(ct.mw)},
                          pg.status)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", type=Path, default=None, help="write the hashes to this JSON file")
    ap.add_argument("--dump-meta", type=Path, default=None, help="write the hashed metadata to this JSON file")
    ap.add_argument("--check", type=Path, default=None, help="compare with this earlier output; exit 1 on a change")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as d:
        bits = compute(Path(d))
    for k, v in bits.items():
        print(f"{k:12s} arrays {v['arrays'][:16]}  meta {str(v['meta'])[:16]}  status {v['status']}")
    if args.dump_meta:
        args.dump_meta.write_text(json.dumps(dict(zip(bits, DUMP.values())), indent=1, sort_keys=True) + "\n")
    if args.out:
        args.out.write_text(json.dumps(bits, indent=2, sort_keys=True) + "\n")
    if args.check:
        old = json.loads(args.check.read_text())
        changed = [k for k in sorted(set(old) | set(bits)) if old.get(k) != bits.get(k)]
        for k in changed:
            print(f"CHANGED {k}: {old.get(k)} -> {bits.get(k)}")
        print("bits identical" if not changed else f"{len(changed)} entr(y/ies) changed")
        return 1 if changed else 0
    return 0


if __name__ == "__main__":
    sys.exit(main())
