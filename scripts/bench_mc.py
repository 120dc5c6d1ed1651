#!/usr/bin/env python
"""Benchmark: Monte Carlo path-steps per second, Taichi ensemble kernel vs the vectorised numpy twin.

What: N paths of eq. (11) (Table 1, Fig. 6 start) advanced by the RKM step of eq. (16) with the same
deterministic scheme (--flow exact: exact piecewise-linear flow map; rk4: RK4 with switch location) and the
same counter RNG, once by ``taichi_gear.kernels.mc.advance`` (one thread per path) and once by
``taichi_gear.reference.mc.advance`` (numpy, vectorised over paths). Both in this process, warm (the
kernel compile is timed separately). Prints path-steps/s of each and their ratio; also the kernel with
the in-kernel histogram updated after every step (what a period average costs), and the kernel-vs-numpy
agreement of the final states.

``--full`` also times a real ``run_mc`` of 1e5 paths x 100 periods at dt = 0.01 and extrapolates linearly
to 1e6 paths x 1000 periods (x100; path-steps scale linearly, memory 64 MB -> 640 MB).

Run time: default ~1 min on 2 CPU cores (``--full`` adds ~1-5 min); ``--quick`` a few seconds.
Command:  python scripts/bench_mc.py [--quick] [--flow exact|rk4] [--paths N] [--steps S] [--arch cpu|cuda] [--full]
"""
from __future__ import annotations

import argparse
import sys
import time

import numpy as np


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--flow", default="exact", choices=("exact", "rk4"))
    ap.add_argument("--paths", type=int, default=200_000, help="paths of the Taichi ensemble")
    ap.add_argument("--numpy-paths", type=int, default=20_000, help="paths of the numpy ensemble")
    ap.add_argument("--steps", type=int, default=200, help="steps timed (dt = --dt)")
    ap.add_argument("--dt", type=float, default=0.01)
    ap.add_argument("--arch", default="cpu")
    ap.add_argument("--repeats", type=int, default=3, help="timings repeated, best kept (shared machines)")
    ap.add_argument("--quick", action="store_true", help="tiny sizes (smoke test)")
    ap.add_argument("--full", action="store_true", help="also time run_mc 1e5 paths x 100 periods, dt 0.01")
    a = ap.parse_args(argv)
    if a.quick:
        a.paths, a.numpy_paths, a.steps, a.repeats = 2000, 500, 10, 1

    from taichi_gear import backend
    from taichi_gear.grid import default_grid
    from taichi_gear.initial import default_init
    from taichi_gear.params import preset
    from taichi_gear.reference import mc as R

    info = backend.init(a.arch, "f64")
    import taichi as ti
    from taichi_gear.kernels import mc as K

    p = preset("table1")
    g = default_grid(p, (256, 128))
    ini = default_init(p)
    code = R.SCHEMES[a.flow]
    gargs = (g.theta_min, 1.0 / g.dtheta, g.phi_min, 1.0 / g.dphi)
    kp = (p.beta, p.delta, p.eps, p.kappa, p.lam)
    seed = 1
    print(f"bench_mc: flow={a.flow}, dt={a.dt}, arch={info['arch']}, Table 1, Fig. 6 start")

    N = a.paths
    th = ti.ndarray(ti.f64, shape=(N,)); ph = ti.ndarray(ti.f64, shape=(N,))
    c = ti.ndarray(ti.i64, shape=(1,) + g.shape); o = ti.ndarray(ti.i64, shape=(1,))
    c.fill(0); o.fill(0)
    K.init_paths(th, ph, seed, 0, ini.mt, ini.mp, ini.st, ini.sp)
    t0 = time.perf_counter()
    K.advance(th, ph, seed, 0, N, 0, 1, a.dt, code, *kp, 0, 0, c, o, *gargs)
    ti.sync()
    t_compile = time.perf_counter() - t0
    t_k = t_kh = float("inf")
    s = 1
    for _ in range(a.repeats):          # the paths keep moving: each repeat times the next a.steps steps
        t0 = time.perf_counter()
        K.advance(th, ph, seed, 0, N, s, a.steps, a.dt, code, *kp, 0, 0, c, o, *gargs)
        ti.sync()
        t_k = min(t_k, time.perf_counter() - t0)
        s += a.steps
        t0 = time.perf_counter()
        K.advance(th, ph, seed, 0, N, s, a.steps, a.dt, code, *kp, s, 1, c, o, *gargs)
        ti.sync()
        t_kh = min(t_kh, time.perf_counter() - t0)
        s += a.steps
    rate_k = N * a.steps / t_k
    rate_kh = N * a.steps / t_kh

    Nn = min(a.numpy_paths, N)
    thn, phn = R.init_paths(Nn, seed, ini)
    thn, phn, _, _ = R.advance(thn, phn, p, seed=seed, s0=0, nsteps=1, dt=a.dt, scheme=a.flow, n_total=N)
    t_n = float("inf")
    s = 1
    for r in range(a.repeats):
        t0 = time.perf_counter()
        thn, phn, _, _ = R.advance(thn, phn, p, seed=seed, s0=s, nsteps=a.steps, dt=a.dt, scheme=a.flow, n_total=N)
        t_n = min(t_n, time.perf_counter() - t0)
        s += a.steps
        if r == 0:
            th_chk, ph_chk = thn.copy(), phn.copy()
    rate_n = Nn * a.steps / t_n

    # agreement of the first Nn paths after 1 + steps steps (kernel rerun from the start on those paths)
    th2 = np.zeros(Nn); ph2 = np.zeros(Nn)
    K.init_paths(th2, ph2, seed, 0, ini.mt, ini.mp, ini.st, ini.sp)
    K.advance(th2, ph2, seed, 0, N, 0, 1 + a.steps, a.dt, code, *kp, 0, 0, c, o, *gargs)
    dth = float(np.nanmax(np.abs(th2 - th_chk)))
    dph = float(np.nanmax(np.abs(ph2 - ph_chk)))

    print(f"  taichi kernel : {N} paths x {a.steps} steps in {t_k:.3f} s -> {rate_k:.3g} path-steps/s "
          f"(compile {t_compile:.2f} s; best of {a.repeats})")
    print(f"  taichi + hist : {rate_kh:.3g} path-steps/s (histogram updated after every step)")
    print(f"  numpy twin    : {Nn} paths x {a.steps} steps in {t_n:.3f} s -> {rate_n:.3g} path-steps/s (best of {a.repeats})")
    print(f"  ratio taichi/numpy = {rate_k / rate_n:.2f}x   (kernel vs twin after {1 + a.steps} steps: "
          f"max |dΘ| {dth:.2e}, max |dΦ| {dph:.2e})")

    if a.full:
        from taichi_gear.ensemble.montecarlo import run_mc
        t0 = time.perf_counter()
        res = run_mc(p, g, dt=0.01, periods=100, paths=100_000, seed=seed, flow=a.flow, progress=True, arch=a.arch)
        wall = time.perf_counter() - t0
        print(f"  run_mc 1e5 paths x 100 periods (dt 0.01, {a.flow}): {wall:.1f} s wall "
              f"({res.meta['timings']['path_steps_per_s']:.3g} path-steps/s); extrapolated 1e6 x 1000: "
              f"{wall * 100 / 3600:.2f} h (x100, linear)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
