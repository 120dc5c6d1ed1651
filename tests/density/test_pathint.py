"""Path-integration engine: noise weights, interpolation, the step against its numpy twin, invariants,
exact solutions (linear oscillator moments, the exact ε = 0 stationary PDF), bookkeeping, checkpoints."""
import math

import numpy as np
import pytest

from taichi_gear.grid import Grid
from taichi_gear.initial import GaussInit
from taichi_gear.model import exact_stationary_pdf
from taichi_gear.params import GearParams, ParamError, preset
from taichi_gear.density.pathint import (PIOperator, cell_integrated_weights, noise_weights, run_pi,
                                 steps_per_period, thomas_pivots)
from taichi_gear.reference import pi as rpi


def l1(p, q, grid):
    a = grid.cell_area
    return float(np.abs(p / (p.sum() * a) - q / (q.sum() * a)).sum() * a)


def moments(pdf, grid):
    TH, PH = grid.mesh()
    m = pdf.sum()
    mt, mp = (pdf * TH).sum() / m, (pdf * PH).sum() / m
    c = np.array([[(pdf * (TH - mt) ** 2).sum(), (pdf * (TH - mt) * (PH - mp)).sum()],
                  [(pdf * (TH - mt) * (PH - mp)).sum(), (pdf * (PH - mp) ** 2).sum()]]) / m
    return np.array([mt, mp]), c


# ---- noise weights (no Taichi) ------------------------------------------------------------------
@pytest.mark.parametrize("width", np.geomspace(1e-3, 5.0, 23))
def test_noise_weights_sum_one_and_exact_variance(width):
    h = 3.7e-5
    nk = noise_weights((width * h) ** 2, h)
    k = np.arange(-nk.half_width, nk.half_width + 1)
    assert abs(nk.weights.sum() - 1.0) < 1e-14
    assert abs(np.sum(nk.weights * (k * h) ** 2) / (width * h) ** 2 - 1.0) < 1e-14
    assert np.all(nk.weights > 0) and np.allclose(nk.weights, nk.weights[::-1], rtol=0, atol=1e-17)
    assert nk.half_width >= max(1, math.ceil(5.9 * nk.width))   # the tails are kept


def test_noise_weights_subcell_is_three_point():
    var, h = (0.04 * 2e-5) ** 2, 2e-5
    g = noise_weights(var, h).weights
    K = (len(g) - 1) // 2
    a = var / (2 * h * h)
    assert abs(g[K + 1] / a - 1) < 10 * a**3 and abs(g[K - 1] / a - 1) < 10 * a**3   # 4 g2 k² term ~ a⁴
    assert abs(g[K] - (1 - 2 * a)) < 20 * a**4
    assert np.all(np.delete(g, [K - 1, K, K + 1]) < 2 * a**4)


def test_cell_integrated_weights_would_lose_the_noise():
    """The physical kernel is sub-cell: cell-integrated Gaussian weights are the identity to round-off."""
    h = 1.0
    for width in (0.002, 0.02, 0.06):
        g = cell_integrated_weights(width**2, h)
        K = (len(g) - 1) // 2
        var = np.sum(g * (np.arange(-K, K + 1) * h) ** 2)
        assert var < 1e-12 * width**2            # (almost) no noise left
        assert abs(g[K] - 1.0) < 1e-15
        assert abs(noise_weights(width**2, h).variance() / width**2 - 1) < 1e-14


def test_noise_weights_zero_noise_is_identity():
    nk = noise_weights(0.0, 1e-4)
    assert nk.weights.tolist() == [1.0] and nk.variance() == 0.0


def test_steps_per_period_validation():
    assert steps_per_period(0.05) == 20 and steps_per_period(1 / 3) == 3 and steps_per_period(1.0) == 1
    for bad in (0.0, -0.1, 0.03, 2.0, float("nan"), "x"):
        with pytest.raises(ParamError, match="^dt = ") as e:
            steps_per_period(bad)
        assert e.value.names == ("dt",) and e.value.spelled({"dt": "--dt"}).startswith("--dt ")


# ---- kernels against the numpy twin -------------------------------------------------------------
@pytest.mark.parametrize("shape", [(37, 23), (16, 8), (5, 3)])     # the kernel solves 8 lines per thread
def test_bspline_prefilter_matches_scipy_and_interpolates(ti_cpu, rng, shape):
    import taichi as ti
    from taichi_gear.kernels import pi as kpi
    p = rng.random(shape)
    P = ti.ndarray(ti.f64, p.shape)
    P.from_numpy(p)
    C = ti.ndarray(ti.f64, p.shape)
    mt = ti.ndarray(ti.f64, (shape[0],))
    mt.from_numpy(thomas_pivots(shape[0]))
    mp = ti.ndarray(ti.f64, (shape[1],))
    mp.from_numpy(thomas_pivots(shape[1]))
    kpi.bspline_prefilter(P, C, mt, mp)
    c_ref = rpi.bspline_coefficients(p)
    assert np.abs(C.to_numpy() - c_ref).max() < 1e-13
    I, J = np.meshgrid(np.arange(float(shape[0])), np.arange(float(shape[1])), indexing="ij")
    assert np.abs(rpi.interpolate(c_ref, I, J, "bspline") - p).max() < 1e-14   # interpolates the nodes


@pytest.mark.parametrize("interp", ["linear", "bspline"])
def test_interpolation_kernel_matches_reference(ti_cpu, rng, interp):
    import taichi as ti
    from taichi_gear.kernels import pi as kpi
    src = rng.random((19, 13))
    M = 2000
    ut, up = rng.uniform(-2.5, 20.5, M), rng.uniform(-2.5, 14.5, M)
    arr = {}
    for name, v in (("src", src), ("ut", ut), ("up", up), ("out", np.zeros(M))):
        arr[name] = ti.ndarray(ti.f64, v.shape)
        arr[name].from_numpy(v)
    kpi.interp_points(arr["src"], arr["ut"], arr["up"], arr["out"], rpi.STENCIL_SIZE[interp])
    ref = rpi.interpolate(src, ut, up, interp)
    assert np.abs(arr["out"].to_numpy() - ref).max() < 1e-14
    outside = (ut < -0.5) | (ut > 18.5) | (up < -0.5) | (up > 12.5)
    assert np.all(ref[outside] == 0.0) and outside.sum() > 100


def test_linear_interpolation_reproduces_linear_functions():
    I, J = np.meshgrid(np.arange(10.0), np.arange(8.0), indexing="ij")
    f = 0.3 + 0.7 * I - 0.2 * J
    ut, up = np.array([1.25, 3.5, 7.9]), np.array([0.1, 5.5, 6.0])
    assert np.allclose(rpi.interpolate(f, ut, up, "linear"), 0.3 + 0.7 * ut - 0.2 * up, rtol=0, atol=1e-14)


def test_convolution_conserves_mass_and_adds_exactly_the_noise_variance(ti_cpu):
    import taichi as ti
    from taichi_gear.kernels import pi as kpi
    n = 64
    phi = np.arange(n) - 31.5
    q = np.outer(np.ones(5), np.exp(-0.5 * (phi / 4.0) ** 2))
    for width in (0.003, 0.05, 0.8):
        g = noise_weights(width**2, 1.0).weights
        Q, O, G = ti.ndarray(ti.f64, q.shape), ti.ndarray(ti.f64, q.shape), ti.ndarray(ti.f64, g.shape)
        Q.from_numpy(q)
        G.from_numpy(g)
        kpi.convolve_phi(Q, O, G, False)               # a thread per node (the GPU form)
        out = O.to_numpy()
        kpi.convolve_phi(Q, O, G, True)                # a thread per row (the CPU form): the same bits
        assert np.array_equal(O.to_numpy(), out)
        assert np.abs(out - rpi.convolve_phi(q, g)).max() < 1e-15
        assert abs(out.sum() / q.sum() - 1) < 1e-14
        dvar = ((out * phi**2).sum() - (q * phi**2).sum()) / q.sum()
        assert abs(dvar / width**2 - 1) < 1e-9


SMALL = Grid(theta_min=-1.1e-3, theta_max=1.1e-3, n_theta=22, phi_min=-6e-3, phi_max=6e-3, n_phi=18)


@pytest.mark.parametrize("interp", ["linear", "bspline"])
@pytest.mark.parametrize("flow", ["exact", "rk4"])
def test_step_matches_numpy_twin(ti_cpu, interp, flow):
    """Table 1 (ε on), a box with contact on both sides: kernels vs reference.pi.pi_step, cache on and off."""
    p = GearParams(lam=3e-4)
    pdf = GaussInit(mt=1e-4, mp=1e-3, st=3e-4, sp=2e-3).pdf(SMALL)
    for k in (0, 7):
        ref, st_ref = rpi.pi_step(pdf, SMALL, p, k * 0.1, 0.1, noise_weights(p.lam**2 * 0.1, SMALL.dphi).weights,
                                  interp, flow)
        got = {}
        for cache in (True, False):
            op = PIOperator(p, SMALL, 0.1, interp, flow, cache=cache)
            got[cache] = op.step(pdf, k)
            assert np.abs(got[cache] - ref).max() < 1e-12 * np.abs(ref).max()
            for key in ("mass", "out_transport", "out_noise", "neg_mass"):
                assert abs(op.last_stats[key] - st_ref[key]) < 1e-12, key
        assert np.abs(got[True] - got[False]).max() < 1e-14 * np.abs(ref).max()


@pytest.mark.parametrize("interp", ["linear", "bspline"])
@pytest.mark.parametrize("clip", [False, True])
def test_one_pass_row_step_matches_the_per_node_kernels(ti_cpu, interp, clip):
    """``step_rows`` (the CPU step: transport, convolution and bookkeeping in one pass per row) gives the bits of
    ``transport_cached`` + ``convolve_phi`` + ``row_stats`` (the GPU form), with a noise kernel of 2K + 1 > 3
    weights, mass at the Φ edges and B-spline negative values to clip."""
    p = GearParams(lam=2e-3)
    pdf = GaussInit(mt=1e-4, mp=4e-3, st=3e-4, sp=2e-3).pdf(SMALL)
    got = {}
    for fused in (True, False):
        op = PIOperator(p, SMALL, 0.1, interp, "exact", cache=True, clip_negative=clip)
        assert op.fused_rows                                       # the CPU default
        op.fused_rows = fused
        assert op.noise.half_width >= 2
        op.load(pdf)
        st = [op.advance(k) for k in (0, 7, 3)]
        got[fused] = op.state(), st
    assert np.array_equal(got[True][0], got[False][0])
    assert got[True][1] == got[False][1]
    if interp == "bspline" and clip:
        assert any(s["clip_added"] > 0 for s in got[True][1])


@pytest.mark.parametrize("interp", ["linear", "bspline"])
@pytest.mark.parametrize("cache", [True, False])
def test_back_period_and_periods_match_numpy_twin(ti_cpu, interp, cache):
    """``back_period`` (the K transports of a period without their growth, kept in Taichi memory) against
    reference.pi.transport; ``periods(p, n)`` against n ``step`` loops; and without the bookkeeping
    (stats=False) the same bits."""
    p = GearParams(lam=3e-4)
    dt, K = 0.25, 4
    pdf = GaussInit(mt=1e-4, mp=1e-3, st=3e-4, sp=2e-3).pdf(SMALL)
    op = PIOperator(p, SMALL, dt, interp, "exact", cache=cache)
    f = pdf.copy()
    for k in range(K):
        f = rpi.transport(f, SMALL, p, k * dt, dt, interp, "exact") / math.exp(p.delta * dt)
    got = op.back_period(pdf)
    assert np.abs(got - f).max() < 1e-12 * np.abs(f).max()
    q = pdf.copy()
    for _ in range(3):
        for k in range(K):
            q = op.step(q, k)
    with_stats = op.periods(pdf, 3)
    assert op.last_stats["mass"] > 0
    assert np.abs(with_stats - q).max() < 1e-14 * np.abs(q).max()
    assert np.array_equal(op.periods(pdf, 3, stats=False), with_stats)
    assert op.last_stats == {}


# ---- invariants ---------------------------------------------------------------------------------
@pytest.mark.parametrize("interp", ["linear", "bspline"])
def test_free_flight_conserves_mass(ti_cpu, interp):
    """δ = ε = 0 and the whole box in free play: each Θ row is shifted rigidly (Θ' = Θ − ΦΔt), the
    Jacobian is 1, and the noise convolution conserves mass: nothing is lost to 1e-13 while the PDF
    stays inside the box (the invariant that holds; general flows change mass by ~δΔt per step)."""
    p = GearParams(beta=1.0, delta=0.0, eps=0.0, lam=2e-4)
    grid = Grid(theta_min=-3.5e-3, theta_max=3.5e-3, n_theta=64, phi_min=-6e-3, phi_max=6e-3, n_phi=32)
    pdf = GaussInit(mt=-1e-4, mp=5e-4, st=3e-4, sp=4e-4).pdf(grid)
    op = PIOperator(p, grid, 0.1, interp, "exact")
    m0 = grid.mass(pdf)
    x = pdf
    lost = 0.0
    for k in range(5):
        x = op.step(x, k)
        lost += op.last_stats["out_transport"] + op.last_stats["out_noise"]
    assert lost < 1e-12
    assert abs(grid.mass(x) / m0 - 1) < 1e-13
    assert abs(op.last_stats["mass"] / m0 - 1) < 1e-13


@pytest.mark.parametrize("interp", ["linear", "bspline"])
def test_identity_transport_is_exact(ti_cpu, rng, interp):
    """Pre-images on the nodes (the identity map): the interpolation returns p exactly (both schemes)."""
    import taichi as ti
    from taichi_gear.kernels import pi as kpi
    nth, nph = 21, 17
    pdf = rng.random((nth, nph))
    src = rpi.bspline_coefficients(pdf) if interp == "bspline" else pdf
    I, J = np.meshgrid(np.arange(nth, dtype=float), np.arange(nph, dtype=float), indexing="ij")
    vals = (src, I.ravel(), J.ravel(), np.zeros(I.size))
    arrs = [ti.ndarray(ti.f64, v.shape) for v in vals]
    for a, v in zip(arrs, vals):
        a.from_numpy(np.ascontiguousarray(v))
    kpi.interp_points(*arrs, rpi.STENCIL_SIZE[interp])
    assert np.abs(arrs[3].to_numpy().reshape(nth, nph) - pdf).max() < 1e-14


# ---- exact solutions ----------------------------------------------------------------------------
def _fast_relax_grid(n):
    p = preset("fast-relax")
    c = p.beta + p.contact_offset
    return Grid(theta_min=c - 6.5 * p.sigma_theta, theta_max=c + 6.5 * p.sigma_theta, n_theta=n,
                phi_min=-6.5 * p.sigma_phi, phi_max=6.5 * p.sigma_phi, n_phi=n)


def _stationary(op, p0, iters=30, tol=1e-12):
    """Dominant eigenvector of the ε = 0 step by inverse iteration (shift 1, one sparse LU); residual checked
    with the Taichi operator."""
    import scipy.sparse.linalg as spla
    A, B = op.sparse_factors(0)
    lu = spla.splu((A - B).tocsc())
    x = p0.ravel()
    for _ in range(iters):
        y = B @ lu.solve(x)
        y /= y.sum() * op.grid.cell_area
        sy = op.step(y.reshape(op.grid.shape), 0).ravel()
        mu = sy @ y / (y @ y)
        res = np.abs(sy - mu * y).sum() / np.abs(y).sum()
        x = y
        if res < tol:
            break
    assert res < 1e-10
    return x.reshape(op.grid.shape), mu


@pytest.mark.parametrize("interp, dt, ns, min_order", [
    ("bspline", 0.05, (24, 32, 48), 3.0),     # measured 4.6 (pre-asymptotic; noise stencil is 2nd order)
    ("linear", 0.5, (32, 48, 64), 1.2),       # measured 1.4 (r ≈ 0.17/(n²δΔt) still ~0.5-2 here)
])
def test_stationary_pdf_converges_to_exact_with_grid_refinement(ti_cpu, interp, dt, ns, min_order):
    """ε = 0, fast-relax preset: the discrete stationary PDF tends to the exact Boltzmann PDF; fitted order."""
    p = preset("fast-relax")
    errs = []
    for n in ns:
        grid = _fast_relax_grid(n)
        pex = exact_stationary_pdf(grid.theta, grid.phi, p)
        ps, mu = _stationary(PIOperator(p, grid, dt, interp, "exact"), pex)
        errs.append(l1(ps, pex, grid))
    order = -np.polyfit(np.log(ns), np.log(errs), 1)[0]
    assert np.all(np.diff(errs) < 0), errs
    assert order > min_order, (errs, order)
    if interp == "bspline":
        assert errs[-1] < 0.01


def test_stationary_pdf_with_free_play_mass_converges_to_exact(ti_cpu):
    """ε = 0, fast-relax with λ = 1e-2: the exact PDF holds 0.118 in the free play and 0.19 in the lower contact
    (the preset's own λ = 1e-3 leaves 2.5e-10 in the free play, so the case above never exercises the backlash).
    B-spline, Δt = 0.05, n = 24, 32, 48 over ±(β + 4πδ/2κ + 6σΘ) × ±6σΦ. Measured: L1 0.119, 0.049, 0.0141
    (fitted order 3.1, the kink of V at ±β limits it); free-play mass 0.11762 vs exact 0.11827 on the 48² grid."""
    from taichi_gear.metrics import region_masses
    p = preset("fast-relax").replace(lam=1e-2)
    sp, st = p.sigma_phi, p.sigma_theta
    ns, errs = (24, 32, 48), []
    for n in ns:
        w = p.beta + p.contact_offset + 6 * st
        grid = Grid(theta_min=-w, theta_max=w, n_theta=n, phi_min=-6 * sp, phi_max=6 * sp, n_phi=n)
        pex = exact_stationary_pdf(grid.theta, grid.phi, p)
        ps, mu = _stationary(PIOperator(p, grid, 0.05, "bspline", "exact"), pex)
        errs.append(l1(ps, pex, grid))
    m, mex = region_masses(ps, grid.theta, grid.phi, p.beta), region_masses(pex, grid.theta, grid.phi, p.beta)
    assert mex["free"] > 0.1 and mex["lower"] > 0.1
    order = -np.polyfit(np.log(ns), np.log(errs), 1)[0]
    assert np.all(np.diff(errs) < 0) and order > 2.5, (errs, order)
    assert errs[-1] < 0.02, errs
    for k in ("upper", "lower", "free"):   # measured differences 0.0014, 0.0020, 0.00065
        assert abs(m[k] - mex[k]) < 0.004, (k, m[k], mex[k])


def test_exact_stationary_pdf_stays_put_at_paper_damping(ti_cpu):
    """Preset 'unforced' (δ = 3e-4), λ = 1e-4: a few periods from the exact PDF barely move it with the
    B-spline, much more with bilinear interpolation (its numerical diffusion r is O(1) here)."""
    p = preset("unforced").replace(lam=1e-4)
    grid = Grid(theta_min=-2.25e-3, theta_max=2.25e-3, n_theta=64, phi_min=-0.0245, phi_max=0.0245, n_phi=64)
    pex = exact_stationary_pdf(grid.theta, grid.phi, p)
    drift = {}
    for interp in ("linear", "bspline"):
        op = PIOperator(p, grid, 0.1, interp, "exact")
        x = pex
        for _ in range(3):
            x = op.period(x)
        drift[interp] = l1(x, pex, grid)
    assert drift["bspline"] < 2e-3
    assert drift["linear"] > 50 * drift["bspline"]       # measured 0.118 vs 0.0008


def _linear_moments(p, m0, c0, t_end, dt):
    """Mean and covariance of the linear contact SDE (upper contact: B(Θ) = Θ − β) by scipy ODEs, at the
    step times; and those of the PI scheme's own Markov chain (eq. 16: exact flow, then the Φ increment
    N(0, λ²Δt)): m ← F(m), C ← J C Jᵀ + diag(0, λ²Δt), J = exp(AΔt) (scipy.linalg.expm)."""
    from scipy.integrate import solve_ivp
    from scipy.linalg import expm
    A = np.array([[0.0, 1.0], [-2 * p.kappa, -p.delta]])
    Q = np.array([[0.0, 0.0], [0.0, p.lam**2]])

    def rhs(t, y):
        m, C = y[:2], y[2:].reshape(2, 2)
        f = np.array([0.0, 4 * np.pi * p.delta + 2 * p.kappa * p.beta + p.eps * np.cos(2 * np.pi * t)])
        return np.concatenate([A @ m + f, (A @ C + C @ A.T + Q).ravel()])
    ts = np.arange(1, round(t_end / dt) + 1) * dt
    sol = solve_ivp(rhs, (0, t_end), np.concatenate([m0, c0.ravel()]), t_eval=ts, rtol=1e-11, atol=1e-22,
                    method="DOP853")
    J = expm(A * dt)
    C, chain = c0, []
    for _ in ts:
        C = J @ C @ J.T + Q * dt
        chain.append(C)
    return sol.y[:2].T, sol.y[2:].T.reshape(-1, 2, 2), np.array(chain)


def test_linear_oscillator_moments(ti_cpu):
    """A Gaussian that stays in the upper contact (Table 1, ε on) over one period (Δt = 0.05): the PI mean
    follows the linear SDE; the covariance follows the scheme's own chain C ← JCJᵀ + QΔt to 0.03 % and the
    continuous-time covariance to 5 % (the difference is the O(ωΔt) error of adding the noise at the end
    of the step, eq. 16, measured 3 %)."""
    p = GearParams(lam=3.5e-5)
    c = p.beta + p.contact_offset
    st = 2e-6
    sp = p.omega * st
    m0, c0 = np.array([c + 4e-6, 0.0]), np.diag([st**2, sp**2])
    grid = Grid(theta_min=c - 1.6e-5, theta_max=c + 1.6e-5, n_theta=64,
                phi_min=-p.omega * 1.6e-5, phi_max=p.omega * 1.6e-5, n_phi=64)
    assert grid.theta_min > p.beta
    pdf = GaussInit(mt=m0[0], mp=m0[1], st=st, sp=sp).pdf(grid)
    ms, cs, chain = _linear_moments(p, m0, c0, 1.0, 0.05)
    op = PIOperator(p, grid, 0.05, "bspline", "exact")
    x = pdf
    err_chain = err_sde = 0.0
    for k in range(op.K):
        x = op.step(x, k)
        m, C = moments(x, grid)
        assert abs(m[0] - ms[k, 0]) < 1e-3 * grid.dtheta and abs(m[1] - ms[k, 1]) < 1e-3 * grid.dphi
        scale = np.sqrt(np.outer(np.diag(cs[k]), np.diag(cs[k])))
        err_chain = max(err_chain, np.abs((C - chain[k]) / scale).max())
        err_sde = max(err_sde, np.abs((C - cs[k]) / scale).max())
    assert err_chain < 3e-4 and err_sde < 0.05, (err_chain, err_sde)   # measured 2.7e-5, 0.032
    assert cs[-1][1, 1] > 1.5 * c0[1, 1]            # the noise matters: Φ variance grew by > 50 % (×1.7)


def test_zero_noise_blob_follows_the_flow(ti_cpu):
    """λ = 0, Table 1: a narrow blob entering contact and coming back; the PI centre of mass follows the
    push-forward of the node masses under the exact flow (reference.flow) to a small fraction of a cell."""
    from taichi_gear.reference.flow import flow_exact
    p = GearParams(lam=0.0)
    grid = Grid(theta_min=2e-4, theta_max=8e-4, n_theta=64, phi_min=-2.5e-3, phi_max=2.5e-3, n_phi=64)
    pdf = GaussInit(mt=4e-4, mp=1e-3, st=3e-5, sp=2.5e-4).pdf(grid)
    TH, PH = grid.mesh()
    th, ph = TH.copy(), PH.copy()
    op = PIOperator(p, grid, 0.05, "bspline", "exact")
    x = pdf
    for k in range(10):
        x = op.step(x, k)
        th, ph = flow_exact(th, ph, k * 0.05, 0.05, p)
        m = pdf.sum()
        want = np.array([(pdf * th).sum() / m, (pdf * ph).sum() / m])
        got, _ = moments(x, grid)
        assert abs(got[0] - want[0]) < 0.05 * grid.dtheta and abs(got[1] - want[1]) < 0.05 * grid.dphi, k
    assert th.max() > p.beta + 5e-5                   # it did enter the contact


# ---- runs: bookkeeping, checkpoints, diagnostics ---------------------------------------------------
RUN_GRID = Grid(theta_min=-1.2e-3, theta_max=1.2e-3, n_theta=24, phi_min=-6e-3, phi_max=6e-3, n_phi=20)
RUN_P = GearParams(lam=3e-4)
RUN_INIT = GaussInit(mt=0.0, mp=0.0, st=2e-4, sp=1e-3)


def test_run_pi_checkpoint_resume_is_identical(ti_cpu, tmp_path):
    kw = dict(dt=0.125, interp="bspline", flow="exact", init=RUN_INIT, progress=False)
    straight = run_pi(RUN_P, RUN_GRID, periods=4, **kw)
    d = tmp_path / "ck"
    half = run_pi(RUN_P, RUN_GRID, periods=2, out_dir=d, checkpoint_every=1, **kw)
    assert half.status in ("ok", "warning") and (d / "checkpoint.npz").exists()
    resumed = run_pi(RUN_P, RUN_GRID, periods=4, out_dir=d, checkpoint_every=1, resume=True, **kw)
    assert resumed.meta["resumed_from_step"] == 16
    for k, a in straight.arrays.items():
        assert np.array_equal(a, resumed.arrays[k]), k
    # the saved result loads back equal
    from taichi_gear.io import read_result
    arrays, meta = read_result(d)
    assert np.array_equal(arrays["pdf"], straight.arrays["pdf"]) and meta["periods"] == 4
    assert meta["cache_used"] is True and meta["arch"]["arch"] and meta["dtype"] == "f64"
    # pdf_mean is the mean over the 8 steps of the last period
    assert straight.arrays["snapshots"].shape == (9, 24, 20)
    with pytest.raises(ParamError, match="^resume: .* interp 'bspline' in the checkpoint, 'linear' now"):
        run_pi(RUN_P, RUN_GRID, periods=4, out_dir=d, resume=True, **dict(kw, interp="linear"))


def test_run_pi_period_mean_and_bookkeeping(ti_cpu):
    r = run_pi(RUN_P, RUN_GRID, dt=0.25, periods=2, init=RUN_INIT, snapshots_per_period=4, progress=False)
    a = r.arrays
    op = PIOperator(RUN_P, RUN_GRID, 0.25)
    x = RUN_INIT.pdf(RUN_GRID)
    states, masses = [], []
    for n in range(8):
        x = op.step(x, n % 4)
        states.append(x)
        masses.append(op.last_stats["mass"])
    assert np.array_equal(a["pdf"], states[-1]) and np.allclose(a["mass"], masses, rtol=1e-15, atol=0)
    assert np.allclose(a["pdf_mean"], np.mean(states[4:], axis=0), rtol=1e-14, atol=0)
    assert np.array_equal(a["snapshots"][1:], np.array(states)) and np.allclose(a["snapshot_times"], np.arange(9) / 4)
    assert np.allclose(a["marg_theta"], states[-1].sum(axis=1) * RUN_GRID.dphi)
    assert np.allclose(a["marg_phi"].sum() * RUN_GRID.dphi, RUN_GRID.mass(states[-1]))
    assert np.all(a["renorm_factor"] == 1.0) and np.all(a["clip_added"] == 0.0)
    # mass that leaves: the PDF is pushed against the Θ edges (contact); it is counted, not hidden: the total is
    # what the numpy twin counts step by step (forward images off the box + noise over the Φ edges), and not nil
    g = noise_weights(RUN_P.lam**2 * 0.25, RUN_GRID.dphi).weights
    lost = 0.0
    for n, x in enumerate([RUN_INIT.pdf(RUN_GRID)] + states[:-1]):
        st_ref = rpi.pi_step(x, RUN_GRID, RUN_P, (n % 4) * 0.25, 0.25, g, op.interp, op.flow)[1]
        lost += st_ref["out_transport"] + st_ref["out_noise"]
    assert lost > 1e-4                                       # measured 1.7e-3
    # 8 steps, each within the tolerance of test_step_matches_numpy_twin
    assert abs(r.meta["bookkeeping"]["mass_lost_total"] - lost) < 8 * 1e-12


def test_mass_leaving_is_counted(ti_cpu):
    """A blob in free flight that runs out through the Θ edge: the mass decrease equals the mass counted
    as leaving (forward images of the nodes outside the box) up to the interpolation's share of a cell."""
    p = GearParams(beta=1.0, delta=0.0, eps=0.0, lam=0.0)
    grid = Grid(theta_min=-1e-3, theta_max=1e-3, n_theta=40, phi_min=0.0, phi_max=4e-3, n_phi=16)
    init = GaussInit(mt=5e-4, mp=2e-3, st=1e-4, sp=5e-4)
    r = run_pi(p, grid, dt=0.05, periods=1, interp="linear", init=init, snapshots_per_period=0,
               progress=False, diagnostics=False)
    m0, m1 = r.meta["bookkeeping"]["mass_initial"], r.meta["bookkeeping"]["mass_final"]
    lost = r.meta["bookkeeping"]["mass_lost_total"]
    assert m0 - m1 > 0.3                                   # most of it left
    assert abs((m0 - m1) - lost) < 0.02 * (m0 - m1)


def test_clip_negative_and_renormalise_are_recorded(ti_cpu):
    p = GearParams(lam=1e-5)
    kw = dict(dt=0.1, periods=1, init=GaussInit(mt=0.0, mp=0.0, st=5e-5, sp=2e-4), progress=False,
              snapshots_per_period=0, diagnostics=False)
    plain = run_pi(p, RUN_GRID, **kw)
    assert plain.arrays["min_value"].min() < 0 and plain.arrays["neg_mass"].max() > 0   # B-spline undershoots
    clipped = run_pi(p, RUN_GRID, clip_negative=True, **kw)
    assert clipped.arrays["pdf"].min() >= 0
    assert np.allclose(clipped.arrays["clip_added"], clipped.arrays["neg_mass"]) and clipped.arrays["clip_added"].max() > 0
    ren = run_pi(p, RUN_GRID, renormalise=True, **kw)
    f = ren.arrays["renorm_factor"]
    assert np.any(f != 1.0) and abs(RUN_GRID.mass(ren.arrays["pdf"]) / ren.meta["bookkeeping"]["mass_initial"] - 1) < 1e-13


def test_numerical_diffusion_of_bilinear_matches_prediction(ti_cpu):
    """Fast-relax preset at its exact stationary PDF: the measured energy excess of one bilinear transport
    step over the noise's λ²Δt/2 agrees with (hΦ²/12 + κhθ²P_c/6)/(λ²Δt/2) (NUMERICS: r ≈ 0.13/(n²δΔt))."""
    from taichi_gear.density.diagnostics import numerical_diffusion
    p = preset("fast-relax")
    grid = _fast_relax_grid(48)
    pex = exact_stationary_pdf(grid.theta, grid.phi, p)
    d = numerical_diffusion(PIOperator(p, grid, 0.1, "linear", "exact"), pex, 0, warn=False)
    assert abs(d["r"] / d["r_pred_bilinear"] - 1) < 0.1, d
    with pytest.warns(RuntimeWarning, match="numerical diffusion"):
        numerical_diffusion(PIOperator(p, grid, 0.1, "linear", "exact"), pex, 0)
    db = numerical_diffusion(PIOperator(p, grid, 0.1, "bspline", "exact"), pex, 0, warn=False)
    assert abs(db["r"]) < 0.05 * d["r"]


def test_run_pi_validates_before_any_kernel():
    for kw, word in ((dict(dt=0.03, periods=1), "^dt = "), (dict(dt=0.1, periods=0), "^periods = "),
                     (dict(dt=0.1, periods=1, snapshots_per_period=11), "^snapshots_per_period = 11; .*0..10"),
                     (dict(dt=0.1, periods=1, init=GaussInit(mt=1.0, mp=0, st=1e-4, sp=1e-4)), "^init "),
                     (dict(dt=0.1, periods=1, interp="cubic"), "^interp = 'cubic'"),
                     (dict(dt=0.1, periods=1, resume=True), r"need an output directory \(out_dir\)")):
        with pytest.raises(ParamError, match=word):
            run_pi(RUN_P, RUN_GRID, progress=False, **kw)


def test_snapshot_every(ti_cpu):
    r = run_pi(RUN_P, RUN_GRID, dt=0.25, periods=6, init=RUN_INIT, snapshots_per_period=2, snapshot_every=3,
               progress=False, diagnostics=False)
    assert np.allclose(r.arrays["snapshot_times"], [0, 2.5, 3, 5.5, 6])
    assert np.array_equal(r.arrays["snapshots"][-1], r.arrays["pdf"])


# ---- gear metrics of a time-stepping run (meta["gear"]) ------------------------------------------
GEAR_KEYS = ("force_mean", "force_rms", "force_q50", "force_q99", "force_q999", "dte_mean", "dte_rms")
# permanent contact with κ(t) (fast relaxation: 1/δ = 33 periods; mean penetration > 6 σΘ from the free play)
CONTACT_KT = GearParams(delta=3e-2, eps=1e-3, lam=1e-3, kappa_amp=0.2, kappa_phase=0.5)


def test_gear_metrics_of_stepping_from_the_stationary_pdf(ti_cpu):
    """Started from the stationary solve's phase-0 PDF, the gear metrics over the last period of PI time stepping
    equal the stationary solve's meta["gear"]: with its step (its 16 phases, the same operator) to the solver's
    residual, with half the step (the PDF at every second step, 2 periods) within the step's own error; the
    quantiles of the gridded force within one cell, 2κ(1 + a)hθ. Nothing separates (permanent contact)."""
    from taichi_gear.density.stationary import run_stationary
    from taichi_gear.linear import periodic_gaussian
    from problems import contact_grid, gauss_on
    p = CONTACT_KT
    pg = periodic_gaussian(p, K=16)
    g = contact_grid(pg, (40, 32), sigmas=7.0)
    st = run_stationary(p, g, dt=1 / 16, progress=False, init=gauss_on(g, pg.mean[0], pg.cov[0]), tol=1e-6,
                        method="twolevel")
    assert st.status == "ok"
    ref = st.meta["gear"]
    cell = 2 * p.kappa * (1 + p.kappa_amp) * g.dtheta
    for dt, periods, rtol, qtol in ((1 / 16, 1, 1e-4, 1e-4 * ref["force_mean"]), (1 / 32, 2, 2e-3, cell)):
        r = run_pi(p, g, dt=dt, periods=periods, init=st.arrays["pdf"], progress=False, snapshots_per_period=0,
                   diagnostics=False)
        gm = r.meta["gear"]
        assert gm["window"] == [periods - 1.0, float(periods)] and gm["phases"] == 16
        np.testing.assert_allclose(gm["times"], periods - 1 + np.arange(1, 17) / 16, rtol=1e-12)
        for k in ("force_mean", "force_rms"):
            assert abs(gm[k] - ref[k]) <= rtol * ref["force_mean"], (dt, k)
        for k in ("dte_mean", "dte_rms"):
            assert abs(gm[k] - ref[k]) <= rtol * ref["dte_rms"], (dt, k)
        for k in ("force_q50", "force_q99", "force_q999"):
            assert abs(gm[k] - ref[k]) <= qtol, (dt, k)
        assert gm["separations_per_period"] < 1e-6 and ref["separations_per_period"] < 1e-6


def test_gear_force_balance_of_the_periodic_gaussian(ti_cpu):
    """Permanent contact: from the exact periodic Gaussian (``stiffness.periodic_gaussian``), one period of PI
    steps keeps the period-mean mesh force at the drive torque 4πδ (force balance), and the transmission error's
    mean and rms are those of the exact Gaussian."""
    from taichi_gear.linear import periodic_gaussian
    from problems import contact_grid, gauss_on
    p = GearParams(delta=3e-2, eps=1e-3, lam=1e-3, kappa_amp=0.3, kappa_phase=0.7)
    pg = periodic_gaussian(p, K=16)
    g = contact_grid(pg, (48, 40), sigmas=7.0)
    r = run_pi(p, g, dt=1 / 16, periods=1, init=gauss_on(g, pg.mean[0], pg.cov[0]), progress=False,
               snapshots_per_period=0)
    gm = r.meta["gear"]
    th_s = p.beta + 2 * np.pi * p.delta / p.kappa
    dte = pg.mean[:, 0] - th_s                        # phases k/16: phase 16 is phase 0
    assert gm["window"] == [0.0, 1.0] and gm["phases"] == 16
    assert abs(gm["force_mean"] / gm["force_static"] - 1) < 1e-3           # measured 6e-8 (48x40)
    assert abs(gm["dte_mean"] - dte.mean()) < 0.01 * np.sqrt(pg.cov[:, 0, 0].mean())
    assert abs(gm["dte_rms"] ** 2 / (dte ** 2 + pg.cov[:, 0, 0]).mean() - 1) < 3e-3   # measured 1.6e-4
