#!/usr/bin/env python
"""Benchmark: Monte Carlo path-steps per second of ``run_mc`` (tabulated exact steps) against today's direct
exact stepper and a plain vectorised numpy RK4 ensemble, side by side in this process.

What: N paths of eq. (11) (Table 1, Fig. 6 start, Δt = --dt) on the 256x128 PI grid, three ways:

* ``table``  : ``run_mc(stepper='table')`` -- tabulated per-phase affine steps of the exact flow, the
               crossing solver only where a crossing of Θ = ±β cannot be ruled out (kernels/mc_tab.py),
               normals by ``--normal`` (default: run_mc's, the ziggurat);
* ``table-icdf``: the same with AS241 inverse-CDF normals (what the table stepper drew before the ziggurat),
               shown when ``--normal`` is ziggurat so that the generator's gain is measured in this process;
* ``direct`` : ``run_mc(stepper='direct')`` -- the exact crossing solver in every step (kernels/mc.py,
               what ``taichi-gear mc`` ran before the tables);
* ``numpy``  : a plain vectorised numpy RK4-Maruyama ensemble (RK4 on the nonsmooth right-hand side with
               B(Θ) = Θ − clip(Θ, −β, β), then Φ += λ√Δt Z from numpy's generator), defined below.

Each is run for 1 and for 6 periods (wall clock, after a warm-up run that compiles the kernels); the rate is
N · 5/Δt / (t6 − t1), so start-up, compilation and the final histogram cancel. The ratios table/numpy and
table/direct (and table/table-icdf) are printed per repeat and as min..max over the repeats (the machine may be shared). Also:
max |ΔΘ|, |ΔΦ| between the table and direct final states of the same seed (same paths to round-off), the
fraction of table steps that used the crossing solver, and the impacts per path. The CPU time of the process
per path-step (all threads; numpy uses one) is printed beside the wall-clock rates: on a shared machine
the wall-clock ratios depend on how much of the CPUs this process gets, the CPU times on the work done.

``--arch cuda`` runs the Taichi contenders on the GPU (the numpy one stays on the CPU); ``--precision f32``
gives the table stepper an f32 state; ``--chunk-paths`` streams the paths in chunks.

Run time: default (2e5 paths, 2 repeats) about 1 min on 2 shared CPU cores (3 repeats: 55 s measured);
``--quick`` ~20 s.
With ``--preset mesh-stiffness`` (κ(t) = κ(1 + 0.2 cos 2πt)) the table stepper runs the per-phase contact
maps and its crossing steps from sub-step tables (exact sub-step maps, the switch by the region's Taylor
polynomial: ``kernels.mc_tab.kt_sub_events``), the direct one the substepped RK4 in every step, numpy RK4 with
κ(t); table vs direct then differ by the direct's RK4 error (~3e-9 β after one period), not round-off.
Measured on 2 CPU cores shared with 3-4 other jobs (wall rates swing 2x between repeats): with the sub-step
tables table 4.2e7-8.1e7 path-steps/s, 1.4x-4.3x numpy (3 repeats; 2.6x-3.3x over 4 more), 10-15 ns CPU per
path-step; with the substepped RK4 in its crossing steps (before) 3.6e7-4.1e7, 1.1x-1.8x numpy, 17-22 ns.

Command:  python scripts/bench_mc.py [--quick] [--paths N] [--dt DT] [--repeats R] [--arch cpu|cuda] [--preset P]
          [--precision f64|f32] [--chunk-paths C] [--skip-numpy] [--skip-direct] [--normal ziggurat|icdf]
          [--skip-icdf]
"""
from __future__ import annotations

import argparse
import math
import sys
import time

import numpy as np


def numpy_rk4_ensemble(p, n, periods, dt, seed, init):
    """Plain vectorised numpy RK4-Maruyama: RK4 of the drift of eq. (11), then the noise increment. (Θ, Φ)."""
    rng = np.random.default_rng(seed)
    th = init.mt + init.st * rng.standard_normal(n)
    ph = init.mp + init.sp * rng.standard_normal(n)
    a0 = 4 * math.pi * p.delta
    k2 = 2 * p.kappa
    beta, delta, eps, ka, kp = p.beta, p.delta, p.eps, p.kappa_amp, p.kappa_phase
    sq = p.lam * math.sqrt(dt)
    spp = round(1 / dt)

    def acc(t, x, v):
        k = k2 * (1.0 + ka * math.cos(2 * math.pi * t + kp))          # 2κ(t); 2κ when a = 0
        return a0 - delta * v - k * (x - np.clip(x, -beta, beta)) + eps * math.cos(2 * math.pi * t)

    for s in range(periods * spp):
        t = s * dt
        k1x, k1v = ph, acc(t, th, ph)
        k2x = ph + 0.5 * dt * k1v
        k2v = acc(t + 0.5 * dt, th + 0.5 * dt * k1x, k2x)
        k3x = ph + 0.5 * dt * k2v
        k3v = acc(t + 0.5 * dt, th + 0.5 * dt * k2x, k3x)
        k4x = ph + dt * k3v
        k4v = acc(t + dt, th + dt * k3x, k4x)
        th = th + dt / 6 * (k1x + 2 * k2x + 2 * k3x + k4x)
        ph = ph + dt / 6 * (k1v + 2 * k2v + 2 * k3v + k4v) + sq * rng.standard_normal(n)
    return th, ph


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--paths", type=int, default=200_000)
    ap.add_argument("--dt", type=float, default=0.01)
    ap.add_argument("--repeats", type=int, default=2, help="whole measurements repeated (shared machines)")
    ap.add_argument("--arch", default="cpu")
    ap.add_argument("--precision", default="f64", choices=("f64", "f32"), help="state of the table stepper")
    ap.add_argument("--chunk-paths", type=int, default=None)
    ap.add_argument("--skip-numpy", action="store_true")
    ap.add_argument("--skip-direct", action="store_true")
    ap.add_argument("--normal", default="ziggurat", choices=("ziggurat", "icdf"), help="normals of table and direct")
    ap.add_argument("--skip-icdf", action="store_true", help="no table-icdf contender")
    ap.add_argument("--quick", action="store_true", help="2e4 paths, 1 repeat (smoke test)")
    ap.add_argument("--preset", default="table1", help="parameter preset (mesh-stiffness: κ(t) with a = 0.2)")
    a = ap.parse_args(argv)
    if a.quick:
        a.paths, a.repeats = 20_000, 1

    from taichi_gear import backend
    from taichi_gear.grid import default_grid
    from taichi_gear.initial import default_init
    from taichi_gear.ensemble.montecarlo import run_mc
    from taichi_gear.params import preset

    info = backend.init(a.arch, "f64")
    p = preset(a.preset)
    g = default_grid(p, (256, 128))
    ini = default_init(p)
    N, seed = a.paths, 1
    spp = round(1 / a.dt)
    print(f"bench_mc: preset {a.preset}, Fig. 6 start, {N} paths, dt={a.dt}, arch={info['arch']}, table state {a.precision}; "
          f"{a.normal} normals; rates from 6 minus 1 periods (wall clock)")

    def opts(name):
        """run_mc options of a contender: table, direct, table-icdf."""
        stepper = name.split("-")[0]
        return dict(stepper=stepper, precision=a.precision if stepper == "table" else "f64",
                    normal="icdf" if name == "table-icdf" else a.normal)

    def mc(name, periods, keep=False):
        t0, c0 = time.perf_counter(), time.process_time()
        r = run_mc(p, g, dt=a.dt, periods=periods, paths=N, seed=seed, init=ini, progress=False, **opts(name),
                   chunk_paths=a.chunk_paths, keep_paths=keep, snapshot_times=[0, periods])
        return time.perf_counter() - t0, time.process_time() - c0, r

    contenders = (["table"] + ([] if a.skip_direct else ["direct"])
                  + ([] if a.skip_icdf or a.normal == "icdf" else ["table-icdf"]))
    for st in contenders:                                          # warm-up: compile outside the timings
        run_mc(p, g, dt=a.dt, periods=1, paths=min(N, 1000), seed=seed, init=ini, progress=False, **opts(st),
               snapshot_times=[0, 1])
    ratios = {"numpy": [], "direct": [], "table-icdf": []}
    goals = {"numpy": 3, "direct": 2, "table-icdf": 1}
    for rep in range(a.repeats):
        rate, cpu, extra = {}, {}, {}
        for st in contenders:
            t1, c1, r1 = mc(st, 1, keep=True)
            t6, c6, _ = mc(st, 6)
            rate[st] = N * 5 * spp / (t6 - t1)
            cpu[st] = (c6 - c1) / (N * 5 * spp) * 1e9
            extra[st] = r1
        if not a.skip_numpy:
            tc = []
            for periods in (1, 6):
                t0, c0 = time.perf_counter(), time.process_time()
                numpy_rk4_ensemble(p, N, periods, a.dt, seed, ini)
                tc.append((time.perf_counter() - t0, time.process_time() - c0))
            rate["numpy"] = N * 5 * spp / (tc[1][0] - tc[0][0])
            cpu["numpy"] = (tc[1][1] - tc[0][1]) / (N * 5 * spp) * 1e9
        rt = extra["table"]
        print(f"  repeat {rep + 1}: " + ", ".join(f"{k} {v:.3g}" for k, v in rate.items()) + " path-steps/s (wall); "
              "CPU time of this process per path-step: " + ", ".join(f"{k} {v:.1f} ns" for k, v in cpu.items()))
        if "numpy" in rate:
            ratios["numpy"].append(rate["table"] / rate["numpy"])
        if "table-icdf" in rate:
            ratios["table-icdf"].append(rate["table"] / rate["table-icdf"])
        if "direct" in rate:
            ratios["direct"].append(rate["table"] / rate["direct"])
            rd = extra["direct"]
            dth = np.nanmax(np.abs(rt.arrays["theta_paths"] - rd.arrays["theta_paths"]))
            dph = np.nanmax(np.abs(rt.arrays["phi_paths"] - rd.arrays["phi_paths"]))
            print(f"    table vs direct after 1 period, same seed: max |dΘ| {dth:.2e} ({dth / p.beta:.1e} β), "
                  f"max |dΦ| {dph:.2e}; histograms equal: {np.array_equal(rt.arrays['pdf'], rd.arrays['pdf'])}")
        print(f"    table: crossing solver in {100 * rt.meta['timings']['fallback_fraction']:.2f}% of the steps, "
              f"impacts per path in period 1 {float(rt.arrays['impacts_mean']):.3g}")
    for k, v in ratios.items():
        if v:
            print(f"  ratio table/{k} = {min(v):.2f}x .. {max(v):.2f}x over {len(v)} repeat(s)  "
                  + (f"(goal >= {goals[k]}x)" if k != "table-icdf" else "(the ziggurat's gain)"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
