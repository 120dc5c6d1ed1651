"""PDF-evolution animations (Fig. 6 style) assembled by imageio into GIF and MP4.

Reads a result directory (``result.npz`` with ``snapshots`` (S, Nθ, NΦ) and ``snapshot_times`` (S,)), renders one
heat map per snapshot and writes ``pdf.gif`` and ``pdf.mp4`` beside it. The colour scale (``frame_scale``) is by
default each frame's own peak, so that no frame is dim whatever the start (the colour bar's values change); or one
for all frames, robust (a high percentile of the values of all frames pooled: a narrow start's tall cells saturate)
or the largest value of all (a tall start then leaves the later frames dim). The colour bar says which. Θ = ±β is marked and labelled, negative values marked, the
title holds the time, the parameters and the mass on the grid, and a corner the result's status.
Compute and plot are separate steps: this never runs a kernel.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from taichi_gear.io import read_result
from taichi_gear.params import ParamError
from taichi_gear.viz.pdf import DEFAULT_CMAP, draw_pdf, pyplot, update_pdf

__all__ = ["render_frames", "animate_result", "frame_scale", "SCALES", "FPS", "MP4_BLOCK", "ROBUST_QUANTILE"]

FPS = 8            # frames per second of the animations
MP4_BLOCK = 16     # H.264 macro-block: frame sizes are padded to a multiple of this
ROBUST_QUANTILE = 0.995   # robust scale: this quantile of the occupied cells' values of all frames pooled ...
OCCUPIED = 1e-4           # ... a cell being occupied above this fraction of the largest value
SCALES = ("frame", "robust", "max")
DEFAULT_SCALE = "frame"   # each frame to its own peak: no frame is dim whatever the start (the bar gives the values)
STATUS_COLOURS = {"ok": "tab:green", "warning": "tab:orange", "unreliable": "tab:red"}


def frame_scale(snapshots, scale: str = DEFAULT_SCALE):
    """(vmax or None, note for the colour bar) of the animation's colour scale.

    robust: one scale for all frames, the ROBUST_QUANTILE of the values of the occupied cells (p > OCCUPIED of the
    largest value) of all frames pooled: a narrow start's tall cells are few among them, so they saturate instead
    of dimming every later frame; frame: None, each frame scaled to its own peak; max: the largest value of all
    frames.
    """
    if scale not in SCALES:
        raise ParamError(f"`scale` = {scale!r}; allowed: {', '.join(SCALES)}")
    if scale == "frame":
        return None, "scale: this frame's peak"
    z = np.asarray(snapshots, dtype=float).ravel()
    z = z[np.isfinite(z) & (z > 0)]
    if z.size == 0:
        return 1.0, "scale fixed"
    top = float(z.max())
    if scale == "max":
        return top, "scale: the largest value of all frames"
    v = float(np.quantile(z[z > OCCUPIED * top], ROBUST_QUANTILE))
    return v, f"scale: {100 * ROBUST_QUANTILE:g}th percentile of all frames"


def _fig_to_rgb(fig) -> np.ndarray:
    fig.canvas.draw()
    return np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()


def params_text(params: dict) -> str:
    """'β 6e-4, δ 3e-4, ε 1e-4, κ 110, λ 1e-5' from a meta 'params' dict."""
    sym = (("beta", "β"), ("delta", "δ"), ("eps", "ε"), ("kappa", "κ"), ("lam", "λ"))
    return ", ".join(f"{s} = {params[k]:.3g}" for k, s in sym if k in params)


def render_frames(theta, phi, snapshots, times, beta, *, log=False, scale=DEFAULT_SCALE, dpi=90, cmap=None,
                  params=None, label="", status=None):
    """RGB frames (S, H, W, 3) uint8, one heat map per snapshot; the title holds t, the parameters (a meta
    'params' dict) and the mass on the grid, the upper right corner the result's ``status``. ``scale``: the colour
    scale of ``frame_scale`` (robust, frame or max)."""
    plt = pyplot()
    vmax_all, note = frame_scale(snapshots, scale)
    h = (theta[1] - theta[0]) * (phi[1] - phi[0])
    ptxt = params_text(params or {})
    frames = []
    # a fixed layout (no layout engine): laying out every frame would cost more than drawing it
    fig = plt.figure(figsize=(6.2, 4.8), dpi=dpi)
    first = True
    for snap, t in zip(snapshots, times):
        title = f"{label}t = {t:.2f} periods, mass on grid {float(np.sum(snap)) * h:.4f}" + (f"\n{ptxt}" if ptxt else "")
        if not first:   # only the data, the scale of a per-frame scale, the title and colour-bar label change
            update_pdf(ax, snap, log=log, vmax=vmax_all, title=title, scale_note=note)
        else:
            fig.clf()
            ax = fig.add_subplot(111)
            fig.subplots_adjust(left=0.12, right=0.9, bottom=0.11, top=0.87)
            draw_pdf(ax, theta, phi, snap, beta, log=log, vmax=vmax_all, title=title, cmap=cmap,
                     negative_layer=True, scale_note=note)
            if status:
                fig.text(0.995, 0.995, f"status {status}", ha="right", va="top", fontsize=8, color="white",
                         bbox=dict(boxstyle="round,pad=0.25", fc=STATUS_COLOURS.get(str(status), "0.4"), ec="none"))
        first = False
        frames.append(_fig_to_rgb(fig))
    plt.close(fig)
    return np.stack(frames)


def _pad(frames, block=MP4_BLOCK):
    s, h, w, c = frames.shape
    H, W = -(-h // block) * block, -(-w // block) * block
    out = np.full((s, H, W, c), 255, dtype=np.uint8)
    out[:, :h, :w] = frames
    return out


def animate_result(result_dir, *, log=False, scale=DEFAULT_SCALE, fps=FPS, formats=("gif", "mp4"), max_frames=400,
                   dpi=90, stem=None, cmap=None):
    """Write ``pdf.gif``/``pdf.mp4`` (``pdf_log.*`` for a log scale) into ``result_dir``; returns the paths.
    ``scale``: frame (default), robust or max (``frame_scale``)."""
    import imageio.v2 as imageio  # lazy: an optional dependency

    arrays, meta = read_result(result_dir)
    if "snapshots" not in arrays or len(arrays["snapshots"]) == 0:
        raise ParamError(f"{result_dir}: the result has no snapshots to animate")
    snaps, times = arrays["snapshots"], arrays["snapshot_times"]
    if len(snaps) > max_frames:
        idx = np.linspace(0, len(snaps) - 1, max_frames).round().astype(int)
        snaps, times = snaps[idx], times[idx]
    beta = float(meta.get("params", {}).get("beta", 0.0))
    kind = {"pi": "PI", "mc": "Monte Carlo"}.get(str(meta.get("kind", "")), "")
    frames = render_frames(arrays["theta"], arrays["phi"], snaps, times, beta, log=log, scale=scale,
                           dpi=dpi, cmap=cmap or DEFAULT_CMAP, params=meta.get("params"),
                           label=f"{kind}, " if kind else "", status=meta.get("status"))
    out = Path(result_dir)
    stem = stem or ("pdf_log" if log else "pdf")
    paths = []
    if "gif" in formats:
        p = out / f"{stem}.gif"
        imageio.mimsave(p, list(frames), duration=1000.0 / fps, loop=0)
        paths.append(p)
    if "mp4" in formats:
        p = out / f"{stem}.mp4"
        w = imageio.get_writer(p, fps=fps, codec="libx264", quality=7, macro_block_size=1)
        for f in _pad(frames):
            w.append_data(f)
        w.close()
        paths.append(p)
    return paths
