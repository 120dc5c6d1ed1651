"""What holds the two-level stationary solver back on Table 1: the error left at an intermediate iterate.

Solves p = P p with the two-level default (``aggregation.solve_twolevel``) on the grid and Δt of
``taichi-gear pi --stationary`` (``autogrid.stationary_choice``), keeps the iterate after ``--at`` applications of
P, and prints, for its error e = x − p (both normalised):
  * the L1 norm of e, and how fast it decays under P (``--decay`` periods of P with the mass component removed);
  * the mass of p, of e and of the ε = 0 Boltzmann PDF per unit bin of u = 2δ(H − min H)/λ² (H the unperturbed
    energy of aggregation.unperturbed_energy);
  * the second eigenvalue of the coarse energy operator (12 hats at mass quantiles, the solver's; 12 hats uniform
    in u up to ``--u-max``) and what one coarse defect correction does to e.

With ``--bands DIR [DIR ...]`` it only prints the mass per band of u of saved results instead (each DIR holds a
result.npz with pdf, theta, phi at phase 0: a ``pi --stationary`` output, or a Monte Carlo start of
``scripts/mc_stationary_check.py``, DIR/mc/0 and DIR/mc/1), beside the ε = 0 Boltzmann PDF.

Command: python scripts/slow_mode.py [--at 250] [--decay 100] [--u-max 10.5]   (about 1 min on 2 cores)
         python scripts/slow_mode.py --bands outputs/t1 outputs/mc_check/table1_long/mc/0 ...   (instant)
"""
from __future__ import annotations

import argparse

import numpy as np

from taichi_gear import backend
from taichi_gear.density import aggregation as agg
from taichi_gear.density.autogrid import stationary_choice
from taichi_gear.density.pathint import PIOperator
from taichi_gear.density.stationary import DEFAULT_TOL
from taichi_gear.params import preset


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--at", type=int, default=250, help="keep the iterate after this many applications of P")
    ap.add_argument("--decay", type=int, default=100, help="periods of P to measure the error's decay over")
    ap.add_argument("--u-max", type=float, default=10.5, help="top node of the uniform-in-u hats")
    ap.add_argument("--bands", nargs="+", default=None, metavar="DIR", help="only the u-band masses of results")
    a = ap.parse_args(argv)
    p = preset("table1")
    if a.bands:
        return bands(p, a.bands)
    backend.ensure()
    c = stationary_choice(p)
    g, op = c.grid, PIOperator(p, c.grid, c.dt, "bspline", "exact")
    H = agg.unperturbed_energy(g, p)
    u = 2.0 * p.delta * (H - H.min()) / p.lam**2
    kept = {}

    def apply(x):
        kept["n"] = kept.get("n", 0) + 1
        if kept["n"] == a.at:
            kept["x"] = x / x.sum()
        return op.period(x)

    r = agg.solve_twolevel(apply, agg.boltzmann_start(g, p), H, weights=g.cell_area, tol=DEFAULT_TOL["twolevel"],
                           progress=False)
    ps = r["p"] / r["p"].sum()
    e = kept["x"] - ps
    print(f"Table 1 on {g.n_theta}x{g.n_phi}, dt {op.dt:g}: fixed point after {r['applications']} applications "
          f"(residual {r['residual']:.2e}); the iterate after {a.at}: L1 error {np.abs(e).sum():.4f}")
    mu1 = op.period(ps).sum()
    d = e.copy()
    for _ in range(a.decay):
        d = op.period(d)
        d = (d - d.sum() * ps) / mu1
    rate = -np.log(np.abs(d).sum() / np.abs(e).sum()) / a.decay
    print(f"the error decays by {rate:.2e} per period under P (over {a.decay} periods); delta = {p.delta:g}")
    boltz = agg.boltzmann_start(g, p)
    boltz /= boltz.sum()
    print("| u bin | mass of p | mass of the Boltzmann PDF | sum of e |")
    print("|---|---|---|---|")
    b = np.floor(u).astype(int).ravel()
    for j in range(int(b.max()) + 1):
        m = b == j
        if ps.ravel()[m].sum() > 1e-6:
            print(f"| {j}-{j + 1} | {ps.ravel()[m].sum():.4f} | {boltz.ravel()[m].sum():.4f} | {e.ravel()[m].sum():+.4f} |")
    x = ps + e
    px = op.period(x)
    for name, E in (("12 hats at mass quantiles (the solver's)", agg.energy_nodes(H, kept["x"], agg.N_HATS)),
                    (f"12 hats uniform in u to {a.u_max:g}", H.min() + np.linspace(0, a.u_max, 12) * p.lam**2
                     / (2 * p.delta))):
        k, t = agg.hat_weights(H, E)
        n = len(E)
        A, B, _, _ = agg.coarse_operators(op.period, kept["x"], k, t, n)
        ev = np.sort(np.abs(np.linalg.eigvals(np.linalg.solve(B, A))))[::-1]
        mu = px.sum() / x.sum()
        gc = agg.coarse_defect(A, B, agg.restrict_to_hats(px / x.sum() - mu * x / x.sum(), k, t, n),
                               agg.coarse_dominant(A, B))
        y = px * (1 + agg.hat_expand(gc, k, t))
        y /= y.sum()
        print(f"{name}: coarse eigenvalues {ev[0]:.6f}, {ev[1]:.6f} (decay {1 - ev[1] / ev[0]:.2e} per period); one "
              f"coarse correction takes the L1 error from {np.abs(e).sum():.4f} to {np.abs(y - ps).sum():.4f}")
    # the same hats uniform in u times (1, T, T²), T the standardised Θ: a Galerkin correction on general functions
    k, t = agg.hat_weights(H, E)
    hats = [np.where(k == J, 1.0 - t, 0.0) + np.where(k + 1 == J, t, 0.0) for J in range(len(E))]
    th = g.mesh()[0]
    T = (th - th.mean()) / th.std()
    funcs = [h * T**j for h in hats for j in range(3)]
    A = np.zeros((len(funcs), len(funcs)))
    for J, f in enumerate(funcs):
        z = op.period(kept["x"] * f)
        A[:, J] = [np.sum(fi * z) for fi in funcs]
    B = np.array([[np.sum(fi * fj * kept["x"]) for fj in funcs] for fi in funcs])
    mu = px.sum() / x.sum()
    r_c = np.array([np.sum(fi * (px / x.sum() - mu * x / x.sum())) for fi in funcs])
    one = np.array([1.0 if j == 0 else 0.0 for _ in hats for j in range(3)])     # the hats sum to 1
    gc = agg.coarse_defect(A, B, r_c, agg.coarse_dominant(A, B), one)
    y = px * (1 + sum(c * f for c, f in zip(gc, funcs)))
    y /= y.sum()
    print(f"12 hats uniform in u times (1, T, T^2), T the standardised theta ({len(funcs)} functions): one coarse "
          f"correction takes the L1 error from {np.abs(e).sum():.4f} to {np.abs(y - ps).sum():.4f}")


BANDS = ((0, 4), (4, 5), (5, 10), (10, np.inf))


def bands(p, dirs):
    """Mass per band of u = 2δ(H − min H)/λ² (min H of the stationary choice's grid) of saved phase-0 PDFs."""
    from taichi_gear.model import potential
    g = stationary_choice(p).grid
    Hmin = agg.unperturbed_energy(g, p).min()
    rows = [("eps = 0 Boltzmann PDF (on the stationary choice's grid)", g.theta, g.phi, agg.boltzmann_start(g, p))]
    for d in dirs:
        with np.load(f"{d}/result.npz") as z:
            rows.append((d, z["theta"], z["phi"], z["pdf"]))
    print("| PDF | " + " | ".join(f"u in [{lo:g}, {hi:g})" for lo, hi in BANDS) + " |")
    print("|---|" + "---|" * len(BANDS))
    for name, th, ph, pdf in rows:
        T, F = np.meshgrid(th, ph, indexing="ij")
        u = 2.0 * p.delta * (0.5 * F**2 + potential(T, p) - Hmin) / p.lam**2
        w = np.clip(pdf, 0, None) / np.clip(pdf, 0, None).sum()
        print(f"| {name} | " + " | ".join(f"{w[(u >= lo) & (u < hi)].sum():.4f}" for lo, hi in BANDS) + " |")


if __name__ == "__main__":
    main()
