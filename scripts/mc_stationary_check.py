#!/usr/bin/env python
"""Independent check of a stationary PI result by a long Monte Carlo run: P(Θ > β) at phase 0 from both.

What: ``ensemble.stationary.run_mc_stationary`` (from two starts, Fig. 6 and the contact blob, that bracket the
stationary value; relax 4.5/δ periods, or MIXING_FOLDS times the PI's slowest transient −1/ln|μ₂| when longer, or
``--relax`` (shorter than that: the Monte Carlo status says so), then average the phase-0 histogram over 1.5/δ periods or
``--window``; error = spread of the path batches and of the two starts), beside the stationary PI of
``taichi-gear pi --stationary`` (``density.checked.run_stationary_checked``, its own error estimate), for one
parameter point (``--preset``, ``--set``). Writes DIR/check.json (every number) and prints the comparison:
|PI − MC| against max(0.01, 3 × MC standard error + half the spread of the starts + the PI estimate's ±).

Run time (2 cores): Table 1 (λ = 1e-5) needs ``--relax 40000`` (its slowest PI mode decays by 1/e in ~7900
periods): 2 starts × 1e4 paths × 45,000 periods at Δt = 0.05 take about 15-30 min (resumable: ``--resume``
continues from DIR/mc/<start>/checkpoint.npz), plus ~2-5 min for PI (``--pi-dir`` reuses a result).
Command:  python scripts/mc_stationary_check.py --out outputs/curated/mc_check/table1 [--preset table1]
          [--set lam=1e-5] [--paths 20000] [--dt 0.05] [--pi-dir DIR (reuse a pi --stationary result)] [--resume]
          [--mc-from CHECK_JSON (reuse the Monte Carlo of an earlier check of the same point, run only PI)]
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", required=True)
    ap.add_argument("--preset", default="table1")
    ap.add_argument("--set", action="append", default=[], metavar="NAME=VALUE")
    ap.add_argument("--paths", type=float, default=20000)
    ap.add_argument("--dt", type=float, default=0.05)
    ap.add_argument("--seed", type=int, default=11)
    ap.add_argument("--relax", type=int, default=None, help="relaxation periods (default 4.5/δ; Table 1 needs more)")
    ap.add_argument("--window", type=int, default=None, help="averaging periods (default 1.5/δ)")
    ap.add_argument("--pi-dir", default=None, help="a finished pi --stationary output (meta.json) to compare")
    ap.add_argument("--resume", action="store_true")
    ap.add_argument("--mc-from", default=None, metavar="CHECK_JSON",
                    help="reuse the Monte Carlo part of an earlier check.json (same parameters) and run only PI")
    a = ap.parse_args(argv)

    from taichi_gear import backend
    from taichi_gear.params_cli import apply_sets
    from taichi_gear.ensemble.stationary import run_mc_stationary
    from taichi_gear.params import preset
    backend.init("cpu", "f64")
    p = apply_sets(preset(a.preset), a.set)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    mc_command = None
    if a.mc_from:
        old = json.loads(Path(a.mc_from).read_text())
        if old["params"] != p.to_dict():
            raise SystemExit(f"--mc-from {a.mc_from}: its parameters differ from these; allowed: a check of the same "
                             f"point")
        s, t_mc, mc_command = old["mc"], old["mc_seconds"], old.get("mc_command", old["command"])
        mc_status = old["mc_status"]
        print(f"Monte Carlo reused from {a.mc_from} ({mc_command})")
    pi_dir = Path(a.pi_dir) if a.pi_dir else out / "pi"
    t_pi = float("nan")
    if not a.pi_dir:         # PI first: its slowest transient sets the Monte Carlo's relaxation
        from taichi_gear.density.checked import run_stationary_checked
        t1 = time.perf_counter()
        run_stationary_checked(p, out_dir=pi_dir)
        t_pi = time.perf_counter() - t1
    pm = json.loads((pi_dir / "meta.json").read_text())
    if not a.mc_from:
        t0 = time.perf_counter()
        mc = run_mc_stationary(p, paths=int(a.paths), dt=a.dt, seed=a.seed, out_dir=out / "mc", checkpoint_every=500,
                               resume=a.resume, progress=True, relax_periods=a.relax, window_periods=a.window,
                               mixing_periods=pm.get("relaxation_periods"))
        t_mc = time.perf_counter() - t0
        s, mc_status = mc.meta["stationary_mc"], str(mc.status)
        print(mc.status_line)
    import numpy as np
    from taichi_gear.metrics import region_masses
    with np.load(pi_dir / "result.npz") as z:
        pi_up = region_masses(z["pdf"], z["theta"], z["phi"], p.beta)["upper"]    # the phase-0 PDF
    # the PI error estimate of P(Θ > β) (fine vs coarse solve, of the period mean) as its ±
    pi_pm = ((pm.get("error_estimate") or {}).get("metrics") or {}).get("mass_upper", float("nan"))
    diff = pi_up - s["p_upper"]
    tol = max(0.01, 3 * s["p_upper_se"] + 0.5 * s["spread"] + (pi_pm if pi_pm == pi_pm else 0.0))
    rec = dict(params=p.to_dict(), mc=s, mc_status=mc_status, mc_seconds=t_mc, pi_p_upper=pi_up, pi_pm=pi_pm,
               pi_p_upper_period_mean=pm["metrics"]["mass_upper"],
               pi_status=pm.get("status"), pi_message=pm.get("message"), pi_seconds=t_pi, difference=diff,
               tolerance=tol, agree=bool(abs(diff) <= tol),
               command="python scripts/mc_stationary_check.py " + " ".join(sys.argv[1:] if argv is None else argv))
    if mc_command:
        rec["mc_command"] = mc_command
    (out / "check.json").write_text(json.dumps(rec, indent=2))
    print(f"P(Θ>β) at phase 0: PI {pi_up:.4f} (± {pi_pm:.4f}, {pm.get('status')}), MC {s['p_upper']:.4f} ± "
          f"{s['p_upper_bound']:.4f} ({mc_status}; starts " + ", ".join(f"{q['p_upper']:.4f} ± {q['p_upper_se']:.4f}"
                                                               for q in s["per_start"])
          + f"; {s['paths']} paths each, {s['relax_periods']} + {s['window_periods']} periods); |PI − MC| = {abs(diff):.4f} "
          f"{'<=' if rec['agree'] else '>'} {tol:.4f}: {'agree' if rec['agree'] else 'DISAGREE'}")
    return 0 if rec["agree"] else 1


if __name__ == "__main__":
    sys.exit(main())
