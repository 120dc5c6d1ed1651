#!/usr/bin/env python
"""The mixing time of the period map (PI: −1/ln|μ₂|) against the decay seen in a Monte Carlo ensemble.

What: at each point, the stationary PI solve with ``mixing=True`` (``density.checked.run_stationary_checked``;
``density.physics``: the second eigenvalue μ₂ of the one-period operator by a deflated Arnoldi, the mixing time
T = −1/ln|μ₂| in periods). Then Monte Carlo (``ensemble.montecarlo.run_mc``, exact-flow table stepper, Δt = 0.05)
from the two starts of ``mc --stationary`` on opposite sides (the Fig. 6 start in the free play, the contact blob):
P(Θ > β) and E[Θ] at phase 0 every ``--every`` periods from each. The difference D(t) of the two starts' values has
no stationary part: every mode but the slowest has died out after a few of its own times, so ln|D(t)| falls by 1/T per period.
The script fits that slope over the stretch where |D| is above NOISE_Z standard errors (binomial, both starts) and
after SKIP_FOLDS mixing times of PI's T, and prints T_MC = −1/slope beside T_PI, with the fits over the two halves of
that stretch (the snapshots share their paths, so the fit's own standard error is too small; the halves show how
far the decay still bends).
A real, dominant μ₂ is assumed (a complex pair shows as an oscillating D; its |μ₂| is still the envelope's decay).

Points (default): 'fast' (δ = 3e-3, λ = 1e-4, ε = 1e-4; T near 2/δ) and 'table1-noisy' (Table 1 with λ = 1e-4);
'mid' (δ = 1e-3, λ = 1e-4, ε = 1e-4) on request.
Writes OUT/mixing_check.json (every number) and prints one line per point.

Command:  python scripts/mixing_check.py [--points fast,table1-noisy] [--paths 20000] [--out outputs/mixing_check]
Run time on 2 cores: about 1 min at 'fast', 12 min at 'table1-noisy' (the Monte Carlo over RUN_FOLDS T from both
starts).
"""
from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np

NOISE_Z = 4.0        # fit only where |D| exceeds this many standard errors of D
SKIP_FOLDS = 2.5     # ... and after this many PI mixing times: before it the decay is not yet the slowest mode's
                     # (measured at 'fast': local decay times 620, 413, 360, 338 periods over 0.5-1.5, 1.5-2.3,
                     # 2.3-3.2, 3.2-4 T_PI; T_PI = 345)
RUN_FOLDS = 5.0      # Monte Carlo length in PI mixing times
POINTS = {"fast": dict(delta=3e-3, lam=1e-4, eps=1e-4), "mid": dict(delta=1e-3, lam=1e-4, eps=1e-4),
          "table1-noisy": dict(lam=1e-4)}


def decay_fit(t, d, se):
    """(slope of ln|D| per period, its standard error, number of points used) over the points with |D| > NOISE_Z·se
    (weighted least squares, weights (|D|/se)²: the error of ln|D| is se/|D|); None when fewer than 4 qualify."""
    t, d, se = (np.asarray(x, float) for x in (t, d, se))
    ok = np.abs(d) > NOISE_Z * se
    if ok.sum() < 4:
        return None
    x, y, w = t[ok], np.log(np.abs(d[ok])), (np.abs(d[ok]) / se[ok]) ** 2
    A = np.stack([np.ones_like(x), x], axis=1)
    cov = np.linalg.inv(A.T @ (A * w[:, None]))
    coef = cov @ (A.T @ (w * y))
    return float(coef[1]), float(math.sqrt(cov[1, 1])), int(ok.sum())


def check_point(name, over, paths, every, seed=0):
    from taichi_gear.density.checked import run_stationary_checked
    from taichi_gear.ensemble.montecarlo import run_mc
    from taichi_gear.ensemble.stationary import STARTS, parse_start, stationary_mc_grid
    from taichi_gear.params import preset
    p = preset("table1").replace(**over)
    t0 = time.perf_counter()
    r = run_stationary_checked(p, mixing=True)
    ph = r.meta["physics"]
    T = ph.get("mixing_periods")
    if T is None or not math.isfinite(T):
        return dict(point=name, params=p.to_dict(), pi_status=str(r.status), note="no mixing time from PI")
    every = every or max(1, int(T / 40))
    inits = [parse_start(s, p) for s in STARTS]
    g = stationary_mc_grid(p, init=inits)
    periods = int(math.ceil(RUN_FOLDS * T / every) * every)
    times = list(range(0, periods + 1, every))
    i_beta = int(round((p.beta - g.theta_min) / g.dtheta))
    curves, means, var = [], [], []
    for k, ini in enumerate(inits):
        m = run_mc(p, g, dt=0.05, periods=periods, paths=paths, seed=seed + k, init=ini, snapshot_times=times,
                   progress=False)
        w = np.array([s.sum(axis=1) * g.dtheta * g.dphi for s in m.arrays["snapshots"]])   # Θ-cell masses
        curves.append(w[:, i_beta:].sum(axis=1))
        mu = (w * g.theta).sum(axis=1) / w.sum(axis=1)
        means.append(mu)
        var.append((w * g.theta**2).sum(axis=1) / w.sum(axis=1) - mu**2)
    tt = np.array(m.arrays["snapshot_times"])
    late = tt >= SKIP_FOLDS * T
    # two observables of the same decay: P(Θ > β) (binomial error) and E[Θ] (error std Θ / √N); the one with more
    # snapshots above its noise is fitted (a slow mode can be nearly invisible in one of them)
    obs = {"P(theta > beta)": (curves[0] - curves[1], np.sqrt(sum(c * (1 - c) for c in curves) / paths)),
           "E[theta]": (means[0] - means[1], np.sqrt((var[0] + var[1]) / paths))}
    above = {k: int((np.abs(d[late]) > NOISE_Z * se[late]).sum()) for k, (d, se) in obs.items()}
    name = max(above, key=above.get)
    d, se = obs[name]
    fit = decay_fit(tt[late], d[late], se[late])
    out = dict(point=name, params=p.to_dict(), pi_status=str(r.status), pi_mixing_periods=float(T),
               mu2_abs=ph.get("mu2_abs"), mu2_arg=ph.get("mu2_arg"), pi_mixing_error=ph.get("mixing_error"),
               relax_energy_periods=1.0 / p.delta, mc_paths=paths, mc_periods=periods, every=every,
               times=tt.tolist(), p_upper_starts=[c.tolist() for c in curves], theta_mean_starts=[x.tolist() for x in means],
               observable=name, snapshots_above_noise=above, d=d.tolist(), d_se=se.tolist(),
               wall_s=time.perf_counter() - t0)
    if fit is None:
        out["note"] = "fewer than 4 snapshots with |D| above the noise: no fit"
        return out
    slope, err, n = fit
    tl, dl, sl = tt[late], d[late], se[late]
    use = np.abs(dl) > NOISE_Z * sl
    mid = 0.5 * (tl[use].min() + tl[use].max()) if use.any() else 0.0
    halves = [decay_fit(tl[k], dl[k], sl[k]) for k in (tl < mid, tl >= mid)]
    out["mc_mixing_halves"] = [(-1.0 / h[0] if h and h[0] < 0 else None) for h in halves]
    out.update(mc_slope=slope, mc_slope_se=err, fit_points=n,
               mc_mixing_periods=-1.0 / slope if slope < 0 else float("inf"),
               mc_mixing_range=[-1.0 / (slope - 2 * err), -1.0 / (slope + 2 * err)] if slope + 2 * err < 0 else None,
               ratio=(-1.0 / slope) / T if slope < 0 else float("inf"))
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--points", default="fast,table1-noisy", help=f"comma list of {', '.join(POINTS)}")
    ap.add_argument("--paths", type=int, default=20000)
    ap.add_argument("--every", type=int, default=None, help="periods between snapshots (default: T_PI / 40)")
    ap.add_argument("--out", type=Path, default=Path("outputs/mixing_check"))
    a = ap.parse_args(argv)
    names = [s.strip() for s in a.points.split(",") if s.strip()]
    bad = [n for n in names if n not in POINTS]
    if bad:
        raise SystemExit(f"--points {bad[0]!r}: allowed {', '.join(POINTS)}")
    a.out.mkdir(parents=True, exist_ok=True)
    res = []
    for n in names:
        r = check_point(n, POINTS[n], a.paths, a.every)
        res.append(r)
        if "mc_mixing_periods" in r:
            rng = r["mc_mixing_range"]
            print(f"{n}: T_PI = {r['pi_mixing_periods']:.0f} periods (|mu2| = {r['mu2_abs']:.6f}, PI {r['pi_status']}); "
                  f"T_MC = {r['mc_mixing_periods']:.0f}" + (f" (2 se: {rng[0]:.0f}..{rng[1]:.0f})" if rng else "")
                  + f" from {r['fit_points']} snapshots of {r['observable']} (halves: "
                  + ", ".join("n/a" if h is None else f"{h:.0f}" for h in r["mc_mixing_halves"])
                  + f"); ratio MC/PI {r['ratio']:.3f}; 1/delta = "
                    f"{r['relax_energy_periods']:.0f}", flush=True)
        else:
            print(f"{n}: {r.get('note')}", flush=True)
        (a.out / "mixing_check.json").write_text(json.dumps(res, indent=1))


if __name__ == "__main__":
    main()
