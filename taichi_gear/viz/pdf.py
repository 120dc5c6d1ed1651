"""Figures of PDFs: heat maps (Fig. 6 style), marginals (Figs. 7, 8, 11, 12). Matplotlib only; no computation.

All functions take plain arrays (``theta`` (Nθ,), ``phi`` (NΦ,), ``pdf`` (Nθ, NΦ)) and ``beta`` for the ±β lines,
and return the matplotlib Figure; callers save it.
"""
from __future__ import annotations

import numpy as np

__all__ = ["pdf_image", "draw_pdf", "marginals_figure", "LOG_DECADES"]

LOG_DECADES = 4.0   # a log colour scale shows this many decades below the maximum


def _mpl():
    import matplotlib
    if matplotlib.get_backend().lower() not in ("agg", "pdf", "svg"):
        try:
            matplotlib.use("Agg")
        except Exception:  # an interactive session keeps its backend
            pass
    import matplotlib.pyplot as plt
    return plt


def _sci_axes(ax):
    from matplotlib.ticker import MaxNLocator
    ax.xaxis.set_major_locator(MaxNLocator(5))
    ax.ticklabel_format(axis="both", style="sci", scilimits=(-2, 3))


def draw_pdf(ax, theta, phi, pdf, beta, *, log=False, vmax=None, title=None, colorbar=True):
    """Heat map of pdf(Θ, Φ) on ``ax`` with Θ = ±β marked; colour bar with values (the paper omitted them)."""
    from matplotlib.colors import LogNorm, Normalize
    z = np.asarray(pdf, dtype=float).T
    vmax = float(np.nanmax(z)) if vmax is None else vmax
    if not np.isfinite(vmax) or vmax <= 0:
        vmax = 1.0
    if log:
        norm = LogNorm(vmin=vmax * 10 ** -LOG_DECADES, vmax=vmax)
        z = np.where(z > vmax * 10 ** -LOG_DECADES, z, np.nan)
    else:
        norm = Normalize(vmin=0.0, vmax=vmax)
    ext = [theta[0] - 0.5 * (theta[1] - theta[0]), theta[-1] + 0.5 * (theta[1] - theta[0]),
           phi[0] - 0.5 * (phi[1] - phi[0]), phi[-1] + 0.5 * (phi[1] - phi[0])]
    im = ax.imshow(z, origin="lower", aspect="auto", extent=ext, cmap="jet", norm=norm, interpolation="nearest")
    for s in (-beta, beta):
        ax.axvline(s, color="w", lw=0.8, ls="--")
    ax.set_xlabel("Θ")
    ax.set_ylabel("dΘ/dt")
    _sci_axes(ax)
    if title:
        ax.set_title(title, fontsize=9)
    if colorbar:
        ax.figure.colorbar(im, ax=ax, label="p(Θ, dΘ/dt)")
    return im


def pdf_image(theta, phi, pdf, beta, *, log=False, vmax=None, title=None, figsize=(6, 4.5), dpi=100):
    plt = _mpl()
    fig, ax = plt.subplots(figsize=figsize, dpi=dpi, layout="constrained")
    draw_pdf(ax, theta, phi, pdf, beta, log=log, vmax=vmax, title=title)
    return fig


def marginals_figure(theta, phi, curves, beta, *, title=None, figsize=(9, 3.6)):
    """Marginals of Θ and dΘ/dt for several PDFs: ``curves`` is a list of (label, pdf (Nθ, NΦ)) or
    (label, (marg_theta, marg_phi)), each normalised on the grid before plotting."""
    plt = _mpl()
    dth, dph = theta[1] - theta[0], phi[1] - phi[0]
    fig, (a1, a2) = plt.subplots(1, 2, figsize=figsize, layout="constrained")
    styles = ["-", "--", "-.", ":", (0, (5, 1, 1, 1, 1, 1))]
    for i, (label, c) in enumerate(curves):
        if isinstance(c, tuple):
            mt, mp = (np.asarray(x, dtype=float) for x in c)
        else:
            c = np.asarray(c, dtype=float)
            mt, mp = c.sum(1) * dph, c.sum(0) * dth
        mt = mt / (mt.sum() * dth)
        mp = mp / (mp.sum() * dph)
        ls = styles[i % len(styles)]
        a1.plot(theta, mt, ls=ls, label=label)
        a2.plot(phi, mp, ls=ls, label=label)
    for s in (-beta, beta):
        a1.axvline(s, color="k", lw=0.6, ls=":")
    a1.set_xlabel("Θ"); a1.set_ylabel("p(Θ)")
    a2.set_xlabel("dΘ/dt"); a2.set_ylabel("p(dΘ/dt)")
    _sci_axes(a1)
    _sci_axes(a2)
    a2.legend(fontsize=7)
    if title:
        fig.suptitle(title, fontsize=10)
    return fig
