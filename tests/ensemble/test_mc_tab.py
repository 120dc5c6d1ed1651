"""Tabulated Monte Carlo steps (kernels/mc_tab.py, twin reference/mc_tab.py): tables against matrix
exponentials, the in-region certificate against dense exact trajectories, paths against today's exact
flow on crossing-rich ensembles (also for ωΔt > π), kernel == twin, counters, chunking, f32, run_mc/CLI.

CPU backend (``ti_cpu``).
"""
import math

import numpy as np
import pytest
from scipy.linalg import expm

from taichi_gear import cli
from taichi_gear.grid import default_grid
from taichi_gear.initial import GaussInit
from taichi_gear.ensemble.montecarlo import run_mc
from taichi_gear.params import GearParams, ParamError, preset
from taichi_gear.reference import flow as rf
from taichi_gear.reference import mc as R
from taichi_gear.reference import mc_tab as RT
from taichi_gear.reference import rk4 as rr

P1 = preset("table1")
CASES = {"table1": P1, "undamped": P1.replace(delta=0.0), "overdamped": GearParams(delta=40.0, kappa=100.0, eps=0.3),
         "strong": P1.replace(eps=0.05, delta=0.2)}
EDGE = GaussInit(mt=P1.beta, mp=0.0, st=4e-4, sp=3e-3)   # across the upper edge, fast: many crossings


def _gargs(g):
    return (g.theta_min, 1.0 / g.dtheta, g.phi_min, 1.0 / g.dphi)


def _kernel_tables(p, dt, K):
    from taichi_gear.kernels import mc_tab as KT
    P = np.zeros((2, 4)); D = np.zeros((2, K, 2)); U = np.zeros((K, 2)); Q = np.zeros(KT.N_CONST)
    PK = np.zeros((K, 4)); W = np.zeros(K)
    KT.build_tables(P, D, U, Q, PK, W, dt, p.beta, p.delta, p.eps, p.kappa)
    if p.time_varying:                     # as run_mc does: the k(t) contact maps overwrite the contact entries
        from taichi_gear.linear import contact_tables
        contact_tables(p, K).fill(dt, D, U, Q, PK, W)
    return P, D, U, Q, PK, W


def _kernel_sub(p, dt):
    """The sub-step tables (SF, SC) of the k(t) crossing steps, as run_mc builds them."""
    from taichi_gear.ensemble.montecarlo import _contact_sub_maps
    from taichi_gear.kernels import mc_tab as KT
    SC = _contact_sub_maps(p, dt)
    SF = np.zeros(SC.shape[:2] + (2,))
    KT.build_sub_tables(SF, dt, p.beta, p.delta, p.eps, p.kappa)
    return SF, SC


def test_constants_agree():
    from taichi_gear.kernels import mc_tab as KT
    for name in ("TAB_MARGIN", "TAB_ULPS", "N_CONST"):
        assert getattr(KT, name) == getattr(RT, name), name


@pytest.mark.parametrize("case", sorted(CASES))
@pytest.mark.parametrize("dt", [0.01, 0.25])
def test_tables_vs_expm(ti_cpu, case, dt):
    """P = e^{AΔt} (Θ row minus the identity) and D(k) = forced response of the augmented linear system
    z = (b, Φ, cos 2πt, sin 2πt, 1), z' = M z, from b = Φ = 0 at phase kΔt; kernel tables == numpy tables."""
    p = CASES[case]
    K = round(1 / dt)
    Pn, Dn, Un, Qn, PKn, Wn = RT.build_tables(p, dt, K)
    Pk, Dk, Uk, Qk, PKk, Wk = _kernel_tables(p, dt, K)
    for a, b in ((Pk, Pn), (Dk, Dn), (Uk, Un), (Qk, Qn), (PKk, PKn), (Wk, Wn)):
        np.testing.assert_allclose(a, b, rtol=1e-13, atol=1e-15 * np.abs(b).max())
    assert np.array_equal(PKn, np.tile(Pn[1], (K, 1))) and np.all(Wn == 2 * p.kappa)   # constant κ: one contact map
    w2 = 2 * p.kappa
    for r, (k2, f) in enumerate(((0.0, 4 * math.pi * p.delta), (w2, 4 * math.pi * p.delta))):
        M = np.zeros((5, 5))
        M[0, 1] = 1.0
        M[1, :] = [-k2, -p.delta, p.eps, 0.0, f]
        M[2, 3], M[3, 2] = -2 * math.pi, 2 * math.pi
        E = expm(M * dt)
        np.testing.assert_allclose(Pn[r] + [1, 0, 0, 0], E[:2, :2].ravel(), rtol=1e-12, atol=1e-14)
        for k in range(K):
            ph = 2 * math.pi * k * dt
            d = E[:2] @ np.array([0.0, 0.0, math.cos(ph), math.sin(ph), 1.0])
            scale = np.abs(Dn[r]).max(axis=0)
            assert np.all(np.abs(Dn[r, k] - d) <= 1e-11 * scale + 1e-18), (r, k, Dn[r, k], d)


@pytest.mark.parametrize("dt", [0.01, 0.05, 0.25])
def test_certificate_is_sound(dt):
    """States the certificate accepts stay in their region along the dense exact trajectory (200 sub-steps of
    the exact flow), their tabulated image equals the exact flow, and the certificate is not vacuous."""
    p = P1
    rng = np.random.default_rng(3)
    n = 4000
    th = np.concatenate([rng.uniform(-3 * p.beta, 3 * p.beta, n), p.beta + rng.normal(0, 3e-5, n // 4)])
    ph = np.concatenate([rng.normal(0, 3e-3, n), rng.normal(0, 5e-4, n // 4)])
    K = round(1 / dt)
    tables = RT.build_tables(p, dt, K)
    for k in (0, K // 3):
        x1, v1, ok = RT.tab_step(th, ph, k, p.beta, tables)
        assert (0.2 if dt <= 0.05 else 0.05) < ok.mean() < 1.0     # at Δt = 0.25 a path moves ~β per step
        t0 = k * dt
        reg0 = np.sign(th - np.clip(th, -p.beta, p.beta))
        x, v = th[ok].copy(), ph[ok].copy()
        m = 200
        for j in range(m):
            x, v = rf.flow_exact(x, v, t0 + j * dt / m, dt / m, p)
            assert np.array_equal(np.sign(x - np.clip(x, -p.beta, p.beta)), reg0[ok]), j
        xe, ve, npl, nmi = rf.flow_exact_events(th[ok], ph[ok], t0, dt, p)
        assert not (npl + nmi).any()
        assert np.abs(x1[ok] - xe).max() < 1e-14 * np.abs(xe).max()
        assert np.abs(v1[ok] - ve).max() < 1e-13 * np.abs(ve).max()


def _run_pair(p, ini, n, steps, dt, seed, lanes=4, real="f64", gen="ziggurat", sub=True):
    """Direct exact kernel and tabulated kernel from the same initial states and seed (normals by ``gen``); with
    k(t) the table kernel's crossing steps from the sub-step tables as in run_mc (``sub``; False: substepped RK4)."""
    import taichi as ti
    from taichi_gear.kernels import mc as K
    from taichi_gear.kernels import mc_tab as KT
    from taichi_gear.kernels import rng as KR
    zig = 1 if gen == "ziggurat" else 0
    Z = KR.zig_tables().to_numpy()
    g = default_grid(p, (32, 24))
    th = np.zeros(n); ph = np.zeros(n)
    K.init_paths(th, ph, seed, 0, ini.mt, ini.mp, ini.st, ini.sp, Z, zig)
    th0, ph0 = th.copy(), ph.copy()
    cd = np.zeros((3,) + g.shape, np.int64); od = np.zeros(3, np.int64)
    K.advance(th, ph, seed, 0, n, 0, steps, dt, 0, *p.kernel_args, p.lam, 3, 2, cd, od, *_gargs(g), Z, zig)
    tabs = _kernel_tables(p, dt, round(1 / dt))
    dtype = np.float32 if real == "f32" else np.float64
    tt, pt = th0.astype(dtype), ph0.astype(dtype)
    imp = np.zeros((n, 2), np.int32); sep = np.zeros((n, 2), np.int32); fb = np.zeros(1, np.int64)
    ct = np.zeros_like(cd); ot = np.zeros_like(od)
    st = _kernel_sub(p, dt) if sub and p.time_varying else None
    KT.advance_tab(tt, pt, imp, sep, seed, 0, n, 0, steps, dt, *tabs, *p.kernel_args, p.lam, 3, 2,
                   ct, ot, fb, *_gargs(g), Z, ti.f32 if real == "f32" else ti.f64, lanes, zig, sub=st)
    return dict(th0=th0, ph0=ph0, th=th, ph=ph, tt=tt, pt=pt, imp=imp, sep=sep, fb=int(fb[0]), cd=cd, od=od, ct=ct,
                ot=ot, g=g, tabs=tabs, sub=st)


def _check_side_counts(r, p):
    """separations − impacts = [in that contact at the start] − [in it at the end], path by path and side by side."""
    for side, sg in ((0, 1), (1, -1)):
        c0 = (sg * r["th0"] > p.beta).astype(int)
        c1 = (sg * r["tt"] > p.beta).astype(int)
        assert np.array_equal(r["sep"][:, side] - r["imp"][:, side], c0 - c1)


@pytest.mark.parametrize("dt", [0.01, 0.05, 0.25])
def test_tabulated_equals_exact_flow_on_crossing_paths(ti_cpu, dt):
    """Crossing-rich ensemble (start across Θ = β, fast): the tabulated kernel gives today's exact-flow paths
    to round-off, for ωΔt = 0.15, 0.74 and 3.7 (> π: several extrema of Θ in one step)."""
    p, n = P1, 515                                 # not a multiple of the 4 lanes
    steps = round(1.5 / dt)
    r = _run_pair(p, EDGE, n, steps, dt, seed=21)
    assert np.abs(r["tt"] - r["th"]).max() < 1e-11 * p.beta
    assert np.abs(r["pt"] - r["ph"]).max() < 1e-11 * 3e-3
    assert np.abs(r["ct"] - r["cd"]).sum() <= 4 and np.abs(r["ot"] - r["od"]).sum() <= 4
    assert r["ct"].sum() + r["ot"].sum() == n * len(range(3, steps + 1, 2))
    assert r["imp"].sum() >= n and 0.01 < r["fb"] / (n * steps) < 0.9   # really crossing-rich, and tabulated
    _check_side_counts(r, p)
    assert r["imp"][:, 1].sum() > 0 and r["sep"][:, 0].sum() > 0   # both sides are exercised
    # lanes: one path per thread gives the same numbers bit for bit
    r1 = _run_pair(p, EDGE, n, steps, dt, seed=21, lanes=1)
    for k in ("tt", "pt", "imp", "sep", "ct", "ot"):
        assert np.array_equal(r1[k], r[k]), k


def test_lanes_reach_every_thread():
    """Four lanes only where the loop's n/4 iterations still give every CPU thread a block; one lane on GPUs."""
    from taichi_gear.kernels.mc_tab import CPU_BLOCK, LANES_CPU, lanes_for
    assert lanes_for(10**6, cpu=False, threads=2) == 1
    assert lanes_for(64, cpu=True, threads=1) == LANES_CPU                  # one thread: the lanes cost nothing
    assert lanes_for(1000, cpu=True, threads=2) == 1                        # 250 iterations: one thread's block
    assert lanes_for(LANES_CPU * CPU_BLOCK + 1, cpu=True, threads=2) == LANES_CPU
    assert lanes_for(LANES_CPU * CPU_BLOCK, cpu=True, threads=2) == 1


@pytest.mark.parametrize("gen", ["ziggurat", "icdf"])
def test_kernel_matches_twin(ti_cpu, gen):
    p, n, dt, steps, seed = P1, 130, 0.05, 40, 5
    r = _run_pair(p, EDGE, n, steps, dt, seed, gen=gen)
    th0, ph0 = R.init_paths(n, seed, EDGE, gen=gen)
    assert np.abs(th0 - r["th0"]).max() < 1e-14 * p.beta and np.abs(ph0 - r["ph0"]).max() < 1e-14 * 3e-3
    out = RT.advance_tab(r["th0"], r["ph0"], p, seed=seed, s0=0, nsteps=steps, dt=dt, grid=r["g"], hist_from=3,
                         hist_stride=2, counts=np.zeros_like(r["cd"]), outside=np.zeros_like(r["od"]), gen=gen)
    th, ph, c, o, imp, sep, nfb = out
    assert np.abs(th - r["tt"]).max() < 1e-12 * p.beta and np.abs(ph - r["pt"]).max() < 1e-12 * 3e-3
    assert np.array_equal(imp, r["imp"]) and np.array_equal(sep, r["sep"]) and nfb == r["fb"]
    assert np.abs(c - r["ct"]).sum() <= 4
    # the numpy tables in the twin equal the kernel's
    for a, b in zip(RT.build_tables(p, dt, 20), r["tabs"]):
        np.testing.assert_allclose(a, b, rtol=1e-13, atol=1e-15 * np.abs(b).max())
    # impacts = entries into contact of the direct exact flow, step by step (numpy, noise from the twin RNG)
    key = R.path_key(seed, np.arange(n, dtype=np.uint64))
    x, v = r["th0"].copy(), r["ph0"].copy()
    ent = np.zeros((n, 2), np.int64)
    for s in range(steps):
        x, v, npl, nmi = rf.flow_exact_events(x, v, s * dt, dt, p)
        ent += np.stack([npl, nmi], axis=1)
        v = v + p.lam * math.sqrt(dt) * R.normal(key, s, 0, gen)
    assert np.array_equal(ent, imp)


def test_f32_state_close_to_f64(ti_cpu):
    p, n, dt = P1, 256, 0.01
    r = _run_pair(p, EDGE, n, 100, dt, seed=4, real="f32")
    assert r["tt"].dtype == np.float32
    assert np.abs(r["tt"] - r["th"]).max() < 1e-4 * p.beta
    assert np.abs(r["pt"] - r["ph"]).max() < 1e-4 * 3e-3
    assert np.abs(r["ct"] - r["cd"]).sum() <= 0.01 * r["cd"].sum()


SMALL = dict(dt=0.05, paths=3000, progress=False, batches=4, periods=2)


def test_run_mc_table_default_chunks_and_direct(ti_cpu):
    p = P1
    g = default_grid(p, (32, 24))
    a = run_mc(p, g, seed=1, keep_paths=True, **SMALL)
    assert a.meta["stepper"] == "table" and a.status == "ok"
    b = run_mc(p, g, seed=1, keep_paths=True, chunk_paths=700, **SMALL)   # 5 chunks, the last one 200 paths
    assert b.meta["chunks"] == 5 and "5 path chunks" in b.message
    for k, v in a.arrays.items():
        assert np.array_equal(v, b.arrays[k], equal_nan=True), k
    d = run_mc(p, g, seed=1, keep_paths=True, stepper="direct", **SMALL)
    assert d.meta["stepper"] == "direct" and "impacts_mean" not in d.arrays
    assert np.abs(a.arrays["theta_paths"] - d.arrays["theta_paths"]).max() < 1e-11 * p.beta
    A = g.cell_area
    assert np.abs(a.arrays["pdf"] - d.arrays["pdf"]).sum() * A * 3000 <= 4
    assert float(a.arrays["impacts_mean"]) > 0.1
    assert a.arrays["impacts_paths"].shape == (3000,)
    assert 0 < a.meta["timings"]["fallback_fraction"] < 0.2
    f = run_mc(p, g, seed=1, precision="f32", **SMALL)
    assert f.meta["precision"] == "f32"
    assert np.abs(f.arrays["pdf"] - a.arrays["pdf"]).sum() * A * 3000 <= 60
    # the normal generator: ziggurat by default, icdf (the earlier runs' AS241 normals) on request, table == direct
    assert a.meta["normal"] == "ziggurat" and "ziggurat normals" in a.message
    e = run_mc(p, g, seed=1, keep_paths=True, normal="icdf", **SMALL)
    ed = run_mc(p, g, seed=1, keep_paths=True, normal="icdf", stepper="direct", **SMALL)
    assert e.meta["normal"] == "icdf" and "AS241" in e.meta["rng"]
    assert np.abs(e.arrays["theta_paths"] - ed.arrays["theta_paths"]).max() < 1e-11 * p.beta
    assert np.mean(e.arrays["theta_paths"] == a.arrays["theta_paths"]) < 0.01      # other numbers
    for kw, name in ((dict(stepper="table", flow="rk4"), "^stepper "), (dict(stepper="fast"), "^stepper = "),
                     (dict(normal="box-muller"), "^normal = "),
                     (dict(precision="f32", stepper="direct"), "^precision "), (dict(precision="f16"), "^precision = "),
                     (dict(chunk_paths=0), "^chunk_paths = ")):
        with pytest.raises(ParamError, match=name):
            run_mc(p, g, seed=1, **{**SMALL, **kw})


def test_chunked_resume_after_crash(ti_cpu, tmp_path, monkeypatch):
    """Chunked run killed in its second chunk after a checkpoint resumes to the uninterrupted result."""
    from taichi_gear.kernels import mc as K
    p = P1
    g = default_grid(p, (32, 24))
    kw = dict(seed=8, chunk_paths=1500, **{**SMALL, "periods": 3})
    full = run_mc(p, g, **kw)
    d = tmp_path / "crash"
    real = K.histogram
    calls = {"final": 0}

    def crash(*a):
        if a[5] == SMALL["batches"]:
            calls["final"] += 1
            if calls["final"] == 2:             # the final histogram of chunk 2: after its period-2 checkpoint
                raise KeyboardInterrupt
        return real(*a)

    monkeypatch.setattr(K, "histogram", crash)
    with pytest.raises(KeyboardInterrupt):
        run_mc(p, g, out_dir=d, checkpoint_every=1, **kw)
    monkeypatch.setattr(K, "histogram", real)
    res = run_mc(p, g, out_dir=d, checkpoint_every=1, resume=True, **kw)
    assert "resumed from period 2 of path chunk 2/2" in res.message
    for k, v in full.arrays.items():
        assert np.array_equal(v, res.arrays[k], equal_nan=True), k
    with pytest.raises(ParamError, match="^resume: the averaging window .* the same periods/mean_periods"):
        run_mc(p, g, out_dir=d, resume=True, **{**kw, "periods": 4})


def test_resume_needs_the_same_normal_generator(ti_cpu, tmp_path):
    """A checkpoint of an icdf run resumes with normal='icdf' (to the uninterrupted result) and is refused, naming
    `normal`, by a ziggurat run; an icdf checkpoint holds no `normal` setting, like those written before the
    choice existed."""
    p = P1
    g = default_grid(p, (32, 24))
    kw = dict(seed=8, normal="icdf", **{**SMALL, "periods": 2})
    d = tmp_path / "icdf"
    run_mc(p, g, out_dir=d, checkpoint_every=1, **{**kw, "periods": 1})
    with pytest.raises(ParamError, match="normal"):
        run_mc(p, g, out_dir=d, checkpoint_every=1, resume=True, **{**kw, "normal": "ziggurat"})
    res = run_mc(p, g, out_dir=d, checkpoint_every=1, resume=True, **kw)
    full = run_mc(p, g, **kw)
    assert "resumed" in res.message
    assert np.array_equal(res.arrays["pdf"], full.arrays["pdf"])


def test_cli_stepper_options(ti_cpu, tmp_path, capsys):
    base = ["mc", "--grid", "16x16", "--paths", "300", "--periods", "1", "--dt", "0.1", "--quiet"]
    assert cli.main(base + ["--out", str(tmp_path / "a"), "--precision", "f32", "--chunk-paths", "100"]) == 0
    out = capsys.readouterr().out.strip().splitlines()
    assert "table stepper, f32, 3 path chunks, ziggurat normals" in out[0] and out[-1].endswith("status ok")
    assert cli.main(base + ["--out", str(tmp_path / "i"), "--normal", "icdf"]) == 0
    assert "icdf normals" in capsys.readouterr().out
    import json
    assert json.loads((tmp_path / "i" / "meta.json").read_text())["normal"] == "icdf"
    assert cli.main(base + ["--out", str(tmp_path / "b"), "--stepper", "direct"]) == 0
    capsys.readouterr()
    assert cli.main(base + ["--out", str(tmp_path / "c"), "--stepper", "table", "--flow", "rk4"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--stepper" in err[0]


# ---- time-varying mesh stiffness k(t) = κ(1 + a cos(2πt + ψ)): per-phase contact maps ------------------
KT_P = P1.replace(kappa_amp=0.3, kappa_phase=0.7)


@pytest.mark.parametrize("dt", [0.01, 0.05, 0.25])
@pytest.mark.parametrize("case", ["table1", "strong"])
def test_kt_twin_contact_tables_match_the_production_builder(case, dt):
    """The twin builds its k(t) contact tables its own way (Taylor series of the contact system, the periodic orbit
    from the period map) and does not import the production builder ``linear.contact_tables`` (Gauss-Legendre
    order 8, the orbit from the fine monodromy); the two agree to round-off (measured <= 8e-14 relative)."""
    import ast
    import inspect
    from taichi_gear.linear import contact_tables
    tree = ast.parse(inspect.getsource(RT))
    imported = {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)}
    imported |= {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
    assert not any(m and m.startswith(("taichi_gear.linear", "taichi_gear.kernels")) for m in imported), imported
    p = KT_P if case == "table1" else CASES["strong"].replace(kappa_amp=0.6, kappa_phase=-2.0)
    K = round(1 / dt)
    PK, D1, U, W, mp, mw = RT.contact_entries(p, dt, K)
    ct = contact_tables(p, K)
    for a, b in ((PK, ct.E1), (D1, ct.c), (U, ct.orbit), (W, ct.w2)):
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-14 * np.abs(b).max())
    assert mp == pytest.approx(ct.mp, rel=1e-12) and mw == pytest.approx(ct.mw, rel=1e-14)
    assert not np.allclose(PK[0], PK[K // 2])                        # the contact map depends on the phase


@pytest.mark.parametrize("dt", [0.01, 0.05])
def test_kt_certificate_is_sound(dt):
    """With k(t), states the certificate accepts stay in their region along an independent DOP853 trajectory
    (rtol 1e-12, events at Θ = ±β), and their tabulated image is that trajectory's end point."""
    from problems import sol_ivp
    p = KT_P
    rng = np.random.default_rng(5)
    n = 150
    th = np.concatenate([rng.uniform(-2 * p.beta, 2 * p.beta, n), p.beta + rng.normal(0, 3e-5, n)])
    ph = np.concatenate([rng.normal(0, 2e-3, n), rng.normal(0, 5e-4, n)])
    K = round(1 / dt)
    tables = RT.build_tables(p, dt, K)
    assert not np.allclose(tables[4][0], tables[4][K // 2])          # the contact map depends on the phase
    for k in (0, K // 3):
        x1, v1, ok = RT.tab_step(th, ph, k, p.beta, tables)
        assert 0.3 < ok.mean() < 1.0
        for i in np.nonzero(ok)[0]:
            xe, ve, times, _ = sol_ivp(th[i], ph[i], k * dt, dt, p)
            assert not times, (k, i)
            assert abs(x1[i] - xe) < 1e-12 * max(abs(xe), p.beta) and abs(v1[i] - ve) < 1e-10 * 3e-3


@pytest.mark.parametrize("dt", [0.01, 0.05])
def test_kt_table_paths_against_dop853(ti_cpu, dt):
    """Crossing-rich paths without noise over one period: the k(t) table stepper (crossing steps from the sub-step
    tables) against DOP853 (rtol 1e-12) is at least as accurate as the direct substepped RK4 stepper (measured
    4.0e-11 β at both steps, DOP853's own level, vs 1.3e-8 and 1.6e-8 β), and the table is used on most steps."""
    from problems import sol_ivp
    p = KT_P.replace(lam=0.0)
    n, steps = 48, round(1.0 / dt)
    r = _run_pair(p, EDGE, n, steps, dt, seed=21)
    ref = np.array([sol_ivp(a, b, 0.0, steps * dt, p)[:2] for a, b in zip(r["th0"], r["ph0"])])
    e_tab = np.abs(r["tt"] - ref[:, 0]).max()
    e_dir = np.abs(r["th"] - ref[:, 0]).max()
    print(f"\nk(t), dt {dt}: max |ΔΘ| vs DOP853 table {e_tab / p.beta:.2e} β, direct {e_dir / p.beta:.2e} β; "
          f"fallback {r['fb'] / (n * steps):.3f}")
    assert e_tab < 1e-8 * p.beta and e_tab <= e_dir
    assert np.abs(r["pt"] - ref[:, 1]).max() < 5e-8 * 3e-3
    assert r["imp"].sum() >= n and r["fb"] / (n * steps) < 0.3


def test_kt_kernel_matches_twin(ti_cpu):
    """k(t): the table kernel equals its numpy twin (tables, paths, counters), and separations − impacts is
    [in contact at the start] − [in contact at the end] path by path."""
    p, n, dt, steps, seed = KT_P, 130, 0.05, 40, 5
    r = _run_pair(p, EDGE, n, steps, dt, seed)
    th, ph, c, o, imp, sep, nfb = RT.advance_tab(r["th0"], r["ph0"], p, seed=seed, s0=0, nsteps=steps, dt=dt,
                                                 grid=r["g"], hist_from=3, hist_stride=2, gen="ziggurat",
                                                 counts=np.zeros_like(r["cd"]), outside=np.zeros_like(r["od"]))
    assert np.abs(th - r["tt"]).max() < 1e-12 * p.beta and np.abs(ph - r["pt"]).max() < 1e-12 * 3e-3
    assert np.array_equal(imp, r["imp"]) and np.array_equal(sep, r["sep"]) and nfb == r["fb"]
    for a, b in zip(RT.build_tables(p, dt, 20), r["tabs"]):
        np.testing.assert_allclose(a, b, rtol=1e-13, atol=1e-15 * np.abs(b).max())
    _check_side_counts(r, p)


def test_kt_sub_tables_twin_vs_production(ti_cpu):
    """The sub-step tables of the k(t) crossing steps: the twin's (closed form in free play, Taylor substeps in
    contact) equal the kernel's free table and the production contact maps (``linear.step_maps``, Gauss-Legendre),
    with the same sub-step count (the direct stepper's RK4 substeps, or more where the Taylor segments need them)."""
    from taichi_gear.kernels import mc_tab as KT
    for p, dt in ((preset("mesh-stiffness"), 0.01), (KT_P, 0.05), (CASES["strong"].replace(kappa_amp=0.6), 0.25),
                  (GearParams(kappa=0.5, kappa_amp=0.2), 0.25)):
        n = RT.sub_steps(p, dt)
        assert n == KT.sub_steps(dt, p.kappa, p.kappa_amp, p.delta)
        w = math.sqrt(2 * p.kappa * (1 + p.kappa_amp))
        assert n >= math.ceil(dt * w / 0.02) and dt * (w + p.delta + 2 * math.pi) / n <= 0.05
        SF, SC = _kernel_sub(p, dt)
        SFt, SCt, (pf0, pf1) = RT.substep_tables(p, dt, round(1 / dt))
        assert SC.shape == SCt.shape == (round(1 / dt), n, 6)
        np.testing.assert_allclose(SF, SFt, rtol=1e-13, atol=1e-15 * np.abs(SFt).max())
        np.testing.assert_allclose(SC, SCt, rtol=1e-12, atol=1e-14 * np.abs(SCt).max())
        assert not np.allclose(SC[0, 0], SC[len(SC) // 2, 0])                  # the contact maps follow k(t)


@pytest.mark.parametrize("dt", [0.01, 0.05, 0.25])
def test_kt_table_equals_direct_path_by_path(ti_cpu, dt):
    """a = 0.2 (preset mesh-stiffness), crossing-rich start, noise: the table stepper (its crossing steps from the
    sub-step tables and Taylor segments) gives the direct stepper's paths to the direct's RK4 accuracy (measured
    2.4e-8, 3.4e-8, 3.5e-8 β), the same histograms, and impacts equal path by path to the entries of the direct
    flow (numpy, step by step)."""
    p, n = preset("mesh-stiffness"), 515
    steps = round(1.5 / dt)
    r = _run_pair(p, EDGE, n, steps, dt, seed=21)
    assert np.abs(r["tt"] - r["th"]).max() < 1e-7 * p.beta
    assert np.abs(r["pt"] - r["ph"]).max() < 1e-9
    assert np.abs(r["ct"] - r["cd"]).sum() <= 4 and np.abs(r["ot"] - r["od"]).sum() <= 4
    assert r["imp"].sum() >= 2 * n and r["fb"] / (n * steps) < 0.8
    _check_side_counts(r, p)
    if dt < 0.25:                                    # the numpy direct flow at 0.25 (200 RK4 substeps) is slow
        key = R.path_key(21, np.arange(n, dtype=np.uint64))
        x, v = r["th0"].copy(), r["ph0"].copy()
        ent = np.zeros((n, 2), np.int64)
        for s in range(steps):
            x, v, npl, nmi = rr.flow_kt_events(x, v, s * dt, dt, p)
            ent += np.stack([npl, nmi], axis=1)
            v = v + p.lam * math.sqrt(dt) * R.normal(key, s, 0, "ziggurat")
        assert np.array_equal(ent, r["imp"])
    r1 = _run_pair(p, EDGE, n, steps, dt, seed=21, lanes=1)          # the lanes do not change a bit
    for k in ("tt", "pt", "imp", "sep", "ct", "ot"):
        assert np.array_equal(r1[k], r[k]), k


def test_kt_sub_events_twin_on_grazes_and_boundaries(ti_cpu):
    """The crossing step alone, kernel (``kt_sub_events`` through advance_tab without noise, every step a crossing
    step by a certificate that never holds) against the twin on starts on Θ = ±β, grazes (Φ ≈ 0 at the
    boundary) and fast crossings of both sides: states to round-off, the same entry counts."""
    import taichi as ti
    from problems import sol_ivp
    from taichi_gear.kernels import mc_tab as KT
    from taichi_gear.kernels import rng as KR
    p, dt = KT_P.replace(lam=0.0), 0.05
    K = round(1 / dt)
    b = p.beta
    th = np.array([b, -b, b, -b, b * (1 + 1e-9), b * (1 - 1e-9), 0.0, 0.9 * b, -1.5 * b, 2 * b, b, -b,
                   b + 1e-5, -b - 1e-5, 0.0, b - 1e-6, b + 1e-6, -b - 1e-6, b - 1e-10])
    ph = np.array([1e-3, -1e-3, 0.0, 0.0, -1e-9, 1e-9, 5e-2, 2e-4, 3e-3, -6e-3, -2e-3, 2e-3,
                   -1e-3, 1e-3, -5e-2, 1e-4, -5e-2, 5e-2, 1e-8])
    tabs = list(_kernel_tables(p, dt, K))
    tabs[3] = tabs[3].copy()
    tabs[3][0] = 1e30                                            # no certificate holds: the crossing solver always
    tabs[3][2] = 1e30
    SF, SC = _kernel_sub(p, dt)
    g = default_grid(p, (8, 8))
    Z = KR.zig_tables().to_numpy()
    sub_t = RT.substep_tables(p, dt, K)
    for k0 in (0, 7):
        tt, pt = th.copy(), ph.copy()
        n = len(th)
        imp = np.zeros((n, 2), np.int32); sep = np.zeros((n, 2), np.int32); fb = np.zeros(1, np.int64)
        KT.advance_tab(tt, pt, imp, sep, 1, 0, n, k0, 1, dt, *tabs, *p.kernel_args, 0.0, 0, 0,
                       np.zeros((1,) + g.shape, np.int64), np.zeros(1, np.int64), fb, *_gargs(g), Z, ti.f64, 4, 1,
                       sub=(SF, SC))
        assert int(fb[0]) == n
        assert imp[:, 0].sum() >= 3 and imp[:, 1].sum() >= 2 and sep.sum() >= 4     # both sides, in and out
        for i in range(n):
            x, v, npl, nmi = RT.kt_sub_events(th[i], ph[i], k0, dt, p, sub_t)
            assert abs(x - tt[i]) <= 1e-12 * b and abs(v - pt[i]) <= 1e-12 * 3e-3, (k0, i, x, tt[i], v, pt[i])
            assert (npl, nmi) == tuple(imp[i]), (k0, i)
            if not (abs(th[i]) == b and ph[i] == 0.0):          # DOP853's events cannot start at rest on ±β
                xe, ve, _, _ = sol_ivp(th[i], ph[i], k0 * dt, dt, p)
                assert abs(x - xe) < 1e-9 * b and abs(v - ve) < 1e-9 * 3e-3, (k0, i, x - xe, v - ve)


def test_run_mc_kt_table_equals_direct(ti_cpu):
    """run_mc with a = 0.2: table and direct stepper on the same seed agree path by path (the direct's RK4
    accuracy) with the histograms within a few samples on cell edges; the a = 0 table run is untouched by the
    k(t) route (the same numbers as without sub-step tables, the closed-form crossing solver)."""
    p = preset("mesh-stiffness")
    g = default_grid(p, (32, 24))
    a = run_mc(p, g, seed=1, keep_paths=True, **SMALL)
    d = run_mc(p, g, seed=1, keep_paths=True, stepper="direct", **SMALL)
    assert a.meta["stepper"] == "table" and a.status == "ok"
    assert np.abs(a.arrays["theta_paths"] - d.arrays["theta_paths"]).max() < 1e-7 * p.beta
    assert np.abs(a.arrays["phi_paths"] - d.arrays["phi_paths"]).max() < 1e-9
    assert np.abs(a.arrays["pdf"] - d.arrays["pdf"]).sum() * g.cell_area * 3000 <= 4
    assert 0 < a.meta["timings"]["fallback_fraction"] < 0.2 and float(a.arrays["impacts_mean"]) > 0.1
