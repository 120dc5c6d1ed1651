"""Time-varying mesh stiffness in permanent contact: step maps, monodromy, periodic Gaussian, Mathieu chart.

The gear equation (11) with a periodic mesh stiffness k(t) = κ (1 + a cos(2πt + ψ)), 0 <= a < 1,

    dΘ = Φ dt
    dΦ = [4πδ − δΦ − 2 k(t) B(Θ) + ε cos 2πt] dt + λ dW,

is linear time-periodic in each contact region. With u = Θ − β (upper, Θ > β) or u = Θ + β (lower, Θ < −β)
and v = Φ both regions obey the same equations

    u' = v,   v' = 4πδ − δ v − 2κ (1 + a cos(2πt + ψ)) u + ε cos 2πt   (+ λ dW/dt),

so the regions differ only in the coordinate shift Θ = u ± β. With a = 0 this is the constant-stiffness model of
``GearParams``; the free play |Θ| <= β does not depend on k(t) and is not handled here (``flowmap.flow``).

Method
------
All maps come from one integrator: the 4-stage Gauss-Legendre collocation method (order ``GAUSS_ORDER`` = 8,
A-stable, preserves quadratic invariants) applied to the homogeneous linear system Y' = H(t) Y with the 5x5
generator of the augmented state (u, v, 1, y1, y2),

    H(t) = [[A(t), b(t), e2 e2ᵀ], [0, 0, 0], [0, 0, −A(t)ᵀ]],  A(t) = [[0, 1], [−2k(t), −δ]],
    b(t) = (0, 4πδ + ε cos 2πt).

Over one step the propagator's blocks are E (state transition), c (forced response) and Van Loan's block
X = ∫ Φ(t1, s) e2 e2ᵀ Φ(s, t0)^{-T} ds, whence the step's noise covariance Q = λ² X Eᵀ. For a linear system a
Gauss step is a linear solve of size 4·5 per substep (vectorised over the K phases). The substep h is chosen so
that ω_max h <= ``GAUSS_OMEGA_H`` with ω_max = sqrt(2κ(1 + a)) + δ + 2π, which puts the local error (about
5.7e-10 (ω h)^9 by the method's error constant) below rounding; the tests measure ~1e-15 against expm (a = 0)
and ~1e-13 against DOP853 (a = 0.3). The periodic covariance solves C_0 = M C_0 Mᵀ + Q_period, which amplifies
relative errors of M by about 1/(1 − ρ²) ≈ 1/δ (``PeriodicGaussian.lyapunov_cond``).

References
----------
Naess, A., Kolnes, F. E., Mo, E. (2007). Stochastic spur gear dynamics by numerical path integration.
Journal of Sound and Vibration 302(4-5), 936-950. Equation, section and figure numbers are the paper's:
the model is eq. (11) with the backlash function of eq. (3); κ is constant there (Table 1).
Van Loan, C. F. (1978). Computing integrals involving the matrix exponential. IEEE Trans. Autom. Control 23(3).
Hairer, E., Lubich, C., Wanner, G. (2006). Geometric Numerical Integration, Sect. II.1.3 (Gauss collocation).
"""
from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np
from scipy.linalg import solve_discrete_lyapunov
from scipy.special import erfc

from taichi_gear.numerics import TAB_MARGIN
from taichi_gear.params import GearParams, ParamError

__all__ = ["REGIONS", "DEFAULT_K", "GAUSS_ORDER", "stiffness", "step_maps", "step_noise", "monodromy",
           "periodic_gaussian", "mathieu_chart", "contact_tables", "ContactTables", "Monodromy", "PeriodicGaussian", "MathieuChart"]

REGIONS = {"upper": 1, "lower": -1}   # region name -> sign of the shift Θ = u + sign·β
DEFAULT_K = 64                 # phases k/K per forcing period
GAUSS_STAGES = 4               # Gauss-Legendre collocation with this many stages ...
GAUSS_ORDER = 2 * GAUSS_STAGES  # ... has this order
GAUSS_OMEGA_H = 0.25           # substep h with ω_max h <= this (local error ~5.7e-10 · 0.25^9 ≈ 2e-15)
CHART_BATCH = 20000            # (κ, a) points per vectorised chunk of mathieu_chart
MARGINAL_TOL = 1e-12           # stable means spectral radius < 1 − this (rounding of |μ|; δ = 0 is not stable)
PERIODIC_RTOL = 1e-10          # warn when the periodic Gaussian's C_K differs from C_0 by more (relative)
TWO_PI = 2.0 * math.pi


def _gauss_tableau(s):
    """Butcher tableau (A, b, c) of the s-stage Gauss-Legendre method on [0, 1]."""
    x, w = np.polynomial.legendre.leggauss(s)
    c = 0.5 * (x + 1.0)
    b = 0.5 * w
    V = np.vander(c, s, increasing=True)                        # V[j, k] = c_j^k
    P = np.stack([c ** (k + 1) / (k + 1) for k in range(s)], 1)  # Σ_j A_ij c_j^k = c_i^{k+1}/(k+1)
    A = np.linalg.solve(V.T, P.T).T
    return A, b, c


_GA, _GB, _GC = _gauss_tableau(GAUSS_STAGES)


# ---------------------------------------------------------------------------------------------
# input checks
# ---------------------------------------------------------------------------------------------
def _check_p(p):
    if not isinstance(p, GearParams):
        raise ParamError(f"p must be a GearParams, got {type(p).__name__}")


def _check_a(a, name="a (kappa_amp)"):
    a = np.asarray(a, dtype=float)
    if not np.all(np.isfinite(a)) or np.any(a < 0) or np.any(a >= 1):
        raise ParamError(f"{name} = {a!r} is out of range; allowed: 0 <= a < 1 (the stiffness stays positive)")
    return a


def _check_psi(psi):
    if isinstance(psi, bool) or not isinstance(psi, (int, float, np.integer, np.floating)) or not math.isfinite(psi):
        raise ParamError(f"psi (kappa_phase, radians) must be a finite number, got {psi!r}")
    return float(psi)


def _check_K(K):
    if isinstance(K, bool) or not isinstance(K, (int, np.integer)) or K < 1:
        raise ParamError(f"K (phases per forcing period) must be an integer >= 1, got {K!r}")
    return int(K)


def _check_region(region):
    if region not in REGIONS:
        raise ParamError(f"region {region!r} is not supported; allowed: {', '.join(REGIONS)} (contact regions)")
    return REGIONS[region]


def _args(p, a, psi, K, region):
    """The checked (a, ψ, K) of a call: a and ψ default to ``p.kappa_amp`` and ``p.kappa_phase``."""
    _check_p(p)
    a = float(_check_a(p.kappa_amp if a is None else a))
    psi, K = _check_psi(p.kappa_phase if psi is None else psi), _check_K(K)
    _check_region(region)
    return a, psi, K


def stiffness(t, p: GearParams, a, psi):
    """Mesh stiffness k(t) = κ (1 + a cos(2πt + ψ)); ``t`` array_like, returns an ndarray of its shape."""
    return p.kappa * (1.0 + a * np.cos(TWO_PI * np.asarray(t, dtype=float) + psi))


# ---------------------------------------------------------------------------------------------
# the integrator
# ---------------------------------------------------------------------------------------------
def _n_substeps(h, kappa_max, a_max, delta):
    w = math.sqrt(2.0 * kappa_max * (1.0 + a_max)) + delta + TWO_PI
    return max(1, math.ceil(abs(h) * w / GAUSS_OMEGA_H))


def _propagate(gen, t0, h, nsub):
    """Propagators of Y' = H(t) Y over [t0, t0 + h] by ``nsub`` Gauss-Legendre substeps, batched.

    Parameters
    ----------
    gen : callable
        gen(t) -> H, t of shape (B, s), H of shape (B, s, n, n).
    t0 : (B,) ndarray
        Start times.
    h : float
        Step length (the same for the whole batch).
    nsub : int

    Returns
    -------
    R : (B, n, n) ndarray
    """
    t0 = np.asarray(t0, dtype=float)
    hs = h / nsub
    s = GAUSS_STAGES
    R = None
    for j in range(nsub):
        H = gen(t0[:, None] + (j + _GC[None, :]) * hs)            # (B, s, n, n)
        B, _, n, _ = H.shape
        eye = np.eye(n)
        # stage equations Y_i = Y0 + hs Σ_j a_ij H_j Y_j, block (i, j) of L = δ_ij I − hs a_ij H_j
        L = (-hs * _GA[None, :, None, :, None] * H.transpose(0, 2, 1, 3)[:, None]).reshape(B, s * n, s * n)
        L += np.eye(s * n)
        Y = np.linalg.solve(L, np.broadcast_to(np.tile(eye, (s, 1)), (B, s * n, n))).reshape(B, s, n, n)
        Rj = eye + hs * ((_GB[None, :, None, None] * H) @ Y).sum(axis=1)
        R = Rj if R is None else Rj @ R
    return R


def _gen_full(p, a, psi):
    """Generator of the augmented (u, v, 1, y1, y2) system of the module docstring, for gen(t) of _propagate."""
    def gen(t):
        H = np.zeros(t.shape + (5, 5))
        k2 = 2.0 * stiffness(t, p, a, psi)
        H[..., 0, 1] = 1.0
        H[..., 1, 0] = -k2
        H[..., 1, 1] = -p.delta
        H[..., 1, 2] = 4.0 * math.pi * p.delta + p.eps * np.cos(TWO_PI * t)
        H[..., 1, 4] = 1.0                        # e2 e2ᵀ block (noise on v)
        H[..., 3, 4] = k2                         # −Aᵀ = [[0, 2k], [−1, δ]]
        H[..., 4, 3] = -1.0
        H[..., 4, 4] = p.delta
        return H
    return gen


def _step_blocks(p, a, psi, K):
    """(E, c, Q/λ²) of the K steps of one period: shapes (K, 2, 2), (K, 2), (K, 2, 2)."""
    h = 1.0 / K
    R = _propagate(_gen_full(p, a, psi), np.arange(K) * h, h, _n_substeps(h, p.kappa, a, p.delta))
    E = R[:, :2, :2].copy()
    c = R[:, :2, 2].copy()
    Q = R[:, :2, 3:] @ np.swapaxes(E, 1, 2)
    return E, c, 0.5 * (Q + np.swapaxes(Q, 1, 2))


def step_maps(p: GearParams, a: float | None = None, psi: float | None = None, K: int = DEFAULT_K, region: str = "upper"):
    """Affine one-step maps z(t_k + Δt) = E_k z(t_k) + c_k of the contact dynamics, Δt = 1/K, t_k = k/K.

    Parameters
    ----------
    p : GearParams
        β, δ, ε, κ (λ is not used).
    a, psi : float or None
        Stiffness modulation depth 0 <= a < 1 and phase ψ (radians): k(t) = κ (1 + a cos(2πt + ψ)) (None: the
        ``kappa_amp`` and ``kappa_phase`` of ``p``).
    K : int
        Steps per forcing period.
    region : {'upper', 'lower'}
        The contact region; z = (u, v) with u = Θ − β (upper) or u = Θ + β (lower), v = Φ. The maps are the
        same for both regions (the equations in u are), the argument is checked for symmetry with the others.

    Returns
    -------
    E : (K, 2, 2) ndarray
        State-transition matrices Φ(t_{k+1}, t_k).
    c : (K, 2) ndarray
        Forced responses (from z(t_k) = 0) of the drift 4πδ + ε cos 2πt, eq. (11) in contact.
    """
    a, psi, K = _args(p, a, psi, K, region)
    E, c, _ = _step_blocks(p, a, psi, K)
    return E, c


def step_noise(p: GearParams, a: float | None = None, psi: float | None = None, K: int = DEFAULT_K, region: str = "upper"):
    """Noise covariance Q_k = λ² ∫ Φ(t_{k+1}, s) e2 e2ᵀ Φ(t_{k+1}, s)ᵀ ds of each step, shape (K, 2, 2).

    Arguments as ``step_maps``; Q_k is the covariance of z(t_{k+1}) given z(t_k) under the noise λ dW of eq. (11).
    """
    a, psi, K = _args(p, a, psi, K, region)
    return p.lam ** 2 * _step_blocks(p, a, psi, K)[2]


# ---------------------------------------------------------------------------------------------
# monodromy and periodic mean orbit
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Monodromy:
    """One-period map of permanent contact, z(1) = M z(0) + m, and its periodic mean orbit.

    Attributes
    ----------
    M : (2, 2) ndarray
        Monodromy matrix (product of the step maps E_{K-1} ... E_0).
    m : (2,) ndarray
        Forced part over one period.
    fixed_point : (2,) ndarray
        z* = (I − M)^{-1} m in (u, v) coordinates (the phase-0 point of the periodic orbit).
    orbit : (K, 2) ndarray
        The periodic orbit (Θ, Φ) at phases k/K, Θ = u ± β for the upper / lower region.
    multipliers : (2,) complex ndarray
        Floquet multipliers (eigenvalues of M), largest modulus first.
    spectral_radius : float
        max |μ|; ``stable`` is spectral_radius < 1 − ``MARGINAL_TOL``.
    det_error : float
        |det M − exp(−δ)| (Liouville).
    orbit_residual : float
        |z_K − z_0| of the orbit propagated through the K step maps.
    in_region : bool
        Whether the orbit stays in its contact region at all K phases.
    status, message : str
        'ok', 'outside' (the orbit leaves the region: a linear response that the gear does not follow) or
        'unstable' (spectral radius >= 1: the orbit exists but repels).
    """

    region: str
    a: float
    psi: float
    K: int
    M: np.ndarray
    m: np.ndarray
    fixed_point: np.ndarray
    orbit: np.ndarray
    multipliers: np.ndarray
    spectral_radius: float
    stable: bool
    det_error: float
    orbit_residual: float
    in_region: bool
    status: str
    message: str


def _compose(E, c):
    """Product of the affine step maps: M = E_{K-1} ... E_0 and m."""
    M, m = np.eye(2), np.zeros(2)
    for Ek, ck in zip(E, c):
        M, m = Ek @ M, Ek @ m + ck
    return M, m


def _orbit(E, c, z0):
    z = np.empty((len(E) + 1, 2))
    z[0] = z0
    for k in range(len(E)):
        z[k + 1] = E[k] @ z[k] + c[k]
    return z


def _in_region(theta, sign, beta):
    return bool(np.all(theta > beta)) if sign > 0 else bool(np.all(theta < -beta))


def _monodromy(p, a, psi, region, K, E, c):
    sign = REGIONS[region]
    M, m = _compose(E, c)
    mu = np.linalg.eigvals(M)
    mu = mu[np.argsort(-np.abs(mu), kind="stable")]
    rho = float(np.abs(mu).max())
    zstar = np.linalg.solve(np.eye(2) - M, m)
    z = _orbit(E, c, zstar)
    orbit = z[:-1] + np.array([sign * p.beta, 0.0])
    inside = _in_region(orbit[:, 0], sign, p.beta)
    stable = rho < 1.0 - MARGINAL_TOL
    if not stable:
        status, msg = "unstable", f"spectral radius {rho:.12g} >= 1 − {MARGINAL_TOL:g}: not asymptotically " \
                                  "stable (δ = 0, or parametric resonance in a Mathieu tongue)"
    elif not inside:
        status, msg = "outside", f"the periodic orbit leaves the {region} contact region (min |Θ| − β " \
                                 f"{np.min(sign * orbit[:, 0] - p.beta):.3g})"
    else:
        status, msg = "ok", f"stable, spectral radius {rho:.12g}"
    return Monodromy(region=region, a=a, psi=psi, K=K, M=M, m=m, fixed_point=zstar, orbit=orbit, multipliers=mu,
                     spectral_radius=rho, stable=stable, det_error=float(abs(np.linalg.det(M) - math.exp(-p.delta))),
                     orbit_residual=float(np.linalg.norm(z[-1] - z[0])), in_region=inside, status=status, message=msg)


def monodromy(p: GearParams, a: float | None = None, psi: float | None = None, region: str = "upper", K: int = DEFAULT_K) -> Monodromy:
    """Monodromy, Floquet multipliers and periodic mean orbit of permanent contact (eq. (11) without noise).

    Parameters as ``step_maps``. Liouville: det M = exp(−δ) (trace of A(t) is −δ), kept in ``det_error``.
    """
    a, psi, K = _args(p, a, psi, K, region)
    E, c, _ = _step_blocks(p, a, psi, K)
    return _monodromy(p, a, psi, region, K, E, c)


@dataclass(frozen=True)
class ContactTables:
    """Per-phase contact step tables of the Monte Carlo table stepper (``kernels.mc_tab``) for k(t).

    For Δt = 1/K the exact contact flow over step k is z(t_{k+1}) = E_k z(t_k) + c_k in z = (u, v) = (B(Θ), Φ)
    (``step_maps``). The stays-in-contact certificate splits z = z_p + w with z_p the periodic orbit of the
    contact dynamics; w obeys w'' = −δw' − 2k(t)w, whose energy E = 2k(t)w² + w'² satisfies
    dE/dt = 2k'w² − 2δw'² <= G E with G = max|k'|/min k = 2πa/(1 − a). Over a step therefore
    |Φ'| <= max|Φ_p'| + (√(2κ(1 + a)) + δ) e^{GΔt/2} √E0, the curvature bound M_c of ``kernels.mc_tab``.

    Attributes
    ----------
    E1 : (K, 4) ndarray
        (E11 − 1, E12, E21, E22) of each step (the Θ row relative to the identity, as the table stepper adds).
    c : (K, 2) ndarray
        Forced response (ΔΘ, Φ) of each step from z = 0.
    orbit : (K, 2) ndarray
        z_p(t_k) = (u_p, v_p), the periodic orbit of permanent contact in (u, v).
    w2 : (K,) ndarray
        2k(t_k), the weight of the energy E0.
    mp : float
        Bound on max_t |Φ_p'(t)| over the period: the maximum over ``m·K`` >= 1024 sample phases plus the
        sampling error bound max|Δ²f|/8 (the curvature of f between samples).
    mw : float
        (√(2κ(1 + a)) + δ) e^{GΔt/2}, the factor of √E0.
    """

    E1: np.ndarray
    c: np.ndarray
    orbit: np.ndarray
    w2: np.ndarray
    mp: float
    mw: float

    def fill(self, dt, D, U, Q, PK, W):
        """Overwrite, in place, the contact entries of the table stepper's numpy tables for Δt = dt (the layout
        of ``kernels.mc_tab.build_tables``): D[1], U, PK, W and the contact bounds Q[2] = M_p Δt²/8,
        Q[3] = mw Δt²/8, both with the margin ``numerics.TAB_MARGIN``."""
        q = 0.125 * dt * dt * (1.0 + TAB_MARGIN)
        PK[:] = self.E1
        D[1] = self.c
        U[:] = self.orbit
        W[:] = self.w2
        Q[2], Q[3] = self.mp * q, self.mw * q


def contact_tables(p: GearParams, K: int) -> ContactTables:
    """Contact tables for the Monte Carlo table stepper with time-varying stiffness, Δt = 1/K (``ContactTables``).

    Raises ParamError when the periodic orbit of permanent contact does not exist in floating point (a Floquet
    multiplier at 1: then the certificate has no reference orbit).
    """
    a, psi, K = _args(p, None, None, K, "upper")
    m = max(1, -(-1024 // K))
    Kf = m * K
    Ef, cf, _ = _step_blocks(p, a, psi, Kf)
    steps = [_compose(Ef[k * m:(k + 1) * m], cf[k * m:(k + 1) * m]) for k in range(K)]   # step k: m fine steps
    E, c = np.array([s[0] for s in steps]), np.array([s[1] for s in steps])
    mono = _monodromy(p, a, psi, "upper", Kf, Ef, cf)
    z = mono.orbit - np.array([p.beta, 0.0])                  # (u, v) at the Kf fine phases
    tf = np.arange(Kf) / Kf
    f = 4.0 * math.pi * p.delta - p.delta * z[:, 1] - 2.0 * stiffness(tf, p, a, psi) * z[:, 0] \
        + p.eps * np.cos(TWO_PI * tf)                          # Φ_p' on the periodic orbit
    d2 = np.roll(f, -1) - 2.0 * f + np.roll(f, 1)
    mp = float(np.abs(f).max() + np.abs(d2).max() / 8.0)
    if not (np.isfinite(mp) and np.all(np.isfinite(z))):
        raise ParamError(f"`kappa_amp` = {a!r}: the periodic orbit of permanent contact does not exist in floating "
                         "point (a Floquet multiplier at 1); allowed: `stepper` direct")
    G = TWO_PI * a / (1.0 - a)
    mw = (math.sqrt(2.0 * p.kappa * (1.0 + a)) + p.delta) * math.exp(0.5 * G / K)
    E1 = np.stack([E[:, 0, 0] - 1.0, E[:, 0, 1], E[:, 1, 0], E[:, 1, 1]], axis=1)
    tk = np.arange(K) / K
    return ContactTables(E1=E1, c=c, orbit=z[::m].copy(), w2=2.0 * stiffness(tk, p, a, psi), mp=mp, mw=mw)


# ---------------------------------------------------------------------------------------------
# periodic Gaussian
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class PeriodicGaussian:
    """Exact stationary periodic PDF of the linear time-periodic contact SDE (permanent contact).

    Attributes
    ----------
    t : (K,) ndarray
        Phases k/K.
    mean : (K, 2) ndarray
        Mean (Θ, Φ) at t (the periodic orbit of ``Monodromy``), Θ = u ± β.
    cov : (K, 2, 2) ndarray
        Covariance of (Θ, Φ) at t: C_{k+1} = E_k C_k E_kᵀ + Q_k, C_0 = M C_0 Mᵀ + Q_period.
    periodic_error : float
        ||C_K − C_0|| / ||C_0|| (Frobenius) after propagating C_0 through one period.
    lyapunov_cond : float
        1/(1 − ρ²), ρ the spectral radius: C_0 = Σ_j M^j Q M^jᵀ amplifies relative rounding errors of M by about
        this much (≈ 1/δ; the a = 0 covariance of Table 1 comes out with relative error ~3e-11).
    mass_outside : float
        Largest over the phases of the Gaussian probability of Θ outside the contact region (the permanent-
        contact model ignores the free play: a large value means this PDF is not the gear's).
    monodromy : Monodromy
    status, message : str
        As ``Monodromy``; 'unstable' has NaN mean and cov (no stationary PDF exists).
    """

    region: str
    a: float
    psi: float
    K: int
    t: np.ndarray
    mean: np.ndarray
    cov: np.ndarray
    periodic_error: float
    lyapunov_cond: float
    mass_outside: float
    monodromy: Monodromy
    status: str
    message: str


def periodic_gaussian(p: GearParams, a: float | None = None, psi: float | None = None, region: str = "upper",
                      K: int = DEFAULT_K) -> PeriodicGaussian:
    """Stationary periodic Gaussian of the contact SDE dz = (A(t) z + b(t)) dt + λ e2 dW.

    Mean: the periodic orbit; covariance: the periodic solution of the Lyapunov equation
    C' = A C + C Aᵀ + λ² e2 e2ᵀ, sampled at the K phases k/K (parameters as ``step_maps``). For a = 0, ε = 0 it
    is the contact part of the exact stationary PDF: mean u* = 2πδ/κ, var u = λ²/(4δκ), var Φ = λ²/(2δ),
    uncorrelated (``GearParams.sigma_theta``, ``sigma_phi``).

    An unstable contact (spectral radius >= 1, e.g. δ = 0 or inside a Mathieu tongue) has no stationary PDF:
    the result has status 'unstable', NaN arrays, and a warning is issued.
    """
    a, psi, K = _args(p, a, psi, K, region)
    E, c, Qn = _step_blocks(p, a, psi, K)
    mono = _monodromy(p, a, psi, region, K, E, c)
    t = np.arange(K) / K
    if not mono.stable:
        warnings.warn(f"periodic_gaussian: no stationary PDF, {mono.message}", RuntimeWarning, stacklevel=2)
        nan = np.full((K, 2), np.nan)
        return PeriodicGaussian(region=region, a=a, psi=psi, K=K, t=t, mean=nan, cov=np.full((K, 2, 2), np.nan),
                                periodic_error=math.nan, lyapunov_cond=math.inf, mass_outside=math.nan, monodromy=mono,
                                status=mono.status, message=mono.message)
    # noise of one period, then the periodic C_0 and its propagation (all in units of λ²)
    Qp = np.zeros((2, 2))
    for Ek, Qk in zip(E, Qn):
        Qp = Ek @ Qp @ Ek.T + Qk
    C = np.empty((K + 1, 2, 2))
    C[0] = solve_discrete_lyapunov(mono.M, Qp)
    C[0] = 0.5 * (C[0] + C[0].T)
    for k in range(K):
        C[k + 1] = E[k] @ C[k] @ E[k].T + Qn[k]
    per = float(np.linalg.norm(C[K] - C[0]) / np.linalg.norm(C[0]))
    cov = p.lam ** 2 * C[:K]
    sign = REGIONS[region]
    sd = np.sqrt(cov[:, 0, 0])
    depth = sign * mono.orbit[:, 0] - p.beta                    # distance of the mean into the region
    with np.errstate(divide="ignore", invalid="ignore"):
        out = np.where(sd > 0, 0.5 * erfc(depth / (np.sqrt(2.0) * sd)), (depth <= 0).astype(float))
    msg = mono.message + f"; max mass outside the region {float(out.max()):.3g}"
    if per > PERIODIC_RTOL:
        warnings.warn(f"periodic_gaussian: C_K differs from C_0 by {per:.3g} (relative)", RuntimeWarning,
                      stacklevel=2)
    return PeriodicGaussian(region=region, a=a, psi=psi, K=K, t=t, mean=mono.orbit.copy(), cov=cov,
                            periodic_error=per, lyapunov_cond=1.0 / (1.0 - mono.spectral_radius ** 2),
                            mass_outside=float(out.max()), monodromy=mono, status=mono.status,
                            message=msg)


# ---------------------------------------------------------------------------------------------
# stability chart
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class MathieuChart:
    """Stability chart of the damped Mathieu equation u'' + δ u' + 2κ (1 + a cos 2πt) u = 0.

    Attributes
    ----------
    kappa : (nk,) ndarray
    a : (na,) ndarray
    radius : (nk, na) ndarray
        Spectral radius max |μ| of the contact monodromy at (kappa[i], a[j]).
    stable : (nk, na) bool ndarray
        radius < 1 − ``MARGINAL_TOL``.
    """

    kappa: np.ndarray
    a: np.ndarray
    delta: float
    radius: np.ndarray
    stable: np.ndarray


def mathieu_chart(p: GearParams, a_values, kappa_values, region: str = "upper") -> MathieuChart:
    """Spectral radius of the contact monodromy M over a grid of stiffness means κ and modulation depths a.

    Only δ of ``p`` enters (the multipliers do not depend on β, ε, λ, on the region, nor on ψ, which only shifts
    the time origin and conjugates M). The undamped tongues of order n start at a = 0 where the contact frequency
    sqrt(2κ) equals nπ, i.e. 2κ = (nπ)² (parametric resonance with the 2π stiffness modulation); the first has
    width ~ a/2 in sqrt(2κ)/π, the n-th ~ a^n, and damping lifts each tongue off the a = 0 axis.

    Parameters
    ----------
    p : GearParams
    a_values : (na,) array_like, 0 <= a < 1
    kappa_values : (nk,) array_like, kappa > 0

    Returns
    -------
    MathieuChart
        ``radius`` and ``stable`` of shape (nk, na).
    """
    _check_p(p)
    _check_region(region)
    av = np.atleast_1d(_check_a(a_values, "a_values")).astype(float)
    kv = np.atleast_1d(np.asarray(kappa_values, dtype=float))
    if av.ndim != 1 or kv.ndim != 1 or kv.size == 0 or av.size == 0:
        raise ParamError("a_values and kappa_values must be non-empty 1-d arrays")
    if not np.all(np.isfinite(kv)) or np.any(kv <= 0):
        raise ParamError(f"kappa_values must be finite and > 0, got {kv!r}")
    KK, AA = np.meshgrid(kv, av, indexing="ij")
    kf, af = KK.ravel(), AA.ravel()
    rad = np.empty(kf.size)
    for i0 in range(0, kf.size, CHART_BATCH):
        kb, ab = kf[i0:i0 + CHART_BATCH], af[i0:i0 + CHART_BATCH]

        def gen(t, kb=kb, ab=ab):
            H = np.zeros(t.shape + (2, 2))
            H[..., 0, 1] = 1.0
            H[..., 1, 0] = -2.0 * kb[:, None] * (1.0 + ab[:, None] * np.cos(TWO_PI * t))
            H[..., 1, 1] = -p.delta
            return H
        M = _propagate(gen, np.zeros(kb.size), 1.0, _n_substeps(1.0, kb.max(), ab.max(), p.delta))
        rad[i0:i0 + kb.size] = np.abs(np.linalg.eigvals(M)).max(axis=1)
    radius = rad.reshape(KK.shape)
    return MathieuChart(kappa=kv, a=av, delta=p.delta, radius=radius, stable=radius < 1.0 - MARGINAL_TOL)
