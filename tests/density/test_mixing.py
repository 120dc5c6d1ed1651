"""The second eigenvalue of the one-period PI operator and the mixing time (density.mixing).

Checked against numpy.linalg.eigvals of the dense period matrix (P applied to every unit vector by the Taichi
kernels) on a small Table 1 box, and against the Ornstein–Uhlenbeck spectrum of a box inside the upper contact,
where B(Θ) = Θ − β is linear: |μ₂/μ₁| = exp(−δ/2), arg μ₂ = ±(ω_d mod 2π), ω_d = sqrt(2κ − δ²/4)."""
import json
import math

import numpy as np
import pytest


def _dense_period(op):
    from taichi_gear.density.stationary import solver_periods
    one = solver_periods(op)[0]
    n = op.grid.n_theta * op.grid.n_phi
    M = np.empty((n, n))
    for i in range(n):
        e = np.zeros(n)
        e[i] = 1.0
        M[:, i] = one(e.reshape(op.grid.shape)).ravel()
    ev = np.linalg.eigvals(M)
    return ev[np.argsort(-np.abs(ev))]


@pytest.fixture(scope="module")
def small(ti_cpu):
    """Table 1 on the small contact box of tests/density/test_direct.py, 24x16, Δt 0.25 (384 unknowns), with its
    dense spectrum and the direct route's fixed point."""
    from taichi_gear.density.pathint import PIOperator
    from taichi_gear.density.stationary import solve_pi_stationary
    from taichi_gear.grid import Grid
    from taichi_gear.params import preset
    g = Grid(theta_min=3e-4, theta_max=8e-4, n_theta=24, phi_min=-2.5e-3, phi_max=2.5e-3, n_phi=16)
    op = PIOperator(preset("table1"), g, 0.25, "bspline", "exact")
    return op, _dense_period(op), solve_pi_stationary(op, method="direct")


@pytest.mark.parametrize("deflate", [True, False])
def test_mu2_is_that_of_the_dense_period_matrix(small, deflate):
    from taichi_gear.density.mixing import second_eigenvalue
    op, ev, r = small
    m = second_eigenvalue(op, r.pdf if deflate else None)
    assert m.converged and m.status == "ok"
    assert abs(m.mu1 - ev[0]) < 1e-12
    assert abs(abs(m.mu2) - abs(ev[1])) < 1e-12             # measured 1e-15
    assert m.residual < 1e-10
    exact = -1 / math.log(abs(ev[1]) / abs(ev[0]))
    assert m.mixing_periods == pytest.approx(exact, rel=1e-10)
    assert np.allclose(np.abs(m.eigenvalues[:4]), np.abs(ev[:4]), atol=1e-10)
    if deflate:
        assert m.p_residual < 1e-12
    json.dumps(m.to_dict(), allow_nan=False)


def test_linear_oscillator_limit_is_the_ou_spectrum(ti_cpu):
    """A box inside the upper contact (the dynamics there are exactly linear): 100x damping and noise (δ 3e-2,
    λ 1e-3) and ε 1e-3, ±6σ around the contact equilibrium. The grid's numerical diffusion damps μ₂ below
    exp(−δ/2): measured 4e-4 at 24x16, 1.7e-6 at 32², 5e-8 at 48² (the B-spline error falls fast with h)."""
    from taichi_gear.density.mixing import second_eigenvalue
    from taichi_gear.density.pathint import PIOperator
    from taichi_gear.density.stationary import solve_pi_stationary
    from taichi_gear.grid import Grid
    from taichi_gear.params import GearParams
    p = GearParams(delta=3e-2, lam=1e-3, eps=1e-3)
    c, st, sp = p.beta + p.contact_offset, p.sigma_theta, p.sigma_phi
    errs = []
    for n in (32, 48):
        g = Grid(theta_min=c - 6 * st, theta_max=c + 6 * st, n_theta=n, phi_min=-6 * sp, phi_max=6 * sp, n_phi=n)
        assert g.theta_min > p.beta                      # B(Θ) = Θ − β on the whole box
        op = PIOperator(p, g, 0.25, "bspline", "exact")
        r = solve_pi_stationary(op, tol=1e-11)
        m = second_eigenvalue(op, r.pdf)
        assert m.converged
        ratio = abs(m.mu2) / abs(m.mu1)
        errs.append(abs(ratio - math.exp(-p.delta / 2)))
        wd = math.sqrt(2 * p.kappa - p.delta ** 2 / 4)
        assert abs(abs(np.angle(m.mu2)) - (wd % (2 * math.pi))) < 1e-5
        assert abs(m.eigenvalues[3]) == pytest.approx(math.exp(-p.delta), abs=1e-4)   # n₁ + n₂ = 2
    assert errs[1] < errs[0] and errs[1] < 1e-6
    assert m.mixing_periods == pytest.approx(2 / p.delta, rel=1e-4)


@pytest.mark.slow
def test_mu2_of_a_nonlinear_forced_box_is_the_dense_one(ti_cpu):
    """Table 1 with λ 1e-4 on the automatic box coarsened 4x (87x36): impacts, free play and a spectrum with many
    eigenvalues near 1 (|μ₂| 0.99983, τ 1444 periods); ARPACK's default settings against dense eigvals (45 s on
    2 shared cores)."""
    from taichi_gear.density.autogrid import stationary_choice
    from taichi_gear.density.mixing import second_eigenvalue
    from taichi_gear.density.pathint import PIOperator
    from taichi_gear.density.stationary import solve_pi_stationary
    from taichi_gear.grid import Grid
    from taichi_gear.params import preset
    p = preset("table1").replace(lam=1e-4)
    ch = stationary_choice(p)
    g0 = ch.grid
    g = Grid(theta_min=g0.theta_min, theta_max=g0.theta_max, n_theta=g0.n_theta // 4, phi_min=g0.phi_min,
             phi_max=g0.phi_max, n_phi=g0.n_phi // 4)
    op = PIOperator(p, g, ch.dt, "bspline", "exact")
    m = second_eigenvalue(op, solve_pi_stationary(op, tol=1e-11).pdf)
    ev = _dense_period(op)
    assert m.converged and abs(abs(m.mu2) - abs(ev[1])) < 1e-7
    assert m.mixing_periods == pytest.approx(-1 / math.log(abs(ev[1]) / abs(ev[0])), rel=1e-3)


def test_refusals(small):
    from taichi_gear.density.mixing import mixing_periods, second_eigenvalue
    op, _, r = small
    with pytest.raises(ValueError, match="shape"):
        second_eigenvalue(op, r.pdf[:, :-1])
    with pytest.raises(ValueError, match="k"):
        second_eigenvalue(op, r.pdf, k=1)
    with pytest.raises(ValueError, match="positive mass"):
        second_eigenvalue(op, -r.pdf)
    assert mixing_periods(1.0, None) == math.inf and mixing_periods(1.0, 1.0) == math.inf
    assert mixing_periods(1.0, 0.0) == 0.0
    assert mixing_periods(1.0, math.exp(-0.5)) == pytest.approx(2.0)


def test_a_short_arnoldi_that_does_not_converge_says_so(small):
    from taichi_gear.density.mixing import second_eigenvalue
    op, _, r = small
    with pytest.warns(RuntimeWarning, match="did not converge"):
        m = second_eigenvalue(op, r.pdf, ncv=9, tol=1e-14, maxiter=1)
    assert not m.converged and m.status == "warning"
