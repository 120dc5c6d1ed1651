"""Exceedance curves of the mesh force of a stationary result (``taichi-gear plot DIR --exceedance``): the up-crossing
rate ν⁺(F) per period and P(F_max > F) per mesh cycle (``analysis.fatigue.exceedance``, Poisson approximation)
against the force F in units of the static force 4πδ (the dynamic-factor axis), log scale down to
``fatigue.EXCEEDANCE_MIN``, with the level where the PDF's resolution ends. Reads saved files only; never runs a
kernel: the period mean takes the result's own phases.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from taichi_gear.analysis.fatigue import exceedance
from taichi_gear.io import read_result
from taichi_gear.params import GearParams, ParamError
from taichi_gear.viz.animation import params_text
from taichi_gear.viz.pdf import pyplot

__all__ = ["exceedance_of_result", "exceedance_figure", "default_exceedance_name"]


def exceedance_of_result(result_dir):
    """(Exceedance, GearParams, meta) of the stationary result in ``result_dir``: its phases at (j + 1)/K."""
    arrays, meta = read_result(result_dir)
    if "phases" not in arrays:
        raise ParamError(f"result_dir {str(result_dir)!r} holds no stationary PDF (no phases); allowed: a result of "
                         f"taichi-gear pi --stationary (exceedance needs the stationary PDF)")
    params = GearParams(**meta["params"])
    ph = np.asarray(arrays["phases"], dtype=float)
    times = (np.arange(ph.shape[0]) + 1.0) / ph.shape[0]
    return exceedance(ph, times, np.asarray(arrays["theta"]), np.asarray(arrays["phi"]), params), params, meta


def default_exceedance_name(result_dir) -> Path:
    return Path(result_dir) / "exceedance.png"


def exceedance_figure(result_dir):
    """(Figure, summary dict) of the exceedance curves of a stationary result; see the module docstring."""
    ex, params, meta = exceedance_of_result(result_dir)
    static = 4.0 * math.pi * params.delta
    x = ex.levels / static
    plt = pyplot()
    fig, axs = plt.subplots(1, 2, figsize=(11, 4.2), layout="constrained")
    for a, y, lab in ((axs[0], ex.rates, "up-crossings ν⁺(F) per period"),
                      (axs[1], ex.p_cycle, f"P(F_max > F) per mesh cycle ({ex.cycle:g} period)")):
        a.semilogy(x, np.where(y > 0, y, np.nan), color="C0")
        a.axvline(ex.resolved_to / static, color="C3", ls="--", lw=0.8, label=f"resolution ends ({ex.limit})")
        a.axhline(ex.p_min, color="0.5", ls=":", lw=0.8)
        a.set_xlabel("mesh force F / static force 4πδ")
        a.set_ylabel(lab)
        a.set_ylim(bottom=0.3 * ex.p_min)
        a.grid(True, which="both", alpha=0.3)
        a.legend(fontsize=8, loc="lower left")
    axs[1].set_title("Poisson approximation (conservative where P << 1)", fontsize=9)
    amp = f", a = {params.kappa_amp:g}" if params.kappa_amp else ""
    fig.suptitle(f"exceedance of the mesh force 2κ(t)B(Θ) (result status {meta.get('status', 'not recorded')}): "
                 f"{ex.message}\n{params_text(meta.get('params', {}))}{amp}", fontsize=9)
    return fig, dict(status=ex.status, message=ex.message, resolved_to=ex.resolved_to, limit=ex.limit,
                     p_end=float(ex.p_cycle[-1]), f_end=float(ex.levels[-1]), static=static)
