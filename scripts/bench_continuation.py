#!/usr/bin/env python
"""Benchmark: continuation along a map row against cold starts, in this process.

What: the stationary solves of one row of a map (``--delta`` fixed, ``--eps`` in order) on the rules of
``taichi-gear pi --stationary`` (``run_stationary_checked``), each point twice: cold (the default start) and warm
(started from the previous point's phase-0 PDF, as ``run_sweep`` does along its last axis,
``sweep.continuation``). The first point has no predecessor and is solved once (cold). Printed per point: the
applications of the period operator over all stages (pilots, fine, error estimate; a pilot's cost per
application is a quarter of the fine one's), the wall time, the status and P(Θ > β) of both; then the totals and
the ratios warm/cold. The applications are the machine-independent measure; the wall times depend on what else
the machine runs (the two solves of a point are run one after the other, so both see about the same load).
A forced point (ε > 0 on the automatic box) takes the neighbour's PDF nowhere: its pilots start from the
Boltzmann density and its fine solve from its own pilot, so warm and cold are the same solve and the ratios 1
(``density.checked``: pilots started from the neighbour chose another box and status at one map point).

Command:  python scripts/bench_continuation.py [--delta 3e-4] [--eps 1e-5,5e-5,1e-4,2e-4] [--lam 1e-5]
Run time: about 2-3 min on 2 quiet cores for the default Table 1 row.
"""
from __future__ import annotations

import argparse
import time

from taichi_gear.density.checked import run_stationary_checked
from taichi_gear.grid import Grid
from taichi_gear.params import preset


def applications(r) -> int:
    return int(sum(s["applications"] for s in r.meta["stages"]))


def solve(p, warm=None):
    t = time.perf_counter()
    r = run_stationary_checked(p, warm=warm)
    return r, time.perf_counter() - t


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--delta", type=float, default=3e-4)
    ap.add_argument("--eps", default="1e-5,5e-5,1e-4,2e-4", help="the row's ε values, in order")
    ap.add_argument("--lam", type=float, default=1e-5)
    a = ap.parse_args(argv)
    base = preset("table1").replace(delta=a.delta, lam=a.lam)
    epss = [float(x) for x in a.eps.split(",")]
    prev, _ = solve(base.replace(eps=epss[0]))
    print(f"delta {a.delta:g}, lam {a.lam:g}; first point eps {epss[0]:g}: {prev.status}, "
          f"{applications(prev)} applications")
    tot = dict(cold_apps=0, warm_apps=0, cold_s=0.0, warm_s=0.0)
    print(f"{'eps':>8} {'cold apps':>10} {'warm apps':>10} {'cold s':>8} {'warm s':>8}  status cold/warm  "
          f"P(Θ>β) cold / warm")
    for e in epss[1:]:
        p = base.replace(eps=e)
        cold, tc = solve(p)
        warm, tw = solve(p, warm=(prev.arrays["pdf"], Grid.from_dict(prev.meta["grid"])))
        ac, aw = applications(cold), applications(warm)
        tot.update(cold_apps=tot["cold_apps"] + ac, warm_apps=tot["warm_apps"] + aw, cold_s=tot["cold_s"] + tc,
                   warm_s=tot["warm_s"] + tw)
        print(f"{e:8.2g} {ac:10d} {aw:10d} {tc:8.1f} {tw:8.1f}  {cold.status}/{warm.status}  "
              f"{cold.meta['metrics']['mass_upper']:.5f} / {warm.meta['metrics']['mass_upper']:.5f}", flush=True)
        prev = warm
    print(f"total: applications {tot['cold_apps']} cold, {tot['warm_apps']} warm "
          f"(ratio warm/cold {tot['warm_apps'] / tot['cold_apps']:.3f}); wall {tot['cold_s']:.1f} s cold, "
          f"{tot['warm_s']:.1f} s warm (ratio {tot['warm_s'] / tot['cold_s']:.3f})")


if __name__ == "__main__":
    main()
