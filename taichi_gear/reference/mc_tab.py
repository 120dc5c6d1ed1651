"""Plain-numpy twin of ``taichi_gear.kernels.mc_tab``: tabulated exact steps of eq. (16), vectorised over paths.

Same tables (dead-zone coordinates b = B(Θ) of eq. (3), per-phase affine map of each region), same
certificate (interpolation bound with the curvature bounds M_f, M_c) and the same fallback (the exact
crossing solver of ``reference.flow``) as the kernel; see the kernel module's docstring for the
derivation. Shared constants come from ``numerics`` (the kernels and the twins do not import each other).

With a time-varying stiffness k(t) = κ(1 + a cos(2πt + ψ)) the contact entries are built here too, from the
maths of ``linear.ContactTables`` but by another integrator (the production builder is not imported, so the
comparison of the two is a check): the step maps of the contact system u' = v, v' = 4πδ − δv − 2k(t)u + ε cos 2πt
by its Taylor series (``TAYLOR_TERMS`` terms, substeps with ω_max h <= ``TAYLOR_OMEGA_H``), the periodic orbit
as the fixed point of the period map, and the bounds M_p, mw of the certificate as defined there. Its crossing
steps are the kernel's ``kt_sub_events`` (sub-step tables, Taylor segments; the kernel module's docstring),
written here per path in plain floats, with the sub-step tables built here (``substep_tables``: the closed
form in free play, the Taylor substeps of ``_taylor_maps`` in contact).
"""
from __future__ import annotations

import math

import numpy as np

from taichi_gear.reference import flow as rflow
from taichi_gear.reference.elementary import phi12, sinh
from taichi_gear.reference.mc import histogram, normal, path_key
from taichi_gear.numerics import (DRAW_NOISE, KT_OMEGA_H, KT_SEG_DEGREE, KT_SEG_OMEGA_H, MAX_SEGMENTS, RK4_MAXITER,
                                  RK4_XTOL)
from taichi_gear.params import GearParams, ParamError

__all__ = ["build_tables", "contact_entries", "sub_steps", "substep_tables", "kt_sub_events", "tab_step", "advance_tab",
           "TAB_MARGIN", "TAB_ULPS", "N_CONST"]

from taichi_gear.numerics import N_CONST, TAB_MARGIN, TAB_ULPS  # noqa: E402,F401  (shared with the twin)

TWO_PI = 2.0 * math.pi
FOUR_PI = 4.0 * math.pi
TAYLOR_TERMS = 24       # Taylor terms of a contact substep: (ω h)^n / n! < 1e-26 beyond them at ω h = 0.5
TAYLOR_OMEGA_H = 0.5    # substeps with ω_max h <= this, ω_max = √(2κ(1 + a)) + δ + 2π
CURVATURE_SAMPLES = 1024  # M_p samples Φ_p' at m·K >= this many phases (m = ceil(this / K))


def _taylor_maps(p: GearParams, t0, h):
    """Affine maps z(t0 + h) = E z(t0) + c of the contact system of k(t), one per start time in ``t0`` (array):
    (E (n, 2, 2), c (n, 2), E − I (n, 2, 2)), by the Taylor series of the augmented state (u, v, s) with s' = 0
    about each t0 (E − I summed without the identity, so that E11 − 1 keeps its digits for small steps)."""
    a, psi, kap, delta = p.kappa_amp, p.kappa_phase, p.kappa, p.delta
    t0 = np.asarray(t0, dtype=np.float64)
    w = math.sqrt(2.0 * kap * (1.0 + a)) + delta + TWO_PI
    nsub = max(1, math.ceil(abs(h) * w / TAYLOR_OMEGA_H))
    hs = h / nsub
    n = np.arange(TAYLOR_TERMS)
    fact = np.cumprod(np.concatenate([[1.0], np.arange(1, TAYLOR_TERMS)]))
    Rd = np.zeros((t0.size, 3, 3))                                    # R − I of the substeps so far
    for j in range(nsub):
        ts = t0 + j * hs
        # Taylor coefficients in σ of k(ts + σ) and of the drive 4πδ + ε cos 2π(ts + σ): d^n/dσ^n cos = (2π)^n cos(· + nπ/2)
        pw = TWO_PI ** n / fact
        kn = kap * a * pw[None, :] * np.cos(TWO_PI * ts[:, None] + psi + 0.5 * math.pi * n[None, :])
        kn[:, 0] += kap
        fn = p.eps * pw[None, :] * np.cos(TWO_PI * ts[:, None] + 0.5 * math.pi * n[None, :])
        fn[:, 0] += FOUR_PI * delta
        # columns: the three unit starts (u, v, s); coefficients U[n], V[n] of each column
        U = np.zeros((TAYLOR_TERMS, t0.size, 3))
        V = np.zeros((TAYLOR_TERMS, t0.size, 3))
        U[0, :, 0] = 1.0
        V[0, :, 1] = 1.0
        s0 = np.zeros((t0.size, 3))
        s0[:, 2] = 1.0
        for m in range(TAYLOR_TERMS - 1):
            conv = np.einsum("bj,jbc->bc", kn[:, m::-1], U[:m + 1])     # Σ_j k_j u_{m−j}
            U[m + 1] = V[m] / (m + 1)
            V[m + 1] = (-2.0 * conv - delta * V[m] + fn[:, m, None] * s0) / (m + 1)
        hp = hs ** n[1:]                                              # S − I: the terms n >= 1
        Sd = np.zeros((t0.size, 3, 3))
        Sd[:, 0] = np.einsum("n,nbc->bc", hp, U[1:])
        Sd[:, 1] = np.einsum("n,nbc->bc", hp, V[1:])
        Rd = Sd + Rd + Sd @ Rd                                        # S R − I, kept without the identity
    return np.eye(2) + Rd[:, :2, :2], Rd[:, :2, 2], Rd[:, :2, :2]


def contact_entries(p: GearParams, dt: float, K: int):
    """The contact entries of the tables for k(t) (the layout of ``build_tables``): (PK (K, 4), D1 (K, 2),
    U (K, 2), W (K,), mp, mw), from the definitions of ``linear.ContactTables``:

    * PK: (E11 − 1, E12, E21, E22) of the exact contact step map E_k of step k (from t_k = k Δt), D1 its forced
      response c_k (from z = 0);
    * U: the periodic orbit z_p(t_k) of permanent contact in (u, v) = (B(Θ), Φ), the fixed point of the period map;
    * W: 2k(t_k), the weight of the energy E = 2k w² + w'² of w = z − z_p;
    * mp: max |Φ_p'| over m·K >= ``CURVATURE_SAMPLES`` sample phases plus the sampling bound max|Δ²f|/8;
    * mw: (√(2κ(1 + a)) + δ) e^{GΔt/2} with G = 2πa/(1 − a), the growth bound of √E.
    """
    a, h = p.kappa_amp, float(dt)
    m = max(1, -(-CURVATURE_SAMPLES // K))
    tk = np.arange(K) * h
    E, c, Ed = _taylor_maps(p, tk, h)
    M, mf = np.eye(2), np.zeros(2)
    for k in range(K):                                          # the period map z(1) = M z(0) + mf
        M, mf = E[k] @ M, E[k] @ mf + c[k]
    z0 = np.linalg.solve(np.eye(2) - M, mf)
    hf = h / m
    tf = np.arange(m * K) * hf
    Ef, cf, _ = _taylor_maps(p, tf, hf)
    z = np.empty((m * K, 2))
    z[0] = z0
    for j in range(m * K - 1):
        z[j + 1] = Ef[j] @ z[j] + cf[j]
    kf = p.kappa * (1.0 + a * np.cos(TWO_PI * tf + p.kappa_phase))
    f = FOUR_PI * p.delta - p.delta * z[:, 1] - 2.0 * kf * z[:, 0] + p.eps * np.cos(TWO_PI * tf)   # Φ_p'
    d2 = np.roll(f, -1) - 2.0 * f + np.roll(f, 1)
    mp = float(np.abs(f).max() + np.abs(d2).max() / 8.0)
    if not (np.isfinite(mp) and np.all(np.isfinite(z))):
        raise ParamError(f"`kappa_amp` = {a!r}: the periodic orbit of permanent contact does not exist in floating "
                         "point (a Floquet multiplier at 1); allowed: `stepper` direct")
    mw = (math.sqrt(2.0 * p.kappa * (1.0 + a)) + p.delta) * math.exp(0.5 * h * TWO_PI * a / (1.0 - a))
    PK = np.stack([Ed[:, 0, 0], E[:, 0, 1], E[:, 1, 0], E[:, 1, 1]], axis=1)
    W = 2.0 * p.kappa * (1.0 + a * np.cos(TWO_PI * tk + p.kappa_phase))
    return PK, c, z[::m].copy(), W, mp, mw


def build_tables(p: GearParams, dt: float, K: int):
    """Step tables for Δt = dt and K phases: (P (2, 4), D (2, K, 2), U (K, 2), Q (N_CONST,), PK (K, 4), W (K,)),
    all f64.

    Rows of P and D: 0 free play, 1 contact (both sides, in b coordinates); PK and W: the contact step matrix
    and the energy weight 2k(t_k) of each phase. With a time-varying stiffness (``p.time_varying``) the contact
    entries (PK, D[1], U, W and the contact bounds Q[2], Q[3]) come from ``contact_entries`` (the twin's own
    builder; the kernel's come from ``linear.contact_tables``). See kernels.mc_tab.build_tables.
    """
    h = float(dt)
    delta, eps = p.delta, p.eps
    c = rflow.Consts(p.beta, p.delta, p.eps, p.kappa)     # the constants of the exact flow map (its twin; constant κ)
    w2, gam, disc, off = c.w2, c.gam, c.disc, c.off
    ac, bc, af, bf, amp_c, amp_f = c.ac, c.bc, c.af, c.bf, c.amp_c, c.amp_f
    if disc < 0:
        wd = math.sqrt(-disc)
        C, S = math.cos(wd * h), math.sin(wd * h) / wd
    elif disc > 0:
        mu = math.sqrt(disc)
        em = math.exp(mu * h)
        C, S = 0.5 * (em + 1.0 / em), float(sinh(mu * h)) / mu
    else:
        C, S = 1.0, h
    e = math.exp(-gam * h)
    E11, E12, E21, E22 = e * (C + gam * S), e * S, -e * w2 * S, e * (C - gam * S)
    p1, p2 = (float(x) for x in phi12(-delta * h))
    ef = math.exp(-delta * h)
    P = np.array([[0.0, h * p1, 0.0, ef], [E11 - 1.0, E12, E21, E22]])
    t0 = np.arange(K, dtype=float) * h
    t1 = t0 + h
    c0, s0, c1, s1 = np.cos(TWO_PI * t0), np.sin(TWO_PI * t0), np.cos(TWO_PI * t1), np.sin(TWO_PI * t1)
    y0a, y0b = off + (ac * c0 + bc * s0), TWO_PI * (bc * c0 - ac * s0)
    y1a, y1b = off + (ac * c1 + bc * s1), TWO_PI * (bc * c1 - ac * s1)
    D = np.zeros((2, K, 2))
    D[1, :, 0] = y1a - (E11 * y0a + E12 * y0b)
    D[1, :, 1] = y1b - (E21 * y0a + E22 * y0b)
    vp0, vp1 = af * c0 + bf * s0, af * c1 + bf * s1
    m = TWO_PI * (t0 + 0.5 * h)
    ip = (math.sin(math.pi * h) / math.pi) * (af * np.cos(m) + bf * np.sin(m))
    D[0, :, 0] = ip - h * p1 * vp0 + FOUR_PI * delta * h * h * p2
    D[0, :, 1] = vp1 - ef * vp0 + FOUR_PI * delta * h * p1
    U = np.stack([y0a, y0b], axis=1)
    q = 0.125 * h * h * (1.0 + TAB_MARGIN)
    Q = np.array([(eps + delta * (2.0 * amp_f + FOUR_PI)) * q, delta * q, 4.0 * math.pi**2 * amp_c * q,
                  (math.sqrt(w2) + delta) * q, w2, 0.0])
    PK = np.tile(P[1], (K, 1))
    W = np.full(K, w2)
    if p.time_varying:
        PK, D[1], U, W, mp, mw = contact_entries(p, h, K)
        Q[2], Q[3] = mp * q, mw * q
    return P, D, U, Q, PK, W


# ---- k(t) crossing steps from sub-step tables (kernels.mc_tab.kt_sub_events) -------------------------------
def sub_steps(p: GearParams, dt: float) -> int:
    """Sub-steps per step of the k(t) crossing solver: the direct stepper's RK4 substeps (ω_max h <= KT_OMEGA_H),
    more where the Taylor segments need them (ω_tot h <= KT_SEG_OMEGA_H, ω_tot = ω_max + δ + 2π)."""
    w = math.sqrt(2.0 * p.kappa * (1.0 + abs(p.kappa_amp)))
    return max(1, math.ceil(abs(dt) * w / KT_OMEGA_H), math.ceil(abs(dt) * (w + p.delta + TWO_PI) / KT_SEG_OMEGA_H))


def substep_tables(p: GearParams, dt: float, K: int):
    """Sub-step tables of the k(t) crossing solver, built here (the kernel's come from ``build_sub_tables`` and
    ``linear.step_maps``): (SF (K, n, 2), SC (K, n, 6), (pf0, pf1)) for h = dt/n from t = k dt + j h.

    SF: forced response (ΔΘ, Φ) of free play over the sub-step (the closed form of ``build_tables``, step h);
    (pf0, pf1) = (h φ1(−δh), e^{−δh}) its matrix; SC: (E11 − 1, E12, E21, E22, c1, c2) of the contact map over
    the sub-step in b = B(Θ), by the Taylor substeps of ``_taylor_maps``.
    """
    n = sub_steps(p, dt)
    h = float(dt) / n
    t0 = (np.arange(K)[:, None] * float(dt) + np.arange(n)[None, :] * h).ravel()
    c = rflow.Consts(p.beta, p.delta, p.eps, p.kappa)
    p1, p2 = (float(x) for x in phi12(-p.delta * h))
    ef = math.exp(-p.delta * h)
    vp0 = c.af * np.cos(TWO_PI * t0) + c.bf * np.sin(TWO_PI * t0)
    vp1 = c.af * np.cos(TWO_PI * (t0 + h)) + c.bf * np.sin(TWO_PI * (t0 + h))
    m = TWO_PI * (t0 + 0.5 * h)
    ip = (math.sin(math.pi * h) / math.pi) * (c.af * np.cos(m) + c.bf * np.sin(m))
    SF = np.stack([ip - h * p1 * vp0 + FOUR_PI * p.delta * h * h * p2, vp1 - ef * vp0 + FOUR_PI * p.delta * h * p1],
                  axis=1)
    E, cc, Ed = _taylor_maps(p, t0, h)
    SC = np.stack([Ed[:, 0, 0], E[:, 0, 1], E[:, 1, 0], E[:, 1, 1], cc[:, 0], cc[:, 1]], axis=1)
    return SF.reshape(K, n, 2), SC.reshape(K, n, 6), (h * p1, ef)


def _seg_poly(contact, t, u0, v0, p: GearParams):
    """Taylor coefficients U_0..U_KT_SEG_DEGREE of u(t + σ) in one region of eq. (3): u' = v,
    v' = 4πδ − δv − 2k(t)u + ε cos 2πt, u = B(Θ) in contact (k(t) = κ(1 + a cos(2πt + ψ))), u = Θ in free play
    (k = 0); the kernel's ``_seg_poly``. Φ(t + σ) is the derivative of the polynomial."""
    deg = KT_SEG_DEGREE
    tp = [TWO_PI ** n / math.factorial(n) for n in range(deg + 1)]
    w = TWO_PI * t
    cf, sf = math.cos(w), math.sin(w)
    kk, ck, sk = (2.0 * p.kappa, math.cos(w + p.kappa_phase), math.sin(w + p.kappa_phase)) if contact else (0., 0., 0.)
    ka = kk * p.kappa_amp

    def cshift(n, c, s):                      # cos(x + nπ/2)
        return (c, -s, -c, s)[n % 4]

    k2 = [kk + ka * ck] + [ka * tp[j] * cshift(j, ck, sk) for j in range(1, deg)]
    U, V = [u0], [v0]
    for m in range(deg):
        U.append(V[m] * (1.0 / (m + 1)))
        if m + 1 < deg:
            f = p.eps * tp[m] * cshift(m, cf, sf) + (FOUR_PI * p.delta if m == 0 else 0.0)
            conv = k2[0] * U[m]
            for j in range(1, m + 1):
                conv += k2[j] * U[m - j]
            V.append((f - p.delta * V[m] - conv) * (1.0 / (m + 1)))
    return U


def _poly(c, x):
    r = c[-1]
    for a in reversed(c[:-1]):
        r = r * x + a
    return r


def _dpoly(c, x):
    deg = len(c) - 1
    r = deg * c[deg]
    for n in range(deg - 1, 0, -1):
        r = r * x + n * c[n]
    return r


def _poly_root(A, hi, flo, fhi):
    """Root of the polynomial A on [0, hi], A(0) = flo and A(hi) = fhi of opposite signs, by safeguarded Newton
    from the secant point (tolerance RK4_XTOL·hi); 0 where the signs agree."""
    if flo == 0.0 or flo * fhi > 0.0:
        return 0.0
    if fhi == 0.0:
        return hi
    xl, xh = (0.0, hi) if flo < 0.0 else (hi, 0.0)
    rts = hi * flo / (flo - fhi)
    dxold = dx = hi
    for it in range(RK4_MAXITER + 1):
        f, df = _poly(A, rts), _dpoly(A, rts)
        if f == 0.0:
            break
        if f < 0.0:
            xl = rts
        else:
            xh = rts
        if it == RK4_MAXITER:
            break
        if ((rts - xh) * df - f) * ((rts - xl) * df - f) > 0.0 or abs(2.0 * f) > abs(dxold * df):
            dx_new = 0.5 * (xh - xl)
            rts = xl + dx_new
        else:
            dx_new = f / df
            rts = rts - dx_new
        dxold, dx = dx, dx_new
        if abs(dx) <= RK4_XTOL * hi:
            break
    return rts


def _region(x, beta):
    return rflow.UPPER if x > beta else (rflow.LOWER if x < -beta else rflow.FREE)


def kt_sub_events(x, v, k, dt, p: GearParams, sub):
    """One crossing step of phase k with k(t) from the sub-step tables ``sub`` = ``substep_tables(p, dt, K)``:
    (Θ, Φ, n_plus, n_minus), scalars; the algorithm of the kernel's ``kt_sub_events`` (its docstring).

    Each sub-step takes the tabulated exact map of its start region where that map ends in the region; else it
    runs in segments, the region's Taylor polynomial from the segment start and the switch at Θ = ±β by Newton
    on it, entries counted in forward time.
    """
    SF, SC, (pf0, pf1) = sub
    beta, FREE, UPPER, LOWER = p.beta, rflow.FREE, rflow.UPPER, rflow.LOWER
    npl = nmi = 0
    if not (math.isfinite(x) and math.isfinite(v)):
        return math.nan, math.nan, 0, 0
    ns = SF.shape[1]
    h = dt / ns
    tk = k * dt
    for j in range(ns):
        tj = tk + j * h
        reg = _region(x, beta)
        if abs(x) == beta:                         # on the boundary: the region it moves into (start_region)
            acc = FOUR_PI * p.delta - p.delta * v + p.eps * math.cos(TWO_PI * tj)
            into = (v > 0.0 if v != 0.0 else acc > 0.0) if x > 0 else (v < 0.0 if v != 0.0 else acc < 0.0)
            reg = (UPPER if x > 0 else LOWER) if into else FREE
        if reg == FREE:
            x1, v1 = x + pf0 * v + SF[k, j, 0], pf1 * v + SF[k, j, 1]
        else:
            b = x - (beta if reg == UPPER else -beta)
            e = SC[k, j]
            x1, v1 = x + e[0] * b + e[1] * v + e[4], e[2] * b + e[3] * v + e[5]
        if _region(x1, beta) == reg:
            x, v = x1, v1
            continue
        t, rem = tj, h
        for _seg in range(MAX_SEGMENTS):
            off = beta if reg == UPPER else (-beta if reg == LOWER else 0.0)
            c = _seg_poly(reg != FREE, t, x - off, v, p)
            xe, ve = off + _poly(c, rem), _dpoly(c, rem)
            r1 = _region(xe, beta)
            if r1 == reg:
                x, v = xe, ve
                break
            bnd = off if reg != FREE else (beta if r1 == UPPER else -beta)
            if x == bnd:                           # from the boundary: the gap over σ (its next root)
                A, flo, fhi = c[1:] + [0.0], v, (xe - bnd) / rem
            else:
                A, flo, fhi = [x - bnd] + c[1:], x - bnd, xe - bnd
            tau = _poly_root(A, rem, flo, fhi)
            v, x = _dpoly(c, tau), bnd
            t, rem = t + tau, rem - tau
            if reg == FREE:
                npl, nmi = (npl + 1, nmi) if bnd > 0.0 else (npl, nmi + 1)
                reg = UPPER if bnd > 0.0 else LOWER
            else:
                reg = FREE
            if not rem > 0.0:
                break
        else:
            return math.nan, math.nan, npl, nmi
    return x, v, npl, nmi


def tab_step(x, v, k, beta, tables, ulp=TAB_ULPS * np.finfo(float).eps):
    """Affine step at phase index k (array or int) and its certificate: (Θ1, Φ1, ok) arrays."""
    P, D, U, Q, PK, W = tables
    b = x - np.clip(x, -beta, beta)
    r = (b != 0.0).astype(np.int64)
    Pr = np.where((r == 1)[..., None], PK[k], P[0])          # contact: the step matrix of phase k
    x1 = x + Pr[..., 0] * b + Pr[..., 1] * v + D[r, k, 0]
    v1 = Pr[..., 2] * b + Pr[..., 3] * v + D[r, k, 1]
    ax = np.abs(x)
    sig = np.where(x > 0.0, 1.0, -1.0)
    w0 = b - U[k, 0]
    wv0 = v - U[k, 1]
    en = W[k] * w0 * w0 + wv0 * wv0
    g = np.where(r == 1, np.minimum(ax, sig * x1) - beta, beta - np.maximum(ax, np.abs(x1)))
    # g > M Δt²/8 + ulps; in contact h > Q3 √E0 as h > 0 and h² > Q3² E0 (the kernel's sqrt-free form)
    h = g - np.where(r == 1, Q[2], Q[0] + Q[1] * np.abs(v)) - ulp * (ax + np.abs(x1))
    with np.errstate(invalid="ignore"):
        ok = (h > 0.0) & ((r == 0) | (h * h > (Q[3] * Q[3]) * en))
    return x1, v1, ok


def advance_tab(theta, phi, p: GearParams, *, seed, s0, nsteps, dt, tables=None, path0=0, n_total=None,
                grid=None, hist_from=0, hist_stride=0, counts=None, outside=None, imp=None, sep=None, gen="icdf",
                sub=None):
    """Twin of ``kernels.mc_tab.advance_tab``: ``nsteps`` tabulated exact steps of eq. (16) from step s0
    (``gen``: the normal generator, 'icdf' or 'ziggurat'). With k(t) the crossing steps are ``kt_sub_events``
    on ``sub`` (default ``substep_tables(p, dt, K)``), as ``run_mc`` runs the kernel.

    theta, phi : (n,) arrays (copies are returned). imp, sep : (n, 2) int64 counters of entries and exits of the
    drive-side (column 0, Θ > β) and back-side contact (column 1, Θ < −β), accumulated.
    Returns (theta, phi, counts, outside, imp, sep, n_fallback).
    """
    theta = np.array(theta, dtype=np.float64)
    phi = np.array(phi, dtype=np.float64)
    n = len(theta)
    K = int(round(1.0 / dt))
    tables = build_tables(p, dt, K) if tables is None else tables
    n_total = n if n_total is None else n_total
    gidx = np.arange(path0, path0 + n, dtype=np.int64)
    key = path_key(seed, gidx.astype(np.uint64))
    lanes = 1 if counts is None else counts.shape[0]
    lane_of = gidx * lanes // n_total
    imp = np.zeros((n, 2), np.int64) if imp is None else np.array(imp, np.int64)
    sep = np.zeros((n, 2), np.int64) if sep is None else np.array(sep, np.int64)
    sq = p.lam * math.sqrt(dt)
    beta = p.beta
    n_fb = 0
    # the crossing solver: exact closed form (constant κ) or the sub-step tables with Taylor segments (k(t))
    if p.time_varying:
        sub = substep_tables(p, dt, K) if sub is None else sub

        def fallback(xf, vf, t, dt, p):
            k = int(round(t / dt)) % K
            out = np.array([kt_sub_events(float(a), float(b), k, dt, p, sub) for a, b in zip(xf, vf)]).reshape(-1, 4)
            return out[:, 0], out[:, 1], out[:, 2].astype(np.int64), out[:, 3].astype(np.int64)
    else:
        fallback = rflow.flow_exact_events
    consts = rflow.consts(p, closed_form=not p.time_varying)
    for j in range(nsteps):
        s = s0 + j
        x1, v1, ok = tab_step(theta, phi, s % K, beta, tables)
        fb = np.nonzero(~ok)[0]
        if fb.size:
            t = s * dt
            xf, vf = theta[fb], phi[fb]
            tau = t - math.floor(t)
            r0 = rflow.start_region(xf, vf, np.full(fb.size, tau), 1.0, consts)
            xe, ve, npl, nmi = fallback(xf, vf, t, dt, p)
            imp[fb, 0] += npl
            imp[fb, 1] += nmi
            sep[fb, 0] += npl + (r0 == rflow.UPPER) - (xe > beta)
            sep[fb, 1] += nmi + (r0 == rflow.LOWER) - (xe < -beta)
            x1[fb], v1[fb] = xe, ve
            n_fb += fb.size
        theta = x1
        phi = v1 + sq * normal(key, s, DRAW_NOISE, gen)
        s1 = s + 1
        if hist_stride > 0 and s1 >= hist_from and (s1 - hist_from) % hist_stride == 0:
            counts, outside = histogram(theta, phi, grid, lanes, lane_of, counts, outside)
    return theta, phi, counts, outside, imp, sep, n_fb
