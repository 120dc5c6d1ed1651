"""Route 3 of the stationary solve: the fixed point of the period map from ONE sparse LU (small grids only).

A period of path integration (eqs. (12)-(18), Δt = 1/K) is P = S_K ⋯ S_1, and each step is S_k = A_k B⁻¹ in
``PIOperator.sparse_factors``: B the cubic B-spline interpolation matrix (the prefilter's inverse), A_k the
interpolation weights at the pre-images, the Gaussian convolution in Φ of eq. (18) and the growth exp(δΔt). With
the B-spline coefficients c_k of the PDF at phase k/K as unknowns, y − P y/σ = x is the block-cyclic system

    σ B c_0 − A_{K−1} c_{K−1} = x,      B c_k − A_{k−1} c_{k−1} = 0  (k = 1 .. K−1),      y = B c_0,

sparse (every block is), with K·Nθ·NΦ unknowns. It is factored once (SuperLU, COLAMD ordering), and ARPACK on
(σI − P)⁻¹ with σ above the dominant eigenvalue μ₁ finds μ₁ first (``solve_direct``): the ring of lightly damped
eigenvalues near the unit circle, which slows every Krylov method on P itself, lies farther from σ. The residual
of the result is measured with the Taichi kernels (``op.period``), so the sparse matrices are checked against the
operator the other routes use.

Why small grids only (``scripts/direct_fill.py``, Table 1, Δt 0.25): the flow is a rotation (in contact
~0.6 turns per step), so the factors fill in: 48×32 (6 144 unknowns) 0.6 s and 12.5 % of a dense matrix; 64×48
2.5 s, 9 %; 96×64 (24 576 unknowns) 12 s, 42 M nonzeros (7 %). The time grows about as the square of the
unknowns: the default Table 1 grid (556×225, 500 400 unknowns) would need hours and ~10¹⁰ nonzeros. So the
route is capped (``MAX_UNKNOWNS``, checked before anything is built) and serves small grids: previews, and an
exact reference of the discrete operator for tests of the iterative routes.
"""
from __future__ import annotations

import sys
import time

import numpy as np

from taichi_gear.params import ParamError

__all__ = ["MAX_UNKNOWNS", "MARGIN", "fits", "check_size", "block_cyclic", "solve_direct"]

MAX_UNKNOWNS = 25_000   # K·Nθ·NΦ above which the route is refused: 96×64 at K = 4 (24 576) took 12 s, 42 M nonzeros
MARGIN = 1e-4           # σ = max(1, μ_est) + MARGIN: above the dominant modulus (μ_est the start's mass ratio)
START_PERIODS = 8       # periods of P on the start before μ_est is taken
N_EIG = 3               # eigenvalues of (σI − P)⁻¹ asked of ARPACK (the dominant one and the next)
NCV = 20                # its Krylov subspace
ARPACK_TOL = 1e-13      # its relative accuracy of the Ritz values
MAX_RESTARTS = 200      # its restart cap


def fits(n_nodes: int, K: int) -> bool:
    """True when the block-cyclic system of K steps on n_nodes cells has at most MAX_UNKNOWNS unknowns."""
    return int(n_nodes) * int(K) <= MAX_UNKNOWNS


def check_size(n_nodes: int, K: int, method: str = "direct"):
    """ParamError naming ``method`` when K·n_nodes exceeds MAX_UNKNOWNS (before any kernel or matrix is built)."""
    m = int(n_nodes) * int(K)
    if not fits(n_nodes, K):
        raise ParamError(f"`method` = {method!r} factors a system of K x cells = {K} x {n_nodes} = {m} unknowns; "
                         f"allowed: at most {MAX_UNKNOWNS} (the LU fills in: ~12 s at 24 576): use fewer cells "
                         f"(--grid), a longer step, or --method twolevel")


def block_cyclic(op, sigma: float):
    """The block-cyclic matrix of σ y − P y in B-spline-coefficient form (module docstring), CSC, and B.

    Rows/columns: K blocks of Nθ·NΦ (row-major nodes), block k the coefficients at phase k/K.
    """
    import scipy.sparse as sps  # lazy: scipy.sparse, on this solver's path only
    K = op.K
    fac = [op.sparse_factors(k) for k in range(K)]
    A, B = [f[0] for f in fac], fac[0][1]
    blocks = [[None] * K for _ in range(K)]
    for k in range(1, K):
        blocks[k][k] = B
        blocks[k][k - 1] = -A[k - 1]
    if K == 1:
        blocks[0][0] = float(sigma) * B - A[0]
    else:
        blocks[0][0] = float(sigma) * B
        blocks[0][K - 1] = -A[K - 1]
    return sps.bmat(blocks, format="csc"), B


def solve_direct(op, p0, *, tol=1e-10, k=N_EIG, progress=False, label="direct"):
    """Dominant eigenvector of the period operator of ``op`` (a PIOperator) by shift-invert on one sparse LU.

    T = (σI − P)⁻¹ is applied by the LU of ``block_cyclic``; ARPACK finds its N_EIG largest eigenvalues θ
    (μ = σ − 1/θ: the eigenvalues of P nearest σ). With σ above the dominant modulus |μ₁| (σ = max(1, μ_est) +
    MARGIN, μ_est the start's mass ratio), |σ − μ| >= σ − |μ| > σ − μ₁ for every other eigenvalue, so the nearest
    one IS the dominant one, whatever the ring of lightly damped eigenvalues near the unit circle: plain inverse
    iteration from a σ between eigenvalues was seen to hop among them. Should the nearest one lie above σ, σ is
    raised above it and the system factored again (once). An operator that gains more than MARGIN of mass per
    period beyond the start's mass ratio could still hand back a lower eigenvector (a real one has a small residual
    too); such a vector carries large negative mass, which ``solve_pi_stationary`` flags 'suspect' as for every
    route.

    Parameters
    ----------
    op : PIOperator (linear), K·Nθ·NΦ <= MAX_UNKNOWNS
    p0 : (Nθ, NΦ) start vector (ARPACK's start; its mass ratio after START_PERIODS periods places the shift)
    tol : the measured residual ‖P p/Σ(P p)w − p‖₁/‖p‖₁ to reach (status 'not-converged' otherwise)
    k : eigenvalues of P nearest σ to find (the dominant one and k − 1 slow ones, returned in ``vectors``)
    progress : one line on stderr per stage (assembly, factorisation, eigen solve)

    Returns
    -------
    dict: p (Nθ, NΦ, Σ p w = 1), mu (dominant eigenvalue), mu2 (next eigenvalue of those found, by modulus),
    eigenvalues (the k found, nearest σ first), vectors (the slow eigenvectors after the dominant one, real and
    imaginary parts of a complex pair, (Nθ, NΦ) each),
    sigma, residual (measured with the kernels), applications (periods of P with the kernels), solves (LU
    solves), factorisations, wall_s, factor_s, fill (nonzeros of L + U), unknowns, status ('ok' or
    'not-converged'), message.
    """
    g = op.grid
    shape, w = g.shape, g.cell_area
    n = shape[0] * shape[1]
    check_size(n, op.K)
    t0 = time.perf_counter()

    def say(msg):
        if progress:
            print(f"{label}: {msg} ({time.perf_counter() - t0:.1f} s elapsed)", file=sys.stderr, flush=True)

    x, sigma = _start(op, p0, w)
    napp = START_PERIODS
    solves, factorisations, factor_s = 0, 0, 0.0
    for _attempt in range(2):
        T = _ShiftInvert(op, sigma, say)
        factorisations += 1
        factor_s += T.factor_s
        vals, vecs = T.eigs(x, k)
        solves += T.solves
        mus = sigma - 1.0 / vals
        order = np.argsort(-np.abs(vals))          # nearest σ first
        j = int(order[0])
        mu1 = complex(mus[j])
        say(f"eigenvalues of P nearest sigma: {', '.join(f'{m:.10f}' for m in mus[order])}")
        if abs(mu1) < sigma:
            break
        sigma = abs(mu1) + MARGIN                  # the dominant one lies above σ: raise σ above it, once
    v = np.real(vecs[:, j]).reshape(shape)
    s = float(np.sum(v * w))
    x = v / s if s != 0 and np.isfinite(s) else v
    px = op.period(x)
    napp += 1
    mu = float(np.sum(px * w))
    res = float(np.abs(px / mu - x).sum() / np.abs(x).sum())
    rest = [complex(mus[i]) for i in order[1:]]
    mu2 = max(rest, key=abs) if rest else None
    status = "ok" if res < tol and abs(mu1.imag) <= 1e-9 * abs(mu1) else "not-converged"
    message = (f"shift-invert ARPACK on one sparse LU ({T.unknowns} unknowns, {T.fill} nonzeros in L + U, "
               f"{factor_s:.1f} s to factor, {solves} solves): residual {res:.2e}"
               + ("" if status == "ok" else f" (tol {tol:g}; dominant eigenvalue {mu1:.10f})"))
    say(message)
    return dict(p=x, mu=mu, mu2=mu2, eigenvalues=[complex(mus[i]) for i in order],
                vectors=_slow_vectors(vecs, mus, order, shape), sigma=sigma, residual=res, applications=napp,
                solves=solves, factorisations=factorisations, wall_s=time.perf_counter() - t0, factor_s=factor_s,
                fill=T.fill, unknowns=T.unknowns, status=status, message=message)


def _start(op, p0, w):
    """(x, σ): the start after START_PERIODS periods of P, normalised, and the shift σ = max(1, μ_est) + MARGIN
    above its mass ratio μ_est."""
    x = np.array(p0, dtype=np.float64)
    x /= np.sum(x * w)
    mu_est = 1.0
    for _ in range(START_PERIODS):
        px = op.period(x)
        mu_est = float(np.sum(px * w))
        x = px / mu_est
    return x, max(1.0, mu_est) + MARGIN


class _ShiftInvert:
    """T = (σI − P)⁻¹ applied by one LU of ``block_cyclic`` (COLAMD ordering): y = B c_0 of the solution with x in
    the first block of the right-hand side; counts its solves (two for a complex vector)."""

    def __init__(self, op, sigma, say):
        import scipy.sparse.linalg as spla  # lazy: scipy.sparse, on this solver's path only
        M, self.B = block_cyclic(op, sigma)
        self.n = op.grid.shape[0] * op.grid.shape[1]
        self.unknowns = int(M.shape[0])
        say(f"block-cyclic system of {self.unknowns} unknowns, {M.nnz} nonzeros, sigma = {sigma:.10f}; factorising")
        tf = time.perf_counter()
        self.lu = spla.splu(M, permc_spec="COLAMD")
        self.factor_s = time.perf_counter() - tf
        self.fill = int(self.lu.L.nnz + self.lu.U.nnz)
        say(f"LU done in {time.perf_counter() - tf:.1f} s, {self.fill} nonzeros in L + U")
        self.rhs = np.zeros(self.unknowns)
        self.solves = 0

    def apply(self, v):
        n, rhs, lu, B = self.n, self.rhs, self.lu, self.B
        self.solves += 1
        rhs[:n] = np.real(v)
        out = B @ lu.solve(rhs)[:n]
        if np.iscomplexobj(v):
            rhs[:n] = np.imag(v)
            out = out + 1j * (B @ lu.solve(rhs)[:n])
        return out

    def eigs(self, x, k):
        """ARPACK's k largest eigenvalues θ of T and their vectors, from the start x."""
        import scipy.sparse.linalg as spla  # lazy: scipy.sparse, on this solver's path only
        T = spla.LinearOperator((self.n, self.n), matvec=self.apply, dtype=np.float64)
        return spla.eigs(T, k=int(k), ncv=max(NCV, 2 * int(k) + 1), v0=x.ravel(), tol=ARPACK_TOL,
                         maxiter=MAX_RESTARTS)


def _slow_vectors(vecs, mus, order, shape):
    """The eigenvectors after the dominant one, nearest σ first, as (Nθ, NΦ) arrays: a real one as it is, a complex
    pair as the real and imaginary parts of its member with Im μ > 0."""
    vectors = []
    for i in order[1:]:
        v = vecs[:, i].reshape(shape)
        if abs(mus[i].imag) > 1e-12 * abs(mus[i]) and mus[i].imag < 0:
            continue                               # the conjugate of a pair already taken
        vectors.append(np.real(v))
        if abs(mus[i].imag) > 1e-12 * abs(mus[i]):
            vectors.append(np.imag(v))
    return vectors
