#!/usr/bin/env python
"""Microbenchmark of the exact crossing solver ``flow_exact_events``: today's code against the frozen copy of
commit 9ea5ec3 (``scripts/baselines/flow_*_9ea5ec3.py``, the solver before issue 12), in the same process.

What: the Taichi ``flow_events_kernel`` (CPU, all threads) of both versions on

* (a) crossing steps: states of a Table 1 Monte Carlo ensemble (Fig. 6 start, Δt = 0.01, λ = 1e-5) at the
  steps where the exact step crosses Θ = ±β (what the tabulated MC stepper hands to the crossing solver);
* (b) non-crossing steps of the same ensemble (the certificate path);
* (c) the PI's long steps: the nodes of the 256x128 PI grid, Δt = +0.25 and −0.25;

and prints ns per state and the ratio old/new. Then the equality check of the two versions: max |ΔΘ|/β,
max |ΔΦ| / max(|Φ|, V) (V = 3e-3, the contact speed scale) and the number of differing entry counts, kernel
(new vs old) and numpy twin (new vs old), on the crossing-rich states: (a), (c), Δt = 1.0 and grazing starts
on Θ = ±β with |Φ| in 1e-12 .. 1e-6 (``--check-only`` skips the timings).

Run time: about 1 min on 2 shared CPU cores with the defaults (``--paths 50000``: ~40 s; ``--quick`` ~15 s).
Command:  python scripts/bench_crossing.py [--paths N] [--repeats R] [--check-only] [--skip-twin] [--quick]
"""
from __future__ import annotations

import argparse
import importlib.util
import math
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
BASELINES = ROOT / "scripts" / "baselines"      # the frozen 9ea5ec3 copies: timing baselines, not product code
V = 3e-3


def load_legacy(kind):
    """The frozen module scripts/baselines/flow_<kind>_9ea5ec3.py (kind: 'kernels' or 'reference')."""
    name = f"flow_{kind}_9ea5ec3"
    spec = importlib.util.spec_from_file_location(name, BASELINES / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def run_kernel(mod, th, ph, t0, dt, p):
    """(Θ, Φ, n_plus, n_minus) of ``mod.flow_events_kernel`` on copies of th, ph."""
    x = np.ascontiguousarray(th, dtype=np.float64).copy()
    y = np.ascontiguousarray(ph, dtype=np.float64).copy()
    a = np.zeros(x.size, dtype=np.int32)
    b = np.zeros(x.size, dtype=np.int32)
    mod.flow_events_kernel(x, y, a, b, t0, dt, *p.kernel_args)
    return x, y, a.astype(np.int64), b.astype(np.int64)


def crossing_groups(kf, p, n_paths, dt=0.01, burn=100, keep=20, seed=3):
    """Monte Carlo ensemble (exact steps + noise λ√Δt Z) from the Fig. 6 start; after ``burn`` steps, for
    ``keep`` steps: [(t0, Θ, Φ crossing, Θ, Φ not crossing)] of the states at step start."""
    from taichi_gear.initial import default_init
    rng = np.random.default_rng(seed)
    th, ph = default_init(p).sample(n_paths, rng)
    sq = p.lam * math.sqrt(dt)
    out = []
    for s in range(burn + keep):
        t0 = s * dt
        x, y, a, b = run_kernel(kf, th, ph, t0, dt, p)
        if s >= burn:
            r0 = np.sign(th - np.clip(th, -p.beta, p.beta))
            r1 = np.sign(x - np.clip(x, -p.beta, p.beta))
            cr = (a + b > 0) | (r0 != r1)
            out.append((t0, th[cr], ph[cr], th[~cr], ph[~cr]))
        th, ph = x, y + sq * rng.standard_normal(n_paths)
    return out


def grazing_states(p, n, rng, lo=-10, hi=-6):
    """Grazing starts: half on Θ = ±β with |Φ| log-uniform in 10^lo .. 10^hi (both signs), half just inside
    contact (Θ = ±(β + 10^-14 .. 10^-6)) nearly at rest (Φ ~ N(0, 1e-6)). Below |Φ| ~ 1e-10 a start on ±β
    moving in makes an excursion shallower than Φ²/(2Φ') ~ 1e-18 ≈ 1e-15 β: below the round-off of the gap."""
    m = n // 2
    th_b = rng.choice([-1.0, 1.0], m) * p.beta
    ph_b = rng.choice([-1.0, 1.0], m) * 10.0 ** rng.uniform(lo, hi, m)
    th_c = rng.choice([-1.0, 1.0], n - m) * (p.beta + 10.0 ** rng.uniform(-14, -6, n - m))
    ph_c = rng.normal(0.0, 1e-6, n - m)
    return np.concatenate([th_b, th_c]), np.concatenate([ph_b, ph_c])


def timeit(fn, repeats):
    best = math.inf
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t)
    return best


def compare(name, new, old, p):
    """Print max |ΔΘ|/β, max |ΔΦ| / max(|Φ|, V), count differences; return (dth, dph, ndiff)."""
    dth = float(np.nanmax(np.abs(new[0] - old[0])) / p.beta) if new[0].size else 0.0
    dph = float(np.nanmax(np.abs(new[1] - old[1]) / np.maximum(np.abs(old[1]), V))) if new[0].size else 0.0
    nan_diff = int(np.sum(np.isnan(new[0]) != np.isnan(old[0])))
    nd = int(np.sum((new[2] != old[2]) | (new[3] != old[3])))
    ent = int(np.sum(old[2] + old[3]))
    print(f"  {name:<34s} n={new[0].size:7d} entries={ent:7d}  max|dTheta|/beta {dth:.1e}  "
          f"max|dPhi|/max(|Phi|,V) {dph:.1e}  count diffs {nd}  NaN diffs {nan_diff}")
    return dth, dph, nd + nan_diff


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--paths", type=int, default=200_000)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--check-only", action="store_true")
    ap.add_argument("--skip-twin", action="store_true", help="no numpy-twin comparison (it takes ~20 s)")
    ap.add_argument("--quick", action="store_true", help="smoke run: 4000 paths, 1 repeat, small checks (~15 s)")
    a = ap.parse_args(argv)
    big = not a.quick
    if a.quick:
        a.paths, a.repeats = 4000, 1

    from taichi_gear import backend
    from taichi_gear.grid import default_grid
    from taichi_gear.kernels import flow as kf_new
    from taichi_gear.params import preset
    from taichi_gear.reference import flow as rf_new

    info = backend.init("cpu", "f64")
    kf_old = load_legacy("kernels")
    p = preset("table1")
    t_gen = time.perf_counter()
    groups = crossing_groups(kf_new, p, a.paths, keep=20 if big else 5)
    n_cross = sum(g[1].size for g in groups)
    n_free = sum(g[3].size for g in groups)
    print(f"bench_crossing: Table 1, arch={info['arch']}; MC ensemble of {a.paths} paths, Δt = 0.01, "
          f"steps 100..{99 + len(groups)}: "
          f"{n_cross} crossing and {n_free} non-crossing step starts ({time.perf_counter() - t_gen:.1f} s)")
    g = default_grid(p, (256, 128))
    TH, PH = np.meshgrid(g.theta, g.phi, indexing="ij")
    TH, PH = TH.ravel(), PH.ravel()
    for mod in (kf_new, kf_old):                                   # compile outside the timings
        run_kernel(mod, TH[:10], PH[:10], 0.3, 0.01, p)

    if not a.check_only:
        one = (np.zeros(1), np.zeros(1))
        launch = min(timeit(lambda: run_kernel(kf_new, *one, 0.3, 0.01, p), 20),
                     timeit(lambda: run_kernel(kf_old, *one, 0.3, 0.01, p), 20))
        print("  timings: best of %d interleaved runs, ns per state (wall, all threads; crossing groups tiled to "
              ">= 65536 states; the launch overhead %.0f us per call, measured on one state, subtracted)"
              % (a.repeats, launch * 1e6))
        def tile(x, n=65536 if big else 4096):                                       # amortise the kernel launch (Python side)
            return np.tile(x, max(1, -(-n // max(x.size, 1))))

        cases = [("(a) crossing steps, dt=0.01", [(t0, tile(x), tile(y), 0.01) for t0, x, y, _, _ in groups]),
                 ("(b) non-crossing steps, dt=0.01", [(t0, x, y, 0.01) for t0, _, _, x, y in groups[:4]]),
                 ("(c) PI grid 256x128, dt=+0.25", [(0.37, TH, PH, 0.25)]),
                 ("(c) PI grid 256x128, dt=-0.25", [(0.37, TH, PH, -0.25)])]
        for name, work in cases:
            n = sum(w[1].size for w in work)
            ts = {"old": math.inf, "new": math.inf}
            over = launch * len(work)
            for _ in range(a.repeats):                             # interleaved: both see the same machine load
                for label, mod in (("old", kf_old), ("new", kf_new)):
                    ts[label] = min(ts[label], timeit(lambda: [run_kernel(mod, x, y, t0, dt, p)
                                                               for t0, x, y, dt in work], 1))
            to, tn = ts["old"] - over, ts["new"] - over
            print(f"  {name:<34s} n={n:7d}  old {to / n * 1e9:7.1f} ns  new {tn / n * 1e9:7.1f} ns  "
                  f"old/new {to / tn:.2f}x  (without subtracting the launch: {ts['old'] / ts['new']:.2f}x)")

    print("  equality, new vs old (kernel):")
    rng = np.random.default_rng(7)
    gth, gph = grazing_states(p, 20000 if big else 2000, rng)
    sth, sph = grazing_states(p, 4000 if big else 1000, rng, -13, -10)
    checks = [("MC crossing steps, dt=0.01", [(t0, x, y, 0.01) for t0, x, y, _, _ in groups])]
    for dt in (0.25, -0.25, 1.0):
        checks.append((f"PI grid, dt={dt:+g}", [(0.37, TH, PH, dt)]))
    for dt in (0.01, 0.25, -0.25, 1.0):
        checks.append((f"grazing on/near ±beta, dt={dt:+g}", [(0.81, gth, gph, dt)]))
    n_main = len(checks)
    for dt in (0.01, -0.25):
        checks.append((f"sub-round-off graze, dt={dt:+g}", [(0.81, sth, sph, dt)]))
    worst = [0.0, 0.0, 0]
    total = 0
    rf_old = load_legacy("reference")
    for j, (name, work) in enumerate(checks):
        if j == n_main:
            print(f"  kernel: {total} states, worst max|dTheta|/beta {worst[0]:.1e}, max|dPhi| rel {worst[1]:.1e}, "
                  f"{worst[2]} differing counts")
            print("  sub-round-off grazes (on ±beta, |Phi0| 1e-13 .. 1e-10: excursion depth < round-off of the gap; "
                  "the old kernel and the old twin disagree there too):")
        new = [np.concatenate(z) for z in zip(*[run_kernel(kf_new, x, y, t0, dt, p) for t0, x, y, dt in work])]
        old = [np.concatenate(z) for z in zip(*[run_kernel(kf_old, x, y, t0, dt, p) for t0, x, y, dt in work])]
        r = compare(name, new, old, p)
        if j < n_main:
            worst = [max(worst[0], r[0]), max(worst[1], r[1]), worst[2] + r[2]]
            total += new[0].size
        if name.startswith(("grazing", "sub-round-off")):         # count noise baseline: old kernel vs old twin
            t0, x, y, dt = work[0]
            ot = rf_old.flow_exact_events(x, y, t0, dt, p)
            nd_old = int(np.sum((ot[2] != old[2]) | (ot[3] != old[3])))
            nd_new = int(np.sum((ot[2] != new[2]) | (ot[3] != new[3])))
            print(f"    counts vs the old numpy twin (the spec): old kernel {nd_old} differ, "
                  f"new kernel {nd_new} differ")
    if not a.skip_twin:
        print("  equality, new vs old (numpy twin) and new twin vs new kernel, on a subsample:")
        for name, work in checks:
            t0, x, y, dt = work[0] if len(work) == 1 else (work[0][0], work[0][1], work[0][2], work[0][3])
            x, y = x[:20000 if big else 2000], y[:20000 if big else 2000]
            new = rf_new.flow_exact_events(x, y, t0, dt, p)
            old = rf_old.flow_exact_events(x, y, t0, dt, p)
            compare("twin " + name, new, old, p)
            compare("twin vs kernel " + name, new, run_kernel(kf_new, x, y, t0, dt, p), p)
    return 0


if __name__ == "__main__":
    sys.exit(main())
