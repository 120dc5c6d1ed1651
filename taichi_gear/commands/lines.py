"""The lines the commands print for a result: what was chosen, each metric with its ± and the status last
(``summary_lines`` of ``pi --stationary``), the gear metrics (``gear_line``) and the per-point physics
(``physics_line``). Printing lives here; the runs in ``density`` return data."""
from __future__ import annotations

from taichi_gear import trust
from taichi_gear.density.stationary import phase0_text

__all__ = ["summary_lines", "gear_line", "physics_line", "METRIC_LABELS"]

METRIC_LABELS = (("mass_upper", "P(theta > beta)"), ("mass_lower", "P(theta < -beta)"), ("mass_free", "free play"),
                 ("impacts_upper", "impacts per period upper"), ("impacts_lower", "lower"),
                 ("force_mean", "contact force mean"), ("force_std", "std"))


def gear_line(gm: dict) -> str:
    """'gear: mesh force mean ... per period' of a ``meta["gear"]`` (stationary, time stepping or Monte Carlo;
    the window when the result gives one, 'not counted' for rates a run did not measure)."""
    def rate(k):
        v = gm.get(k)
        return "not counted" if v is None else f"{v:.3g}"
    sep = gm.get("separations_std_error")
    win = gm.get("window")
    return (f"gear: mesh force mean {gm['force_mean']:.4g} (static {gm['force_static']:.4g}), 99.9 % quantile "
            f"{gm['force_q999']:.4g} (dynamic factor {gm['dynamic_factor']:.3g}); transmission error rms "
            f"{gm['dte_rms']:.3g}; "
            + ("separations and back-side impacts not counted" if gm.get("separations_per_period") is None else
               f"separations {rate('separations_per_period')}" + (f" +- {sep:.2g}" if sep is not None else "")
               + f" and back-side impacts {rate('backside_impacts_per_period')} per period")
            + (f"; contact lost in {gm['contact_loss_per_cycle']:.3g} of mesh cycles"
               if gm.get("contact_loss_per_cycle") is not None else "")
            + (f" (t in [{win[0]:g}, {win[1]:g}]" + (f", counts over [{gm['counts_window'][0]:g}, "
                                                     f"{gm['counts_window'][1]:g}]" if gm.get("counts_window") else "")
               + ")" if win else ""))


def summary_lines(meta: dict) -> list:
    """Lines printed by ``pi --stationary``: what was chosen, the metrics with their error estimates, the status
    LAST (the final line starts with the status)."""
    st = meta["status"]
    mt = meta["metrics"]
    est = meta.get("error_estimate") or {}
    err = est.get("metrics", {})
    ch = meta.get("choice", {})
    g = meta["grid"]
    lines = [f"chosen: grid {g['n_theta']}x{g['n_phi']} on theta [{g['theta_min']:.4g}, {g['theta_max']:.4g}], "
             f"phi [{g['phi_min']:.4g}, {g['phi_max']:.4g}], dt {meta['dt']:g}"
             + (f" ({ch.get('reason')})" if ch.get("reason") else ""),
             f"solver: {meta.get('solver_status', '?')}, residual |Pp - p|/|p| = {meta['residual']:.2e} after "
             f"{meta['periods_applied']:.0f} periods of the operator"
             + (" and one sparse LU" if str(meta.get("method", "")).startswith("direct") else "")
             + f" ({meta['timings'].get('wall_total_s', meta['timings']['wall_s']):.1f} s); "
             f"slowest transient 1/e in {meta['relaxation_periods']:.0f} periods",
             "period means: " + "; ".join(f"{lab} = {trust.format_value(k, mt.get(k), st, err.get(k))}"
                                          for k, lab in METRIC_LABELS[:3])
             + phase0_text(meta),
             "; ".join(f"{lab} = {trust.format_value(k, mt.get(k), st, err.get(k), '.3f')}"
                       for k, lab in METRIC_LABELS[3:5]) + (f"; {mt['regime']}" if st != "unreliable" else ""),
             f"numerical diffusion r = {meta['diagnostics'].get('r', float('nan')):.3g}; negative mass "
             f"{meta.get('negative_fraction', float('nan')):.2g}"]
    gm = meta.get("gear")
    if gm and st != "unreliable":
        lines.append(gear_line(gm))
    if est:
        cg = est["coarse_grid"]
        lines.append(f"error estimate: L1 {est['l1']:.3g} between this PDF and the solve on {cg['n_theta']}x{cg['n_phi']}, "
                     f"dt {est.get('coarse_dt', meta['dt']):.4g}, with the bounds"
                     + (f" and the box term {est['box']:.2g} (leak {est['leak_per_period']:.2g} per period x slowest "
                        f"transient)" if est.get("box") is not None else "") + f" (tol {meta['tol']:g})")
    av = meta.get("averaging")
    if av:
        lines.append(f"fast model (stochastic averaging in energy, forcing averaged out): P(theta > beta) = "
                     f"{av['mass_upper']:.4f}, {av['error_upper']:.4f} from this PDF's; L1 distance {av['l1']:.3g}")
    ph = meta.get("physics")
    if ph and st != "unreliable":
        lines.append(physics_line(ph))
    lines.append(f"{st}: {meta['message']}")
    return lines


def physics_line(ph: dict) -> str:
    """'physics: 2 maxima at phase 0 (upper 0.967, free 0.033), at most 2 over the period; mixing time ...'."""
    peaks = ", ".join(f"{r} {w:.3f}" for r, w in zip(ph["maxima_regions"], ph["maxima_masses"]))
    text = (f"physics: {ph['n_maxima']} maxim{'um' if ph['n_maxima'] == 1 else 'a'} of the PDF at phase 0 ({peaks}), "
            f"at most {ph['n_maxima_max']} over the period")
    if ph.get("mixing_periods") is not None:
        text += (f"; |mu2| = {ph['mu2_abs']:.6f}: mixing time {ph['mixing_periods']:.0f} periods "
                 f"(2/delta = {ph['linear_periods']:.0f})" + ("" if ph.get("mixing_converged") else " (not converged)"))
    if ph.get("status", "ok") != "ok":
        text += f" [{ph['status']}: {ph['message']}]"
    return text
