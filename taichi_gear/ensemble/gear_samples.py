"""The gear metrics of a Monte Carlo ensemble (``run_mc``'s meta["gear"]): mesh force and transmission error over
the path states at the gear phases of the last period, separations and back-side impacts from the table stepper's
per-path counters, reduced by ``metrics.gear_summary`` as for path integration.

The states arrive chunk by chunk and phase by phase while the paths run (they never all sit on the host); each
phase keeps its exact sample moments and the forces of the first GEAR_QUANTILE_SAMPLES // phases paths, whose
exact sample quantiles weight every phase equally (no binning).
"""
from __future__ import annotations

import math

import numpy as np

from taichi_gear.metrics import FORCE_QUANTILE_KEYS, GEAR_QUANTILES, gear_summary, mesh_force, sample_quantiles, static_deflection
from taichi_gear.runs import gear_phase_steps

__all__ = ["GearSamples", "GEAR_QUANTILE_SAMPLES", "sample_errors", "region_masses_of"]

GEAR_QUANTILE_SAMPLES = 2**24   # gear metrics: force values kept for the exact sample quantiles (over all phases)
# the columns of GearSamples.sums, per phase: finite states, ΣF, ΣF², Σd, Σd², Σd⁴ (d = Θ − Θ_s), #(Θ <= β), #(Θ < −β)
_N, _F, _F2, _D, _D2, _D4, _BELOW, _LOWER = range(8)


class GearSamples:
    """The path states at the gear phases of the last period (``runs.gear_phase_steps``), reduced as they come:
    per phase the sums of the mesh force F = 2κ(t)B(Θ) and the transmission error Θ − Θ_s and of their squares over
    the finite states, and the forces of the first GEAR_QUANTILE_SAMPLES // phases paths for the quantiles."""

    def __init__(self, params, n_total, spp, dt, paths):
        self.params, self.dt, self.paths = params, dt, paths
        self.steps = [n_total - spp + j for j in gear_phase_steps(spp)]
        G = len(self.steps)
        self.cap = max(1, GEAR_QUANTILE_SAMPLES // G)
        self.sums = np.zeros((G, 8))      # the columns _N .. _LOWER
        self.forces = [[] for _ in range(G)]
        self.missed = False

    def add(self, step, theta, path0):
        k = self.steps.index(step)
        th = np.asarray(theta, dtype=np.float64)
        t = step * self.dt
        F = mesh_force(th, t, self.params)
        d = th - static_deflection(self.params)
        ok = np.isfinite(th)
        Fo, do = F[ok], d[ok]
        d2 = do * do
        self.sums[k] += (Fo.size, Fo.sum(), (Fo * Fo).sum(), do.sum(), d2.sum(), (d2 * d2).sum(),
                         np.count_nonzero(th[ok] <= self.params.beta), np.count_nonzero(th[ok] < -self.params.beta))
        keep = max(0, min(th.size, self.cap - path0))      # the first `cap` paths of the run (global index)
        self.forces[k].append(F[:keep][ok[:keep]])

    def result(self, tot, periods, tabulated, N) -> dict:
        """``analysis.gear_summary`` of the ensemble plus the windows and counts behind it (see ``run_mc``)."""
        G = len(self.steps)
        times = [s * self.dt for s in self.steps]
        n = self.sums[:, _N]
        have = not self.missed and bool(np.all(n > 0))
        if have:
            mean = self.sums / n[:, None]                 # per phase: the sample means of the columns
            Fq = [np.concatenate(f) for f in self.forces]
            W = np.concatenate([np.full(f.size, 1.0 / (G * f.size)) for f in Fq])
            force = dict(force_mean=float(mean[:, _F].mean()), force_rms=float(np.sqrt(mean[:, _F2].mean())),
                         force_quantiles=sample_quantiles(np.concatenate(Fq), W), dte_mean=float(mean[:, _D].mean()),
                         dte_rms=float(np.sqrt(mean[:, _D2].mean())))
            nq = int(min(f.size for f in Fq))
            free0 = float(mean[-1, _BELOW])               # the last step ends a period: phase 0
            errors = sample_errors(self.sums, np.concatenate(Fq), W, force, 4.0 * np.pi * self.params.delta)
            errors.update(region_masses_of(self.sums))
        else:
            nan = float("nan")
            force = dict(force_mean=nan, force_rms=nan, force_quantiles=(nan, nan, nan), dte_mean=nan, dte_rms=nan)
            nq = 0
            free0 = None
            errors = {}
        if tabulated:
            rate = float(tot["separations"][0] / (N * periods)), float(tot["impacts"][1] / (N * periods))
            se = [math.sqrt(max(tot[k + "_sq"][i] / N - (tot[k][i] / N) ** 2, 0.0) / N) / periods
                  for k, i in (("separations", 0), ("impacts", 1))]
        else:
            rate, se = (None, None), (None, None)
        g = gear_summary(self.params, **force, separations=rate[0], backside=rate[1], free_start=free0)
        if g["contact_loss_per_cycle"] is not None:   # the separations' se and free0's binomial se, propagated
            e = math.exp(-rate[0])
            g["contact_loss_per_cycle_std_error"] = math.hypot((1.0 - free0) * e * se[0],
                                                               e * math.sqrt(free0 * (1.0 - free0) / n[-1]))
        g.update(errors)
        g.update(window=[times[-1] - 1.0, times[-1]], phases=G, times=times, quantile_samples_per_phase=nq,
                 counts_window=[0.0, float(periods)] if tabulated else None,
                 separations_std_error=se[0], backside_impacts_std_error=se[1],
                 separations_total=int(tot["separations"][0]) if tabulated else None,
                 backside_impacts_total=int(tot["impacts"][1]) if tabulated else None,
                 rule=("force and transmission error: period means over the path states at the phases `times` of "
                       "the last period (exact sample moments; quantiles of the first quantile_samples_per_phase "
                       "paths of each phase, every phase weighted equally, no binning); separations (exits from "
                       "Θ > β) and back-side impacts (entries into Θ < −β) per period: the table stepper's per-path "
                       "counters over the whole run `counts_window` (the transient from the initial PDF included), "
                       "std_error the ensemble standard error of the mean; free_at_cycle_start: the fraction of "
                       "paths with Θ <= β at the run's end (phase 0), contact_loss_per_cycle from it and the "
                       "separations (metrics.contact_loss_per_cycle), its std_error both errors "
                       "propagated; <metric>_std_error: the standard error of each force and transmission-error "
                       "figure (sample_errors)"))
        if self.missed:
            g["note"] = ("resumed from a checkpoint inside the last period or in a later path chunk: the path states "
                         "of the earlier phases/chunks were not kept, no force or transmission error")
        if not tabulated:
            g["note_counts"] = "the direct stepper keeps no crossing counters: no separations or back-side impacts"
        return g


def sample_errors(sums, forces, weights, force: dict, static: float) -> dict:
    """Standard errors of the ensemble's force and transmission-error figures: ``<name>_std_error`` for the means
    (the per-phase sample variances; phases are independent draws of the paths' states), the rms of the
    transmission error (delta method, from the per-phase fourth moments), and the force quantiles by the order
    statistics: half the distance between the sample quantiles at q ± √(q(1 − q)/n), n the quantile samples (the
    distribution-free 1-σ interval of a quantile); the dynamic factor's from its quantile's."""
    G = sums.shape[0]
    n = sums[:, _N]
    eF, eF2, ed, ed2, ed4 = (sums[:, i] / n for i in (_F, _F2, _D, _D2, _D4))

    def se_of_mean(var):
        return float(math.sqrt(float(np.sum(np.maximum(var, 0.0) / n))) / G)

    rms = force["dte_rms"]
    out = dict(force_mean_std_error=se_of_mean(eF2 - eF * eF), dte_mean_std_error=se_of_mean(ed2 - ed * ed),
               dte_rms_std_error=se_of_mean(ed4 - ed2 * ed2) / (2.0 * rms) if rms > 0 else float("nan"))
    m = forces.size
    for name, q in zip(FORCE_QUANTILE_KEYS, GEAR_QUANTILES):
        d = math.sqrt(q * (1.0 - q) / m)
        lo, hi = sample_quantiles(forces, weights, (max(q - d, 0.0), min(q + d, 1.0)))
        out[f"{name}_std_error"] = float(0.5 * (hi - lo))
    out["dynamic_factor_std_error"] = out["force_q999_std_error"] / static if static > 0 else float("nan")
    return out


def region_masses_of(sums) -> dict:
    """Period means over the gear phases of the fractions of paths in Θ > β, Θ < −β and the free play |Θ| <= β
    (``mass_upper``, ``mass_lower``, ``mass_free``), each with the binomial standard error of a period mean of
    independent phase samples (``<name>_std_error``)."""
    G = sums.shape[0]
    n = sums[:, _N]
    below, lower = sums[:, _BELOW] / n, sums[:, _LOWER] / n
    out = {}
    for name, frac in (("mass_upper", 1.0 - below), ("mass_lower", lower), ("mass_free", below - lower)):
        out[name] = float(frac.mean())
        out[f"{name}_std_error"] = float(math.sqrt(float(np.sum(frac * (1.0 - frac) / n))) / G)
    return out
