"""Initial PDFs: the ``--init gauss:MT,MP,ST,SP`` spec shared by path integration and Monte Carlo.

A Gaussian in (Θ, Φ) with means (MT, MP) and standard deviations (ST, SP), independent axes.
The default is the start of the paper's Fig. 6: centred at the origin with most mass inside the
free play, ST = β/3, SP = FIG6_PHI_STD. ``FIG9`` is the offset narrow start of Fig. 9, placed near the
P(m, 1, 1)-like orbits (lower contact, moving up).

References
----------
Naess, A., Kolnes, F. E., Mo, E. (2007). Stochastic spur gear dynamics by numerical path integration.
Journal of Sound and Vibration 302(4-5), 936-950. Equation, section and figure numbers are the paper's.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from taichi_gear.grid import Grid
from taichi_gear.params import GearParams, ParamError

__all__ = ["GaussInit", "parse_init", "default_init", "fig9_init", "MIN_MASS_ON_GRID"]

FIG6_PHI_STD = 1e-3       # Φ spread of the Fig. 6 start (the Monte Carlo start of docs/numerics.md)
MIN_MASS_ON_GRID = 0.5    # an initial PDF with less mass than this on the grid is refused


@dataclass(frozen=True, kw_only=True)
class GaussInit:
    """Independent Gaussian initial PDF N(mt, st²) × N(mp, sp²)."""

    mt: float
    mp: float
    st: float
    sp: float

    def __post_init__(self):
        for k in ("mt", "mp", "st", "sp"):
            if not math.isfinite(getattr(self, k)):
                raise ParamError(f"`init`: {k} = {getattr(self, k)!r} must be finite")
        if self.st <= 0 or self.sp <= 0:
            raise ParamError(f"`init`: standard deviations ST={self.st}, SP={self.sp} must be > 0")

    @property
    def spec(self) -> str:
        return f"gauss:{self.mt!r},{self.mp!r},{self.st!r},{self.sp!r}"

    def pdf(self, grid: Grid) -> np.ndarray:
        """Node values of the PDF on ``grid`` (not renormalised: mass off the grid stays off)."""
        th, ph = grid.theta, grid.phi
        gt = np.exp(-0.5 * ((th - self.mt) / self.st) ** 2) / (self.st * math.sqrt(2 * math.pi))
        gp = np.exp(-0.5 * ((ph - self.mp) / self.sp) ** 2) / (self.sp * math.sqrt(2 * math.pi))
        return np.outer(gt, gp)

    def mass_on_grid(self, grid: Grid) -> float:
        """Exact Gaussian mass inside the grid box."""
        def cdf(x, m, s):
            return 0.5 * (1 + math.erf((x - m) / (s * math.sqrt(2))))
        mt = cdf(grid.theta_max, self.mt, self.st) - cdf(grid.theta_min, self.mt, self.st)
        mp = cdf(grid.phi_max, self.mp, self.sp) - cdf(grid.phi_min, self.mp, self.sp)
        return mt * mp

    def check_on(self, grid: Grid):
        """Refuse an initial PDF mostly outside the grid (before any kernel runs)."""
        m = self.mass_on_grid(grid)
        if m < MIN_MASS_ON_GRID:
            raise ParamError(f"`init` {self.spec}: only {m:.3g} of its mass lies on the grid "
                             f"(theta {grid.theta_min:.3g}..{grid.theta_max:.3g}, phi {grid.phi_min:.3g}..{grid.phi_max:.3g}); "
                             f"allowed: at least {MIN_MASS_ON_GRID}")

    def sample(self, n: int, rng: np.random.Generator):
        """n samples (theta, phi)."""
        return rng.normal(self.mt, self.st, n), rng.normal(self.mp, self.sp, n)


def default_init(p: GearParams) -> GaussInit:
    """The Fig. 6 start: centred at the origin, most mass inside the free play."""
    return GaussInit(mt=0.0, mp=0.0, st=p.beta / 3, sp=FIG6_PHI_STD)


def fig9_init(p: GearParams) -> GaussInit:
    """The Fig. 9 start: narrow, offset to the lower contact edge, moving up (P(m,1,1)-like)."""
    return GaussInit(mt=-p.beta, mp=1.5e-3, st=p.beta / 20, sp=1e-4)


def parse_init(text: str | None, p: GearParams) -> GaussInit:
    """``'gauss:MT,MP,ST,SP'``, ``'fig6'``, ``'fig9'`` or None (the Fig. 6 default)."""
    if text is None or text == "fig6":
        return default_init(p)
    if text == "fig9":
        return fig9_init(p)
    if not text.startswith("gauss:"):
        raise ParamError(f"`init` {text!r}: allowed forms are gauss:MT,MP,ST,SP, fig6, fig9")
    try:
        mt, mp, st, sp = (float(x) for x in text[len("gauss:"):].split(","))
    except ValueError:
        raise ParamError(f"`init` {text!r}: expected four numbers gauss:MT,MP,ST,SP") from None
    return GaussInit(mt=mt, mp=mp, st=st, sp=sp)
