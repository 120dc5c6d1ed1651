"""PDF-evolution animations (Fig. 6 style) assembled by imageio into GIF and MP4.

Reads a result directory (``result.npz`` with ``snapshots`` (S, Nθ, NΦ) and ``snapshot_times`` (S,)), renders one
heat map per snapshot with its time stamp and Θ = ±β marked, and writes ``pdf.gif`` and ``pdf.mp4`` beside it.
Compute and plot are separate steps: this never runs a kernel.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from taichi_gear.io import load_result
from taichi_gear.params import ParamError
from taichi_gear.viz.pdf import _mpl, draw_pdf

__all__ = ["render_frames", "animate_result", "FPS", "MP4_BLOCK"]

FPS = 8            # frames per second of the animations
MP4_BLOCK = 16     # H.264 macro-block: frame sizes are padded to a multiple of this


def _fig_to_rgb(fig) -> np.ndarray:
    fig.canvas.draw()
    return np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()


def render_frames(theta, phi, snapshots, times, beta, *, log=False, fixed_scale=False, dpi=90):
    """RGB frames (S, H, W, 3) uint8, one heat map per snapshot with 't = … periods' in the title."""
    plt = _mpl()
    vmax_all = float(np.max(snapshots)) if fixed_scale else None
    frames = []
    fig, ax = plt.subplots(figsize=(6, 4.5), dpi=dpi, layout="constrained")
    for snap, t in zip(snapshots, times):
        fig.clf()
        ax = fig.add_subplot(111)
        draw_pdf(ax, theta, phi, snap, beta, log=log, vmax=vmax_all, title=f"t = {t:.2f} periods")
        frames.append(_fig_to_rgb(fig))
    plt.close(fig)
    return np.stack(frames)


def _pad(frames, block=MP4_BLOCK):
    s, h, w, c = frames.shape
    H, W = -(-h // block) * block, -(-w // block) * block
    out = np.full((s, H, W, c), 255, dtype=np.uint8)
    out[:, :h, :w] = frames
    return out


def animate_result(result_dir, *, log=False, fixed_scale=False, fps=FPS, formats=("gif", "mp4"), max_frames=400,
                   dpi=90, stem=None):
    """Write ``pdf.gif``/``pdf.mp4`` (``pdf_log.*`` for a log scale) into ``result_dir``; returns the paths."""
    import imageio.v2 as imageio

    arrays, meta = load_result(result_dir)
    if "snapshots" not in arrays or len(arrays["snapshots"]) == 0:
        raise ParamError(f"{result_dir}: the result has no snapshots to animate")
    snaps, times = arrays["snapshots"], arrays["snapshot_times"]
    if len(snaps) > max_frames:
        idx = np.linspace(0, len(snaps) - 1, max_frames).round().astype(int)
        snaps, times = snaps[idx], times[idx]
    beta = float(meta.get("params", {}).get("beta", 0.0))
    frames = render_frames(arrays["theta"], arrays["phi"], snaps, times, beta, log=log, fixed_scale=fixed_scale,
                           dpi=dpi)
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
