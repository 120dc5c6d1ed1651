"""Model parameters of the dimensionless gear equation, eqs. (9)-(11) of the paper.

All quantities are dimensionless as in the paper: time is measured in periods of the
eccentricity forcing (forcing period 1), Θ is the relative angular displacement, Φ = dΘ/dt.

    dΘ = Φ dt
    dΦ = [4πδ − δΦ − 2κ B(Θ) + ε cos 2πt] dt + λ dW          (11)

with the backlash (dead-zone) function B of eq. (3) and half-backlash β. Beyond the paper (its "next step"):
a time-varying mesh stiffness κ(t) = κ (1 + a cos(2πt + ψ)) in both contact regions, the forcing period being
the mesh period (``kappa_amp`` = a, ``kappa_phase`` = ψ; a = 0 is the paper's model).

References
----------
Naess, A., Kolnes, F. E., Mo, E. (2007). Stochastic spur gear dynamics by numerical path integration.
Journal of Sound and Vibration 302(4-5), 936-950. Equation, section and figure numbers are the paper's.
"""
from __future__ import annotations

import dataclasses
import math
import re
from dataclasses import dataclass

__all__ = ["GearParams", "ParamError", "PRESETS", "PARAM_NAMES", "PARAM_RULES", "PAPER_NAMES", "preset"]


_ARG_MARK = re.compile(r"`([A-Za-z_][A-Za-z0-9_]*)`( = )?")


class ParamError(ValueError):
    """Bad user input. The message names the parameter and its allowed range.

    A message may mark the Python arguments it names in backquotes, ```dt` = 0.3 does not divide ...``: the
    message (``str(e)``) shows them as plain names (``dt = 0.3 does not divide ...``), and a command line shows
    them as its own flags with ``e.spelled({"dt": "--dt"})`` (``--dt 0.3 does not divide ...``). ``names`` lists
    the marked arguments.
    """

    def __init__(self, message="", *args):
        self.template = str(message)
        super().__init__(self.spelled({}), *args)

    def __reduce__(self):
        return type(self), (self.template,) + tuple(self.args[1:])

    @property
    def names(self) -> tuple:
        """The argument names the message marks, in order of appearance."""
        return tuple(dict.fromkeys(m.group(1) for m in _ARG_MARK.finditer(self.template)))

    def spelled(self, spelling: dict) -> str:
        """The message with every marked argument written as ``spelling[name]`` (``name = value`` becomes
        ``FLAG value``); a name not in ``spelling`` stays as it is."""
        def one(m):
            name, eq = m.group(1), m.group(2) or ""
            return f"{spelling[name]}{' ' if eq else ''}" if name in spelling else f"{name}{eq}"
        return _ARG_MARK.sub(one, self.template)


# name -> (human description, allowed-range text, predicate)
# Upper bounds: the model is dimensionless with forcing period 1 (Table 1: β 6e-4, δ 3e-4, ε 1e-4, κ 110, λ 1e-5).
# Each bound is orders of magnitude beyond any gear (a backlash of 1 rad, the damping critical within a hundredth of
# a period, a contact frequency of 1e4 per period) and below where the grids, steps and exponentials overflow.
MAX_BETA, MAX_DELTA, MAX_EPS, MAX_KAPPA, MAX_LAM = 1.0, 100.0, 100.0, 1e8, 100.0
PARAM_RULES = {
    "beta": ("half backlash β", f"0 < beta <= {MAX_BETA:g}", lambda v: 0 < v <= MAX_BETA),
    "delta": ("damping δ", f"0 <= delta <= {MAX_DELTA:g}", lambda v: 0 <= v <= MAX_DELTA),
    "eps": ("eccentricity forcing ε", f"0 <= eps <= {MAX_EPS:g}", lambda v: 0 <= v <= MAX_EPS),
    "kappa": ("mesh stiffness κ", f"0 < kappa <= {MAX_KAPPA:g}", lambda v: 0 < v <= MAX_KAPPA),
    "lam": ("noise strength λ", f"0 <= lam <= {MAX_LAM:g}", lambda v: 0 <= v <= MAX_LAM),
    "kappa_amp": ("mesh-stiffness modulation a of κ(1 + a cos(2πt + ψ))", "0 <= kappa_amp < 1",
                  lambda v: 0 <= v < 1),
    "kappa_phase": ("mesh-stiffness phase ψ (radians)", "any finite number", lambda v: True),
}
PARAM_NAMES = tuple(PARAM_RULES)
PAPER_NAMES = ("beta", "delta", "eps", "kappa", "lam")   # the parameters of the paper's model (a = 0)


@dataclass(frozen=True, kw_only=True)
class GearParams:
    """Dimensionless gear-pair parameters (Table 1 defaults; β = 6e-4 as in Fig. 2).

    Parameters
    ----------
    beta : float
        Half backlash β > 0: free play is |Θ| <= β, eq. (3).
    delta : float
        Linear damping δ >= 0; also sets the mean driving torque 4πδ, eq. (5).
    eps : float
        Amplitude ε >= 0 of the eccentricity forcing ε cos 2πt, eq. (8).
    kappa : float
        Mesh stiffness κ > 0; the contact restoring force is 2κ B(Θ).
    lam : float
        Noise strength λ >= 0 of the white noise on Φ, eq. (11).
    kappa_amp : float
        Modulation 0 <= a < 1 of the mesh stiffness κ(t) = κ (1 + a cos(2πt + ψ)) (default 0: constant κ).
    kappa_phase : float
        Phase ψ (radians) of that modulation against the eccentricity forcing ε cos 2πt.
    """

    beta: float = 6e-4
    delta: float = 3e-4
    eps: float = 1e-4
    kappa: float = 110.0
    lam: float = 1e-5
    kappa_amp: float = 0.0
    kappa_phase: float = 0.0

    def __post_init__(self):
        for name, (desc, rng, ok) in PARAM_RULES.items():
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise ParamError(f"parameter {name} ({desc}) must be a number, got {v!r}; allowed: {rng}")
            v = float(v)
            if not math.isfinite(v) or not ok(v):
                raise ParamError(f"parameter {name} ({desc}) = {v!r} is out of range; allowed: {rng}, finite")
            object.__setattr__(self, name, v)

    # ---- derived scales -------------------------------------------------------------
    @property
    def omega(self) -> float:
        """Undamped contact frequency sqrt(2κ) (rad per unit time)."""
        return math.sqrt(2.0 * self.kappa)

    @property
    def sigma_phi(self) -> float:
        """Std of Φ of the exact ε = 0 stationary PDF, λ/sqrt(2δ) (inf for δ = 0)."""
        return self.lam / math.sqrt(2.0 * self.delta) if self.delta > 0 else math.inf

    @property
    def sigma_theta(self) -> float:
        """Std of Θ of the contact part of the exact ε = 0 stationary PDF, σΦ/sqrt(2κ)."""
        return self.sigma_phi / self.omega

    @property
    def contact_offset(self) -> float:
        """Static penetration 4πδ/(2κ) of the upper contact equilibrium Θ* = β + 4πδ/(2κ)."""
        return 4.0 * math.pi * self.delta / (2.0 * self.kappa)

    @property
    def forced(self) -> bool:
        """True when the flow depends on the phase of the period (eps != 0 or kappa_amp != 0): no exact stationary
        PDF, no autonomous one-step operator, and the energy H is no invariant of the period map."""
        return self.eps != 0.0 or self.kappa_amp != 0.0

    @property
    def time_varying(self) -> bool:
        """True when the mesh stiffness varies in time (kappa_amp != 0): no closed-form flow in contact."""
        return self.kappa_amp != 0.0

    @property
    def kernel_args(self) -> tuple:
        """(β, δ, ε, κ, a, ψ): the parameter arguments of the Taichi kernels, in their order."""
        return (self.beta, self.delta, self.eps, self.kappa, self.kappa_amp, self.kappa_phase)

    def replace(self, **changes) -> "GearParams":
        """A copy with some fields changed (validated again)."""
        bad = [k for k in changes if k not in PARAM_NAMES]
        if bad:
            raise ParamError(f"unknown parameter {bad[0]!r}; valid names: {', '.join(PARAM_NAMES)}")
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


PRESETS = {
    # Table 1 of the paper, β = 6e-4 as in Fig. 2, λ = 1e-5 as in Sect. 6.2.
    "table1": GearParams(),
    # Fig. 4: δ lowered from 3e-4 to 0.5e-4.
    "low-damping": GearParams(delta=0.5e-4),
    # ε = 0: the stationary PDF is exact (Boltzmann), used for verification.
    "unforced": GearParams(eps=0.0),
    # ε = 0 with 100x damping and 100x noise: relaxes in ~33 periods; used by tests.
    "fast-relax": GearParams(eps=0.0, delta=3e-2, lam=1e-3),
    # Table 1 with a 20 % mesh-stiffness variation per mesh period (beyond the paper).
    "mesh-stiffness": GearParams(kappa_amp=0.2),
}


def preset(name: str) -> GearParams:
    """The named preset; an unknown name lists the valid ones."""
    try:
        return PRESETS[name]
    except KeyError:
        raise ParamError(f"unknown preset {name!r}; valid presets: {', '.join(PRESETS)}") from None
