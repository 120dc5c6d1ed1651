"""Figures of the deterministic analysis (paper Figs. 2-4, stroboscopic plot, basin map). Matplotlib only.

Plotting reads what ``dynamics.study.compute_deterministic`` saved (compute and plot are separate steps):

* ``fig2_backlash.png``      B(y) of eq. (3) for β = 6e-4 (Fig. 2);
* ``fig3_orbits_table1.png`` phase plots of the stable Table 1 orbits: β = 6e-4 (no m = 2 orbit exists there)
  and β = 8e-4, m = 1, 2 (Fig. 3);
* ``fig4_orbits_low_damping.png`` δ = 0.5e-4: the stable P(m, 1, 0), m = 1..4 (Fig. 4), and all stable orbits;
* ``strobe_<preset>.png``    phase-0 points of many trajectories after a transient;
* ``basin_<preset>.png``     basin-of-attraction map of the stable orbits, legend P(m, n+, n−).

All phase-plane axes are Θ (horizontal) and dΘ/dt, with Θ = ±β marked.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from taichi_gear.dynamics import basins
from taichi_gear.dynamics import deterministic as det
from taichi_gear.dynamics.orbits import orbit_path, orbits_from_json
from taichi_gear.dynamics.study import RUNS, compute_deterministic, run_params
from taichi_gear.model import backlash
from taichi_gear.viz.pdf import pyplot

__all__ = ["backlash_figure", "draw_orbits", "orbit_phase_figure", "stroboscopic_figure", "basin_figure",
           "plot_deterministic", "make_deterministic_figures"]

M_STYLES = {1: "-", 2: "--", 3: "-.", 4: ":"}   # line style per period m (the paper's legend)



def _mark_beta(ax, beta, color="k"):
    for s in (-beta, beta):
        ax.axvline(s, color=color, lw=0.7, ls=":")
    ax.set_xlabel("Θ")
    ax.set_ylabel("dΘ/dt")


def backlash_figure(beta: float = 6e-4, figsize=(5, 3.6)):
    """Fig. 2: the backlash function B(y) of eq. (3) on [−3β, 3β] with ±β marked."""
    plt = pyplot()
    y = np.linspace(-3 * beta, 3 * beta, 601)
    fig, ax = plt.subplots(figsize=figsize, layout="constrained")
    ax.plot(y, backlash(y, beta), "k-")
    for s in (-beta, beta):
        ax.axvline(s, color="0.5", lw=0.7, ls=":")
    ax.axhline(0, color="0.5", lw=0.5)
    ax.set_xlabel("y")
    ax.set_ylabel("B(y)")
    ax.set_title(f"backlash function B, β = {beta:g}", fontsize=9)
    ax.ticklabel_format(style="sci", scilimits=(-3, 3))
    return fig


def draw_orbits(ax, p, orbits, *, title=None, samples_per_period=400, show_unstable=False):
    """Phase plot (Θ, dΘ/dt) of the given orbits over one orbit period on ``ax``: line style by m, phase-0
    points as dots; unstable orbits thin and grey when ``show_unstable``."""
    plt = pyplot()
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    k = 0
    for o in orbits:
        if not o.stable and not show_unstable:
            continue
        _, th, ph = orbit_path(p, o, samples_per_period)
        if o.stable:
            c = colors[k % len(colors)]
            k += 1
            ax.plot(th, ph, ls=M_STYLES.get(o.m, "-"), color=c, lw=1.3, label=f"{o.label}")
            pts = np.asarray(o.points)
            ax.plot(pts[:, 0], pts[:, 1], "o", color=c, ms=3)
        else:
            ax.plot(th, ph, ls=M_STYLES.get(o.m, "-"), color="0.6", lw=0.6, label=f"{o.label} (unstable)")
    _mark_beta(ax, p.beta)
    ax.ticklabel_format(style="sci", scilimits=(-3, 3))
    if title:
        ax.set_title(title, fontsize=9)
    if ax.lines:
        ax.legend(fontsize=7, loc="best")


def orbit_phase_figure(panels, *, samples_per_period=400, show_unstable=False, figsize=None):
    """Figs. 3 / 4: one phase-plot panel per ``(p, orbits, title)`` in ``panels`` (``draw_orbits``)."""
    plt = pyplot()
    figsize = figsize or (6.4 * len(panels), 4.6)
    fig, axs = plt.subplots(1, len(panels), figsize=figsize, layout="constrained", squeeze=False)
    for ax, (p, orbits, title) in zip(axs[0], panels):
        draw_orbits(ax, p, orbits, title=title, samples_per_period=samples_per_period, show_unstable=show_unstable)
    return fig


def stroboscopic_figure(theta, phi, p, orbits=(), *, title=None, figsize=(8.2, 4.6)):
    """Stroboscopic plot: phase-0 points (arrays of any shape) with the stable orbits' points overlaid."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=figsize, layout="constrained")
    ax.plot(np.ravel(theta), np.ravel(phi), ",", color="k", alpha=0.5)
    for o in orbits:
        if o.stable:
            pts = np.asarray(o.points)
            ax.plot(pts[:, 0], pts[:, 1], "o", ms=5, mfc="none", label=o.label)
    _mark_beta(ax, p.beta, color="r")
    ax.ticklabel_format(style="sci", scilimits=(-3, 3))
    if title:
        ax.set_title(title, fontsize=9)
    if any(o.stable for o in orbits):
        ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0)
    return fig


def basin_figure(bm, p, *, title=None, figsize=(8.6, 4.8)):
    """Basin map: colour = attractor the phase-0 start converged to (legend P(m, n+, n−)); grey = other
    / not captured within the integration time. Attractor points are overlaid."""
    from matplotlib.colors import ListedColormap  # lazy: matplotlib (~0.5 s), for figures only
    from matplotlib.patches import Patch
    plt = pyplot()
    base = plt.get_cmap("tab10").colors
    cols = ["0.85"] + [base[i % 10] for i in range(len(bm.names))]
    cmap = ListedColormap(cols)
    fig, ax = plt.subplots(figsize=figsize, layout="constrained")
    th, ph = bm.theta, bm.phi
    ext = [th[0] - 0.5 * (th[1] - th[0]), th[-1] + 0.5 * (th[1] - th[0]),
           ph[0] - 0.5 * (ph[1] - ph[0]), ph[-1] + 0.5 * (ph[1] - ph[0])]
    ax.imshow(bm.label.T + 1, origin="lower", aspect="auto", extent=ext, cmap=cmap, vmin=-0.5,
              vmax=len(cols) - 0.5, interpolation="nearest")
    frac = bm.fractions()
    handles = [Patch(color=cols[0], label=f"other / not captured ({100 * frac['other']:.0f} %)")]
    for i, nm in enumerate(bm.names):
        handles.append(Patch(color=cols[i + 1], label=f"{nm} ({100 * frac[nm]:.0f} %)"))
    for i, o in enumerate(bm.attractors):
        pts = np.asarray(o.points)
        ax.plot(pts[:, 0], pts[:, 1], "o", ms=5, mec="k", mfc=cols[i + 1])
    _mark_beta(ax, p.beta)
    ax.ticklabel_format(style="sci", scilimits=(-3, 3))
    ax.legend(handles=handles, fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0)
    ax.set_title(title or f"basins of attraction after at most {bm.n_periods} periods", fontsize=9)
    return fig


# ---------------------------------------------------------------------------------------------- pipeline
def _save(fig, path):
    fig.savefig(path, dpi=120)
    import matplotlib.pyplot as plt  # lazy: matplotlib (~0.5 s), for figures only
    plt.close(fig)
    return Path(path)


def plot_deterministic(out, progress=print):
    """Plot step: read what ``compute_deterministic`` wrote under ``out`` and write the PNG figures."""
    out = Path(out)
    paths = [_save(backlash_figure(run_params("table1").beta), out / "fig2_backlash.png")]
    orb = {run: orbits_from_json(out / f"orbits_{run}.json") for run in RUNS if (out / f"orbits_{run}.json").exists()}
    t1, t8 = run_params("table1"), run_params("table1-beta8e-4")
    panels = [(t1, orb["table1"], f"Table 1, β = {t1.beta:g}: stable orbits")]
    if "table1-beta8e-4" in orb:
        panels.append((t8, [o for o in orb["table1-beta8e-4"] if o.m <= 2], f"Table 1, β = {t8.beta:g}: stable orbits, m <= 2"))
    paths.append(_save(orbit_phase_figure(panels), out / "fig3_orbits_table1.png"))
    ld = run_params("low-damping")
    ld_orbits = [o for o in orb["low-damping"] if o.n_minus == 0 and o.n_plus == 1]
    paths.append(_save(orbit_phase_figure([(ld, ld_orbits, f"δ = {ld.delta:g}: stable P(m,1,0) orbits (Fig. 4)"),
                                           (ld, orb["low-damping"], f"δ = {ld.delta:g}: all stable orbits found")]),
                       out / "fig4_orbits_low_damping.png"))
    for run in ("table1", "low-damping"):
        d = out / f"strobe_{run}"
        if (d / "result.npz").exists():
            ens, meta = det.load_ensemble(d)
            first = ens.n_periods - ens.theta.shape[1] + 2
            paths.append(_save(stroboscopic_figure(
                ens.theta[:, 1:], ens.phi[:, 1:], run_params(run), orb.get(run, ()),
                title=f"{run}: phase-0 points of {ens.theta.shape[0]} starts, periods {first}..{ens.n_periods}"),
                out / f"strobe_{run}.png"))
        d = out / f"basin_{run}"
        if (d / "result.npz").exists():
            bm, meta = basins.load_basin(d)
            paths.append(_save(basin_figure(bm, run_params(run), title=f"{run}: basins of attraction (starts at phase 0, "
                                                                      f"<= {bm.n_periods} periods)"),
                               out / f"basin_{run}.png"))
    for pth in paths:
        progress(f"wrote {pth}")
    return paths


def make_deterministic_figures(out="outputs/deterministic", quick=False, progress=print, **kw):
    """Compute, then plot, all deterministic figures into ``out``; returns the PNG paths."""
    compute_deterministic(out, quick=quick, progress=progress, **kw)
    return plot_deterministic(out, progress=progress)
