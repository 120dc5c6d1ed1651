"""What a gear engineer reads off a result: engineering names, the paper's symbols, each value with its ±.

``summary(result)`` reads the metadata of a saved or returned run (``pi --stationary``, ``pi``, ``mc``,
``mc --stationary``) and gives

* P(contact loss) = P(|Θ| <= β), the free-play mass (eq. (3)), and P(back-side contact) = P(Θ < −β);
* P(contact loss per mesh cycle): 1 − (1 − P(Θ(0) <= β)) exp(−ν_sep), Poisson in the separations
  (``metrics.contact_loss_per_cycle``);
* separations per period (exits from drive-side contact Θ > β) and back-side impacts per period (entries into
  Θ < −β): Rice fluxes at ±β (``analysis.rice``);
* the mesh force 2κB(Θ) of eq. (11): mean, quantiles F₅₀, F₉₉, F₉₉.₉, and the dynamic factor F₉₉.₉ / 4πδ (4πδ the
  mean drive, the static force of eq. (9));
* the dynamic transmission error Θ − Θ_s, Θ_s = β + 2πδ/κ the static deflection: mean and rms.

Each ± comes from the result's own error estimate where it has one: for ``pi --stationary`` the metric errors of
``meta['error_estimate']['metrics']`` (a second solve with coarser cells plus the bounds); the separations take
the error of the impacts into Θ > β, as in a periodic stationary state every entry into contact is followed by
one exit, so the two rates per period are equal. For ``pi`` time stepping, ``meta['error_estimate']['gear']``
(|fine − coarse| of every gear metric; a stationary solve has it too). For Monte Carlo, the ensemble standard
errors of meta['gear'] (``<metric>_std_error``: the counted rates, the per-cycle contact loss, the means, the
transmission error's rms and the force quantiles by their order statistics, ``ensemble.gear_samples
.sample_errors``; ``stationary_mc``'s bound on P(Θ > β)). A quantity the result's estimate does not cover has no ±
(``error is None``, and ``error_source`` says so).

With a ``physical.PhysicalGear`` the values are also given in SI units: rates per second and per hour, forces in
N, the transmission error in µm (``physical.MeshScales``).

References
----------
Naess, A., Kolnes, F. E., Mo, E. (2007). Stochastic spur gear dynamics by numerical path integration.
Journal of Sound and Vibration 302(4-5), 936-950. Equation numbers are the paper's.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from taichi_gear.io import read_result
from taichi_gear.params import GearParams, ParamError
from taichi_gear.physical import scales as gear_scales
from taichi_gear.physical import to_params

__all__ = ["Entry", "Summary", "summary", "ENTRIES"]

NOT_ESTIMATED = "not covered by this result's error estimate"

# key -> (engineering name, paper's symbol, kind of quantity: 'probability', 'rate', 'force' or 'displacement')
ENTRIES = {
    "contact_loss": ("P(contact loss)", "P(|Θ| <= β), free-play mass", "probability"),
    "backside_contact": ("P(back-side contact)", "P(Θ < −β)", "probability"),
    "contact_loss_cycle": ("P(contact loss per mesh cycle)", "1 − (1 − P(Θ(0) <= β)) exp(−ν_sep), Poisson",
                           "probability"),
    "separations": ("separations", "exits from Θ > β (Rice flux at β)", "rate"),
    "backside_impacts": ("back-side impacts", "entries into Θ < −β (Rice flux at −β)", "rate"),
    "force_mean": ("mesh force mean", "E[2κB(Θ)]", "force"),
    "force_q50": ("mesh force median", "F50 of 2κB(Θ)", "force"),
    "force_q99": ("mesh force 99 % quantile", "F99 of 2κB(Θ)", "force"),
    "force_q999": ("mesh force 99.9 % quantile", "F99.9 of 2κB(Θ)", "force"),
    "force_static": ("static force", "4πδ", "force"),
    "dynamic_factor": ("dynamic factor", "F99.9 / 4πδ", "ratio"),
    "te_mean": ("transmission error mean", "E[Θ − Θs], Θs = β + 2πδ/κ", "displacement"),
    "te_rms": ("transmission error rms", "√E[(Θ − Θs)²]", "displacement"),
}
# the gear-metric key of meta['gear'] behind each entry that comes from there
_GEAR_KEYS = dict(contact_loss_cycle="contact_loss_per_cycle", separations="separations_per_period",
                  backside_impacts="backside_impacts_per_period",
                  force_mean="force_mean", force_q50="force_q50", force_q99="force_q99", force_q999="force_q999",
                  force_static="force_static", dynamic_factor="dynamic_factor", te_mean="dte_mean", te_rms="dte_rms")
_UNITS = dict(probability="", rate="per period", force="force unit of eq. (9)", ratio="",
              displacement="Θ units")


@dataclass(frozen=True)
class Entry:
    """One quantity: ``value`` ± ``error`` (None: not measured / not estimated) in the model's units, where the ±
    comes from (``error_source``), and ``si``: (value, error, unit) in physical units, or None."""

    key: str
    name: str
    symbol: str
    value: float | None
    error: float | None
    unit: str
    error_source: str
    si: tuple | None = None

    def text(self, status: str = "ok") -> str:
        """'name (symbol) = value ± error unit [= SI]' as printed; 'n/a (unreliable)' for an unreliable result."""
        head = f"{self.name} ({self.symbol})"
        if self.value is None:
            return f"{head}: not measured"
        if status == "unreliable":
            return f"{head} = n/a (unreliable)"
        pm = f" ± {self.error:.2g}" if self.error is not None else " (± not estimated)"
        out = f"{head} = {self.value:.4g}{pm}" + (f" {self.unit}" if self.unit else "")
        if self.si is not None:
            v, e, u = self.si
            out += " = " + "; ".join(f"{v[i]:.4g}" + (f" ± {e[i]:.2g}" if e is not None else "") + f" {u[i]}"
                                     for i in range(len(u)))
        return out


@dataclass(frozen=True)
class Summary:
    """The entries of ``summary`` with the result's kind, status and message."""

    kind: str
    status: str
    message: str
    entries: tuple

    def __getitem__(self, key: str) -> Entry:
        for e in self.entries:
            if e.key == key:
                return e
        raise KeyError(f"{key!r}; entries: {', '.join(e.key for e in self.entries)}")

    def lines(self) -> list:
        """One line per entry, the status last (as the commands print their results)."""
        return [e.text(self.status) for e in self.entries] + [f"{self.status}: {self.message}"]

    def to_dict(self) -> dict:
        return dict(kind=self.kind, status=self.status, message=self.message,
                    entries={e.key: dict(name=e.name, symbol=e.symbol, value=e.value, error=e.error, unit=e.unit,
                                         error_source=e.error_source, si=e.si) for e in self.entries})


def _meta(result) -> dict:
    if isinstance(result, dict):
        return result
    if isinstance(result, (str, Path)):
        return read_result(result)[1]
    meta = getattr(result, "meta", None)
    if isinstance(meta, dict):
        return meta
    raise ParamError(f"`result` must be a run result, its meta dict or a result path, got {type(result).__name__}")


def _num(v):
    return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) else None


def _masses(meta: dict) -> tuple:
    """{'upper', 'lower', 'free'} -> (value, error, source) of the landscape masses, where the result has them."""
    est = meta.get("error_estimate") or {}
    mt = meta.get("metrics") or est.get("fine_metrics") or {}
    errs = est.get("metrics") or {}
    out = {}
    if mt:
        for side in ("upper", "lower", "free"):
            e = _num(errs.get(f"mass_{side}"))
            out[side] = (_num(mt.get(f"mass_{side}")), e, "error estimate (|fine − coarse| + bounds)" if e is not None
                         else NOT_ESTIMATED)
        return out
    gm = meta.get("gear") or {}
    if meta.get("kind") == "mc" and _num(gm.get("mass_free")) is not None:   # period means over the gear phases
        return {side: (_num(gm.get(f"mass_{side}")), _num(gm.get(f"mass_{side}_std_error")),
                       "Monte Carlo standard error (period mean over the last period's phases)")
                for side in ("upper", "lower", "free")}
    smc = meta.get("stationary_mc")
    if smc:   # Monte Carlo from two starts: P(Θ > β) ± (half the spread + standard error); P(Θ < −β) ± its se
        up, low = _num(smc.get("p_upper")), _num(smc.get("p_lower"))
        e_up = _num(smc.get("p_upper_bound"))
        ses = [_num(q.get("p_lower_se")) for q in smc.get("per_start", [])]
        e_low = math.sqrt(sum(s * s for s in ses)) / len(ses) if ses and None not in ses else None
        src = "Monte Carlo (half the spread of the starts + standard error)"
        out["upper"] = (up, e_up, src)
        out["lower"] = (low, e_low, "Monte Carlo standard error")
        free = None if up is None or low is None else 1.0 - up - low
        e_free = None if e_up is None or e_low is None else e_up + e_low
        out["free"] = (free, e_free, src)
    return out


def _gear_error(meta: dict, key: str, gm: dict) -> tuple:
    """(error, source) of the gear metric behind the entry ``key``."""
    est = meta.get("error_estimate") or {}
    gk = _GEAR_KEYS[key]
    if key == "force_static":
        return 0.0, "exact (4πδ)"
    if est.get("gear") and _num(est["gear"].get(gk)) is not None:
        return _num(est["gear"][gk]), "error estimate (|fine − coarse| of the gear metrics)"
    if meta.get("kind") == "mc" or "stationary_mc" in meta:
        se = {"separations": "separations_std_error", "backside_impacts": "backside_impacts_std_error"}.get(
            key, f"{gk}_std_error")
        if _num(gm.get(se)) is not None:
            return _num(gm[se]), "Monte Carlo standard error"
        return None, "no Monte Carlo error for this quantity"
    stand_in = {"separations": "impacts_upper", "backside_impacts": "impacts_lower", "force_mean": "force_mean"}.get(key)
    errs = est.get("metrics") or {}
    if stand_in and _num(errs.get(stand_in)) is not None:
        why = ("error estimate of the impact rate into Θ > β (stationary: exits = entries per period)"
               if key == "separations" else f"error estimate of {stand_in}")
        return _num(errs[stand_in]), why
    return None, NOT_ESTIMATED


def _si(kind: str, value, error, scales, params: GearParams):
    """(values, errors, units) in SI units of one entry, or None."""
    if scales is None or value is None:
        return None
    if kind == "rate":
        conv = (scales.per_second, scales.per_hour)
        units = ("per s", "per h")
    elif kind == "force":
        conv, units = (scales.newtons,), ("N",)
    elif kind == "displacement":
        conv, units = (scales.displacement_um,), ("µm",)
    else:
        return None
    return (tuple(c(value) for c in conv), None if error is None else tuple(abs(c(error)) for c in conv), units)


def summary(result, gear=None) -> Summary:
    """The engineering summary of a result (module docstring).

    Parameters
    ----------
    result : a RunResult/MCResult, its ``meta`` dict, or the path of a result directory or ``result.npz``
    gear : physical.PhysicalGear or None
        Adds the SI values (rates per second and per hour, forces in N, transmission error in µm) at the gear's
        scales; the result's parameters should be ``physical.to_params(gear)`` (a mismatch is refused).

    Returns
    -------
    Summary: entries in the order of ``ENTRIES`` (a quantity the result does not hold has value None).
    """
    meta = _meta(result)
    params = GearParams(**meta["params"]) if "params" in meta else None
    scales = None
    if gear is not None:
        q = to_params(gear, params)
        if params is None or any(not math.isclose(getattr(q, k), getattr(params, k), rel_tol=1e-9)
                                 for k in ("beta", "delta", "eps", "kappa", "lam")):
            raise ParamError("`gear` does not give the result's parameters (physical.to_params(gear) != "
                             "meta['params']); allowed: the gear the result was computed for")
        scales = gear_scales(gear)
    masses = _masses(meta)
    gm = meta.get("gear") or {}
    entries = []
    for key, (name, symbol, kind) in ENTRIES.items():
        if key in ("contact_loss", "backside_contact"):
            value, error, source = masses.get("free" if key == "contact_loss" else "lower", (None, None, "not in "
                                                                                              "this result"))
        else:
            value = _num(gm.get(_GEAR_KEYS[key]))
            error, source = _gear_error(meta, key, gm) if value is not None else (None, "not in this result")
        unit = _UNITS[kind]
        entries.append(Entry(key=key, name=name, symbol=symbol, value=value, error=error, unit=unit,
                             error_source=source, si=_si(kind, value, error, scales, params)))
    return Summary(kind=str(meta.get("kind", "?")), status=str(meta.get("status", "?")),
                   message=str(meta.get("message", "")), entries=tuple(entries))
