"""Benchmark of the PI step (eqs. 12-18): grid-node updates per second, Taichi kernels vs numpy.

Computes, for each interpolation (bilinear, cubic B-spline) on a grid of Table 1 (λ = 1e-5, default box):
* the Taichi step with the periodic cache (stencils of all K phases precomputed once; its build time),
* the Taichi step without the cache (flow per node per step, backward and forward),
* the vectorised numpy implementation of the same step (``taichi_gear.reference.pi.pi_step``),
in the same process, and prints node updates per second, ns per node update, the Taichi/numpy ratio and
the cache speed-up. The Taichi times exclude the first (compiling) call.

Run time: about 1-2 minutes on 2 cores with the defaults (256x128, then 512x256); ``--quick`` a few
seconds (64x32, 2 steps; the smoke run of the test suite).

    python scripts/bench_pi.py [--quick] [--grid 256x128] [--grid 512x256] [--dt 0.05] [--arch cpu]
"""
from __future__ import annotations

import argparse
import time

import numpy as np

from taichi_gear import backend
from taichi_gear.grid import default_grid, parse_grid
from taichi_gear.initial import default_init
from taichi_gear.params import preset
from taichi_gear.density.pathint import PIOperator
from taichi_gear.reference import pi as rpi

MIN_SECONDS = 1.0    # time each Taichi variant for at least this long


def _time_taichi(op, p0, min_s):
    op.load(p0)
    op.advance(0)                        # compile / warm up
    n, t0 = 0, time.perf_counter()
    while True:
        op.advance(n % op.K)
        n += 1
        el = time.perf_counter() - t0
        if el >= min_s:
            return el / n


def _time_numpy(p, grid, p0, dt, g, interp, steps):
    t0 = time.perf_counter()
    x = p0
    for s in range(steps):
        x, _ = rpi.pi_step(x, grid, p, (s % round(1 / dt)) * dt, dt, g, interp, "exact")
    return (time.perf_counter() - t0) / steps


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="tiny smoke run")
    ap.add_argument("--grid", action="append", default=None, help="NTHxNPHI (repeatable)")
    ap.add_argument("--dt", type=float, default=0.05)
    ap.add_argument("--arch", default=None)
    ap.add_argument("--numpy-steps", type=int, default=None)
    a = ap.parse_args(argv)
    grids = [parse_grid(s) for s in (a.grid or (["64x32"] if a.quick else ["256x128", "512x256"]))]
    min_s = 0.05 if a.quick else MIN_SECONDS
    nsteps = a.numpy_steps or (1 if a.quick else 3)
    info = backend.init(a.arch or None)
    params = preset("table1")
    print(f"# PI step benchmark: arch {info['arch']}, f64, Table 1, dt {a.dt}, exact flow")
    print(f"{'grid':>9} {'interp':>7} | {'cache Mnode/s':>13} {'ns/node':>8} | {'no-cache Mnode/s':>16} {'ns/node':>8} |"
          f" {'numpy Mnode/s':>13} | {'taichi/numpy':>12} {'cache speed-up':>14} {'cache build s':>13}")
    rows = []
    for shape in grids:
        grid = default_grid(params, shape)
        p0 = default_init(params).pdf(grid)
        nodes = grid.n_theta * grid.n_phi
        for interp in ("linear", "bspline"):
            opc = PIOperator(params, grid, a.dt, interp, "exact", cache=True)
            tc = _time_taichi(opc, p0, min_s)
            opf = PIOperator(params, grid, a.dt, interp, "exact", cache=False)
            tf = _time_taichi(opf, p0, min_s)
            tn = _time_numpy(params, grid, p0, opc.dt, opc.noise.weights, interp, nsteps)
            row = dict(grid=f"{shape[0]}x{shape[1]}", interp=interp, cache_s=tc, fly_s=tf, numpy_s=tn,
                       build_s=opc.timings["cache_build_s"], nodes=nodes)
            rows.append(row)
            print(f"{row['grid']:>9} {interp:>7} | {nodes / tc / 1e6:13.2f} {1e9 * tc / nodes:8.1f} | "
                  f"{nodes / tf / 1e6:16.2f} {1e9 * tf / nodes:8.1f} | {nodes / tn / 1e6:13.3f} | "
                  f"{tn / tf:12.1f} {tf / tc:14.1f} {row['build_s']:13.3f}", flush=True)
    print("# taichi/numpy: the same work (flow per node per step) in both; cache speed-up: no-cache / cache time")
    return rows


if __name__ == "__main__":
    main()
