"""How far a result can be trusted: status 'ok', 'warning' or 'unreliable' with the reasons.

``assess`` maps the diagnostics of a PI (time-stepped or stationary) or Monte Carlo result to a status:

unreliable when any of
  * λ = 0: no noise; PI of eq. (11) without diffusion has no stationary PDF and the numerical diffusion
    ratio r (``diagnostics.numerical_diffusion``) is infinite;
  * the mass that left the grid > MASS_UNRELIABLE (1 %) of the initial mass (the box did not hold the PDF);
  * the negative mass > NEG_UNRELIABLE (1 %) (the grid under-resolves the PDF);
  * |r| >= R_UNRELIABLE (1) or r is not finite (interpolation diffusion as large as the physical noise);
  * the stationary eigenpair is suspect or not converged;
  * the error estimate (L1 distance to the solve at coarser resolution) > tol (``DEFAULT_TOL``, ``--tol``);
  * a metric is impossible: a probability outside [0, 1] or a negative rate.
warning when any of
  * mass that left the grid > MASS_WARN, negative mass > NEG_WARN, r > R_WARN (0.1);
  * the error estimate > tol/2, or no error estimate was made.
ok otherwise.

``format_value`` never prints an impossible value, nor any value of an unreliable result, as a number.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

from taichi_gear.io import EXIT_CODES, Status

__all__ = ["Verdict", "assess", "exit_code", "format_value", "impossible_metrics", "never_seen", "DEFAULT_TOL",
           "MASS_UNRELIABLE", "NEG_UNRELIABLE", "R_UNRELIABLE", "R_WARN", "STATUSES", "EXIT_UNRELIABLE",
           "PROBABILITY_METRICS", "RATE_METRICS"]

STATUSES = tuple(str(s) for s in (Status.OK, Status.WARNING, Status.UNRELIABLE))   # a result's statuses, best first
DEFAULT_TOL = 0.02          # tolerance on the L1 error estimate of a PDF (Σ|p − p_coarse| hθhΦ)
MASS_UNRELIABLE = 0.01      # fraction of the initial mass that left the grid
MASS_WARN = 1e-3
NEG_UNRELIABLE = 0.01       # negative mass, fraction of the total
NEG_WARN = 1e-3
R_UNRELIABLE = 1.0          # numerical diffusion ratio
R_WARN = 0.1
PROB_SLACK = 1e-9           # rounding allowed on a probability
RATE_SLACK = 1e-6           # a rate this close below 0 is the B-spline's ringing on an empty region: printed as 0
EXIT_UNRELIABLE = EXIT_CODES[Status.UNRELIABLE]   # exit code of a command whose result is unreliable (io.EXIT_CODES)

PROBABILITY_METRICS = ("mass_upper", "mass_lower", "mass_free")
RATE_METRICS = ("impacts_upper", "impacts_lower")
INFINITE_WHEN_NEVER = {"mean_time_between_separations": "separations_per_period"}   # 1/rate: infinite at rate 0


@dataclass(frozen=True)
class Verdict:
    """``status`` an ``io.Status`` (a str: ``Status.OK == "ok"``; a word is parsed into one); ``reason`` one line
    (the reasons joined), ``reasons`` the list."""

    status: Status
    reasons: list = field(default_factory=list)

    def __post_init__(self):
        object.__setattr__(self, "status", Status.parse(self.status))

    @property
    def reason(self) -> str:
        return "; ".join(self.reasons) if self.reasons else "all checks passed"

    @property
    def ok(self) -> bool:
        return self.status == "ok"

    def to_dict(self) -> dict:
        return dict(status=self.status, message=self.reason, reasons=list(self.reasons))


def never_seen(name: str, value, metrics: dict | None) -> bool:
    """True where ``value`` is +inf and metric ``name`` is the mean time between events whose rate in ``metrics`` is
    exactly 0 (a gear that never separates): that infinity is the answer, not an overflow."""
    rate = INFINITE_WHEN_NEVER.get(name)
    return value == math.inf and rate is not None and (metrics or {}).get(rate) == 0


def impossible_metrics(metrics: dict | None) -> list:
    """Names and values of metrics that cannot be: probabilities outside [0, 1], negative or non-finite rates."""
    bad = []
    for k, v in (metrics or {}).items():
        if not isinstance(v, (int, float)) or isinstance(v, bool):
            continue
        if k in PROBABILITY_METRICS and not (-PROB_SLACK <= v <= 1 + PROB_SLACK):
            bad.append(f"{k} = {v:.4g} is not a probability")
        elif k in RATE_METRICS and not (v >= -RATE_SLACK and math.isfinite(v)):
            bad.append(f"{k} = {v:.4g} is a negative rate")
        elif not math.isfinite(v) and not never_seen(k, v, metrics):
            bad.append(f"{k} = {v} is not finite")
    return bad


def _num(x):
    try:
        x = float(x)
    except (TypeError, ValueError):
        return None
    return x


def assess(*, lam: float, mass_left: float | None = None, neg_mass: float | None = None, r: float | None = None,
           solver_status: str | None = None, solver_message: str = "", error_estimate: float | None = None,
           tol: float = DEFAULT_TOL, metrics: dict | None = None, estimate_expected: bool = True,
           extra_unreliable=(), extra_warnings=()) -> Verdict:
    """Status of a result from its diagnostics (the rules are in the module docstring).

    Parameters
    ----------
    lam : noise strength λ of the run
    mass_left : fraction of the initial mass that left the grid (time stepping), None if not applicable
    neg_mass : negative mass as a fraction of the total
    r : numerical diffusion ratio (energy the interpolation adds / λ²Δt/2)
    solver_status : 'ok', 'suspect', 'not-converged' of a stationary solve (None: no solver)
    error_estimate : L1 distance to the solve at coarser resolution (None: not made)
    tol : tolerance on ``error_estimate``
    metrics : landscape metrics (``analysis.landscape_metrics``), checked for impossible values
    estimate_expected : a missing error estimate is a warning
    """
    un, wa = [], []
    if not lam > 0:
        un.append("lam = 0: no noise, the PDF of eq. (11) is not smoothed by diffusion and PI cannot resolve it")
    ml = _num(mass_left)
    if ml is not None:
        if not math.isfinite(ml) or ml > MASS_UNRELIABLE:
            un.append(f"{ml:.3g} of the mass left the grid (> {MASS_UNRELIABLE:g}): the box does not hold the PDF")
        elif ml > MASS_WARN:
            wa.append(f"{ml:.3g} of the mass left the grid (> {MASS_WARN:g})")
    nm = _num(neg_mass)
    if nm is not None:
        if not math.isfinite(nm) or nm > NEG_UNRELIABLE:
            un.append(f"negative mass {nm:.3g} (> {NEG_UNRELIABLE:g}): the grid under-resolves the PDF")
        elif nm > NEG_WARN:
            wa.append(f"negative mass {nm:.3g} (> {NEG_WARN:g})")
    rv = _num(r)
    if rv is not None and lam > 0:
        if not math.isfinite(rv) or abs(rv) >= R_UNRELIABLE:
            un.append(f"numerical diffusion r = {rv:.3g} (|r| >= {R_UNRELIABLE:g}): interpolation smears as much as the noise")
        elif abs(rv) > R_WARN:
            wa.append(f"numerical diffusion r = {rv:.3g} > {R_WARN:g}")
    if solver_status is not None and solver_status != "ok":
        un.append(f"stationary solver: {solver_status}" + (f" ({solver_message})" if solver_message else ""))
    ee = _num(error_estimate)
    if ee is not None:
        if not math.isfinite(ee) or ee > tol:
            un.append(f"error estimate L1 {ee:.3g} > tol {tol:g}")
        elif ee > 0.5 * tol:
            wa.append(f"error estimate L1 {ee:.3g} > tol/2 = {0.5 * tol:g}")
    elif estimate_expected:
        wa.append("no error estimate")
    bad = impossible_metrics(metrics)
    if bad:
        un.append("impossible values: " + ", ".join(bad))
    un += list(extra_unreliable)
    wa += list(extra_warnings)
    if un:
        return Verdict("unreliable", un + wa)
    if wa:
        return Verdict("warning", wa)
    return Verdict("ok", [])


def exit_code(status, accept_unreliable: bool = False) -> int:
    """The exit code of ``io.EXIT_CODES`` for a status (0 for ok and warning, EXIT_UNRELIABLE for unreliable, 1 for
    failed); an unreliable result the user accepts exits 0."""
    st = Status.parse(status)
    return 0 if st == Status.UNRELIABLE and accept_unreliable else st.exit_code


def format_value(name: str, value, status: str, err=None, fmt: str = ".4f") -> str:
    """A metric as printed: 'value ± err', or 'n/a (unreliable)' for an unreliable result or an impossible value."""
    v = _num(value)
    if v is None or impossible_metrics({name: v}):
        return "n/a (impossible value)"
    if status == "unreliable":
        return "n/a (unreliable)"
    if name in RATE_METRICS or name in PROBABILITY_METRICS:
        v = min(max(v, 0.0), 1.0) if name in PROBABILITY_METRICS else max(v, 0.0)
    e = _num(err)
    return f"{v:{fmt}}" + (f" ± {e:{fmt}}" if e is not None and math.isfinite(e) else "")
