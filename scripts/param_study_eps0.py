"""The defaults of ``taichi-gear pi --stationary`` across the ε = 0 parameter space, against the exact PDF.

For ε = 0 the stationary PDF is known exactly, p ∝ exp(−(2δ/λ²)(Φ²/2 + V(Θ))) (``model.exact_stationary_pdf``).
Each point runs ``checked.run_stationary_checked`` with every default (box, cells and Δt from ``autogrid``, the
coarse second solve for the error estimate, the status of ``trust.assess``) and prints the chosen grid and Δt, the
L1 error of the period-mean PDF against the exact one (both normalised on the grid), the error estimate, whether
the estimate bounds the true error, the status and the wall time.

Points: POINTS_FULL points of a Halton sequence in (log δ, log λ, β, κ) over δ 1e-4..3e-2, λ 1e-5..1e-3,
β 3e-4..1e-3, κ 50..300 (deterministic). ``--table1``: the two Table 1 points at ε = 0 (λ = 1e-4, 1e-5). ``--quick``: QUICK points at large δ (fast relaxation) on small grids
(``--n-sigma 6``) — the smoke test of the suite, about a minute on 2 cores. ``--max-points`` and ``--budget-s``
stop early (the points are run cheapest first: relaxation time 1/δ times nodes), and the table says how many ran.

    python scripts/param_study_eps0.py [--quick | --table1] [--skip N] [--max-points N] [--budget-s S]
                                       [--method arnoldi|twolevel] [--json OUT.json]
"""
from __future__ import annotations

import argparse
import json
import time
import warnings


from taichi_gear import backend
from taichi_gear.metrics import l1_distance
from taichi_gear.density.autogrid import stationary_choice
from taichi_gear.density.checked import run_stationary_checked
from taichi_gear.model import exact_stationary_pdf
from taichi_gear.params import GearParams

POINTS_FULL = 24
RANGES = dict(delta=(1e-4, 3e-2, "log"), lam=(1e-5, 1e-3, "log"), beta=(3e-4, 1e-3, "lin"), kappa=(50.0, 300.0, "lin"))
QUICK = [dict(delta=3e-2, lam=1e-3, beta=6e-4, kappa=110.0), dict(delta=1e-2, lam=3e-4, beta=4e-4, kappa=200.0)]
QUICK_N_SIGMA = 6.0
# --table1: Table 1 at eps = 0 with the paper's two larger noise levels (what `taichi-gear pi --preset table1
# --set eps=0 --set lam=... --stationary` computes; about 3 and 6 min on 2 idle cores)
TABLE1 = [dict(delta=3e-4, lam=1e-4, beta=6e-4, kappa=110.0), dict(delta=3e-4, lam=1e-5, beta=6e-4, kappa=110.0)]


def _halton(i, base):
    f, r = 1.0, 0.0
    while i > 0:
        f /= base
        r += f * (i % base)
        i //= base
    return r


def points(n=POINTS_FULL):
    """n deterministic points (Halton bases 2, 3, 5, 7) over RANGES, ε = 0."""
    out = []
    for i in range(1, n + 1):
        d = {}
        for (name, (lo, hi, kind)), b in zip(RANGES.items(), (2, 3, 5, 7)):
            u = _halton(i, b)
            d[name] = float(lo * (hi / lo) ** u if kind == "log" else lo + (hi - lo) * u)
        out.append(d)
    return out


def cost_key(kw):
    """Relative cost: relaxation time 1/δ (Arnoldi applications) times nodes of the default grid."""
    p = GearParams(eps=0.0, **kw)
    g = stationary_choice(p).grid
    return g.n_theta * g.n_phi / kw["delta"]


def run_point(kw, n_sigma=None, max_nodes=None, tol=None, method=None):
    """One point on the defaults; returns a row dict (true L1 of the period mean and of phase 0, estimate, status)."""
    p = GearParams(eps=0.0, **kw)
    opts = {}
    if n_sigma is not None:
        opts["n_sigma"] = n_sigma
    if max_nodes is not None:
        opts["max_nodes"] = max_nodes
    if tol is not None:
        opts["tol"] = tol
    if method is not None:
        opts["method"] = method
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r = run_stationary_checked(p, **opts)
    wall = time.perf_counter() - t0
    a, m = r.arrays, r.meta
    th, ph = a["theta"], a["phi"]
    ex = exact_stationary_pdf(th, ph, p)
    l1 = l1_distance(a["pdf_mean"], ex, th, ph)["joint"]
    est = (m.get("error_estimate") or {}).get("l1", float("nan"))
    g = m["grid"]
    return dict(params=kw, grid=f"{g['n_theta']}x{g['n_phi']}", dt=m["dt"],
                cells_per_sigma=[m["choice"].get("cells_per_sigma_theta"), m["choice"].get("cells_per_sigma_phi")],
                l1=l1, estimate=est, bounded=bool(est >= l1), status=m["status"], message=m["message"], wall_s=wall,
                mass_upper=m["metrics"]["mass_upper"], method=m.get("method"),
                estimate_parts={k: (m.get("error_estimate") or {}).get(k) for k in ("l1_resolution", "splitting",
                                                                                    "solver", "diffusion")},
                r=m["diagnostics"].get("r"))


def table(rows):
    head = ("| δ | λ | β | κ | grid | Δt | cells/σ (Θ, Φ) | L1 vs exact | estimate | bounds? | status | time (s) |\n"
            "|---|---|---|---|---|---|---|---|---|---|---|---|")
    lines = [head]
    for r in rows:
        k = r["params"]
        c = r["cells_per_sigma"]
        lines.append(f"| {k['delta']:.2g} | {k['lam']:.2g} | {k['beta']:.2g} | {k['kappa']:.0f} | {r['grid']} | {r['dt']:g} | "
                     f"{c[0]:.1f}, {c[1]:.1f} | {r['l1']:.4f} | {r['estimate']:.4f} | {'yes' if r['bounded'] else 'no'} | "
                     f"{r['status']} | {r['wall_s']:.0f} |")
    return "\n".join(lines)


def summary(rows, tol=0.02):
    n = len(rows)
    ok = [r for r in rows if r["status"] == "ok"]
    bad_ok = [r for r in ok if r["l1"] > tol]
    unrel = [r for r in rows if r["status"] == "unreliable"]
    bounded = sum(r["bounded"] for r in rows)
    return (f"{n} points: {len(ok)} ok, {n - len(ok) - len(unrel)} warning, {len(unrel)} unreliable; "
            f"ok with L1 > {tol:g}: {len(bad_ok)}; the estimate bounds the true L1 in {bounded} of {n}; "
            f"max L1 of ok/warning points {max([r['l1'] for r in rows if r['status'] != 'unreliable'] or [float('nan')]):.4f}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help=f"{len(QUICK)} cheap points, {QUICK_N_SIGMA:g} cells per sigma")
    ap.add_argument("--table1", action="store_true", help="the Table 1 points at eps = 0, lam = 1e-4 and 1e-5")
    ap.add_argument("--points", type=int, default=POINTS_FULL, help=f"points of the Halton design (default {POINTS_FULL})")
    ap.add_argument("--max-points", type=int, default=None, help="run at most this many (cheapest first)")
    ap.add_argument("--skip", type=int, default=0, help="leave out the SKIP cheapest points (continue an earlier run)")
    ap.add_argument("--method", choices=("arnoldi", "twolevel"), default=None,
                    help="eigen-solver (default: that of pi --stationary)")
    ap.add_argument("--budget-s", type=float, default=None, help="stop starting new points after this many seconds")
    ap.add_argument("--json", default=None, help="write the rows here")
    ap.add_argument("--arch", default=None)
    args = ap.parse_args(argv)
    backend.init(args.arch or "cpu", "f64")
    pts = QUICK if args.quick else TABLE1 if args.table1 else sorted(points(args.points), key=cost_key)
    pts = pts[args.skip:]
    if args.max_points:
        pts = pts[:args.max_points]
    rows = []
    t0 = time.perf_counter()
    for i, kw in enumerate(pts):
        if args.budget_s is not None and time.perf_counter() - t0 > args.budget_s:
            print(f"budget of {args.budget_s:g} s spent: {len(rows)} of {len(pts)} points run", flush=True)
            break
        r = run_point(kw, n_sigma=QUICK_N_SIGMA if args.quick else None, method=args.method)
        rows.append(r)
        k = r["params"]
        print(f"[{i + 1}/{len(pts)}] delta={k['delta']:.3g} lam={k['lam']:.3g} beta={k['beta']:.3g} kappa={k['kappa']:.0f}: "
              f"{r['grid']} dt {r['dt']:g}, L1 {r['l1']:.4f}, estimate {r['estimate']:.4f}, {r['status']}, "
              f"{r['wall_s']:.0f} s", flush=True)
        if args.json:
            with open(args.json, "w") as f:
                json.dump(rows, f, indent=1)
    print(table(rows))
    print(summary(rows))
    return rows


if __name__ == "__main__":
    main()
