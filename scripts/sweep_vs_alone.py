#!/usr/bin/env python
"""Do the points of a stationary sweep agree with the same points solved alone? (issue 29's target)

A map point is solved on the rules of ``taichi-gear pi --stationary``; along the last varied axis an unforced
point starts from its neighbour's PDF (``sweep.continuation``), and a map made before forced pilots started cold
took the neighbour's PDF as its pilots' start, whose box decisions could then differ. This script solves chosen points of a saved sweep again alone: cold, from the Boltzmann start, by the same sweep job
(``sweep.jobs.stationary_job`` with ``standin`` 'none', which is ``run_stationary_checked`` on the point's
parameters), and compares the PI side of each: the status (a stand-in point's PI attempt status, kept in its job
meta), P(Θ > β) with its ± and the error estimate. A point agrees when the status is the same and |ΔP| is within
the sum of the two ±.

Writes OUT.json (one row per point and the counts) and prints a markdown table. Points: ``--only pi`` (default:
the points the map shows by PI, each a few seconds to two minutes), ``all`` (also the stand-in points, whose PI
attempts take minutes each), or ``--points I,J;K,L`` (indices into the sweep's (δ, ε) axes).

Command: python scripts/sweep_vs_alone.py SWEEP_DIR [--only pi|all] [--points "i,j;k,l"] [--out FILE.json]
         e.g. python scripts/sweep_vs_alone.py outputs/atlas --out outputs/atlas/alone_check.json
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np


def map_points(ds, only: str, points: str | None) -> list:
    """[(i, j)] of the sweep's (δ, ε) points to solve alone."""
    if points:
        return [tuple(int(x) for x in p.split(",")) for p in points.split(";") if p.strip()]
    meth = ds["method"].values.astype(str)
    return [(i, j) for i in range(ds.sizes["delta"]) for j in range(ds.sizes["eps"])
            if only == "all" or meth[i, j] == "PI"]


def map_side(ds, i: int, j: int) -> dict:
    """The map's PI answer at (i, j): status, P(Θ > β), its ±, the estimate; a stand-in point's PI attempt."""
    jm = json.loads(str(ds["job_meta"].values[i, j]))
    standin = str(ds["method"].values[i, j]) == "MC"
    pi = jm.get("pi") or {}
    val = lambda k: float(ds[k].values[i, j])
    return dict(status=str(pi.get("status")) if standin else str(ds["result_status"].values[i, j]),
                p=val("pi_mass_upper"), pm=(float((pi.get("metrics") or {}).get("mass_upper_error", np.nan))
                                            if standin else val("mass_upper_error")),
                estimate=val("error_estimate"), nodes=int(val("nodes")), wall_s=val("wall_s"), standin=standin)


def alone_side(params) -> dict:
    """The same point solved alone, cold, by the sweep's own job without a stand-in."""
    from taichi_gear.sweep.jobs import stationary_job
    t0 = time.perf_counter()
    r = stationary_job(params, dict(standin="none"))
    m = r["metrics"]
    return dict(status=str(r["meta"]["status"]), p=float(m["mass_upper"]), pm=float(m["mass_upper_error"]),
                estimate=float(m["error_estimate"]), nodes=int(m["nodes"]), wall_s=time.perf_counter() - t0)


def agree(a: dict, b: dict) -> dict:
    """Same status, and |ΔP| within the sum of the two ± (each side's error bound against the truth)."""
    dp = abs(a["p"] - b["p"])
    within = bool(dp <= a["pm"] + b["pm"]) if np.isfinite(a["pm"]) and np.isfinite(b["pm"]) else False
    return dict(same_status=a["status"] == b["status"], dp=dp, p_within=within,
                agrees=a["status"] == b["status"] and within)


def counts(rows: list) -> dict:
    """Points, and how many agree, have the same status, have P within the two ±."""
    return dict(points=len(rows), agree=sum(r["agrees"] for r in rows),
                same_status=sum(r["same_status"] for r in rows), p_within=sum(r["p_within"] for r in rows))


def params_of(ds, i: int, j: int):
    """The point's GearParams: the sweep's base parameters (attr base_params) with its δ and ε."""
    from taichi_gear.params import GearParams
    base = json.loads(ds.attrs["base_params"])
    return GearParams(**dict(base, delta=float(ds.delta.values[i]), eps=float(ds.eps.values[j])))


def table(rows: list) -> str:
    lines = ["| δ | ε | map status | alone status | map P ± | alone P ± | map / alone estimate | agrees |",
             "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        m, a = r["map"], r["alone"]
        lines.append(f"| {r['delta']:.3g} | {r['eps']:.3g} | {m['status']}{' (PI of an MC point)' if m['standin'] else ''}"
                     f" | {a['status']} | {m['p']:.4f} ± {m['pm']:.4f} | {a['p']:.4f} ± {a['pm']:.4f} | "
                     f"{m['estimate']:.4f} / {a['estimate']:.4f} | {'yes' if r['agrees'] else 'no'} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("sweep_dir", type=Path)
    ap.add_argument("--only", choices=("pi", "all"), default="pi")
    ap.add_argument("--points", default=None, help="'i,j;k,l': indices into the (delta, eps) axes")
    ap.add_argument("--out", type=Path, default=None, help="JSON of the rows (default SWEEP_DIR/alone_check.json)")
    a = ap.parse_args(argv)
    import xarray as xr
    ds = xr.load_dataset(a.sweep_dir / "sweep.nc")
    out = a.out or a.sweep_dir / "alone_check.json"
    rows = []
    for i, j in map_points(ds, a.only, a.points):
        m, al = map_side(ds, i, j), alone_side(params_of(ds, i, j))
        rows.append(dict(delta=float(ds.delta.values[i]), eps=float(ds.eps.values[j]), map=m, alone=al, **agree(m, al)))
        print(f"delta {rows[-1]['delta']:.3g} eps {rows[-1]['eps']:.3g}: map {m['status']} {m['p']:.4f} +- "
              f"{m['pm']:.4f}, alone {al['status']} {al['p']:.4f} +- {al['pm']:.4f} ({al['wall_s']:.0f} s): "
              f"{'agrees' if rows[-1]['agrees'] else 'DIFFERS'}", flush=True)
        out.write_text(json.dumps(dict(command=f"python scripts/sweep_vs_alone.py {a.sweep_dir} --only {a.only}"
                                       + (f" --points '{a.points}'" if a.points else ""), **counts(rows), rows=rows),
                                  indent=1))
    n = counts(rows)
    print(table(rows))
    print(f"{n['agree']} of {n['points']} points agree (same status {n['same_status']}, P within the two ± "
          f"{n['p_within']}); wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
