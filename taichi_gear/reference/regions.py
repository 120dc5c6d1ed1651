"""What the exact flow map (``reference.flow``) and the RK4 scheme (``reference.rk4``) share: the derived
constants of the parameters, the argument checks, the regions of eq. (3) with the start-on-boundary rule, and the
forward-time counting of entries (numpy twins of ``taichi_gear.kernels.regions``).

Regions: free play |Θ| <= β (FREE), upper contact Θ > β (UPPER), lower contact Θ < −β (LOWER). A start point
exactly on Θ = ±β belongs to the region it moves into: the sign of Φ·sign(Δt), or, when Φ = 0, the sign of the
acceleration (the same in both regions: the field is continuous). Entries into Θ > β / Θ < −β count in forward
time whatever the sign of Δt (``reference.flow`` module docstring).

References
----------
Naess, A., Kolnes, F. E., Mo, E. (2007). Stochastic spur gear dynamics by numerical path integration.
Journal of Sound and Vibration 302(4-5), 936-950. Equation, section and figure numbers are the paper's.
"""
from __future__ import annotations

import math

import numpy as np

from taichi_gear.numerics import FREE, H_CONTACT, H_FREE, LOWER, RESONANCE_RTOL, UPPER
from taichi_gear.params import GearParams, ParamError

__all__ = ["Consts", "consts", "check_params", "prepare", "start_region", "entries", "lift_off", "TWO_PI",
           "FOUR_PI"]

TWO_PI = 2.0 * math.pi
FOUR_PI = 4.0 * math.pi


class Consts:
    """Scalars derived from the parameters, computed exactly as the kernels compute them."""

    def __init__(self, beta, delta, eps, kappa, kamp=0.0, kph=0.0):
        self.beta, self.delta, self.eps, self.kappa = float(beta), float(delta), float(eps), float(kappa)
        self.kamp, self.kph = float(kamp), float(kph)   # stiffness 2κ(1 + a cos(2πt + ψ)) in contact (RK4 only)
        om = TWO_PI
        self.w2 = 2.0 * self.kappa                      # ω²
        self.gam = 0.5 * self.delta                     # γ = δ/2
        self.disc = self.gam * self.gam - self.w2       # γ² − ω²  (< 0: underdamped)
        self.off = FOUR_PI * self.delta / self.w2       # Θ* − (±β): static penetration
        dw = self.w2 - om * om
        self.dres = dw * dw + (self.delta * om) ** 2    # |ω² − Ω² + iδΩ|²
        self.resonant = self.eps > 0 and self.dres <= RESONANCE_RTOL * (self.w2 + om * om) ** 2
        dres = self.dres if self.dres > 0 else 1.0
        self.ac = self.eps * dw / dres                  # contact particular: u_p = ac cos 2πt + bc sin 2πt
        self.bc = self.eps * self.delta * om / dres
        df = om * om + self.delta * self.delta
        self.af = self.eps * self.delta / df            # free particular: v_p = af cos 2πt + bf sin 2πt
        self.bf = self.eps * om / df
        self.amp_c = math.hypot(self.ac, self.bc)
        self.amp_f = math.hypot(self.af, self.bf)
        self.h_contact = H_CONTACT / math.sqrt(self.w2)
        self.h_free = H_FREE / max(1.0, self.delta)      # min(H_FREE, H_FREE/δ)


def consts(p: GearParams, closed_form: bool = True) -> Consts:
    """The derived constants of ``p``; ParamError where p is no GearParams or (``closed_form``) resonant."""
    if not isinstance(p, GearParams):
        raise ParamError(f"p must be a GearParams, got {type(p).__name__}")
    c = Consts(p.beta, p.delta, p.eps, p.kappa, p.kappa_amp, p.kappa_phase)
    if closed_form and c.resonant and c.kamp == 0.0:
        raise ParamError(
            "parameters kappa, delta: forcing 2π is resonant with the undamped contact oscillator "
            f"(2κ = {c.w2!r} ≈ 4π², δ = {p.delta!r}); the closed-form flow needs (2κ − 4π²)² + (2πδ)² > 0")
    return c


def check_params(p: GearParams, closed_form: bool = True) -> None:
    """Raise ParamError where the flow map cannot run: not a GearParams, or (exact map only,
    ``closed_form=True``) forcing resonant with the undamped contact oscillator."""
    consts(p, closed_form)


def _check_time(t0, dt):
    for name, v in (("t0", t0), ("dt", dt)):
        if isinstance(v, bool) or not np.isscalar(v) or not np.isfinite(float(v)):
            raise ParamError(f"{name} must be a finite scalar number, got {v!r}")
    return float(t0), float(dt)


def prepare(theta, phi, t0, dt, p, closed_form=True):
    """(Consts, t0, dt, shape, Θ, Φ) of a flow call: the constants (ParamError as ``consts``), the checked times
    and the broadcast start states as flat copies."""
    c = consts(p, closed_form)
    t0, dt = _check_time(t0, dt)
    th = np.asarray(theta, dtype=float)
    ph = np.asarray(phi, dtype=float)
    th, ph = np.broadcast_arrays(th, ph)
    return c, t0, dt, th.shape, th.ravel().copy(), ph.ravel().copy()


def start_region(theta, phi, tau, sgn, c: Consts):
    """Region of each start point; on Θ = ±β the region it moves into (module docstring)."""
    theta = np.asarray(theta, dtype=float)
    phi = np.asarray(phi, dtype=float)
    acc = FOUR_PI * c.delta - c.delta * phi + c.eps * np.cos(TWO_PI * tau)
    d = phi * sgn
    up_on = np.where(d != 0.0, d > 0.0, acc > 0.0)      # on +β: enters Θ > β?
    lo_on = np.where(d != 0.0, d < 0.0, acc < 0.0)      # on −β: enters Θ < −β?
    reg = np.where(theta > c.beta, UPPER, np.where(theta < -c.beta, LOWER, FREE))
    reg = np.where((theta == c.beta) & up_on, UPPER, reg)
    reg = np.where((theta == -c.beta) & lo_on, LOWER, reg)
    return reg.astype(np.int64)


def entries(sgn, r_from, r_to):
    """(entries into Θ > β, entries into Θ < −β) of crossings r_from -> r_to (arrays) in the integration direction
    sgn, counted in forward time (``reference.flow`` module doc): free -> contact forward, contact -> free backward."""
    if sgn > 0:
        return (r_from == FREE) & (r_to == UPPER), (r_from == FREE) & (r_to == LOWER)
    return (r_from == UPPER) & (r_to == FREE), (r_from == LOWER) & (r_to == FREE)


def lift_off(rows, values_at, interior, h, lo, hi, xtol, maxiter):
    """Lift the lower end of a root bracket off the boundary a segment starts on, moving into its region: there
    x = 0 is the start, not the root (Φ = 0, or the segment leaves again before a sign change is seen), and taking
    it would make a segment of zero length, the state chattering between the regions. x is halved from the upper
    end until the gap ``values_at(x)[0]`` has the ``interior`` sign; the bracket rows ``rows`` of ``lo`` and ``hi``
    (lists [x, gap, ...], the point and the values ``values_at`` returns there) are updated in place: the lower end
    at the point inside, the upper end at the last point outside. None inside above xtol·h: the lower end stays.
    The exact map (``reference.flow``) and the RK4 scheme (``reference.rk4``) both lift their brackets so."""
    a = hi[0][rows].copy()
    act = np.ones(rows.size, dtype=bool)
    for _ in range(maxiter):
        a = np.where(act, 0.5 * a, a)
        act &= a > xtol * h[rows]
        if not act.any():
            break
        vals = (a,) + tuple(values_at(a))
        inside = act & (vals[1] * interior[rows] > 0.0)
        for j, v in enumerate(vals):
            lo[j][rows[inside]] = v[inside]
            hi[j][rows[act & ~inside]] = v[act & ~inside]
        act &= ~inside
