"""The demo's summary figure: both PDF panels on one Θ range, P(Θ > β) with its ± in the panel title."""
import numpy as np

from taichi_gear.grid import Grid
from taichi_gear.viz.summary import SummaryPanel, summary_figure


def _pdf(g):
    T, P = g.mesh()
    z = np.exp(-(T / 3e-4) ** 2 - (P / 2e-3) ** 2)
    return z / (z.sum() * g.cell_area)


def test_summary_panels_share_the_theta_range_and_show_the_error(tmp_path):
    a = Grid(theta_min=-1.5e-3, theta_max=1.4e-3, n_theta=40, phi_min=-6e-3, phi_max=6e-3, n_phi=30)
    b = Grid(theta_min=-1.0e-4, theta_max=8e-4, n_theta=36, phi_min=-2e-3, phi_max=2.2e-3, n_phi=20)
    parts = [SummaryPanel("time stepping", a, _pdf(a), "ok", 0.5812, 0.0023),
             SummaryPanel("stationary", b, _pdf(b), "warning", 0.5835, None, "period mean 0.5704 ± 0.0009")]
    fig = summary_figure(None, 6e-4, parts, "test")
    pdf_axes = [ax for ax in fig.axes if ax.images]
    assert len(pdf_axes) == 2
    assert pdf_axes[0].get_xlim() == pdf_axes[1].get_xlim() == (-1.5e-3, 1.4e-3)
    assert pdf_axes[0].get_ylim() == pdf_axes[1].get_ylim()
    titles = [ax.get_title() for ax in pdf_axes]
    assert "P(Θ > β) = 0.581 ± 0.002" in titles[0]
    assert "P(Θ > β) = 0.5835" in titles[1] and "period mean 0.5704 ± 0.0009" in titles[1]
    # the old tuples still draw
    assert summary_figure(tmp_path / "s.png", 6e-4, [("x", a, _pdf(a), "ok")], "t").stat().st_size > 5000
