#!/usr/bin/env python
"""An atlas of the stationary response over (δ, ε): maps of what a gear designer asks for, each point earned.

What: an N × N grid (default 20 × 20), δ log-spaced 3e-5..3e-3 and ε log-spaced 1e-5..1e-3, the other parameters
Table 1's (β = 6e-4, κ = 110, λ = 1e-5). Every point is a stationary sweep point (``sweep.run_sweep`` job
'stationary'): solved on the rules of ``taichi-gear pi --stationary`` (its own box, cells, step, refinement, error
estimate and status), an unreliable PI point replaced by its Monte Carlo stand-in (``sweep.standin``, method 'MC',
its own status and ±), each point from a cold start (the sweep's default: continuation saved nothing measured). On
local processes (``--workers``) or a Dask cluster (``--scheduler``); resumable: a rerun with the same --out
computes only the missing points.

Writes OUT/sweep.nc (the dataset), OUT/points/ (one file per point), OUT/atlas.json (statuses by method, the sum of
the point wall times and the wall time of the sweep as this invocation ran it), the maps OUT/atlas_<metric>.png of
P(Θ > β), separations per period, the dynamic factor F_q99.9/4πδ, the number of maxima of the PDF, the mixing time
(with ``--mixing``) and the regime (unreliable points hatched, stand-ins tagged MC), and OUT/SUMMARY.md, a short
summary generated from the dataset (statuses by method, wall time, where the PDF has more than one peak, ranges).

Run time: the points cost 10 s (large δ) to a few minutes (small δ, or a stand-in) each on 2 cores; the 20 × 20
atlas did not fit a session here (measured per point in the 5 × 5 map: sum of job walls 8398 s on 2 loaded
cores). ``--n 3`` is a 9-point check. ``--curate`` copies the maps, SUMMARY.md and atlas.json to
outputs/curated/atlas/ (the README's block ``atlas`` reads atlas.json).
Command:  python scripts/atlas.py [--n 20] [--out outputs/atlas] [--workers W | --scheduler ADDR] [--mixing]
          [--summary-only] [--curate]
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import time
from pathlib import Path

import numpy as np

CURATED = Path(__file__).resolve().parent.parent / "outputs" / "curated" / "atlas"
MAPS = (("mass_upper", ".2f"), ("gear_separations_per_period", ".2g"), ("gear_dynamic_factor", ".3g"),
        ("n_maxima", ".0f"), ("mixing_periods", ".2g"))
DELTA_RANGE = (3e-5, 3e-3)
EPS_RANGE = (1e-5, 1e-3)


def grid_values(n: int):
    """The δ and ε values of an n × n atlas (log-spaced, ends included)."""
    return (np.geomspace(*DELTA_RANGE, n).tolist(), np.geomspace(*EPS_RANGE, n).tolist())


def run(args):
    from taichi_gear.params import preset
    from taichi_gear.sweep import run_sweep
    deltas, epss = grid_values(args.n)
    opts = dict(mixing=True) if args.mixing else {}
    return run_sweep(preset("table1"), {"delta": deltas, "eps": epss}, job="stationary", options=opts,
                     out_dir=args.out, workers=args.workers, scheduler=args.scheduler, progress="lines")


def draw(ds, out: Path) -> list:
    from taichi_gear.paper.landscape import regime_code
    from taichi_gear.sweep import plot_map
    from taichi_gear.viz.pdf import pyplot
    plt = pyplot()
    paths = []
    for metric, fmt in MAPS:
        if metric not in ds or not np.isfinite(ds[metric].values.astype(float)).any():
            continue
        fig = plot_map(ds, x="delta", y="eps", metric=metric, fmt=fmt, figsize=(9, 7.5))
        paths.append(out / f"atlas_{metric}.png")
        fig.savefig(paths[-1], dpi=110)
        plt.close(fig)
    if "regime" in ds:
        codes = np.vectorize(regime_code, otypes=[float])(ds["regime"].values)
        ds2 = ds.assign(regime_code=(ds["regime"].dims, codes))
        fig = plot_map(ds2, x="delta", y="eps", metric="regime_code", fmt=".0f", overlay="regime", figsize=(9, 7.5))
        paths.append(out / "atlas_regime.png")
        fig.savefig(paths[-1], dpi=110)
        plt.close(fig)
    return paths


def _statuses(ds) -> tuple:
    """(status, method) of every point, flat."""
    st = ds["result_status"].values.ravel().astype(str)
    return st, ds["method"].values.ravel().astype(str) if "method" in ds else np.full(st.shape, "PI")


def record(ds, sweep_wall_s, workers) -> dict:
    """atlas.json: points, statuses by method (and as shown), the sum of the point wall times and the wall time of
    the sweep (None when this invocation did not run it: --summary-only)."""
    from taichi_gear.sweep import job_seconds
    st, meth = _statuses(ds)
    by = {m: {s: int(((meth == m) & (st == s)).sum()) for s in ("ok", "warning", "unreliable")} for m in sorted(set(meth))}
    return dict(n_delta=int(ds.sizes["delta"]), n_eps=int(ds.sizes["eps"]), points=int(st.size), by_method=by,
                shown={s: int((st == s).sum()) for s in ("ok", "warning", "unreliable")},
                point_wall_s=job_seconds(ds), time_split=time_split(ds), standins=standin_runs(ds),
                sweep_wall_s=sweep_wall_s, workers=workers, cpus=os.cpu_count())


def standin_runs(ds) -> list:
    """Each stand-in's run, from its job_meta: δ, ε, paths per start, relaxation and window (periods), its wall time."""
    rows = []
    if "job_meta" not in ds:
        return rows
    meth = _statuses(ds)[1].reshape(ds["result_status"].shape)
    for i, j in zip(*np.nonzero(meth == "MC")):
        m = json.loads(str(ds["job_meta"].values[i, j]))["standin"]
        s = m["stationary_mc"]
        rows.append(dict(delta=float(ds["delta"].values[i]), eps=float(ds["eps"].values[j]), paths=int(m["paths"]),
                         relax_periods=int(s["relax_periods"]), window_periods=int(s["window_periods"]),
                         wall_s=float(m["wall_s"])))
    return rows


def time_split(ds) -> dict:
    """Where the point time goes (s): the points PI resolves, the PI attempts of the stand-in points and their Monte
    Carlo runs (a job's wall_s holds both; standin_wall_s is the Monte Carlo part)."""
    wall = ds["wall_s"].values.astype(float).ravel()
    mc = (ds["standin_wall_s"].values.astype(float).ravel() if "standin_wall_s" in ds else np.zeros(wall.shape))
    by_mc = _statuses(ds)[1] == "MC"
    return dict(pi_points=float(np.nansum(wall[~by_mc])), pi_attempts=float(np.nansum(wall[by_mc] - mc[by_mc])),
                standins=float(np.nansum(mc[by_mc])))


def summary(ds, sweep_wall_s=None) -> str:
    """SUMMARY.md text from the dataset (and the sweep's wall time, when this invocation ran it)."""
    from taichi_gear.sweep import job_seconds
    st, meth = _statuses(ds)
    lines = [f"# Atlas over (δ, ε): {ds.sizes['delta']} × {ds.sizes['eps']} points",
             "", "Generated by `python scripts/atlas.py` from `sweep.nc`; every number below is read from it.", "",
             f"δ {float(ds.delta.min()):.3g}..{float(ds.delta.max()):.3g}, ε {float(ds.eps.min()):.3g}.."
             f"{float(ds.eps.max()):.3g}; the other parameters: "
             + ", ".join(f"{k[5:]} = {ds.attrs[k]:g}" for k in ("base_beta", "base_kappa", "base_lam") if k in ds.attrs),
             "", "| method | ok | warning | unreliable |", "|---|---|---|---|"]
    for m in sorted(set(meth)):
        sel = st[meth == m]
        lines.append(f"| {m} | {int((sel == 'ok').sum())} | {int((sel == 'warning').sum())} | "
                     f"{int((sel == 'unreliable').sum())} |")
    wall = job_seconds(ds)
    lines += ["", f"Sum of the point wall times {wall:.0f} s ({wall / 60:.1f} min)"
              + (f"; the sweep took {sweep_wall_s:.0f} s ({sweep_wall_s / 60:.1f} min) wall." if sweep_wall_s else ".")]
    trusted = np.isin(ds["result_status"].values.astype(str), ("ok", "warning"))
    up = ds["mass_upper"].values.astype(float)
    if trusted.any():
        lines.append(f"P(Θ > β) over the trusted points: {np.nanmin(up[trusted]):.3f}..{np.nanmax(up[trusted]):.3f}.")
    if "n_maxima" in ds:
        nm = ds["n_maxima"].values.astype(float)
        multi = [(float(d), float(e)) for (i, d) in enumerate(ds.delta.values) for (j, e) in enumerate(ds.eps.values)
                 if trusted[i, j] and np.isfinite(nm[i, j]) and nm[i, j] > 1]
        lines.append(f"Points whose stationary PDF has more than one maximum (trusted PI points): {len(multi)}"
                     + (": " + ", ".join(f"(δ {d:.2g}, ε {e:.2g})" for d, e in multi[:12]) if multi else "") + ".")
    return "\n".join(lines + ["", *point_table(ds)]) + "\n"


def point_table(ds) -> list:
    """One row per point: δ, ε, the method that gives the value shown, its status, P(Θ > β) ± and the reason."""
    st, meth = _statuses(ds)
    up = ds["mass_upper"].values.astype(float).ravel()
    pm = (ds["mass_upper_error"].values.astype(float).ravel() if "mass_upper_error" in ds
          else np.full(up.shape, np.nan))
    why = ds["result_reason"].values.astype(str).ravel() if "result_reason" in ds else np.full(up.shape, "")
    est = ds["error_estimate"].values.astype(float).ravel()
    rows = ["| δ | ε | by | status | P(Θ > β) | reason |", "|---|---|---|---|---|---|"]
    for k, (d, e) in enumerate((d, e) for d in ds.delta.values for e in ds.eps.values):
        reason = "; ".join(x for x in (f"stand-in for PI (its estimate L1 {est[k]:.3g})" if meth[k] == "MC" else "",
                                       why[k].replace("|", "/")) if x)
        rows.append(f"| {float(d):.3g} | {float(e):.3g} | {meth[k]} | {st[k]} | {up[k]:.4f} ± {pm[k]:.4f} | {reason} |")
    return ["Every point, as the maps show it:", "", *rows]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, default=20, help="points per axis (default 20)")
    ap.add_argument("--out", type=Path, default=Path("outputs/atlas"))
    ap.add_argument("--workers", type=int, default=None)
    ap.add_argument("--scheduler", default=None, help="Dask scheduler address")
    ap.add_argument("--mixing", action="store_true", help="also the mixing time of every point (about 2x the cost)")
    ap.add_argument("--summary-only", action="store_true", help="maps and SUMMARY.md from an existing sweep.nc")
    ap.add_argument("--curate", action="store_true", help=f"copy the maps, SUMMARY.md and atlas.json to {CURATED}")
    args = ap.parse_args(argv)
    if not 2 <= args.n <= 64:
        raise SystemExit(f"--n {args.n}: allowed 2..64")
    wall, workers = None, args.workers
    if args.summary_only:
        import xarray as xr
        ds = xr.load_dataset(args.out / "sweep.nc")
        old = json.loads((args.out / "atlas.json").read_text()) if (args.out / "atlas.json").exists() else {}
        wall = old.get("sweep_wall_s")                      # the run's own, kept
        workers = old.get("workers") if workers is None else workers
    else:
        t0 = time.perf_counter()
        ds = run(args)
        wall = time.perf_counter() - t0
    paths = draw(ds, args.out)
    (args.out / "SUMMARY.md").write_text(summary(ds, wall))
    (args.out / "atlas.json").write_text(json.dumps(record(ds, wall, workers), indent=1))
    if args.curate:
        CURATED.mkdir(parents=True, exist_ok=True)
        for p in paths + [args.out / "SUMMARY.md", args.out / "atlas.json"]:
            shutil.copy2(p, CURATED / p.name)
    print(json.dumps(dict(summary=str(args.out / "SUMMARY.md"), maps=[str(p) for p in paths]), indent=1))


if __name__ == "__main__":
    main()
