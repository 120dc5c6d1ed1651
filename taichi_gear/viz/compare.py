"""Figures of a comparison of two results (``analysis.compare.Comparison``): the marginals overlaid (Figs. 7, 8).

Matplotlib only; no computation (the distances and the verdict come with the ``Comparison``).
"""
from __future__ import annotations

from pathlib import Path

from taichi_gear.viz.pdf import marginals_figure, pyplot

__all__ = ["plot_comparison"]


def plot_comparison(c, path):
    """Overlay of the Θ and Φ marginals of both results of ``c`` (an ``analysis.compare.Comparison``; Fig. 7/8
    style), saved to ``path`` (matplotlib Agg)."""
    g = c.a.grid
    A = g.cell_area
    beta = c.a.beta if c.a.beta is not None else (c.b.beta or 0.0)
    fig = marginals_figure(g.theta, g.phi, [(c.a.label, c.a.mass / A), (c.b.label, c.b.mass / A)], beta,
                           title=f"{c.field}: L1 joint {c.l1['joint']:.3g} ({c.verdict})")
    fig.savefig(path, dpi=120)
    pyplot().close(fig)
    return Path(path)
