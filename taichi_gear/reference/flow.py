"""Plain-numpy flow maps of the deterministic gear equation, the twins of ``taichi_gear.kernels.flow``.

Deterministic part of eq. (11), state x = (Θ, Φ), forcing period 1:

    Θ' = Φ,   Φ' = 4πδ − δΦ − 2κ B(Θ) + ε cos 2πt,          B of eq. (3).

In each region the right-hand side is linear with constant coefficients plus the forcing,
x' = A_r x + f_r + e ε cos 2πt:

* free play |Θ| <= β:   A = [[0, 1], [0, −δ]],    f = (0, 4πδ);
* upper contact Θ > β:  A = [[0, 1], [−2κ, −δ]],  f = (0, 4πδ + 2κβ);
* lower contact Θ < −β: A = [[0, 1], [−2κ, −δ]],  f = (0, 4πδ − 2κβ).

``flow_exact`` uses the closed form in each region and locates every crossing of Θ = ±β inside the
step by root finding on that closed form (bracketing by sampling, then safeguarded Newton); it is
exact up to rounding. The scheme of Sect. 5.2 / Fig. 5 of the paper (one classical RK4 step in the
current region and, when the end point lies in another region, a Newton iteration for the switch time
on the RK4 polynomial, then RK4 for the rest of the step in the new region) is ``reference.rk4``; so is
the flow with a time-varying stiffness (``flow_kt_events``), which ``flow_exact_events`` hands over to.
The derived constants, the start-region rule and the entry counting both maps share are in
``reference.regions``.

Crossing search of the exact map, per region segment: (i) a cheap certificate (amplitude and speed
bounds of the closed form) proves that no boundary can be reached in the remaining time, then only
the end point is evaluated; otherwise (ii) the closed form is sampled at intervals h <= 0.1/ω in
contact, <= 0.05 in free play; in each interval where Φ changes sign the turning point is located
(safeguarded Newton on Φ) and tested too, so a graze in and out within one interval is found;
(iii) the first sign change of Θ − (±β) is bracketed and refined by safeguarded Newton to a step
below 1e-13·h (quadratic convergence: time error ~1e-26 h, i.e. rounding). The state on the
crossing is set to exactly ±β and the next segment starts in the region entered.

Cost of a crossing (``scripts/bench_crossing.py`` measures it against the earlier solver):

* the Newton iteration starts at the root of the quintic Hermite model of the gap g on the bracket [a, b]
  from g, g' = sgn·Φ, g'' = dΦ/dt at both ends (all known from the sampling; error ~ g⁽⁶⁾(b − a)⁶/46080), so
  one Newton step is usually the last: the iteration also stops on a Newton step dx whose predicted residual
  r = |g''| dx²/2 + |g'''| |dx|³/6 is below GAP_RTOL·β and r/|g'| below ROOT_XTOL·h (``rtsafe``);
* Φ at the crossing is the Taylor polynomial Φ + Φ' Δ + Φ'' Δ²/2 from the last Newton point (|Δ| <=
  NEWTON_DXMAX·h: exact to rounding) instead of one more closed-form evaluation;
* the forcing phase (cos 2πτ, sin 2πτ) is carried from segment to segment by angle addition, a segment point
  needs one sincos of πs (and of ω_d s in contact), computed like e^{−γs} and phi1, phi2 by short Taylor
  polynomials where the argument is small (``reference.elementary``): no libm call inside a short step;
* a turning point outside by less than GRAZE_RTOL·β (below the round-off of the gap) is a graze counted as
  inside, a rest of the step below TAIL_RTOL·|Δt| after a crossing is not integrated, and a segment that starts
  on Θ = ±β moving into its region ends at its exit, not at its start (``regions.lift_off``): a trajectory cannot
  chatter between two regions in segments of zero length.

Conventions shared with the kernels (one to one):

* ``t0`` and ``dt`` are scalars; ``dt`` may be negative (backward map, as the PI step of eq. (12)
  needs). Only the phase ``t0 − floor(t0)`` of the forcing is used.
* A start point exactly on Θ = ±β belongs to the region it moves into: the sign of Φ·sign(Δt),
  or, when Φ = 0, the sign of the acceleration (the same in both regions: the field is continuous).
* ``n_plus`` / ``n_minus`` count the entries into Θ > β / Θ < −β of the trajectory piece between
  t0 and t0 + Δt *in forward time*: for Δt > 0 the crossings free -> contact, for Δt < 0 the
  crossings contact -> free met while integrating backward. So a forward step from x0 and the
  backward step from its image give the same counts. A start exactly on the boundary is not an entry.
* A step that would need more than ``MAX_SEGMENTS`` region segments returns NaN (and warns here).

Known blind spot of the exact map: two crossings closer together than one sampling interval
(a trajectory that grazes Θ = ±β with two turning points inside one interval, ≤ 0.1/ω in contact,
≤ 0.05 in free play) are not resolved, unless the interval starts on that boundary (the lift-off); one
turning point per interval is (it is located explicitly).

References
----------
Naess, A., Kolnes, F. E., Mo, E. (2007). Stochastic spur gear dynamics by numerical path integration.
Journal of Sound and Vibration 302(4-5), 936-950. Equation, section and figure numbers are the paper's.
"""
from __future__ import annotations

import math
import warnings

import numpy as np

from taichi_gear.reference.elementary import exp_small, hermite_guess, phi12, rtsafe, sincos, sincos_turns, sinh
from taichi_gear.numerics import (CERT_MARGIN, FREE, GAP_RTOL, GRAZE_RTOL, H_CONTACT, H_FREE, LOWER,  # noqa: F401
                                  MAX_SEGMENTS, NEWTON_DXMAX, PHI_SERIES, PHI_TERMS, RESONANCE_RTOL, RK4_MAXITER,
                                  RK4_XTOL, ROOT_MAXITER, ROOT_XTOL, SINH_SERIES, TAIL_RTOL, UPPER)
from taichi_gear.params import GearParams, ParamError
from taichi_gear.reference.regions import (FOUR_PI, TWO_PI, Consts, check_params, consts, entries,  # noqa: F401
                                           lift_off, prepare, start_region)
from taichi_gear.reference.rk4 import flow_kt_events

__all__ = [
    "flow_exact", "flow_exact_events", "crossings", "check_params", "Consts", "consts",
    "start_region", "segment_eval", "closed_form",
    "H_CONTACT", "H_FREE", "MAX_SEGMENTS", "ROOT_MAXITER", "ROOT_XTOL", "RESONANCE_RTOL",
    "PHI_SERIES", "PHI_TERMS", "SINH_SERIES", "CERT_MARGIN", "RK4_MAXITER", "RK4_XTOL",
]


# ---- elementary functions, written as the kernels write them --------------------------------
def _phases(tau, s, cs0=None):
    """Forcing phases of a segment point from one sincos of πs by angle addition (as the kernel's ``_seg_eval``):
    (cos 2π(τ+s), sin 2π(τ+s), sin πs, cos 2π(τ+s/2), sin 2π(τ+s/2)); ``cs0`` = (cos 2πτ, sin 2πτ) where carried
    from segment to segment (``_advance_phase``), else computed from τ."""
    ct, st = _phase(tau, cs0)
    sh, ch = sincos(np.pi * s)
    c2s = 1.0 - 2.0 * sh * sh
    s2s = 2.0 * sh * ch
    return ct * c2s - st * s2s, st * c2s + ct * s2s, sh, ct * ch - st * sh, st * ch + ct * sh


def _phase(tau, cs0=None):
    """(cos 2πτ, sin 2πτ): ``cs0`` where given (carried as the kernel carries it), else from τ."""
    if cs0 is not None:
        return cs0
    tau = np.asarray(tau, dtype=float)
    sn, cs = sincos_turns(tau)
    return cs, sn


def _advance_phase(ct, st, s):
    """(cos 2π(τ+s), sin 2π(τ+s)) from (cos 2πτ, sin 2πτ) by angle addition (the kernel's ``_advance_phase``)."""
    sn, cs = sincos(TWO_PI * np.asarray(s, dtype=float))
    return ct * cs - st * sn, st * cs + ct * sn


def _cs(c: Consts, s):
    """C(s), S(s) of the damped oscillator: cos(ωd s), sin(ωd s)/ωd (or cosh/sinh; or 1, s)."""
    s = np.asarray(s, dtype=float)
    if c.disc < 0.0:
        wd = math.sqrt(-c.disc)
        sn, cs = sincos(wd * s)
        return cs, sn / wd
    if c.disc > 0.0:
        mu = math.sqrt(c.disc)
        e = np.exp(mu * s)
        return 0.5 * (e + 1.0 / e), sinh(mu * s) / mu
    return np.ones_like(s), s.copy()


# ---- one region segment in closed form ------------------------------------------------------
def closed_form(reg, tau, th0, ph0, c: Consts, cs0=None):
    """Homogeneous constants of a segment starting at phase ``tau`` from (th0, ph0) in region ``reg``.

    Contact: u = Θ − Θ*, Θ* = ±β + 4πδ/ω²; w0 = u0 − u_p(τ), wv0 = Φ0 − u_p'(τ).
    Free: c1 = Φ0 − v_p(τ), c2 unused (0); then Φ(s) = v_p + e^{−δs} c1 + 4πδ s phi1(−δs).
    Returns (c1, c2) arrays. ``cs0``: (cos 2πτ, sin 2πτ) if carried (``_phase``).
    """
    reg = np.asarray(reg)
    cf, sf = _phase(tau, cs0)
    thstar = np.where(reg > 0, c.beta, -c.beta) + c.off
    up = c.ac * cf + c.bc * sf
    upd = TWO_PI * (c.bc * cf - c.ac * sf)
    vp = c.af * cf + c.bf * sf
    contact = reg != FREE
    c1 = np.where(contact, (th0 - thstar) - up, ph0 - vp)
    c2 = np.where(contact, ph0 - upd, 0.0)
    return c1, c2


def segment_eval(reg, tau, c1, c2, s, c: Consts, cs0=None):
    """Closed-form solution at signed elapsed time ``s`` of a segment (eqs. in the module docstring).

    Returns (q, phi, acc): contact q = Θ − Θ* ; free q = Θ − Θ0 ; Φ ; dΦ/dt.
    """
    reg = np.asarray(reg)
    s = np.asarray(s, dtype=float)
    cf, sf, sh, cm, sm = _phases(tau, s, cs0)
    # contact
    C, S = _cs(c, s)
    E = exp_small(-c.gam * s)
    w = E * (c1 * C + (c2 + c.gam * c1) * S)
    wv = E * (c2 * C - (c.w2 * c1 + c.gam * c2) * S)
    up = c.ac * cf + c.bc * sf
    upd = TWO_PI * (c.bc * cf - c.ac * sf)
    q_c = up + w
    ph_c = upd + wv
    acc_c = -c.delta * ph_c - c.w2 * q_c + c.eps * cf
    # free: Φ = v_p(t) + e^{−δs} c1 + 4π(1 − e^{−δs}),  Θ − Θ0 = ∫v_p + c1 s phi1 + 4πδ s² phi2
    vp = c.af * cf + c.bf * sf
    z = -c.delta * s
    p1, p2 = phi12(z)
    e = np.where(np.abs(z) < PHI_SERIES, 1.0 + z * p1, np.exp(z))      # e^z = 1 + z phi1(z)
    ph_f = vp + e * c1 + FOUR_PI * c.delta * s * p1
    ip = (sh / np.pi) * (c.af * cm + c.bf * sm)       # sin(Ωs/2)/π · v_p(τ + s/2)
    q_f = ip + c1 * s * p1 + FOUR_PI * c.delta * s * s * p2
    acc_f = FOUR_PI * c.delta - c.delta * ph_f + c.eps * cf
    contact = reg != FREE
    return (np.where(contact, q_c, q_f), np.where(contact, ph_c, ph_f), np.where(contact, acc_c, acc_f))


def _jerk(reg, tau, s, ph, acc, c: Consts, cs0=None):
    """d²Φ/dt² of the region's linear dynamics at t = τ + s from (Φ, dΦ/dt) there (the kernel's ``_seg_eval``[3]):
    contact −δ Φ' − 2κ Φ − 2πε sin 2πt, free −δ Φ' − 2πε sin 2πt."""
    k = np.where(np.asarray(reg) != FREE, c.w2, 0.0)
    return -c.delta * acc - k * ph - TWO_PI * c.eps * _phases(tau, np.asarray(s, dtype=float), cs0)[1]


def _start_acc(reg, th0, ph0, tau, c: Consts, cs0=None):
    """dΦ/dt of a segment's start state (Θ0, Φ0) at phase tau in region ``reg``."""
    thstar = np.where(np.asarray(reg) > 0, c.beta, -c.beta) + c.off
    force = np.where(np.asarray(reg) != FREE, -c.w2 * (th0 - thstar), FOUR_PI * c.delta)
    return c.eps * _phase(tau, cs0)[0] - c.delta * ph0 + force


def _outside(reg, q, th0, c: Consts):
    """Gaps to the region's boundaries and whether the point has left the region.

    Returns (out, gap_to_crossed_boundary, bnd_sign): bnd_sign +1 for Θ = β, −1 for Θ = −β.
    """
    g_c = c.off + q                       # contact: Θ − (±β)
    g_p = (th0 - c.beta) + q              # free: Θ − β
    g_m = (th0 + c.beta) + q              # free: Θ + β
    out_u = g_c <= 0.0
    out_l = g_c >= 0.0
    out_fp = g_p >= 0.0
    out_fm = g_m <= 0.0
    out = np.where(reg == UPPER, out_u, np.where(reg == LOWER, out_l, out_fp | out_fm))
    bsign = np.where(reg == UPPER, 1, np.where(reg == LOWER, -1, np.where(out_fp, 1, -1)))
    return out, bsign


def _gap(reg, q, th0, bsign, c: Consts):
    """Θ − bsign·β of a segment point, in the cancellation-free form."""
    return np.where(reg != FREE, c.off + q, np.where(bsign > 0, (th0 - c.beta) + q, (th0 + c.beta) + q))


def _certified(reg, th0, ph0, c1, c2, S, sgn, c: Consts):
    """True where the segment provably stays in its region over [0, S] (skip the sampling)."""
    grow = np.exp(c.gam * S) if sgn < 0 else 1.0
    # contact, underdamped: |w| <= e^{−γ s} sqrt(w0² + ((wv0 + γ w0)/ωd)²)
    if c.disc < 0.0:
        wd = math.sqrt(-c.disc)
        aw = np.sqrt(c1 * c1 + ((c2 + c.gam * c1) / wd) ** 2) * grow
        reach = (c.amp_c + aw) * (1.0 + CERT_MARGIN)
        # |Φ| <= 2π A_c + e^{−γ s} sqrt(wv0² + ((ω² w0 + γ wv0)/ωd)²): short steps deep in contact
        vw = np.sqrt(c2 * c2 + ((c.w2 * c1 + c.gam * c2) / wd) ** 2) * grow
        travel = (TWO_PI * c.amp_c + vw) * S * (1.0 + CERT_MARGIN)
        # gap Θ − (±β) = off + q with |q| <= reach: upper stays while gap > 0, lower while gap < 0
        ok_c = np.where(reg == UPPER, (c.off - reach > 0.0) | ((th0 - c.beta) - travel > 0.0),
                        (c.off + reach < 0.0) | ((th0 + c.beta) + travel < 0.0))
    else:
        ok_c = np.zeros(np.shape(th0), dtype=bool)
    # free: Φ(s) − Φ0 = v_p(t) − v_p(τ) + (e^{−δs} − 1)(c1 − 4π), so |Φ(s)| <= |Φ0| + 2 A_f + δ S e^{δS} |c1 − 4π|
    fgrow = np.exp(c.delta * S) if sgn < 0 else 1.0
    phib = (np.abs(ph0) + 2.0 * c.amp_f + c.delta * S * fgrow * np.abs(c1 - FOUR_PI)) * (1.0 + CERT_MARGIN)
    ok_f = (th0 + phib * S < c.beta) & (th0 - phib * S > -c.beta)
    return np.where(reg != FREE, ok_c, ok_f)


def _segment_round(th, ph, tau, reg, S, sgn, c: Consts, cs=None):
    """Advance each state through its current region for at most S (arrays), vectorised.

    ``cs`` = (cos 2πτ, sin 2πτ) carried from the previous segment (None: from τ).
    Returns (th, ph, elapsed, crossed, bsign, cs): the state at the end of the segment, the time used
    (= S when no crossing), whether a crossing ended it, which boundary, and the phase (cos, sin) at the
    crossing (``_advance_phase``; unchanged where none).
    """
    n = th.shape[0]
    ct, st = _phase(tau, cs)
    c1, c2 = closed_form(reg, tau, th, ph, c, (ct, st))
    cert = _certified(reg, th, ph, c1, c2, S, sgn, c)
    crossed, bsign, lo, hi, h = _bracket(th, ph, tau, reg, S, sgn, c, c1, c2, (ct, st), cert)
    # crossings: root of the gap on [lo, hi]
    th_new = np.empty(n)
    ph_new = np.empty(n)
    elapsed = S.copy()
    ct, st = _locate(th, ph, tau, reg, sgn, c, c1, c2, (ct, st), crossed, bsign, lo, hi, h, th_new, ph_new, elapsed)
    y = np.nonzero(~crossed)[0]
    if y.size:
        q, phy, _ = segment_eval(reg[y], tau[y], c1[y], c2[y], sgn * S[y], c, (ct[y], st[y]))
        th_new[y] = np.where(reg[y] != FREE, np.where(reg[y] > 0, c.beta, -c.beta) + c.off + q, th[y] + q)
        ph_new[y] = phy
    return th_new, ph_new, elapsed, crossed, bsign, (ct, st)


def _bracket(th, ph, tau, reg, S, sgn, c: Consts, c1, c2, cs, cert):
    """Step 1 of ``_segment_round``: sample each uncertified segment at most every h_contact / h_free and bracket
    its first crossing: (crossed, bsign, lo, hi, h), the bracket [lo, hi] of each crossing and the sampling step h.
    A sign change of Φ between samples is a turning point, located first (it can carry the state outside and back
    between two samples)."""
    n = th.shape[0]
    ct, st = cs
    crossed = np.zeros(n, dtype=bool)
    bsign = np.zeros(n, dtype=np.int64)
    lo = np.zeros(n)
    hi = np.zeros(n)
    found = cert.copy()
    hmax = np.where(reg != FREE, c.h_contact, c.h_free)
    nsamp = np.maximum(np.ceil(S / hmax), 1.0)
    h = S / nsamp
    nmax = int(nsamp[~cert].max()) if (~cert).any() else 0
    sig_prev = np.zeros(n)
    d_prev = ph * sgn
    for k in range(1, nmax + 1):
        act = np.nonzero(~found & (k <= nsamp))[0]
        if act.size == 0:
            break
        ra, ta, c1a, c2a, t0a = reg[act], tau[act], c1[act], c2[act], th[act]
        csa = (ct[act], st[act])
        sk = np.where(k == nsamp[act], S[act], k * h[act])
        q, phk, _ = segment_eval(ra, ta, c1a, c2a, sgn * sk, c, csa)
        dk = phk * sgn
        out_k, bs_k = _outside(ra, q, t0a, c)
        sp = sig_prev[act]
        ext = dk * d_prev[act] < 0.0
        lo_a, hi_a = sp.copy(), sk.copy()
        ev = np.zeros(act.size, dtype=bool)
        bs = bs_k.copy()
        if ext.any():
            e = np.nonzero(ext)[0]
            re, te, c1e, c2e = ra[e], ta[e], c1a[e], c2a[e]
            cse = (csa[0][e], csa[1][e])

            def fphi(x, curv=False, re=re, te=te, c1e=c1e, c2e=c2e, cse=cse):
                _, f, a = segment_eval(re, te, c1e, c2e, sgn * x, c, cse)
                if curv:
                    return f, sgn * a, _jerk(re, te, sgn * x, f, a, c, cse)
                return f, sgn * a

            # Hermite start from Φ, sgn·dΦ/dt, d²Φ/dt² at both ends (at σ = 0 from the start state, as the kernel)
            _, alo, jlo = fphi(sp[e], True)
            a0 = _start_acc(re, t0a[e], ph[act][e], te, c, cse)
            alo = np.where(sp[e] == 0.0, sgn * a0, alo)
            jlo = np.where(sp[e] == 0.0, _jerk(re, te, 0.0, ph[act][e], a0, c, cse), jlo)
            _, ahi, jhi = fphi(sk[e], True)
            x0 = hermite_guess(sp[e], sk[e], d_prev[act][e] * sgn, alo, jlo, phk[e], ahi, jhi)
            se, _, _ = rtsafe(fphi, sp[e], sk[e], d_prev[act][e] * sgn, phk[e], ROOT_XTOL * h[act][e], ROOT_MAXITER,
                               x0=x0)
            qe, _, _ = segment_eval(re, te, c1e, c2e, sgn * se, c, cse)
            out_e, bs_e = _outside(re, qe, t0a[e], c)
            # a turning point outside by less than GRAZE_RTOL·β (below the round-off of the gap) counts as inside
            out_e = out_e & (np.abs(_gap(re, qe, t0a[e], bs_e, c)) > GRAZE_RTOL * c.beta)
            # turning point outside: crossing in [σ_prev, σ_e]; else crossing (if any) in [σ_e, σ_k]
            ev[e] = out_e | out_k[e]
            hi_a[e] = np.where(out_e, se, sk[e])
            lo_a[e] = np.where(out_e, sp[e], se)
            bs[e] = np.where(out_e, bs_e, bs_k[e])
        ne = ~ext
        ev[ne] = out_k[ne]
        hit = act[ev]
        found[hit] = True
        crossed[hit] = True
        lo[hit], hi[hit], bsign[hit] = lo_a[ev], hi_a[ev], bs[ev]
        sig_prev[act] = sk
        d_prev[act] = dk
    return crossed, bsign, lo, hi, h


def _locate(th, ph, tau, reg, sgn, c: Consts, c1, c2, cs, crossed, bsign, lo, hi, h, th_new, ph_new, elapsed):
    """Step 2 of ``_segment_round``: the root of the gap in each bracket (safeguarded Newton from a Hermite guess);
    writes the crossing states into th_new, ph_new and their times into elapsed; returns the phase (cos, sin) at
    the crossings (unchanged where none)."""
    ct, st = cs
    x = np.nonzero(crossed)[0]
    if x.size:
        rx, tx, c1x, c2x, t0x, bx = reg[x], tau[x], c1[x], c2[x], th[x], bsign[x]
        csx = (ct[x], st[x])

        def fgap(s, rx=rx, tx=tx, c1x=c1x, c2x=c2x, t0x=t0x, bx=bx, csx=csx):
            q, f, a = segment_eval(rx, tx, c1x, c2x, sgn * s, c, csx)
            return _gap(rx, q, t0x, bx, c), sgn * f, a, sgn * _jerk(rx, tx, sgn * s, f, a, c, csx)

        glo, dlo, slo, _ = fgap(lo[x])
        ghi, dhi, shi, _ = fgap(hi[x])
        dlo = np.where(lo[x] == 0.0, sgn * ph[x], dlo)   # at σ = 0 the start state's Φ, Φ' (as the kernel)
        slo = np.where(lo[x] == 0.0, _start_acc(rx, t0x, ph[x], tx, c, csx), slo)
        interior = np.where(rx == UPPER, 1.0, np.where(rx == LOWER, -1.0, -bx.astype(float)))
        lox, hix = lo[x].copy(), hi[x].copy()
        lift = (lox == 0.0) & (t0x == bx * c.beta) & ((dlo * interior > 0.0) | ((dlo == 0.0) & (slo * interior > 0.0)))
        if lift.any():      # from the boundary into the region: σ = 0 is the start, the exit lies after it
            r = np.nonzero(lift)[0]
            # σ, gap, slope sgn·Φ and curvature dΦ/dt at both ends (the kernel's ``_crossing`` lifts the same way)
            lift_off(r, lambda s: fgap(s, rx[r], tx[r], c1x[r], c2x[r], t0x[r], bx[r], (csx[0][r], csx[1][r]))[:3],
                     interior, h[x], [lox, glo, dlo, slo], [hix, ghi, dhi, shi], ROOT_XTOL, ROOT_MAXITER)
        # the bracket ends carry the interior/exterior signs by construction; enforce them exactly
        glo = np.where(glo * interior < 0.0, 0.0, glo)
        ghi = np.where(ghi * interior > 0.0, 0.0, ghi)
        x0 = hermite_guess(lox, hix, glo, dlo, slo, ghi, dhi, shi)
        sx, dfx, ev = rtsafe(fgap, lox, hix, glo, ghi, ROOT_XTOL * h[x], ROOT_MAXITER, x0=x0,
                              rtol_f=GAP_RTOL * c.beta, dxmax=NEWTON_DXMAX * h[x])
        # Φ at the crossing: Taylor from the last Newton point (exact to rounding); evaluated where none was
        phx = np.where(ev, sgn * dfx, segment_eval(rx, tx, c1x, c2x, sgn * sx, c, csx)[1])
        th_new[x] = bx * c.beta
        ph_new[x] = phx
        elapsed[x] = sx
        ct, st = ct.copy(), st.copy()
        ct[x], st[x] = _advance_phase(csx[0], csx[1], sgn * sx)
    return ct, st


def flow_exact_events(theta, phi, t0, dt, p: GearParams):
    """Exact flow map over one step with crossing counts (closed form per region + root finding).

    Parameters
    ----------
    theta, phi : array_like, broadcastable
        Start states (Θ, Φ) at time ``t0``.
    t0, dt : float
        Start time and signed step (dt < 0: backward map).
    p : GearParams

    Returns
    -------
    theta, phi : ndarray, broadcast shape
        State at ``t0 + dt`` of the deterministic part of eq. (11).
    n_plus, n_minus : ndarray of int64, same shape
        Entries into Θ > β and Θ < −β of the trajectory piece, forward-time convention (module doc).

    With a time-varying stiffness (``p.kappa_amp != 0``) there is no closed form: ``reference.rk4.flow_kt_events``.
    """
    if isinstance(p, GearParams) and p.kappa_amp != 0.0:
        return flow_kt_events(theta, phi, t0, dt, p)
    c, t0, dt, shape, th, ph = prepare(theta, phi, t0, dt, p)
    n = th.size
    npl = np.zeros(n, dtype=np.int64)
    nmi = np.zeros(n, dtype=np.int64)
    if dt == 0.0 or n == 0:
        return th.reshape(shape), ph.reshape(shape), npl.reshape(shape), nmi.reshape(shape)
    sgn = 1.0 if dt > 0 else -1.0
    tau = np.full(n, t0 - math.floor(t0))
    rem = np.full(n, abs(dt))
    reg = start_region(th, ph, tau, sgn, c)
    ct, st = _phase(tau)            # forcing phase of the segment start, carried across crossings (as the kernel)
    bad = ~(np.isfinite(th) & np.isfinite(ph))
    active = ~bad
    for _ in range(MAX_SEGMENTS):
        idx = np.nonzero(active)[0]
        if idx.size == 0:
            break
        thn, phn, el, cr, bs, (ct[idx], st[idx]) = _segment_round(th[idx], ph[idx], tau[idx], reg[idx], rem[idx],
                                                                  sgn, c, (ct[idx], st[idx]))
        th[idx], ph[idx] = thn, phn
        tau[idx] += sgn * el
        rem[idx] = np.where(cr, rem[idx] - el, 0.0)
        r_old = reg[idx]
        r_new = np.where(cr, np.where(r_old == FREE, bs, FREE), r_old)
        a, b = entries(sgn, r_old, r_new)
        npl[idx] += a
        nmi[idx] += b
        reg[idx] = r_new
        active[idx] = cr & (rem[idx] > TAIL_RTOL * abs(dt))     # a tail below round-off: the step ends there
    if active.any():
        warnings.warn(f"flow_exact: {int(active.sum())} state(s) needed more than MAX_SEGMENTS = "
                      f"{MAX_SEGMENTS} region segments in one step; returned NaN", RuntimeWarning, stacklevel=2)
        th[active] = np.nan
        ph[active] = np.nan
    th[bad] = np.nan
    ph[bad] = np.nan
    return th.reshape(shape), ph.reshape(shape), npl.reshape(shape), nmi.reshape(shape)


def crossings(theta, phi, t0, dt, p: GearParams):
    """Crossings of Θ = ±β along the exact trajectory of ONE start state over [t0, t0 + dt].

    Returns
    -------
    times : (k,) ndarray
        Crossing times in integration order (decreasing when dt < 0).
    boundary : (k,) ndarray of int64
        +1 for Θ = β, −1 for Θ = −β.
    region_after : (k,) ndarray of int64
        Region entered (in integration direction): FREE 0, UPPER +1, LOWER −1.
    """
    if isinstance(p, GearParams) and p.kappa_amp != 0.0:
        raise ParamError("crossings needs the closed-form flow: kappa_amp = 0 (a time-varying stiffness has none)")
    c, t0, dt, shape, th, ph = prepare(theta, phi, t0, dt, p)
    if th.size != 1:
        raise ParamError(f"crossings takes one start state, got {th.size}")
    times, bnds, regs = [], [], []
    if dt != 0.0 and np.isfinite(th[0]) and np.isfinite(ph[0]):
        sgn = 1.0 if dt > 0 else -1.0
        base = math.floor(t0)
        tau = np.array([t0 - base])
        rem = np.array([abs(dt)])
        reg = start_region(th, ph, tau, sgn, c)
        cs = _phase(tau)
        for _ in range(MAX_SEGMENTS):
            th, ph, el, cr, bs, cs = _segment_round(th, ph, tau, reg, rem, sgn, c, cs)
            if not cr[0]:
                break
            tau = tau + sgn * el
            rem = rem - el
            reg = np.where(reg == FREE, bs, FREE)
            times.append(base + tau[0])
            bnds.append(int(bs[0]))
            regs.append(int(reg[0]))
            if not rem[0] > TAIL_RTOL * abs(dt):
                break
    return np.array(times, dtype=float), np.array(bnds, dtype=np.int64), np.array(regs, dtype=np.int64)


def flow_exact(theta, phi, t0, dt, p: GearParams):
    """Exact flow map (Θ, Φ)(t0) -> (Θ, Φ)(t0 + dt) of the deterministic part of eq. (11).

    Closed form of the linear dynamics in each region of eq. (3); the crossing times of Θ = ±β
    are located to ~1e-15 relative by safeguarded Newton on the closed form. Shapes broadcast;
    ``dt`` may be negative. See ``flow_exact_events`` for the crossing counts.
    """
    th, ph, _, _ = flow_exact_events(theta, phi, t0, dt, p)
    return th, ph
