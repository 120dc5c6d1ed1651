"""Probabilistic dynamic-factor curve through the main resonance: stationary PI at every point, Monte Carlo at a few.

What: a sweep of the mesh stiffness κ of eq. (11),

    dΘ = Φ dt,   dΦ = [4πδ − δΦ − 2κ(t)B(Θ) + ε cos 2πt] dt + λ dW,   κ(t) = κ(1 + a cos 2πt),

from κ = 8 to 40, so that the contact frequency ω = √(2κ) crosses the forcing frequency 2π at κ = 2π² ≈ 19.7
(the main resonance), with a = 0.2, ε = 1e-5 at the fast-relaxing point δ = 3e-3, λ = 1e-4 (energy relaxation
1/δ ≈ 330 periods), β = 6e-4. The forcing period is the mesh period, so a mesh cycle is one period. (κ = 5, next to
the principal parametric resonance 2ω = 2π at κ = π²/2 ≈ 4.9, ends unreliable on the defaults, error estimate L1
200; the sweep starts at 8. The response hardens through back-side impacts: its peak lies near κ = 30, not 19.7.)

1. PI at every κ: the stationary periodic PDF by ``density.checked.run_stationary_checked`` on its defaults (box,
   grid, step, error estimate and the earned status), then its PHASES = 64 phases (PI steps of 1/64 from
   the phase-0 fixed point; the gear metrics of the solve take 16, which alias the resonant response: a level is
   passed within a hundredth of the period, ``fatigue.CrossingSpectrum.alias``). From them:
   - the dynamic factor's quantiles F_q / 4πδ, q = 50 %, 99 %, 99.9 % (``analysis.gear_metrics`` on the PHASES
     phases; 4πδ the static force of eq. (9));
   - P(contact loss) per mesh cycle as a first passage: 1 − the mass of the phase-0 PDF that stays in Θ > β through
     the cycle, by PI with Θ <= β absorbing, looked at after each of 64 steps (``fatigue.contact_loss_first_passage``);
     beside it the Poisson form 1 − (1 − P(Θ(0) <= β)) exp(−ν_sep), ν_sep the separations per period (Rice flux of
     Θ down through β; ``fatigue.contact_loss``), which fails where separations come once per cycle, regularly;
   - the narrow-band fatigue damage per period D_NB = (1/K)[∫ f''(s) M(s) ds], M(s) = ∫ min(ν⁺(u), ν⁺(u + s)) du,
     f(S) = S^m (Rychlik 1993; ``fatigue.narrow_band_damage``) for Basquin's N S^m = K with m = SN_M and K = 1 ·
     (4πδ)^m: D is the damage per period in units of one cycle of range 4πδ;
   - the exceedance curve P(F_max > F) per mesh cycle (``fatigue.exceedance``) down to 1e-6 where resolved.
2. Monte Carlo at MC_KAPPAS (``ensemble.force_paths``: the exact-flow step, force histories on the Hermite curve),
   MC_PATHS paths sampled from the PI phase-0 PDF, MC_BURN_E_FOLDS/δ periods uncounted (the dynamics forget the
   start on 1/δ), then MC_PERIODS counted: the quantiles of F at the PHASES phases, the fraction of mesh cycles with a
   contact loss, the entries into drive contact per period (= separations in a stationary state), and the rainflow
   damage (ASTM E1049-85, ``rainflow`` package), each with its standard error over the paths; the ratio
   rainflow / narrow band (<= 1 for any process by Rychlik's bound).
3. Writes OUT/curve.json (every number), OUT/curve.md (text generated from curve.json) and OUT/curve.png;
   ``--curate DIR`` copies the three there.

Run time (2 shared CPU cores, load ~9): 22.5 min wall, 12.7 min CPU for the default 6 κ and 3 Monte Carlo points
(PI 54-474 s per point, κ = 30 the longest; Monte Carlo 80-180 s per point); ``--quick`` (2 points on a fixed
48 x 40 grid without the error estimate, 8 phases, a tiny Monte Carlo) about 20 s CPU.
Command: ``python scripts/dynamic_factor_curve.py --curate outputs/curated/dynamic_factor``;
``--report-only`` regenerates curve.md and curve.png from curve.json; ``--resume`` keeps the finished points of an
interrupted run.

References
----------
Naess, A., Kolnes, F. E., Mo, E. (2007). Stochastic spur gear dynamics by numerical path integration. Journal of
Sound and Vibration 302(4-5), 936-950. Rychlik, I. (1993). On the "narrow-band" approximation for expected
fatigue damage. Probabilistic Engineering Mechanics 8(1), 1-4.
"""
from __future__ import annotations

import argparse
import json
import math
import shutil
import time
from pathlib import Path

import numpy as np

BASE = dict(beta=6e-4, delta=3e-3, eps=1e-5, lam=1e-4, kappa_amp=0.2)
KAPPAS = (8.0, 14.0, 19.0, 24.0, 30.0, 40.0)
MC_KAPPAS = (8.0, 19.0, 30.0)        # below, at and above the linear resonance κ = 2π²
QUICK_KAPPAS = (8.0, 20.5)
QUICK_SHAPE = (48, 40)
QUICK_PHASES = 8        # --quick: phases per period (and Monte Carlo steps per period); no error estimate
SN_M = 6.0              # Basquin slope m of the S–N curve (a mid-range value for steel; --m changes it)
MC_PATHS = 2000
MC_PERIODS = 300
MC_BURN_E_FOLDS = 1.0   # uncounted periods = this / δ
MC_DT = 1.0 / 64        # Monte Carlo step (the flow is exact or RK4-substepped; the step spaces the noise kicks)
PHASES = 64             # phases per period of the period means: rates, quantiles (16 alias the resonant response)
QUANTILES = (0.5, 0.99, 0.999)
CURVE_POINTS = 80       # exceedance points kept per κ in curve.json
PNG_DPI = 90
FILES = ("curve.json", "curve.md", "curve.png")


def _phases(params, r, n=PHASES):
    """The stationary PDF at n phases (times (j + 1)/n) by PI steps of 1/n from the phase-0 fixed point."""
    from taichi_gear.density.pathint import PIOperator
    from taichi_gear.grid import Grid
    a, m = r.arrays, r.meta
    grid = Grid.from_dict(m["grid"])
    op = PIOperator(params, grid, 1.0 / n, m.get("interp", "bspline"), m.get("flow", "exact"))
    q, out = a["pdf"], []
    for j in range(n):
        q = op.step(q, j)
        q = q / grid.mass(q)
        out.append(q)
    return grid, np.stack(out), (np.arange(n) + 1.0) / n


def pi_point(params, sn, shape=None, phases=PHASES) -> tuple:
    """(record, (grid, phases, times)) of one κ by stationary PI; see the module docstring, step 1."""
    from taichi_gear.analysis import fatigue
    from taichi_gear.metrics import gear_metrics
    from taichi_gear.density.checked import run_stationary_checked
    t = time.perf_counter()
    if shape is None:
        r = run_stationary_checked(params)
    else:                                    # --quick: a fixed box (no pilot solves) and grid
        from taichi_gear.density.autogrid import stationary_box
        th_range, ph_range, _ = stationary_box(params)
        r = run_stationary_checked(params, shape=shape, theta_range=th_range, phi_range=ph_range, estimate=False)
    grid, ph, times = _phases(params, r, phases)
    m, g = r.meta, gear_metrics(ph, times, grid.theta, grid.phi, params)
    static = 4.0 * math.pi * params.delta
    err = (m.get("error_estimate") or {}).get("gear", {})
    spec = fatigue.crossing_spectrum(ph, times, grid.theta, grid.phi, params)
    ex = fatigue.exceedance(ph, times, grid.theta, grid.phi, params, spectrum=spec)
    nb = fatigue.narrow_band_damage(spec, sn)
    cl = fatigue.contact_loss(ph, times, grid.theta, grid.phi, params)
    fpass = fatigue.contact_loss_first_passage(params, grid, r.arrays["pdf"], interp=m.get("interp", "bspline"),
                                               flow=m.get("flow", "exact"))
    keep = np.unique(np.linspace(0, ex.levels.size - 1, CURVE_POINTS).round().astype(int))
    rec = dict(status=str(r.status), message=r.message, grid=[grid.n_theta, grid.n_phi], dt=m["dt"],
               error_estimate=(m.get("error_estimate") or {}).get("l1"),
               dynamic_factor=[g[f"force_q{k}"] / static for k in ("50", "99", "999")],
               dynamic_factor_err=err.get("dynamic_factor"),
               separations_per_period=g["separations_per_period"], separations_err=err.get("separations_per_period"),
               p_contact_loss=fpass["p_cycle"], p_contact_loss_poisson=cl["p_cycle"], p_free_start=cl["p_free_start"],
               damage=nb.damage, damage_status=nb.status, damage_message=nb.message, damage_tail_loss=nb.tail_loss,
               cycles_per_period=nb.cycles_per_period, alias=spec.alias, phases=len(times),
               exceedance=dict(force=(ex.levels[keep] / static).tolist(), p_cycle=ex.p_cycle[keep].tolist(),
                               rate=ex.rates[keep].tolist(), resolved_to=ex.resolved_to / static, limit=ex.limit,
                               end=ex.end, status=ex.status, message=ex.message),
               pi_seconds=time.perf_counter() - t)
    return rec, (grid, ph)


def mc_point(params, sn, grid, pdf0, *, paths, periods, burn_in, seed, dt=MC_DT, phases=PHASES) -> dict:
    """Monte Carlo of one κ from samples of the PI phase-0 PDF; see the module docstring, step 2."""
    from taichi_gear.analysis import fatigue
    from taichi_gear.metrics import sample_quantiles
    from taichi_gear.ensemble.crossings import sample_pdf
    from taichi_gear.ensemble.force_paths import force_paths
    rng = np.random.default_rng(seed)
    th, ph = sample_pdf(pdf0, grid, paths, rng)
    fp = force_paths(params, th, ph, dt=dt, periods=periods, burn_in=burn_in, rng=rng, phases=phases)
    static = 4.0 * math.pi * params.delta
    q = sample_quantiles(fp.gear_forces.ravel(), qs=QUANTILES)
    lost = fp.contact_lost.mean(axis=1)
    sep = fp.entries_drive / periods
    rf = fatigue.rainflow_damage(fp.reversals, sn, periods)
    n = math.sqrt(paths)
    return dict(paths=paths, periods=periods, burn_in=burn_in, dt=fp.dt, seed=seed,
                dynamic_factor=[v / static for v in q], p_contact_loss=float(lost.mean()),
                p_contact_loss_se=float(lost.std(ddof=1) / n), separations_per_period=float(sep.mean()),
                separations_se=float(sep.std(ddof=1) / n), damage=rf.damage, damage_se=rf.std_error,
                rainflow_cycles_per_period=rf.cycles_per_period, seconds=fp.wall_s)


def compute(out: Path, kappas, mc_kappas, *, m=SN_M, shape=None, paths=MC_PATHS, periods=MC_PERIODS,
            burn_in=None, phases=PHASES, mc_dt=MC_DT, resume=False, progress=print) -> dict:
    from taichi_gear import backend
    from taichi_gear.analysis.fatigue import SNCurve
    from taichi_gear.params import GearParams
    backend.ensure("cpu")
    base = GearParams(**BASE)
    sn = SNCurve(m=m, s_ref=4.0 * math.pi * base.delta)
    burn = math.ceil(MC_BURN_E_FOLDS / base.delta) if burn_in is None else int(burn_in)
    config = dict(params=base.to_dict(), kappas=list(kappas), mc_kappas=list(mc_kappas), m=m, s_ref=sn.s_ref,
                  n_ref=sn.n_ref, shape=list(shape) if shape else None, mc_paths=paths, mc_periods=periods,
                  mc_burn_in=burn, mc_dt=mc_dt, phases=phases)
    out.mkdir(parents=True, exist_ok=True)
    old = json.loads((out / "curve.json").read_text()) if resume and (out / "curve.json").exists() else None
    done = {p["kappa"]: p for p in old["points"]} if old and old.get("config") == config else {}
    data = dict(config=config, points=[], wall_s=0.0)
    t0 = time.perf_counter()
    for i, k in enumerate(kappas):
        if k in done:
            data["points"].append(done[k])
            continue
        p = base.replace(kappa=float(k))
        rec, (grid, ph) = pi_point(p, sn, shape, phases)
        rec = dict(kappa=float(k), omega_over_2pi=p.omega / (2 * math.pi), **rec)
        progress(f"kappa {k:g}: PI {rec['status']}, dynamic factor {rec['dynamic_factor'][2]:.3f}, "
                 f"P(contact loss) {rec['p_contact_loss']:.3g}, damage {rec['damage']:.3g} ({rec['pi_seconds']:.0f} s)")
        if k in mc_kappas:
            rec["mc"] = mc_point(p, sn, grid, ph[-1], paths=paths, periods=periods, burn_in=burn, seed=100 + i,
                                 dt=mc_dt, phases=phases)
            mc = rec["mc"]
            rec["damage_ratio"] = mc["damage"] / rec["damage"] if rec["damage"] > 0 else None
            rec["damage_ratio_se"] = mc["damage_se"] / rec["damage"] if rec["damage"] > 0 else None
            progress(f"  MC: dynamic factor {mc['dynamic_factor'][2]:.3f}, P(contact loss) {mc['p_contact_loss']:.3g} "
                     f"± {mc['p_contact_loss_se']:.2g}, rainflow / narrow band {_f(rec['damage_ratio'], '.3f')} ± "
                     f"{_f(rec['damage_ratio_se'], '.3f')} ({mc['seconds']:.0f} s)")
        data["points"].append(rec)
        data["wall_s"] = (old or {}).get("wall_s", 0.0) * bool(done) + time.perf_counter() - t0
        (out / "curve.json").write_text(json.dumps(data, indent=1))
    data["command"] = "python scripts/dynamic_factor_curve.py" + (" --quick" if shape else "")
    (out / "curve.json").write_text(json.dumps(data, indent=1))
    return data


def _f(v, fmt=".3g"):
    return "" if v is None else format(v, fmt)


def report(data: dict) -> str:
    """curve.md from curve.json: every number below is read from the saved data."""
    c, pts = data["config"], data["points"]
    p = c["params"]
    lines = ["# Probabilistic dynamic-factor curve through the main resonance", "",
             f"Generated by `scripts/dynamic_factor_curve.py` from `curve.json` ({data['wall_s'] / 60:.1f} min). "
             f"β = {p['beta']:g}, δ = {p['delta']:g}, ε = {p['eps']:g}, λ = {p['lam']:g}, κ(t) = κ(1 + "
             f"{p['kappa_amp']:g} cos 2πt), κ = {pts[0]['kappa']:g}..{pts[-1]['kappa']:g} (ω/2π = "
             f"{pts[0]['omega_over_2pi']:.2f}..{pts[-1]['omega_over_2pi']:.2f}; the main resonance ω = 2π at "
             f"κ = 2π² ≈ {2 * math.pi ** 2:.1f}). A mesh cycle is one forcing period. Damage per period: Basquin "
             f"m = {c['m']:g}, K = (4πδ)^m (one cycle of the static-force range per unit damage). Period means over "
             f"{c['phases']} phases; Monte Carlo from the PI phase-0 PDF, {c['mc_burn_in']} periods uncounted, step "
             f"{c['mc_dt']:.4g}.", "",
             "## Stationary PI (`pi --stationary` defaults) and Monte Carlo", "",
             "DF = dynamic factor F_q / 4πδ (q = 50 %, 99 %, 99.9 %; ± from PI's coarse second solve); P(loss) = "
             "P(contact loss) per mesh cycle (PI: first passage with the free play absorbing; Poisson: from the "
             "separation rate, assuming independent separations); sep. = separations per period; "
             "D = damage per period (PI: narrow band, Rychlik; MC: rainflow); MC rows give ± one standard error.", "",
             "| κ | ω/2π | status | DF q50 | DF q99 | DF q99.9 | ± | P(loss) | Poisson | sep. | D | grid | PI s |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in pts:
        df = r["dynamic_factor"]
        lines.append(f"| {r['kappa']:g} | {r['omega_over_2pi']:.3f} | {r['status']} | {df[0]:.3f} | {df[1]:.3f} | "
                     f"{df[2]:.3f} | {_f(r['dynamic_factor_err'], '.3f')} | {r['p_contact_loss']:.3g} | "
                     f"{r['p_contact_loss_poisson']:.3g} | {r['separations_per_period']:.3g} | {r['damage']:.3g} | "
                     f"{r['grid'][0]}x{r['grid'][1]} | {r['pi_seconds']:.0f} |")
        if r.get("mc"):
            m, dm = r["mc"], r["mc"]["dynamic_factor"]
            lines.append(f"| MC | | {m['paths']} x {m['periods']} | {dm[0]:.3f} | {dm[1]:.3f} | {dm[2]:.3f} | | "
                         f"{m['p_contact_loss']:.3g} ± {m['p_contact_loss_se']:.2g} | | "
                         f"{m['separations_per_period']:.3g} "
                         f"± {m['separations_se']:.2g} | {m['damage']:.3g} ± {_f(m['damage_se'], '.2g')} | | "
                         f"{m['seconds']:.0f} |")
    lines += ["", "## Damage: rainflow (MC) against the narrow band (PI)", "",
              "Rychlik's bound: rainflow <= narrow band for any process; near 1 for a narrow-band force.", "",
              "| κ | narrow band D | rainflow D | ratio | ± | cycles/period NB | rainflow | tail beyond resolution |",
              "|---|---|---|---|---|---|---|---|"]
    for r in (r for r in pts if r.get("mc")):
        m = r["mc"]
        lines.append(f"| {r['kappa']:g} | {r['damage']:.3g} | {m['damage']:.3g} | {_f(r['damage_ratio'], '.3f')} | "
                     f"{_f(r['damage_ratio_se'], '.2g')} | {r['cycles_per_period']:.3g} | "
                     f"{m['rainflow_cycles_per_period']:.3g} | {_f(r['damage_tail_loss'], '.2g')} |")
    lines += ["", "## Exceedance per mesh cycle (PI, Poisson approximation)", "",
              "| κ | resolved to F/4πδ | limit | curve ends | status |", "|---|---|---|---|---|"]
    for r in pts:
        e = r["exceedance"]
        lines.append(f"| {r['kappa']:g} | {e['resolved_to']:.3f} | {e['limit']} | {e['end']} at F/4πδ = "
                     f"{e['force'][-1]:.3f}, P = {e['p_cycle'][-1]:.2g} | {e['status']} |")
    bad = [r for r in pts if r["status"] != "ok"]
    lines += ["", f"PI statuses: {sum(r['status'] == 'ok' for r in pts)} of {len(pts)} ok"
              + ("" if not bad else "; not ok: " + ", ".join(f"κ = {r['kappa']:g} ({r['status']}: {r['message']})"
                                                              for r in bad)) + "."]
    return "\n".join(lines) + "\n"


def figure(out: Path, data: dict) -> Path:
    """curve.png: the dynamic factor's quantiles, P(contact loss) and separations, damage, exceedance curves."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    pts = data["points"]
    k = np.array([r["kappa"] for r in pts])
    mk = {"ok": "o", "warning": "s", "unreliable": "x"}
    fig, ax = plt.subplots(2, 2, figsize=(11, 8), layout="constrained")
    a = ax[0, 0]
    for j, (q, c) in enumerate(zip(("50 %", "99 %", "99.9 %"), ("C0", "C1", "C3"))):
        a.plot(k, [r["dynamic_factor"][j] for r in pts], color=c, label=f"PI q{q}")
        for r in pts:
            a.plot(r["kappa"], r["dynamic_factor"][j], mk.get(r["status"], "x"), color=c, mfc="none", ms=5)
            if r.get("mc"):
                a.plot(r["kappa"], r["mc"]["dynamic_factor"][j], "*", color="k", ms=7)
    a.plot([], [], "*", color="k", label="Monte Carlo")
    a.set_ylabel("dynamic factor F_q / 4πδ")
    a.legend(fontsize=8)
    a = ax[0, 1]
    a.semilogy(k, [max(r["p_contact_loss"], 1e-300) for r in pts], color="C0",
               label="P(contact loss) per cycle, PI first passage")
    a.semilogy(k, [max(r["p_contact_loss_poisson"], 1e-300) for r in pts], color="C0", ls=":",
               label="the same, Poisson from the separations")
    a.semilogy(k, [max(r["separations_per_period"], 1e-300) for r in pts], color="C2", ls="--",
               label="separations per period, PI")
    for r in (r for r in pts if r.get("mc")):
        a.errorbar(r["kappa"], r["mc"]["p_contact_loss"], r["mc"]["p_contact_loss_se"], fmt="*", color="C0", ms=7)
        a.errorbar(r["kappa"], r["mc"]["separations_per_period"], r["mc"]["separations_se"], fmt="*", color="C2", ms=7)
    a.set_ylim(1e-6, 3.0)
    a.legend(fontsize=8)
    a = ax[1, 0]
    a.semilogy(k, [r["damage"] for r in pts], color="C3", label=f"narrow band (PI), m = {data['config']['m']:g}")
    for r in (r for r in pts if r.get("mc")):
        a.errorbar(r["kappa"], r["mc"]["damage"], r["mc"]["damage_se"], fmt="*", color="k", ms=7)
        if r.get("damage_ratio") is not None:
            a.annotate(f"{r['damage_ratio']:.2f}", (r["kappa"], r["mc"]["damage"]), textcoords="offset points",
                       xytext=(5, -12), fontsize=8)
    a.plot([], [], "*", color="k", label="rainflow (MC), ratio to narrow band")
    a.set_ylabel("damage per period / (one 4πδ cycle)")
    a.legend(fontsize=8)
    a = ax[1, 1]
    cmap = plt.get_cmap("viridis")
    for i, r in enumerate(pts):
        e = r["exceedance"]
        a.semilogy(e["force"], e["p_cycle"], color=cmap(i / max(1, len(pts) - 1)), label=f"κ = {r['kappa']:g}")
    a.set_ylim(1e-6, 1.5)
    a.set_xlabel("mesh force F / 4πδ")
    a.set_ylabel("P(F_max > F) per mesh cycle (Poisson)")
    a.legend(fontsize=7, ncol=2)
    for a in (ax[0, 0], ax[0, 1], ax[1, 0]):
        a.axvline(2 * math.pi ** 2, color="0.6", ls=":", lw=0.8)
        a.set_xlabel("mesh stiffness κ (ω = 2π at the dotted line)")
        a.grid(True, which="both", alpha=0.3)
    p = data["config"]["params"]
    fig.suptitle(f"dynamic-factor curve: δ = {p['delta']:g}, λ = {p['lam']:g}, ε = {p['eps']:g}, a = "
                 f"{p['kappa_amp']:g}; PI marker: o ok, s warning, x unreliable; * Monte Carlo", fontsize=10)
    path = out / "curve.png"
    fig.savefig(path, dpi=PNG_DPI)
    plt.close(fig)
    return path


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default="outputs/dynamic_factor")
    ap.add_argument("--kappa", default=",".join(f"{k:g}" for k in KAPPAS), help="the κ of the sweep")
    ap.add_argument("--mc-kappa", default=",".join(f"{k:g}" for k in MC_KAPPAS), help="κ with a Monte Carlo check")
    ap.add_argument("--m", type=float, default=SN_M, help=f"Basquin slope of the S-N curve (default {SN_M:g})")
    ap.add_argument("--mc-paths", type=int, default=MC_PATHS)
    ap.add_argument("--mc-periods", type=int, default=MC_PERIODS)
    ap.add_argument("--quick", action="store_true", help="2 points on a tiny grid, a tiny Monte Carlo (smoke test)")
    ap.add_argument("--resume", action="store_true", help="keep the finished points of curve.json (same settings)")
    ap.add_argument("--report-only", action="store_true", help="curve.md and curve.png from curve.json")
    ap.add_argument("--curate", default=None, metavar="DIR", help="copy curve.json, curve.md, curve.png to DIR")
    a = ap.parse_args(argv)
    out = Path(a.out)
    if a.report_only:
        data = json.loads((out / "curve.json").read_text())
    else:
        kappas = [float(v) for v in a.kappa.split(",")]
        mck = [float(v) for v in a.mc_kappa.split(",")] if a.mc_kappa else []
        if a.quick:
            data = compute(out, list(QUICK_KAPPAS), [QUICK_KAPPAS[-1]], m=a.m, shape=QUICK_SHAPE, paths=100,
                           periods=5, burn_in=2, phases=QUICK_PHASES, mc_dt=1.0 / QUICK_PHASES, resume=a.resume)
        else:
            data = compute(out, kappas, mck, m=a.m, paths=a.mc_paths, periods=a.mc_periods, resume=a.resume)
    (out / "curve.md").write_text(report(data))
    figure(out, data)
    print(f"wrote {', '.join(str(out / f) for f in FILES)}")
    if a.curate:
        dest = Path(a.curate)
        dest.mkdir(parents=True, exist_ok=True)
        for f in FILES:
            shutil.copy(out / f, dest / f)
        print(f"curated to {dest}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
