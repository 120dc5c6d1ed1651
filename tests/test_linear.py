"""Time-varying mesh stiffness in permanent contact (``linear``): step maps against expm and DOP853,
the integrator's order, Floquet multipliers against DOP853 inside and outside the Mathieu tongues, Liouville, the
periodic Gaussian against the a = 0 closed form, against an independent stochastic-Heun discretisation (its exact
covariance recursion and a 2e5-path Monte Carlo), and the stability chart against perturbation theory."""
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.linalg import expm, solve_discrete_lyapunov

from taichi_gear import linear as st
from taichi_gear.params import GearParams, ParamError

TWO_PI = 2.0 * math.pi
P = GearParams()                                           # Table 1
P_FAST = GearParams(delta=3e-2, lam=1e-3, eps=5e-2)       # 100x damping: C relaxes in ~33 periods; ε response ~1σ
KAPPA_T1 = math.pi ** 2 / 2                                # 2κ = π²: centre of the first tongue
KAPPA_T2 = 2 * math.pi ** 2 * 1.015                        # inside the second tongue (2κ ≈ (2π)², shifted by O(a²))


def rel(x, ref):
    return float(np.max(np.abs(np.asarray(x) - ref)) / np.max(np.abs(ref)))


def A_of(t, p, a, psi):
    return np.array([[0.0, 1.0], [-2.0 * p.kappa * (1.0 + a * math.cos(TWO_PI * t + psi)), -p.delta]])


def b_of(t, p):
    return np.array([0.0, 4.0 * math.pi * p.delta + p.eps * math.cos(TWO_PI * t)])


def ivp_step(p, a, psi, t0, t1, rtol=1e-13):
    """DOP853 of the fundamental matrix and the forced response (6-dim) over [t0, t1]: (E, c)."""
    def f(t, y):
        A = A_of(t, p, a, psi)
        F = y[:4].reshape(2, 2)
        return np.concatenate([(A @ F).ravel(), A @ y[4:] + b_of(t, p)])
    y0 = np.array([1.0, 0.0, 0.0, 1.0, 0.0, 0.0])
    atol = np.array([1e-16] * 4 + [1e-20, 1e-18])          # c ~ (1e-7, 1e-5) for Table 1 over one step
    s = solve_ivp(f, (t0, t1), y0, method="DOP853", rtol=rtol, atol=atol)
    assert s.success
    return s.y[:4, -1].reshape(2, 2), s.y[4:, -1]


def ivp_multipliers(p, a, psi, rtol=1e-12):
    """Floquet multipliers of u'' + δu' + 2κ(1 + a cos(2πt + ψ))u = 0 by DOP853 of the fundamental matrix."""
    def f(t, y):
        return (A_of(t, p, a, psi) @ y.reshape(2, 2)).ravel()
    s = solve_ivp(f, (0.0, 1.0), np.array([1.0, 0.0, 0.0, 1.0]), method="DOP853", rtol=rtol, atol=1e-14)
    assert s.success
    return np.linalg.eigvals(s.y[:, -1].reshape(2, 2))


def match_err(mu, ref):
    """Largest distance from a multiplier to its nearest reference multiplier (and back)."""
    d = np.abs(np.asarray(mu)[:, None] - np.asarray(ref)[None, :])
    return float(max(d.min(axis=1).max(), d.min(axis=0).max()))


# ---------------------------------------------------------------------------------------------
# step maps
# ---------------------------------------------------------------------------------------------
def test_step_maps_a0_unforced_equal_expm():
    """a = 0, ε = 0: E_k, c_k = blocks of expm of the 3x3 augmented (u, v, 1) generator, any ψ, both regions."""
    p = P.replace(eps=0.0)
    K = 64
    G = np.zeros((3, 3))
    G[0, 1], G[1, 0], G[1, 1], G[1, 2] = 1.0, -2.0 * p.kappa, -p.delta, 4.0 * math.pi * p.delta
    X = expm(G / K)
    for region in ("upper", "lower"):
        E, c = st.step_maps(p, 0.0, 0.7, K, region)
        assert E.shape == (K, 2, 2) and c.shape == (K, 2)
        assert rel(E, X[:2, :2]) < 1e-12
        assert rel(c[:, 0], X[0, 2]) < 1e-12 and rel(c[:, 1], X[1, 2]) < 1e-12


def test_step_maps_a0_forced_equal_expm_and_dop853():
    """a = 0, ε > 0: against expm of the 5x5 (u, v, 1, cos 2πt, sin 2πt) generator at every phase, and DOP853."""
    p, K = P, 64
    E, c = st.step_maps(p, 0.0, 0.0, K)
    G = np.zeros((5, 5))
    G[0, 1], G[1, 0], G[1, 1], G[1, 2], G[1, 3] = 1.0, -2.0 * p.kappa, -p.delta, 4.0 * math.pi * p.delta, p.eps
    G[3, 4], G[4, 3] = -TWO_PI, TWO_PI
    X = expm(G / K)
    cx = np.array([X[:2, 2] + X[:2, 3] * math.cos(TWO_PI * k / K) + X[:2, 4] * math.sin(TWO_PI * k / K)
                   for k in range(K)])
    assert rel(E, X[:2, :2]) < 1e-12
    assert rel(c[:, 0], cx[:, 0]) < 1e-12 and rel(c[:, 1], cx[:, 1]) < 1e-12
    for k in (0, 17, 40, 63):
        Ei, ci = ivp_step(p, 0.0, 0.0, k / K, (k + 1) / K)
        assert rel(E[k], Ei) < 1e-12
        assert abs(c[k, 0] - ci[0]) < 1e-11 * abs(cx[:, 0]).max() and abs(c[k, 1] - ci[1]) < 1e-11 * abs(cx[:, 1]).max()


def test_step_maps_modulated_equal_dop853():
    """a = 0.3, ψ = 1.1: the time-varying step maps against DOP853 (rtol 1e-13) of the 6-dim system."""
    p, a, psi, K = P, 0.3, 1.1, 16
    E, c = st.step_maps(p, a, psi, K)
    for k in (0, 5, 11, 15):
        Ei, ci = ivp_step(p, a, psi, k / K, (k + 1) / K)
        assert rel(E[k], Ei) < 1e-11
        assert rel(c[k, 0], ci[0]) < 1e-10 and rel(c[k, 1], ci[1]) < 1e-10


def test_step_noise_a0_equal_van_loan_expm():
    """a = 0: Q_k = Van Loan's expm([[−A, GGᵀ], [0, Aᵀ]] Δt) formula, element by element (Q_uu ~ λ²Δt³/3)."""
    p, K = P, 64
    Q = st.step_noise(p, 0.0, 0.3, K)
    A = A_of(0.0, p, 0.0, 0.0)
    Z = np.zeros((4, 4))
    Z[:2, :2], Z[:2, 2:], Z[2:, 2:] = -A, np.diag([0.0, p.lam ** 2]), A.T
    F = expm(Z / K)
    Qx = F[2:, 2:].T @ F[:2, 2:]
    assert np.max(np.abs(Q - Qx) / np.abs(Qx)) < 1e-11
    assert np.allclose(Q, np.swapaxes(Q, 1, 2), rtol=0, atol=0)


def test_gauss_order_is_eight(monkeypatch):
    """Error of the one-period monodromy (K = 1) with n substeps against the default: log-log slope ≈ 8."""
    p, a = P, 0.3
    ref = st.monodromy(p, a, 0.0, K=1).M
    w = math.sqrt(2 * p.kappa * (1 + a)) + p.delta + TWO_PI
    ns = np.array([8, 12, 16, 24])
    errs = []
    for n in ns:
        monkeypatch.setattr(st, "GAUSS_OMEGA_H", w / n * (1 + 1e-9))
        errs.append(rel(st.monodromy(p, a, 0.0, K=1).M, ref))
    slope = np.polyfit(np.log(ns), np.log(errs), 1)[0]
    assert -9.0 < slope < -7.0, (errs, slope)


# ---------------------------------------------------------------------------------------------
# monodromy, Floquet multipliers
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("kappa, a, psi, stable", [(KAPPA_T1, 0.3, 0.0, False), (KAPPA_T2, 0.3, 0.9, False),
                                                   (10.0, 0.3, 0.0, True), (110.0, 0.3, 0.7, True)])
def test_multipliers_equal_dop853_floquet(kappa, a, psi, stable):
    """Inside the first and second Mathieu tongues and outside them (Table 1 δ): multipliers to 1e-8, the flag."""
    p = P.replace(kappa=kappa)
    mo = st.monodromy(p, a, psi)
    ref = ivp_multipliers(p, a, psi)
    assert match_err(mo.multipliers, ref) < 1e-8
    assert mo.stable == stable == bool(np.abs(ref).max() < 1.0)
    assert (mo.status == "unstable") == (not stable)


def test_fixed_point_is_periodic_under_dop853():
    """The periodic orbit's phase-0 point returns after one period under DOP853 of the forced ODE (a = 0.3)."""
    p, a, psi = P_FAST, 0.3, 0.4
    mo = st.monodromy(p, a, psi)
    assert mo.status == "ok" and mo.in_region

    def f(t, y):
        return A_of(t, p, a, psi) @ y + b_of(t, p)
    z0 = mo.fixed_point
    s = solve_ivp(f, (0.0, 1.0), z0, method="DOP853", rtol=1e-12, atol=[1e-17, 1e-15], dense_output=True)
    assert np.all(np.abs(s.y[:, -1] - z0) < 1e-9 * np.abs(mo.orbit - [p.beta, 0]).max(axis=0))
    # and passes through the orbit's phases k/K (Θ = u + β)
    zk = s.sol(np.arange(mo.K) / mo.K).T + [p.beta, 0.0]
    assert rel(zk[:, 0], mo.orbit[:, 0]) < 1e-9 and rel(zk[:, 1], mo.orbit[:, 1]) < 1e-9
    assert mo.orbit_residual < 1e-12 * np.abs(z0).max()


@pytest.mark.parametrize("p, a, psi", [(P, 0.3, 0.0), (P_FAST, 0.6, 2.0), (P.replace(kappa=KAPPA_T1), 0.3, 0.0),
                                       (P.replace(delta=0.0), 0.9, 1.0)])
def test_liouville_det_M(p, a, psi):
    """det M = exp(−δ): the trace of A(t) is −δ whatever k(t)."""
    mo = st.monodromy(p, a, psi)
    assert mo.det_error < 1e-12
    assert abs(np.prod(mo.multipliers) - math.exp(-p.delta)) < 1e-12


def test_multipliers_do_not_depend_on_psi():
    mus = [st.monodromy(P, 0.3, psi).multipliers for psi in (0.0, 1.0, 2.5, -4.0)]
    for mu in mus[1:]:
        assert match_err(mu, mus[0]) < 1e-12


def test_a0_orbit_is_the_harmonic_response():
    """a = 0: u(t) = 2πδ/κ + Re[ε e^{2πit} / (2κ − 4π² + 2πiδ)] (upper Θ = u + β, lower Θ = u − β)."""
    for p in (P, P_FAST):
        mo = st.monodromy(p, 0.0, 0.0)
        t = np.arange(mo.K) / mo.K
        Z = p.eps * np.exp(1j * TWO_PI * t) / (2 * p.kappa - TWO_PI ** 2 + 1j * TWO_PI * p.delta)
        u = 2 * math.pi * p.delta / p.kappa + Z.real
        v = (1j * TWO_PI * Z).real
        assert rel(mo.orbit[:, 0] - p.beta, u) < 1e-12 and rel(mo.orbit[:, 1], v) < 1e-12
        lo = st.monodromy(p, 0.0, 0.0, region="lower")
        assert np.allclose(lo.orbit[:, 0], mo.orbit[:, 0] - 2 * p.beta, rtol=0, atol=1e-15)
        # the mean torque pushes to the upper side: the lower-contact orbit lies in free play
        assert lo.status == "outside" and not lo.in_region and mo.in_region


# ---------------------------------------------------------------------------------------------
# periodic Gaussian
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("p", [P.replace(eps=0.0), P_FAST.replace(eps=0.0)])
def test_periodic_gaussian_a0_analytic(p):
    """a = 0, ε = 0: mean Θ = β + 2πδ/κ, Φ = 0; var Θ = λ²/(4δκ), var Φ = λ²/(2δ), uncorrelated, at every phase."""
    g = st.periodic_gaussian(p, 0.0, 0.5)
    su2, sv2 = p.lam ** 2 / (4 * p.delta * p.kappa), p.lam ** 2 / (2 * p.delta)
    assert math.isclose(su2, p.sigma_theta ** 2, rel_tol=1e-14) and math.isclose(sv2, p.sigma_phi ** 2, rel_tol=1e-14)
    assert np.max(np.abs(g.mean[:, 0] - (p.beta + 2 * math.pi * p.delta / p.kappa))) < 1e-12 * p.beta
    assert np.max(np.abs(g.mean[:, 1])) < 1e-12 * math.sqrt(sv2)
    # C = Σ M^j Q M^jᵀ amplifies relative errors of M (~1e-14 here) by 1/(1 − ρ²) ≈ 1/δ = 3.3e3 (Table 1);
    # measured 2.9e-11 (Table 1) and 2.2e-13 (δ = 3e-2)
    tol = 1e-13 * g.lyapunov_cond
    assert np.max(np.abs(g.cov[:, 0, 0] / su2 - 1)) < tol
    assert np.max(np.abs(g.cov[:, 1, 1] / sv2 - 1)) < tol
    assert np.max(np.abs(g.cov[:, 0, 1])) < tol * math.sqrt(su2 * sv2)


@pytest.mark.parametrize("p, a, psi", [(P, 0.3, 0.0), (P_FAST, 0.3, 0.4), (P_FAST.replace(kappa=30.0), 0.8, 2.0)])
def test_periodic_gaussian_is_periodic(p, a, psi):
    """C_0 propagated through one period (E_k C E_kᵀ + Q_k) returns to C_0 (1e-12 relative); mean orbit likewise."""
    g = st.periodic_gaussian(p, a, psi)
    assert g.monodromy.stable and np.all(np.isfinite(g.cov))       # (the last case's mean orbit enters free play)
    assert g.periodic_error < 1e-12
    E, c = st.step_maps(p, a, psi, g.K)
    Q = st.step_noise(p, a, psi, g.K)
    C, z = g.cov[0], g.mean[0] - [p.beta, 0.0]
    for k in range(g.K):
        C, z = E[k] @ C @ E[k].T + Q[k], E[k] @ z + c[k]
    assert np.linalg.norm(C - g.cov[0]) < 1e-12 * np.linalg.norm(g.cov[0])
    assert np.all(np.abs(z - (g.mean[0] - [p.beta, 0.0])) < 1e-12 * np.abs(g.mean - [p.beta, 0]).max(axis=0))


def heun_coefficients(p, a, psi, n):
    """Stochastic Heun for additive noise (weak order 2), one period in n steps, written as affine maps:
    X̄ = X + h f(t, X) + G ΔW,  X' = X + h/2 [f(t, X) + f(t + h, X̄)] + G ΔW  =  T X + s + g ξ, ξ ~ N(0, 1)."""
    h, out = 1.0 / n, []
    G = np.array([0.0, p.lam])
    for j in range(n):
        A0, A1 = A_of(j * h, p, a, psi), A_of((j + 1) * h, p, a, psi)
        b0, b1 = b_of(j * h, p), b_of((j + 1) * h, p)
        T = np.eye(2) + h / 2 * (A0 + A1) + h * h / 2 * A1 @ A0
        s = h / 2 * (b0 + b1) + h * h / 2 * A1 @ b0
        out.append((T, s, math.sqrt(h) * (np.eye(2) + h / 2 * A1) @ G))
    return out


def heun_periodic_moments(p, a, psi, n, K):
    """Exact periodic mean and covariance of the Heun chain at phases k/K (its own period map, no step maps)."""
    co = heun_coefficients(p, a, psi, n)
    T, s, Q = np.eye(2), np.zeros(2), np.zeros((2, 2))
    for Tj, sj, gj in co:
        T, s, Q = Tj @ T, Tj @ s + sj, Tj @ Q @ Tj.T + np.outer(gj, gj)
    m, C = np.linalg.solve(np.eye(2) - T, s), solve_discrete_lyapunov(T, Q)
    ms, Cs = [], []
    for j, (Tj, sj, gj) in enumerate(co):
        if j % (n // K) == 0:
            ms.append(m + [p.beta, 0.0])
            Cs.append(C)
        m, C = Tj @ m + sj, Tj @ C @ Tj.T + np.outer(gj, gj)
    return np.array(ms), np.array(Cs)


def moment_errors(g, m, C):
    """(max |Δmean|/σ, max |Δvar|/var, max |Δcov_uv|/(σu σv)) over the phases."""
    var = np.diagonal(g.cov, axis1=1, axis2=2)
    em = np.max(np.abs(m - g.mean) / np.sqrt(var))
    ev = np.max(np.abs(np.diagonal(C, axis1=1, axis2=2) / var - 1))
    ec = np.max(np.abs(C[:, 0, 1] - g.cov[:, 0, 1]) / np.sqrt(var[:, 0] * var[:, 1]))
    return em, ev, ec


def test_periodic_gaussian_equals_heun_stationary_moments():
    """The stationary moments of the (independent) stochastic Heun chain converge to the periodic Gaussian:
    mean error ∝ h² (ratio 4 per halving); at 8000 steps per period all errors < 1e-5 (a = 0.3, δ = 3e-2)."""
    p, a, psi, K = P_FAST, 0.3, 0.4, 8
    g = st.periodic_gaussian(p, a, psi, K=K)
    e1 = moment_errors(g, *heun_periodic_moments(p, a, psi, 4000, K))
    e2 = moment_errors(g, *heun_periodic_moments(p, a, psi, 8000, K))
    assert 3.6 < e1[0] / e2[0] < 4.4, (e1, e2)
    assert max(e2) < 1e-5, e2
    # the modulation is visible: the phase dependence of var Θ is far above the errors
    assert np.ptp(g.cov[:, 0, 0]) / g.cov[:, 0, 0].mean() > 0.1


def test_periodic_gaussian_monte_carlo_stays_periodic(rng):
    """2e5 paths of the linear SDE by stochastic Heun (512 steps per period), started from the periodic Gaussian
    at phase 0 and run two periods: at every phase k/8 the sample moments match (means 0.05σ, variances 3 %,
    correlation 0.01; sampling errors ~0.002σ, 0.3 %, 0.002; the Heun bias at this step is < 0.3 %)."""
    p, a, psi, K, n, N = P_FAST, 0.3, 0.4, 8, 512, 200_000
    g = st.periodic_gaussian(p, a, psi, K=K)
    z = g.mean[0][:, None] + np.linalg.cholesky(g.cov[0]) @ rng.standard_normal((2, N))
    u, v = z[0] - p.beta, z[1]
    co = heun_coefficients(p, a, psi, n)
    xi = np.empty(N)
    worst = np.zeros(3)
    for period in range(2):
        for j, (T, s, gj) in enumerate(co):
            rng.standard_normal(N, out=xi)
            u, v = T[0, 0] * u + T[0, 1] * v + (s[0] + gj[0] * xi), T[1, 0] * u + T[1, 1] * v + (s[1] + gj[1] * xi)
            if (j + 1) % (n // K) == 0:
                k = ((j + 1) // (n // K)) % K
                X = np.stack([u + p.beta, v])
                C = np.cov(X)
                var = np.diag(g.cov[k])
                em = np.max(np.abs(X.mean(axis=1) - g.mean[k]) / np.sqrt(var))
                ev = np.max(np.abs(np.diag(C) / var - 1))
                ec = abs(C[0, 1] - g.cov[k, 0, 1]) / math.sqrt(var[0] * var[1])
                worst = np.maximum(worst, [em, ev, ec])
    assert worst[0] < 0.05 and worst[1] < 0.03 and worst[2] < 0.01, worst


def test_periodic_gaussian_unstable_warns():
    """Inside the first tongue there is no stationary PDF: status 'unstable', NaN moments, a RuntimeWarning."""
    with pytest.warns(RuntimeWarning, match="no stationary PDF"):
        g = st.periodic_gaussian(P.replace(kappa=KAPPA_T1), 0.3, 0.0)
    assert g.status == "unstable" and np.all(np.isnan(g.cov)) and np.all(np.isnan(g.mean))


# ---------------------------------------------------------------------------------------------
# stability chart
# ---------------------------------------------------------------------------------------------
def test_mathieu_chart_values_and_tongues():
    """Chart = monodromy's spectral radius; a = 0 gives exp(−δ/2); the first tongue's edges at a = 0.1 match the
    first-order boundaries 2κ = π²/(1 ± a/2) within 0.01 in κ; the first two tongues are unstable at a = 0.3."""
    p = P
    kv = np.array([KAPPA_T1, KAPPA_T2, 10.0, 110.0])
    ch = st.mathieu_chart(p, [0.0, 0.3], kv)
    assert ch.radius.shape == (4, 2) and ch.stable.dtype == bool
    assert np.max(np.abs(ch.radius[:, 0] - math.exp(-p.delta / 2))) < 1e-12
    for i, k in enumerate(kv):
        assert abs(ch.radius[i, 1] - st.monodromy(p.replace(kappa=k), 0.3, 1.3).spectral_radius) < 1e-11
    assert ch.stable[:, 1].tolist() == [False, False, True, True]
    a = 0.1
    kf = np.arange(4.3, 5.6, 0.005)
    un = kf[~st.mathieu_chart(p, [a], kf).stable[:, 0]]
    lo, hi = math.pi ** 2 / (2 * (1 + a / 2)), math.pi ** 2 / (2 * (1 - a / 2))
    assert abs(un.min() - lo) < 0.01 and abs(un.max() - hi) < 0.01
    assert np.all(np.diff(un) < 0.006)                     # one interval


def test_bad_inputs_are_refused():
    for bad in (dict(a=1.0), dict(a=-0.1), dict(a=float("nan")), dict(psi=float("inf")), dict(K=0),
                dict(K=2.0), dict(region="free")):
        kw = dict(a=0.3, psi=0.0, K=8, region="upper") | bad
        with pytest.raises(ParamError):
            st.step_maps(P, kw["a"], kw["psi"], kw["K"], kw["region"])
    with pytest.raises(ParamError):
        st.mathieu_chart(P, [0.1], [-1.0])
    with pytest.raises(ParamError):
        st.mathieu_chart(P, [1.2], [10.0])
    with pytest.raises(ParamError):
        st.monodromy({"kappa": 110}, 0.3, 0.0)
