"""The second eigenvalue of the one-period PI operator and the mixing time it sets.

P = S_K ⋯ S_1 is the period map of path integration (eqs. (12)-(18), Δt = 1/K). Its dominant eigenvalue μ₁ ≈ 1
belongs to the stationary periodic PDF; every other part of an initial PDF decays at least as fast as |μ₂/μ₁|
per period, so the mixing time is

    τ_mix = −1 / ln(|μ₂| / |μ₁|)   periods   (the slowest transient falls by 1/e in τ_mix periods).

``stationary.solve_pi_stationary`` reports a μ₂ only as a by-product: the default two-level route takes it from
its coarse energy operator and floors the relaxation at 2/δ (``_relaxation_periods``). ``second_eigenvalue``
measures it on P itself: restarted Arnoldi (ARPACK, ``scipy.sparse.linalg.eigs``) on P with the stationary
eigenpair removed by Wielandt deflation,

    P' x = P x − μ₁ p (1ᵀx) / (1ᵀp),

whose eigenvalues are exactly {0, μ₂, μ₃, …} when p is an eigenvector of P (Wielandt's theorem, for any vector
in place of 1). 1 is chosen because P nearly conserves mass: the other eigenvectors have nearly zero mass, so P'
leaves them nearly as they are. No Krylov vector is spent on μ₁, and the start vector has zero mass. An error ρ
in p (its eigen-residual, reported) moves the deflated eigenvalues by about ρ: p must be the operator's own fixed
point (``solve_pi_stationary(op).pdf``), not a PDF post-processed after the solve (the half-noise correction
of ``density.checked`` leaves an eigen-residual of 3e-5 at Table 1, as large as 1 − |μ₂|).

For a linear oscillator (the box inside one contact region, where B(Θ) = Θ ∓ β) P is an Ornstein–Uhlenbeck
period map: its eigenvalues are exp(−(n₁ + n₂)δ/2 ± i(n₁ − n₂)ω_d) (n₁, n₂ >= 0, ω_d the damped frequency),
so |μ₂| = exp(−δ/2) and τ_mix = 2/δ, the floor of ``_relaxation_periods``; the numerical diffusion of the grid
makes |μ₂| smaller (``tests/density/test_mixing.py``). With impacts the spectrum crowds near 1 (a ring of lightly
damped phase modes, energy modes between e^(−δ) and e^(−2δ)) and Krylov methods converge slowly; ``converged``
says whether ARPACK reached ``tol`` within ``maxiter`` restarts. Measured on 2 cores, Δt 0.25, the automatic box:
Table 1 with λ 1e-4 (348×144): μ₂ = 0.99957 real, τ_mix = 2325 periods, below the 2/δ = 6667 floor (a real,
energy-type mode: its rate 1.43δ lies between the energy decay δ of a contact oscillation and 2δ of free flight),
840 periods of P, 24 s (the stationary solve: 3 s); λ 1e-5 (684×233, deflated with the corrected PDF of
``outputs/table1``): not converged after 1579 periods (~2 min), |μ₂| ≈ 0.99986.

References
----------
Saad, Y. (2011). Numerical Methods for Large Eigenvalue Problems, 2nd ed., SIAM, Ch. 4 (deflation techniques, Wielandt's).
Naess, A., Kolnes, F. E., Mo, E. (2007). Stochastic spur gear dynamics by numerical path integration.
Journal of Sound and Vibration 302(4-5), 936-950.
"""
from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass, field

import numpy as np

from taichi_gear.density.stationary import solver_periods

__all__ = ["MixingResult", "second_eigenvalue", "mixing_periods", "N_EIG", "NCV", "TOL", "MAX_RESTARTS",
           "START_FLOOR", "START_SEED"]

# ---- tuning constants -----------------------------------------------------------------------
N_EIG = 4            # eigenvalues of the deflated P asked of ARPACK: μ₂ is often one of a complex pair
NCV = 80             # Krylov subspace size: at Table 1 (λ 1e-4, 348×144) 40 vectors stalled, 80 converged in 690
                     # periods of P; it costs NCV·Nθ·NΦ·8 bytes (32 MB there)
TOL = 1e-5           # ARPACK relative residual of the Ritz values: |μ₂| came out within 3e-8 of a 1e-6 solve
MAX_RESTARTS = 20    # restart cap: at most about NCV + MAX_RESTARTS·(NCV − N_EIG) periods of P
START_FLOOR = 1e-2   # the start vector weights cells by |p|/max|p| + this, so that modes outside the PDF are seen
START_SEED = 0       # its random signs are seeded: the same call gives the same answer


@dataclass(frozen=True)
class MixingResult:
    """The second eigenvalue of the period map and the mixing time.

    Attributes
    ----------
    mu1 : complex, dominant eigenvalue (the stationary PDF's; ``mu1 − 1`` is the operator's mass defect)
    mu2 : complex or None, next eigenvalue by modulus (None when ARPACK returned none)
    mixing_periods : float, −1/ln(|μ₂|/|μ₁|) in periods (inf when unknown or |μ₂| >= |μ₁|)
    applications : int, periods of P applied (Arnoldi, μ₁ and the residual checks)
    converged : bool, ARPACK reached ``tol`` for all ``k`` Ritz values
    residual : float, ‖P'v − μ₂v‖/‖v‖ of the returned μ₂ eigenvector of the deflated operator
    p_residual : float, ‖P p − μ₁ p‖/‖p‖ of the deflating vector (nan without one)
    eigenvalues : the eigenvalues found, by decreasing modulus (μ₁ first)
    wall_s : float, seconds
    status, message : 'ok', 'warning' (not converged, or a poor deflating vector) and a sentence
    """

    mu1: complex
    mu2: complex | None
    mixing_periods: float
    applications: int
    converged: bool
    residual: float
    p_residual: float
    eigenvalues: np.ndarray = field(default_factory=lambda: np.zeros(0, complex))
    wall_s: float = 0.0
    status: str = "ok"
    message: str = ""

    @property
    def mu2_abs(self) -> float:
        return float("nan") if self.mu2 is None else abs(self.mu2)

    @property
    def mixing_error(self) -> float:
        """First-order size of the error of ``mixing_periods`` from the Ritz residual: τ²·residual/|μ₂| (|δμ₂| is
        about the residual for a near-normal P; a strongly non-normal P can do worse)."""
        t = self.mixing_periods
        if self.mu2 is None or not math.isfinite(t) or abs(self.mu2) == 0:
            return float("nan")
        return float(t * t * self.residual / abs(self.mu2))

    def to_dict(self) -> dict:
        """JSON-able summary: complex numbers as [re, im], unknown numbers as None."""
        def c(z):
            return None if z is None else [float(z.real), float(z.imag)]
        fin = (lambda x: float(x) if math.isfinite(x) else None)  # noqa: E731
        return dict(mu1=c(self.mu1), mu2=c(self.mu2), mu2_abs=fin(self.mu2_abs),
                    mixing_periods=fin(self.mixing_periods), mixing_error=fin(self.mixing_error),
                    applications=int(self.applications), converged=bool(self.converged), residual=fin(self.residual), p_residual=fin(self.p_residual),
                    eigenvalues=[c(z) for z in self.eigenvalues], wall_s=float(self.wall_s), status=self.status,
                    message=self.message)


def mixing_periods(mu1, mu2) -> float:
    """−1/ln(|μ₂|/|μ₁|): periods in which the slowest transient falls by 1/e (inf when unknown or not decaying)."""
    if mu2 is None or not abs(mu2) < abs(mu1):
        return float("inf")
    if abs(mu2) == 0:
        return 0.0
    return float(-1.0 / math.log(abs(mu2) / abs(mu1)))


def _start(p, shape):
    """A zero-mass start vector with random signs, weighted toward the support of the PDF."""
    rng = np.random.default_rng(START_SEED)
    v = rng.standard_normal(int(np.prod(shape)))
    if p is None:
        return v - v.mean()
    w = np.abs(p) / np.abs(p).max() + START_FLOOR
    v = v * w
    return v - p * (v.sum() / p.sum())


def second_eigenvalue(op, p_stationary=None, *, k=N_EIG, ncv=NCV, tol=TOL, maxiter=MAX_RESTARTS,
                      v0=None) -> MixingResult:
    """|μ₂| of the one-period PI operator of ``op`` and the mixing time, by Arnoldi on the deflated P.

    Parameters
    ----------
    op : PIOperator (linear, ``clip_negative=False``); P is one period of it (``stationary.solver_periods``)
    p_stationary : (Nθ, NΦ) array or None
        The stationary PDF at phase 0 (``solve_pi_stationary(op).pdf``): the deflating vector. None: no
        deflation; ARPACK is asked for k + 1 eigenvalues and μ₂ is the second by modulus.
    k : int, eigenvalues of the deflated P asked of ARPACK (>= 2)
    ncv : int, Krylov subspace size (> k + 1)
    tol : float, ARPACK relative accuracy of the Ritz values
    maxiter : int, ARPACK restart cap
    v0 : (Nθ, NΦ) array or None, start vector (default: seeded random signs on the PDF's support, zero mass)

    Returns
    -------
    MixingResult
    """
    t0 = time.perf_counter()
    if op.clip_negative:
        raise ValueError("`op` clips negative values: the operator is nonlinear and has no spectrum")
    shape = op.grid.shape
    n = shape[0] * shape[1]
    if not (isinstance(k, (int, np.integer)) and 2 <= k <= n - 3):
        raise ValueError(f"`k` = {k!r}; allowed: an integer, 2 <= k <= n - 3 = {n - 3}")
    d = _Deflated(op, p_stationary)
    kk = k if d.p is not None else k + 1
    start = _start(d.p, shape) if v0 is None else np.asarray(v0, dtype=np.float64).ravel()
    vals, vecs, converged, msg = _arnoldi(d.mv, n, kk, start, tol, ncv, maxiter)
    mu1, vals, vecs = (d.mu1, vals, vecs) if d.p is not None else _split_first(vals, vecs)
    mu2 = complex(vals[0]) if len(vals) else None
    res = float("nan") if mu2 is None else float(np.linalg.norm(d.mv(vecs[:, 0]) - mu2 * vecs[:, 0])
                                                / np.linalg.norm(vecs[:, 0]))
    status = "ok" if converged and mu2 is not None else "warning"
    if d.p is not None and mu2 is not None and d.p_res > max(1e-6, 1e-2 * (abs(mu1) - abs(mu2))):
        status = "warning"
        msg += (f"; the deflating vector's eigen-residual {d.p_res:.1e} is not small against the gap "
                f"|mu1| - |mu2| = {abs(mu1) - abs(mu2):.1e}: mu2 may be off by about that much")
    if status != "ok":
        warnings.warn(msg, RuntimeWarning)
    allv = np.concatenate([[mu1], np.asarray(vals, dtype=complex)])
    return MixingResult(mu1=mu1, mu2=mu2, mixing_periods=mixing_periods(mu1, mu2), applications=d.count,
                        converged=converged, residual=res, p_residual=d.p_res, eigenvalues=allv,
                        wall_s=time.perf_counter() - t0, status=status, message=msg)


class _Deflated:
    """One period of ``op`` (``stationary.solver_periods``), deflated by the stationary PDF when one is given:
    x -> P x − p (μ₁/Σp) Σx removes the eigenvalue μ₁ (Wielandt deflation with the unit row vector, which P
    preserves up to the leak); ``mv`` applies it to real or complex vectors and counts the periods."""

    def __init__(self, op, p_stationary):
        self.shape = op.grid.shape
        self.one = solver_periods(op)[0]
        self.count = 0
        self.p, self.mu1, self.p_res, self.z = None, None, float("nan"), 0.0
        if p_stationary is None:
            return
        p = np.asarray(p_stationary, dtype=np.float64)
        if p.shape != self.shape:
            raise ValueError(f"`p_stationary` has shape {p.shape}; allowed: the grid's {self.shape}")
        p = p.ravel()
        if not p.sum() > 0:
            raise ValueError("`p_stationary` has no positive mass: it cannot be the stationary PDF")
        pp = self.period(p)
        self.p, self.mu1 = p, complex(pp.sum() / p.sum())
        self.p_res = float(np.linalg.norm(pp - self.mu1.real * p) / np.linalg.norm(p))
        self.z = self.mu1.real / p.sum()

    def period(self, x):
        self.count += 1
        return self.one(np.asarray(x, dtype=np.float64).reshape(self.shape)).ravel()

    def apply(self, x):
        return self.period(x) if self.p is None else self.period(x) - self.p * (self.z * x.sum())

    def mv(self, x):
        if np.iscomplexobj(x):
            return self.apply(x.real) + 1j * self.apply(x.imag)
        return self.apply(x)


def _arnoldi(mv, n, kk, start, tol, ncv, maxiter):
    """(eigenvalues, eigenvectors, converged, message) of the kk largest by modulus (ARPACK ``eigs``), sorted by
    decreasing modulus; what converged when ARPACK stops at its restart cap."""
    # lazy: scipy.sparse, on this solver's path only
    from scipy.sparse.linalg import ArpackNoConvergence, LinearOperator, eigs

    lin = LinearOperator((n, n), matvec=mv, dtype=np.float64)
    ncv = int(min(max(ncv, 2 * kk + 1), n - 1))
    converged, msg = True, "converged"
    try:
        vals, vecs = eigs(lin, k=kk, which="LM", v0=start, tol=tol, ncv=ncv, maxiter=maxiter)
    except ArpackNoConvergence as e:
        vals, vecs = e.eigenvalues, e.eigenvectors
        converged = False
        msg = f"ARPACK did not converge in {maxiter} restarts ({len(vals)} of {kk} Ritz values to tol {tol:g})"
    order = np.argsort(-np.abs(vals), kind="stable")
    return vals[order], vecs[:, order], converged, msg


def _split_first(vals, vecs):
    """Without deflation μ₁ is the first eigenvalue and μ₂ the next: (μ₁, the rest, their vectors)."""
    if len(vals) == 0:
        return complex(np.nan), vals, vecs
    return complex(vals[0]), vals[1:], vecs[:, 1:]
