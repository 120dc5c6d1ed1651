#!/usr/bin/env python
"""Calibration of the time-stepping trust rules: the error estimate and the status against a true error.

What: for each case of ``CASES`` (Table 1 and points around it, ε = 0 and ε > 0, λ from 2e-5 to 1e-4, the Fig. 6,
Fig. 9 and narrow Gaussian starts, Δt 0.05 to 0.25, 20 to 100 periods) the final PDF of
  * ``taichi-gear pi`` on its defaults (``density.transient.run_pi_checked``: its own box and cells, the error
    estimate L1(p, p_coarse) against the rerun on 3/4 of the cells per axis, and the status);
  * a reference on the same box at REF_FACTOR times the cells per axis (REF_FACTOR² the nodes): the true error
    is L1(p, p_ref) with p prolonged onto the reference grid (``stencils.prolong``). At second order in the cell
    the reference's own error is about 1/REF_FACTOR² of the default's, so L1(p, p_ref) is 3/4 of the default's
    error or more;
  * Monte Carlo (``ensemble.montecarlo.run_mc``, MC_PATHS paths at Δt = MC_DT, the exact flow, its own seed):
    P(Θ > β) of the final PDF, whose difference from PI is a second, grid-free true error (± its standard error).
Each case is saved (``--out``/<case>.json) and reused, so the study resumes; ``--table`` writes ``--out``/
calibration.{json,md} (the README table): per case the status, the estimate, the true errors, the largest
negative mass over the run and that of the final PDF, and whether the status is right (ok or warning with the
true error <= tol, unreliable with it > tol).

Commands (2 cores: 20 s to 4 min per case, about 30 min for all):
    python scripts/calibrate_transient.py --out outputs/calibration [--cases a,b]
    python scripts/calibrate_transient.py --out outputs/calibration --table [--curate outputs/curated/calibration]
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

# (name, overrides of Table 1, init, periods, dt)
CASES = [
    ("table1-gauss", dict(), "gauss:0,0,2e-4,1e-3", 100, 0.05),
    ("demo", dict(lam=1e-4), "fig6", 40, 0.25),
    ("demo-dt05", dict(lam=1e-4), "fig6", 40, 0.05),
    ("lam3e-5", dict(lam=3e-5), "fig6", 40, 0.25),
    ("lam2e-5", dict(lam=2e-5), "gauss:0,0,2e-4,1e-3", 60, 0.1),
    ("fig9", dict(lam=1e-4), "fig9", 20, 0.1),
    ("eps0", dict(lam=1e-4, eps=0.0), "fig6", 40, 0.25),
    ("eps3e-4", dict(lam=1e-4, eps=3e-4, beta=4e-4), "fig6", 40, 0.25),
    ("mygear", dict(beta=1e-3, kappa=60.0, delta=1e-3, eps=2e-4, lam=5e-5), "fig6", 60, 0.25),
    ("k20", dict(lam=1e-4, kappa=20.0), "fig6", 40, 0.25),
    ("narrow", dict(lam=5e-5), "gauss:0,0,1e-4,5e-4", 60, 0.1),
    ("d1e-3", dict(lam=6e-5, delta=1e-3, eps=5e-4), "fig6", 80, 0.1),
    ("table1-fig6", dict(), "fig6", 40, 0.25),
    ("table1-dt01", dict(), "gauss:0,0,2e-4,1e-3", 40, 0.1),
    ("fig9-lam3e-5", dict(lam=3e-5), "fig9", 20, 0.1),
    ("fig9-short", dict(lam=1e-4), "fig9", 5, 0.25),
]
REF_FACTOR = 2.0      # cells per axis of the reference against the default grid
MAX_REF_NODES = 2_000_000
MC_PATHS = 200_000
MC_DT = 0.01
MC_SEED = 77


def _write(path: Path, rec: dict):
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(rec, indent=1, default=float))
    tmp.replace(path)


def _params(over):
    from taichi_gear.params import preset
    return preset("table1").replace(**over)


def _mass_upper(pdf, grid, beta):
    from taichi_gear.metrics import region_masses
    return float(region_masses(pdf, grid.theta, grid.phi, beta)["upper"])


def _neg_final(pdf):
    import numpy as np
    return float(-np.minimum(pdf, 0).sum() / np.abs(pdf).sum())


def run_case(name, over, init_text, periods, dt, out: Path):
    """The default run (always redone: it is what the rules judge), its reference and its Monte Carlo check (both
    reused from ``out``/<name>.json when there)."""
    import numpy as np
    from taichi_gear.metrics import l1_distance
    from taichi_gear.density.transient import noise_spread_cells, run_pi_checked
    from taichi_gear.density.pathint import run_pi
    from taichi_gear.stencils import prolong
    from taichi_gear.ensemble.montecarlo import run_mc
    from taichi_gear.grid import Grid
    from taichi_gear.initial import parse_init
    p = _params(over)
    init = parse_init(init_text, p)
    path = out / f"{name}.json"
    rec = json.loads(path.read_text()) if path.exists() else {}
    rec.update(name=name, params=p.to_dict(), init=init.spec, periods=periods, dt=dt)
    t0 = time.perf_counter()
    res, v = run_pi_checked(p, periods=periods, dt=dt, init=init, estimate=True, progress=False)
    g = res.meta["grid"] if "grid" in res.meta else res.meta["choice"]["grid"]
    grid = Grid(**g)
    pdf = res.arrays["pdf"]
    bk = res.meta["bookkeeping"]
    est = res.meta["error_estimate"]
    rec["default"] = dict(status=v.status, reasons=v.reasons, grid=g, l1_estimate=est["l1"],
                          max_neg_mass=bk["max_neg_mass"] / bk["mass_initial"], final_neg_mass=_neg_final(pdf),
                          mass_left=bk["mass_lost_total"] / bk["mass_initial"],
                          r_end=res.meta["diagnostics"].get("end", {}).get("r"),
                          mass_upper=_mass_upper(pdf, grid, p.beta),
                          mass_upper_err=est["metrics"].get("mass_upper"), l1_measured=est.get("l1_measured"),
                          spread_cells=noise_spread_cells(p, grid, periods), seconds=time.perf_counter() - t0)
    print(f"{name}: default {grid.n_theta}x{grid.n_phi} {v.status} estimate {est['l1']:.4f} "
          f"({rec['default']['seconds']:.0f} s)", flush=True)
    f = REF_FACTOR
    while grid.n_theta * grid.n_phi * f * f > MAX_REF_NODES:
        f -= 0.25
    rg = Grid(theta_min=grid.theta_min, theta_max=grid.theta_max, n_theta=int(round(grid.n_theta * f)),
              phi_min=grid.phi_min, phi_max=grid.phi_max, n_phi=int(round(grid.n_phi * f)))
    if "ref" not in rec:
        t0 = time.perf_counter()
        rr = run_pi(p, rg, dt=dt, periods=periods, init=init, progress=False)
        rec["ref"] = dict(grid=rg.to_dict(), factor=f, mass_upper=_mass_upper(rr.arrays["pdf"], rg, p.beta),
                          seconds=time.perf_counter() - t0)
        np.save(out / f"{name}_ref.npy", rr.arrays["pdf"])
        print(f"{name}: reference {rg.n_theta}x{rg.n_phi} ({rec['ref']['seconds']:.0f} s)", flush=True)
    ref = np.load(out / f"{name}_ref.npy")
    rec["true_l1"] = l1_distance(prolong(pdf, grid, rg), ref, rg.theta, rg.phi)["joint"]
    if "mc" not in rec:
        t0 = time.perf_counter()
        m = run_mc(p, grid, dt=MC_DT, periods=periods, paths=MC_PATHS, seed=MC_SEED, init=init, progress=False)
        pu = _mass_upper(m.arrays["pdf"], grid, p.beta)
        rec["mc"] = dict(paths=MC_PATHS, dt=MC_DT, seed=MC_SEED, mass_upper=pu,
                         se=math.sqrt(max(pu * (1 - pu), 1e-12) / MC_PATHS), status=m.status,
                         seconds=time.perf_counter() - t0)
        print(f"{name}: Monte Carlo ({rec['mc']['seconds']:.0f} s)", flush=True)
    rec["dP_mc"] = abs(rec["default"]["mass_upper"] - rec["mc"]["mass_upper"])
    _write(path, rec)
    d = rec["default"]
    print(f"{name}: status {d['status']}, estimate {d['l1_estimate']:.4f}, true L1 {rec['true_l1']:.4f}, "
          f"|dP| vs MC {rec['dP_mc']:.4f} (se {rec['mc']['se']:.4f})", flush=True)
    return rec


def right(status, true_l1, tol):
    """A status is right when it is ok/warning and the true error is within tol, or unreliable and it is not."""
    return (status == "unreliable") == (true_l1 > tol)


def table(a):
    from taichi_gear import trust
    tol = trust.DEFAULT_TOL
    recs = [json.loads((Path(a.out) / f"{n}.json").read_text()) for n, *_ in CASES
            if (Path(a.out) / f"{n}.json").exists()]
    rows = []
    for r in recs:
        d = r["default"]
        rows.append(dict(case=r["name"], grid=f"{d['grid']['n_theta']}x{d['grid']['n_phi']}", dt=r["dt"],
                         periods=r["periods"], lam=r["params"]["lam"], eps=r["params"]["eps"], status=d["status"],
                         estimate=d["l1_estimate"], true_l1=r["true_l1"], ref_factor=r["ref"]["factor"],
                         max_neg=d["max_neg_mass"], final_neg=d["final_neg_mass"], dP_mc=r["dP_mc"],
                         mc_se=r["mc"]["se"], p_upper=d["mass_upper"], right=right(d["status"], r["true_l1"], tol),
                         bound=d["l1_estimate"] >= r["true_l1"], measured=d.get("l1_measured"),
                         spread_cells=d.get("spread_cells"), reasons=d["reasons"]))
    ok_wrong = [x["case"] for x in rows if x["status"] != "unreliable" and x["true_l1"] > tol]
    false_alarm = [x["case"] for x in rows if x["status"] == "unreliable" and x["true_l1"] <= tol]
    summary = dict(tol=tol, cases=len(rows), right=sum(x["right"] for x in rows), ok_but_wrong=ok_wrong,
                   bounds=sum(x["bound"] for x in rows),
                   false_alarms=false_alarm, ref_factor=REF_FACTOR, mc_paths=MC_PATHS, mc_dt=MC_DT,
                   command="python scripts/calibrate_transient.py --out outputs/calibration --table", rows=rows)
    out = Path(a.out)
    _write(out / "calibration.json", summary)
    lines = ["| case | λ | ε | Δt | periods | grid | cells per λ√t | status | estimate | true L1 | max neg. mass "
             "| final neg. mass | P(Θ>β) | \\|ΔP\\| vs MC (se) |", "|" + "---|" * 14]
    for x in rows:
        est = f"{x['estimate']:.4f}" + (f" (6 × {x['measured']:.4f})" if x["measured"] is not None else "")
        lines.append(f"| {x['case']} | {x['lam']:g} | {x['eps']:g} | {x['dt']:g} | {x['periods']} | {x['grid']} | "
                     f"{x['spread_cells']:.2f} | {x['status']} | {est} | {x['true_l1']:.4f} | {x['max_neg']:.2g} | "
                     f"{x['final_neg']:.2g} | {x['p_upper']:.4f} | {x['dP_mc']:.4f} ({x['mc_se']:.4f}) |")
    lines.append("")
    lines.append(f"{summary['right']} of {len(rows)} statuses right at tol {tol:g} (true L1 against {REF_FACTOR:g}× "
                 f"the cells per axis); the estimate bounds the true L1 in {summary['bounds']} of {len(rows)}; "
                 f"ok or warning with a true error above tol: "
                 f"{', '.join(ok_wrong) or 'none'}; unreliable with a true error within tol: "
                 f"{', '.join(false_alarm) or 'none'}.")
    (out / "calibration.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    if a.curate:
        c = Path(a.curate)
        c.mkdir(parents=True, exist_ok=True)
        for f in ("calibration.json", "calibration.md"):
            (c / f).write_text((out / f).read_text())
        print(f"curated to {c}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="outputs/calibration")
    ap.add_argument("--cases", default=None, help="comma-separated case names (default all)")
    ap.add_argument("--table", action="store_true")
    ap.add_argument("--curate", default=None)
    a = ap.parse_args(argv)
    if a.table:
        return table(a)
    from taichi_gear import backend
    backend.init("cpu", "f64")
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    names = set(a.cases.split(",")) if a.cases else None
    unknown = (names or set()) - {c[0] for c in CASES}
    if unknown:
        raise SystemExit(f"--cases: unknown {sorted(unknown)}; allowed: {', '.join(c[0] for c in CASES)}")
    for c in CASES:
        if names is None or c[0] in names:
            run_case(*c, out=out)


if __name__ == "__main__":
    sys.exit(main())
