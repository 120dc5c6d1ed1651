"""Plain-numpy twin of ``taichi_gear.kernels.mc_tab``: tabulated exact steps of eq. (16), vectorised over paths.

Same tables (dead-zone coordinates b = B(Θ) of eq. (3), per-phase affine map of each region), same
certificate (interpolation bound with the curvature bounds M_f, M_c) and the same fallback (the exact
crossing solver of ``reference.flow``) as the kernel; see the kernel module's docstring for the
derivation. Shared constants come from ``numerics`` (the kernels and the twins do not import each other).
"""
from __future__ import annotations

import math

import numpy as np

from taichi_gear.reference import flow as rflow
from taichi_gear.reference.mc import histogram, normal, path_key
from taichi_gear.numerics import DRAW_NOISE
from taichi_gear.params import GearParams

__all__ = ["build_tables", "tab_step", "advance_tab", "TAB_MARGIN", "TAB_ULPS", "N_CONST"]

from taichi_gear.numerics import N_CONST, TAB_MARGIN, TAB_ULPS  # noqa: E402,F401  (shared with the twin)

TWO_PI = 2.0 * math.pi
FOUR_PI = 4.0 * math.pi


def build_tables(p: GearParams, dt: float, K: int):
    """Step tables for Δt = dt and K phases: (P (2, 4), D (2, K, 2), U (K, 2), Q (N_CONST,), PK (K, 4), W (K,)),
    all f64.

    Rows of P and D: 0 free play, 1 contact (both sides, in b coordinates); PK and W: the contact step matrix
    and the energy weight 2k(t_k) of each phase. With a time-varying stiffness (``p.time_varying``) the contact
    entries (PK, D[1], U, W and the contact bounds Q[2], Q[3]) come from ``dynamics.stiffness.contact_tables``
    (the same function serves the kernel's tables). See kernels.mc_tab.build_tables.
    """
    h = float(dt)
    delta, eps = p.delta, p.eps
    c = rflow._Consts(p.beta, p.delta, p.eps, p.kappa)     # the constants of the exact flow map (its twin; constant κ)
    w2, gam, disc, off = c.w2, c.gam, c.disc, c.off
    ac, bc, af, bf, amp_c, amp_f = c.ac, c.bc, c.af, c.bf, c.amp_c, c.amp_f
    if disc < 0:
        wd = math.sqrt(-disc)
        C, S = math.cos(wd * h), math.sin(wd * h) / wd
    elif disc > 0:
        mu = math.sqrt(disc)
        em = math.exp(mu * h)
        C, S = 0.5 * (em + 1.0 / em), float(rflow._sinh(mu * h)) / mu
    else:
        C, S = 1.0, h
    e = math.exp(-gam * h)
    E11, E12, E21, E22 = e * (C + gam * S), e * S, -e * w2 * S, e * (C - gam * S)
    p1, p2 = (float(x) for x in rflow._phi12(-delta * h))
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
        from taichi_gear.dynamics.stiffness import contact_tables
        contact_tables(p, K).fill(h, D, U, Q, PK, W)
    return P, D, U, Q, PK, W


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
                grid=None, hist_from=0, hist_stride=0, counts=None, outside=None, imp=None, sep=None, gen="icdf"):
    """Twin of ``kernels.mc_tab.advance_tab``: ``nsteps`` tabulated exact steps of eq. (16) from step s0
    (``gen``: the normal generator, 'icdf' or 'ziggurat').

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
    # the crossing solver: exact closed form (constant κ) or RK4 with switch location (k(t), kernels.flow_events)
    fallback = rflow.flow_kt_events if p.time_varying else rflow.flow_exact_events
    consts = rflow._consts(p, closed_form=not p.time_varying)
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
