"""The kernels on ``ti.cuda`` against their numpy twins (``taichi_gear/reference/``): one PI step, bilinear and
B-spline (eqs. 12-18), and the Monte Carlo kernels, direct exact stepper and table stepper (eq. 11 with the noise
increment λ√Δt Z), with the tolerances of the CPU kernel-vs-twin tests (tests/density/test_pathint.py,
tests/ensemble/test_montecarlo.py, tests/ensemble/test_mc_tab.py). The counter RNG is uint64 arithmetic, the same
bits on every arch (checked here too), so the Monte Carlo paths themselves are compared, not only statistics.

Marker ``gpu``: tests/conftest.py skips these unless ``TAICHI_GEAR_GPU_TESTS=1``. Nothing Taichi or package is
imported at module level, so skipped they cost their collection only; with the variable set on a machine where
CUDA cannot start, ``backend.init`` refuses before ``ti.init`` and every test fails with that reason.
Run: ``TAICHI_GEAR_GPU_TESTS=1 python -m pytest -q tests/test_gpu.py``; about 1 min (compiling for CUDA, numpy twins).
"""
import math

import numpy as np
import pytest

pytestmark = pytest.mark.gpu

# Monte Carlo case: a few thousand paths started across the upper contact edge (many crossings), a few periods
MC_PATHS, MC_DT, MC_PERIODS, MC_SEED = 3000, 0.05, 3, 99


@pytest.fixture(scope="module")
def cuda():
    """Taichi on CUDA, f64, through ``backend.init`` (as ``ti_cpu`` does for the CPU); the CPU backend of the rest
    of the session is restored afterwards."""
    from taichi_gear import backend
    from taichi_gear.params import ParamError
    try:
        info = backend.init("cuda", "f64", seed=0)
    except ParamError as e:
        pytest.fail(f"TAICHI_GEAR_GPU_TESTS is set, but Taichi cannot start on CUDA here: {e}", pytrace=False)
    assert info["arch"] == "cuda", info
    yield info
    backend.init("cpu", "f64", seed=0)


def _gargs(g):
    return (g.theta_min, 1.0 / g.dtheta, g.phi_min, 1.0 / g.dphi)


def pi_step_vs_twin(interp):
    """One PI step (Table 1, ε on, a box with contact on both sides) of ``PIOperator`` against
    ``reference.pi.pi_step``, cache on and off: the checks and tolerances of
    test_pathint.test_step_matches_numpy_twin. Returns the arch the operator ran on."""
    from taichi_gear.density.pathint import PIOperator, noise_weights
    from taichi_gear.grid import Grid
    from taichi_gear.initial import GaussInit
    from taichi_gear.params import GearParams
    from taichi_gear.reference import pi as rpi
    grid = Grid(theta_min=-1.1e-3, theta_max=1.1e-3, n_theta=22, phi_min=-6e-3, phi_max=6e-3, n_phi=18)
    p = GearParams(lam=3e-4)
    pdf = GaussInit(mt=1e-4, mp=1e-3, st=3e-4, sp=2e-3).pdf(grid)
    arch = None
    for k in (0, 7):
        ref, st_ref = rpi.pi_step(pdf, grid, p, k * 0.1, 0.1, noise_weights(p.lam**2 * 0.1, grid.dphi).weights,
                                  interp, "exact")
        got = {}
        for cache in (True, False):
            op = PIOperator(p, grid, 0.1, interp, "exact", cache=cache)
            arch = op.backend_info["arch"]
            got[cache] = op.step(pdf, k)
            assert np.abs(got[cache] - ref).max() < 1e-12 * np.abs(ref).max(), (k, cache)
            for key in ("mass", "out_transport", "out_noise", "neg_mass"):
                assert abs(op.last_stats[key] - st_ref[key]) < 1e-12, (k, cache, key)
        assert np.abs(got[True] - got[False]).max() < 1e-14 * np.abs(ref).max()
    return arch


def rng_vs_twin():
    """The counter RNG's bits and uniforms, kernel against twin bit for bit
    (test_montecarlo.test_rng_kernel_equals_twin)."""
    from taichi_gear.kernels import rng as KR
    from taichi_gear.reference import mc as R
    for seed in (0, 2**63 - 1):
        key = R.path_key(seed, np.arange(1000, 1037, dtype=np.uint64))[:, None]
        counters = np.arange(7, 60, dtype=np.uint64)[None, :]
        out = np.zeros((37, 53), np.uint64)
        KR.fill_bits(out, seed, 1000, 7, 1)
        assert np.array_equal(out, R.bits64(key, counters, 1))
        u = np.zeros((37, 53))
        KR.fill_uniforms(u, seed, 1000, 7, 0)
        assert np.array_equal(u, R.uniform(key, counters, 0))


def _edge_start():
    from taichi_gear.initial import GaussInit
    from taichi_gear.params import preset
    p = preset("table1")
    return p, GaussInit(mt=p.beta, mp=0.0, st=4e-4, sp=3e-3)    # across the upper edge, fast: many crossings


def mc_direct_vs_twin():
    """The direct exact Monte Carlo kernel (``kernels.mc.advance``) against ``reference.mc.advance``: initial
    states, paths and histograms, with the checks and tolerances of test_montecarlo.test_kernel_matches_twin."""
    from taichi_gear.grid import default_grid
    from taichi_gear.kernels import mc as K
    from taichi_gear.kernels import rng as KR
    from taichi_gear.reference import mc as R
    p, ini = _edge_start()
    g = default_grid(p, (32, 24))
    Z = KR.zig_tables().to_numpy()
    n, seed, dt, steps = MC_PATHS, MC_SEED, MC_DT, round(MC_PERIODS / MC_DT)
    th, ph = np.zeros(n), np.zeros(n)
    K.init_paths(th, ph, seed, 0, ini.mt, ini.mp, ini.st, ini.sp, Z, 1)
    th0, ph0 = R.init_paths(n, seed, ini, gen="ziggurat")
    np.testing.assert_allclose(th, th0, rtol=0, atol=1e-14 * (abs(ini.mt) + ini.st))
    np.testing.assert_allclose(ph, ph0, rtol=0, atol=1e-14 * (abs(ini.mp) + ini.sp))
    counts, out = np.zeros((4,) + g.shape, np.int64), np.zeros(4, np.int64)
    K.advance(th, ph, seed, 0, n, 0, steps, dt, R.SCHEMES["exact"], *p.kernel_args, p.lam, 10, 2, counts, out,
              *_gargs(g), Z, 1)
    tr, pr, cr, orr = R.advance(th0, ph0, p, seed=seed, s0=0, nsteps=steps, dt=dt, scheme="exact", grid=g,
                                hist_from=10, hist_stride=2, counts=np.zeros_like(counts),
                                outside=np.zeros_like(out), gen="ziggurat")
    assert np.abs(th - tr).max() < 1e-13 * p.beta * 10
    assert np.abs(ph - pr).max() < 1e-13 * 1e-2
    assert counts.sum() + out.sum() == n * len(range(10, steps + 1, 2))
    assert np.abs(counts - cr).sum() <= 4 and np.abs(out - orr).sum() <= 4   # a sample on a cell edge may flip
    assert (np.abs(th) > p.beta).mean() > 0.05                                # the test really visits contact


def mc_table_vs_twin():
    """The table stepper (``kernels.mc_tab.advance_tab``, one path per thread as ``run_mc`` runs it on a GPU)
    against ``reference.mc_tab.advance_tab``: paths, impact and separation counters, fallbacks, histograms, with
    the checks and tolerances of test_mc_tab.test_kernel_matches_twin; separations − impacts is the change of
    contact, path by path."""
    import taichi as ti
    from taichi_gear.grid import default_grid
    from taichi_gear.kernels import mc as K
    from taichi_gear.kernels import mc_tab as KT
    from taichi_gear.kernels import rng as KR
    from taichi_gear.reference import mc_tab as RT
    p, ini = _edge_start()
    g = default_grid(p, (32, 24))
    Z = KR.zig_tables().to_numpy()
    n, seed, dt, steps = MC_PATHS, MC_SEED, MC_DT, round(MC_PERIODS / MC_DT)
    K_ = round(1 / dt)
    tabs = [np.zeros((2, 4)), np.zeros((2, K_, 2)), np.zeros((K_, 2)), np.zeros(KT.N_CONST), np.zeros((K_, 4)),
            np.zeros(K_)]
    KT.build_tables(*tabs, dt, p.beta, p.delta, p.eps, p.kappa)
    for a, b in zip(RT.build_tables(p, dt, K_), tabs):
        np.testing.assert_allclose(b, a, rtol=1e-13, atol=1e-15 * np.abs(a).max())
    th0, ph0 = np.zeros(n), np.zeros(n)
    K.init_paths(th0, ph0, seed, 0, ini.mt, ini.mp, ini.st, ini.sp, Z, 1)
    tt, pt = th0.copy(), ph0.copy()
    imp, sep = np.zeros((n, 2), np.int32), np.zeros((n, 2), np.int32)
    fb = np.zeros(1, np.int64)
    ct, ot = np.zeros((3,) + g.shape, np.int64), np.zeros(3, np.int64)
    KT.advance_tab(tt, pt, imp, sep, seed, 0, n, 0, steps, dt, *tabs, *p.kernel_args, p.lam, 3, 2, ct, ot, fb,
                   *_gargs(g), Z, ti.f64, 1, 1)
    th, ph, c, o, imp_r, sep_r, nfb = RT.advance_tab(th0, ph0, p, seed=seed, s0=0, nsteps=steps, dt=dt, grid=g,
                                                     hist_from=3, hist_stride=2, counts=np.zeros_like(ct),
                                                     outside=np.zeros_like(ot), gen="ziggurat")
    assert np.abs(th - tt).max() < 1e-12 * p.beta and np.abs(ph - pt).max() < 1e-12 * 3e-3
    assert np.array_equal(imp_r, imp) and np.array_equal(sep_r, sep) and nfb == int(fb[0])
    assert np.abs(c - ct).sum() <= 4 and np.abs(o - ot).sum() <= 4
    for side, sg in ((0, 1), (1, -1)):
        change = (sg * th0 > p.beta).astype(int) - (sg * tt > p.beta).astype(int)
        assert np.array_equal(sep[:, side] - imp[:, side], change), side
    assert imp.sum() >= n and 0.01 < int(fb[0]) / (n * steps) < 0.9          # crossing-rich, and tabulated


@pytest.mark.parametrize("interp", ["linear", "bspline"])
def test_pi_step_on_cuda_matches_twin(cuda, interp):
    assert pi_step_vs_twin(interp) == "cuda"


def test_counter_rng_on_cuda_matches_twin(cuda):
    rng_vs_twin()


def test_mc_direct_kernel_on_cuda_matches_twin(cuda):
    mc_direct_vs_twin()


def test_mc_table_kernel_on_cuda_matches_twin(cuda):
    mc_table_vs_twin()


def test_mc_noise_increment_scale(cuda):
    """The Monte Carlo noise on CUDA, against its law rather than the twin: free paths (δ = ε = 0, Θ far inside
    the backlash β = 1, so Φ' = 0 between the increments) from Φ = 0 have Φ = λ√Δt (Z1 + ... + Zm) after m
    steps; their sample mean is 0 and their sample variance m λ² Δt, each within 4.5 standard errors."""
    from taichi_gear.grid import Grid
    from taichi_gear.kernels import mc as K
    from taichi_gear.kernels import rng as KR
    from taichi_gear.params import GearParams
    from taichi_gear.reference import mc as R
    p = GearParams(beta=1.0, delta=0.0, eps=0.0, kappa=1.0, lam=1e-6)   # backlash 1 >> the motion: free flight
    n, m, dt = 4000, 20, 0.05
    g = Grid(theta_min=-1.0, theta_max=1.0, n_theta=8, phi_min=-1.0, phi_max=1.0, n_phi=8)
    th, ph = np.zeros(n), np.zeros(n)
    c, o = np.zeros((1,) + g.shape, np.int64), np.zeros(1, np.int64)
    K.advance(th, ph, 7, 0, n, 0, m, dt, R.SCHEMES["exact"], *p.kernel_args, p.lam, 0, 0, c, o, *_gargs(g),
              KR.zig_tables().to_numpy(), 1)
    assert np.abs(th).max() < 1e-3 * p.beta                             # never near contact
    var = m * p.lam**2 * dt
    z_mean = ph.mean() / math.sqrt(var / n)
    z_var = (np.var(ph, ddof=1) / var - 1.0) / math.sqrt(2.0 / (n - 1))
    assert abs(z_mean) < 4.5 and abs(z_var) < 4.5, (z_mean, z_var)
