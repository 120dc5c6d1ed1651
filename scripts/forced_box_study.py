#!/usr/bin/env python
"""Evidence at ε > 0: the default stationary answer against a wide-box fine solve and a long Monte Carlo run.

What: for each point of ``POINTS`` (δ, ε, λ, β, κ varied around Table 1, ε/δ from 0.1 to 2, chosen where the forcing
reaches the free play and the back side), the period-mean P(Θ > β) of
  * ``pi --stationary`` on its defaults (``density.checked.run_stationary_checked``: its own box, grid, step,
    error estimate and status);
  * a wide-box fine solve: the same solver on a box that holds the whole free play and both contacts
    (``wide_box``) at ``WIDE_N_SIGMA`` cells per σ, with its own error estimate;
  * Monte Carlo (``ensemble.stationary.run_mc_stationary``, period means, two starts that bracket the stationary
    value, relaxation MIXING_FOLDS × 2/δ and window WINDOW_E_FOLDS/δ periods) at two steps Δt = 0.1 and 0.05: their
    difference measures the step bias of the Monte Carlo scheme (first order in Δt, so the bias left at 0.05 is
    about that difference), and the reference is the Δt = 0.05 run with ± its own bound plus |difference|. The run is compared with the slowest PI transient (``relaxation_periods``
    of the wide solve): a relaxation shorter than MIXING_FOLDS of them is said in the table ("short").

Each part is saved per point (``--out``/<point>/{default,wide,mc_dt*}.json) and reused when it exists, so the study
resumes where it stopped; ``--redo default`` recomputes the default answers only (after a change of the method).
``--table`` writes ``--out``/study.json and study.md (the README table) from the saved parts.

Commands (2 cores: PI parts ~1-3 min per point, Monte Carlo ~2-6 min per point at 3000 paths):
    python scripts/forced_box_study.py --out outputs/forced_study [--parts default,wide,mc] [--points a,b]
    python scripts/forced_box_study.py --out outputs/forced_study --table [--curate outputs/curated/forced_study]
    python scripts/forced_box_study.py --drain e05 [--periods 40000 --paths 2000]   # ~3 min
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path

# (name, overrides of Table 1): ε/δ from 0.1 to 2; β, κ, λ varied; 'res' near the main resonance ω ≈ 2π
POINTS = [
    ("issue", dict(delta=7e-4, lam=3e-5, eps=2.5e-4)),
    ("e01", dict(delta=1e-3, lam=3e-5, eps=1e-4)),
    ("e05", dict(delta=1e-3, lam=3e-5, eps=5e-4)),
    ("e10", dict(delta=1e-3, lam=3e-5, eps=1e-3)),
    ("e20", dict(delta=1e-3, lam=4e-5, eps=2e-3)),
    ("b4k80", dict(delta=1.5e-3, lam=5e-5, eps=1.5e-3, beta=4e-4, kappa=80.0)),
    ("b8k150", dict(delta=2e-3, lam=6e-5, eps=1e-3, beta=8e-4, kappa=150.0)),
    ("b5e15", dict(delta=2e-3, lam=6e-5, eps=3e-3, beta=5e-4)),
    ("k200", dict(delta=1e-3, lam=2e-5, eps=8e-4, beta=4e-4, kappa=200.0)),
    ("k60", dict(delta=3e-3, lam=1e-4, eps=1.5e-3, kappa=60.0)),
    ("k40", dict(delta=1.2e-3, lam=5e-5, eps=2.4e-3, beta=7e-4, kappa=40.0)),
    ("res", dict(delta=8e-4, lam=2.5e-5, eps=4e-4, kappa=20.0)),
]
WIDE_N_SIGMA = 16.0      # cells per σ of the wide-box reference solve
WIDE_MAX_NODES = 400_000
WIDE_CONTACT_SIGMAS = 8.0   # the wide box: ±β plus this many σΘ and the linear forced response beyond each contact
WIDE_PHI_FACTOR = 1.5       # ... and Φ to this many times the default box's Φ half-width
MC_PATHS = 3000
MC_DTS = (0.1, 0.05)
MIXING_FOLDS = 5.0       # Monte Carlo relaxation: this many of the slowest transient, at least 2/δ (the phase transients
#                          of the lightly damped oscillator decay at δ/2; the starts of 'issue' still differed by 0.07
#                          after 4.5/δ periods); a wide PI solve whose slowest transient is longer says 'short'


def wide_box(p):
    """A box that holds the whole free play, both contacts and the forced excursions (the reference's box)."""
    from taichi_gear.density import autogrid
    st, sp = autogrid.stationary_sigmas(p)
    (lo, hi), (plo, phi), _ = autogrid.stationary_box(p)
    ath, _ = autogrid._forced_amplitudes(p)
    m = WIDE_CONTACT_SIGMAS * st + 3.0 * ath + p.contact_offset
    return (min(lo, -p.beta - m), max(hi, p.beta + m)), (-WIDE_PHI_FACTOR * phi, WIDE_PHI_FACTOR * phi)


def mc_grid(p, shape=(400, 200)):
    """Monte Carlo histogram grid on the wide box, Θ = β on a cell edge."""
    from taichi_gear.grid import Grid
    (lo, hi), (plo, phi) = wide_box(p)
    h = (hi - lo) / shape[0]
    below = math.ceil((p.beta - lo) / h)
    tmin = p.beta - below * h
    n = below + math.ceil((hi - p.beta) / h)
    return Grid(theta_min=tmin, theta_max=tmin + n * h, n_theta=n, phi_min=plo, phi_max=phi, n_phi=shape[1])


def _write(path: Path, rec: dict):
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps(rec, indent=2, default=float))
    os.replace(tmp, path)


def _pi_record(r, seconds):
    m = r.meta
    est = m.get("error_estimate") or {}
    g = m["grid"]
    return dict(p_upper=m["metrics"]["mass_upper"], pm=(est.get("metrics") or {}).get("mass_upper"),
                p_lower=m["metrics"]["mass_lower"], l1=est.get("l1"), box_term=est.get("box"),
                status=m["status"], message=m["message"], grid=[g["n_theta"], g["n_phi"]],
                theta=[g["theta_min"], g["theta_max"]], phi=[g["phi_min"], g["phi_max"]],
                relaxation_periods=m.get("relaxation_periods"), seconds=seconds)


def run_default(p):
    from taichi_gear.density.checked import run_stationary_checked
    t0 = time.perf_counter()
    r = run_stationary_checked(p)
    return _pi_record(r, time.perf_counter() - t0)


def run_wide(p):
    from taichi_gear.density.checked import run_stationary_checked
    tr, pr = wide_box(p)
    t0 = time.perf_counter()
    r = run_stationary_checked(p, theta_range=tr, phi_range=pr, n_sigma=WIDE_N_SIGMA, max_nodes=WIDE_MAX_NODES)
    return _pi_record(r, time.perf_counter() - t0)


def run_mc(p, dt, out):
    from taichi_gear.ensemble.stationary import run_mc_stationary
    t0 = time.perf_counter()
    relax = math.ceil(MIXING_FOLDS * 2.0 / p.delta)
    r = run_mc_stationary(p, paths=MC_PATHS, dt=dt, seed=11, period_mean=True, grid=mc_grid(p), progress=False,
                          relax_periods=relax,
                          out_dir=out, checkpoint_every=500, resume=(out / "0").exists())
    s = r.meta["stationary_mc"]
    return dict(p_upper=s["p_upper"], se=s["p_upper_se"], spread=s["spread"], bound=s["p_upper_bound"],
                status=s["status"], reason=s["reason"], relax_periods=s["relax_periods"],
                window_periods=s["window_periods"], outside=s["outside"], paths=s["paths"], dt=dt,
                seconds=time.perf_counter() - t0)


def compute(a):
    from taichi_gear import backend
    from taichi_gear.params import GearParams
    backend.init("cpu", "f64")
    out = Path(a.out)
    parts = a.parts.split(",")
    chosen = [q for q in POINTS if not a.points or q[0] in a.points.split(",")]
    for name, over in chosen:
        p = GearParams().replace(**over)
        d = out / name
        d.mkdir(parents=True, exist_ok=True)
        _write(d / "params.json", p.to_dict())
        jobs = []
        if "default" in parts:
            jobs.append(("default", lambda: run_default(p)))
        if "wide" in parts:
            jobs.append(("wide", lambda: run_wide(p)))
        if "mc" in parts:
            for dt in MC_DTS:
                jobs.append((f"mc_dt{dt:g}", lambda dt=dt: run_mc(p, dt, d / f"mc_state_dt{dt:g}")))
        for tag, job in jobs:
            f = d / f"{tag}.json"
            if f.exists() and tag not in a.redo.split(","):
                continue
            print(f"{name}: {tag} ...", flush=True)
            rec = job()
            _write(f, rec)
            print(f"{name}: {tag}: P(theta > beta) {rec['p_upper']:.4f} ({rec['status']}, {rec['seconds']:.0f} s)",
                  flush=True)


def _load(d: Path, tag):
    f = d / f"{tag}.json"
    return json.loads(f.read_text()) if f.exists() else None


def table(a):
    out = Path(a.out)
    rows = []
    for name, over in POINTS:
        d = out / name
        de, wi = _load(d, "default"), _load(d, "wide")
        mcs = [_load(d, f"mc_dt{dt:g}") for dt in MC_DTS]
        if de is None or wi is None or None in mcs:
            continue
        coarse, fine = mcs
        # the step bias of the finer run is about the pair's difference (first order in Δt): it adds to its ±
        bias = fine["p_upper"] - coarse["p_upper"]
        bias_se = math.hypot(fine["se"], coarse["se"])
        ref, ref_err = fine["p_upper"], fine["bound"] + abs(bias)
        short = fine["relax_periods"] < MIXING_FOLDS * float(wi.get("relaxation_periods") or 0.0)
        err_wide, err_mc = de["p_upper"] - wi["p_upper"], de["p_upper"] - ref
        pm = de["pm"] if de["pm"] is not None else float("nan")
        within = abs(err_wide) <= 2 * pm and abs(err_mc) <= 2 * pm + ref_err
        rows.append(dict(point=name, params=over, eps_over_delta=over["eps"] / over["delta"], default=de, wide=wi,
                         mc=dict(dt_pair=mcs, reference=ref, error=ref_err, step_bias=bias, step_bias_se=bias_se,
                                 short=short),
                         err_wide=err_wide, err_mc=err_mc, ok_within_2pm=(de["status"] != "ok") or within))
    if not rows:
        raise SystemExit(f"no complete point under {out}: run the parts first")
    lines = ["| point | ε/δ | default P(Θ>β) ± (status) | grid, s | wide box | MC Δt 0.05 ± | step bias 0.1→0.05 | "
             "default − wide | default − MC | ok within 2± |", "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        de, wi, mc = r["default"], r["wide"], r["mc"]
        f = mc["dt_pair"][1]
        lines.append(
            f"| {r['point']} | {r['eps_over_delta']:.2g} | {de['p_upper']:.4f} ± {de['pm'] or float('nan'):.4f} "
            f"({de['status']}) | {de['grid'][0]}x{de['grid'][1]}, {de['seconds']:.0f} | {wi['p_upper']:.4f} ± "
            f"{wi['pm'] or float('nan'):.4f} ({wi['status']}) | {mc['reference']:.4f} ± {mc['error']:.4f} ({f['status']}"
            f"{', short' if mc['short'] else ''}) | {mc['step_bias']:+.4f} ± {mc['step_bias_se']:.4f} | "
            f"{r['err_wide']:+.4f} | {r['err_mc']:+.4f} | "
            f"{'yes' if r['ok_within_2pm'] else 'NO'} |")
    n_ok = sum(r["default"]["status"] == "ok" for r in rows)
    bad = [r["point"] for r in rows if not r["ok_within_2pm"]]
    lines.append("")
    apart = [f"{r['point']} ({r['mc']['dt_pair'][1]['spread']:.3f} after {r['mc']['dt_pair'][1]['relax_periods']}"
             f" periods)" for r in rows if r["mc"]["dt_pair"][1]["status"] == "unreliable"]
    if apart:
        lines.append("Monte Carlo unreliable where its two starts still differ, the start in the free play keeping "
                     "paths on large coexisting orbits: " + ", ".join(apart) + ".")
        lines.append("")
    lines.append(f"{len(rows)} points, {n_ok} ok on defaults; ok answers off the wide box by more than twice their ± "
                 f"(or off the Monte Carlo by more than that plus its ±): "
                 f"{', '.join(bad) if bad else 'none'}. Regenerate: `python scripts/forced_box_study.py --out "
                 f"{a.out}` then `--table`.")
    text = "\n".join(lines) + "\n"
    _write(out / "study.json", dict(rows=rows, command="python scripts/forced_box_study.py --out " + a.out))
    (out / "study.md").write_text(text)
    if a.curate:
        c = Path(a.curate)
        c.mkdir(parents=True, exist_ok=True)
        _write(c / "study.json", dict(rows=rows, command="python scripts/forced_box_study.py --out " + a.out))
        (c / "study.md").write_text(text)
    print(text)
    return 1 if bad else 0


def drain(a):
    """One Monte Carlo run of a point from the Fig. 6 start, P(Θ > β) at phase 0 every DRAIN_EVERY periods: how long
    paths stay on the large coexisting orbits (the mixing time the two-start check needs)."""
    from taichi_gear import backend
    from taichi_gear.ensemble.montecarlo import run_mc
    from taichi_gear.params import GearParams
    backend.init("cpu", "f64")
    p = GearParams().replace(**dict(POINTS)[a.drain])
    g = mc_grid(p)
    times = list(range(0, a.periods + 1, DRAIN_EVERY))
    r = run_mc(p, g, dt=0.1, periods=a.periods, paths=a.paths, seed=5, init="fig6", snapshot_times=times,
               progress=False)
    for t, s in zip(r.arrays["snapshot_times"], r.arrays["snapshots"]):
        print(f"{a.drain}: t = {t:7.0f}  P(theta > beta) at phase 0 = {s[g.theta > p.beta].sum() * g.cell_area:.3f}")
    print(r.message)
    return 0


DRAIN_EVERY = 2500


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="outputs/forced_study")
    ap.add_argument("--parts", default="default,wide,mc")
    ap.add_argument("--points", default="")
    ap.add_argument("--redo", default="", help="parts to recompute even when saved (e.g. 'default')")
    ap.add_argument("--table", action="store_true")
    ap.add_argument("--curate", default=None)
    ap.add_argument("--drain", default=None, metavar="POINT", help="one Monte Carlo run from the Fig. 6 start")
    ap.add_argument("--periods", type=int, default=40000, help="--drain: periods (default 40000)")
    ap.add_argument("--paths", type=int, default=2000, help="--drain: paths (default 2000)")
    a = ap.parse_args(argv)
    if a.drain:
        return drain(a)
    if a.table:
        return table(a)
    compute(a)
    return 0


if __name__ == "__main__":
    sys.exit(main())
