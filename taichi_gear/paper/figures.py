"""Figure stage of the paper reproduction: Figs. 6-12 and the landscape maps, drawn from the saved runs.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from taichi_gear.io import read_result
from taichi_gear.metrics import l1_distance, region_masses
from taichi_gear.paper.config import (LOG_MARGINAL_DECADES, MAP_FIGSIZE, SNAPSHOT_DPI, PaperConfig, table1_params,
                                      say_default)
from taichi_gear.paper.data import (map_dataset, marginals_of, nearest_index, orbit_overlay, read_json_or_none,
                                    stationary_center, stationary_on, sweep_or_none, sweep_point, unreliable)
from taichi_gear.paper.landscape import REGIME_SHORT, regime_code
from taichi_gear.sweep import plot_map
from taichi_gear.viz.animation import animate_result
from taichi_gear.viz.dynamics import plot_deterministic
from taichi_gear.viz.maps import METRIC_LABELS
from taichi_gear.viz.pdf import draw_pdf, pyplot


# ================================================================================================================
# plot
# ================================================================================================================
def _save(fig, path: Path, dpi=110):
    fig.savefig(path, dpi=dpi)
    pyplot().close(fig)
    return path


def snapshots_figure(arrays, meta, times, *, title, ncols=4, log=False):
    """Heat maps of the snapshots nearest to ``times`` (Fig. 6 / 9 style), one colour bar with values each."""
    plt = pyplot()
    beta = float(meta["params"]["beta"])
    idx = [nearest_index(arrays["snapshot_times"], t) for t in times]
    nrows = -(-len(idx) // ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(3.3 * ncols, 2.6 * nrows), layout="constrained", squeeze=False)
    for ax in axes.ravel()[len(idx):]:
        ax.set_axis_off()
    for ax, i in zip(axes.ravel(), idx):
        draw_pdf(ax, arrays["theta"], arrays["phi"], arrays["snapshots"][i], beta, log=log,
                 title=f"t = {arrays['snapshot_times'][i]:g}")
        ax.tick_params(labelsize=6)
        ax.xaxis.label.set_size(7)
        ax.yaxis.label.set_size(7)
    fig.suptitle(title, fontsize=10)
    return fig


def _plot_marginal_curves(curves, beta, title, figsize=(10, 6.4), log_row=True):
    """Marginals of Θ and Φ of PDFs on their own grids: ``curves`` = [(label, theta, phi, pdf)] (normalised).
    Top row linear, bottom row (``log_row``) the same on a logarithmic scale, so that tails and small peaks show."""
    plt = pyplot()
    nrows = 2 if log_row else 1
    fig, axes = plt.subplots(nrows, 2, figsize=figsize if log_row else (figsize[0], figsize[1] / 2 + 0.6),
                             layout="constrained", squeeze=False)
    styles = ["-.", "--", "-", (0, (3, 1, 1, 1)), ":", (0, (5, 1))]
    for i, (label, th, ph, pdf) in enumerate(curves):
        mt, mp = marginals_of(pdf, th, ph)
        kw = dict(color="0.6", lw=0.8) if label.endswith("[unreliable]") else {}
        for r in range(nrows):
            axes[r, 0].plot(th, mt, ls=styles[i % len(styles)], label=label, **kw)
            axes[r, 1].plot(ph, mp, ls=styles[i % len(styles)], label=label, **kw)
    for r in range(nrows):
        a1, a2 = axes[r]
        for s in (-beta, beta):
            a1.axvline(s, color="k", lw=0.6, ls=":")
        a1.set_ylabel("p(Θ)")
        a2.set_ylabel("p(dΘ/dt)")
        for a in (a1, a2):
            a.ticklabel_format(axis="x", style="sci", scilimits=(0, 0))
        if r == 1:
            for a in (a1, a2):
                a.set_yscale("log")
                lo, hi = a.get_ylim()
                a.set_ylim(max(lo, hi * 10 ** -LOG_MARGINAL_DECADES), hi)
    axes[-1, 0].set_xlabel("Θ")
    axes[-1, 1].set_xlabel("dΘ/dt")
    axes[0, 1].legend(fontsize=7)
    fig.suptitle(title, fontsize=10)
    return fig


def _plot_snapshots(out, cfg, say, paths):
    for start, label in (("fig6", "Fig. 6 start (centred, inside the free play)"),
                         ("fig9", "Fig. 9 start (narrow, at the lower contact edge, moving up)")):
        d = out / f"pi_{start}"
        if not (d / "result.npz").exists():
            continue
        a, m = read_result(d)
        T = m["periods"]
        if start == "fig6":
            times = [0.5 * k for k in range(min(12, 2 * T + 1))]
        else:
            times = [0.5 * k for k in range(min(10, 2 * T + 1))] + [t for t in (10, T) if t <= T][:2]
        fig = snapshots_figure(a, m, times, title=f"{'Fig. 6' if start == 'fig6' else 'Fig. 9'}: PI from the {label}, "
                                                 f"Table 1, {m['grid']['n_theta']}x{m['grid']['n_phi']}, Δt = {m['dt']:g}")
        paths.append(_save(fig, out / f"{start}_snapshots.png", dpi=SNAPSHOT_DPI))


def _plot_fig7(out, cfg, paths):
    d = out / "pi_fig6"
    curves = []
    beta = table1_params().beta
    if (d / "result.npz").exists():
        a, m = read_result(d)
        for t in (m["periods"] - 0.5, m["periods"]):
            i = nearest_index(a["snapshot_times"], t)
            curves.append((f"PI run, t = {a['snapshot_times'][i]:g}", a["theta"], a["phi"], a["snapshots"][i]))
    st = stationary_center(out, cfg)
    if st is not None and "phases" in st["arrays"]:
        ph = st["arrays"]["phases"]
        K = ph.shape[0]
        th, phi = st["coords"]["theta"], st["coords"]["phi"]
        for j, lab in ((K // 2 - 1, "½"), (K - 1, "0")):
            if j >= 0:
                curves.append((f"stationary, phase {lab}", th, phi, ph[j]))
    if curves:
        paths.append(_save(_plot_marginal_curves(curves, beta, "Fig. 7: marginals at two instants (PI run from the "
                                                 "Fig. 6 start, and the stationary periodic PDF)"), out / "fig7_marginals.png"))


def _plot_fig8(out, cfg, paths):
    dm, dp = out / "mc_fig6", out / "pi_fig6"
    if not ((dm / "result.npz").exists() and (dp / "result.npz").exists()):
        return
    am, mm = read_result(dm)
    ap, mp = read_result(dp)
    beta = table1_params().beta
    plt = pyplot()
    fig, axes = plt.subplots(1, 3, figsize=(14, 3.8), layout="constrained")
    T = mm["periods"]
    vmax = float(max(am["pdf"].max(), ap["pdf"].max()))
    draw_pdf(axes[0], am["theta"], am["phi"], am["pdf"], beta, vmax=vmax,
             title=f"Monte Carlo, {mm['paths']} paths, t = {T}")
    draw_pdf(axes[1], ap["theta"], ap["phi"], ap["pdf"], beta, vmax=vmax, title=f"path integration, t = {mp['periods']}")
    d = l1_distance(am["pdf"], ap["pdf"], ap["theta"], ap["phi"])
    mt_m, mp_m = marginals_of(am["pdf"], am["theta"], am["phi"])
    mt_p, mp_p = marginals_of(ap["pdf"], ap["theta"], ap["phi"])
    ax = axes[2]
    ax.plot(ap["theta"], mt_m, label="MC p(Θ)")
    ax.plot(ap["theta"], mt_p, "--", label="PI p(Θ)")
    ax.set_xlabel("Θ")
    ax.set_ylabel("p(Θ)")
    ax.legend(fontsize=7)
    ax.set_title(f"L1 joint {d['joint']:.3f}, Θ-marginal {d['theta']:.3f}, Φ-marginal {d['phi']:.3f}", fontsize=8)
    fig.suptitle("Fig. 8: Monte Carlo beside path integration (Fig. 6 start, same grid and time)", fontsize=10)
    paths.append(_save(fig, out / "fig8_mc_vs_pi.png", dpi=SNAPSHOT_DPI))


def _plot_fig10(out, cfg, paths):
    st = stationary_center(out, cfg)
    runs = [(s, out / f"pi_{s}_long") for s in ("fig6", "fig9")]
    if not all((d / "result.npz").exists() for _, d in runs):
        return
    plt = pyplot()
    beta = table1_params().beta
    ncol = len(cfg.fig10_times) + (1 if st is not None else 0)
    fig, axes = plt.subplots(2, ncol, figsize=(3.4 * ncol, 5.4), layout="constrained", squeeze=False)
    for r, (s, d) in enumerate(runs):
        a, m = read_result(d)
        for c, t in enumerate(cfg.fig10_times):
            i = nearest_index(a["snapshot_times"], t)
            tt = f"{'Fig. 6' if s == 'fig6' else 'Fig. 9'} start, t = {a['snapshot_times'][i]:g}"
            if st is not None:
                l1 = l1_distance(a["snapshots"][i], stationary_on(st, a["theta"], a["phi"]), a["theta"], a["phi"])["joint"]
                tt += f"\nL1 to stationary {l1:.3f}"
            draw_pdf(axes[r, c], a["theta"], a["phi"], a["snapshots"][i], beta, title=tt, log=True)
        if st is not None:
            draw_pdf(axes[r, -1], st["coords"]["theta"], st["coords"]["phi"], st["arrays"]["pdf"], beta, log=True,
                     title="stationary periodic PDF, phase 0")
    for ax in axes.ravel():
        ax.tick_params(labelsize=6)
    fig.suptitle("Fig. 10: snapshots of the PDF at whole periods for both starts, beside the stationary PDF "
                 "(logarithmic colour scale, 4 decades)", fontsize=10)
    paths.append(_save(fig, out / "fig10_long_runs.png", dpi=SNAPSHOT_DPI))


def _plot_fig11_12(out, cfg, paths):
    base = table1_params()
    for name, key, vals, other in (("fig11_eps", "eps", cfg.epss, f"δ = {base.delta:g}"),
                                   ("fig12_delta", "delta", cfg.deltas, f"ε = {base.eps:g}")):
        curves = []
        for v in vals:
            pt = sweep_point(out, "landscape", base.replace(**{key: v}))
            if pt is None:
                continue
            sym = "ε" if key == "eps" else "δ"
            # every point with its earned status in the legend; an unreliable one is drawn thin and grey
            st = "unreliable" if unreliable(pt["metrics"], pt["meta"].get("status")) else pt["meta"].get("status", "?")
            curves.append((f"{sym} = {v:.1e} [{st}]", pt["coords"]["theta"], pt["coords"]["phi"],
                           pt["arrays"]["pdf_mean"]))
        if curves:
            fig = _plot_marginal_curves(curves, base.beta, f"{'Fig. 11' if key == 'eps' else 'Fig. 12'}: period-averaged "
                                        f"stationary marginals, {other}, Table 1 otherwise (each point on the rules of "
                                        f"pi --stationary; [status])")
            paths.append(_save(fig, out / f"{name}.png"))


def _plot_lambda(out, cfg, paths):
    base = table1_params()
    plt = pyplot()
    fig, axes = plt.subplots(2, 2, figsize=(10, 6.6), layout="constrained")
    any_ = False
    for r, interp in enumerate(("bspline", "linear")):
        for lam in cfg.lams:
            pt = sweep_point(out, f"lambda_{interp}", base.replace(lam=lam))
            if pt is None:
                continue
            any_ = True
            th, ph = pt["coords"]["theta"], pt["coords"]["phi"]
            mt, mp = marginals_of(pt["arrays"]["pdf_mean"], th, ph)
            lab = f"λ = {lam:.0e}, r = {pt['metrics']['diffusion_r']:.3g}"
            axes[r, 0].plot(th, mt, label=lab)
            axes[r, 1].plot(ph, mp, label=lab)
            axes[r, 0].set_yscale("log")
            axes[r, 1].set_yscale("log")
        axes[r, 0].set_title(f"{interp}: p(Θ), period average (log scale)", fontsize=9)
        axes[r, 1].set_title(f"{interp}: p(dΘ/dt), period average (log scale)", fontsize=9)
        for a in axes[r]:
            a.ticklabel_format(axis="x", style="sci", scilimits=(0, 0))
            lo, hi = a.get_ylim()
            a.set_ylim(max(lo, hi * 10 ** -LOG_MARGINAL_DECADES), hi)
        axes[r, 1].legend(fontsize=7)
        for s in (-base.beta, base.beta):
            axes[r, 0].axvline(s, color="k", lw=0.6, ls=":")
        axes[r, 0].set_xlabel("Θ")
        axes[r, 1].set_xlabel("dΘ/dt")
    if any_:
        fig.suptitle("Noise-intensity check (Sect. 6.2): stationary marginals for three λ; r = numerical / physical "
                     "diffusion per step", fontsize=10)
        paths.append(_save(fig, out / "lambda_check.png"))
    else:
        plt.close(fig)


def _plot_maps(out, cfg, paths):
    import xarray as xr  # lazy: xarray (~0.7 s)

    ds = sweep_or_none(out / "landscape")
    if ds is None or ds.sizes.get("delta", 0) < 2 or ds.sizes.get("eps", 0) < 2:
        return
    ds, src = map_dataset(out, ds)
    orb = orbit_overlay(out, ds)
    tagged = "method" in ds            # plot_map tags the stand-ins of a dataset that says each point's method
    ov = {k: ("[MC] " if src.get(k) == "MC" and not tagged else "[?] " if src.get(k) == "PI (unreliable)" else "")
          + orb.get(k, "") for k in set(orb) | set(src)}
    note = (f"\nbelow: stable orbits P(m,n+,n−), m <= {cfg.orbit_max_period}, as 'm n+ n−'"
            + ("" if tagged else "; [MC]: Monte Carlo stand-in (PI under-resolved)"))
    for metric, fmt in (("mass_upper", ".2f"), ("impacts_lower", ".2g"), ("impacts_upper", ".2g"),
                        ("relaxation_periods", ".0f")):
        if metric not in ds:
            continue
        fig = plot_map(ds, x="delta", y="eps", metric=metric, overlay=ov or None, fmt=fmt, figsize=MAP_FIGSIZE,
                       title=f"{METRIC_LABELS.get(metric, metric)} of the stationary PDF (each point on the rules "
                             f"of pi --stationary){note}")
        paths.append(_save(fig, out / f"map_{metric}.png"))
    if "regime" in ds:
        codes = xr.DataArray(np.vectorize(regime_code, otypes=[float])(ds["regime"].values), dims=ds["regime"].dims,
                             coords={k: ds[k] for k in ds["regime"].dims})
        ds2 = ds.assign(regime_code=codes)
        text = {}
        for i, d in enumerate(ds["delta"].values):
            for j, e in enumerate(ds["eps"].values):
                s = REGIME_SHORT.get(str(ds["regime"].values[i, j]), "?")
                o = ov.get((float(d), float(e)))
                text[(float(d), float(e))] = s + (f"\n{o}" if o else "")
        fig = plot_map(ds2, x="delta", y="eps", metric="regime_code", overlay=text, fmt=".0f", cmap="coolwarm",
                       log_color=False, figsize=MAP_FIGSIZE,
                       title="regime: 0 permanent contact, 1 one-sided (upper), 2 one-sided (lower), 3 two-sided" + note)
        fig.axes[0].collections[0].set_clim(-0.5, 3.5)   # the same colours for a regime on every map
        paths.append(_save(fig, out / "map_regime.png"))


def _plot_masses(out, cfg, paths):
    """Region masses against time for both starts (Figs. 9-10: how long the Fig. 9 start stays two-sided)."""
    plt = pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6), layout="constrained")
    any_ = False
    for ax, suffix, xl in ((axes[0], "", "t (periods)"), (axes[1], "_long", "t (periods)")):
        for s, c in (("fig6", "C0"), ("fig9", "C3")):
            d = out / f"pi_{s}{suffix}"
            if not (d / "result.npz").exists():
                continue
            a, m = read_result(d)
            rm = [region_masses(x, a["theta"], a["phi"], m["params"]["beta"]) for x in a["snapshots"]]
            t = a["snapshot_times"]
            ax.plot(t, [r["upper"] for r in rm], color=c, label=f"{s} start: Θ > β")
            ax.plot(t, [r["lower"] for r in rm], color=c, ls="--", label=f"{s} start: Θ < −β")
            any_ = True
        ax.set_xlabel(xl)
        ax.set_ylabel("probability")
        ax.legend(fontsize=7)
    lm = read_json_or_none(out / "long_mc.json")
    if lm and lm.get("t"):
        t_mid = np.array(lm["t"], float) - 0.5 * lm["settings"]["chunk"]
        axes[1].plot(t_mid, lm["mass_upper"], "o", ms=3, color="C2", label="MC, Fig. 6 start: Θ > β (chunk mean)")
        axes[1].legend(fontsize=7)
        any_ = True
    st = stationary_center(out, cfg)
    if st is not None:
        for ax in axes:
            ax.axhline(st["metrics"]["mass_upper"], color="k", lw=0.7, ls=":")
    if any_:
        fig.suptitle("Contact masses against time (dotted: stationary P(Θ > β) of PI, period average)", fontsize=10)
        paths.append(_save(fig, out / "masses_vs_time.png"))
    else:
        plt.close(fig)


def plot_paper(out, cfg: PaperConfig, *, progress=say_default, animations=True) -> list:
    """Draw every figure from what ``compute_paper`` saved under ``out``; returns the paths written."""
    out = Path(out)
    say = progress or (lambda s: None)
    paths: list = []
    det = out / "deterministic"
    if (det / "orbits_table1.json").exists() and (det / "orbits_low-damping.json").exists():
        paths += plot_deterministic(det, progress=lambda s: None)
    _plot_snapshots(out, cfg, say, paths)
    _plot_fig7(out, cfg, paths)
    _plot_fig8(out, cfg, paths)
    _plot_fig10(out, cfg, paths)
    _plot_masses(out, cfg, paths)
    _plot_fig11_12(out, cfg, paths)
    _plot_lambda(out, cfg, paths)
    _plot_maps(out, cfg, paths)
    if animations:
        for name in ("pi_fig6", "pi_fig9", "pi_fig6_long", "pi_fig9_long"):
            d = out / name
            if not (d / "result.npz").exists():
                continue
            if (d / "pdf.gif").exists() and (d / "pdf.gif").stat().st_mtime >= (d / "result.npz").stat().st_mtime:
                paths += [x for x in (d / "pdf.gif", d / "pdf.mp4") if x.exists()]
                continue
            try:
                paths += animate_result(d, max_frames=cfg.anim_max_frames)
            except Exception as e:  # an mp4 codec missing must not lose the figures
                say(f"animation of {name} failed ({type(e).__name__}: {e}); trying GIF only")
                paths += animate_result(d, max_frames=cfg.anim_max_frames, formats=("gif",))
    say(f"{len(paths)} figures and animations")
    return [Path(p) for p in paths]
