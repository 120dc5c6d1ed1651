"""Monte Carlo ensembles: counter RNG (kernel == numpy twin), ensemble kernel == twin, exact solutions
(linear oscillator moments, ε = 0 stationary PDF), reproducibility, checkpoint/resume, CLI errors.

Runs on the CPU backend (fixture ``ti_cpu``); the whole file takes well under a minute on 2 cores.
"""
import math

import numpy as np
import pytest
from scipy import stats
from scipy.linalg import expm

from taichi_gear import cli
from taichi_gear.grid import Grid, default_grid
from taichi_gear.initial import GaussInit, parse_init
from taichi_gear.model import exact_stationary_pdf
from taichi_gear.ensemble.montecarlo import em_dt_max, max_paths, mc_status, run_mc
from taichi_gear.params import GearParams, ParamError, preset
from taichi_gear.reference import mc as R

Z_MAX = 4.5  # |z| bound of the statistical tests (each is a handful of z-scores)


def _kernels():
    from taichi_gear.kernels import mc as K
    from taichi_gear.kernels import rng as KR
    return K, KR


def _gargs(g):
    return (g.theta_min, 1.0 / g.dtheta, g.phi_min, 1.0 / g.dphi)


# ---- counter RNG -----------------------------------------------------------------------------------
def test_rng_kernel_equals_twin(ti_cpu):
    _, KR = _kernels()
    for seed in (0, 12345, 2**63 - 1):
        out = np.zeros((37, 53), np.uint64)
        KR.fill_bits(out, seed, 1000, 7, 1)
        key = R.path_key(seed, np.arange(1000, 1037, dtype=np.uint64))[:, None]
        ref = R.bits64(key, np.arange(7, 60, dtype=np.uint64)[None, :], 1)
        assert np.array_equal(out, ref)                       # bit for bit
        u = np.zeros((37, 53))
        KR.fill_uniforms(u, seed, 1000, 7, 0)
        assert np.array_equal(u, R.uniform(key, np.arange(7, 60, dtype=np.uint64)[None, :], 0))   # bit for bit
        z = np.zeros((37, 53))
        KR.fill_normals(z, seed, 1000, 7, 0)
        zr = R.normal(key, np.arange(7, 60, dtype=np.uint64)[None, :], 0)
        # AS241 rational functions: fused multiply-adds (and libm log/sqrt) differ by a few ulp
        assert np.all(np.abs(z - zr) <= 8 * np.spacing(np.abs(zr) + 1.0))
    # the inverse normal CDF itself, against scipy
    from scipy.special import ndtri
    p = np.concatenate([np.linspace(0, 1, 200001)[1:-1], np.logspace(-300, -2, 2000), 1 - np.logspace(-16, -2, 500)])
    assert np.max(np.abs(R.inv_normal_cdf(p) - ndtri(p)) / np.maximum(np.abs(ndtri(p)), 1e-3)) < 5e-15
    u = R.uniform(R.path_key(1, np.arange(10**5, dtype=np.uint64)), 3, 0)
    assert 0 < u.min() and u.max() < 1


def test_normals_statistics(ti_cpu):
    """1e6 normals of the step noise (counters = steps): mean 0, variance 1, kurtosis 3, no lag-1 correlation along
    steps or between neighbouring paths, none with the initial-state draws; KS vs N(0, 1); tail fraction."""
    _, KR = _kernels()
    P, S = 1000, 1000
    z = np.zeros((P, S))
    KR.fill_normals(z, 2024, 0, 0, 0)
    n = z.size
    zs = [z.mean() / math.sqrt(1 / n), (z.var() - 1) / math.sqrt(2 / n), (stats.kurtosis(z.ravel()) / math.sqrt(24 / n))]
    zs.append((z[:, 1:] * z[:, :-1]).mean() * math.sqrt(P * (S - 1)))
    zs.append((z[1:, :] * z[:-1, :]).mean() * math.sqrt((P - 1) * S))
    zi = np.zeros((P, S))
    KR.fill_normals(zi, 2024, 0, 0, 2)          # the draws that initial states use
    zs.append((z * zi).mean() * math.sqrt(n))
    assert max(abs(x) for x in zs) < Z_MAX, zs
    assert stats.kstest(z[:100].ravel(), "norm").pvalue > 1e-4
    z2 = np.zeros((P, S))
    KR.fill_normals(z2, 2025, 0, 0, 0)      # another seed: independent numbers
    assert abs((z * z2).mean() * math.sqrt(n)) < Z_MAX
    tail = np.mean(np.abs(z) > 3)                # P(|Z| > 3) = 0.0026998 (the AS241 tail branch)
    assert abs(tail - 0.0026998) < Z_MAX * math.sqrt(0.0027 / n)


def _zig_kernel_and_twin(P=1000, S=1000, seed=2024, draw=0):
    _, KR = _kernels()
    Z = KR.zig_tables().to_numpy()
    z = np.zeros((P, S))
    KR.fill_normals_zig(z, seed, 0, 0, draw, Z)
    key = R.path_key(seed, np.arange(P, dtype=np.uint64))[:, None]
    return z, R.normal(key, np.arange(S, dtype=np.uint64)[None, :], draw, "ziggurat")


def test_ziggurat_kernel_equals_twin(ti_cpu):
    """1e6 ziggurat normals (kernel) against the twin: the same accept/reject decisions (equal but for a few ulp
    of libm's log/exp on the tail; a different decision would differ by O(1)); and on words forced into the slow
    paths (wedge of every layer, the tail): the same numbers."""
    from taichi_gear.numerics import ZIG_LAYERS, ZIG_X
    _, KR = _kernels()
    from taichi_gear.ensemble.montecarlo import NORMALS
    assert KR.NORMALS == NORMALS
    z, zr = _zig_kernel_and_twin()
    assert np.all(np.abs(z - zr) <= 4 * np.spacing(np.abs(zr))), np.abs(z - zr).max()
    assert np.mean(z == zr) > 0.999                    # bit for bit but for the tail (|Z| > r: 2.6e-4 of the draws)
    # words whose fast test fails: layer i, abscissa in [X[i+1], X[i]) (the wedge; for layer 0 the tail)
    rng = np.random.default_rng(3)
    n = 200_000
    lay = rng.integers(0, ZIG_LAYERS, n).astype(np.uint64)
    X = np.array(ZIG_X)
    ratio = X[lay.astype(int) + 1] / X[lay.astype(int)]
    u = ratio + (1 - ratio) * rng.random(n)
    m52 = np.minimum(np.floor(u * 2.0**52), 2.0**52 - 1).astype(np.uint64)
    sign = rng.integers(0, 2, n).astype(np.uint64) * np.uint64(ZIG_LAYERS)        # the bit above the layer index
    b = (m52 << np.uint64(12)) | lay | sign
    assert np.all(X[lay.astype(int)] * (b >> np.uint64(12)).astype(float) * 2.0**-52 >= X[lay.astype(int) + 1])
    zk = np.zeros(n)
    KR.zig_of_bits(zk, b, KR.zig_tables().to_numpy())
    zt = R.zig_from_bits(b)
    assert np.all(np.abs(zk - zt) <= 8 * np.spacing(np.abs(zt))), np.abs(zk - zt).max()
    assert np.all(np.isfinite(zk)) and np.all(np.signbit(zk) == (sign != 0))


def test_ziggurat_statistics(ti_cpu):
    """1e6 ziggurat normals of the step noise: mean 0, variance 1, E Z⁴ = 3 (z-scores from their standard errors
    1/√n, √(2/n), √(96/n)), no lag-1 correlation along steps or paths, none with the initial-state draws;
    KS and a 200-bin equiprobable chi-square against Φ; P(|Z| > 3), P(|Z| > r = 4.04) (the tail sampler) and
    P(|Z| > 4) within their binomial standard errors."""
    from taichi_gear.numerics import ZIG_LAYERS, ZIG_R
    z2d, _ = _zig_kernel_and_twin()
    zi, _ = _zig_kernel_and_twin(draw=2)
    z = z2d.ravel()
    n = z.size
    P, S = z2d.shape
    zs = [z.mean() * math.sqrt(n), (np.mean(z * z) - 1) / math.sqrt(2 / n), (np.mean(z**4) - 3) / math.sqrt(96 / n),
          (z2d[:, 1:] * z2d[:, :-1]).mean() * math.sqrt(P * (S - 1)),
          (z2d[1:, :] * z2d[:-1, :]).mean() * math.sqrt((P - 1) * S), (z2d * zi).mean() * math.sqrt(n)]
    assert max(abs(x) for x in zs) < Z_MAX, zs
    assert stats.kstest(z, "norm").pvalue > 1e-4
    k = 200
    obs = np.bincount(np.minimum((stats.norm.cdf(z) * k).astype(int), k - 1), minlength=k)
    assert stats.chisquare(obs).pvalue > 1e-4
    for c in (3.0, ZIG_R, 4.0):
        q = 2 * stats.norm.sf(c)
        assert abs(np.mean(np.abs(z) > c) - q) < Z_MAX * math.sqrt(q * (1 - q) / n), c
    # the tail sampler alone: |Z| beyond r, conditional law (Φ(−|z|)/Φ(−r)) by KS
    _, KR = _kernels()
    Zt = KR.zig_tables().to_numpy()
    b = R.path_key(9, np.arange(400_000, dtype=np.uint64)) & ~np.uint64(ZIG_LAYERS - 1)   # layer 0: tail when x >= r
    zt = np.zeros(b.size)
    KR.zig_of_bits(zt, b, Zt)
    x0 = (b >> np.uint64(12)).astype(float) * 2.0**-52 * Zt[0, 0]
    tail = np.abs(zt[x0 >= ZIG_R])
    assert tail.size > 15000
    sf = lambda x: stats.norm.sf(x) / stats.norm.sf(ZIG_R)  # noqa: E731
    assert stats.kstest(tail, lambda x: 1 - sf(x)).pvalue > 1e-4
    assert tail.min() > ZIG_R


# ---- ensemble kernel vs numpy twin -----------------------------------------------------------------
@pytest.mark.parametrize("scheme,gen", [("exact", "ziggurat"), ("rk4", "ziggurat"), ("exact", "icdf")])
def test_kernel_matches_twin(ti_cpu, scheme, gen):
    K, KR = _kernels()
    Z, zig = KR.zig_tables().to_numpy(), int(gen == "ziggurat")
    p = preset("table1")
    g = default_grid(p, (32, 24))
    ini = GaussInit(mt=p.beta, mp=0.0, st=4e-4, sp=3e-3)   # across the upper edge, fast: many crossings
    n, seed, dt, steps = 256, 99, 0.05, 30
    th = np.zeros(n); ph = np.zeros(n)
    K.init_paths(th, ph, seed, 0, ini.mt, ini.mp, ini.st, ini.sp, Z, zig)
    th0, ph0 = R.init_paths(n, seed, ini, gen=gen)
    np.testing.assert_allclose(th, th0, rtol=0, atol=1e-14 * (abs(ini.mt) + ini.st))
    np.testing.assert_allclose(ph, ph0, rtol=0, atol=1e-14 * (abs(ini.mp) + ini.sp))
    counts = np.zeros((4,) + g.shape, np.int64); out = np.zeros(4, np.int64)
    code = R.SCHEMES[scheme]
    K.advance(th, ph, seed, 0, n, 0, steps, dt, code, *p.kernel_args, p.lam, 10, 2, counts, out, *_gargs(g), Z, zig)
    tr, pr, cr, orr = R.advance(th0, ph0, p, seed=seed, s0=0, nsteps=steps, dt=dt, scheme=scheme, grid=g, hist_from=10,
                                hist_stride=2, counts=np.zeros_like(counts), outside=np.zeros_like(out), gen=gen)
    assert np.abs(th - tr).max() < 1e-13 * p.beta * 10
    assert np.abs(ph - pr).max() < 1e-13 * 1e-2
    assert counts.sum() + out.sum() == n * 11
    assert np.abs(counts - cr).sum() <= 4 and np.abs(out - orr).sum() <= 4   # a sample on a cell edge may flip
    assert (np.abs(th) > p.beta).mean() > 0.05                                # the test really visits contact


def test_em_step_matches_twin(ti_cpu):
    K, KR = _kernels()
    p = preset("fast-relax")
    dt = 1e-5
    assert dt <= em_dt_max(p)
    g = default_grid(p, (16, 16))
    rng = np.random.default_rng(0)
    th = rng.normal(p.beta, 1e-3, 64); ph = rng.normal(0, 1e-2, 64)
    th0, ph0 = th.copy(), ph.copy()
    c = np.zeros((1,) + g.shape, np.int64); o = np.zeros(1, np.int64)
    K.advance(th, ph, 5, 0, 64, 0, 20, dt, R.SCHEMES["em"], *p.kernel_args, p.lam, 0, 0, c, o, *_gargs(g),
              KR.zig_tables().to_numpy(), 0)
    tr, pr, _, _ = R.advance(th0, ph0, p, seed=5, s0=0, nsteps=20, dt=dt, scheme="em")
    np.testing.assert_allclose(th, tr, rtol=1e-13, atol=1e-18)
    np.testing.assert_allclose(ph, pr, rtol=1e-12, atol=1e-17)


def test_histogram_kernel_matches_twin(ti_cpu):
    K, _ = _kernels()
    g = Grid(theta_min=-1.0, theta_max=1.0, n_theta=10, phi_min=-2.0, phi_max=2.0, n_phi=8)
    rng = np.random.default_rng(1)
    th = np.concatenate([rng.uniform(-1.2, 1.2, 5000), [-1.0, 1.0, 0.0, np.nan, 0.2]])
    ph = np.concatenate([rng.uniform(-2.4, 2.4, 5000), [0.0, 0.0, 2.0, 0.0, np.inf]])
    n = len(th)
    c = np.zeros((3,) + g.shape, np.int64); o = np.zeros(3, np.int64)
    K.histogram(th, ph, 0, n, 0, 3, c, o, *_gargs(g))
    lane = np.arange(n) * 3 // n
    cr, orr = R.histogram(th, ph, g, 3, lane)
    assert np.array_equal(c, cr) and np.array_equal(o, orr)
    assert c.sum() + o.sum() == n
    # against numpy's histogram2d for the points strictly inside
    inside = (np.abs(th) < 1) & (np.abs(ph) < 2)
    h, _, _ = np.histogram2d(th[inside], ph[inside], bins=g.shape, range=[[-1, 1], [-2, 2]])
    assert np.array_equal(c.sum(0), h.astype(np.int64) + _edge_extra(g, th, ph))


def _edge_extra(g, th, ph):
    """Cells receiving the points on the lower edges (Θ = −1 or Φ = −2 lie inside, Θ = 1 or Φ = 2 outside)."""
    e = np.zeros(g.shape, np.int64)
    e[0, 4] += 1   # (−1, 0)
    return e


# ---- run_mc: reproducibility, resume, bookkeeping ---------------------------------------------------
SMALL = dict(dt=0.05, paths=3000, flow="exact", progress=False, batches=4)


def _small_grid():
    p = preset("table1")
    return p, default_grid(p, (32, 24))


def test_seed_reproducible_and_bookkeeping(ti_cpu):
    p, g = _small_grid()
    a = run_mc(p, g, periods=2, seed=1, **SMALL)
    b = run_mc(p, g, periods=2, seed=1, **SMALL)
    c = run_mc(p, g, periods=2, seed=2, **SMALL)
    assert a.status == "ok", a.message
    for k in ("pdf", "pdf_mean", "snapshots", "pdf_batches"):
        assert np.array_equal(a.arrays[k], b.arrays[k])
    assert not np.array_equal(a.arrays["pdf"], c.arrays["pdf"])
    A = g.cell_area
    assert g.mass(a.arrays["pdf"]) + a.arrays["mass_outside"] == pytest.approx(1.0, abs=1e-12)
    assert g.mass(a.arrays["pdf_mean"]) + a.arrays["mass_outside_mean"] == pytest.approx(1.0, abs=1e-12)
    assert np.allclose(a.arrays["pdf_batches"].mean(0), a.arrays["pdf"], rtol=0, atol=1e-9 / A)  # equal batches
    assert list(a.arrays["snapshot_times"]) == [0.0, 1.0, 2.0]
    # every path finite: the region counts cover all of them
    assert int(a.arrays["nan_paths"]) == 0 and a.meta["nan_paths"] == 0
    assert a.arrays["region_mass"].sum() == pytest.approx(1.0, abs=1e-15)
    np.testing.assert_array_equal(a.arrays["snapshots"][-1], a.arrays["pdf"])
    assert a.arrays["samples_mean_batches"].sum() == 3000 * 20
    # the t = 0 snapshot is the initial GaussInit (chi-square on the populated cells)
    init = parse_init(None, p)
    expected = init.pdf(g) * A * 3000
    obs = a.arrays["snapshots"][0] * A * 3000
    m = expected > 5
    chi2 = ((obs[m] - expected[m]) ** 2 / expected[m]).sum()
    assert stats.chi2.sf(chi2, m.sum() - 1) > 1e-4


def test_mc_status_counts_nan_paths_apart():
    """NaN paths (a step past MAX_SEGMENTS crossings) are reported on their own: any is a warning, more than 1 %
    unreliable; samples off the grid give a warning, more than 1 % (trust.MASS_UNRELIABLE) unreliable; an
    infinite metric is unreliable, a NaN one (not measured) is not, nor the mean time between events never seen."""
    assert mc_status(0.0, 0.0, 0, 1000) == ("ok", "")
    st, msg = mc_status(0.0, 0.0, 3, 1000)
    assert st == "warning" and "3 of 1000 paths" in msg and "NaN" in msg
    assert mc_status(0.0, 0.0, 11, 1000)[0] == "unreliable"
    st, msg = mc_status(0.005, 0.0, 0, 1000)
    assert st == "warning" and "fell off the grid" in msg and "NaN" not in msg
    assert mc_status(0.005, 0.0, 20, 1000)[0] == "unreliable"
    st, msg = mc_status(0.52, 0.0, 0, 1000)            # the PI rule: more than 1 % off the box is unreliable
    assert st == "unreliable" and "does not hold the PDF" in msg
    st, msg = mc_status(0.0, 0.0, 0, 1000, metrics=dict(dte_rms=float("inf"), force_mean=1.0, force_rms=float("nan")))
    assert st == "unreliable" and "dte_rms" in msg and "force_mean" not in msg and "force_rms" not in msg
    # a gear that never separates: the mean time between separations is infinite by definition, not an overflow
    inf = float("inf")
    assert mc_status(0.0, 0.0, 0, 1000, metrics=dict(separations_per_period=0.0,
                                                      mean_time_between_separations=inf)) == ("ok", "")
    st, msg = mc_status(0.0, 0.0, 0, 1000, metrics=dict(separations_per_period=0.5, mean_time_between_separations=inf))
    assert st == "unreliable" and "mean_time_between_separations" in msg


def test_resume_bit_identical(ti_cpu, tmp_path):
    p, g = _small_grid()
    full = run_mc(p, g, periods=4, seed=3, **SMALL)
    d = tmp_path / "run"
    half = run_mc(p, g, periods=2, seed=3, out_dir=d, checkpoint_every=1, **SMALL)
    assert (d / "checkpoint.npz").exists() and half.status == "ok"
    res = run_mc(p, g, periods=4, seed=3, out_dir=d, resume=True, **SMALL)
    assert "resumed from period 2" in res.message
    for k, v in full.arrays.items():
        assert np.array_equal(v, res.arrays[k], equal_nan=True), k
    with pytest.raises(ParamError, match="^resume: .*seed 3 in the checkpoint, 4 now"):
        run_mc(p, g, periods=4, seed=4, out_dir=d, resume=True, **SMALL)
    with pytest.raises(ParamError, match="^periods = 3"):
        run_mc(p, g, periods=3, seed=3, out_dir=d, resume=True, **SMALL)


def test_resume_after_crash_mid_run(ti_cpu, tmp_path, monkeypatch):
    """A run killed after its period-3 checkpoint (inside a 2-period average window) resumes to the same result."""
    from taichi_gear.kernels import mc as K
    p, g = _small_grid()
    kw = dict(periods=4, seed=8, mean_periods=2, **SMALL)
    full = run_mc(p, g, **kw)
    d = tmp_path / "crash"
    real = K.histogram

    def crash_at_final(*a):
        if a[5] == SMALL["batches"]:          # the final, batched histogram: after the period-3 checkpoint
            raise KeyboardInterrupt
        return real(*a)

    monkeypatch.setattr(K, "histogram", crash_at_final)
    with pytest.raises(KeyboardInterrupt):
        run_mc(p, g, out_dir=d, checkpoint_every=1, **kw)
    monkeypatch.setattr(K, "histogram", real)
    res = run_mc(p, g, out_dir=d, checkpoint_every=1, resume=True, **kw)
    assert "resumed from period 3" in res.message
    for k, v in full.arrays.items():
        assert np.array_equal(v, res.arrays[k], equal_nan=True), k


def test_bad_input_refused_before_kernels():
    p, g = _small_grid()
    cases = [(dict(dt=0.03), "^dt = "), (dict(dt=-0.1), "^dt = "), (dict(paths=0), "^paths = "),
             (dict(paths=10**15), "^paths = "), (dict(flow="em"), "^dt = "), (dict(seed=-1), "^seed = "),
             (dict(snapshot_times=[0.33]), "^snapshot_times: "), (dict(mean_periods=5), "^mean_periods = "),
             (dict(init="gauss:1,0,1e-5,1e-5"), "^init "), (dict(resume=True), "resume need an output directory"),
             (dict(flow="euler"), "^flow = "), (dict(mean_phases=3), "^mean_phases = ")]
    for kw, name in cases:
        args = dict(dt=0.05, periods=2, paths=100, progress=False)
        args.update(kw)
        with pytest.raises(ParamError, match=name):
            run_mc(p, g, **args)
    assert 1000 < max_paths(g) < 10**11
    with pytest.raises(ParamError, match=r"dt <= "):
        run_mc(p, g, dt=0.01, periods=1, paths=10, flow="em")


def test_cli_mc(ti_cpu, tmp_path, capsys):
    from taichi_gear.io import read_result
    d = tmp_path / "mc"
    rc = cli.main(["mc", "--grid", "16x16", "--paths", "500", "--periods", "1", "--dt", "0.1", "--quiet",
                   "--snapshots", "0,0.5,1", "--out", str(d)])
    text = capsys.readouterr()
    assert rc == 0, text.err
    arrays, meta = read_result(d)
    assert "mc: gear: mesh force mean" in text.out and meta["gear"]["window"] == [0.0, 1.0]
    assert meta["gear"]["counts_window"] == [0.0, 1.0]
    # the table stepper's counters (1 period): the rates in meta are the per-path counts of the arrays, and exits
    # minus entries of a contact are [in it at t = 0] − [in it at the end], so with the end regions they give the
    # fraction that started in contact: binomial around P(Θ0 > β), P(Θ0 < −β) of the default (Fig. 6) Gaussian
    sep, imp, end = arrays["separations_sides_mean"], arrays["impacts_sides_mean"], arrays["region_mass"]
    assert meta["gear"]["separations_per_period"] == pytest.approx(sep[0], rel=1e-12)
    assert meta["gear"]["backside_impacts_per_period"] == pytest.approx(imp[1], rel=1e-12)
    assert imp[0] > 0.1 and sep[0] > 0.1     # the counters are exercised (measured 0.91 entries, 0.75 exits per path)
    p, ini, n = preset("table1"), parse_init(None, preset("table1")), 500
    for started, q in ((sep[0] - imp[0] + end[2], stats.norm.sf((p.beta - ini.mt) / ini.st)),
                       (sep[1] - imp[1] + end[0], stats.norm.cdf((-p.beta - ini.mt) / ini.st))):
        assert abs(started - q) < Z_MAX * math.sqrt(q * (1 - q) / n) + 1e-12, (started, q)
    for k in ("theta", "phi", "pdf", "pdf_mean", "snapshots", "snapshot_times", "marg_theta", "marg_phi",
              "paths", "pdf_batches", "mass_outside"):
        assert k in arrays, k
    assert meta["method"] == "mc" and meta["seed"] == 0 and meta["arch"] and meta["timings"]["wall_s"] > 0
    capsys.readouterr()
    for argv in (["--dt", "0.03"], ["--paths", "0"], ["--paths", str(10**15)], ["--flow", "em"], ["--set", "kappa=-1"],
                 ["--grid", "4x4"], ["--seed", "-3"]):
        assert cli.main(["mc", "--out", str(tmp_path / "x"), "--quiet"] + argv) == 2, argv
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith("taichi-gear: error:"), (argv, err)


# ---- exact solutions --------------------------------------------------------------------------------
LIN = GearParams(beta=6e-4, delta=0.5, eps=0.5, kappa=10.0, lam=0.05)   # Θ* − β = 4πδ/2κ = 0.31 >> amplitude
LIN_INIT = GaussInit(mt=6e-4 + 0.314 + 0.05, mp=0.1, st=0.01, sp=0.02)


def linear_moments(p, init, t):
    """Mean and covariance of the contact-region linear SDE at time t (exact).

    dY = (A Y + f + e ε cos 2πt) dt + b dW, A = [[0, 1], [−2κ, −δ]], f = (0, 4πδ + 2κβ), e = b/λ = (0, 1).
    Mean: the augmented linear ODE z = (Θ, Φ, cos 2πt, sin 2πt, 1), z' = M z, z(t) = expm(M t) z0.
    Covariance: Σ(t) = e^{At} Σ0 e^{Aᵀt} + ∫0^t e^{As} b bᵀ e^{Aᵀs} ds, the integral by Van Loan's
    block-matrix exponential.
    """
    A = np.array([[0.0, 1.0], [-2 * p.kappa, -p.delta]])
    M = np.zeros((5, 5))
    M[:2, :2] = A
    M[1, 2] = p.eps
    M[1, 4] = 4 * math.pi * p.delta + 2 * p.kappa * p.beta
    M[2, 3] = -2 * math.pi
    M[3, 2] = 2 * math.pi
    z = expm(M * t) @ np.array([init.mt, init.mp, 1.0, 0.0, 1.0])
    Q = np.diag([0.0, p.lam**2])
    F = expm(np.block([[-A, Q], [np.zeros((2, 2)), A.T]]) * t)
    E = expm(A * t)
    S = E @ np.diag([init.st**2, init.sp**2]) @ E.T + F[2:, 2:].T @ F[:2, 2:]
    return z[:2], S


@pytest.mark.parametrize("normal", ["ziggurat", "icdf"])
def test_linear_oscillator_moments(ti_cpu, normal):
    """Paths kept in upper contact: mean and covariance at t = 2 against the exact linear SDE.

    Δt = 0.005: the RKM noise increment at step ends biases the covariance by O(Δt) relative, < 0.3 z here
    (computed from the exact discrete recursion); the exact flow makes the mean exact for any Δt."""
    p, ini, t, N = LIN, LIN_INIT, 2.0, 20000
    g = Grid(theta_min=p.beta, theta_max=0.8, n_theta=16, phi_min=-0.6, phi_max=0.6, n_phi=16)
    res = run_mc(p, g, dt=0.005, periods=int(t), paths=N, seed=11, init=ini, flow="exact", progress=False,
                 keep_paths=True, snapshot_times=[0, t], normal=normal)
    assert res.meta["normal"] == normal
    th, ph = res.arrays["theta_paths"], res.arrays["phi_paths"]
    assert th.min() > p.beta + 0.1                       # never left contact (margin >> one step of motion)
    m, S = linear_moments(p, ini, t)
    Y = np.stack([th, ph])
    mhat, Shat = Y.mean(1), np.cov(Y)
    z_mean = (mhat - m) / np.sqrt(np.diag(S) / N)
    se = np.sqrt((np.outer(np.diag(S), np.diag(S)) + S**2) / N)
    z_cov = ((Shat - S) / se)[np.triu_indices(2)]
    z = np.concatenate([z_mean, z_cov])
    print("linear oscillator z-scores (mean Θ, Φ; cov ΘΘ, ΘΦ, ΦΦ):", np.round(z, 2))
    assert np.abs(z).max() < Z_MAX, z


@pytest.mark.parametrize("normal", ["ziggurat", "icdf"])
def test_stationary_pdf_chi_square(ti_cpu, normal):
    """ε = 0, fast-relax (δ = 3e-2) with λ raised to 1e-2 so that the stationary PDF spreads over free play
    and both contacts (with the preset's λ = 1e-3 it sits e^-18 away from the free play). After 100 periods
    (e^{-δt} = 0.05 of the initial discrepancy; Δt = 0.1, the exact flow, RKM bias O(δΔt) = 0.3 %) the final
    histogram of N independent paths against model.exact_stationary_pdf:
    chi-square on coarse bins (cells merged 4x4, bins with expected count < 5 pooled with the off-grid mass).
    The grid reaches 6σ beyond the contact equilibria, so the exact mass off it is < 1e-8."""
    p = preset("fast-relax").replace(lam=1e-2)
    sp, stt = p.sigma_phi, p.sigma_theta
    g = Grid(theta_min=-p.beta - 6 * stt, theta_max=p.beta + p.contact_offset + 6 * stt, n_theta=48,
             phi_min=-6 * sp, phi_max=6 * sp, n_phi=32)
    N = 10000
    init = GaussInit(mt=0.0, mp=0.0, st=1e-3, sp=sp)
    res = run_mc(p, g, dt=0.1, periods=100, paths=N, seed=5, init=init, flow="exact", progress=False, normal=normal)
    counts = np.rint(res.arrays["pdf"] * N * g.cell_area)
    # exact cell masses: the exact PDF on a 4x refined grid (normalised there), summed over sub-cells
    r = 4
    sub = Grid(theta_min=g.theta_min, theta_max=g.theta_max, n_theta=r * g.n_theta,
               phi_min=g.phi_min, phi_max=g.phi_max, n_phi=r * g.n_phi)
    ex = exact_stationary_pdf(sub.theta, sub.phi, p) * sub.cell_area
    exp_counts = ex.reshape(g.n_theta, r, g.n_phi, r).sum(axis=(1, 3)) * N
    obs_c = counts.reshape(12, 4, 8, 4).sum(axis=(1, 3)).ravel()
    exp_c = exp_counts.reshape(12, 4, 8, 4).sum(axis=(1, 3)).ravel()
    big = exp_c >= 5
    o = np.append(obs_c[big], obs_c[~big].sum() + (N - counts.sum()))
    e = np.append(exp_c[big], exp_c[~big].sum() + (N - exp_counts.sum()))
    chi2 = ((o - e) ** 2 / e).sum()
    pval = stats.chi2.sf(chi2, len(o) - 1)
    print(f"stationary chi-square: {chi2:.1f} on {len(o) - 1} dof, p = {pval:.3g}")
    assert pval > 1e-3
    # region masses of the N final states against the exact ones (Θ-marginal ∝ exp(−2δV(Θ)/λ²), by quadrature)
    from scipy.integrate import quad
    from taichi_gear.model import potential
    a, vmin = 2 * p.delta / p.lam**2, float(potential(p.beta + p.contact_offset, p))
    f = lambda t: math.exp(-a * (float(potential(t, p)) - vmin))  # noqa: E731
    ex = np.array([quad(f, -0.05, -p.beta)[0], quad(f, -p.beta, p.beta)[0], quad(f, p.beta, 0.05)[0]])
    ex /= ex.sum()
    z = (res.arrays["region_mass"] - ex) / np.sqrt(ex * (1 - ex) / N)
    print("region masses lower/free/upper: MC", np.round(res.arrays["region_mass"], 4), "exact", np.round(ex, 4),
          "z", np.round(z, 2))
    assert np.abs(z).max() < Z_MAX and ex.min() > 0.05   # all three regions populated and right


# ---- gear metrics (meta["gear"]) ---------------------------------------------------------------------
def test_gear_force_balance_in_permanent_contact(ti_cpu):
    """Permanent contact with κ(t) (direct stepper): started at the exact periodic orbit (the mean of
    ``stiffness.periodic_gaussian`` at t = 0), the ensemble mean stays on it (linear contact dynamics), so the
    period-mean mesh force over the last period equals the drive torque 4πδ within the sampling error; the
    direct stepper counts no crossings and says so."""
    from taichi_gear.linear import periodic_gaussian
    p = GearParams(delta=3e-2, eps=1e-3, lam=1e-3, kappa_amp=0.3, kappa_phase=0.7)
    pg = periodic_gaussian(p, K=16)
    sd = np.sqrt(np.diag(pg.cov[0]))
    ini = GaussInit(mt=pg.mean[0, 0], mp=pg.mean[0, 1], st=sd[0], sp=sd[1])
    g = Grid(theta_min=pg.mean[:, 0].min() - 8 * sd[0], theta_max=pg.mean[:, 0].max() + 8 * sd[0], n_theta=24,
             phi_min=-0.05, phi_max=0.05, n_phi=16)
    n = 4000
    r = run_mc(p, g, dt=1 / 16, periods=1, paths=n, seed=2, init=ini, progress=False, batches=2, stepper="direct")
    gm = r.meta["gear"]
    assert r.meta["stepper"] == "direct" and gm["window"] == [0.0, 1.0] and gm["phases"] == 16
    se = math.sqrt(gm["force_rms"] ** 2 - gm["force_mean"] ** 2) / math.sqrt(n)    # phases correlated: an upper bound
    assert abs(gm["force_mean"] - gm["force_static"]) < Z_MAX * se and se < 0.01 * gm["force_static"]
    th_s = p.beta + 2 * math.pi * p.delta / p.kappa
    assert abs(gm["dte_mean"] - (pg.mean[:, 0] - th_s).mean()) < Z_MAX * sd[0] / math.sqrt(n)
    assert gm["separations_per_period"] is None and gm["backside_impacts_per_period"] is None
    assert "direct stepper" in gm["note_counts"] and gm["quantile_samples_per_phase"] == n


def test_gear_quantiles_are_exact_sample_quantiles(ti_cpu):
    """One step per period: the force quantiles are the inverse empirical CDF of 2κB(Θ) of the final states
    (numpy's 'inverted_cdf'), no binning; mean and rms are the sample moments."""
    g = default_grid(preset("table1"), (16, 16))
    r = run_mc(preset("table1"), g, dt=1.0, periods=2, paths=501, seed=4, keep_paths=True, progress=False, batches=1)
    gm = r.meta["gear"]
    p = preset("table1")
    F = 2 * p.kappa * np.clip(np.abs(r.arrays["theta_paths"]) - p.beta, 0, None) * np.sign(r.arrays["theta_paths"])
    assert gm["phases"] == 1 and gm["times"] == [2.0]
    np.testing.assert_array_equal([gm["force_q50"], gm["force_q99"], gm["force_q999"]],
                                  np.quantile(F, [0.5, 0.99, 0.999], method="inverted_cdf"))
    assert math.isclose(gm["force_mean"], F.mean(), rel_tol=1e-12)
    assert math.isclose(gm["force_rms"], math.sqrt((F * F).mean()), rel_tol=1e-12)


def test_gear_separations_match_the_pi_flux(ti_cpu):
    """Frequent separations (λ = 5e-3: σΘ ≈ the static deflection 2πδ/κ): the table stepper's exits from Θ > β and
    entries into Θ < −β per period over [0, 2] against the time mean over [0, 2] of the probability flux of PI
    from the same initial PDF (``gear_metrics`` of each PDF, trapezoid in time), within Z_MAX ensemble standard
    errors plus PI's resolution error (measured 64x48 vs 144x96: 0.35 %, 0.4 %; allowed 1 %)."""
    from taichi_gear.metrics import gear_metrics, region_masses
    from taichi_gear.density.pathint import run_pi
    p = GearParams(delta=3e-2, eps=1e-3, lam=5e-3)
    ini = GaussInit(mt=p.beta + 2 * math.pi * p.delta / p.kappa, mp=0.0, st=1.4e-3, sp=0.02)
    g = Grid(theta_min=-5e-3, theta_max=1.1e-2, n_theta=64, phi_min=-0.11, phi_max=0.11, n_phi=48)
    q = run_pi(p, g, dt=0.05, periods=2, init=ini, progress=False, snapshots_per_period=20, diagnostics=False)
    flux = np.array([[gear_metrics(s[None], [t], g.theta, g.phi, p)[k]
                      for k in ("separations_per_period", "backside_impacts_per_period")]
                     for s, t in zip(q.arrays["snapshots"], q.arrays["snapshot_times"])])
    ref = np.trapezoid(flux, q.arrays["snapshot_times"], axis=0) / 2.0
    r = run_mc(p, g, dt=0.01, periods=2, paths=20000, seed=3, init=ini, progress=False, batches=2)
    gm = r.meta["gear"]
    assert r.meta["stepper"] == "table" and gm["counts_window"] == [0.0, 2.0]
    assert gm["separations_per_period"] > 0.5 and gm["backside_impacts_per_period"] > 0.1    # frequent
    for k, e, pi in (("separations_per_period", "separations_std_error", ref[0]),
                     ("backside_impacts_per_period", "backside_impacts_std_error", ref[1])):
        assert abs(gm[k] - pi) < Z_MAX * gm[e] + 0.01 * pi, (k, gm[k], gm[e], pi)
    assert gm["separations_total"] == round(gm["separations_per_period"] * 2 * 20000)
    assert math.isclose(gm["mean_time_between_separations"], 1 / gm["separations_per_period"])
    # P(Θ <= β) at the end (phase 0) against PI's last snapshot, within Z_MAX binomial errors plus 1 % resolution
    free_pi = 1.0 - region_masses(q.arrays["snapshots"][-1], g.theta, g.phi, p.beta)["upper"]
    q0 = gm["free_at_cycle_start"]
    assert abs(q0 - free_pi) < Z_MAX * math.sqrt(q0 * (1 - q0) / 20000) + 0.01 * free_pi, (q0, free_pi)
    assert gm["contact_loss_per_cycle"] == pytest.approx(1 - (1 - q0) * math.exp(-gm["separations_per_period"]))
    assert 0 < gm["contact_loss_per_cycle_std_error"] < 0.05


def test_gear_sample_errors_against_the_spread_of_independent_ensembles():
    """ensemble.gear_samples.sample_errors: the standard errors of the mean force, the transmission error's mean
    and rms and the force quantiles of one ensemble against the spread of the same figures over 40 independent
    ensembles of the same size (a ratio within 0.6..1.6, the scatter of a standard deviation from 40 draws being
    about 11 %); the dynamic factor's is its quantile's over 4πδ."""
    from taichi_gear.ensemble.gear_samples import sample_errors
    from taichi_gear.metrics import sample_quantiles
    rng = np.random.default_rng(7)
    p = GearParams()
    static = 4 * math.pi * p.delta

    def ensemble(n=4000, G=4):
        d = rng.normal(2e-5, 6e-5, (G, n))                       # transmission-error-like samples per phase
        F = np.maximum(d + 3e-5, 0.0) * 2 * p.kappa              # a force-like, partly zero sample
        sums = np.stack([np.full(G, n), F.sum(1), (F * F).sum(1), d.sum(1), (d * d).sum(1), (d ** 4).sum(1),
                         np.zeros(G), np.zeros(G)], axis=1)                 # the columns of GearSamples.sums
        Fa, W = F.ravel(), np.full(G * n, 1.0 / (G * n))
        force = dict(force_mean=float(F.mean()), dte_mean=float(d.mean()), dte_rms=float(np.sqrt((d * d).mean())),
                     force_quantiles=sample_quantiles(Fa, W))
        return force, sample_errors(sums, Fa, W, force, static)
    draws = [ensemble() for _ in range(40)]
    err = draws[0][1]
    for key, pick in (("force_mean", lambda f: f["force_mean"]), ("dte_mean", lambda f: f["dte_mean"]),
                      ("dte_rms", lambda f: f["dte_rms"]), ("force_q50", lambda f: f["force_quantiles"][0]),
                      ("force_q99", lambda f: f["force_quantiles"][1])):
        spread = np.std([pick(f) for f, _ in draws], ddof=1)
        assert 0.6 < err[f"{key}_std_error"] / spread < 1.6, (key, err[f"{key}_std_error"], spread)
    assert err["dynamic_factor_std_error"] == pytest.approx(err["force_q999_std_error"] / static)


def test_gear_samples_region_masses_are_the_period_mean_fractions():
    """GearSamples counts per gear phase the paths in Θ <= β and Θ < −β: region_masses_of gives the period means of
    the three fractions (they add to 1) and binomial standard errors; the summary of a Monte Carlo result takes them
    as P(contact loss) and P(back-side contact) with those errors."""
    from taichi_gear.analysis.summary import summary
    from taichi_gear.ensemble.gear_samples import GearSamples, region_masses_of
    p = GearParams()
    rng = np.random.default_rng(3)
    gs = GearSamples(p, n_total=100, spp=4, dt=0.25, paths=5000)
    ths = [rng.normal(p.beta, 2 * p.beta, 5000) for _ in gs.steps]
    for step, th in zip(gs.steps, ths):
        gs.add(step, th, 0)
    m = region_masses_of(gs.sums)
    up = np.mean([np.mean(t > p.beta) for t in ths])
    low = np.mean([np.mean(t < -p.beta) for t in ths])
    assert m["mass_upper"] == pytest.approx(up) and m["mass_lower"] == pytest.approx(low)
    assert m["mass_free"] == pytest.approx(1 - up - low)
    assert m["mass_upper_std_error"] == pytest.approx(math.sqrt(up * (1 - up) / (5000 * len(ths))), rel=0.05)
    s = summary(dict(kind="mc", status="ok", message="", params=p.to_dict(), gear=m))
    assert (s["contact_loss"].value, s["contact_loss"].error) == (m["mass_free"], m["mass_free_std_error"])
    assert s["backside_contact"].value == m["mass_lower"]
