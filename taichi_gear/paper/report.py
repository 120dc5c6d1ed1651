"""Report stage of the paper reproduction: REPORT.md generated from the saved data, every number read
back from disk, each figure beside what the paper says of it.
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from taichi_gear.dynamics.study import FULL, QUICK
from taichi_gear.io import read_result
from taichi_gear.metrics import l1_distance, moments, region_masses
from taichi_gear.paper.config import (FLUX_RTOL, FLUX_Z_OK, NEG_MASS_FLAG, R_NUMERICS, PaperConfig, table1_params,
                                      json_dump)
from taichi_gear.paper.data import (map_dataset, marginals_of, nearest_index, orbit_overlay, read_json_or_none,
                                    stationary_center, stationary_on, sweep_or_none, sweep_point, unreliable)
from taichi_gear.paper.landscape import design_advice, exact_eps0_masses, orbit_labels, theta_peaks
from taichi_gear.params import GearParams
from taichi_gear.sweep import POINTS_DIR, exact_job, job_seconds, load_point, point_key


# ================================================================================================================
# report
# ================================================================================================================
def _fmt(v, f=".3g"):
    if v is None:
        return "n/a"
    if isinstance(v, str):
        return v
    if not np.isfinite(v):
        return "inf" if v > 0 else "nan"
    return format(v, f)


def _table(head, rows):
    lines = ["| " + " | ".join(head) + " |", "|" + "|".join("---" for _ in head) + "|"]
    lines += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(lines)


def _under_resolved(m) -> bool:
    """True when a stationary solve is under-resolved: negative mass > NEG_MASS_FLAG or |r| >= R_NUMERICS."""
    neg = m.get("negative_mass", 0.0)
    r = m.get("diffusion_r", 0.0)
    return bool((neg is not None and neg > NEG_MASS_FLAG) or (r is not None and np.isfinite(r) and abs(r) >= R_NUMERICS))


def _point_row(pt, label):
    m = pt["metrics"]
    if m.get("method") != "MC" and _under_resolved(m):     # a stand-in's PDF columns are its histogram's
        label += " †"
    th, ph = pt["coords"]["theta"], pt["coords"]["phi"]
    mt, _ = marginals_of(pt["arrays"]["pdf_mean"], th, ph)
    peaks = theta_peaks(th, mt)
    mo = moments(np.clip(pt["arrays"]["pdf_mean"], 0, None), th, ph)
    return [label, _fmt(m["mass_upper"], ".3f"), _fmt(m["mass_lower"], ".3f"), _fmt(m["mass_free"], ".3f"),
            _fmt(m["impacts_upper"], ".3f"), _fmt(m["impacts_lower"], ".3f"), _fmt(m["force_mean"], ".3g"),
            _fmt(m["force_std"], ".3g"), m["regime"], str(len(peaks)), _fmt(mo["std_theta"], ".2e"),
            _fmt(mo["std_phi"], ".2e"), _fmt(m["relaxation_periods"], ".0f"), _fmt(m["residual"], ".1e"),
            _fmt(m["diffusion_r"], ".2g"), _fmt(m.get("negative_mass"), ".1e")]


_POINT_HEAD = ["", "P(Θ>β)", "P(Θ<−β)", "P(free)", "impacts up /period", "impacts low /period", "force mean",
               "force std", "regime", "Θ modes", "std Θ (p>0)", "std Φ (p>0)", "relaxation (periods)", "residual", "r", "neg. mass"]


def _exact_reference(p: GearParams, cfg: PaperConfig):
    """The exact ε = 0 stationary PDF (``sweep.exact_job``) on the PI grid of ``cfg``, as a point record."""
    r = exact_job(p, dict(grid=list(cfg.grid)))
    return dict(arrays=r["arrays"], coords=r["coords"], metrics=r["metrics"])


def _exact_row(ref, label):
    m = ref["metrics"]
    th, ph = ref["coords"]["theta"], ref["coords"]["phi"]
    mt, _ = marginals_of(ref["arrays"]["pdf_mean"], th, ph)
    mo = moments(ref["arrays"]["pdf_mean"], th, ph)
    return [label, _fmt(m["mass_upper"], ".3f"), _fmt(m["mass_lower"], ".3f"), _fmt(m["mass_free"], ".3f"),
            _fmt(m["impacts_upper"], ".3f"), _fmt(m["impacts_lower"], ".3f"), _fmt(m["force_mean"], ".3g"),
            _fmt(m["force_std"], ".3g"), m["regime"], str(len(theta_peaks(th, mt))), _fmt(mo["std_theta"], ".2e"),
            _fmt(mo["std_phi"], ".2e"), "(exact)", "", "", ""]


def _section_det(out, cfg, lines):
    det = out / "deterministic"
    lines.append("## Figs. 2-4: backlash and deterministic periodic orbits\n")
    for f in ("fig2_backlash.png", "fig3_orbits_table1.png", "fig4_orbits_low_damping.png"):
        if (det / f).exists():
            lines.append(f"![{f}](deterministic/{f})")
    rows = []
    for run in ("table1", "table1-beta8e-4", "low-damping"):
        d = read_json_or_none(det / f"orbits_{run}.json")
        if d is None:
            continue
        st = orbit_labels(d)
        un = sorted(set(orbit_labels(d, stable_only=False)) - set(st))
        rows.append([run, ", ".join(st) or "none", ", ".join(un) or "none", str(max(o["m"] for o in d) if d else 0)])
    if rows:
        lines.append(_table(["run", "stable orbits found", "only unstable", "largest m found"], rows))
    M = (QUICK if cfg.det_quick else FULL)["orbits"]
    t1 = read_json_or_none(det / "orbits_table1.json") or []
    t8 = read_json_or_none(det / "orbits_table1-beta8e-4.json") or []
    ld = read_json_or_none(det / "orbits_low-damping.json") or []
    st1 = orbit_labels(t1)
    p2 = sorted({f"P({o['m']},{o['n_plus']},{o['n_minus']})" for o in t1 if o["m"] == 2})
    p2_8 = orbit_labels([o for o in t8 if o["m"] == 2])
    ld_m = sorted({o["m"] for o in ld if o["stable"] and o["n_plus"] == 1 and o["n_minus"] == 0})
    lines.append(
        "\n*Paper (Fig. 3):* for Table 1 a P(1,1,0) orbit exists, and \"for m > 1 the orbits hit the other boundary\" "
        "(its Fig. 3 shows an m = 2 orbit). *Fig. 4:* lowering δ to 0.5e-4 gives P(m,1,0) orbits for m = 1..4.\n")
    txt = (f"*Ours:* at β = 6e-4 (searched m <= {M.get('table1')}) the stable orbits are {', '.join(st1) or 'none'}"
           f" (P(1,1,0) {'among them' if 'P(1,1,0)' in st1 else '**not** among them'}). ")
    if p2:
        txt += f"Period-2 orbits found: {', '.join(p2)}. "
    else:
        txt += ("**No period-2 orbit, stable or not, was found at β = 6e-4**, unlike the paper's Fig. 3. ")
    if p2_8:
        txt += (f"At β = 8e-4, the upper end of Table 1's range (searched m <= {M.get('table1-beta8e-4')}), the stable "
                f"period-2 orbits {', '.join(p2_8)} exist: probably the β of the paper's Fig. 3. ")
    txt += (f"At δ = 0.5e-4 (searched m <= {M.get('low-damping')}) stable P(m,1,0) orbits exist for m = "
            f"{', '.join(str(m) for m in ld_m) or 'none'}"
            + (", as in Fig. 4." if ld_m == list(range(1, max(ld_m or [0]) + 1)) and len(ld_m) >= 4 else "."))
    lines.append(txt + "\n")


def _section_transients(out, cfg, lines):
    """Figs. 6-10: the transients from the two starts (PI and Monte Carlo) beside the stationary PDF."""
    st = stationary_center(out, cfg)
    _fig6(out, st, lines)
    _fig7(out, st, lines)
    _fig8(out, lines)
    _fig9(out, lines)
    _fig10(out, cfg, st, lines)
    _long_mc(out, st, lines)
    lines.append("*Paper:* both starts approach the same final PDF, and after 3000 periods the system has not reached "
                 "its final state.\n")


def _fig6(out, st, lines):
    """Fig. 6: the PI run from the Fig. 6 start at its end: region masses, L1 to the stationary PDF, bookkeeping."""
    lines.append("## Fig. 6: PI from the Fig. 6 start, snapshots every half period\n")
    lines.append("![fig6](fig6_snapshots.png)\n")
    d = out / "pi_fig6"
    if (d / "result.npz").exists():
        a, m = read_result(d)
        rm = region_masses(a["pdf"], a["theta"], a["phi"], m["params"]["beta"])
        l1 = l1_distance(a["pdf"], stationary_on(st, a["theta"], a["phi"]), a["theta"], a["phi"])["joint"] if st else None
        bk = m["bookkeeping"]
        lines.append(f"*Paper:* the PDF is drawn towards a PDF mainly inside the free play that resembles the P(m,1,0) "
                     f"solutions.\n\n*Ours:* after {m['periods']} periods P(Θ > β) = {rm['upper']:.3f}, "
                     f"P(Θ < −β) = {rm['lower']:.3f}, free play {rm['free']:.3f}; L1 distance to the stationary "
                     f"PDF (same phase) {_fmt(l1)}. Mass on the grid {bk['mass_initial']:.4f} -> {bk['mass_final']:.4f}; "
                     f"largest negative mass {bk['max_neg_mass']:.2e}. Wall time {m['timings']['wall_s']:.1f} s "
                     f"({m['timings']['ns_per_node_update']:.0f} ns per node update). Animation: `pi_fig6/pdf.gif`.\n")


def _fig7(out, st, lines):
    """Fig. 7: the modes of the stationary PDF's marginals at phases ½ and 0 (and of the Fig. 6 run at its end)."""
    lines.append("## Fig. 7: marginals at two instants\n")
    lines.append("![fig7](fig7_marginals.png)\n")
    if st is not None and "phases" in st["arrays"]:
        th, ph = st["coords"]["theta"], st["coords"]["phi"]
        K = st["arrays"]["phases"].shape[0]
        descr = []
        for j, lab in ((K // 2 - 1, "½"), (K - 1, "0")):
            mt, mp = marginals_of(st["arrays"]["phases"][j], th, ph)
            pk = theta_peaks(th, mt)
            pkp = theta_peaks(ph, mp)
            descr.append(f"phase {lab}: Θ modes at " + ", ".join(f"{x:.2e}" for x in pk)
                         + "; dΘ/dt modes at " + ", ".join(f"{x:.2e}" for x in pkp))
        beta = table1_params().beta
        tr = ""
        if (out / "pi_fig6" / "result.npz").exists():
            a6, m6 = read_result(out / "pi_fig6")
            mt6, _ = marginals_of(a6["pdf"], a6["theta"], a6["phi"])
            tr = (f"*Ours (PI run at t = {m6['periods']}):* Θ modes at "
                  + ", ".join(f"{x:.2e}" for x in theta_peaks(a6["theta"], mt6)) + ". ")
        lines.append("*Paper:* the Θ marginal has two peaks, one in the free play and one in the impact region (low "
                     "velocities); the velocity peaks move periodically.\n\n" + tr + "*Ours (stationary PDF):* "
                     + "; ".join(descr) + f" (β = {beta:g}). \n")


def _fig8(out, lines):
    """Fig. 8: the Monte Carlo run beside PI (``fig8_compare.json``: L1 against the MC noise level, the verdict)."""
    lines.append("## Fig. 8: Monte Carlo beside PI\n")
    lines.append("![fig8](fig8_mc_vs_pi.png)\n")
    cmp_ = read_json_or_none(out / "fig8_compare.json")
    dm = out / "mc_fig6"
    if (dm / "result.npz").exists() and cmp_ is not None:
        _, mm = read_result(dm)
        if "error" in cmp_:
            txt = f"compare_dirs failed: {cmp_['error']}"
        else:
            l1 = cmp_["l1"]
            noise = cmp_.get("noise") or {}
            nz = ", ".join(f"{k} {l1[k]:.3f} (MC noise level {noise[k]['mean']:.3f})" for k in ("joint", "theta", "phi")
                           if k in noise)
            txt = f"L1 MC vs PI: {nz or l1}; verdict of `compare`: **{cmp_['verdict']}** ({cmp_['method']})"
        lines.append(f"*Paper:* MC (many initial values) shows a similar structure but is far from smooth.\n\n*Ours:* "
                     f"{mm['paths']} paths, Δt = {mm['dt']:g}, exact-flow RKM, t = {mm['periods']} periods, "
                     f"{mm['timings']['wall_s']:.1f} s; {txt}. The difference measures the PI discretisation error "
                     f"on this grid (numerical diffusion of the interpolation) against the MC sampling noise.\n")


def _fig9(out, lines):
    """Fig. 9: the offset start: the largest lower-contact mass and the region masses at t = 10."""
    lines.append("## Fig. 9: the offset start\n")
    lines.append("![fig9](fig9_snapshots.png)\n\n![masses](masses_vs_time.png)\n")
    d9 = out / "pi_fig9"
    if (d9 / "result.npz").exists():
        a, m = read_result(d9)
        rms = [region_masses(x, a["theta"], a["phi"], m["params"]["beta"]) for x in a["snapshots"]]
        t = a["snapshot_times"]
        lo_max = max(r["lower"] for r in rms[1:]) if len(rms) > 1 else float("nan")
        i10 = nearest_index(t, min(10.0, t[-1]))
        lines.append(f"*Paper:* the narrow offset start spends some time around a P(m,1,1) orbit; after ten periods "
                     f"the snapshot still indicates a P(m,1,1)-type solution.\n\n*Ours:* the largest lower-contact "
                     f"mass after t = 0 is {lo_max:.3f}; at t = {t[i10]:g}: P(Θ > β) = {rms[i10]['upper']:.3f}, "
                     f"P(Θ < −β) = {rms[i10]['lower']:.3f}.\n")


def _fig10(out, cfg, st, lines):
    """Fig. 10: the long PI runs from both starts at ``cfg.fig10_times`` against the stationary PDF, their
    L1 to each other and the slowest transient."""
    lines.append("## Fig. 10: long runs from both starts beside the stationary PDF\n")
    lines.append("![fig10](fig10_long_runs.png)\n")
    rows = []
    fin, walls = {}, {}
    for s in ("fig6", "fig9"):
        d = out / f"pi_{s}_long"
        if not (d / "result.npz").exists():
            continue
        a, m = read_result(d)
        fin[s] = a
        for tt in cfg.fig10_times:
            i = nearest_index(a["snapshot_times"], tt)
            rm = region_masses(a["snapshots"][i], a["theta"], a["phi"], m["params"]["beta"])
            l1 = l1_distance(a["snapshots"][i], stationary_on(st, a["theta"], a["phi"]), a["theta"], a["phi"])["joint"] if st else None
            rows.append([s, f"{a['snapshot_times'][i]:g}", f"{rm['upper']:.3f}", f"{rm['lower']:.3f}", _fmt(l1, ".3f")])
        walls[s] = m["timings"]["wall_s"]
    if rows:
        lines.append(_table(["start", "t (periods)", "P(Θ>β)", "P(Θ<−β)", "L1 to stationary (phase 0)"], rows))
        lines.append("\nWall times: " + ", ".join(f"{k} start {v:.0f} s" for k, v in walls.items()) + ".")
    if len(fin) == 2:
        a6, a9 = fin["fig6"], fin["fig9"]
        l1_69 = l1_distance(a6["snapshots"][-1], a9["snapshots"][-1], a6["theta"], a6["phi"])["joint"]
        tau = st["metrics"]["relaxation_periods"] if st else float("nan")
        lines.append(f"\nL1 between the two runs at t = {a6['snapshot_times'][-1]:g}: {l1_69:.3f}. Slowest transient "
                     f"of the operator (stationary solve): 1/e in {_fmt(tau, '.0f')} periods, so after "
                     f"{cfg.long_periods} periods a transient is still exp(−{cfg.long_periods}/{_fmt(tau, '.0f')}) = "
                     f"{_fmt(math.exp(-cfg.long_periods / tau) if tau and np.isfinite(tau) and tau > 0 else float('nan'), '.2f')} "
                     f"of its start.\n")


def _long_mc(out, st, lines):
    """Fig. 10's independent check: the long Monte Carlo run from the Fig. 6 start (``long_mc.json``) against
    the stationary PI PDF."""
    lm = read_json_or_none(out / "long_mc.json")
    if lm and lm.get("t") and st is not None:
        T = np.array(lm["t"], float)
        mu = np.array(lm["mass_upper"])
        pick = [int(np.argmin(np.abs(T - x))) for x in sorted({T[0], *[x for x in (1000, 3000, 6000, 12000) if x <= T[-1]],
                                                                 T[-1]})]
        lines.append(f"Independent check, Monte Carlo from the Fig. 6 start ({lm['settings']['paths']} paths, exact-flow "
                     f"RKM step Δt = {lm['settings']['dt']:g}, occupation averaged over chunks of "
                     f"{lm['settings']['chunk']} periods): P(Θ > β) = "
                     + ", ".join(f"{mu[i]:.3f} (chunk ending at t = {T[i]:g})" for i in pick)
                     + f"; entries into the upper contact {lm['upper'][pick[-1]]:.3f} per period in the last chunk. The "
                     f"stationary PI PDF has P(Θ > β) = {st['metrics']['mass_upper']:.3f} and "
                     f"{st['metrics']['impacts_upper']:.3f} entries per period.\n")


def _section_11_12(out, cfg, lines):
    base = table1_params()
    mc = (read_json_or_none(out / "landscape_mc.json") or {}).get("points", {})
    for key, vals, fig, other, paper in (
            ("eps", cfg.epss, "Fig. 11", f"δ = {base.delta:g}",
             "for small ε the solutions are not very different; only a drastic increase changes them. At ε = 1e-3 the "
             "bimodal structure has almost disappeared, and the PDF is not symmetric in Θ (a P(m,1,0) orbit with a "
             "minimum close to the lower boundary)."),
            ("delta", cfg.deltas, "Fig. 12", f"ε = {base.eps:g}",
             "δ sets how effectively the PDF is drawn into the well: small δ gives large tails, large δ distinct "
             "peaks. At the largest δ the PDF has moved across the boundary (for larger δ nearly all mass is in upper "
             "contact); at very low δ it is close to a P(m,1,1) solution with a slight asymmetry in favour of the "
             "upper contact. Large ε or small δ lengthen the time to the stationary state.")):
        lines.append(f"## {fig}: stationary marginals for {len(vals)} values of {'ε' if key == 'eps' else 'δ'} ({other})\n")
        lines.append(f"![{fig}]({'fig11_eps' if key == 'eps' else 'fig12_delta'}.png)\n")
        rows = []
        for v in vals:
            pv = base.replace(**{key: v})
            pt = sweep_point(out, "landscape", pv)
            if pt is not None:
                standin = pt["metrics"].get("method") == "MC"
                row = _point_row(pt, f"{'ε' if key == 'eps' else 'δ'} = {v:.1e}"
                                 + (f", MC stand-in (P(Θ>β) ± {pt['metrics']['mass_upper_error']:.3f}, "
                                    f"{pt['meta'].get('status')})" if standin else ""))
                row.append(_fmt(exact_eps0_masses(pv.replace(eps=0.0))["upper"], ".3f"))
                rows.append(row)
                r = (mc.get(point_key(pv)) if not standin and unreliable(pt["metrics"], pt["meta"].get("status"))
                     else None)
                if r is not None:
                    rows.append([f"{'ε' if key == 'eps' else 'δ'} = {v:.1e}, MC stand-in", f"{r['mass_upper']:.3f}",
                                 f"{r['mass_lower']:.3f}", f"{1 - r['mass_upper'] - r['mass_lower']:.3f}",
                                 f"{r['upper']:.3f}", f"{r['lower']:.3f}", "", "", r["regime"], "", "", "",
                                 f"(burn-in {r['burn_in']})", "", "", "", ""])
        if rows:
            if key == "eps":
                rows.append(_exact_row(_exact_reference(base.replace(eps=0.0), cfg), "ε = 0 (exact PDF)") + [""])
            lines.append(_table(_POINT_HEAD + ["P(Θ>β) if ε = 0 (exact)"], rows))
            lines.append(f"\n† under-resolved: negative mass > {NEG_MASS_FLAG:g} or numerical diffusion |r| >= "
                         f"{R_NUMERICS:g} (the metrics of such a point are not reliable). r is measured on one step "
                         f"of the stationary PDF (`diagnostics.numerical_diffusion`); B-splines can give r < 0. A PI point "
                         f"with negative mass > {NEG_MASS_FLAG:g} or a suspect eigenpair is left out of the figure. "
                         f"An unreliable PI point is followed by its Monte Carlo stand-in: the sweep's own "
                         f"(`sweep.standin`: two starts, relaxed max(4.5/δ, 5 mixing times), period mean, its own "
                         f"status and ±; its PDF columns are the histogram's) or, for results made without one, paths "
                         f"from the Fig. 6 start with entries counted (`landscape_mc.json`).")
        lines.append(f"\n*Paper:* {paper}\n")


def _lambda_verdict(rows):
    """Text verdict of the λ check from {(interp, lam): metrics+moments}."""
    out = []
    for interp in ("bspline", "linear"):
        rs = sorted([(lam, r) for (i, lam), r in rows.items() if i == interp], reverse=True)
        if len(rs) < 2:
            continue
        resolved = [lam for lam, r in rs if abs(r["diffusion_r"]) < R_NUMERICS]
        unreliable = [lam for lam, r in rs if r.get("status") == "unreliable"]
        dominated = [lam for lam, r in rs if abs(r["diffusion_r"]) >= R_NUMERICS]
        mus = [r["mass_upper"] for _, r in rs]
        sp = [r["std_phi"] for _, r in rs]
        lams = [lam for lam, _ in rs]
        # physical expectation: the spread about the orbit scales with λ
        ratio = sp[0] / sp[-1] if sp[-1] > 0 else float("nan")
        out.append(f"- **{interp}**: P(Θ > β) = " + ", ".join(f"{m:.3f} (λ = {lam:.0e})" for m, lam in zip(mus, lams))
                   + "; std Φ = " + ", ".join(f"{s:.2e}" for s in sp)
                   + f": the spread changes by a factor {ratio:.2f} over a factor {lams[0] / lams[-1]:.0f} in λ. "
                   + (f"Numerical diffusion dominates (|r| >= {R_NUMERICS:g}) at λ = "
                      + ", ".join(f"{lam:.0e}" for lam in dominated) + "; " if dominated else "")
                   + (f"resolved (|r| < {R_NUMERICS:g}) at λ = " + ", ".join(f"{lam:.0e}" for lam in resolved) + "."
                      if resolved else "resolved at no λ.")
                   + (" Unreliable by its own status (error estimate or checks; not to be read as the answer) at λ = "
                      + ", ".join(f"{lam:.0e}" for lam in unreliable) + "." if unreliable else ""))
    return "\n".join(out)


def _section_lambda(out, cfg, lines):
    base = table1_params()
    lines.append("## The noise-intensity check (Sect. 6.2): λ = " + ", ".join(f"{x:.0e}" for x in cfg.lams) + "\n")
    lines.append("![lambda](lambda_check.png)\n")
    rows, table = {}, []
    exact0 = {}
    for lam in cfg.lams:
        e0 = exact_eps0_masses(base.replace(lam=lam, eps=0.0))
        exact0[lam] = f"{e0['upper']:.3f} / {e0['std_phi']:.2e}"
    for interp in ("bspline", "linear"):
        for lam in cfg.lams:
            pt = sweep_point(out, f"lambda_{interp}", base.replace(lam=lam))
            if pt is None:
                continue
            mo = moments(np.clip(pt["arrays"]["pdf_mean"], 0, None), pt["coords"]["theta"], pt["coords"]["phi"])
            r = dict(pt["metrics"], **mo, status=str((pt.get("meta") or {}).get("status", "")))
            rows[(interp, lam)] = r
            table.append([interp + (" †" if _under_resolved(r) else ""), f"{lam:.0e}", f"{r['mass_upper']:.3f}", f"{r['mass_lower']:.3f}",
                          f"{r['impacts_upper']:.3f}", f"{r['impacts_lower']:.3f}", f"{mo['std_theta']:.2e}",
                          f"{mo['std_phi']:.2e}", _fmt(r["diffusion_r"], ".3g"), r["regime"],
                          _fmt(r["relaxation_periods"], ".0f"), exact0[lam], r["status"] or "not recorded"])
    if table:
        lines.append(_table(["interp", "λ", "P(Θ>β)", "P(Θ<−β)", "impacts up", "impacts low", "std Θ", "std Φ",
                             "r (num./phys. diffusion)", "regime", "relaxation", "ε = 0 exact: P(Θ>β) / std Φ",
                             "status"],
                            table))
        lines.append("\n*Paper:* λ = 1e-4 and 1e-6 instead of 1e-5 \"revealed only a marginal effect\".\n\n*Ours:*\n")
        lines.append(_lambda_verdict(rows) + "\n")
    return rows


def _section_flux(out, lines):
    rec = read_json_or_none(out / "flux_check.json")
    if not rec or not rec.get("points"):
        return
    s = rec["settings"]
    lines.append("## Impact rates: probability flux of the PDF against Monte Carlo crossing counts\n")
    lines.append(f"{s['paths']} paths sampled from the stationary phase-0 PDF, {s['periods']} periods of the exact-flow "
                 f"RKM step (Δt = {s['dt']:g}) with every entry into Θ > β / Θ < −β counted (`flowmap.flow_events`); the "
                 f"PI value is `analysis.impact_rates` of the period-averaged PDF. Pass: within {FLUX_Z_OK:g} standard "
                 f"errors or {100 * FLUX_RTOL:g} %.\n")
    rows = []
    for k, r in rec["points"].items():
        if r.get("standin"):
            rows.append([f"{r['delta']:g}", f"{r['eps']:g}", "—", "—", "—", "—",
                         "Monte Carlo stand-in on the map (no PI flux to test)"])
            continue
        if "pi_unreliable" not in r:          # a record of an older version: judge the point file again
            f = out / "landscape" / POINTS_DIR / f"{k}.npz"
            pt = load_point(f) if f.exists() else None
            r["pi_unreliable"] = pt is not None and unreliable(pt["metrics"], pt["meta"].get("status"))
        rows.append([f"{r['delta']:g}", f"{r['eps']:g}", f"{r['pi']['upper']:.4f}",
                     f"{r['mc']['upper']:.4f} ± {r['mc']['upper_se']:.4f}", f"{r['pi']['lower']:.4f}",
                     f"{r['mc']['lower']:.4f} ± {r['mc']['lower_se']:.4f}",
                     "PI unreliable (no test)" if r.get("pi_unreliable") else
                     "pass" if r["ok_upper"] and r["ok_lower"] else "FAIL"])
    lines.append(_table(["δ", "ε", "PI flux up", "MC entries up", "PI flux low", "MC entries low", "check"], rows) + "\n")


def solved_statuses(ds) -> list:
    """Each map point's status as path integration solved it: a point shown by its Monte Carlo stand-in keeps the
    PI attempt's status in its job metadata (``meta['pi']``, ``sweep.standin``), the others their own."""
    out = []
    for jm, st in zip(np.asarray(ds["job_meta"].values).ravel(), np.asarray(ds["result_status"].values).ravel()):
        try:
            m = json.loads(str(jm)) if str(jm) else {}
        except ValueError:
            m = {}
        out.append(str((m.get("pi") or {}).get("status", st)))
    return out


def _landscape_job_time(out) -> str:
    """The map's job time from its own points (``sweep.job_seconds``) where no invocation recorded the stage."""
    ds = sweep_or_none(out / "landscape")
    if ds is None or "wall_s" not in ds:
        return "The map's stage has no recorded time.\n"
    job = job_seconds(ds)
    return (f"The map's stage was computed by an invocation that recorded no time (it was interrupted later); its "
            f"points took {job:.0f} s = {job / 60:.0f} min of job time (their wall_s and stand-in times summed; two "
            f"worker processes share the cores).\n")


def _map_summary(out, cfg, raw, shown, src, wall):
    """``map_summary.json``: the map's statuses as solved (PI) and as shown (with the stand-ins), its sources and
    the Table 1 point, for the README's generated block."""
    def counts(vals):
        vals = [str(v) for v in vals]
        return {k: vals.count(k) for k in ("ok", "warning", "unreliable") if k in vals}
    base = table1_params()
    t1 = shown.sel(delta=base.delta, eps=base.eps) if (base.delta in shown["delta"].values
                                                       and base.eps in shown["eps"].values) else None
    json_dump(dict(config=cfg.name, points=int(raw["result_status"].size), pi_status=counts(solved_statuses(raw)),
                    shown_status=counts(np.asarray(shown["result_status"].values).ravel()),
                    sources={k: sum(v == k for v in src.values()) for k in sorted(set(src.values()))},
                    wall_s=float(wall), wall_rule="the job calls' wall_s (each holds its stand-in)",
                    table1=None if t1 is None else dict(
                        mass_upper=float(t1["mass_upper"].item()), status=str(t1["result_status"].item()),
                        source=src.get((base.delta, base.eps)))), out / "map_summary.json")


def _section_map(out, cfg, lines):
    ds = sweep_or_none(out / "landscape")
    if ds is None:
        return None
    lines.append(f"## Landscape map over (δ, ε): {ds.sizes['delta']} x {ds.sizes['eps']} stationary solves through a "
                 f"local Dask cluster\n")
    for f in ("map_mass_upper.png", "map_impacts_lower.png", "map_regime.png", "map_relaxation_periods.png"):
        if (out / f).exists():
            lines.append(f"![{f}]({f})")
    ov = orbit_overlay(out, ds)
    raw = ds
    ds, src = map_dataset(out, ds)
    pts, rows = [], []
    for i, d in enumerate(ds["delta"].values):
        for j, e in enumerate(ds["eps"].values):
            sel = ds.isel(delta=i, eps=j)
            if str(sel["status"].item()) != "ok":
                rows.append([f"{d:g}", f"{e:g}", "", str(sel["status"].item())] + [""] * 7)
                continue
            rec = {k: (sel[k].item()) for k in ("mass_upper", "mass_lower", "impacts_upper", "impacts_lower",
                                                "regime", "relaxation_periods", "residual", "diffusion_r")}
            source = src.get((float(d), float(e)), "PI")
            shown_status = str(sel["result_status"].item()) if "result_status" in sel else "ok"
            if source != "PI (unreliable)" and shown_status != "unreliable":   # the advice test: trusted points
                pts.append(dict(delta=float(d), eps=float(e), **rec))
            rsel = raw.isel(delta=i, eps=j)
            flag = " †" if source == "PI" and _under_resolved(dict(
                negative_mass=float(rsel["negative_mass"].item()) if "negative_mass" in rsel else 0.0,
                diffusion_r=rec["diffusion_r"])) else ""
            rows.append([f"{d:g}", f"{e:g}", f"{d / e:.3g}", rec["regime"] + flag, f"{rec['mass_upper']:.3f}",
                         f"{rec['mass_lower']:.3f}", f"{rec['impacts_upper']:.3f}", f"{rec['impacts_lower']:.3f}",
                         "—" if source == "MC" else _fmt(rec["relaxation_periods"], ".0f"), source,
                         str(sel["result_status"].item()) if "result_status" in sel else "?",
                         ov.get((float(d), float(e)), "").replace("\n", " ")])
    wall = job_seconds(ds)
    nodes = ds["nodes"].values if "nodes" in ds else np.array([np.nan])
    lines.append(f"\nEach point solved as `taichi-gear pi --stationary` alone: its own box, cells, step, refinement and "
                 f"error estimate ({np.nanmin(nodes):.0f} to {np.nanmax(nodes):.0f} nodes), B-spline, exact flow; "
                 f"status = the point's earned status (a stand-in's own); sum of the job wall times (PI solves and "
                 f"stand-ins) {wall:.0f} s.\n")
    lines.append(_table(["δ", "ε", "δ/ε", "regime", "P(Θ>β)", "P(Θ<−β)", "impacts up", "impacts low", "relaxation",
                         "source", "status", f"stable orbits m<={cfg.orbit_max_period} ('m n+ n−')"], rows))
    n_mc = sum(v == "MC" for v in src.values())
    n_bad = sum(v == "PI (unreliable)" for v in src.values())
    _map_summary(out, cfg, raw, ds, src, wall)
    lines.append(f"\nsource: PI = the stationary PI solve; MC = Monte Carlo stand-in where the PI solve is unreliable "
                 f"(its earned status, negative mass > {NEG_MASS_FLAG:g} or a suspect eigenpair: {n_mc} points); † = PI with |r| >= "
                 f"{R_NUMERICS:g}. " + (f"{n_bad} unreliable points without a stand-in are left out of the advice "
                                        f"test. " if n_bad else "")
                 + "The advice test below uses the trusted points only (status ok or warning, PI or stand-in).")
    return pts


def _section_advice(adv, lines):
    lines.append("\n## The design advice of Sect. 8 against the map\n")
    lines.append("*Paper:* with permanent contact optimal and one-sided impacts \"behaving nicely\", high δ/ε gives "
                 "well-behaved gears; and it is the relation δ/ε that determines the behaviour (Sect. 7).\n")
    if not adv or not adv.get("n"):
        lines.append("No map points.\n")
        return
    thr = adv["ratio_threshold"]
    txt = (f"*Ours:* of {adv['n']} points, every point with δ/ε >= {_fmt(thr)} ({adv['n_above']} points) is well "
           f"behaved (permanent contact or one-sided upper impacts); below it {adv['bad_below']} of {adv['n_below']} "
           f"points are not." if thr is not None else
           "*Ours:* the point of largest δ/ε is not well behaved; the advice fails on this map.")
    for k, name in (("spearman_mass_upper", "P(Θ > β)"), ("spearman_two_sided", "impacts_lower/impacts_upper")):
        if k in adv:
            txt += f" Rank correlation of log δ/ε with {name}: ρ = {adv[k]['rho']:.2f} (p = {adv[k]['p']:.2g})."
    lines.append(txt + "\n")
    if adv.get("diagonals"):
        rows = []
        for dg in adv["diagonals"]:
            rows.append([_fmt(dg["ratio"]), ", ".join(f"({a:g}, {b:g})" for a, b in dg["points"]),
                         ", ".join(f"{x:.2f}" for x in dg["mass_upper"]), ", ".join(f"{x:.2f}" for x in dg["two_sided"]),
                         "yes" if dg["same_regime"] else "no"])
        lines.append("Points of equal δ/ε (if δ/ε alone set the behaviour, each row would be uniform):\n")
        lines.append(_table(["δ/ε", "(δ, ε)", "P(Θ>β)", "impacts low/up", "same regime"], rows))
        sa = adv["spread_all"]
        sd = np.mean([dg["spread_mass_upper"] for dg in adv["diagonals"]])
        lines.append(f"\nMean spread of P(Θ > β) along equal-δ/ε diagonals {sd:.2f}, against {sa['mass_upper']:.2f} "
                     f"over the whole map.\n")


# The reading guide of the full report. It holds no numbers: every number in REPORT.md comes from the generated
# sections below it, which read the saved results back from disk (a test checks that this text has no digits).
FULL_COMMENTARY = """
## How to read this report

Every number below is regenerated from the results saved under this directory; this guide quotes none of them.

* **Transients against the asymptotic state.** Compare the time-stepped PDFs from the paper's two starts with the
  stationary periodic PDF (dominant eigenvector of the one-period operator) in the transient section: the L1
  distance to the stationary PDF and P(Θ > β) over time show whether the pictures of Figs. 6-10 are the final state
  or a long transient, and the exact ε = zero column shows how close the stationary state is to the Boltzmann PDF.
* **Figs. 11 and 12.** The ε and δ tables give the region masses, impact rates and regime of each stationary PDF next
  to the exact ε = zero values, so the part of the trend that the noise temperature λ²/(2δ) and the tilt 4πδ of the
  potential explain can be read off directly.
* **The λ check.** The λ section lists the numerical-diffusion ratio r of every run; where r is not small against
  the physical noise, interpolation replaces the noise and an apparent insensitivity to λ is numerical.
* **The design advice of Sect. 8.** The map section and the δ/ε diagonals test whether δ/ε alone sets the behaviour.
* **Trust.** Points flagged unreliable (under-resolved grid, negative mass, unconverged solve) are marked in the
  tables and replaced by Monte Carlo stand-ins where those exist.
"""


def write_report(out, cfg: PaperConfig, *, commentary: str | None = None) -> Path:
    """``out/REPORT.md`` from the saved results (every number is read back from disk)."""
    out = Path(out)
    lines = [f"# Reproduction of \"Stochastic spur gear dynamics by numerical path integration\" ({cfg.name} run)\n",
             f"Generated by `taichi-gear paper{'' if cfg.name == 'full' else ' --' + cfg.name}` (taichi_gear/paper.py) "
             f"from the results under this directory. Table 1 parameters: β = 6e-4, δ = 3e-4, ε = 1e-4, κ = 110, "
             f"λ = 1e-5. PI time stepping (Figs. 6-10): {cfg.grid[0]}x{cfg.grid[1]} cells on the default box "
             f"(`grid.default_grid`), Δt = {cfg.dt:g} (K = {round(1 / cfg.dt)}); stationary PDFs (the map, Figs. 11-12, "
             f"the λ check): each point on the rules of `taichi-gear pi --stationary` (its own box, cells, step, "
             f"refinement, error estimate and earned status"
             + (f", at most {cfg.stationary_max_nodes} nodes" if cfg.stationary_max_nodes else "")
             + "); exact flow map, prefiltered cubic B-spline interpolation, variance-exact noise weights. Colour bars "
               "carry values (the paper omitted them).\n"]
    tim = read_json_or_none(out / "timings.json")
    if tim and tim.get("runs"):
        runs = [r for r in tim["runs"] if r.get("config") == cfg.name]
        stages: dict = {}
        for r in runs:
            for k, v in r.items():
                if isinstance(v, (int, float)) and k != "compute_total":
                    stages[k] = stages.get(k, 0.0) + v
        if runs:
            total = sum(r.get("compute_total", 0.0) for r in runs)
            lines.append(f"Compute wall time, summed over the {len(runs)} invocation(s) that recorded their times (later "
                         f"ones reuse what exists and add only new stages): {total:.0f} s = {total / 60:.1f} min ("
                         + ", ".join(f"{k} {v:.0f} s" for k, v in sorted(stages.items(), key=lambda kv: -kv[1]))
                         + "). Figures, animations and this report come on top.\n")
            if "landscape" not in stages and (out / "landscape").is_dir():
                lines.append(_landscape_job_time(out))
    if cfg.name != "full":
        lines.append(f"**This is the '{cfg.name}' configuration: coarse grids and short runs; the numbers are not "
                     f"converged and only show that the pipeline works.**\n")
    if commentary is None and cfg.name == "full":
        commentary = FULL_COMMENTARY
    if commentary:
        lines.append(commentary.strip() + "\n")
    _section_det(out, cfg, lines)
    _section_transients(out, cfg, lines)
    _section_11_12(out, cfg, lines)
    _section_lambda(out, cfg, lines)
    _section_flux(out, lines)
    pts = _section_map(out, cfg, lines)
    adv = design_advice(pts) if pts else None
    _section_advice(adv, lines)
    if adv:
        json_dump(adv, out / "design_advice.json")
    path = out / "REPORT.md"
    path.write_text("\n".join(lines) + "\n")
    return path
