"""Deterministic analysis: ensemble / basin kernels vs their numpy twins, periodic orbits P(m, n+, n−),
Floquet multipliers (Liouville, analytic contact case), classification, minimal period, JSON."""
import json
import math

import numpy as np
import pytest

from taichi_gear.dynamics import basins
from taichi_gear.dynamics import deterministic as det
from taichi_gear.dynamics import orbits as orb
from taichi_gear.model import region
from taichi_gear.params import ParamError, preset

T1 = preset("table1")
LD = preset("low-damping")


@pytest.fixture(scope="module")
def t1_search(ti_cpu):
    """Table 1 orbits up to m = 2 on a reduced start grid (Taichi engine)."""
    return orb.find_orbits(T1, 2, shape=(48, 64), wall_shape=(24, 24))


def _scaled_return(p, o, engine="numpy"):
    st, sp = det.state_scales(p)
    a, b, _, _ = det.strobe(np.array([o.theta0]), np.array([o.phi0]), p, o.m, engine=engine)
    return math.hypot((a[0] - o.theta0) / st, (b[0] - o.phi0) / sp)


# ---------------------------------------------------------------------------------------------- kernels
def test_ensemble_kernel_matches_numpy_twin(ti_cpu, rng, tol):
    box = det.search_box(T1, 2)
    n = 64
    th = rng.uniform(box[0], box[1], n)
    ph = rng.uniform(box[2], box[3], n)
    a = det.run_ensemble(th, ph, T1, 5, 3, t0=0.25, engine="taichi", steps_per_period=2)
    b = det.run_ensemble(th, ph, T1, 5, 3, t0=0.25, engine="numpy", steps_per_period=2)
    st, sp = det.state_scales(T1)
    assert a.theta.shape == (n, 4) and a.n_plus.shape == (n, 3)
    assert np.max(np.abs(a.theta - b.theta)) / st < tol["kernel_vs_reference"]
    assert np.max(np.abs(a.phi - b.phi)) / sp < tol["kernel_vs_reference"]
    np.testing.assert_array_equal(a.n_plus, b.n_plus)
    np.testing.assert_array_equal(a.n_minus, b.n_minus)
    assert a.t_record == b.t_record == 2.25
    assert a.n_plus.sum() > 0 and a.n_minus.sum() > 0   # the batch really exercises both contacts
    # the recorded window continues the trajectory: the last column equals 5 periods from the start
    c = det.run_ensemble(th, ph, T1, 5, 5, t0=0.25, engine="taichi", steps_per_period=2)
    np.testing.assert_allclose(c.theta[:, 2:], a.theta, rtol=0, atol=1e-14)


def test_steps_per_period_do_not_change_the_exact_map(ti_cpu):
    box = det.search_box(T1, 1)
    th = np.linspace(box[0], box[1], 17)
    ph = np.linspace(box[2], box[3], 17)[::-1]
    st, sp = det.state_scales(T1)
    a = det.strobe(th, ph, T1, 3, steps_per_period=1)
    b = det.strobe(th, ph, T1, 3, steps_per_period=7)
    assert np.max(np.abs(a[0] - b[0])) / st < 1e-10 and np.max(np.abs(a[1] - b[1])) / sp < 1e-10
    np.testing.assert_array_equal(a[2], b[2])


def test_basin_kernel_matches_numpy_twin(ti_cpu, t1_search):
    atts = [o for o in t1_search.orbits if o.stable]
    pts = np.array([xy for o in atts for xy in o.points])
    ids = np.array([k for k, o in enumerate(atts) for _ in o.points], np.int32)
    tol = np.full(ids.size, 0.05)
    hold = np.where(ids == 0, 3, 5).astype(np.int32)
    rng = np.random.default_rng(7)
    # starts: on and near each attractor point (captured) and random (mostly not within 40 periods)
    th0 = np.concatenate([pts[:, 0], pts[:, 0] + 1e-6 * rng.standard_normal(len(pts)), rng.uniform(-8e-4, 8e-4, 12)])
    ph0 = np.concatenate([pts[:, 1], pts[:, 1] + 1e-5 * rng.standard_normal(len(pts)), rng.uniform(-4e-3, 4e-3, 12)])
    st, sp = det.state_scales(T1)
    from taichi_gear.kernels import det as kd
    from taichi_gear.reference import det as ref
    n = th0.size
    lab, per, fth, fph = np.empty(n, np.int32), np.empty(n, np.int32), np.empty(n), np.empty(n)
    kd.basin_kernel(th0, ph0, pts[:, 0].copy(), pts[:, 1].copy(), ids, tol, hold, lab, per, fth, fph, 0.0, 40, 1,
                    st, sp, *T1.kernel_args)
    rl, rp, rth, rph = ref.basin(th0, ph0, 0.0, 40, pts[:, 0], pts[:, 1], ids, tol, hold, st, sp, 1, T1)
    np.testing.assert_array_equal(lab, rl)
    np.testing.assert_array_equal(per, rp)
    assert np.max(np.abs(fth - rth)) / st < 1e-11
    np.testing.assert_array_equal(lab[:len(pts)], ids)       # a start on an attractor is captured by it ...
    np.testing.assert_array_equal(per[:len(pts)], hold)       # ... after exactly its hold time


# ---------------------------------------------------------------------------------------------- orbits
def test_found_orbits_return_and_are_distinct(t1_search):
    assert len(t1_search.orbits) >= 3
    st, sp = det.state_scales(T1)
    for o in t1_search.orbits:
        assert _scaled_return(T1, o, engine="numpy") < 1e-10, o          # S^m(x) = x, checked by the twin
        for q in range(1, o.m):                                          # and m is minimal
            a, b, _, _ = det.strobe(np.array([o.theta0]), np.array([o.phi0]), T1, q, engine="numpy")
            assert math.hypot((a[0] - o.theta0) / st, (b[0] - o.phi0) / sp) > 1e-6
        assert len(o.points) == o.m and o.points[0] == (o.theta0, o.phi0)
        assert o.theta0 == max(t for t, _ in o.points)
    allpts = np.array([xy for o in t1_search.orbits for xy in o.points]) / (st, sp)
    d = np.hypot(*(allpts[:, None, :] - allpts[None, :, :]).transpose(2, 0, 1)) + np.eye(len(allpts))
    assert d.min() > 1e-4                                                # no orbit listed twice


def test_floquet_product_is_liouville(t1_search):
    for o in t1_search.orbits:
        prod = np.prod(np.asarray(o.multipliers))
        assert abs(prod - math.exp(-T1.delta * o.m)) < 1e-8, (o.label, prod)
        assert o.floquet == pytest.approx(sorted((abs(z) for z in o.multipliers), reverse=True), rel=1e-14)
        assert list(o.floquet) == sorted(o.floquet, reverse=True)
        assert o.stable == (max(o.floquet) < 1.0)


def test_table1_has_a_stable_P110(t1_search):
    p110 = [o for o in t1_search.orbits if (o.m, o.n_plus, o.n_minus) == (1, 1, 0) and o.stable]
    assert len(p110) == 1
    o = p110[0]
    # physics: it turns in the free play (Θ0 < β at Φ ≈ 0) a reach ≈ πδ(1 − t_c)²/2 from the wall
    tc = math.pi / T1.omega
    _, th, ph = orb.orbit_path(T1, o, 200)
    reach = T1.beta - th.min()
    assert reach == pytest.approx(math.pi * T1.delta * (1 - tc) ** 2 / 2, rel=0.1)
    # a stable focus: complex pair of modulus exp(−δ/2)
    assert abs(o.multipliers[0].imag) > 1e-3
    assert o.floquet[0] == pytest.approx(math.exp(-T1.delta / 2), abs=1e-9)


def test_contact_orbit_multipliers_are_analytic(t1_search):
    """In permanent contact the dynamics is linear: D S = expm(A), A = [[0, 1], [−2κ, −δ]]."""
    c = [o for o in t1_search.orbits if (o.m, o.n_plus, o.n_minus) == (1, 0, 0)]
    assert len(c) == 1
    lam = -T1.delta / 2 + 1j * math.sqrt(2 * T1.kappa - T1.delta ** 2 / 4)
    exact = sorted([np.exp(lam), np.exp(np.conj(lam))], key=lambda z: z.imag)
    got = sorted(c[0].multipliers, key=lambda z: z.imag)
    assert np.max(np.abs(np.array(got) - np.array(exact))) < 1e-9
    th, ph = orb.contact_seed(T1)
    assert c[0].theta0 == pytest.approx(th, abs=1e-15) and c[0].phi0 == pytest.approx(ph, abs=1e-14)


def test_classification_counts_match_a_dense_trajectory(t1_search):
    for o in t1_search.orbits:
        _, th, _ = orb.orbit_path(T1, o, samples_per_period=2000)
        r = region(th, T1.beta)
        n_plus = int(np.sum((r[1:] == 1) & (r[:-1] != 1)))
        n_minus = int(np.sum((r[1:] == -1) & (r[:-1] != -1)))
        assert (n_plus, n_minus) == (o.n_plus, o.n_minus), o.label


def test_minimal_period_reported(ti_cpu, t1_search):
    o = next(o for o in t1_search.orbits if (o.m, o.n_plus, o.n_minus) == (1, 1, 0) and o.stable)
    x, y, res, ok = orb.refine(T1, np.array([o.theta0 + 1e-6]), np.array([o.phi0 + 1e-6]), 2)
    assert ok[0]
    q = orb.make_orbit(T1, float(x[0]), float(y[0]), 2)
    assert (q.m, q.n_plus, q.n_minus) == (1, 1, 0)
    assert q.theta0 == pytest.approx(o.theta0, abs=1e-12)


def test_fd_jacobian_satisfies_liouville_off_orbit(ti_cpu):
    """det D S^m = exp(−δm) for any start (continuous field: no saltation); checks the FD, not an orbit."""
    for (th, ph, m) in ((0.0, 2.0e-3, 1), (-7.0e-4, -1.0e-3, 2), (6.3e-4, 4.0e-4, 3)):
        J, err = orb.jacobian_ridders(T1, th, ph, m)
        assert abs(np.linalg.det(J) - math.exp(-T1.delta * m)) < 1e-8
        assert np.max(err) < 1e-6


def test_low_damping_orbits_of_periods_1_to_4(ti_cpu):
    res = orb.find_orbits(LD, 4, shape=(60, 84), wall_shape=(40, 40))
    stable_m = {o.m for o in res.orbits if o.stable and o.n_minus == 0 and o.n_plus == 1}
    assert {1, 2, 3, 4} <= stable_m, orb.format_table(res.orbits)
    for o in res.orbits:
        assert abs(np.prod(o.multipliers) - math.exp(-LD.delta * o.m)) < 1e-8


def test_grazing_orbit_found_and_classified_at_a_shifted_section(ti_cpu):
    """δ = 0.5e-4 has a stable P(2, 3, 0) whose phase-0 point lies ~7e-8 below β: the central differences at
    phase 0 straddle the switch, so Newton stalls there (residual ~1e-6) and the phase-0 Jacobian is wrong
    (measured |μ| = 1.0225, |det − e^(−2δ)| = 0.046). Retried at phase 0.5 the seed converges, and the multipliers
    computed at a section away from ±β are e^(−δ) with the Liouville product to round-off."""
    seed_th, seed_ph = np.array([5.99914e-4]), np.array([1.28907e-4])
    x, y, res, ok = orb.refine(LD, seed_th, seed_ph, 2)
    assert not ok[0] and res[0] < orb.RETRY_MAX_RESIDUAL          # the phase-0 Newton stalls next to the root
    assert orb._retry_at_shifted_sections(LD, x, y, res, ok, 2, "taichi") == 1
    o = orb.make_orbit(LD, float(x[0]), float(y[0]), 2)
    assert (o.m, o.n_plus, o.n_minus, o.stable) == (2, 3, 0, True), o
    assert abs(abs(o.theta0) - LD.beta) < 1e-6 and o.section != 0.0
    assert abs(np.prod(o.multipliers) - math.exp(-2 * LD.delta)) < 1e-10
    assert np.allclose(o.floquet, math.exp(-LD.delta), rtol=0, atol=1e-9)
    # the phase-0 Jacobian is the one that fails; section_phase keeps phase 0 when it is safe
    _, derr0, _ = orb.floquet(LD, o.theta0, o.phi0, 2)
    assert derr0 > 1e-3
    t1 = orb.contact_seed(T1)
    assert orb.section_phase(T1, *t1, 1)[0] == 0.0


# ---------------------------------------------------------------------------------------------- output, input
def test_json_round_trip(t1_search, tmp_path):
    text = orb.orbits_to_json(t1_search.orbits, tmp_path / "o.json")
    data = json.loads((tmp_path / "o.json").read_text())
    assert json.loads(text) == data
    assert all(tuple(d) == orb.JSON_KEYS for d in data)
    assert all(isinstance(d["floquet"], list) and isinstance(d["stable"], bool) for d in data)
    full = orb.orbits_from_json(orb.orbits_to_json(t1_search.orbits, full=True))
    assert tuple(full) == t1_search.orbits
    assert [q.points for q in full] == [o.points for o in t1_search.orbits]
    assert "P(1,1,0)" in orb.format_table(t1_search.orbits)


def test_bad_input_is_refused_before_any_kernel():
    with pytest.raises(ParamError, match="max_period"):
        orb.find_orbits(T1, 0)
    with pytest.raises(ParamError, match="engine"):
        orb.find_orbits(T1, 1, engine="cuda")
    with pytest.raises(ParamError, match="n_record"):
        det.run_ensemble([0.0], [0.0], T1, 2, 3)
    with pytest.raises(ParamError, match="finite"):
        det.run_ensemble([np.nan], [0.0], T1, 2)
    with pytest.raises(ParamError, match="same size"):
        det.run_ensemble([0.0, 1.0], [0.0], T1, 2)
    with pytest.raises(ParamError, match="n_periods"):
        basins.basin_map(T1, [], n_periods=0)


# ---------------------------------------------------------------------------------------------- basins
def test_basin_map_labels_attractors(ti_cpu, t1_search, tmp_path):
    bm = basins.basin_map(T1, t1_search.orbits, shape=(12, 12), n_periods=200)
    assert bm.label.shape == (12, 12) and set(np.unique(bm.label)) <= set(range(-1, len(bm.names)))
    assert set(bm.names) == {o.label for o in t1_search.orbits if o.stable}
    assert sum(bm.fractions().values()) == pytest.approx(1.0)
    # a start exactly on a stable orbit is captured by it after n_hold periods
    o = next(o for o in t1_search.orbits if o.stable and o.n_plus == 1 and o.n_minus == 0)
    box = (o.theta0 - 1e-9, o.theta0 + 1e-9, o.phi0 - 1e-9, o.phi0 + 1e-9)
    one = basins.basin_map(T1, t1_search.orbits, shape=(2, 2), box=box, n_periods=100)
    k = one.names.index(o.label)
    assert np.all(one.label == k) and np.all(one.periods == one.holds[k])
    assert one.holds[k] == basins.basin_holds([o])[0] >= 3 * o.m
    basins.save_basin(tmp_path / "b", bm, T1)
    back, meta = basins.load_basin(tmp_path / "b")
    np.testing.assert_array_equal(back.label, bm.label)
    assert back.names == bm.names and back.attractors == bm.attractors
