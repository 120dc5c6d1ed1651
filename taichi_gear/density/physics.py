"""Per-point physics of a stationary result that no other tool reports.

``stationary_physics`` gathers, as one JSON-able dict for ``meta.json`` or a sweep dataset:

* the number of significant maxima of the stationary PDF and the probability mass of each
  (``peaks.pdf_maxima``): one peak turning into two marks a P-bifurcation, coexisting attractors that
  share the probability; each maximum is placed in its region of the backlash B(Θ) of eq. (3) (upper contact
  Θ > β, free play |Θ| <= β, lower contact Θ < −β);
* when the PI operator is given, the second eigenvalue μ₂ of its one-period map and the mixing time
  −1/ln(|μ₂|/|μ₁|) in periods (``density.mixing.second_eigenvalue``), beside the 2/δ of a linear oscillator's
  phase transients (|μ₂| = exp(−δ/2), the floor ``stationary._relaxation_periods`` applies).
"""
from __future__ import annotations

import math
import time

import numpy as np

from taichi_gear.density.mixing import second_eigenvalue
from taichi_gear.peaks import pdf_maxima
from taichi_gear.trust import STATUSES

__all__ = ["stationary_physics", "region_of"]

_RANK = {s: i for i, s in enumerate(STATUSES)}   # trust.STATUSES, least trusted last


def region_of(theta: float, beta: float) -> str:
    """'upper' (Θ > β), 'lower' (Θ < −β) or 'free' (|Θ| <= β): where B(Θ) of eq. (3) puts Θ."""
    return "upper" if theta > beta else ("lower" if theta < -beta else "free")


def _fin(x):
    return float(x) if x is not None and math.isfinite(x) else None


def stationary_physics(params, grid, pdf_phases, op=None, *, p_fixed=None, **mixing) -> dict:
    """Maxima of the stationary PDF with their masses and, given ``op``, the mixing time of the period map.

    Parameters
    ----------
    params : GearParams
    grid : Grid, the grid of ``pdf_phases``
    pdf_phases : (K, Nθ, NΦ) or (Nθ, NΦ) array
        Every phase of the stationary periodic PDF (``solve_pi_stationary(...).phases``: phases[j] at phase
        (j + 1)/K, so phases[-1] is phase 1 ≡ 0), or the phase-0 PDF alone.
    op : PIOperator or None
        The operator the PDF is the fixed point of; None skips the spectrum (its fields are None).
    p_fixed : (Nθ, NΦ) array or None
        The operator's own phase-0 fixed point, to deflate with (default: ``pdf_phases[-1]``); pass it when the
        phases were post-processed after the solve (``density.checked``'s half-noise correction): deflating with
        a PDF that is not an eigenvector of P moves μ₂ by its eigen-residual.
    **mixing : keyword arguments of ``second_eigenvalue`` (k, ncv, tol, maxiter)

    Returns
    -------
    dict with n_maxima, maxima_masses, maxima_theta, maxima_phi, maxima_regions, maxima_heights (phase 0, by
    decreasing mass), n_maxima_by_phase, n_maxima_max (over the phases), raw_maxima; mu1, mu2 ([re, im]),
    mu2_abs, mu2_arg (radians per period), mixing_periods, mixing_error (first-order, from the Ritz residual),
    linear_periods (2/δ), mixing_applications, mixing_converged, mixing_wall_s; maxima_wall_s; status ('ok',
    'warning', 'unreliable') and message.
    """
    p = np.asarray(pdf_phases, dtype=np.float64)
    phases = p[None] if p.ndim == 2 else p
    if phases.ndim != 3 or phases.shape[1:] != grid.shape:
        raise ValueError(f"`pdf_phases` has shape {p.shape}; allowed: (K, {grid.shape[0]}, {grid.shape[1]}) or "
                         f"{grid.shape}")
    t0 = time.perf_counter()
    found = pdf_maxima(phases, grid.theta, grid.phi)
    zero = found[-1]
    out = dict(n_maxima=int(zero.n_maxima), maxima_masses=zero.masses.tolist(),
               maxima_theta=zero.locations[:, 0].tolist(), maxima_phi=zero.locations[:, 1].tolist(),
               maxima_regions=[region_of(t, params.beta) for t in zero.locations[:, 0]],
               maxima_heights=zero.heights.tolist(), n_maxima_by_phase=[int(m.n_maxima) for m in found],
               n_maxima_max=int(max(m.n_maxima for m in found)), raw_maxima=int(zero.raw_maxima),
               maxima_wall_s=time.perf_counter() - t0)
    worst = max(found, key=lambda m: _RANK.get(m.status, 2))
    status, notes = worst.status, ([worst.message] if worst.status != "ok" else [])
    lin = 2.0 / params.delta if params.delta > 0 else None
    out.update(mu1=None, mu2=None, mu2_abs=None, mu2_arg=None, mixing_periods=None, mixing_error=None,
               linear_periods=lin, mixing_applications=0, mixing_converged=None, mixing_wall_s=0.0)
    if op is not None:
        if op.grid != grid:
            raise ValueError("`op` is on another grid than `pdf_phases`")
        r = second_eigenvalue(op, phases[-1] if p_fixed is None else p_fixed, **mixing)
        d = r.to_dict()
        out.update(mu1=d["mu1"], mu2=d["mu2"], mu2_abs=d["mu2_abs"],
                   mu2_arg=None if r.mu2 is None else float(np.angle(r.mu2)),
                   mixing_periods=_fin(r.mixing_periods), mixing_error=d["mixing_error"],
                   mixing_applications=int(r.applications), mixing_converged=bool(r.converged),
                   mixing_wall_s=float(r.wall_s))
        if r.status != "ok":
            status = max(status, r.status, key=lambda s: _RANK.get(s, 2))
            notes.append(r.message)
    out.update(status=status, message="; ".join(notes) if notes else "ok")
    return out
