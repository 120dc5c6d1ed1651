"""Time-varying mesh stiffness study: Floquet instability tongues of the contact orbit beside the stochastic
separation probability and dynamic factor from stationary PI (beyond the paper).

Model: eq. (11) with κ(t) = κ(1 + a cos 2πt). The natural contact frequency sqrt(2κ) crosses the parametric
resonances 2κ = (nπ)² of the 2π forcing at κ ≈ 79 (n = 4) and 123 (n = 5) within κ = 50..150.

1. Chart: the spectral radius of the permanent-contact monodromy matrix over (κ, a)
   (``linear.mathieu_chart``); radius >= 1 is an instability tongue.
2. Stochastic points: at each (κ, a) of ``--kappa`` × ``--amp`` the stationary PDF by the rules of
   ``taichi-gear pi --stationary`` (``density.checked.run_stationary_checked``, two-level solver), with its earned
   status; reported: P(separated) = 1 − P(Θ > β), the dynamic factor (99.9 % mesh-force quantile / static force),
   separations per period, and the error estimate. Points that are not ok are marked in the figure and the text.
3. Monte Carlo where PI is flagged (``--mc``): at every point whose status is not ok, the period-mean
   P(separated) of a long stationary MC run (``ensemble.stationary.run_mc_stationary``: 4.5/δ periods of
   relaxation, 1.5/δ of averaging, error from the path batches), beside PI's.
4. Writes DIR/study.json (every number), DIR/study.png and DIR/STUDY.md (text generated from study.json).

Run: ``python scripts/stiffness_study.py --out outputs/curated/stiffness`` (about 10 min on 2 cores);
``--quick`` (2 x 2 points, coarser chart) about 4 min. ``--report-only`` regenerates the text and figure from
study.json; ``--mc`` (with or without ``--report-only``) adds the Monte Carlo of step 3 to study.json (about
1-3 min per flagged point with ``--mc-paths 4000`` on 2 cores).
"""
from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np

DEFAULT_KAPPA = (79.0, 100.0, 123.4)
DEFAULT_AMP = (0.0, 0.1, 0.2)
DEFAULT_LAM = 1e-4          # the paper's larger noise: Table 1's λ = 1e-5 is not resolvable for every point in time
CHART_KAPPA = (50.0, 150.0)
CHART_AMP = (0.0, 0.5)


def compute(out: Path, kappas, amps, lam, chart_shape, tol, progress=print) -> dict:
    import taichi as ti
    from taichi_gear.density.checked import run_stationary_checked
    from taichi_gear.linear import mathieu_chart
    from taichi_gear.params import GearParams
    ti.init(arch=ti.cpu, default_fp=ti.f64, log_level=ti.WARN)
    base = GearParams(lam=lam)
    t0 = time.perf_counter()
    kc = np.linspace(*CHART_KAPPA, chart_shape[0])
    ac = np.linspace(*CHART_AMP, chart_shape[1])
    ch = mathieu_chart(base, ac, kc)
    chart = dict(kappa=kc.tolist(), a=ac.tolist(), radius=np.asarray(ch.radius).tolist(),
                 seconds=time.perf_counter() - t0)
    progress(f"chart {chart_shape[0]}x{chart_shape[1]}: {chart['seconds']:.1f} s")
    points = []
    for k in kappas:
        for a in amps:
            p = base.replace(kappa=float(k), kappa_amp=float(a))
            t = time.perf_counter()
            r = run_stationary_checked(p, method="twolevel", arnoldi_tol=tol)
            m, g = r.meta, r.meta["gear"]
            from taichi_gear.linear import monodromy
            mono = monodromy(p)
            rec = dict(kappa=float(k), a=float(a), status=str(r.status), message=r.message,
                       p_separated=1.0 - m["metrics"]["mass_upper"], p_upper=m["metrics"]["mass_upper"],
                       p_upper_err=(m.get("error_estimate") or {}).get("metrics", {}).get("mass_upper"),
                       dynamic_factor=g["dynamic_factor"], force_q999=g["force_q999"], force_static=g["force_static"],
                       separations_per_period=g["separations_per_period"], dte_rms=g["dte_rms"],
                       error_estimate=(m.get("error_estimate") or {}).get("l1"),
                       grid=[m["grid"]["n_theta"], m["grid"]["n_phi"]], dt=m["dt"],
                       contact_radius=float(mono.spectral_radius), contact_stable=bool(mono.stable),
                       seconds=time.perf_counter() - t)
            points.append(rec)
            progress(f"kappa {k:g}, a {a:g}: {rec['status']}, P(separated) {rec['p_separated']:.4f}, dynamic factor "
                     f"{rec['dynamic_factor']:.3f} ({rec['seconds']:.0f} s)")
    data = dict(params=base.to_dict(), lam=lam, tol=tol, chart=chart, points=points,
                wall_s=time.perf_counter() - t0,
                command="python scripts/stiffness_study.py " + " ".join(
                    [f"--kappa {','.join(f'{k:g}' for k in kappas)}", f"--amp {','.join(f'{a:g}' for a in amps)}",
                     f"--lam {lam:g}"]))
    out.mkdir(parents=True, exist_ok=True)
    (out / "study.json").write_text(json.dumps(data, indent=1))
    return data


def add_mc(out: Path, data: dict, paths: int, relax=None, window=None, progress=print) -> dict:
    """Stationary MC (period mean) at every point whose PI status is not ok and that has none yet; saved as
    ``point["mc"]`` in study.json after each point (an interrupted run keeps the finished points)."""
    from taichi_gear import backend
    from taichi_gear.ensemble.stationary import run_mc_stationary
    from taichi_gear.params import GearParams
    backend.ensure("cpu")
    base = GearParams(**data["params"])
    for r in data["points"]:
        if r["status"] == "ok" or r.get("mc"):
            continue
        p = base.replace(kappa=r["kappa"], kappa_amp=r["a"])
        t = time.perf_counter()
        res = run_mc_stationary(p, paths=paths, seed=7, period_mean=True, progress=False, relax_periods=relax,
                                window_periods=window)
        r["mc"] = dict(res.meta["stationary_mc"], seconds=time.perf_counter() - t, status=str(res.status))
        progress(f"kappa {r['kappa']:g}, a {r['a']:g}: MC {r['mc']['status']}, P(separated) {1 - r['mc']['p_upper']:.4f} ± "
                 f"{r['mc']['p_upper_bound']:.4f}, PI {r['p_separated']:.4f} ({r['mc']['seconds']:.0f} s)")
        (out / "study.json").write_text(json.dumps(data, indent=1))
    return data


def report(out: Path, data: dict) -> str:
    """STUDY.md from study.json: every number below is read from the saved data."""
    ch = data["chart"]
    kc, ac, rad = np.asarray(ch["kappa"]), np.asarray(ch["a"]), np.asarray(ch["radius"])
    unstable = rad >= 1.0
    lines = ["# Time-varying mesh stiffness: instability tongues and the stochastic response", "",
             f"Generated by `scripts/stiffness_study.py` from `study.json` (command: `{data['command']}`, "
             f"{data['wall_s'] / 60:.1f} min). Table 1 otherwise (β = {data['params']['beta']:g}, "
             f"δ = {data['params']['delta']:g}, ε = {data['params']['eps']:g}), λ = {data['lam']:g}, "
             f"κ(t) = κ(1 + a cos 2πt).", "",
             "## Floquet chart of the permanent-contact orbit", "",
             f"Spectral radius of the monodromy matrix on {len(kc)} × {len(ac)} points, κ = {kc[0]:g}..{kc[-1]:g}, "
             f"a = {ac[0]:g}..{ac[-1]:g}: {int(unstable.sum())} of {unstable.size} points are unstable "
             f"(radius >= 1); without modulation the radius is e^(−δ/2) = {math.exp(-data['params']['delta'] / 2):.6f}."]
    if unstable.any():
        ks = kc[unstable.any(axis=1)]
        amin = ac[np.argmax(unstable, axis=1)][unstable.any(axis=1)]
        lines.append(f"- unstable where κ = {ks.min():.1f}..{ks.max():.1f} (in {len(ks)} chart columns), from a = "
                     f"{amin.min():.3g}; largest radius {rad.max():.6f} at κ = {kc[np.unravel_index(np.argmax(rad), rad.shape)[0]]:.1f}.")
    else:
        lines.append(f"- no chart point is unstable; largest radius {rad.max():.6f}.")
    for n in (4, 5):
        kn = (n * math.pi) ** 2 / 2
        if kc[0] <= kn <= kc[-1]:
            lines.append(f"- parametric resonance n = {n}: 2κ = (nπ)² at κ = {kn:.1f}; an n-th order tongue is about "
                         f"a^{n} wide, so at δ = {data['params']['delta']:g} it is narrower than the chart's κ step "
                         f"{kc[1] - kc[0]:.2g} except at large a.")
    lines += ["", "## Stationary response (PI, `pi --stationary` rules)", "",
              "| κ | a | contact radius | status | P(separated) | ± | dynamic factor | separations / period | "
              "error estimate L1 |", "|---|---|---|---|---|---|---|---|---|"]
    for r in data["points"]:
        err = r["p_upper_err"]
        lines.append(f"| {r['kappa']:g} | {r['a']:g} | {r['contact_radius']:.6f} | {r['status']} | "
                     f"{r['p_separated']:.4f} | {'' if err is None else f'{err:.4f}'} | {r['dynamic_factor']:.3f} | "
                     f"{r['separations_per_period']:.3g} | "
                     f"{'' if r['error_estimate'] is None else format(r['error_estimate'], '.4f')} |")
    mcs = [r for r in data["points"] if r.get("mc")]
    if mcs:
        m0 = mcs[0]["mc"]

        def tol(r):        # 3 MC standard errors + half the spread of the MC starts + PI's own ±
            return 3 * r["mc"]["p_upper_se"] + 0.5 * r["mc"]["spread"] + (r["p_upper_err"] or 0.0)

        def diff(r):
            return r["p_separated"] - (1.0 - r["mc"]["p_upper"])
        lines += ["", "## Monte Carlo where PI is flagged", "",
                  f"Period-mean P(separated) of stationary MC runs at each point whose PI status is not ok "
                  f"(`ensemble.stationary.run_mc_stationary`: two starts, the Fig. 6 start and the contact blob, "
                  f"{m0['paths']} paths each, Δt = {' or '.join(sorted({format(r['mc']['dt'], 'g') for r in mcs}))} "
                  f"(0.01 with k(t): its crossing steps are substepped), {m0['relax_periods']} periods of relaxation then "
                  f"{m0['window_periods']} averaged; MC ± is half the spread of the two starts plus the standard "
                  f"error over {m0['batches']} path batches; the MC status is unreliable while the starts disagree). "
                  f"Agreement: |PI − MC| <= 3 MC standard errors + half the starts' spread + PI ±.", "",
                  "| κ | a | PI status | PI P(separated) | PI ± | MC status | MC P(separated) | MC ± | PI − MC | agree |",
                  "|---|---|---|---|---|---|---|---|---|---|"]
        for r in mcs:
            m = r["mc"]
            lines.append(f"| {r['kappa']:g} | {r['a']:g} | {r['status']} | {r['p_separated']:.4f} | "
                         f"{(r['p_upper_err'] or 0.0):.4f} | {m['status']} | {1.0 - m['p_upper']:.4f} | "
                         f"{m['p_upper_bound']:.4f} | {diff(r):+.4f} | {'yes' if abs(diff(r)) <= tol(r) else 'no'} |")
        n_ok = sum(abs(diff(r)) <= tol(r) for r in mcs)
        lines.append("")
        lines.append(f"{n_ok} of {len(mcs)} flagged points agree with Monte Carlo within that bound; the largest "
                     f"|PI − MC| is {max(abs(diff(r)) for r in mcs):.4f}; "
                     f"{sum(r['mc']['status'] == 'ok' for r in mcs)} of the MC runs are ok (their starts agree).")
    warn = [r for r in data["points"] if r["status"] == "warning"]
    bad = [r for r in data["points"] if r["status"] not in ("ok", "warning")]
    lines += [""]
    if warn:
        lines.append("Warning (usable, a diagnostic is near its limit):")
        lines += [f"- κ = {r['kappa']:g}, a = {r['a']:g}: {r['message']}" for r in warn]
    if bad:
        lines.append("Unreliable (do not use these numbers; Monte Carlo is the check there):")
        lines += [f"- κ = {r['kappa']:g}, a = {r['a']:g}: {r['message']}" for r in bad]
    if not warn and not bad:
        lines.append("Every stationary solve earned status ok.")
    pts = [r for r in data["points"] if r["status"] in ("ok", "warning")]
    lines += ["", "Trends over the usable points:"]
    for k in sorted({r["kappa"] for r in pts}):
        row = sorted((r for r in pts if r["kappa"] == k), key=lambda r: r["a"])
        if len(row) >= 2:
            lines.append(f"- κ = {k:g}: from a = {row[0]['a']:g} to {row[-1]['a']:g} P(separated) goes "
                         f"{row[0]['p_separated']:.4f} → {row[-1]['p_separated']:.4f} (± {max(r['p_upper_err'] or 0 for r in row):.4f})"
                         f" and the dynamic factor {row[0]['dynamic_factor']:.3f} → {row[-1]['dynamic_factor']:.3f}.")
    text = "\n".join(lines) + "\n"
    (out / "STUDY.md").write_text(text)
    return text


def figure(out: Path, data: dict) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    ch = data["chart"]
    kc, ac, rad = np.asarray(ch["kappa"]), np.asarray(ch["a"]), np.asarray(ch["radius"])
    fig, ax = plt.subplots(1, 3, figsize=(15, 4.4))
    im = ax[0].pcolormesh(kc, ac, np.log10(np.maximum(rad.T, 1e-300)) - math.log10(math.exp(-data["params"]["delta"] / 2)),
                          shading="auto", cmap="viridis")
    ax[0].contour(kc, ac, rad.T, levels=[1.0], colors="r", linewidths=1.0)
    fig.colorbar(im, ax=ax[0], label="log10(radius / e^(-δ/2))")
    ax[0].set(xlabel="κ", ylabel="a", title="contact orbit: Floquet radius (red line: = 1)\n"
              "points: PI solves (white ok, orange warning, red unreliable)")
    face = {"ok": "w", "warning": "orange"}
    for r in data["points"]:
        ax[0].plot(r["kappa"], r["a"], "o", mfc=face.get(r["status"], "r"), mec="k")
    for i, (key, lab) in enumerate((("p_separated", "P(separated) = 1 − P(Θ > β)"),
                                    ("dynamic_factor", "dynamic factor (99.9 % force / static)"))):
        for a in sorted({r["a"] for r in data["points"]}):
            row = sorted((r for r in data["points"] if r["a"] == a), key=lambda r: r["kappa"])
            ax[i + 1].plot([r["kappa"] for r in row], [r[key] for r in row], "-o", label=f"a = {a:g}")
            for r in row:
                if r["status"] not in ("ok", "warning"):
                    ax[i + 1].plot(r["kappa"], r[key], "x", color="r", ms=12)
        ax[i + 1].set(xlabel="κ", title=lab + " (x: unreliable)")
        ax[i + 1].legend()
    fig.suptitle(f"time-varying mesh stiffness κ(1 + a cos 2πt), Table 1, λ = {data['lam']:g}")
    fig.tight_layout()
    fig.savefig(out / "study.png", dpi=110)
    plt.close(fig)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default="outputs/stiffness")
    ap.add_argument("--kappa", default=",".join(f"{k:g}" for k in DEFAULT_KAPPA))
    ap.add_argument("--amp", default=",".join(f"{a:g}" for a in DEFAULT_AMP))
    ap.add_argument("--lam", type=float, default=DEFAULT_LAM)
    ap.add_argument("--tol", type=float, default=2e-7, help="two-level residual target (default 2e-7, as the demo)")
    ap.add_argument("--quick", action="store_true", help="2 x 2 points and a coarser chart")
    ap.add_argument("--report-only", action="store_true", help="regenerate STUDY.md and study.png from study.json")
    ap.add_argument("--mc", action="store_true", help="add stationary Monte Carlo at the points PI flags (study.json)")
    ap.add_argument("--mc-paths", type=int, default=1000, help="paths per start (default 1000)")
    ap.add_argument("--mc-relax", type=int, default=None, help="MC relaxation periods (default 4.5/δ)")
    ap.add_argument("--mc-window", type=int, default=None, help="MC averaging periods (default 1.5/δ)")
    a = ap.parse_args(argv)
    out = Path(a.out)
    if a.report_only:
        data = json.loads((out / "study.json").read_text())
    else:
        kappas = [float(v) for v in a.kappa.split(",")]
        amps = [float(v) for v in a.amp.split(",")]
        shape = (201, 51)
        if a.quick:
            kappas, amps, shape = [kappas[0], kappas[-1]], [amps[0], amps[-1]], (101, 26)
        data = compute(out, kappas, amps, a.lam, shape, a.tol)
    if a.mc:
        data = add_mc(out, data, a.mc_paths, a.mc_relax, a.mc_window)
    figure(out, data)
    print(report(out, data))


if __name__ == "__main__":
    main()
