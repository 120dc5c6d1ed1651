"""PDF-evolution animations (Fig. 6 style) assembled by imageio into GIF and MP4.

Reads a result directory (``result.npz`` with ``snapshots`` (S, Nθ, NΦ) and ``snapshot_times`` (S,)), renders one
heat map per snapshot and writes ``pdf.gif`` and ``pdf.mp4`` beside it. Every frame has the same colour scale
(the largest value of all snapshots) unless asked otherwise, Θ = ±β marked and labelled, negative values marked,
and a title with the time, the parameters and the mass on the grid.
Compute and plot are separate steps: this never runs a kernel.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from taichi_gear.io import load_result
from taichi_gear.params import ParamError
from taichi_gear.viz.pdf import DEFAULT_CMAP, draw_pdf, pyplot, update_pdf

__all__ = ["render_frames", "animate_result", "FPS", "MP4_BLOCK"]

FPS = 8            # frames per second of the animations
MP4_BLOCK = 16     # H.264 macro-block: frame sizes are padded to a multiple of this


def _fig_to_rgb(fig) -> np.ndarray:
    fig.canvas.draw()
    return np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()


def params_text(params: dict) -> str:
    """'β 6e-4, δ 3e-4, ε 1e-4, κ 110, λ 1e-5' from a meta 'params' dict."""
    sym = (("beta", "β"), ("delta", "δ"), ("eps", "ε"), ("kappa", "κ"), ("lam", "λ"))
    return ", ".join(f"{s} = {params[k]:.3g}" for k, s in sym if k in params)


def render_frames(theta, phi, snapshots, times, beta, *, log=False, fixed_scale=True, dpi=90, cmap=None,
                  params=None, label=""):
    """RGB frames (S, H, W, 3) uint8, one heat map per snapshot; the title holds t, the parameters (a meta
    'params' dict) and the mass on the grid. ``fixed_scale``: one colour scale for all frames (default)."""
    plt = pyplot()
    vmax_all = float(np.max(snapshots)) if fixed_scale else None
    h = (theta[1] - theta[0]) * (phi[1] - phi[0])
    ptxt = params_text(params or {})
    frames = []
    # a fixed layout (no layout engine): laying out every frame would cost more than drawing it
    fig = plt.figure(figsize=(6.2, 4.8), dpi=dpi)
    first = True
    for snap, t in zip(snapshots, times):
        title = f"{label}t = {t:.2f} periods, mass on grid {float(np.sum(snap)) * h:.4f}" + (f"\n{ptxt}" if ptxt else "")
        if fixed_scale and not first:   # same scale: only the data, title and colour-bar label change
            update_pdf(ax, snap, log=log, vmax=vmax_all, title=title)
        else:
            fig.clf()
            ax = fig.add_subplot(111)
            fig.subplots_adjust(left=0.12, right=0.9, bottom=0.11, top=0.87)
            draw_pdf(ax, theta, phi, snap, beta, log=log, vmax=vmax_all, title=title, cmap=cmap,
                     negative_layer=True)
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


def animate_result(result_dir, *, log=False, fixed_scale=True, fps=FPS, formats=("gif", "mp4"), max_frames=400,
                   dpi=90, stem=None, cmap=None):
    """Write ``pdf.gif``/``pdf.mp4`` (``pdf_log.*`` for a log scale) into ``result_dir``; returns the paths."""
    import imageio.v2 as imageio  # lazy: an optional dependency

    arrays, meta = load_result(result_dir)
    if "snapshots" not in arrays or len(arrays["snapshots"]) == 0:
        raise ParamError(f"{result_dir}: the result has no snapshots to animate")
    snaps, times = arrays["snapshots"], arrays["snapshot_times"]
    if len(snaps) > max_frames:
        idx = np.linspace(0, len(snaps) - 1, max_frames).round().astype(int)
        snaps, times = snaps[idx], times[idx]
    beta = float(meta.get("params", {}).get("beta", 0.0))
    kind = {"pi": "PI", "mc": "Monte Carlo"}.get(str(meta.get("kind", "")), "")
    frames = render_frames(arrays["theta"], arrays["phi"], snaps, times, beta, log=log, fixed_scale=fixed_scale,
                           dpi=dpi, cmap=cmap or DEFAULT_CMAP, params=meta.get("params"),
                           label=f"{kind}, " if kind else "")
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
