"""The asymptotic periodic PDF directly: the fixed point p = P p of the one-period PI operator.

P = S_K ⋯ S_1 is the product of the K path-integration step operators of one forcing period (eqs. (12)-(18)
with Δt = 1/K). Time stepping converges to its dominant eigenvector only at the rate of the slowest transient,
the energy relaxation ~exp(−δ t): ~1/δ ≈ 3300 periods per e-fold for Table 1. Here the dominant eigenvector is
found with implicitly restarted Arnoldi (ARPACK via ``scipy.sparse.linalg.eigs``) on P as a matrix-free operator:
Krylov methods need of the order of sqrt(1/gap) rather than 1/gap applications.

Why the DOMINANT eigenvector (largest |μ|) and not the one nearest 1: no interpolating PI operator conserves
mass exactly (about δΔt per step, NUMERICS.md), so μ₁ ≠ 1 by a small amount that is reported (``mu - 1``), and
the eigenvalue nearest 1 can belong to a spurious vector. For ε = 0 the step operator S is time-independent and
P = S^K; Arnoldi on S itself is cheaper (the gap per application is δΔt, the Krylov cost ∝ sqrt(K) fewer P-units).

The second eigenvalue μ₂ gives the slowest transient: it decays by 1/e in −1/ln|μ₂/μ₁| periods.
"""
from __future__ import annotations

import hashlib
import json as _json
import sys
import time
import warnings
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from taichi_gear.density import aggregation as agg
from taichi_gear.density import arnoldi
from taichi_gear.density import diagnostics as diag_mod
from taichi_gear.density import direct as dmod
from taichi_gear.density.aggregation import CHECKPOINT_NAME, boltzmann_start
from taichi_gear.density.direct import check_size
from taichi_gear.density.pathint import PIOperator, steps_per_period
from taichi_gear.initial import GaussInit, default_init
from taichi_gear.io import RunResult, save_result
from taichi_gear.metrics import gear_metrics, landscape_metrics, marginals, region_masses
from taichi_gear.params import ParamError
from taichi_gear.progress import resolve

__all__ = ["FixedPoint", "StationaryResult", "dominant_eigenpair", "power_iterate", "residual_l1", "ARPACK_NCV", "N_EIG",
           "METHODS", "DEFAULT_METHOD", "DEFAULT_TOL", "negative_fraction", "solver_periods"]

ARPACK_NCV = 40     # Krylov subspace size of the restarted Arnoldi
N_EIG = 3           # eigenvalues asked of ARPACK (dominant + the slow transients)
MAX_RESTARTS = 400  # ARPACK restart cap
METHODS = ("arnoldi", "twolevel", "direct")  # solve_pi_stationary routes (aggregation.py: the two-level one;
                                             # direct.py: one sparse LU, small grids only)
DEFAULT_METHOD = "twolevel"         # 22x fewer applications of P than Arnoldi at Table 1 (scripts/bench_stationary.py)
DEFAULT_TOL = {"arnoldi": 1e-10, "twolevel": 3e-8, "direct": 1e-10}   # twolevel: solver L1 bound residual x relaxation 2e-4 at Table 1
ARNOLDI_CHECKPOINT_NAME = "arnoldi_checkpoint.npz"   # the ARPACK state of an 'arnoldi' solve in a run directory
PROGRESS_SECONDS = 5.0  # Arnoldi: a progress line on stderr at most this often
FALLBACK_MIN_RESTARTS = 8   # the Arnoldi fallback of a two-level fixed point with negative mass: at least this many
SUSPECT_NEGATIVE = 0.05  # a fixed point with more negative mass (fraction of Σ|p|) than this is flagged 'suspect'


@dataclass(frozen=True)
class StationaryResult:
    """Fixed point of a Markov-type operator A (one period, or one step for ε = 0).

    Attributes
    ----------
    p : (n,) array, the dominant eigenvector, positive orientation, normalised to Σ p w = 1
    mu : complex, dominant eigenvalue (≈ 1; ``mu - 1`` is the operator's mass defect per application)
    mu2 : complex or None, next eigenvalue by modulus
    relaxation : float, −1/ln|μ₂/μ₁| in applications of A (inf if unknown)
    residual : float, ‖A p − μ p‖₁ / ‖p‖₁ (eigen-residual)
    residual_fixed : float, ‖A p/Σ(A p) − p‖₁ / ‖p‖₁ after renormalising (what stepping with renormalisation sees)
    applications : int, applications of A spent
    wall : float, seconds
    status, message : 'ok' or 'not-converged' and a sentence
    eigenvalues : all returned eigenvalues, by decreasing modulus
    """

    p: np.ndarray
    mu: complex
    mu2: complex | None
    relaxation: float
    residual: float
    residual_fixed: float
    applications: int
    wall: float
    status: str = "ok"
    message: str = ""
    eigenvalues: np.ndarray = field(default_factory=lambda: np.zeros(0))


@dataclass(frozen=True)
class FixedPoint:
    """The asymptotic periodic PDF that ``solve_pi_stationary`` returns, whatever its route: the fixed point of the
    period map P (eq. 18 applied over the K steps of one period) and what stepping it through one period measured.

    Attributes
    ----------
    pdf : (Nθ, NΦ) the stationary PDF at phase 0, normalised on the grid
    phases : (K, Nθ, NΦ) the PDF after steps 1..K of the period (phase k/K; phases[-1] is phase 1 ≡ 0)
    pdf_mean : the mean over those K phases (the period average of Sect. 6.2, as ``run_pi``)
    residual : ‖P p − p‖₁/‖p‖₁ after renormalisation (P = one period)
    eig_residual : ‖A p − μ p‖₁/‖p‖₁ of the operator A that the route used (twolevel: = residual)
    mu, mu2 : the dominant and next eigenvalue of A ('twolevel': the mass ratio and the next eigenvalue of the coarse
        energy operator); ``mass_defect`` = |μ| − 1 per period
    relaxation_periods : −1/ln|μ₂/μ₁| in periods: the slowest transient decays by 1/e in this many ('twolevel': the
        slowest ENERGY transient of the coarse operator; the phase transients of P can be slower)
    applications : applications of A, ``periods_applied`` the same in periods
    wall_s, status, message, method : the route's time, verdict ('ok', 'not-converged', 'suspect'), its reason, name
    negative_fraction : the negative mass of ``pdf`` as a fraction of Σ|p|
    eigenvalues : every eigenvalue the route returned, by decreasing modulus
    leak_per_period : the mass carried out of the box per period (forward images leaving it, noise over the Φ edges)
    slow : the two-level solver's slow error (deflates a finer solve), or None
    """

    pdf: np.ndarray
    phases: np.ndarray
    pdf_mean: np.ndarray
    residual: float
    eig_residual: float
    mu: complex
    mu2: complex | None
    mass_defect: float
    relaxation_periods: float
    applications: int
    periods_applied: float
    wall_s: float
    status: str
    message: str
    method: str
    negative_fraction: float
    eigenvalues: np.ndarray
    leak_per_period: float
    slow: np.ndarray | None = None


class _Counted:
    def __init__(self, apply, progress=False, label="arnoldi"):
        self.apply = apply
        self.n = 0
        self.progress, self.label = progress, label
        self.t0 = self.last = time.perf_counter()

    def __call__(self, x):
        self.n += 1
        if self.progress:
            now = time.perf_counter()
            if now - self.last >= PROGRESS_SECONDS:
                self.last = now
                print(f"{self.label}: {self.n} applications, {now - self.t0:.1f} s elapsed (ARPACK reports no "
                      f"residual until it converges)", file=sys.stderr, flush=True)
        return self.apply(x)


def residual_l1(apply, p, mu=1.0):
    """‖A p − μ p‖₁ / ‖p‖₁."""
    ap = apply(p)
    return float(np.abs(ap - mu * p).sum() / np.abs(p).sum()), ap


def _orient(v, w):
    v = np.real_if_close(v, tol=1e6)
    v = np.real(v)
    s = float(np.sum(v * w))
    if s == 0:
        s = float(v[np.argmax(np.abs(v))])
    return v / s


def dominant_eigenpair(apply, n, *, p0=None, weights=1.0, tol=1e-10, k=N_EIG, ncv=ARPACK_NCV,
                       maxiter=MAX_RESTARTS, progress=False, checkpoint=None, resume=False,
                       fingerprint="") -> StationaryResult:
    """Dominant eigenvector of the linear operator ``apply`` (R^n -> R^n) by restarted Arnoldi.

    Parameters
    ----------
    apply : callable, x (n,) -> A x (n,), linear
    p0 : start vector (e.g. a time-stepped PDF); a good one saves restarts
    weights : cell area (scalar or (n,)) used for the normalisation Σ p w = 1
    tol : ARPACK relative accuracy of the Ritz values; the returned ``residual`` is measured independently
    checkpoint, resume, fingerprint : the ARPACK state is saved in ``checkpoint`` (npz, ``arnoldi``) at most every
        ``arnoldi.CHECKPOINT_SECONDS`` and at the end; ``resume`` continues from it (same ``fingerprint``) and
        returns the same bits as an uninterrupted solve
    """
    # lazy: scipy.sparse, on this solver's path only
    from scipy.sparse.linalg import ArpackNoConvergence, LinearOperator, eigs

    t0 = time.perf_counter()
    mv = lambda x: np.asarray(apply(np.asarray(x, dtype=np.float64)), dtype=np.float64)  # noqa: E731
    k = max(1, min(k, n - 2))
    ncv = max(min(ncv, n - 1), 2 * k + 1)
    # a deterministic start (ARPACK's default is random): the same call gives the same answer
    v0 = np.ones(n) if p0 is None else np.asarray(p0, dtype=np.float64).ravel()
    status, message = "ok", "converged"
    resumable = arnoldi.available()
    if not resumable and checkpoint is not None:
        warnings.warn("this SciPy keeps ARPACK's state out of reach: the Arnoldi solve runs without checkpoints "
                      "(the C translation of ARPACK in recent SciPy has them)", RuntimeWarning)
    ra = None
    try:
        if resumable:
            ra = arnoldi.ResumableArnoldi(mv, n, k=k, ncv=ncv, v0=v0, tol=tol, maxiter=maxiter,
                                          checkpoint=checkpoint, fingerprint=fingerprint)

            def say(r):
                print(f"arnoldi: {r.applications} applications, restart {r.restarts}/{maxiter}, "
                      f"{time.perf_counter() - t0:.1f} s elapsed" +
                      (f" (resumed at {r.resumed_from})" if r.resumed_from else "") +
                      (f", checkpoint {r.checkpoint.name}" if r.checkpoint is not None else ""),
                      file=sys.stderr, flush=True)
            vals, vecs = ra.run(resume=resume, on_progress=say if progress else None,
                                progress_seconds=PROGRESS_SECONDS)
        else:  # pragma: no cover - depends on the SciPy version
            counted = _Counted(mv, progress)
            op = LinearOperator((n, n), matvec=counted, dtype=np.float64)
            vals, vecs = eigs(op, k=k, which="LM", v0=v0, tol=tol, ncv=ncv, maxiter=maxiter)
    except ArpackNoConvergence as e:
        vals, vecs = e.eigenvalues, e.eigenvectors
        status, message = "not-converged", f"ARPACK did not converge ({len(vals)} of {k} eigenvalues)"
        warnings.warn(message)
        if len(vals) == 0:
            raise
    order = np.argsort(-np.abs(vals))
    vals, vecs = vals[order], vecs[:, order]
    w = np.broadcast_to(np.asarray(weights, dtype=float).ravel() if np.ndim(weights) else weights, (n,))
    p = _orient(vecs[:, 0], w)
    mu = complex(vals[0])
    applications = ra.applications if ra is not None else counted.n
    res, ap = residual_l1(apply, p, mu.real)
    res_fixed = float(np.abs(ap / np.sum(ap * w) - p).sum() / np.abs(p).sum())
    mu2 = complex(vals[1]) if len(vals) > 1 else None
    relax = (-1.0 / np.log(abs(mu2) / abs(mu))) if mu2 is not None and 0 < abs(mu2) < abs(mu) else float("inf")
    if abs(mu.imag) > 1e-8 * abs(mu):
        status, message = "suspect", f"dominant eigenvalue {mu} is not real"
        warnings.warn(message)
    return StationaryResult(p=p, mu=mu, mu2=mu2, relaxation=float(relax), residual=res, residual_fixed=res_fixed,
                            applications=applications, wall=time.perf_counter() - t0, status=status,
                            message=message, eigenvalues=vals)


def power_iterate(apply, p0, *, weights=1.0, tol=1e-10, max_applications=10**6, check_every=1, callback=None):
    """Plain time stepping with renormalisation (power iteration) until ‖A p/Σ(A p)w − p‖₁/‖p‖₁ < tol.

    The baseline the Arnoldi solver is measured against. Returns (p, applications, residual, wall).
    """
    t0 = time.perf_counter()
    p = np.asarray(p0, dtype=np.float64).copy()
    w = weights
    p /= np.sum(p * w)
    res = np.inf
    n = 0
    while n < max_applications:
        q = apply(p)
        n += 1
        q = q / np.sum(q * w)
        if n % check_every == 0:
            res = float(np.abs(q - p).sum() / np.abs(p).sum())
            if callback is not None:
                callback(n, res)
            if res < tol:
                p = q
                break
        p = q
    return p, n, res, time.perf_counter() - t0


def negative_fraction(p) -> float:
    """Negative mass as a fraction of Σ|p| (the 'suspect' test, SUSPECT_NEGATIVE)."""
    p = np.asarray(p)
    return float(-np.minimum(p, 0).sum() / np.abs(p).sum())


def _relaxation_periods(mu1, mu2, delta) -> float:
    """−1/ln|μ₂/μ₁| (inf without a smaller μ₂), at least 2/δ for δ > 0: the phase transients of a lightly damped
    oscillation decay at δ/2, and neither the coarse energy operator nor the eigenvalues nearest a shift see them."""
    relax = (-1.0 / np.log(abs(mu2) / abs(mu1))) if mu2 is not None and 0 < abs(mu2) < abs(mu1) else np.inf
    if delta > 0:
        relax = max(relax, 2.0 / delta) if np.isfinite(relax) else 2.0 / delta
    return float(relax)


# ---- the PI operator ----------------------------------------------------------------------------
def solver_periods(op):
    """The solvers' applications of P: (x -> P x, (x, m) -> P^m x), the state kept in Taichi memory through the m
    periods and without the per-step bookkeeping (mass, leaks; ``PIOperator.advance``), which no solver reads."""
    return (lambda v: op.periods(v, 1, stats=False)), (lambda v, m: op.periods(v, m, stats=False))


def solve_pi_stationary(op, *, p0=None, tol=None, k=N_EIG, ncv=ARPACK_NCV, autonomous=False, method=DEFAULT_METHOD,
                        progress=False, checkpoint=None, resume=False, fingerprint="", extra=None,
                        extra_tests=None) -> FixedPoint:
    """Asymptotic periodic PDF of a ``pathint.PIOperator``: fixed point at phase 0, every phase, period mean.

    The arguments are checked, the route of ``method`` finds the fixed point (``_ROUTES``, each returning a
    ``_Route``) and ``_assess`` steps it through one period: every phase, the measured residual, the verdict.

    Parameters
    ----------
    op : PIOperator (linear: ``clip_negative=False``)
    p0 : (Nθ, NΦ) start vector, e.g. a time-stepped PDF (default: the Fig. 6 initial PDF for 'arnoldi', the ε = 0
        Boltzmann PDF exp(−2δH/λ²) for 'twolevel')
    tol : 'arnoldi': ARPACK tolerance; 'twolevel': the measured residual to reach (None: ``DEFAULT_TOL[method]``)
    autonomous : bool
        'arnoldi' only: Arnoldi on ONE step operator (valid only for ε = 0, where all steps are equal). Off by
        default: at δ = 3e-4 the gap per step is tiny and ARPACK on the step operator was measured to stall (64²,
        ε = 0), while Arnoldi on the period operator converged in every case tried.
    method : 'arnoldi' (restarted Arnoldi on P, ``dominant_eigenpair``), 'twolevel' (energy-shell two-level
        cycles, ``aggregation.solve_twolevel``) or 'direct' (shift-invert on one sparse LU of the block-cyclic
        system, ``direct.solve_direct``; K·Nθ·NΦ <= ``direct.MAX_UNKNOWNS``, ParamError otherwise; no checkpoint:
        it is short by construction)
    progress : progress lines on stderr ('twolevel': residual and ETA per cycle; 'arnoldi': applications)
    extra : 'twolevel' only: deflation vectors (m, Nθ, NΦ) for its coarse space (``aggregation.extend_coarse``)
    extra_tests : 'twolevel' only: their test vectors (default: ``extra`` itself)
    checkpoint, resume, fingerprint : solver-state file, continue from it, run fingerprint (both methods; the
        file layouts differ: ``aggregation.CHECKPOINT_NAME`` for 'twolevel', ``ARNOLDI_CHECKPOINT_NAME`` for
        'arnoldi')

    Returns
    -------
    FixedPoint
    """
    if method not in METHODS:
        raise ParamError(f"`method` = {method!r}; allowed: {', '.join(METHODS)}")
    tol = DEFAULT_TOL[method] if tol is None else tol
    if method == "direct":
        check_size(op.grid.shape[0] * op.grid.shape[1], op.K)
    if autonomous and op.params.forced:
        raise ValueError("autonomous=True needs eps = 0 and kappa_amp = 0 (otherwise the step operators differ by "
                         "phase)")
    if autonomous and method != "arnoldi":
        raise ValueError(f"autonomous=True is an Arnoldi option; the {'two-level' if method == 'twolevel' else method}"
                         f" solver works on the period")
    s = _Solve(op=op, tol=tol, k=k, ncv=ncv, autonomous=autonomous, progress=progress, checkpoint=checkpoint,
               resume=resume, fingerprint=fingerprint)
    route = _ROUTES[method](s, p0, extra, extra_tests)
    return _assess(op, route)


@dataclass(frozen=True)
class _Solve:
    """The settings of one ``solve_pi_stationary`` call that its routes share."""

    op: PIOperator
    tol: float
    k: int
    ncv: int
    autonomous: bool
    progress: bool
    checkpoint: object
    resume: bool
    fingerprint: str


@dataclass(frozen=True)
class _Route:
    """What a route of ``solve_pi_stationary`` found: its fixed point, the period fraction of one application of
    its operator (1/K for Arnoldi on a step), the method's name in the result, the two-level slow error (or None)."""

    r: StationaryResult
    per: float
    method: str
    slow: np.ndarray | None = None


def _arnoldi(s: _Solve, start, ck, maxiter=MAX_RESTARTS) -> StationaryResult:
    """Restarted Arnoldi (``dominant_eigenpair``) on P, or on one step operator where ``s.autonomous``."""
    op, shape = s.op, s.op.grid.shape
    start = np.asarray(start, dtype=np.float64)
    if s.autonomous:
        def apply(x):
            return op.step(x.reshape(shape), 0).ravel()
    else:
        one = solver_periods(op)[0]

        def apply(x):
            return one(x.reshape(shape)).ravel()
    return dominant_eigenpair(apply, shape[0] * shape[1], p0=start.ravel(), weights=op.grid.cell_area, tol=s.tol,
                              k=s.k, ncv=s.ncv, maxiter=maxiter, progress=s.progress, checkpoint=ck,
                              resume=s.resume, fingerprint=s.fingerprint)


def _route_arnoldi(s: _Solve, p0, extra, extra_tests) -> _Route:
    """Arnoldi from p0 (default: the Fig. 6 initial PDF); ``extra`` is a two-level option and unused here."""
    if p0 is None:
        p0 = default_init(s.op.params).pdf(s.op.grid)
    return _Route(_arnoldi(s, p0, s.checkpoint), 1.0 / s.op.K if s.autonomous else 1.0,
                  "arnoldi-step" if s.autonomous else "arnoldi-period")


def _route_twolevel(s: _Solve, p0, extra, extra_tests) -> _Route:
    """The two-level solve (``aggregation.solve_twolevel``) on shells of H, averaged along the flow where forced;
    a fixed point with much negative mass is checked by Arnoldi (``_arnoldi_check``)."""
    op, g = s.op, s.op.grid
    if p0 is None:
        p0 = agg.boltzmann_start(g, op.params)
    H = agg.unperturbed_energy(g, op.params)
    scale = agg.outer_scale(op) if op.params.forced else None    # H is itself the invariant without forcing
    n_avg = (agg.OUTER_AVERAGE_PERIODS if scale else agg.AVERAGE_PERIODS) if op.params.forced else 0
    t_avg = time.perf_counter()
    if n_avg:
        H = agg.averaged_energy(op, H, n_avg)
    t_avg = time.perf_counter() - t_avg
    one, many = solver_periods(op)
    r2 = agg.solve_twolevel(one, np.asarray(p0, dtype=np.float64), H, apply_many=many, weights=g.cell_area,
                            tol=s.tol, energy_scale=scale,
                            progress=s.progress, checkpoint=s.checkpoint, resume=s.resume, fingerprint=s.fingerprint,
                            extra=extra, extra_tests=extra_tests)
    if n_avg:                         # the transports of the average (H and the constant 1), counted as periods of P
        r2["applications"] += 2 * n_avg
        r2["wall_s"] += t_avg
        r2["message"] += (f"; shells of H averaged over {n_avg} periods of the flow (counted as {2 * n_avg} "
                          f"periods of P)")
    mu2 = r2["mu2_coarse"]
    relax1 = _relaxation_periods(r2["mu_coarse"], mu2, op.params.delta)
    r = StationaryResult(p=r2["p"].ravel(), mu=r2["mu"], mu2=mu2, relaxation=float(relax1),
                         residual=r2["residual"], residual_fixed=r2["residual"], applications=r2["applications"],
                         wall=r2["wall_s"], status=r2["status"], message=r2["message"],
                         eigenvalues=np.array([r2["mu"]] + ([mu2] if mu2 is not None else [])))
    neg2 = negative_fraction(r2["p"])
    if neg2 > SUSPECT_NEGATIVE:
        return _arnoldi_check(s, r2, r, neg2)
    return _Route(r, 1.0, "twolevel-period", r2["slow"])


def _arnoldi_check(s: _Solve, r2, r, neg2) -> _Route:
    """A two-level fixed point with more than ``SUSPECT_NEGATIVE`` negative mass, checked by restarted Arnoldi.

    It is a fixed point of the cycle that is not the dominant eigenvector: any eigenvector of P is one, and on an
    under-resolved grid the cycle was seen to converge to the 2nd or 3rd (their mass nearly cancels, so normalised
    they carry large negative mass). Arnoldi finds the dominant one; the larger |μ| is kept."""
    op, checkpoint = s.op, s.checkpoint
    ck = None if checkpoint is None else Path(checkpoint).with_name(Path(checkpoint).stem + "_arnoldi.npz")
    # at most about half the two-level effort again: the result is flagged 'suspect' in either case
    from scipy.sparse.linalg import ArpackNoConvergence  # lazy: scipy.sparse, on this solver's path only
    restarts = max(FALLBACK_MIN_RESTARTS, r2["applications"] // (2 * max(s.ncv - s.k, 1)))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            ra = _arnoldi(s, agg.boltzmann_start(op.grid, op.params), ck, maxiter=restarts)
            got = f"gave mu {abs(ra.mu):.8f} ({ra.status})"
        except ArpackNoConvergence:
            ra, got = None, f"did not converge in {restarts} restarts"
    note = (f"the two-level fixed point (mu {abs(r2['mu']):.8f}) had {100 * neg2:.1f} % negative mass; "
            f"restarted Arnoldi {got}")
    if ra is not None and ra.status == "ok" and abs(ra.mu) > abs(r2["mu"]) * (1 + 1e-9):
        # the two-level solve's slow error is not that of the returned eigenvector
        return _Route(replace(ra, applications=ra.applications + r2["applications"],
                              message=f"{ra.message}; {note}: its eigenvector is the one returned"),
                      1.0, "twolevel-period+arnoldi")
    return _Route(replace(r, message=f"{r.message}; {note}"), 1.0, "twolevel-period", r2["slow"])


def _route_direct(s: _Solve, p0, extra, extra_tests) -> _Route:
    """Shift-invert on one sparse LU of the block-cyclic system (``direct.solve_direct``), from p0 (default: the
    ε = 0 Boltzmann PDF where λ, δ > 0, else the Fig. 6 initial PDF)."""
    op = s.op
    if p0 is None and op.params.lam > 0 and op.params.delta > 0:
        p0 = boltzmann_start(op.grid, op.params)
    elif p0 is None:
        p0 = default_init(op.params).pdf(op.grid)
    rd = dmod.solve_direct(op, p0, tol=s.tol, progress=s.progress)
    mu2 = rd["mu2"]
    # the ring of phase transients (|μ| ≈ e^(−δ/2)) lies farther from σ than the μ₂ found: 2/δ at least
    relax1 = _relaxation_periods(rd["mu"], mu2, op.params.delta)
    r = StationaryResult(p=rd["p"].ravel(), mu=complex(rd["mu"]), mu2=mu2, relaxation=float(relax1),
                         residual=rd["residual"], residual_fixed=rd["residual"], applications=rd["applications"],
                         wall=rd["wall_s"], status=rd["status"], message=rd["message"],
                         eigenvalues=np.array([rd["mu"]] + ([mu2] if mu2 is not None else [])))
    return _Route(r, 1.0, "direct-period")


_ROUTES = {"arnoldi": _route_arnoldi, "twolevel": _route_twolevel, "direct": _route_direct}   # METHODS -> route


def _assess(op, route: _Route) -> FixedPoint:
    """The result of ``solve_pi_stationary`` from a route's fixed point: every phase of the period (renormalised:
    the operator's small mass defect is not physics), the measured period residual, the leak per period, and the
    'suspect' verdict on a fixed point with more than ``SUSPECT_NEGATIVE`` negative mass."""
    g, K, r, per = op.grid, op.K, route.r, route.per
    shape = g.shape
    p = r.p.reshape(shape)
    phases = np.empty((K,) + shape)
    q = p.copy()
    leak = 0.0            # mass carried out of the box per period (forward images leaving it, noise over the Φ edges)
    for j in range(K):
        m_in = g.mass(q)
        q = op.step(q, j)
        st = op.last_stats or {}
        leak += (float(st.get("out_transport", 0.0)) + float(st.get("out_noise", 0.0))) / m_in if m_in > 0 else 0.0
        q = q / g.mass(q)
        phases[j] = q
    residual = float(np.abs(phases[-1] - p).sum() / np.abs(p).sum())
    neg = negative_fraction(p)
    status, message = r.status, r.message
    if neg > SUSPECT_NEGATIVE and status == "ok":
        status = "suspect"
        message = (f"the fixed point has {neg:.1%} negative mass: the grid under-resolves the PDF (interpolation "
                   f"error dominates); refine the grid or the box")
        warnings.warn(message, RuntimeWarning)
    mu = r.mu
    relax = r.relaxation * per
    return FixedPoint(pdf=p, phases=phases, pdf_mean=phases.mean(axis=0), residual=residual,
                      eig_residual=r.residual, mu=mu, mu2=r.mu2, mass_defect=float(abs(mu) ** (1.0 / per) - 1.0),
                      relaxation_periods=float(relax), applications=r.applications,
                      periods_applied=r.applications * per, wall_s=r.wall, status=status, message=message,
                      method=route.method, negative_fraction=neg, eigenvalues=r.eigenvalues, leak_per_period=leak,
                      slow=route.slow)


def period_diffusion(op, pdf, phases) -> dict:
    """The numerical-diffusion diagnostic of a stationary PDF over one period: ``diagnostics.numerical_diffusion``
    of every step k of the period on the PDF at its start (``pdf`` for k = 0, ``phases[k − 1]`` after), with r the
    mean of the steps' r. The stationary energy balance holds over the period, not per step: with forcing (or a
    time-varying stiffness) the steps' r scatter with the phase (Table 1 at δ = 1.5e-4 on 780x204: 0.024, 0.043,
    −0.070, −0.032), and one step's r is a sample of it. Without either the steps are one map and r is step 0's.
    The dict is step 0's with r replaced, plus r_steps (each step's r) and r_step0."""
    d0 = diag_mod.numerical_diffusion(op, pdf, 0, warn=False)
    p = op.params
    if op.K == 1 or not (p.eps != 0.0 or p.time_varying):
        rs = [d0["r"]]
    else:
        rs = [d0["r"]] + [diag_mod.numerical_diffusion(op, phases[k - 1], k, warn=False)["r"] for k in range(1, op.K)]
    r = float(np.mean(rs))
    out = dict(d0, r=r, r_steps=[float(x) for x in rs], r_step0=d0["r"],
               warn=bool(p.lam > 0 and r > diag_mod.R_WARN))
    if out["warn"]:
        warnings.warn(f"numerical diffusion not small against the physical one: r = {r:.3g} > R_WARN = "
                      f"{diag_mod.R_WARN} (mean over the period's steps)", RuntimeWarning, stacklevel=3)
    return out


def run_stationary(params, grid, *, dt, interp="bspline", flow="exact", init=None, tol=None, out_dir=None,
                   arch=None, cache="auto", warm_periods=0, method=DEFAULT_METHOD, progress=True,
                   resume=False, checkpoint=None, extra=None):
    """Stationary periodic PDF on ``grid`` (``taichi-gear pi --stationary``), saved in the ``run_pi`` layout.

    Returns an ``io.RunResult`` (the solver's own status). Arrays: theta, phi, pdf (phase 0), pdf_mean (period
    average), phases (K, Nθ, NΦ), marginals of both,
    residual, relaxation_periods; meta: params, grid, scheme, arch, applications, timings, landscape metrics,
    the numerical-diffusion diagnostic of the stationary PDF.

    ``extra``: deflation vectors on ``grid`` for the two-level solver; ``arrays["slow_mode"]`` of the result (when
    the two-level solver kept one) is its slow error, prolonged as ``extra`` of a finer solve. ``method`` picks the
    route of ``solve_pi_stationary``; ``init=None`` starts Arnoldi from the Fig. 6 PDF and the
    two-level solver from the ε = 0 Boltzmann PDF. The solver saves its state in ``checkpoint`` (default, when
    ``out_dir`` is given: ``out_dir/stationary_checkpoint.npz`` for 'twolevel', ``out_dir/arnoldi_checkpoint.npz``
    for 'arnoldi') and ``resume=True`` continues from it; a resumed solve gives the same bits. ``progress``: the
    solver's lines on stderr (True, or a mode of ``taichi_gear.progress``: 'lines', and 'bar' too, as the solvers
    print lines only; 'none' or False: silent).
    """
    progress = resolve(progress) != "none"

    steps_per_period(dt)
    if method not in METHODS:
        raise ParamError(f"`method` = {method!r}; allowed: {', '.join(METHODS)}")
    tol = DEFAULT_TOL[method] if tol is None else tol
    if method == "direct":
        check_size(grid.n_theta * grid.n_phi, steps_per_period(dt))
    boltz = init is None and method in ("twolevel", "direct") and params.lam > 0 and params.delta > 0
    if init is None:
        init = default_init(params)
    if boltz:
        p0, init_spec = boltzmann_start(grid, params), "boltzmann-eps0"
    elif isinstance(init, GaussInit):
        init.check_on(grid)
        p0 = init.pdf(grid)
        init_spec = init.spec
    else:
        p0, init_spec = np.asarray(init, dtype=np.float64), "array"
    t0 = time.perf_counter()
    op = PIOperator(params, grid, dt, interp, flow, cache=cache, arch=arch)
    if int(warm_periods) > 0:
        p0 = solver_periods(op)[1](p0, int(warm_periods))
    ck = None
    fp = ""
    if checkpoint is not None or out_dir is not None:
        name = CHECKPOINT_NAME if method == "twolevel" else ARNOLDI_CHECKPOINT_NAME
        ck = Path(checkpoint) if checkpoint is not None else Path(out_dir) / name
        start = hashlib.sha256(np.ascontiguousarray(p0, dtype=np.float64).tobytes()).hexdigest()[:16]
        fp = _json.dumps(dict(params=params.to_dict(), grid=grid.to_dict(), dt=op.dt, interp=interp, flow=flow,
                              init=init_spec, warm_periods=int(warm_periods), tol=tol, method=method,
                              start=start), sort_keys=True)
    r = solve_pi_stationary(op, p0=p0, tol=tol, method=method, progress=progress, checkpoint=ck, resume=resume,
                            fingerprint=fp, extra=extra)
    wall = time.perf_counter() - t0
    th, ph = grid.theta, grid.phi
    mt, mp = marginals(r.pdf, th, ph)
    mtm, mpm = marginals(r.pdf_mean, th, ph)
    diag = period_diffusion(op, r.pdf, r.phases)
    metrics = landscape_metrics(r.pdf_mean, th, ph, params.beta, params.kappa)
    gear = gear_metrics(r.phases, (np.arange(op.K) + 1.0) / op.K, th, ph, params)   # phases[j]: time (j + 1)/K
    arrays = dict(theta=th, phi=ph, pdf=r.pdf, pdf_mean=r.pdf_mean, phases=r.phases,
                  marg_theta=mt, marg_phi=mp, marg_theta_mean=mtm, marg_phi_mean=mpm,
                  residual=np.array(r.residual), relaxation_periods=np.array(r.relaxation_periods),
                  eigenvalues=np.asarray(r.eigenvalues))
    meta = dict(kind="stationary", params=params.to_dict(), grid=grid.to_dict(), dt=op.dt, steps_per_period=op.K,
                interp=interp, flow=flow, init=init_spec, arch=op.backend_info, dtype="f64",
                method=r.method, tol=tol, residual=r.residual, eig_residual=r.eig_residual,
                mu=[r.mu.real, r.mu.imag],
                mu2=None if r.mu2 is None else [r.mu2.real, r.mu2.imag],
                mass_defect_per_period=r.mass_defect, relaxation_periods=r.relaxation_periods,
                leak_per_period=r.leak_per_period,
                applications=r.applications, periods_applied=r.periods_applied, warm_periods=int(warm_periods),
                status=r.status, message=r.message, operator=op.describe(),
                timings=dict(wall_s=wall, arnoldi_s=r.wall_s, solver_s=r.wall_s), diagnostics=diag, metrics=metrics,
                gear=gear, masses_phase0=region_masses(r.pdf, th, ph, params.beta),
                negative_mass=float(-np.minimum(r.pdf, 0).sum() * grid.cell_area))
    if out_dir is not None:
        save_result(out_dir, arrays, meta)
    if r.slow is not None:
        arrays["slow_mode"] = r.slow      # the solver's slow error, to deflate a finer solve (not saved)
    return RunResult(status=r.status, message=r.message, arrays=arrays, meta=meta,
                     out_dir=None if out_dir is None else str(out_dir))


def phase0_text(meta: dict) -> str:
    """' (at phase 0: P(theta > beta) = ...)' from ``meta['masses_phase0']`` (empty for results saved without it):
    the metrics are period means, the Monte Carlo check and the paper's figures are at phase 0."""
    m0 = meta.get("masses_phase0")
    return f" (at phase 0: P(theta > beta) = {m0['upper']:.4f})" if m0 else ""


def summary_lines(meta: dict) -> list:
    """Human-readable summary of a ``run_stationary`` result's metadata (printed by ``pi --stationary`` and ``demo``)."""
    mt = meta["metrics"]
    lines = [f"{meta['status']}: residual |Pp - p|/|p| = {meta['residual']:.2e} after {meta['periods_applied']:.0f} "
             f"periods of the operator ({meta['timings']['wall_s']:.1f} s, {meta.get('method', 'arnoldi-period')})",
             (f"slowest energy transient (coarse operator) decays by 1/e in {meta['relaxation_periods']:.0f} periods; "
              if str(meta.get("method", "")).startswith("twolevel") else
              f"slowest transient decays by 1/e in {meta['relaxation_periods']:.0f} periods; ") +
             f"mass defect of the operator {meta['mass_defect_per_period']:.2e} per period",
             f"period means: P(theta > beta) = {mt['mass_upper']:.4f}, P(theta < -beta) = {mt['mass_lower']:.4f}, "
             f"free play {mt['mass_free']:.4f}{phase0_text(meta)}; impacts per period upper {mt['impacts_upper']:.3f}, "
             f"lower {mt['impacts_lower']:.3f}; {mt['regime']}",
             f"numerical diffusion r = {meta['diagnostics'].get('r', float('nan')):.3g} "
             f"(interpolation excess energy / physical noise energy per step)"]
    if meta["status"] != "ok":
        lines.append(f"WARNING: {meta['message']}")
    return lines
