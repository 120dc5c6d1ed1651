"""Figures of PDFs: heat maps (Fig. 6 style), marginals (Figs. 7, 8, 11, 12). Matplotlib only; no computation.

All functions take plain arrays (``theta`` (Nθ,), ``phi`` (NΦ,), ``pdf`` (Nθ, NΦ)) and ``beta`` for the ±β lines,
and return the matplotlib Figure; callers save it.
"""
from __future__ import annotations

import numpy as np

__all__ = ["pdf_image", "draw_pdf", "marginals_figure", "pyplot", "LOG_DECADES", "DEFAULT_CMAP", "NEGATIVE_COLOUR",
           "negative_summary", "update_pdf"]

LOG_DECADES = 4.0          # a log colour scale shows this many decades below the maximum
DEFAULT_CMAP = "viridis"   # perceptually uniform; 'jet' is the paper's look (--cmap jet)
NEGATIVE_COLOUR = "red"    # cells where the PDF is negative beyond the floor of the colour scale
NEG_MARK_LINEAR = 1e-3     # linear scale: mark p < -this * peak (smaller magnitudes are invisible on the scale)


def negative_summary(pdf, cell_area) -> dict:
    """Most negative value, its ratio to the peak, and the negative mass of a PDF on the grid."""
    z = np.asarray(pdf, dtype=float)
    peak = float(np.max(z)) if z.size else 0.0
    mn = float(np.min(z)) if z.size else 0.0
    return dict(min_value=mn, min_over_peak=mn / peak if peak > 0 else 0.0,
                negative_mass=float(-np.minimum(z, 0).sum() * cell_area))


def pyplot():
    """``matplotlib.pyplot``, switched to the Agg backend unless the session already draws to a file format or
    an interactive backend it keeps (matplotlib is imported here, on the first figure: it costs ~0.5 s)."""
    import matplotlib  # lazy: matplotlib (~0.5 s), for figures only
    if matplotlib.get_backend().lower() not in ("agg", "pdf", "svg"):
        try:
            matplotlib.use("Agg")
        except Exception:  # an interactive session keeps its backend
            pass
    import matplotlib.pyplot as plt  # lazy: matplotlib (~0.5 s), for figures only
    return plt


def _sci_axes(ax):
    from matplotlib.ticker import MaxNLocator  # lazy: matplotlib (~0.5 s), for figures only
    ax.xaxis.set_major_locator(MaxNLocator(5))
    ax.ticklabel_format(axis="both", style="sci", scilimits=(-2, 3))


def _layers(pdf, vmax, log):
    """(shown values (NΦ, Nθ) with NaN below the scale, negative-cell mask layer, vmax, floor) of a PDF."""
    z = np.asarray(pdf, dtype=float).T
    vmax = float(np.nanmax(z)) if vmax is None else vmax
    if not np.isfinite(vmax) or vmax <= 0:
        vmax = 1.0
    floor = vmax * (10 ** -LOG_DECADES if log else NEG_MARK_LINEAR)
    neg = z < -floor
    zs = np.where(z > vmax * 10 ** -LOG_DECADES, z, np.nan) if log else np.where(z < 0, np.nan, z)
    return zs, np.where(neg, 1.0, np.nan), vmax, floor, float(np.min(z)) if z.size else 0.0


def _colorbar_label(neg_any, floor, vmax, zmin, scale_note=None):
    label = "p(Θ, dΘ/dt)" + (f", {scale_note}" if scale_note else "")
    if neg_any:
        label += f"\n{NEGATIVE_COLOUR}: p < {-floor / vmax:.0e}·peak (min {zmin / vmax:.1%} of peak)"
    return label


def draw_pdf(ax, theta, phi, pdf, beta, *, log=False, vmax=None, title=None, colorbar=True, cmap=None,
             negative_layer=False, scale_note=None):
    """Heat map of pdf(Θ, Φ) on ``ax`` with Θ = ±β marked and labelled; colour bar with values.

    ``cmap`` defaults to a perceptually uniform map (``DEFAULT_CMAP``; 'jet' gives the paper's look).
    Negative values (B-spline PI undershoots) are not clipped silently: cells below −floor are painted
    ``NEGATIVE_COLOUR`` (floor: ``NEG_MARK_LINEAR`` of the peak, or the bottom of the log scale) and the
    colour bar says how negative the PDF gets. ``negative_layer``: draw that layer even when empty (so that
    ``update_pdf`` can fill it in later frames). ``scale_note``: how ``vmax`` was chosen, in the colour-bar label;
    values above ``vmax`` saturate (the bar's arrow).
    """
    import matplotlib  # lazy: matplotlib (~0.5 s), for figures only
    from matplotlib import patheffects
    from matplotlib.colors import ListedColormap, LogNorm, Normalize
    zs, negl, vmax, floor, zmin = _layers(pdf, vmax, log)
    neg_any = bool(np.isfinite(negl).any())
    cm = matplotlib.colormaps[cmap or DEFAULT_CMAP]
    if log:
        norm = LogNorm(vmin=vmax * 10 ** -LOG_DECADES, vmax=vmax)
        cm = cm.with_extremes(bad=cm(0.0), under=cm(0.0))   # below the scale: the map's lowest colour
    else:
        norm = Normalize(vmin=0.0, vmax=vmax)
        cm = cm.with_extremes(bad=cm(0.0))
    ext = [theta[0] - 0.5 * (theta[1] - theta[0]), theta[-1] + 0.5 * (theta[1] - theta[0]),
           phi[0] - 0.5 * (phi[1] - phi[0]), phi[-1] + 0.5 * (phi[1] - phi[0])]
    im = ax.imshow(zs, origin="lower", aspect="auto", extent=ext, cmap=cm, norm=norm, interpolation="nearest")
    if neg_any or negative_layer:
        ax.imshow(negl, origin="lower", aspect="auto", extent=ext,
                  cmap=ListedColormap([NEGATIVE_COLOUR]), vmin=0, vmax=1, interpolation="nearest")
    outline = [patheffects.withStroke(linewidth=2.2, foreground="k")]
    for s, lab in ((-beta, "−β"), (beta, "+β")):
        ax.axvline(s, color="w", lw=0.9, ls="--", path_effects=outline)
        ax.text(s, 0.98, lab, transform=ax.get_xaxis_transform(), ha="center", va="top", fontsize=8, color="w",
                path_effects=outline)
    ax.set_xlabel("Θ")
    ax.set_ylabel("dΘ/dt")
    _sci_axes(ax)
    if title:
        ax.set_title(title, fontsize=9)
    if colorbar:
        extend = "max" if float(np.nanmax(np.asarray(pdf, dtype=float))) > vmax * (1 + 1e-12) else "neither"
        ax.figure.colorbar(im, ax=ax, label=_colorbar_label(neg_any, floor, vmax, zmin, scale_note), extend=extend)
    return im


def update_pdf(ax, pdf, *, log=False, vmax, title=None, scale_note=None):
    """Show another PDF in an axes drawn by ``draw_pdf(..., negative_layer=True)``, on the colour scale up to
    ``vmax`` (None: the PDF's own peak): the cheap path for animation frames."""
    zs, negl, vmax, floor, zmin = _layers(pdf, vmax, log)
    norm = ax.images[0].norm
    if norm.vmax != vmax:   # a scale per frame: the colour bar follows the norm
        norm.vmin, norm.vmax = (vmax * 10 ** -LOG_DECADES if log else 0.0), vmax
    ax.images[0].set_data(zs)
    ax.images[1].set_data(negl)
    if title is not None:
        ax.set_title(title, fontsize=9)
    cb = ax.images[0].colorbar
    if cb is not None:
        cb.set_label(_colorbar_label(bool(np.isfinite(negl).any()), floor, vmax, zmin, scale_note))


def pdf_image(theta, phi, pdf, beta, *, log=False, vmax=None, title=None, figsize=(6, 4.5), dpi=100):
    plt = pyplot()
    fig, ax = plt.subplots(figsize=figsize, dpi=dpi, layout="constrained")
    draw_pdf(ax, theta, phi, pdf, beta, log=log, vmax=vmax, title=title)
    return fig


def marginals_figure(theta, phi, curves, beta, *, title=None, figsize=(9, 3.6)):
    """Marginals of Θ and dΘ/dt for several PDFs: ``curves`` is a list of (label, pdf (Nθ, NΦ)) or
    (label, (marg_theta, marg_phi)), each normalised on the grid before plotting."""
    plt = pyplot()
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
