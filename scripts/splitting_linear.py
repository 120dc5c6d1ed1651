"""Route 4 of the stationary-solver issue, measured where it is exact: the splitting error of one PI step in a
linear region (contact, Θ > β), for the first-order splitting the PI step uses (exact flow, then the noise of the
step in Φ: y = F(y') + (0, ξ), eqs. (12)-(18)), for the symmetric (Strang) splitting, and for the exact Gaussian
transition density of the region (the full 2-D covariance of the noise over the step).

In contact the deviation z = (Θ − Θ*, Φ) of eq. (11) with ε = 0 obeys dz = M z dt + (0, λ dW),
M = [[0, 1], [−2κ, −δ]]. Its stationary covariance solves M Σ + Σ Mᵀ + diag(0, λ²) = 0. A scheme with the exact
flow R = exp(M Δt) and step noise covariance Q has the stationary covariance Σ_Δ of Σ_Δ = R Σ_Δ Rᵀ + Q (a discrete
Lyapunov equation):
  lie     Q = diag(0, λ²Δt)                  (the scheme of taichi_gear.density.pathint)
  strang  half the noise before and after the flow: at integer steps Σ = R(Σ + Q/2)Rᵀ + Q/2
  exact   Q = ∫₀^Δt e^(Ms) diag(0, λ²) e^(Mᵀs) ds (the exact transition density: no splitting error)
The printed relative errors of var Θ, var Φ and the L1 distance of the two Gaussian PDFs say how much a scheme
with exact transition densities could gain over the splittings in this region. The PI's measured L1 errors at
ε = 0 (0.009 to 0.016) are interpolation errors; compare them with the L1 column.

Command: python scripts/splitting_linear.py [--dts 0.01,0.05,0.1,0.25,0.5] [--delta 3e-4] [--kappa 110]
         [--lam 1e-5]   (instant; numpy and scipy only)
"""
from __future__ import annotations

import argparse

import numpy as np

SCHEMES = ("lie", "strang", "exact")


def drift_matrix(delta: float, kappa: float) -> np.ndarray:
    """M of the linearised contact dynamics dz = M z dt + (0, λ dW), z = (Θ − Θ*, Φ) (eq. (11), ε = 0)."""
    return np.array([[0.0, 1.0], [-2.0 * kappa, -delta]])


def continuous_cov(delta: float, kappa: float, lam: float) -> np.ndarray:
    """Stationary covariance of the continuous contact SDE: var Θ = λ²/(4δκ), var Φ = λ²/(2δ), cov 0."""
    from scipy.linalg import solve_continuous_lyapunov
    return solve_continuous_lyapunov(drift_matrix(delta, kappa), -np.diag([0.0, lam**2]))


def step_noise(scheme: str, delta: float, kappa: float, lam: float, dt: float) -> np.ndarray:
    """Noise covariance Q of one step of ``scheme`` (for 'strang' the full Q; the half steps are applied in
    ``scheme_cov``)."""
    if scheme in ("lie", "strang"):
        return np.diag([0.0, lam**2 * dt])
    if scheme == "exact":   # Van Loan: the block exponential gives ∫ e^(Ms) Q e^(Mᵀs) ds
        from scipy.linalg import expm
        M = drift_matrix(delta, kappa)
        C = np.zeros((4, 4))
        C[:2, :2], C[:2, 2:], C[2:, 2:] = -M, np.diag([0.0, lam**2]), M.T
        E = expm(C * dt)
        F = E[2:, 2:].T
        return F @ E[:2, 2:]
    raise ValueError(f"scheme {scheme!r}; allowed: {', '.join(SCHEMES)}")


def scheme_cov(scheme: str, delta: float, kappa: float, lam: float, dt: float) -> np.ndarray:
    """Stationary covariance of the discrete scheme (exact flow R = exp(M Δt) and the step noise of ``scheme``)."""
    from scipy.linalg import expm, solve_discrete_lyapunov
    R = expm(drift_matrix(delta, kappa) * dt)
    Q = step_noise(scheme, delta, kappa, lam, dt)
    if scheme == "strang":
        Q = R @ (Q / 2.0) @ R.T + Q / 2.0
    return solve_discrete_lyapunov(R, Q)


def gaussian_l1(S1: np.ndarray, S2: np.ndarray, n: int = 401) -> float:
    """∫|N(0, S1) − N(0, S2)| over the plane, by quadrature on ±8 standard deviations of S2 (whitened)."""
    L = np.linalg.cholesky(S2)
    A = np.linalg.solve(L, np.linalg.solve(L, S1).T).T      # S1 in S2's whitened frame
    x = np.linspace(-8.0, 8.0, n)
    X, Y = np.meshgrid(x, x, indexing="ij")
    Z = np.stack([X, Y], axis=-1)
    Ai = np.linalg.inv(A)
    p1 = np.exp(-0.5 * np.einsum("...i,ij,...j->...", Z, Ai, Z)) / (2 * np.pi * np.sqrt(np.linalg.det(A)))
    p2 = np.exp(-0.5 * (X**2 + Y**2)) / (2 * np.pi)
    h = x[1] - x[0]
    return float(np.abs(p1 - p2).sum() * h * h)


def table(dts, delta, kappa, lam):
    S = continuous_cov(delta, kappa, lam)
    rows = []
    for dt in dts:
        for sch in SCHEMES:
            Sd = scheme_cov(sch, delta, kappa, lam, dt)
            rows.append(dict(dt=dt, scheme=sch, var_theta=Sd[0, 0] / S[0, 0] - 1.0,
                             var_phi=Sd[1, 1] / S[1, 1] - 1.0,
                             corr=Sd[0, 1] / np.sqrt(Sd[0, 0] * Sd[1, 1]), l1=gaussian_l1(Sd, S)))
    return S, rows


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dts", default="0.01,0.05,0.1,0.25,0.5")
    ap.add_argument("--delta", type=float, default=3e-4)
    ap.add_argument("--kappa", type=float, default=110.0)
    ap.add_argument("--lam", type=float, default=1e-5)
    a = ap.parse_args(argv)
    S, rows = table([float(v) for v in a.dts.split(",")], a.delta, a.kappa, a.lam)
    print(f"contact region, delta {a.delta:g}, kappa {a.kappa:g}, lambda {a.lam:g}: continuous std theta "
          f"{np.sqrt(S[0, 0]):.3e}, std phi {np.sqrt(S[1, 1]):.3e}")
    print("| dt | scheme | var theta rel. error | var phi rel. error | corr(theta, phi) | L1 to the exact PDF |")
    print("|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['dt']:g} | {r['scheme']} | {r['var_theta']:+.2e} | {r['var_phi']:+.2e} | {r['corr']:+.1e} | "
              f"{r['l1']:.1e} |")
    return rows


if __name__ == "__main__":
    main()
