"""The demo's summary figure: PDFs side by side on one Θ and dΘ/dt range, each titled with its status and
P(Θ > β) (with its ± where the result has one), and below them the marginals of all. Matplotlib only."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from taichi_gear.viz.maps import value_text
from taichi_gear.viz.pdf import draw_pdf, pyplot

__all__ = ["SummaryPanel", "summary_figure", "p_upper_text"]


@dataclass(frozen=True)
class SummaryPanel:
    """One PDF of the summary: ``pdf`` (Nθ, NΦ) on ``grid``, its ``status``, and ``p_upper`` = P(Θ > β) with its
    ``p_upper_err`` (None where the result has none) and a ``note`` (e.g. the period mean of a stationary PDF)."""

    label: str
    grid: object
    pdf: np.ndarray
    status: str
    p_upper: float | None = None
    p_upper_err: float | None = None
    note: str = ""


def p_upper_text(p, err=None) -> str:
    """'P(Θ > β) = 0.570 ± 0.001', or without ± where there is no error."""
    return "P(Θ > β) = " + value_text(float(p), err, ".4f")


def _panel(x) -> SummaryPanel:
    return x if isinstance(x, SummaryPanel) else SummaryPanel(*x)


def summary_figure(path, beta, parts, title, cmap=None):
    """Write the summary of ``parts`` (``SummaryPanel``s, or (label, grid, pdf, status) tuples) to ``path``.

    The PDF panels share one Θ and one dΘ/dt range (the union of the grids; where a grid ends the panel shows
    zero density), so that the eye compares like with like."""
    parts = [_panel(x) for x in parts]
    plt = pyplot()
    n = len(parts)
    fig = plt.figure(figsize=(6 * max(n, 2), 8.5), layout="constrained")
    gs = fig.add_gridspec(2, 2 * max(n, 2))
    w = 2 * max(n, 2) // n
    th_lo = min(x.grid.theta_min for x in parts)
    th_hi = max(x.grid.theta_max for x in parts)
    ph_lo = min(x.grid.phi_min for x in parts)
    ph_hi = max(x.grid.phi_max for x in parts)
    for i, x in enumerate(parts):
        ax = fig.add_subplot(gs[0, i * w:(i + 1) * w])
        head = f"{x.label} ({x.status})"
        if x.p_upper is not None:
            head += "\n" + p_upper_text(x.p_upper, x.p_upper_err) + (f"; {x.note}" if x.note else "")
        im = draw_pdf(ax, x.grid.theta, x.grid.phi, x.pdf, beta, title=head, cmap=cmap)
        ax.set_facecolor(im.cmap(0.0))   # beyond this result's grid: zero density
        ax.set_xlim(th_lo, th_hi)
        ax.set_ylim(ph_lo, ph_hi)
    half = max(n, 2)
    a1, a2 = fig.add_subplot(gs[1, :half]), fig.add_subplot(gs[1, half:])
    styles = ["-", "--", "-.", ":"]
    for i, x in enumerate(parts):
        g = x.grid
        mt, mp = x.pdf.sum(1) * g.dphi, x.pdf.sum(0) * g.dtheta
        a1.plot(g.theta, mt, ls=styles[i % 4], label=x.label)
        a2.plot(g.phi, mp, ls=styles[i % 4], label=x.label)
    for s, lab in ((-beta, "−β"), (beta, "+β")):
        a1.axvline(s, color="k", lw=0.6, ls=":")
        a1.text(s, 0.98, lab, transform=a1.get_xaxis_transform(), ha="center", va="top", fontsize=8)
    a1.set_xlim(th_lo, th_hi)
    a2.set_xlim(ph_lo, ph_hi)
    a1.set_xlabel("Θ"); a1.set_ylabel("p(Θ)"); a1.set_title("marginal of Θ", fontsize=9)
    a2.set_xlabel("dΘ/dt"); a2.set_ylabel("p(dΘ/dt)"); a2.set_title("marginal of dΘ/dt", fontsize=9)
    for a in (a1, a2):
        a.ticklabel_format(axis="both", style="sci", scilimits=(-2, 3))
        a.axhline(0, color="0.6", lw=0.5)
        a.legend(fontsize=8, loc="upper left")
    fig.suptitle(title, fontsize=10)
    if path is None:
        return fig
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
