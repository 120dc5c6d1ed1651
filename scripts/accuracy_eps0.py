"""Accuracy of the PI operator against the exact stationary PDF for ε = 0 (Table 1 otherwise).

For ε = 0 every PI step (eqs. 12-18) is the same linear operator S, and the stationary PDF of the
discrete scheme is its DOMINANT eigenvector (docs/numerics.md). It is found by inverse iteration with one
sparse LU of the step (``PIOperator.sparse_factors``; restarted Arnoldi on the step stalls, see
``stationary``), started from the exact PDF, normalised on the grid, and compared with the exact PDF
p ∝ exp(−(2δ/λ²)(Φ²/2 + V(Θ))) (``model.exact_stationary_pdf``):

    L1 = Σ |p − p_exact| hθ hΦ     (both normalised on the grid)

Cases (goals from a second-order finite-difference Fokker-Planck reference):
* λ = 1e-4, box Θ ∈ ±2.25e-3, Φ ∈ ±0.0245, grids 128² and 256²: goal L1 <= 0.0134 (128²), 0.0029 (256²);
* λ = 1e-5, box Θ ∈ [β − 3e-4, β + 2e-4], Φ ∈ ±2.5e-3 (the contact blob), 128² and 256²: goal L1 <= 0.02.
Each for bilinear and cubic B-spline interpolation and Δt in --dt (default 0.01 0.05 0.1 0.2).
Also printed: n (cells per σ in Φ and Θ), the dominant μ − 1 (mass defect per step), the measured
numerical-diffusion ratio r (``diagnostics.numerical_diffusion``), iterations, LU and total seconds.

Run time: full run about 15-30 minutes on 2 cores (256² at Δt = 0.01 dominates); ``--quick`` about
5 s (64², λ = 1e-4, Δt = 0.1, both interpolations; the smoke test of the suite).

    python scripts/accuracy_eps0.py [--quick] [--grids 128 256] [--dt 0.05 0.1] [--interp bspline]
                                    [--case lam1e-4 lam1e-5] [--json outputs/accuracy_eps0.json]
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from taichi_gear import backend
from taichi_gear.density.diagnostics import numerical_diffusion
from taichi_gear.grid import Grid
from taichi_gear.model import exact_stationary_pdf
from taichi_gear.params import GearParams
from taichi_gear.density.pathint import PIOperator

BETA = 6e-4
CASES = {
    "lam1e-4": dict(lam=1e-4, theta=(-2.25e-3, 2.25e-3), phi=(-0.0245, 0.0245), goal={128: 0.0134, 256: 0.0029}),
    "lam1e-5": dict(lam=1e-5, theta=(BETA - 3e-4, BETA + 2e-4), phi=(-2.5e-3, 2.5e-3), goal={128: 0.02, 256: 0.02}),
}
RES_TOL = 1e-12       # eigen-residual at which inverse iteration stops
MAX_INVERSE_ITER = 30
SHIFT = 1.0           # shift of the inverse iteration (the dominant eigenvalue is 1 - O(dt delta))
LU_MAX_N = 160        # above this many cells per axis the sparse LU is too big (256²: > 5 min, > 2 GB): power
POWER_BLOCK_RELAX = 0.1   # power-iteration block, in relaxation times 1/δ
POWER_REL_TOL = 0.01      # stop when the estimated remaining change < this · L1
POWER_MAX_BLOCKS = 60


def l1(p, q, grid):
    a = grid.cell_area
    return float(np.abs(p / (p.sum() * a) - q / (q.sum() * a)).sum() * a)


def stationary(op, p_exact, tol=RES_TOL, max_iter=MAX_INVERSE_ITER):
    """Dominant eigenvector of the (time-independent, ε = 0) step operator S by inverse iteration.

    S = A B⁻¹ (``PIOperator.sparse_factors``); (S − σI)⁻¹ = B (A − σB)⁻¹ with σ = 1 by one sparse LU.
    Arnoldi on S itself stalls: the energy-relaxation eigenvalues 1 − O(δΔt) cluster at 1 and the
    rotation modes crowd the unit circle. Each iterate is checked with the Taichi operator:
    residual ‖S p − μ p‖₁/‖p‖₁ with the Rayleigh quotient μ. Returns (p, info).
    """
    import scipy.sparse.linalg as spla
    t0 = time.perf_counter()
    A, B = op.sparse_factors(0)
    lu = spla.splu((A - SHIFT * B).tocsc(), permc_spec="COLAMD")
    t_lu = time.perf_counter() - t0
    x = p_exact.ravel().copy()
    area = op.grid.cell_area
    res, mu = np.inf, np.nan
    for it in range(1, max_iter + 1):
        y = B @ lu.solve(x)
        y /= y.sum() * area
        sy = op.step(y.reshape(op.grid.shape), 0).ravel()
        mu = float(sy @ y / (y @ y))
        res = float(np.abs(sy - mu * y).sum() / np.abs(y).sum())
        x = y
        if res < tol:
            break
    return x.reshape(op.grid.shape), dict(mu=mu, residual=res, iterations=it, lu_s=t_lu,
                                          lu_fill=int(lu.L.nnz + lu.U.nnz), status="ok" if res < tol else "not-converged")


def power_stationary(op, p_start, block=None, rel_tol=POWER_REL_TOL, max_blocks=POWER_MAX_BLOCKS, l1_ref=None):
    """Time stepping (power iteration) of the step operator in blocks, with vector Aitken extrapolation.

    After each block of ``block`` time units (default 0.1/δ) the state is renormalised; with three
    successive block ends p0, p1, p2 the decay ratio ρ = ‖p2 − p1‖₁/‖p1 − p0‖₁ of the slowest excited
    transient gives p∞ ≈ p2 + (p2 − p1) ρ/(1 − ρ) (exact for one geometric mode), the next block restarts
    from p∞. Stops when the estimated remaining change ‖p2 − p1‖₁ ρ/(1 − ρ) is below rel_tol · L1
    (L1 of p2 against ``l1_ref``) or after max_blocks. Used where one sparse LU is too big (256²).
    """
    grid = op.grid
    a = grid.cell_area
    steps = int(round((block or POWER_BLOCK_RELAX / op.params.delta) / op.dt))
    x = p_start / (p_start.sum() * a)
    hist = [x]
    est, rho = np.inf, np.nan
    for blk in range(1, max_blocks + 1):
        op.load(x)
        for _ in range(steps):
            op.advance(0)
        x = op.state()
        x /= x.sum() * a
        hist.append(x)
        if len(hist) >= 3:
            d1 = np.abs(hist[-1] - hist[-2]).sum() * a
            d0 = np.abs(hist[-2] - hist[-3]).sum() * a
            rho = d1 / d0 if d0 > 0 else 0.0
            if 0 < rho < 0.95:
                est = d1 * rho / (1 - rho)
                x = hist[-1] + (hist[-1] - hist[-2]) * rho / (1 - rho)
                x /= x.sum() * a
                hist = [x]
                ref = l1(x, l1_ref, grid) if l1_ref is not None else 1.0
                if est < rel_tol * ref:
                    break
    return x, dict(blocks=blk, steps=blk * steps, est_remaining=est, rho=rho,
                   status="ok" if est < rel_tol * (l1(x, l1_ref, grid) if l1_ref is not None else 1.0) else "not-converged")


def prolong(p, coarse, fine):
    """Cubic B-spline interpolation of a PDF from grid ``coarse`` onto grid ``fine`` (same box), negative values cut."""
    from taichi_gear.stencils import prolong as bspline_prolong
    return np.maximum(bspline_prolong(p, coarse, fine), 0.0)


def measure(case, n, interp, dt, tol=RES_TOL, method="auto", warm=None):
    c = CASES[case]
    params = GearParams(eps=0.0, lam=c["lam"])
    grid = Grid(theta_min=c["theta"][0], theta_max=c["theta"][1], n_theta=n,
                phi_min=c["phi"][0], phi_max=c["phi"][1], n_phi=n)
    pex = exact_stationary_pdf(grid.theta, grid.phi, params)
    t0 = time.perf_counter()
    op = PIOperator(params, grid, dt, interp, "exact")
    if method == "auto":
        method = "lu" if n <= LU_MAX_N else "power"
    if method == "lu":
        p, res = stationary(op, pex, tol)
        extra = dict(iterations=res["iterations"], residual=res["residual"], lu_s=res["lu_s"],
                     lu_fill=res["lu_fill"], mu_minus_1=res["mu"] - 1, status=res["status"])
    else:
        start = prolong(warm[0], warm[1], grid) if warm is not None else pex
        p, res = power_stationary(op, start, l1_ref=pex)
        y = op.step(p, 0)
        extra = dict(iterations=res["blocks"], steps=res["steps"], est_remaining=res["est_remaining"],
                     rho=res["rho"], mu_minus_1=float(y.sum() / p.sum() - 1), lu_s=0.0, status=res["status"])
    d = numerical_diffusion(op, pex, 0, warn=False)
    return dict(case=case, n=n, interp=interp, dt=dt, method=method, L1=l1(p, pex, grid),
                wall_s=time.perf_counter() - t0, r=d["r"], r_pred_bilinear=d["r_pred_bilinear"],
                n_sigma_phi=params.sigma_phi / grid.dphi, n_sigma_theta=params.sigma_theta / grid.dtheta,
                min_over_max=float(p.min() / p.max()), goal=c["goal"].get(n), **extra), (p, grid)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--grids", type=int, nargs="+", default=None)
    ap.add_argument("--dt", type=float, nargs="+", default=None)
    ap.add_argument("--interp", nargs="+", default=["linear", "bspline"])
    ap.add_argument("--case", nargs="+", default=None, choices=list(CASES))
    ap.add_argument("--tol", type=float, default=RES_TOL)
    ap.add_argument("--method", default="auto", choices=("auto", "lu", "power"),
                    help=f"lu: inverse iteration (n <= {LU_MAX_N} by default); power: time stepping + extrapolation")
    ap.add_argument("--json", default=None)
    ap.add_argument("--arch", default=None)
    a = ap.parse_args(argv)
    grids = a.grids or ([64] if a.quick else [128, 256])
    dts = a.dt or ([0.1] if a.quick else [0.01, 0.05, 0.1, 0.2])
    cases = a.case or (["lam1e-4"] if a.quick else list(CASES))
    info = backend.init(a.arch or None)
    print(f"# PI stationary PDF vs exact, eps = 0, Table 1 otherwise; arch {info['arch']}, f64, exact flow")
    print(f"{'case':>8} {'grid':>5} {'n_phi':>6} {'n_th':>5} {'interp':>7} {'dt':>5} | {'L1':>9} {'goal':>7} |"
          f" {'mu-1':>10} {'r':>8} {'r_bilin':>8} {'min/max':>9} {'it':>3} {'LU s':>6} {'s':>6} status")
    rows = []
    for case in cases:
        for interp in a.interp:
            for dt in dts:
                warm = None
                for n in sorted(grids):
                    r, warm = measure(case, n, interp, dt, a.tol, a.method, warm)
                    rows.append(r)
                    goal = f"{r['goal']:.4f}" if r["goal"] else "-"
                    print(f"{case:>8} {n:>5} {r['n_sigma_phi']:6.1f} {r['n_sigma_theta']:5.1f} {interp:>7} {dt:5.2f} | "
                          f"{r['L1']:9.5f} {goal:>7} | {r['mu_minus_1']:10.2e} {r['r']:8.3f} {r['r_pred_bilinear']:8.3f} "
                          f"{r['min_over_max']:9.1e} {r['iterations']:3d} {r['lu_s']:6.1f} {r['wall_s']:6.1f} {r['method']} {r['status']}", flush=True)
    if a.json:
        Path(a.json).parent.mkdir(parents=True, exist_ok=True)
        Path(a.json).write_text(json.dumps(rows, indent=1))
    return rows


if __name__ == "__main__":
    main()
