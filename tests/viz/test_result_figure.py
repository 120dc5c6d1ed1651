"""The result figure's mass panel: the mass defect 1 − mass on a readable scale, or a number where the mass is flat
to round-off (no offset such as 1e-13 + 1.000000027 on an axis)."""
import numpy as np

from taichi_gear.grid import default_grid
from taichi_gear.io import save_result
from taichi_gear.params import preset
from taichi_gear.viz.result import result_figure


def _gauss(g):
    T, P = g.mesh()
    z = np.exp(-(T / 3e-4) ** 2 - (P / 2e-3) ** 2)
    return z / (z.sum() * g.cell_area)


def test_stationary_mass_flat_to_roundoff_is_a_number_not_a_plot(tmp_path):
    p = preset("table1")
    g = default_grid(p, (32, 24))
    pdf = _gauss(g) * 1.000000027
    rng = np.random.default_rng(0)
    phases = np.stack([pdf * (1 + 1e-13 * rng.standard_normal()) for _ in range(8)])
    save_result(tmp_path / "st", dict(theta=g.theta, phi=g.phi, pdf=pdf, pdf_mean=pdf, phases=phases),
                dict(kind="stationary", params=p.to_dict(), status="ok"))
    fig, s = result_figure(tmp_path / "st")
    assert s["mass_panel"] == "flat"
    texts = [t.get_text() for a in fig.axes for t in a.texts]
    assert any("1.000000027" in t and "round-off" in t for t in texts)


def test_pi_mass_defect_is_plotted_without_an_offset(tmp_path):
    p = preset("table1")
    g = default_grid(p, (32, 24))
    pdf = _gauss(g)
    n = 20
    mass = 1.0 - np.linspace(0, 2e-4, n) + 1e-13
    save_result(tmp_path / "pi", dict(theta=g.theta, phi=g.phi, pdf=pdf, pdf_mean=pdf, mass=mass,
                                      step_times=np.arange(1, n + 1) * 0.25, neg_mass=np.zeros(n)),
                dict(kind="pi", params=p.to_dict(), status="ok", periods=5))
    fig, s = result_figure(tmp_path / "pi")
    assert s["mass_panel"] == "defect"
    fig.canvas.draw()
    ax = next(a for a in fig.axes if a.get_ylabel().startswith("mass defect"))
    assert "+" not in ax.yaxis.get_offset_text().get_text()      # no offset: at most a power of ten
    lo, hi = ax.get_ylim()
    assert lo < 1e-5 and 1.5e-4 < hi < 1e-3          # the defect's own scale, not round-off about 1
