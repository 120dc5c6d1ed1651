#!/usr/bin/env python
"""Benchmark: continuation along a map row against cold starts, in this process.

What: the stationary solves of one row of a map (``--row NAME=v1,v2,...``: ε, δ or λ in order, the others fixed by
``--delta``, ``--eps``, ``--lam``) on the rules of
``taichi-gear pi --stationary`` (``run_stationary_checked``), each point twice: cold (the default start) and warm
(started from the previous point's phase-0 PDF, as ``run_sweep`` does along its last axis,
``sweep.continuation``). The first point has no predecessor and is solved once (cold). Printed per point: the
applications of the period operator over all stages (pilots, fine, error estimate; a pilot's cost per
application is a quarter of the fine one's), the wall time, the status and P(Θ > β) of both; then the totals and
the ratios warm/cold. The applications are the machine-independent measure; the wall times depend on what else
the machine runs (the two solves of a point are run one after the other, so both see about the same load).
A point takes the neighbour's PDF only where it is forced and has no pilot, a given box (``--given-box``: every
point on the first point's automatic grid, shape and ranges, as a sweep with ``--grid`` and a box): on the
automatic box a forced point's pilots start from the Boltzmann density and its fine solve from its own pilot, and
an unforced point starts from the Boltzmann density, its exact answer, so there warm and cold are the same solve
and the ratios 1 (``density.checked``: pilots started from the neighbour chose another box and status at one map
point).

A sweep continues only when asked (``sweep --continuation``): this script's measurements (docs/numerics.md,
"Continuation along a map") found no saving overall.

Command:  python scripts/bench_continuation.py [--row eps=1e-5,5e-5,1e-4,2e-4] [--delta 3e-4] [--eps 0] [--lam 1e-5]
          [--given-box]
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


def solve(p, warm=None, box=None):
    t = time.perf_counter()
    r = run_stationary_checked(p, warm=warm, **(box or {}))
    return r, time.perf_counter() - t


def given_box(r) -> dict:
    """The shape and ranges of a result's grid, as arguments of ``run_stationary_checked``."""
    g = Grid.from_dict(r.meta["grid"])
    return dict(shape=(g.n_theta, g.n_phi), theta_range=(g.theta_min, g.theta_max), phi_range=(g.phi_min, g.phi_max))


def parse_row(text: str) -> tuple:
    """'name=v1,v2,...' -> (name, [values]) for name in eps, delta, lam."""
    name, _, vals = text.partition("=")
    if name not in ("eps", "delta", "lam") or not vals:
        raise SystemExit(f"--row {text!r}: allowed: eps=..., delta=... or lam=... with comma-separated values")
    return name, [float(x) for x in vals.split(",")]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--row", default="eps=1e-5,5e-5,1e-4,2e-4", help="the varied parameter and its values, in order")
    ap.add_argument("--delta", type=float, default=3e-4)
    ap.add_argument("--eps", type=float, default=0.0, help="the fixed eps of a delta or lam row")
    ap.add_argument("--lam", type=float, default=1e-5)
    ap.add_argument("--given-box", action="store_true", help="every point on the first point's automatic grid")
    a = ap.parse_args(argv)
    name, values = parse_row(a.row)
    base = preset("table1").replace(delta=a.delta, eps=a.eps, lam=a.lam)
    prev, _ = solve(base.replace(**{name: values[0]}))
    box = given_box(prev) if a.given_box else None
    fixed = ", ".join(f"{k} {getattr(base, k):g}" for k in ("delta", "eps", "lam") if k != name)
    print(f"{fixed}; first point {name} {values[0]:g}: {prev.status}, {applications(prev)} applications"
          + (f"; every point on its grid {box['shape'][0]}x{box['shape'][1]}" if box else ""))
    tot = dict(cold_apps=0, warm_apps=0, cold_s=0.0, warm_s=0.0)
    print(f"{name:>8} {'cold apps':>10} {'warm apps':>10} {'cold s':>8} {'warm s':>8}  status cold/warm  "
          f"P(Θ>β) cold / warm")
    for v in values[1:]:
        p = base.replace(**{name: v})
        cold, tc = solve(p, box=box)
        warm, tw = solve(p, warm=(prev.arrays["pdf"], Grid.from_dict(prev.meta["grid"])), box=box)
        ac, aw = applications(cold), applications(warm)
        tot.update(cold_apps=tot["cold_apps"] + ac, warm_apps=tot["warm_apps"] + aw, cold_s=tot["cold_s"] + tc,
                   warm_s=tot["warm_s"] + tw)
        print(f"{v:8.2g} {ac:10d} {aw:10d} {tc:8.1f} {tw:8.1f}  {cold.status}/{warm.status}  "
              f"{cold.meta['metrics']['mass_upper']:.5f} / {warm.meta['metrics']['mass_upper']:.5f}", flush=True)
        prev = warm
    print(f"total: applications {tot['cold_apps']} cold, {tot['warm_apps']} warm "
          f"(ratio warm/cold {tot['warm_apps'] / tot['cold_apps']:.3f}); wall {tot['cold_s']:.1f} s cold, "
          f"{tot['warm_s']:.1f} s warm (ratio {tot['warm_s'] / tot['cold_s']:.3f})")


if __name__ == "__main__":
    main()
