"""Route 3 (density.direct): what one sparse LU of the block-cyclic period system costs as the grid grows.

For Table 1 on the 'quick' box of scripts/bench_stationary.py (Θ 3e-4..8e-4, Φ ±2.5e-3), Δt 0.25 (K = 4), it
assembles the block-cyclic matrix of σI − P (direct.block_cyclic) on grids of increasing size, factors it with
SuperLU (COLAMD, as solve_direct does) and prints per grid: unknowns (K·Nθ·NΦ), nonzeros of the matrix, seconds to
factor, nonzeros of L + U and their fraction of a dense matrix. A least-squares power law in the unknowns, fitted
to the grids, is then extrapolated to a grid given by --target (default the Table 1 default 559x225, where
pi --stationary ends): the reason the route is capped at direct.MAX_UNKNOWNS.

Command: python scripts/direct_fill.py [--grids 48x32,64x48,80x56,96x64] [--target 559x225]   (~40 s on 2 cores)
"""
from __future__ import annotations

import argparse
import time

import numpy as np


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--grids", default="48x32,64x48,80x56,96x64")
    ap.add_argument("--target", default="559x225", help="grid to extrapolate to (cells NTHxNPHI)")
    a = ap.parse_args(argv)
    import scipy.sparse.linalg as spla
    from taichi_gear import backend
    from taichi_gear.grid import Grid, parse_grid
    from taichi_gear.params import preset
    from taichi_gear.density.direct import MAX_UNKNOWNS, MARGIN, block_cyclic
    from taichi_gear.density.pathint import PIOperator
    backend.ensure()
    p = preset("table1")
    rows = []
    print("| grid | unknowns | nonzeros of the matrix | factor (s) | nonzeros of L + U | fraction of dense |")
    print("|---|---|---|---|---|---|")
    for spec in a.grids.split(","):
        nth, nph = parse_grid(spec)
        g = Grid(theta_min=3e-4, theta_max=8e-4, n_theta=nth, phi_min=-2.5e-3, phi_max=2.5e-3, n_phi=nph)
        op = PIOperator(p, g, 0.25, "bspline", "exact")
        M, _ = block_cyclic(op, 1.0 + MARGIN)
        t = time.perf_counter()
        lu = spla.splu(M, permc_spec="COLAMD")
        ft = time.perf_counter() - t
        fill = lu.L.nnz + lu.U.nnz
        n = M.shape[0]
        rows.append((n, ft, fill))
        print(f"| {nth}x{nph} | {n} | {M.nnz} | {ft:.2f} | {fill} | {fill / n**2:.3f} |", flush=True)
    n, ft, fill = (np.array(c, dtype=float) for c in zip(*rows))
    at, _ = np.polyfit(np.log(n), np.log(ft), 1)
    af, _ = np.polyfit(np.log(n), np.log(fill), 1)
    tn, tp = parse_grid(a.target)
    nt = 4 * tn * tp
    t_pred = ft[-1] * (nt / n[-1]) ** at
    f_pred = fill[-1] * (nt / n[-1]) ** af
    print(f"power laws: factor time ~ unknowns^{at:.2f}, fill ~ unknowns^{af:.2f}")
    print(f"extrapolated to {a.target} ({nt} unknowns): factor {t_pred:.3g} s ({t_pred / 3600:.2g} h), "
          f"{f_pred:.3g} nonzeros ({f_pred * 12 / 2**30:.3g} GiB at 12 bytes each); the route's cap: {MAX_UNKNOWNS} "
          f"unknowns")


if __name__ == "__main__":
    main()
