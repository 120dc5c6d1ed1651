"""Stationary study: the stationary periodic PDF directly vs thousands of periods of time stepping.

What it computes (each part saved to OUT/<part>.npz as soon as it finishes; a rerun skips finished parts):
  eps0   ε = 0 (Table 1 otherwise), λ = 1e-4 and 1e-5: L1 error against the exact stationary PDF of (a) the
         Arnoldi fixed point of the one-period PI operator and (b) long renormalised time stepping on the same grid
         (same operator: the two must agree), with stepping's L1 history.
  fig10  Table 1 (ε = 1e-4, λ = 1e-5): the stationary PDF; time stepping from the Fig. 6 and Fig. 9 starts for
         PERIODS_FIG10 periods, L1 distance to the stationary PDF and P(Θ > β) every RECORD_EVERY periods
         (the paper's Fig. 10 question: how far is 3000 periods from the final state?).
  speed  Arnoldi periods-of-P and wall time to residual 1e-10 vs time stepping to the same residual on the same grid
         (stepping's residual history from 'fig10'; beyond the periods run, extrapolated from its measured decay
         rate — labelled as such).
  mc     Monte Carlo of Table 1 (exact flow, Δt = 0.05) from the Fig. 6 start, P(Θ > β) every RECORD_EVERY periods:
         does it trend toward the stationary PI value?
Figures: OUT/fig10_question.png (L1 to stationary and P(Θ > β) vs periods), OUT/stationary_table1.png.

Run time on 2 CPU cores: about 25-35 min for everything (eps0 ~8 min, fig10 ~12 min, mc ~8 min); `--quick` ~2 min.
Command: python scripts/stationary_study.py [--quick] [--out outputs/stationary_study] [--parts eps0,fig10,speed,mc]
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from taichi_gear import backend
from taichi_gear.metrics import l1_distance, region_masses
from taichi_gear.grid import Grid, default_grid
from taichi_gear.initial import GaussInit, default_init, fig9_init
from taichi_gear.model import exact_stationary_pdf
from taichi_gear.params import preset
from taichi_gear.density.pathint import PIOperator
from taichi_gear.density.stationary import solve_pi_stationary

RECORD_EVERY = 250          # periods between records of the stepping/MC histories
PERIODS_FIG10 = 10000       # time stepping length for the Fig. 10 question
PERIODS_EPS0 = 20000        # time stepping length for the eps = 0 same-operator check
FIG10_GRID = (448, 192)     # Table 1 grid (default box): 6.4 cells per σΘ, 7.4 per σΦ of the ε = 0 blob
FIG10_DT = 0.25
MC_PATHS = 4000
MC_DT = 0.05


def _save(out, name, **arrays):
    np.savez(out / f"{name}.npz", **arrays)


def _done(out, name):
    return (out / f"{name}.npz").exists()


def _step_history(op, p0, periods, every, ref_fn):
    """Renormalised stepping; every `every` periods record ref_fn(p) and the per-period residual."""
    g = op.grid
    p = p0 / g.mass(p0)
    rec_t, rec, res = [], [], []
    t0 = time.perf_counter()
    for n in range(1, periods + 1):
        q = op.period(p)
        q /= g.mass(q)
        if n % every == 0 or n == periods:
            rec_t.append(n)
            rec.append(ref_fn(q))
            res.append(float(np.abs(q - p).sum() / np.abs(p).sum()))
            print(f"  period {n}/{periods}: {rec[-1]}  residual {res[-1]:.2e}  ({time.perf_counter() - t0:.0f} s)",
                  file=sys.stderr, flush=True)
        p = q
    return p, np.array(rec_t), rec, np.array(res), time.perf_counter() - t0


def part_eps0(out, quick):
    cases = {
        # the anchor box (FD Fokker-Planck reference: L1 0.0134 at 128^2)
        "lam1e-4": dict(lam=1e-4, box=((-2.25e-3, 2.25e-3), (-0.0245, 0.0245)), dt=0.1,
                        init=GaussInit(mt=6e-4, mp=0.0, st=3e-4, sp=4e-3)),
        # box focused on the blob (it sits at the upper contact edge)
        "lam1e-5": dict(lam=1e-5, box=((6e-4 - 3e-4, 6e-4 + 2e-4), (-2.5e-3, 2.5e-3)), dt=0.5,
                        init=GaussInit(mt=6e-4, mp=0.0, st=5e-5, sp=5e-4)),
    }
    n = 48 if quick else 128
    periods = 400 if quick else PERIODS_EPS0
    res = {}
    for name, c in cases.items():
        p = preset("unforced").replace(lam=c["lam"])
        (a, b), (c0, d) = c["box"]
        g = Grid(theta_min=a, theta_max=b, n_theta=n, phi_min=c0, phi_max=d, n_phi=n)
        op = PIOperator(p, g, c["dt"], "bspline", "exact")
        ex = exact_stationary_pdf(g.theta, g.phi, p)
        t = time.perf_counter()
        st = solve_pi_stationary(op, p0=c["init"].pdf(g), tol=1e-10)
        wall_st = time.perf_counter() - t
        l1_st = l1_distance(st.pdf, ex, g.theta, g.phi)["joint"]
        print(f"eps0 {name}: stationary L1 {l1_st:.4f}, {st.periods_applied:.0f} periods, {wall_st:.0f} s, "
              f"relaxation {st.relaxation_periods:.0f} periods", file=sys.stderr)
        pst, rt, rl1, rres, wall = _step_history(
            op, c["init"].pdf(g), periods, RECORD_EVERY if not quick else 100,
            lambda q: l1_distance(q, ex, g.theta, g.phi)["joint"])
        d = l1_distance(pst, st.pdf, g.theta, g.phi)["joint"]
        res[name] = dict(l1_stationary=l1_st, l1_stepping_final=rl1[-1], stepping_periods=periods,
                         stepping_vs_stationary=d, periods_applied=st.periods_applied, wall_stationary=wall_st,
                         wall_stepping=wall, relaxation_periods=st.relaxation_periods, residual=st.residual,
                         grid=n, dt=c["dt"], mass_defect=st.mass_defect)
        _save(out, f"eps0_{name}", t=rt, l1=np.array(rl1), residual=rres, meta=json.dumps(res[name]))
    (out / "eps0.json").write_text(json.dumps(res, indent=2))
    _save(out, "eps0", meta=json.dumps(res))
    return res


def _fig10_setup(quick):
    p = preset("table1")
    g = default_grid(p, (96, 48) if quick else FIG10_GRID)
    op = PIOperator(p, g, FIG10_DT, "bspline", "exact")
    return p, g, op


def part_fig10(out, quick):
    p, g, op = _fig10_setup(quick)
    t = time.perf_counter()
    st = solve_pi_stationary(op, p0=default_init(p).pdf(g), tol=1e-10)
    wall_st = time.perf_counter() - t
    masses = region_masses(st.pdf_mean, g.theta, g.phi, p.beta)
    print(f"fig10: stationary {st.periods_applied:.0f} periods, {wall_st:.0f} s, residual {st.residual:.2e}, "
          f"relaxation {st.relaxation_periods:.0f} periods, masses {masses}", file=sys.stderr)
    periods = 600 if quick else PERIODS_FIG10
    every = 100 if quick else RECORD_EVERY
    hist = {}
    for name, ini in (("fig6", default_init(p)), ("fig9", fig9_init(p))):
        pend, rt, rec, rres, wall = _step_history(
            op, ini.pdf(g), periods, every,
            lambda q: (l1_distance(q, st.pdf, g.theta, g.phi)["joint"], region_masses(q, g.theta, g.phi, p.beta)["upper"]))
        hist[name] = dict(t=rt, l1=np.array([r[0] for r in rec]), upper=np.array([r[1] for r in rec]), residual=rres,
                          wall=wall)
    _save(out, "fig10", pdf=st.pdf, pdf_mean=st.pdf_mean, theta=g.theta, phi=g.phi,
          **{f"{k}_{f}": v[f] for k, v in hist.items() for f in ("t", "l1", "upper", "residual")},
          meta=json.dumps(dict(periods_applied=st.periods_applied, wall_stationary=wall_st,
                               residual=st.residual, relaxation_periods=st.relaxation_periods,
                               mass_defect=st.mass_defect, masses=masses,
                               stepping_wall={k: v["wall"] for k, v in hist.items()}, stepping_periods=periods,
                               grid=list(g.shape), dt=FIG10_DT, mu2=[st.mu2.real, st.mu2.imag])))


def part_speed(out, quick):
    f = np.load(out / "fig10.npz")
    meta = json.loads(str(f["meta"]))
    t, r = f["fig6_t"], f["fig6_residual"]
    periods = meta["stepping_periods"]
    wall_per_period = meta["stepping_wall"]["fig6"] / periods
    hit = np.nonzero(r < 1e-10)[0]
    if len(hit):
        n_step, how = int(t[hit[0]]), "measured"
    else:  # extrapolate the measured exponential decay of the residual over the last half of the run
        h = t >= t[-1] / 2
        rate = -np.polyfit(t[h], np.log(r[h]), 1)[0]
        n_step = int(t[-1] + np.log(r[-1] / 1e-10) / rate) if rate > 0 else -1
        how = f"extrapolated from the residual decay rate {rate:.3g}/period over periods {int(t[h][0])}-{int(t[-1])}"
    res = dict(arnoldi_periods=meta["periods_applied"], arnoldi_wall=meta["wall_stationary"],
               stepping_periods_to_tol=n_step, stepping_wall_to_tol=n_step * wall_per_period, how=how,
               speedup_periods=n_step / meta["periods_applied"],
               speedup_wall=n_step * wall_per_period / meta["wall_stationary"], residual_final=float(r[-1]),
               stepping_periods_run=periods)
    (out / "speed.json").write_text(json.dumps(res, indent=2))
    _save(out, "speed", meta=json.dumps(res))
    print(f"speed: {res}", file=sys.stderr)


def part_mc(out, quick):
    from taichi_gear.ensemble.montecarlo import run_mc
    p, g, _ = _fig10_setup(quick)
    periods = 200 if quick else PERIODS_FIG10
    every = 100 if quick else 500
    times = list(range(0, periods + 1, every))
    r = run_mc(p, g, dt=MC_DT, periods=periods, paths=2000 if quick else MC_PATHS, seed=7, init=default_init(p),
               snapshot_times=times, out_dir=out / "mc_run", checkpoint_every=500, resume=True)
    a = r.arrays
    up = np.array([region_masses(s, g.theta, g.phi, p.beta)["upper"] if s.sum() > 0 else np.nan
                   for s in a["snapshots"]])
    _save(out, "mc", t=a["snapshot_times"], upper=up, paths=a["paths"])


def plot(out):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from taichi_gear.viz.pdf import draw_pdf
    if not _done(out, "fig10"):
        return
    f = np.load(out / "fig10.npz")
    meta = json.loads(str(f["meta"]))
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4), layout="constrained")
    for k, ls in (("fig6", "-"), ("fig9", "--")):
        a1.semilogy(f[f"{k}_t"], f[f"{k}_l1"], ls, label=f"PI from the {k[:3].title()}. {k[3:]} start")
        a2.plot(f[f"{k}_t"], f[f"{k}_upper"], ls, label=f"PI, {k[:3].title()}. {k[3:]} start")
    if _done(out, "mc"):
        m = np.load(out / "mc.npz")
        a2.plot(m["t"], m["upper"], "o", ms=3, label=f"Monte Carlo, {int(m['paths'])} paths")
    a2.axhline(meta["masses"]["upper"], color="k", lw=1, label="stationary PDF (Arnoldi)")
    for x in (1000, 2000, 3000):
        a1.axvline(x, color="0.8", lw=0.8)
        a2.axvline(x, color="0.8", lw=0.8)
    a1.set_xlabel("periods"); a1.set_ylabel("L1 distance to the stationary PDF (phase 0)"); a1.legend(fontsize=8)
    a2.set_xlabel("periods"); a2.set_ylabel("P(Θ > β)"); a2.legend(fontsize=8)
    fig.suptitle(f"Table 1: time stepping vs the stationary PDF (grid {meta['grid']}, Δt = {meta['dt']}); "
                 f"slowest transient {meta['relaxation_periods']:.0f} periods", fontsize=10)
    fig.savefig(out / "fig10_question.png", dpi=110)
    plt.close(fig)
    fig, axs = plt.subplots(1, 2, figsize=(11, 4), layout="constrained")
    draw_pdf(axs[0], f["theta"], f["phi"], f["pdf"], 6e-4, title="stationary PDF, phase 0")
    draw_pdf(axs[1], f["theta"], f["phi"], f["pdf_mean"], 6e-4, title="stationary PDF, period average")
    fig.savefig(out / "stationary_table1.png", dpi=110)
    plt.close(fig)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--out", default=None)
    ap.add_argument("--parts", default="eps0,fig10,speed,mc")
    ap.add_argument("--arch", default=None)
    a = ap.parse_args(argv)
    out = Path(a.out or ("outputs/stationary_study_quick" if a.quick else "outputs/stationary_study"))
    out.mkdir(parents=True, exist_ok=True)
    backend.init(a.arch)
    for part in a.parts.split(","):
        if _done(out, part):
            print(f"{part}: done earlier ({out / (part + '.npz')})", file=sys.stderr)
            continue
        {"eps0": part_eps0, "fig10": part_fig10, "speed": part_speed, "mc": part_mc}[part](out, a.quick)
    plot(out)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
