"""Maps and line plots of a sweep dataset (matplotlib): a metric over one or two varied parameters, with
the points whose status is not ok marked.
"""
from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from taichi_gear.params import ParamError

LOG_AXIS_SPAN = 10.0             # plot_map: an axis is logarithmic if its values are > 0 and max/min >= this


LOG_COLOR_SPAN = 100.0           # plot_map: the colour scale is logarithmic if the values are > 0, max/min >= this


# axis labels of the maps: the symbol and what it is
AXIS_LABELS = {"beta": "β (half backlash)", "delta": "δ (damping)", "eps": "ε (forcing amplitude)",
               "kappa": "κ (mesh stiffness)", "lam": "λ (noise strength)"}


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
    import xarray as xr  # lazy: xarray (~0.7 s)
    from matplotlib.colors import LogNorm, Normalize  # lazy: matplotlib (~0.5 s), for figures only
    from matplotlib.figure import Figure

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
    # the overlay as a DataArray over the dataset's own (unsorted) coordinates
    ov = None
    if overlay is not None:
        if isinstance(overlay, str):
            if overlay not in ds:
                raise ParamError(f"plot_map: overlay variable {overlay!r} is not in the dataset")
            ov = ds[overlay]
        elif isinstance(overlay, xr.DataArray):
            ov = overlay
        elif isinstance(overlay, Mapping):
            arr = np.full((ds.sizes[x], ds.sizes[y]), "", dtype=object)
            xs, ys = [float(v) for v in ds[x].values], [float(v) for v in ds[y].values]
            for (xv, yv), text in overlay.items():
                try:
                    arr[xs.index(float(xv)), ys.index(float(yv))] = str(text)
                except ValueError:
                    raise ParamError(f"plot_map: overlay point ({xv}, {yv}) is not a sweep point") from None
            ov = xr.DataArray(arr, dims=(x, y), coords={x: ds[x], y: ds[y]})
        else:
            arr = np.asarray(overlay, dtype=object)
            if arr.shape != (ds.sizes[x], ds.sizes[y]):
                raise ParamError(f"plot_map: overlay shape {arr.shape} != ({ds.sizes[x]}, {ds.sizes[y]}) ({x}, {y})")
            ov = xr.DataArray(arr, dims=(x, y), coords={x: ds[x], y: ds[y]})

    def reduce(da):
        if select:
            da = da.sel({k: v for k, v in select.items() if k in da.dims})
        extra = [d for d in da.dims if d not in (x, y)]
        for d in extra:
            if da.sizes[d] != 1:
                raise ParamError(f"plot_map: parameter {d!r} has {da.sizes[d]} values; choose one with select=")
        if extra:
            da = da.squeeze(extra, drop=True)
        return da.sortby([x, y]).transpose(y, x)

    z = reduce(ds[metric])
    xv, yv = z[x].values.astype(float), z[y].values.astype(float)
    lx = _spans_decades(xv) if log_x is None else bool(log_x)
    ly = _spans_decades(yv) if log_y is None else bool(log_y)
    zz = z.values.astype(float)
    lc = _spans_decades(zz, LOG_COLOR_SPAN) if log_color is None else bool(log_color)
    finite = zz[np.isfinite(zz)]
    if lc:
        norm = LogNorm(vmin=finite.min(), vmax=finite.max())
    else:
        lo, hi = (finite.min(), finite.max()) if finite.size else (0.0, 1.0)
        norm = Normalize(vmin=lo, vmax=hi if hi > lo else lo + (abs(lo) or 1.0))
    fig = Figure(figsize=figsize, dpi=dpi, layout="constrained")
    ax = fig.add_subplot()
    cm = matplotlib.colormaps[cmap].with_extremes(bad="0.8")  # failed points grey
    mesh = ax.pcolormesh(_edges(xv, lx), _edges(yv, ly), np.ma.masked_invalid(zz), cmap=cm, norm=norm,
                         shading="flat")
    ax.set_xscale("log" if lx else "linear")
    ax.set_yscale("log" if ly else "linear")
    ov_text = reduce(ov).values if ov is not None else None
    for j, yc in enumerate(yv):
        for i, xc in enumerate(xv):
            v = zz[j, i]
            text = format(v, fmt) if np.isfinite(v) else "n/a"
            if ov_text is not None and str(ov_text[j, i]):
                text += "\n" + str(ov_text[j, i])
            r, g, b, _ = cm(norm(v)) if np.isfinite(v) else (0.8, 0.8, 0.8, 1)
            dark = 0.299 * r + 0.587 * g + 0.114 * b < 0.5
            ax.text(xc, yc, text, ha="center", va="center", fontsize=8, color="white" if dark else "black")
    if "result_status" in ds:   # points whose result is not 'ok': hatched, and said in the cell
        from matplotlib.patches import Rectangle  # lazy: matplotlib (~0.5 s), for figures only
        q = reduce(ds["result_status"]).values
        ex, ey = _edges(xv, lx), _edges(yv, ly)
        marked = set()
        for j in range(len(yv)):
            for i in range(len(xv)):
                if str(q[j, i]) in ("warning", "unreliable"):
                    col = "red" if q[j, i] == "unreliable" else "orange"
                    ax.add_patch(Rectangle((ex[i], ey[j]), ex[i + 1] - ex[i], ey[j + 1] - ey[j], fill=False,
                                           hatch="//", edgecolor=col, lw=0.0,
                                           label=None if q[j, i] in marked else f"result {q[j, i]}"))
                    ax.text(xv[i], yv[j], f"\n\n\n{q[j, i]}", ha="center", va="center", fontsize=6, color=col)
                    marked.add(str(q[j, i]))
        if marked:
            ax.legend(loc="upper left", bbox_to_anchor=(0, -0.12), fontsize=7, ncol=2, frameon=False)
    ax.set_xticks(xv, [f"{v:.3g}" for v in xv])
    ax.set_yticks(yv, [f"{v:.3g}" for v in yv])
    ax.minorticks_off()
    ax.set_xlabel(AXIS_LABELS.get(x, x))
    ax.set_ylabel(AXIS_LABELS.get(y, y))
    fig.colorbar(mesh, ax=ax, label=metric)
    ax.set_title(title if title is not None else f"{metric} (job {ds.attrs.get('job', '?')})", fontsize=10)
    if path is not None:
        fig.savefig(path)
    return fig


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
    ax.plot(xv, zz, "o-", color="C0", label=metric)
    for st, col in (("warning", "orange"), ("unreliable", "red")):
        sel = np.array([str(v) == st for v in q])
        if sel.any():
            ax.plot(xv[sel], zz[sel], "x", color=col, ms=12, mew=2, label=f"result {st}")
    if log_x if log_x is not None else _spans_decades(xv):
        ax.set_xscale("log")
    ax.set_xlabel(AXIS_LABELS.get(x, x))
    ax.set_ylabel(metric)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(title if title is not None else f"{metric} (job {ds.attrs.get('job', '?')})", fontsize=10)
    if path is not None:
        fig.savefig(path)
    return fig
