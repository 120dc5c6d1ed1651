"""Sweep maps built from a small hand-made dataset: the colour-bar label, the ± of each cell, labels that never
overlap, equal log-axis cells, unreliable points hatched and Monte Carlo stand-ins tagged."""
import itertools

import numpy as np
import pytest
import xarray as xr

from taichi_gear.viz.maps import _edges, plot_line, plot_map, value_text


def _dataset(nx=5, ny=5):
    delta = np.geomspace(3e-5, 3e-3, nx)
    eps = np.geomspace(1e-5, 1e-3, ny)
    rng = np.random.default_rng(3)
    mu = rng.uniform(0.3, 0.9, (nx, ny))
    est = rng.uniform(0.001, 0.03, (nx, ny))
    q = np.where(est > 0.02, "unreliable", np.where(est > 0.01, "warning", "ok")).astype(object)
    method = np.where(q == "unreliable", "MC", "PI").astype(object)
    dims = ("delta", "eps")
    return xr.Dataset(dict(mass_upper=(dims, mu), error_estimate=(dims, est), result_status=(dims, q),
                           method=(dims, method), regime=(dims, np.full((nx, ny), "one-sided impacts (upper)",
                                                                        dtype=object))),
                      coords=dict(delta=delta, eps=eps), attrs=dict(job="stationary", varied="delta,eps"))


def _visible_boxes(fig):
    ax = fig.axes[0]
    fig.canvas.draw()
    r = fig.canvas.get_renderer()
    return [t.get_window_extent(r) for t in ax.texts if t.get_visible() and t.get_text().strip()
            and t.get_transform() == ax.transData]


def test_map_colorbar_errors_tags_and_hatches(tmp_path):
    ds = _dataset()
    fig = plot_map(ds, x="delta", y="eps", metric="mass_upper", path=tmp_path / "m.png", overlay="regime")
    ax, cb = fig.axes
    assert cb.get_ylabel().startswith("P(Θ > β)") and "mass_upper" not in cb.get_ylabel()
    texts = [t.get_text() for t in ax.texts if t.get_visible()]
    assert any("±" in t for t in texts)
    assert sum(t.strip() == "MC" for t in texts) == int((ds["method"] == "MC").sum())
    hatched = [p for p in ax.patches if p.get_hatch() == "/"]
    assert len(hatched) == int((ds["result_status"] == "unreliable").sum()) > 0
    legend = [t.get_text() for t in fig.legends[0].get_texts()]
    assert "result unreliable" in legend and "Monte Carlo stand-in" in legend


@pytest.mark.parametrize("figsize", [(6.4, 4.8), (3.2, 2.4)])
def test_map_labels_never_overlap(figsize):
    ds = _dataset(7, 6)
    fig = plot_map(ds, x="delta", y="eps", metric="mass_upper", overlay="regime", figsize=figsize)
    boxes = _visible_boxes(fig)
    assert boxes
    for a, b in itertools.combinations(boxes, 2):
        assert not a.overlaps(b), (a, b)


def test_log_axis_cells_have_equal_widths():
    v = np.geomspace(3e-5, 3e-3, 5)
    e = _edges(v, True)
    np.testing.assert_allclose(np.diff(np.log10(e)), 0.5, rtol=1e-12)
    np.testing.assert_allclose(e[1:-1], np.sqrt(v[1:] * v[:-1]), rtol=1e-12)   # geometric midpoints


def test_value_text_rounds_to_its_error():
    assert value_text(0.57041, 0.0017) == "0.570 ± 0.002"
    assert value_text(0.57041, 0.096) == "0.6 ± 0.1"
    assert value_text(0.57041, float("nan")) == "0.57"
    assert value_text(float("nan"), 0.01) == "n/a"


def test_line_plot_names_the_metric_and_draws_errors():
    ds = _dataset().isel(eps=[0])
    fig = plot_line(ds, x="delta", metric="mass_upper")
    ax = fig.axes[0]
    assert ax.get_ylabel().startswith("P(Θ > β)")
    assert ax.containers   # the error bars
