"""compare.py: L1 distances, the MC noise model (calibrated on synthetic ensembles with a known truth), the CLI.

The synthetic "MC results" below are written in the layout of ``montecarlo.run_mc`` (pdf_batches +
samples_batches) by plain numpy, so the noise model is tested against many independent replicas quickly;
``test_two_real_mc_runs_within_noise`` checks the same on real ensembles.
"""
import json
import math

import numpy as np
import pytest
from scipy.special import erf

from taichi_gear import cli
from taichi_gear.analysis import compare as C
from taichi_gear.grid import Grid
from taichi_gear.io import read_result, save_result
from taichi_gear.params import ParamError

GRID = Grid(theta_min=-3.0, theta_max=3.0, n_theta=48, phi_min=-3.0, phi_max=3.0, n_phi=40)
SIG = (0.8, 1.1)


def _cell_masses(grid, mu=(0.0, 0.0), sig=SIG):
    """Exact cell masses of an independent Gaussian on ``grid`` (normalised on the grid)."""
    def edges(lo, hi, n, m, s):
        e = np.linspace(lo, hi, n + 1)
        return np.diff(0.5 * (1 + erf((e - m) / (s * math.sqrt(2)))))
    mt = edges(grid.theta_min, grid.theta_max, grid.n_theta, mu[0], sig[0])
    mp = edges(grid.phi_min, grid.phi_max, grid.n_phi, mu[1], sig[1])
    m = np.outer(mt, mp)
    return m / m.sum()


def _hist(grid, th, ph):
    h, _, _ = np.histogram2d(th, ph, bins=grid.shape, range=[[grid.theta_min, grid.theta_max], [grid.phi_min, grid.phi_max]])
    return h.astype(np.int64)


def _fake_mc(path, rng, n_paths, *, batches=8, k=1, mu=(0.0, 0.0), grid=GRID, field="pdf_mean"):
    """Write a result with ``n_paths`` independent 'paths'; each contributes ``k`` correlated samples
    (a short random walk of step ~ one cell), i.e. over-dispersed counts like the MC period average."""
    th0 = rng.normal(mu[0], SIG[0], n_paths)
    ph0 = rng.normal(mu[1], SIG[1], n_paths)
    steps = rng.normal(0, 0.15, (n_paths, k, 2)).cumsum(1)
    th = (th0[:, None] + steps[..., 0]).ravel()
    ph = (ph0[:, None] + steps[..., 1]).ravel()
    lane = np.repeat(np.arange(n_paths) * batches // n_paths, k)
    counts = np.stack([_hist(grid, th[lane == b], ph[lane == b]) for b in range(batches)])
    samples = np.bincount(lane, minlength=batches)  # all samples, on and off the grid
    A = grid.cell_area
    pdf_b = counts / (samples[:, None, None] * A)
    pdf = counts.sum(0) / (samples.sum() * A)
    arrays = dict(theta=grid.theta, phi=grid.phi, pdf=pdf, pdf_mean=pdf, pdf_batches=pdf_b, samples_batches=samples,
                  pdf_mean_batches=pdf_b, samples_mean_batches=samples, paths=np.array(n_paths))
    save_result(path, arrays, dict(method="mc", grid=grid.to_dict(), params=dict(beta=1.0)))
    return path


def _fake_pi(path, mass, grid=GRID):
    pdf = mass / grid.cell_area
    save_result(path, dict(theta=grid.theta, phi=grid.phi, pdf=pdf, pdf_mean=pdf), dict(method="pi", grid=grid.to_dict()))
    return path


def test_l1_distances_exact_values():
    m = _cell_masses(GRID)
    d = C.l1_distances(m, m)
    assert all(v == 0 for v in d.values())
    a = np.zeros(GRID.shape); a[0, 0] = 1
    b = np.zeros(GRID.shape); b[0, 1] = 1
    d = C.l1_distances(a, b)
    assert d["joint"] == pytest.approx(2.0) and d["theta"] == pytest.approx(0.0) and d["phi"] == pytest.approx(2.0)
    # against the analysis module's independent definition (densities, h-weighted sums)
    from taichi_gear.metrics import l1_distance
    m2 = _cell_masses(GRID, mu=(0.3, -0.2))
    ref = l1_distance(m / GRID.cell_area, m2 / GRID.cell_area, GRID.theta, GRID.phi)
    ref = ref["joint"] if isinstance(ref, dict) else ref
    assert C.l1_distances(m, m2)["joint"] == pytest.approx(float(ref), rel=1e-12)


def _mixture_masses(grid, k):
    """Exact cell masses of the ``_fake_mc`` sample distribution: a Gaussian start plus a random walk of j = 1..k
    steps of sd 0.15 (an equal mixture of Gaussians with variances σ² + j·0.15²)."""
    if k == 1:
        return _cell_masses(grid, sig=tuple(math.hypot(s, 0.15) for s in SIG))
    m = sum(_cell_masses(grid, sig=tuple(math.sqrt(s**2 + j * 0.15**2) for s in SIG)) for j in range(1, k + 1))
    return m / m.sum()


@pytest.mark.parametrize("n_paths,k", [(4000, 1), (400, 1), (3000, 20)])
def test_noise_level_matches_replicas(tmp_path, n_paths, k):
    """Independent synthetic ensembles of a known process (dense; sparse: 0.2 samples per cell; over-dispersed:
    20 correlated samples per path). MC vs MC (permutation null) and MC vs the exact cell masses (parametric
    null): the observed distance / predicted H0 mean, averaged over 12 replicas, is 1 within 4 standard
    errors + 5 %."""
    rng = np.random.default_rng(7 + n_paths + k)
    exact = C.load_field(_fake_pi(tmp_path / "exact", _mixture_masses(GRID, k)))
    ratios = {(kind, lv): [] for kind in ("mc", "exact") for lv in C.LEVELS}
    rel_sd = {}
    for r in range(12):
        a = C.load_field(_fake_mc(tmp_path / f"a{r}", rng, n_paths, k=k))
        b = C.load_field(_fake_mc(tmp_path / f"b{r}", rng, n_paths, k=k))
        for kind, other in (("mc", b), ("exact", exact)):
            c = C.compare_results(a, other, n_boot=60, seed=r)
            assert c.noise_method.startswith("batch permutation" if kind == "mc" else "parametric")
            for lv in C.LEVELS:
                ratios[kind, lv].append(c.l1[lv] / c.noise[lv]["mean"])
                rel_sd[kind, lv] = c.noise[lv]["sd"] / c.noise[lv]["mean"]
    if k > 1:
        assert a.phi_disp > 1.3, "clustered samples must be detected as over-dispersed"
    else:
        assert a.phi_disp < 1.1
    for key, v in ratios.items():
        se = rel_sd[key] / math.sqrt(len(v))
        print(n_paths, k, key, round(float(np.mean(v)), 3), round(se, 3))
        assert abs(np.mean(v) - 1) < 4 * se + 0.05, (key, np.mean(v), se)


def test_unequal_sizes_parametric(tmp_path):
    """MC results of different sizes are not exchangeable: the parametric null with the pooled density is used
    and predicts the observed distance (dense regime) within 10 %."""
    rng = np.random.default_rng(5)
    ratios = []
    for r in range(8):
        a = C.load_field(_fake_mc(tmp_path / f"a{r}", rng, 4000))
        b = C.load_field(_fake_mc(tmp_path / f"b{r}", rng, 12000))
        c = C.compare_results(a, b, n_boot=60, seed=r)
        assert c.noise_method.startswith("parametric bootstrap (pooled")
        ratios.append(c.l1["joint"] / c.noise["joint"]["mean"])
    assert abs(np.mean(ratios) - 1) < 0.1, ratios


def test_mc_vs_exact_and_significance(tmp_path):
    rng = np.random.default_rng(3)
    mc = C.load_field(_fake_mc(tmp_path / "mc", rng, 5000, k=1))
    exact = C.load_field(_fake_pi(tmp_path / "pi", _mixture_masses(GRID, 1)))
    sig1 = tuple(math.hypot(s, 0.15) for s in SIG)
    shifted = C.load_field(_fake_pi(tmp_path / "pi2", _cell_masses(GRID, mu=(0.15, 0.0), sig=sig1)))
    c = C.compare_results(mc, exact)
    assert c.verdict == "within MC noise"
    assert 0.7 < c.l1["joint"] / c.noise["joint"]["mean"] < 1.3
    c2 = C.compare_results(mc, shifted)
    assert c2.verdict == "difference significant" and c2.verdicts["theta"] == "difference significant"
    assert c2.verdicts["phi"] == "within MC noise"   # the shift is in Θ only
    pp = C.compare_results(exact, shifted)
    assert pp.noise is None and pp.verdict.startswith("no sampling noise")
    cal = c.calibration[mc.label]
    assert all(0.8 < v < 1.25 for v in cal.values()), cal


def test_grid_mismatch_and_regrid(tmp_path):
    fine = Grid(theta_min=-3.0, theta_max=3.0, n_theta=96, phi_min=-3.0, phi_max=3.0, n_phi=80)
    a = C.load_field(_fake_pi(tmp_path / "coarse", _cell_masses(GRID)))
    b = C.load_field(_fake_pi(tmp_path / "fine", _cell_masses(fine), fine))
    c = C.compare_results(a, b)
    assert c.regridded and c.l1["joint"] < 1e-12          # block sums of exact cell masses are exact
    # another box: compared on the common box, on the coarser cells, the mass outside it reported
    other = Grid(theta_min=-2.0, theta_max=3.0, n_theta=48, phi_min=-3.0, phi_max=3.0, n_phi=40)
    d = C.load_field(_fake_pi(tmp_path / "other", _cell_masses(other), other))
    c = C.compare_results(a, d)
    assert (c.a.grid.theta_min, c.a.grid.theta_max, c.a.grid.n_theta) == (-2.0, 3.0, 40)   # A's cells inside B's box
    cdf = [0.5 * (1 + erf(x / (SIG[0] * math.sqrt(2)))) for x in (-3.0, -2.0, 3.0)]
    assert c.a.outside_mass == pytest.approx((cdf[1] - cdf[0]) / (cdf[2] - cdf[0]), rel=1e-9)   # A's mass in [-3, -2]
    assert c.b.outside_mass == 0.0 and "mass outside it: A 0.00" in c.regridded
    assert c.l1["joint"] < 0.01      # the same Gaussian; B's cells straddle A's, split by their overlap
    # cell counts that are not multiples of each other
    odd = Grid(theta_min=-3.0, theta_max=3.0, n_theta=50, phi_min=-3.0, phi_max=3.0, n_phi=40)
    e = C.load_field(_fake_pi(tmp_path / "odd", _cell_masses(odd), odd))
    c = C.compare_results(a, e)
    assert c.a.grid.shape == (48, 40) and c.l1["joint"] < 0.01 and c.l1["theta"] < 0.01


def test_rebin_conserves_mass_and_a_pdf_matches_its_rebinned_self(tmp_path, rng):
    fine = Grid(theta_min=-3.1, theta_max=2.9, n_theta=97, phi_min=-3.2, phi_max=3.05, n_phi=61)
    coarse = Grid(theta_min=-3.1, theta_max=2.9, n_theta=41, phi_min=-3.2, phi_max=3.05, n_phi=23)
    m = rng.random(fine.shape)
    m /= m.sum()
    wt = C.overlap_matrix(np.linspace(-3.1, 2.9, 98), np.linspace(-3.1, 2.9, 42))
    wp = C.overlap_matrix(np.linspace(-3.2, 3.05, 62), np.linspace(-3.2, 3.05, 24))
    np.testing.assert_allclose(wt.sum(0), 1.0, atol=1e-12)
    assert C.rebin(m, wt, wp).sum() == pytest.approx(1.0, abs=1e-12)
    # a PDF against itself rebinned onto the coarser grid: the comparison rebins the fine one the same way
    a = C.load_field(_fake_pi(tmp_path / "fine", m, fine))
    b = C.load_field(_fake_pi(tmp_path / "coarse", C.rebin(m, wt, wp), coarse))
    c = C.compare_results(a, b)
    assert c.a.grid.shape == coarse.shape and max(c.l1.values()) < 1e-12
    # MC counts on nested cells stay integer counts, and their total is kept
    mc = C.load_field(_fake_mc(tmp_path / "mc", rng, 3000, grid=Grid(theta_min=-3.0, theta_max=3.0, n_theta=96,
                                                                       phi_min=-3.0, phi_max=3.0, n_phi=80)))
    pi = C.load_field(_fake_pi(tmp_path / "pi", _cell_masses(GRID)))
    c = C.compare_results(mc, pi, n_boot=20)
    assert c.a.batch_counts.dtype == np.int64 and c.a.samples == mc.samples


def test_disjoint_boxes_name_the_ranges_unrounded(tmp_path):
    a = C.load_field(_fake_pi(tmp_path / "a", _cell_masses(GRID)))
    g = Grid(theta_min=2.9999999, theta_max=9.0, n_theta=48, phi_min=-3.0, phi_max=3.0, n_phi=40)
    b = C.load_field(_fake_pi(tmp_path / "b", _cell_masses(g, mu=(6.0, 0.0)), g))
    with pytest.raises(ParamError, match=r"\[-3\.0, 3\.0\] and \[2\.9999999, 9\.0\]"):
        C.compare_results(a, b)
    # ranges that differ in the 7th digit print differently in the note
    h = Grid(theta_min=-3.0000001, theta_max=3.0, n_theta=48, phi_min=-3.0, phi_max=3.0, n_phi=40)
    c = C.compare_results(a, C.load_field(_fake_pi(tmp_path / "h", _cell_masses(h), h)))
    assert "[-3.0000001, 3.0]" in c.regridded and "[-3.0, 3.0]" in c.regridded


def test_compare_cli(tmp_path, capsys):
    rng = np.random.default_rng(11)
    da = _fake_mc(tmp_path / "a", rng, 2000)
    db = _fake_pi(tmp_path / "b", _mixture_masses(GRID, 1))
    png = tmp_path / "m.png"
    assert cli.main(["compare", str(da), str(db), "--field", "pdf", "--plot", str(png), "--boot", "40"]) == 0
    out = capsys.readouterr().out
    assert "L1 joint" in out and "MC noise level" in out and "verdict: within MC noise" in out
    assert png.stat().st_size > 5000
    assert cli.main(["compare", str(da), str(tmp_path / "nothing")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no result.npz" in err[0]
    assert cli.main(["compare", str(da), str(db), "--preset", "table1"]) == 2   # takes no parameters
    assert len(capsys.readouterr().err.strip().splitlines()) == 1


def test_different_parameters_are_named(tmp_path, capsys):
    """Two results of different gears: the report names every differing parameter (and only those) and says the
    verdict is no check of one against the other; results of the same parameters get no such line."""
    rng = np.random.default_rng(5)
    da = _fake_mc(tmp_path / "a", rng, 1000)
    db = _fake_mc(tmp_path / "b", rng, 1000)
    same = C.compare_dirs(da, db, n_boot=20)
    assert same.param_diff == () and "different parameters" not in C.format_comparison(same)
    meta_b = json.loads((db / "meta.json").read_text())
    arrays, _ = read_result(db)
    save_result(db, arrays, dict(meta_b, params=dict(beta=1.0, kappa_amp=0.2), kind="mc"))
    save_result(da, read_result(da)[0], dict(json.loads((da / "meta.json").read_text()), params=dict(beta=1.0, kappa_amp=0.0)))
    c = C.compare_dirs(da, db, n_boot=20)
    assert c.param_diff == ("kappa_amp 0 vs 0.2",)
    assert "different parameters (kappa_amp 0 vs 0.2)" in C.format_comparison(c)
    assert cli.main(["compare", str(da), str(db), "--boot", "20"]) == 0
    assert "warning: the two results are of different parameters" in capsys.readouterr().out


def test_two_real_mc_runs_within_noise(ti_cpu, tmp_path):
    """Pairs of run_mc ensembles of the same system with different seeds: distance ~ predicted noise level
    (permutation null), verdict 'within MC noise' for both fields; a different initial PDF is 'difference
    significant'. Measured on 150 pairs of this configuration: z mean 0.07, sd 1.0-1.17, max 3.7."""
    from taichi_gear.grid import default_grid
    from taichi_gear.ensemble.montecarlo import run_mc
    from taichi_gear.params import preset
    p = preset("table1")
    g = default_grid(p, (48, 32))
    kw = dict(dt=0.05, periods=3, paths=6000, progress=False)
    for s in range(1, 9):
        run_mc(p, g, seed=s, out_dir=tmp_path / f"s{s}", **kw)
    run_mc(p, g, seed=100, init="fig9", out_dir=tmp_path / "other", **kw)
    for field in ("pdf", "pdf_mean"):
        ratios, zs = [], []
        for s in range(1, 9, 2):
            c = C.compare_dirs(tmp_path / f"s{s}", tmp_path / f"s{s + 1}", field)
            assert c.verdict == "within MC noise", C.format_comparison(c)
            ratios.append(c.l1["joint"] / c.noise["joint"]["mean"])
            zs.append([(c.l1[k] - c.noise[k]["mean"]) / c.noise[k]["sd"] for k in C.LEVELS])
        print(field, "observed/predicted joint L1:", np.round(ratios, 3), "mean z:", np.round(np.mean(zs, 0), 2))
        assert abs(np.mean(ratios) - 1) < 0.15, ratios          # per-pair sd of the ratio ~0.06-0.08
        assert np.all(np.abs(np.mean(zs, 0)) < 2.5), zs          # mean of 4 z-scores: sd ~0.5
        d = C.compare_dirs(tmp_path / "s1", tmp_path / "other", field)
        assert d.verdict == "difference significant", C.format_comparison(d)


def test_compare_prints_both_statuses_and_says_when_an_input_is_unreliable(tmp_path):
    rng = np.random.default_rng(7)
    da = _fake_mc(tmp_path / "a", rng, 1000)
    db = _fake_mc(tmp_path / "b", rng, 1000)
    for d, st, why in ((da, "ok", "all checks passed"), (db, "unreliable", "0.52 of the samples fell off the grid")):
        save_result(d, read_result(d)[0], dict(json.loads((d / "meta.json").read_text()), status=st, message=why))
    text = C.format_comparison(C.compare_dirs(da, db, n_boot=20))
    assert "status ok" in text and "status unreliable" in text
    assert "the verdict stands on an unreliable input: B (0.52 of the samples fell off the grid)" in text
    assert text.splitlines()[-1].endswith("(on an unreliable input)")
    save_result(db, read_result(db)[0], dict(json.loads((db / "meta.json").read_text()), status="warning"))
    assert "unreliable input" not in C.format_comparison(C.compare_dirs(da, db, n_boot=20))
