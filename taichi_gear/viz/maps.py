"""Maps and line plots of a sweep dataset (matplotlib): a metric over one or two varied parameters, with
the points whose status is not ok marked.
"""
from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from taichi_gear.params import ParamError

LOG_AXIS_SPAN = 10.0             # plot_map: an axis is logarithmic if its values are > 0 and max/min >= this


LOG_COLOR_SPAN = 100.0           # plot_map: the colour scale is logarithmic if the values are > 0, max/min >= this
LABEL_FONT = 8.0                 # plot_map: the font of a cell's value, shrunk ...
MIN_LABEL_FONT = 5.0             # ... down to this to fit its cell; a label that does not fit then is left out
LABEL_FILL = 0.9                 # a label may use this fraction of its cell's width and height
TAG_FONT = 5.5                   # the "MC" tag of a Monte Carlo stand-in, in the cell's upper left corner


# axis labels of the maps: the symbol and what it is
AXIS_LABELS = {"beta": "β (half backlash)", "delta": "δ (damping)", "eps": "ε (forcing amplitude)",
               "kappa": "κ (mesh stiffness)", "lam": "λ (noise strength)"}

# colour-bar labels of the sweep metrics: the engineering name and its symbol. The commands print the same metrics
# with commands.lines.METRIC_LABELS; figures sit a floor below the commands (scripts/check_layout.py), so the
# figure names live here
METRIC_LABELS = {
    "mass_upper": "P(Θ > β), drive-side contact", "mass_lower": "P(Θ < −β), back-side contact",
    "mass_free": "P(|Θ| ≤ β), free play",
    "impacts_upper": "ν₊, drive-side impacts per period", "impacts_lower": "ν₋, back-side impacts per period",
    "force_mean": "E[F], mean mesh force", "force_std": "σ_F, std of the mesh force",
    "relaxation_periods": "τ, slowest transient 1/e (periods)", "mixing_periods": "τ_mix, mixing time (periods)",
    "error_estimate": "error estimate, L1 of the PDF", "n_maxima": "maxima of the PDF at phase 0",
    "n_maxima_max": "maxima of the PDF over the period", "secondary_mass": "mass outside the main peak",
    "regime_code": "regime", "gear_force_rms": "F_rms, rms mesh force", "gear_force_q999": "F₀.₉₉₉, 99.9 % mesh force",
    "gear_dynamic_factor": "DF = F₀.₉₉₉ / F_static, dynamic factor",
    "gear_dte_rms": "DTE_rms, rms transmission error", "gear_separations_per_period": "separations per period",
    "gear_backside_impacts_per_period": "back-side impacts per period",
    "gear_contact_loss_per_cycle": "P(contact loss per mesh cycle)",
}
PROBABILITY_METRICS = ("mass_upper", "mass_lower", "mass_free")   # half the L1 estimate bounds their error


def metric_label(metric: str) -> str:
    """The colour-bar label of a sweep metric: 'P(Θ > β), drive-side contact' for 'mass_upper'; the name itself
    for a metric without one."""
    return METRIC_LABELS.get(metric, metric)


def metric_errors(ds, metric):
    """The ± of each point's ``metric`` (a DataArray), or None: the variable ``<metric>_error`` when the dataset
    has one, else for a probability half the point's ``error_estimate`` (an L1 distance of two PDFs bounds twice
    the difference of any probability)."""
    if f"{metric}_error" in ds.data_vars:
        return ds[f"{metric}_error"]
    if metric in PROBABILITY_METRICS and "error_estimate" in ds.data_vars:
        return 0.5 * ds["error_estimate"]
    return None


def value_text(v, err=None, fmt=".3g") -> str:
    """A cell's value: 'n/a' when not finite; with a finite ± 'v ± e', e to one significant digit and v to the
    same decimal place (no digits the error makes meaningless); else ``format(v, fmt)``."""
    if not np.isfinite(v):
        return "n/a"
    if err is None or not np.isfinite(err) or err <= 0:
        return format(v, fmt)
    d = max(0, -int(np.floor(np.log10(err))))
    e = round(float(err), d)
    if e >= 10 ** (1 - d):           # 0.096 rounds to 0.1: one digit fewer
        d = max(0, d - 1)
    return f"{v:.{d}f} ± {err:.{d}f}"


def trust_of(ds):
    """The per-point trust variable of a sweep dataset: ``result_status`` ('ok', 'warning', 'unreliable'), else a
    ``status`` that holds those words; None when there is neither."""
    for name in ("result_status", "status"):
        if name in ds.data_vars and any(str(v) in ("ok", "warning", "unreliable") for v in np.ravel(ds[name].values)):
            return ds[name]
    return None


def _edges(v, log):
    """Cell edges around sorted centres ``v`` (geometric midpoints on a log axis)."""
    x = np.log10(v) if log else np.asarray(v, dtype=float)
    if len(x) == 1:
        half = 0.5 if log else (0.5 * abs(x[0]) if x[0] != 0 else 0.5)
        e = np.array([x[0] - half, x[0] + half])
    else:
        mid = 0.5 * (x[1:] + x[:-1])
        e = np.concatenate([[x[0] - (mid[0] - x[0])], mid, [x[-1] + (x[-1] - mid[-1])]])
    return 10.0**e if log else e


def _spans_decades(v, span=LOG_AXIS_SPAN):
    v = np.asarray(v, dtype=float)
    v = v[np.isfinite(v)]
    return v.size > 0 and bool(np.all(v > 0)) and v.max() / v.min() >= span * (1 - 1e-9)  # 3e-4/3e-5 < 10


def plot_map(ds, x="delta", y="eps", metric="mass_upper", path=None, *, overlay=None, select=None, log_x=None,
             log_y=None, log_color=None, fmt=".3g", cmap="viridis", title=None, figsize=(6.4, 4.8), dpi=120):
    """Heat map of a numeric metric over two varied parameters, the value written in each cell.

    The colour bar names the metric (``METRIC_LABELS``); a cell's value carries its ± where the dataset has one
    (``metric_errors``); labels shrink to fit their cells and never overlap (one that cannot fit is left out);
    on a log axis the cell edges are the geometric midpoints (equal widths for log-spaced values). Points whose
    ``result_status`` is unreliable are hatched red, warnings dotted orange; points whose ``method`` is 'MC' (a
    Monte Carlo stand-in) carry a small "MC" tag.

    Parameters
    ----------
    ds : xarray.Dataset
        A sweep dataset (``run_sweep`` / ``load_sweep``).
    x, y : str
        Varied parameters on the horizontal and vertical axis.
    metric : str
        A numeric data variable with dims including x and y (e.g. 'mass_upper', 'impacts_upper').
    path : path or None
        Where to save the figure (PNG by extension); None: only return it.
    overlay : str, xarray.DataArray, dict or array, optional
        A string per point, written under the value: the name of a string variable of ``ds`` (e.g. 'regime'),
        a DataArray over (x, y), a dict {(x value, y value): text}, or an array shaped (len(ds[x]), len(ds[y]))
        in the dataset's order (e.g. the deterministic orbit class 'P(1,1,0)').
    select : dict, optional
        Values of the other varied parameters (``ds.sel``); dims of size 1 are dropped without it.
    log_x, log_y, log_color : bool or None
        Logarithmic axis / colour scale; None: when the values are positive and max/min >= LOG_AXIS_SPAN.

    Returns
    -------
    matplotlib.figure.Figure
    """
    import matplotlib  # lazy: matplotlib (~0.5 s), for figures only
    from matplotlib.figure import Figure

    _check_map_args(ds, x, y, metric)
    ov = _overlay(ds, overlay, x, y)

    def reduce(da):
        return _on_axes(da, x, y, select)

    z = reduce(ds[metric])
    xv, yv = z[x].values.astype(float), z[y].values.astype(float)
    lx = _spans_decades(xv) if log_x is None else bool(log_x)
    ly = _spans_decades(yv) if log_y is None else bool(log_y)
    zz = z.values.astype(float)
    norm = _colour_norm(zz, _spans_decades(zz, LOG_COLOR_SPAN) if log_color is None else bool(log_color))
    fig = Figure(figsize=figsize, dpi=dpi, layout="constrained")
    ax = fig.add_subplot()
    cm = matplotlib.colormaps[cmap].with_extremes(bad="0.8")  # failed points grey
    mesh = ax.pcolormesh(_edges(xv, lx), _edges(yv, ly), np.ma.masked_invalid(zz), cmap=cm, norm=norm,
                         shading="flat")
    ax.set_xscale("log" if lx else "linear")
    ax.set_yscale("log" if ly else "linear")
    err_da = metric_errors(ds, metric)
    cells = dict(z=zz, errs=reduce(err_da).values.astype(float) if err_da is not None else np.full(zz.shape, np.nan),
                 overlay=reduce(ov).values if ov is not None else None,
                 method=reduce(ds["method"]).values if "method" in ds.data_vars else None)
    ex, ey = _edges(xv, lx), _edges(yv, ly)
    labels, tags = _cell_labels(ax, cm, norm, xv, yv, ex, ey, fmt, **cells)
    q = trust_of(ds)
    handles = _trust_patches(ax, reduce(q).values, ex, ey) if q is not None else []
    if tags:
        from matplotlib.lines import Line2D  # lazy: matplotlib (~0.5 s), for figures only
        handles.append(Line2D([], [], ls="none", marker="$MC$", markersize=9, color="k",
                              label="Monte Carlo stand-in"))
    if handles:
        fig.legend(handles=handles, loc="outside lower center", fontsize=7, ncol=len(handles), frameon=False)
    ax.set_xticks(xv, [f"{v:.3g}" for v in xv], rotation=30 if len(xv) > 4 else 0)
    ax.set_yticks(yv, [f"{v:.3g}" for v in yv])
    ax.minorticks_off()
    ax.set_xlabel(AXIS_LABELS.get(x, x))
    ax.set_ylabel(AXIS_LABELS.get(y, y))
    fig.colorbar(mesh, ax=ax, label=metric_label(metric))
    ax.set_title(title if title is not None else f"{metric_label(metric)} (job {ds.attrs.get('job', '?')})",
                 fontsize=10)
    _fit_labels(fig, ax, labels, tags, ex, ey, fmt)
    if path is not None:
        fig.savefig(path)
    return fig


def _check_map_args(ds, x, y, metric):
    """ParamError unless x and y are two different varied parameters and ``metric`` a numeric variable."""
    for name in (x, y):
        if name not in ds.dims or name in ("theta", "phi"):
            raise ParamError(f"plot_map: {name!r} is not a varied parameter of the sweep; "
                             f"varied: {ds.attrs.get('varied', '')}")
    if x == y:
        raise ParamError("plot_map: x and y must be different parameters")
    if metric not in ds.data_vars or ds[metric].dtype.kind not in "fiu":
        numeric = [k for k in ds.data_vars if ds[k].dtype.kind in "fiu" and set(ds[k].dims) <= set(ds.attrs.get(
            "varied", "").split(","))]
        raise ParamError(f"plot_map: metric {metric!r} is not a numeric variable; numeric: {', '.join(numeric)}")


def _overlay(ds, overlay, x, y):
    """``plot_map``'s overlay as a DataArray over the dataset's own (unsorted) coordinates, or None."""
    import xarray as xr  # lazy: xarray (~0.7 s)
    if overlay is None:
        return None
    if isinstance(overlay, str):
        if overlay not in ds:
            raise ParamError(f"plot_map: overlay variable {overlay!r} is not in the dataset")
        return ds[overlay]
    if isinstance(overlay, xr.DataArray):
        return overlay
    if isinstance(overlay, Mapping):
        arr = np.full((ds.sizes[x], ds.sizes[y]), "", dtype=object)
        xs, ys = [float(v) for v in ds[x].values], [float(v) for v in ds[y].values]
        for (xv, yv), text in overlay.items():
            try:
                arr[xs.index(float(xv)), ys.index(float(yv))] = str(text)
            except ValueError:
                raise ParamError(f"plot_map: overlay point ({xv}, {yv}) is not a sweep point") from None
    else:
        arr = np.asarray(overlay, dtype=object)
        if arr.shape != (ds.sizes[x], ds.sizes[y]):
            raise ParamError(f"plot_map: overlay shape {arr.shape} != ({ds.sizes[x]}, {ds.sizes[y]}) ({x}, {y})")
    return xr.DataArray(arr, dims=(x, y), coords={x: ds[x], y: ds[y]})


def _on_axes(da, x, y, select):
    """``da`` at the ``select``ed values of the other parameters (each must then have one value), sorted along x
    and y, shaped (len y, len x)."""
    if select:
        da = da.sel({k: v for k, v in select.items() if k in da.dims})
    extra = [d for d in da.dims if d not in (x, y)]
    for d in extra:
        if da.sizes[d] != 1:
            raise ParamError(f"plot_map: parameter {d!r} has {da.sizes[d]} values; choose one with select=")
    if extra:
        da = da.squeeze(extra, drop=True)
    return da.sortby([x, y]).transpose(y, x)


def _colour_norm(zz, log):
    """The colour scale over the finite values (logarithmic where ``log``; a flat map gets a unit range)."""
    from matplotlib.colors import LogNorm, Normalize  # lazy: matplotlib (~0.5 s), for figures only
    finite = zz[np.isfinite(zz)]
    if log:
        return LogNorm(vmin=finite.min(), vmax=finite.max())
    lo, hi = (finite.min(), finite.max()) if finite.size else (0.0, 1.0)
    return Normalize(vmin=lo, vmax=hi if hi > lo else lo + (abs(lo) or 1.0))


def _cell_labels(ax, cm, norm, xv, yv, ex, ey, fmt, *, z, errs, overlay, method):
    """({(j, i): (text, lines, value)}, {(j, i): tag}): each cell's value (with its ± and overlay line) in black or
    white by the luminance of its colour, and the "MC" tag of a Monte Carlo stand-in in its upper left corner."""
    labels, tags = {}, {}
    for j, yc in enumerate(yv):
        for i, xc in enumerate(xv):
            v = z[j, i]
            r, g, b, _ = cm(norm(v)) if np.isfinite(v) else (0.8, 0.8, 0.8, 1)
            colour = "white" if 0.299 * r + 0.587 * g + 0.114 * b < 0.5 else "black"
            lines = [value_text(v, errs[j, i], fmt)]
            if overlay is not None and str(overlay[j, i]):
                lines.append(str(overlay[j, i]))
            t = ax.text(xc, yc, "\n".join(lines), ha="center", va="center", fontsize=LABEL_FONT, color=colour)
            t.set_in_layout(False)   # labels are fitted to the cells after the layout, never the other way
            labels[j, i] = (t, lines, v)
            if method is not None and str(method[j, i]).upper() == "MC":
                tg = ax.text(ex[i], ey[j + 1], " MC", ha="left", va="top", fontsize=TAG_FONT, color=colour,
                             fontweight="bold")
                tg.set_in_layout(False)
                tags[j, i] = tg
    return labels, tags


def _trust_patches(ax, q, ex, ey):
    """The cells whose result is not 'ok' hatched red (unreliable) or outlined orange (warning); the legend handles
    of the kinds present."""
    from matplotlib.patches import Rectangle  # lazy: matplotlib (~0.5 s), for figures only
    style = {"unreliable": dict(hatch="/", edgecolor="red", lw=0.0, fill=False),
             "warning": dict(edgecolor="orange", lw=1.5, fill=False)}
    for j in range(len(ey) - 1):
        for i in range(len(ex) - 1):
            st = str(q[j, i])
            if st in style:
                ax.add_patch(Rectangle((ex[i], ey[j]), ex[i + 1] - ex[i], ey[j + 1] - ey[j], **style[st]))
    return [Rectangle((0, 0), 1, 1, label=f"result {st}", **style[st])
            for st in ("warning", "unreliable") if any(str(v) == st for v in np.ravel(q))]


def _fit_labels(fig, ax, labels, tags, ex, ey, fmt):
    """Shrink each cell's label (down to MIN_LABEL_FONT, then without its overlay line, then with fewer digits) until
    it fits inside LABEL_FILL of its cell and below the cell's "MC" tag (hidden itself in a cell too small for it
    and a label); a label that still does not fit is hidden.
    Measured on the laid-out figure, so no two labels overlap in the saved image."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg  # lazy: matplotlib (~0.5 s), for figures only
    if not isinstance(fig.canvas, FigureCanvasAgg):
        FigureCanvasAgg(fig)
    fig.canvas.draw()
    rend = fig.canvas.get_renderer()
    room = {}
    for (j, i), (t, lines, v) in labels.items():
        (x0, y0), (x1, y1) = ax.transData.transform([(ex[i], ey[j]), (ex[i + 1], ey[j + 1])])
        w, h = LABEL_FILL * abs(x1 - x0), LABEL_FILL * abs(y1 - y0)
        tag = tags.get((j, i))
        if tag is not None:   # the label is centred: keep the tag's height free above and below it
            tb = tag.get_window_extent(rend)
            tag.set_visible(tb.width <= w and 3 * tb.height <= h)
            h -= 2 * tb.height if tag.get_visible() else 0.0
        room[j, i] = (w, h)

    def fits(t, text, size, wh):
        t.set_text("\n".join(text))
        t.set_fontsize(size)
        bb = t.get_window_extent(rend)
        return bb.width <= wh[0] and bb.height <= wh[1]

    sizes = np.arange(LABEL_FONT, MIN_LABEL_FONT - 1e-9, -0.5)
    # one font for every label: the largest at which each cell's value fits (none below MIN_LABEL_FONT) ...
    best = [next((z for z in sizes if fits(t, lines[:1], z, room[k])), None) for k, (t, lines, v) in labels.items()]
    size = min((z for z in best if z is not None), default=MIN_LABEL_FONT)
    # ... and a label that does not fit at it loses its overlay line, then digits, then is left out
    for k, (t, lines, v) in labels.items():
        options = [lines, lines[:1], [format(v, ".2g") if np.isfinite(v) else "n/a"]]
        t.set_visible(any(fits(t, text, size, room[k]) for text in options))


def plot_line(ds, x, metric="mass_upper", path=None, *, select=None, log_x=None, title=None, figsize=(6.4, 4.2),
              dpi=120):
    """A numeric metric against one varied parameter (the ``--map`` of a sweep with a single ``--vary``).

    Points whose result is not 'ok' (``result_status``) are drawn as red (unreliable) or orange (warning)
    crosses and named in the legend; failed points are left out.
    """
    from matplotlib.figure import Figure  # lazy: matplotlib (~0.5 s), for figures only

    if x not in ds.dims or x in ("theta", "phi"):
        raise ParamError(f"plot_line: {x!r} is not a varied parameter of the sweep; varied: {ds.attrs.get('varied', '')}")
    if metric not in ds.data_vars or ds[metric].dtype.kind not in "fiu":
        raise ParamError(f"plot_line: metric {metric!r} is not a numeric variable of the sweep")

    def reduce(da):
        if select:
            da = da.sel({k: v for k, v in select.items() if k in da.dims})
        extra = [d for d in da.dims if d != x]
        for d in extra:
            if da.sizes[d] != 1:
                raise ParamError(f"plot_line: parameter {d!r} has {da.sizes[d]} values; choose one with select=")
        return (da.squeeze(extra, drop=True) if extra else da).sortby(x)

    z = reduce(ds[metric])
    xv, zz = z[x].values.astype(float), z.values.astype(float)
    q = reduce(ds["result_status"]).values if "result_status" in ds else np.full(len(xv), "ok", dtype=object)
    fig = Figure(figsize=figsize, dpi=dpi, layout="constrained")
    ax = fig.add_subplot()
    err_da = metric_errors(ds, metric)
    if err_da is not None:
        ax.errorbar(xv, zz, yerr=reduce(err_da).values.astype(float), fmt="o-", color="C0", capsize=3,
                    label=f"{metric_label(metric)} ± its error")
    else:
        ax.plot(xv, zz, "o-", color="C0", label=metric_label(metric))
    for st, col in (("warning", "orange"), ("unreliable", "red")):
        sel = np.array([str(v) == st for v in q])
        if sel.any():
            ax.plot(xv[sel], zz[sel], "x", color=col, ms=12, mew=2, label=f"result {st}")
    if log_x if log_x is not None else _spans_decades(xv):
        ax.set_xscale("log")
    ax.set_xlabel(AXIS_LABELS.get(x, x))
    ax.set_ylabel(metric_label(metric))
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(title if title is not None else f"{metric_label(metric)} (job {ds.attrs.get('job', '?')})",
                 fontsize=10)
    if path is not None:
        fig.savefig(path)
    return fig
