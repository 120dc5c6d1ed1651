"""Analytic and independent reference cases for the tests (scipy's fun_X / sol_X style).

Flow-map cases (this file is shared: other areas append their cases below, in their own section):

* ``sol_expm``: exact solution of one region's linear ODE *without* crossing, from the matrix
  exponential of the augmented 5x5 system z = (Θ, Φ, 1, cos 2πt, sin 2πt), z' = M z
  (scipy.linalg.expm; independent of the closed forms in taichi_gear.reference.flow).
* ``sol_free_unforced``: free flight for ε = 0 in elementary form.
* ``sol_ivp``: scipy solve_ivp (DOP853) of eq. (11) without noise, restarted at every crossing of
  Θ = ±β found by its event location; returns the end state and the crossing times.
* ``FLOW_STARTS``: start states in free play, in contact, on the boundaries, with several crossings.
"""
from __future__ import annotations

import math

import numpy as np
from scipy.integrate import solve_ivp
from scipy.linalg import expm

# ---------------------------------------------------------------------------------------------
# flow map
# ---------------------------------------------------------------------------------------------
TWO_PI = 2.0 * math.pi

# (name, Θ0, Φ0): Table-1 scales, β = 6e-4, contact speeds ~ 1e-3
FLOW_STARTS = [
    ("free_centre_slow", 0.0, 1e-3),
    ("free_to_upper", 5e-4, 2e-3),
    ("upper_to_free", 7e-4, -2e-3),
    ("lower_to_free", -7e-4, 1e-3),
    ("free_to_lower", -5e-4, -3e-3),
    ("upper_at_rest", 6.5e-4, 0.0),
    ("on_upper_boundary_in", 6e-4, 1e-3),
    ("on_lower_boundary_in", -6e-4, -1e-3),
    ("origin_at_rest", 0.0, 0.0),
    ("deep_upper", 1e-3, 0.0),
    ("fast_free", 0.0, 8e-3),
]


def region_matrix(region: int, p):
    """5x5 generator M of z = (Θ, Φ, 1, cos 2πt, sin 2πt) in one region (UPPER 1, FREE 0, LOWER −1)."""
    k = 2.0 * p.kappa if region != 0 else 0.0
    f = 4.0 * math.pi * p.delta + (2.0 * p.kappa * p.beta * region if region != 0 else 0.0)
    M = np.zeros((5, 5))
    M[0, 1] = 1.0
    M[1, 0] = -k
    M[1, 1] = -p.delta
    M[1, 2] = f
    M[1, 3] = p.eps
    M[3, 4] = -TWO_PI
    M[4, 3] = TWO_PI
    return M


def sol_expm(theta, phi, t0, dt, region: int, p):
    """End state of the region's linear ODE over dt (no switching), by expm of the augmented system."""
    z0 = np.array([theta, phi, 1.0, math.cos(TWO_PI * t0), math.sin(TWO_PI * t0)])
    z = expm(region_matrix(region, p) * dt) @ z0
    return z[0], z[1]


def sol_free_unforced(theta, phi, dt, p):
    """Free flight for ε = 0: Φ → 4π at rate δ; Θ integrates Φ (elementary form, δ = 0 allowed).

    Evaluated with mpmath at 40 digits: in double precision 4πt − 4π(1 − e^{−δt})/δ cancels.
    """
    import mpmath as mp

    with mp.workdps(40):
        d, t = mp.mpf(p.delta), mp.mpf(dt)
        g = -mp.expm1(-d * t) / d if p.delta > 0 else t      # (1 − e^{−δt})/δ
        ph = 4 * mp.pi + (mp.mpf(phi) - 4 * mp.pi) * mp.exp(-d * t)
        th = mp.mpf(theta) + 4 * mp.pi * t + (mp.mpf(phi) - 4 * mp.pi) * g
        return float(th), float(ph)


def _rhs_region(region, p):
    b = p.beta

    def f(t, y):
        B = (y[0] - b) if region == 1 else ((y[0] + b) if region == -1 else 0.0)
        k = p.kappa * (1.0 + p.kappa_amp * math.cos(TWO_PI * t + p.kappa_phase))     # k(t); κ when a = 0
        return [y[1], 4 * math.pi * p.delta - p.delta * y[1] - 2 * k * B + p.eps * math.cos(TWO_PI * t)]
    return f


def sol_ivp(theta, phi, t0, dt, p, rtol=1e-12, atol=1e-15, dense=False):
    """scipy DOP853 with terminal events at Θ = ±β, restarted at each crossing (eq. 11, no noise; with the
    time-varying stiffness k(t) = κ(1 + a cos(2πt + ψ)) of ``p``).

    The start region on a boundary follows the direction of motion (as the package's rule).
    Returns (theta, phi, crossing_times, pieces): ``pieces`` is a list of (t_a, t_b, region,
    dense OdeSolution or None) covering the step in integration order.
    """
    b = p.beta
    sgn = 1.0 if dt > 0 else -1.0

    def reg_of(th, ph):
        if th > b or (th == b and ph * sgn > 0):
            return 1
        if th < -b or (th == -b and ph * sgn < 0):
            return -1
        return 0

    t, t1 = float(t0), float(t0) + float(dt)
    y = np.array([theta, phi], dtype=float)
    r = reg_of(theta, phi)
    times, pieces = [], []
    while (t1 - t) * sgn > 0:
        evs, bnds = [], []
        # event directions refer to the integration order (scipy), not to t
        if r in (0, 1):
            e1 = lambda tt, yy: yy[0] - b  # noqa: E731
            e1.terminal = True
            e1.direction = -1.0 if r == 1 else 1.0
            evs.append(e1)
            bnds.append(b)
        if r in (0, -1):
            e2 = lambda tt, yy: yy[0] + b  # noqa: E731
            e2.terminal = True
            e2.direction = 1.0 if r == -1 else -1.0
            evs.append(e2)
            bnds.append(-b)
        sol = solve_ivp(_rhs_region(r, p), (t, t1), y, method="DOP853", rtol=rtol, atol=atol, events=evs,
                        dense_output=dense)
        if sol.status == 1:
            hits = [(te[0], ye[0], k) for k, (te, ye) in enumerate(zip(sol.t_events, sol.y_events)) if len(te)]
            te, ye, k = min(hits, key=lambda h: (h[0] - t) * sgn)
            if abs(te - t) <= 1e-15:
                raise RuntimeError("sol_ivp: event at the start of a segment")
            bnd = bnds[k]
            pieces.append((t, te, r, sol.sol))
            y = np.array([bnd, ye[1]])
            times.append(te)
            r = 0 if r != 0 else (1 if bnd > 0 else -1)
            t = te
        elif sol.status == 0:
            pieces.append((t, t1, r, sol.sol))
            t, y = t1, sol.y[:, -1]
        else:
            raise RuntimeError(f"sol_ivp failed: {sol.message}")
    return y[0], y[1], times, pieces


# ---------------------------------------------------------------------------------------------
# tangent system (Floquet multipliers of periodic orbits)
# ---------------------------------------------------------------------------------------------
def _rhs_tangent(region, p):
    """Eq. (10) with its variational equations: y = (Θ, Φ, J11, J21, J12, J22), J' = A J, A = ∂g/∂(Θ, Φ)."""
    b = p.beta
    k = 2.0 * p.kappa if region != 0 else 0.0

    def f(t, y):
        B = (y[0] - b) if region == 1 else ((y[0] + b) if region == -1 else 0.0)
        return [y[1], 4 * math.pi * p.delta - p.delta * y[1] - 2 * p.kappa * B + p.eps * math.cos(TWO_PI * t),
                y[3], -k * y[2] - p.delta * y[3], y[5], -k * y[4] - p.delta * y[5]]
    return f


def sol_ivp_tangent(theta, phi, t0, dt, p, rtol=1e-12, atol=1e-16):
    """State and monodromy (Jacobian of the time-dt flow) by DOP853 of the tangent system, restarted at Θ = ±β.

    Independent of the package: the variational equations are integrated region by region; at a crossing the
    state and J are carried over unchanged. That is right because the vector field is continuous across the
    switching lines (B is continuous), so the saltation matrix is the identity. Returns (theta, phi, J (2, 2),
    number of crossings).
    """
    b = p.beta

    def reg_of(th, ph):
        if th > b or (th == b and ph > 0):
            return 1
        if th < -b or (th == -b and ph < 0):
            return -1
        return 0

    t, t1 = float(t0), float(t0) + float(dt)
    y = np.array([theta, phi, 1.0, 0.0, 0.0, 1.0])
    r = reg_of(theta, phi)
    n_cross = 0
    while t1 - t > 0:
        evs, bnds = [], []
        if r in (0, 1):
            e1 = lambda tt, yy: yy[0] - b  # noqa: E731
            e1.terminal, e1.direction = True, (-1.0 if r == 1 else 1.0)
            evs.append(e1)
            bnds.append(b)
        if r in (0, -1):
            e2 = lambda tt, yy: yy[0] + b  # noqa: E731
            e2.terminal, e2.direction = True, (1.0 if r == -1 else -1.0)
            evs.append(e2)
            bnds.append(-b)
        # Θ, Φ ~ 1e-3 while J ~ 1: absolute tolerances per component
        sol = solve_ivp(_rhs_tangent(r, p), (t, t1), y, method="DOP853", rtol=rtol,
                        atol=[atol, atol, 1e-13, 1e-13, 1e-13, 1e-13], events=evs)
        if sol.status == 1:
            hits = [(te[0], ye[0], k) for k, (te, ye) in enumerate(zip(sol.t_events, sol.y_events)) if len(te)]
            te, ye, k = min(hits, key=lambda h: h[0])
            if te - t <= 1e-15:
                raise RuntimeError("sol_ivp_tangent: event at the start of a segment")
            y = np.array(ye)
            y[0] = bnds[k]
            r = 0 if r != 0 else (1 if bnds[k] > 0 else -1)
            t = te
            n_cross += 1
        elif sol.status == 0:
            t, y = t1, sol.y[:, -1]
        else:
            raise RuntimeError(f"sol_ivp_tangent failed: {sol.message}")
    J = np.array([[y[2], y[4]], [y[3], y[5]]])
    return y[0], y[1], J, n_cross


# ---------------------------------------------------------------------------------------------
# scripts
# ---------------------------------------------------------------------------------------------
def load_script(name: str):
    """The module ``scripts/<name>.py`` (scripts are not a package), imported from its file and registered in
    ``sys.modules`` (its dataclasses and pickled functions look their module up there)."""
    import importlib.util
    import sys
    from pathlib import Path
    path = Path(__file__).resolve().parents[1] / "scripts" / f"{name}.py"
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod


# ---------------------------------------------------------------------------------------------
# permanent contact: the exact periodic Gaussian (linear.periodic_gaussian)
# ---------------------------------------------------------------------------------------------
def gauss_on(g, m, C):
    """The Gaussian N(m, C) (m (2,), C (2, 2) in (Θ, Φ)) at the nodes of the grid ``g``, normalised on it."""
    d = np.stack(np.meshgrid(g.theta, g.phi, indexing="ij"), -1) - m
    q = np.exp(-0.5 * np.einsum("...i,ij,...j", d, np.linalg.inv(C), d))
    return q / (q.sum() * g.cell_area)


def contact_grid(pg, shape, sigmas=8.0):
    """A grid holding every phase of the periodic Gaussian ``pg`` to ``sigmas`` standard deviations."""
    from taichi_gear.grid import Grid
    lo = (pg.mean[:, 0] - sigmas * np.sqrt(pg.cov[:, 0, 0])).min()
    hi = (pg.mean[:, 0] + sigmas * np.sqrt(pg.cov[:, 0, 0])).max()
    pm = (np.abs(pg.mean[:, 1]) + sigmas * np.sqrt(pg.cov[:, 1, 1])).max()
    return Grid(theta_min=lo, theta_max=hi, n_theta=shape[0], phi_min=-pm, phi_max=pm, n_phi=shape[1])


# ---------------------------------------------------------------------------------------------
# ε = 0: the exact region masses of the Boltzmann stationary PDF, in closed form
# ---------------------------------------------------------------------------------------------
def stationary_masses_eps0(p) -> dict:
    """P(Θ < −β), P(|Θ| <= β), P(Θ > β) of the exact ε = 0 stationary PDF p ∝ exp(−a(Φ²/2 + V(Θ))), a = 2δ/λ²,
    V = κB(Θ)² − cΘ, c = 4πδ (B of eq. (3)): the Θ-marginal exp(−aV) integrated region by region in closed form
    (error functions in contact, exponentials in the free play), every weight scaled by exp(−acβ) against overflow.
    Independent of ``model.exact_stationary_pdf`` and of any grid. Returns {'lower', 'free', 'upper'}."""
    from scipy.special import erfc
    a, c, k, b = 2.0 * p.delta / p.lam**2, 4.0 * math.pi * p.delta, p.kappa, p.beta
    s = 0.5 * math.sqrt(math.pi / (a * k))           # half the Gaussian integral of exp(−aκu²)
    z = c / (2.0 * k) * math.sqrt(a * k)             # the contact equilibrium offset c/2κ in standard deviations
    g = math.exp(a * c * c / (4.0 * k))
    upper = g * s * erfc(-z)
    free = -math.expm1(-2.0 * a * c * b) / (a * c)
    lower = math.exp(-2.0 * a * c * b) * g * s * erfc(z)
    tot = upper + free + lower
    return dict(lower=float(lower / tot), free=float(free / tot), upper=float(upper / tot))


# ---- the exact ε = 0 Θ marginal and the grid bound of a Rice rate on it (tests/analysis/test_rice.py, test_fatigue.py)
def exact_theta_marginal(p):
    """(p_Θ, w, p''/p, z) of the exact ε = 0 PDF p ∝ exp(−(2δ/λ²)(Φ²/2 + V(Θ))): p_Θ(x) = w(x)/z with the
    unnormalised weight w (relative to the contact equilibrium) normalised by quadrature on the three regions, and
    the curvature p''/p = (aV')² − aV'' (a = 2δ/λ²)."""
    from scipy.integrate import quad
    from taichi_gear.model import potential
    a = 2 * p.delta / p.lam**2
    v0 = float(potential(np.array([p.beta + p.contact_offset]), p)[0])

    def w(x):
        return math.exp(-a * (float(potential(np.array([x]), p)[0]) - v0))
    b, far = p.beta, 40 * p.sigma_theta
    z = sum(quad(w, lo, hi, limit=200, epsabs=0)[0] for lo, hi in [(-b - far, -b), (-b, b), (b, b + far)])

    def curvature(x):
        v1 = 2 * p.kappa * max(abs(x) - b, 0.0) * math.copysign(1.0, x) - 4 * math.pi * p.delta
        return (a * v1) ** 2 - a * (2 * p.kappa if abs(x) > b else 0.0)
    return (lambda x: w(x) / z), w, curvature, z


def rice_rate_tolerance(g, x, w, curvature, sigma_phi, safety=1.5, samples=201):
    """Relative error bound of a grid's Rice rate at the Θ level x: linear interpolation in Θ, hθ²/8 · max over the
    cell of |p''|, and the midpoint rule of ∫ max(Φ, 0) N(0, σΦ²) dΦ with the kink on a cell edge, (hΦ/σΦ)²/24;
    times ``safety`` for the next terms."""
    h, th = g.dtheta, g.theta
    i = int(np.clip(np.floor((x - th[0]) / h), 0, th.size - 2))
    ys = np.linspace(th[i], th[i + 1], samples)
    interp = h * h / 8 * max(abs(curvature(y)) * w(y) for y in ys) / w(x)
    return safety * (interp + (g.dphi / sigma_phi) ** 2 / 24)
