"""The paper's RK4 scheme with switch location (Sect. 5.2, Fig. 5), plain numpy: the twin of ``kernels.rk4``.

One classical RK4 step of eq. (11) in the current region of eq. (3) (B(Θ) fixed to that region's branch, so the
right-hand side is linear); where the end point lies in another region, the switch time τ is located by Newton on
τ ↦ Θ_RK4(τ) − (±β) (the RK4 polynomial, safeguarded by the bracket), RK4 to the switch, then the rest of the step
in the new region. ``flow_rk4`` is this map with constant stiffness; ``flow_kt_events`` takes ``kt_substeps`` such
steps with the time-varying mesh stiffness κ(t) = κ(1 + a cos(2πt + ψ)), where no closed form exists in contact.
Start region, entry counts and the NaN beyond MAX_SEGMENTS segments as the exact map (``reference.flow``).

A segment that starts on Θ = ±β at rest (Φ = 0, its region from the sign of the acceleration) and whose RK4 end
point lies outside its region has the switch at its exit, not at its start: the bracket of the switch time is
lifted off the boundary first (``regions.lift_off``, the halving the exact map uses too), so no
switch has zero length and a state cannot chatter between two regions.

References
----------
Naess, A., Kolnes, F. E., Mo, E. (2007). Stochastic spur gear dynamics by numerical path integration.
Journal of Sound and Vibration 302(4-5), 936-950. Equation, section and figure numbers are the paper's.
"""
from __future__ import annotations

import math
import warnings

import numpy as np

from taichi_gear.numerics import FREE, KT_OMEGA_H, LOWER, MAX_SEGMENTS, RK4_MAXITER, RK4_XTOL, UPPER
from taichi_gear.params import GearParams
from taichi_gear.reference.elementary import rtsafe
from taichi_gear.reference.regions import FOUR_PI, TWO_PI, Consts, entries, lift_off, prepare, start_region

__all__ = ["flow_rk4", "flow_kt_events", "kt_substeps"]


def _rhs(reg, t, th, ph, c: Consts):
    """Region-r linear right-hand side (B fixed to the region's branch); in contact the stiffness is
    2κ(1 + a cos(2πt + ψ)) (a = ``c.kamp``; a = 0: exactly 2κ)."""
    kt = c.w2 * (1.0 + c.kamp * np.cos(TWO_PI * t + c.kph))
    k = np.where(reg != FREE, kt, 0.0)
    f = FOUR_PI * c.delta + np.where(reg == UPPER, kt * c.beta, np.where(reg == LOWER, -kt * c.beta, 0.0))
    return ph, f - c.delta * ph - k * th + c.eps * np.cos(TWO_PI * t)


def _rk4(reg, t, th, ph, h, c: Consts):
    """One classical RK4 step of length h (signed) in region ``reg``.

    Returns (θ1, φ1, mθ): mθ = (k1 + 2k2 + 2k3 + k4)/6 of Θ, so θ1 = θ + h·mθ.
    """
    a1, b1 = _rhs(reg, t, th, ph, c)
    a2, b2 = _rhs(reg, t + 0.5 * h, th + 0.5 * h * a1, ph + 0.5 * h * b1, c)
    a3, b3 = _rhs(reg, t + 0.5 * h, th + 0.5 * h * a2, ph + 0.5 * h * b2, c)
    a4, b4 = _rhs(reg, t + h, th + h * a3, ph + h * b3, c)
    mth = (a1 + 2.0 * a2 + 2.0 * a3 + a4) / 6.0
    mph = (b1 + 2.0 * b2 + 2.0 * b3 + b4) / 6.0
    return th + h * mth, ph + h * mph, mth


def _region_of(th, beta):
    return np.where(th > beta, UPPER, np.where(th < -beta, LOWER, FREE))


def flow_rk4(theta, phi, t0, dt, p: GearParams):
    """RK4 flow map with switch-time location, the scheme of Sect. 5.2 / Fig. 5 of the paper.

    One RK4 step in the current region (its own linear right-hand side); if the end point lies in
    another region, the switch time τ is found by Newton iteration on τ ↦ Θ_RK4(τ) − (±β) with
    derivative ≈ Φ_RK4(τ) (safeguarded by the bracket [0, Δt]); RK4 to the switch, then the rest of
    the step in the new region, again checking for switches. One RK4 step per segment (global
    order 4). A crossing and return within one step (in-out) is invisible to the end-point test.
    Start region on Θ = ±β as in ``reference.flow.flow_exact``. Shapes broadcast; dt may be negative.

    Returns
    -------
    theta, phi : ndarray
    """
    if isinstance(p, GearParams) and p.kappa_amp != 0.0:   # as kernels.flow.flow_step: substeps with k(t)
        th, ph, _, _ = flow_kt_events(theta, phi, t0, dt, p)
        return th, ph
    c, t0, dt, shape, th, ph = prepare(theta, phi, t0, dt, p, closed_form=False)
    th, ph, _, _ = _rk4_switching(th, ph, t0, dt, c)
    return th.reshape(shape), ph.reshape(shape)


def _rk4_switching(th, ph, t0, dt, c: Consts):
    """One RK4 step with switch location on flat arrays (th, ph changed in place); returns (th, ph, n_plus,
    n_minus), the entries counted in forward time as in ``reference.flow.flow_exact_events``."""
    n = th.size
    npl = np.zeros(n, dtype=np.int64)
    nmi = np.zeros(n, dtype=np.int64)
    if dt == 0.0 or n == 0:
        return th, ph, npl, nmi
    sgn = 1.0 if dt > 0 else -1.0
    t = np.full(n, t0 - math.floor(t0))
    rem = np.full(n, abs(dt))
    reg = start_region(th, ph, t, sgn, c)
    bad = ~(np.isfinite(th) & np.isfinite(ph))
    active = ~bad
    for _ in range(MAX_SEGMENTS):
        idx = np.nonzero(active)[0]
        if idx.size == 0:
            break
        r, ta, tha, pha, S = reg[idx], t[idx], th[idx], ph[idx], rem[idx]
        th1, ph1, _ = _rk4(r, ta, tha, pha, sgn * S, c)
        r1 = _region_of(th1, c.beta)
        sw = r1 != r
        fin = ~sw
        th[idx[fin]], ph[idx[fin]] = th1[fin], ph1[fin]
        rem[idx[fin]] = 0.0
        active[idx[fin]] = False
        s_i = np.nonzero(sw)[0]
        if s_i.size == 0:
            continue
        j = idx[s_i]
        rj, tj, thj, phj, Sj = r[s_i], ta[s_i], tha[s_i], pha[s_i], S[s_i]
        tau, bnd = _switch_time(rj, r1[s_i], tj, thj, phj, Sj, sgn, c)
        _, ph_s, _ = _rk4(rj, tj, thj, phj, sgn * tau, c)
        th[j] = bnd
        ph[j] = ph_s
        t[j] = tj + sgn * tau
        rem[j] = Sj - tau
        r_new = np.where(rj == FREE, np.where(bnd > 0, UPPER, LOWER), FREE)
        a, b = entries(sgn, rj, r_new)
        npl[j] += a
        nmi[j] += b
        reg[j] = r_new
        active[j] = rem[j] > 0.0
    if active.any():
        warnings.warn(f"flow_rk4: {int(active.sum())} state(s) needed more than MAX_SEGMENTS = "
                      f"{MAX_SEGMENTS} segments in one step; returned NaN", RuntimeWarning, stacklevel=2)
        th[active] = np.nan
        ph[active] = np.nan
    th[bad] = np.nan
    ph[bad] = np.nan
    return th, ph, npl, nmi


def _switch_time(rj, r1, tj, thj, phj, Sj, sgn, c: Consts):
    """(τ, bnd) of the segments (rows) in region ``rj`` whose RK4 end point lies in region ``r1``: the switch time
    τ in [0, S] by safeguarded Newton on the RK4 polynomial τ ↦ Θ_RK4(τ) − bnd (Sect. 5.2, Fig. 5) and the boundary
    bnd crossed (from contact its own, from free the side of the end point).

    A segment that starts on the boundary has the root 0 divided out: g(τ) = (Θ_RK4(τ) − bnd)/τ = sgn·mθ(τ) is
    solved instead, g(0) the start's sgn·Φ. Where Φ = 0 there (a start on ±β at rest, its region from the sign of
    the acceleration) g(0) = 0 would be the root: a switch of zero length, after which the state sits at rest on
    the boundary of the other region, where the RK4 end point can lie outside too (the step enters the first
    region and leaves it again): then it chatters between the two to MAX_SEGMENTS (NaN), else the step ends in the
    wrong region. So the lower end is lifted off the boundary (``regions.lift_off``) and τ is the exit after it."""
    bnd = np.where(rj == FREE, np.where(r1 == UPPER, c.beta, -c.beta), np.where(rj == UPPER, c.beta, -c.beta))
    on = thj == bnd

    def fun(x, k=slice(None)):
        th_x, ph_x, m = _rk4(rj[k], tj[k], thj[k], phj[k], sgn * x, c)
        xs = np.where(x > 0.0, x, 1.0)
        g = np.where(on[k], sgn * m, th_x - bnd[k])
        dg = np.where(on[k], (sgn * ph_x - sgn * m) / xs, sgn * ph_x)
        return g, dg

    lo, hi = np.zeros_like(Sj), Sj.copy()
    glo = np.where(on, sgn * phj, thj - bnd)
    ghi, _ = fun(Sj)
    lift = np.nonzero(on & (glo == 0.0))[0]
    if lift.size:
        interior = np.where((rj == UPPER) | ((rj == FREE) & (bnd < 0.0)), 1.0, -1.0)   # the sign of g inside
        lift_off(lift, lambda x: fun(x, lift)[:1], interior, Sj, [lo, glo], [hi, ghi], RK4_XTOL, RK4_MAXITER)
    tau, _, _ = rtsafe(fun, lo, hi, glo, ghi, RK4_XTOL * Sj, RK4_MAXITER)
    return tau, bnd


def kt_substeps(dt, kappa, kamp) -> int:
    """Substeps of a step dt with time-varying stiffness: ω_max·h <= KT_OMEGA_H, ω_max = sqrt(2κ(1 + |a|))
    (kernels.rk4.kt_substeps)."""
    return max(1, int(math.ceil(abs(dt) * math.sqrt(2.0 * kappa * (1.0 + abs(kamp))) / KT_OMEGA_H)))


def flow_kt_events(theta, phi, t0, dt, p: GearParams):
    """Flow with the time-varying mesh stiffness κ(t) = κ(1 + a cos(2πt + ψ)) (a = ``p.kappa_amp``): no closed
    form exists in contact, so ``kt_substeps`` RK4 steps with switch location (Sect. 5.2) make the step.
    Returns (theta, phi, n_plus, n_minus) as ``reference.flow.flow_exact_events``."""
    c, t0, dt, shape, th, ph = prepare(theta, phi, t0, dt, p, closed_form=False)
    n = kt_substeps(dt, c.kappa, c.kamp)
    h = dt / n
    npl = np.zeros(th.size, dtype=np.int64)
    nmi = np.zeros(th.size, dtype=np.int64)
    for j in range(n):
        th, ph, a, b = _rk4_switching(th, ph, t0 + j * h, h, c)
        npl += a
        nmi += b
    return th.reshape(shape), ph.reshape(shape), npl.reshape(shape), nmi.reshape(shape)
