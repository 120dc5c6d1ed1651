"""Table 1's stationary numbers with their error estimate, confirmed by a finer solve.

Runs ``density.checked.run_stationary_checked`` on the defaults of ``taichi-gear pi --preset table1 --stationary``
(grid from ``autogrid``, coarse second solve for the ± of every metric), then one solve with ``--finer`` times the
cells per σ on the same rules and no estimate, and prints per metric the default value ± its estimate, the finer
value, and whether the finer value lies within the ±. The L1 distance of the two period-mean PDFs (the finer one
interpolated onto the default grid) is set against the default's L1 estimate.

    python scripts/table1_confirm.py [--method arnoldi|twolevel] [--finer 1.25] [--set name=value ...] [--json F]

About 15 min on 2 idle cores with Arnoldi (the default of pi --stationary), 5 min with the two-level solver.
The finer solve has ``--finer`` times the cells per σ of the default as it ended (after its refinement, when the
default was refined), on its own automatic box.
"""
from __future__ import annotations

import argparse
import json
import time
import warnings

from taichi_gear import backend
from taichi_gear.metrics import l1_distance
from taichi_gear.density.autogrid import COARSE_FACTOR, n_sigma_rule
from taichi_gear.commands.lines import METRIC_LABELS
from taichi_gear.density.checked import prolong, run_stationary_checked
from taichi_gear.grid import Grid
from taichi_gear.params import preset


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--method", choices=("arnoldi", "twolevel"), default="arnoldi")
    ap.add_argument("--finer", type=float, default=1.25, help="cells per sigma of the check / of the default")
    ap.add_argument("--set", action="append", default=[], metavar="NAME=VALUE", help="change a Table 1 parameter")
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    backend.init("cpu", "f64")
    p = preset("table1")
    for item in args.set:
        k, v = item.split("=", 1)
        p = p.replace(**{k: float(v)})
    rows = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        t = time.perf_counter()
        d = run_stationary_checked(p, method=args.method)
        wd = time.perf_counter() - t
        ns = n_sigma_rule(p.delta, d.meta["dt"])
        if d.meta["choice"].get("refined"):       # the default was refined once: 1/COARSE_FACTOR the cells per σ
            ns /= COARSE_FACTOR
        ns *= args.finer
        t = time.perf_counter()
        f = run_stationary_checked(p, method=args.method, n_sigma=ns, estimate=False, dt=d.meta["dt"],
                                   max_nodes=int(args.finer**2 * 1.05 * d.meta["grid"]["n_theta"]
                                                 * d.meta["grid"]["n_phi"]))
        wf = time.perf_counter() - t
    md, mf = d.meta, f.meta
    est = md["error_estimate"] or {}
    gd, gf = Grid.from_dict(md["grid"]), Grid.from_dict(mf["grid"])
    l1 = l1_distance(d.arrays["pdf_mean"], prolong(f.arrays["pdf_mean"], gf, gd), gd.theta, gd.phi)["joint"]
    print(f"parameters: {p.to_dict()}; method {args.method}")
    print(f"default: {gd.n_theta}x{gd.n_phi}, dt {md['dt']:g}, status {md['status']} ({md['message']}), {wd:.0f} s")
    print(f"finer:   {gf.n_theta}x{gf.n_phi} ({ns:.1f} cells per sigma), status {mf['status']}, {wf:.0f} s")
    print("| metric | default ± estimate | finer | |difference| | within ±? |\n|---|---|---|---|---|")
    for k, lab in METRIC_LABELS[:5]:
        a, b, e = md["metrics"][k], mf["metrics"][k], est.get("metrics", {}).get(k, float("nan"))
        rows[k] = dict(default=a, estimate=e, finer=b, within=bool(abs(a - b) <= e))
        print(f"| {lab} | {a:.4f} ± {e:.4f} | {b:.4f} | {abs(a - b):.4f} | {'yes' if abs(a - b) <= e else 'no'} |")
    print(f"L1 between the default and the finer period-mean PDF: {l1:.4f}; the default's L1 estimate: "
          f"{est.get('l1', float('nan')):.4f} ({'bounds it' if est.get('l1', 0) >= l1 else 'does not bound it'})")
    out = dict(params=p.to_dict(), method=args.method, default_grid=md["grid"], finer_grid=mf["grid"], metrics=rows,
               l1_default_vs_finer=l1, l1_estimate=est.get("l1"), status=md["status"], wall_default_s=wd,
               wall_finer_s=wf)
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(out, fh, indent=1)
    return out


if __name__ == "__main__":
    main()
