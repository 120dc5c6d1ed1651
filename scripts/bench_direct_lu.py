"""Route 3 of the stationary solver, measured: a sparse direct solve of the period map (not shipped).

The K steps of one period in B-spline-coefficient form are the block-cyclic sparse system

    B c_1 = A_0 c_0,  B c_2 = A_1 c_1,  ...,  A_{K-1} c_{K-1} − σ B c_0 = b        (y = B c_0)

with A_k = e^{δΔt} G W_k (``PIOperator.sparse_factors``: noise convolution times the interpolation weights at the
pre-images) and B the cubic B-spline collocation matrix. Its solution is y = (P − σ)⁻¹ b, so one sparse LU
(SciPy's SuperLU, column ordering COLAMD) gives shift-invert inverse iteration on P: a few solves reach the fixed
point whatever the spectrum of P looks like. The price is the fill of the LU: the flow rotates the phase plane
by about 3.7 rad per step, so the factor couples far-apart nodes.

The script builds one case of ``bench_stationary.py``, times 100 periods of stepping (the baseline), the LU, and
inverse iteration with σ = the mass ratio of P on the Boltzmann start + 1e-7 until the residual is below --tol, and
prints LU time, fill (nnz(L + U)/nnz(M)), iterations, the total in period-equivalents and its ratio to the baseline.

Command: python scripts/bench_direct_lu.py [--case quick] [--tol 1e-8]
Run time on 2 cores: quick (96x64, K = 4: 24 576 unknowns) about 25 s (LU 20 s, fill 38x); the 343x147 default grid of Table 1
(201 684 unknowns): its LU had not finished after 4 minutes when stopped, which is why this route is not shipped.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_stationary import _case  # noqa: E402

from taichi_gear import backend  # noqa: E402
from taichi_gear.analysis.metrics import region_masses  # noqa: E402
from taichi_gear.density.aggregation import boltzmann_start  # noqa: E402
from taichi_gear.density.pathint import PIOperator  # noqa: E402
from taichi_gear.grid import parse_grid  # noqa: E402

BASELINE_PERIODS = 100


def block_cyclic(op, sigma):
    """The sparse block-cyclic system M(σ) (CSC) of one period and the collocation matrix B (CSR)."""
    import scipy.sparse as sps
    K = op.K
    facs = [op.sparse_factors(k) for k in range(K)]
    A = [f[0] for f in facs]
    B = facs[0][1].tocsr()
    blocks = [[None] * K for _ in range(K)]
    blocks[0][K - 1] = A[K - 1]
    blocks[0][0] = -sigma * B
    for k in range(1, K):
        blocks[k][k] = B
        blocks[k][k - 1] = -A[k - 1]
    return sps.bmat(blocks, format="csc"), B


def main(argv=None):
    import scipy.sparse.linalg as spl
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--case", default="quick", help="a case of bench_stationary.py (default quick)")
    ap.add_argument("--tol", type=float, default=1e-8, help="residual target of the inverse iteration")
    a = ap.parse_args(argv)
    backend.ensure()
    p, g, dt = _case(a.case, parse_grid("256x128"), 0.25)
    op = PIOperator(p, g, dt, "bspline", "exact")
    x = boltzmann_start(g, p)
    x = op.period(x / g.mass(x))
    t = time.perf_counter()
    for _ in range(BASELINE_PERIODS):
        y = op.period(x)
        x = y / g.mass(y)
    base = time.perf_counter() - t
    sigma = float(g.mass(op.period(x)) / g.mass(x)) + 1e-7
    t0 = time.perf_counter()
    M, B = block_cyclic(op, sigma)
    lu = spl.splu(M)
    t_lu = time.perf_counter() - t0
    fill = (lu.L.nnz + lu.U.nnz) / M.nnz
    N = B.shape[0]
    y = x.ravel() / x.sum()
    res, it = np.inf, 0
    while res > a.tol and it < 30:
        rhs = np.zeros(M.shape[0])
        rhs[:N] = y
        y = B @ lu.solve(rhs)[:N]
        y /= y.sum()
        py = op.period(y.reshape(g.shape)).ravel()
        res = float(np.abs(py / py.sum() - y).sum() / np.abs(y).sum())
        it += 1
    wall = time.perf_counter() - t0
    upper = region_masses(y.reshape(g.shape) / g.mass(y.reshape(g.shape)), g.theta, g.phi, p.beta)["upper"]
    per = base / BASELINE_PERIODS
    print(f"{a.case}: {g.n_theta}x{g.n_phi}, K = {op.K}: {M.shape[0]} unknowns, nnz(M) {M.nnz}, LU {t_lu:.1f} s, "
          f"fill {fill:.1f}x (nnz(L+U) {lu.L.nnz + lu.U.nnz}), {it} inverse-iteration solves to residual {res:.1e}, "
          f"total {wall:.1f} s = {wall / per:.0f} period-equivalents = {wall / base:.1f}x the {BASELINE_PERIODS} "
          f"periods of stepping ({base:.2f} s); P(theta > beta) at phase 0 = {upper:.4f}")


if __name__ == "__main__":
    main()
