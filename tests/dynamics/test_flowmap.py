"""Flow maps of eq. (11) without noise: exact map vs independent references, RK4 order, invariants,
Taichi funcs vs numpy twin. CPU backend (``ti_cpu``)."""
import math

import numpy as np
import pytest
from scipy.optimize import brentq

import problems
from taichi_gear.dynamics import flowmap
from taichi_gear.params import GearParams, ParamError
from taichi_gear.reference import flow as rf
from taichi_gear.reference import rk4 as rr

P = GearParams()
V = 3e-3            # velocity scale of contact events (impact speeds ~ 1e-3 .. 3e-3)
T0 = 0.37           # a generic forcing phase


def rel_err(th, ph, th_ref, ph_ref, p=P):
    """Max error relative to the scales β (Θ) and V (Φ), or to the state where it is larger."""
    th, ph, th_ref, ph_ref = map(np.asarray, (th, ph, th_ref, ph_ref))
    sth = np.maximum(np.abs(th_ref), p.beta)
    sph = np.maximum(np.abs(ph_ref), V)
    return float(max(np.max(np.abs(th - th_ref) / sth), np.max(np.abs(ph - ph_ref) / sph)))


def random_states(rng, n, p=P):
    th = rng.uniform(-2.5 * p.beta, 2.5 * p.beta, n)
    ph = rng.normal(0.0, V, n)
    return th, ph


# ---------------------------------------------------------------------------------------------
# exact map against independent solutions
# ---------------------------------------------------------------------------------------------
# (Θ0, Φ0, region, steps): the contact starts reach Θ = ±β after ~0.1 (a quarter of the contact period 2π/ω = 0.42),
# so their longest step is 0.08; free-play starts take the long step 0.3 as well. Every case stays in its region.
_EXPM_CASES = [(0.0, 1e-4, 0, (0.05, -0.05, 0.3)), (-3e-4, -2e-4, 0, (0.05, -0.05, 0.3)),
               (9e-4, 1e-4, 1, (0.05, -0.05, 0.08)), (-1e-3, 1e-3, -1, (0.05, -0.05, 0.08))]


@pytest.mark.parametrize("case, dt", [(c[:3], dt) for c in _EXPM_CASES for dt in c[3]])
@pytest.mark.parametrize("delta", [3e-4, 0.0])
def test_exact_vs_expm_without_crossing(case, dt, delta):
    """One region, no crossing: closed form = expm of the augmented 5x5 system (machine precision)."""
    p = P.replace(delta=delta)
    th0, ph0, region = case
    th, ph = rf.flow_exact(th0, ph0, T0, dt, p)
    times, _, _ = rf.crossings(th0, ph0, T0, dt, p)
    assert len(times) == 0, "the case must stay in its region (crossings are covered by the solve_ivp tests)"
    th_e, ph_e = problems.sol_expm(th0, ph0, T0, dt, region, p)
    assert rel_err(th, ph, th_e, ph_e, p) < 1e-13


def test_exact_free_unforced_closed_form():
    """ε = 0 free flight in elementary form, δ > 0 and δ = 0, forward and backward."""
    for delta, tscale in ((3e-4, 1.0), (3e-2, 0.05), (0.0, 1.0)):
        p = P.replace(eps=0.0, delta=delta)
        for th0, ph0, dt in [(0.0, 1e-4, 0.5), (1e-4, 2e-4, -0.3), (-5e-4, 3e-4, 0.2), (2e-4, -1e-3, 0.5)]:
            dt *= tscale
            th, ph = rf.flow_exact(th0, ph0, T0, dt, p)
            th_e, ph_e = problems.sol_free_unforced(th0, ph0, dt, p)
            assert abs(th_e) < p.beta, "case must stay in free play"
            assert rel_err(th, ph, th_e, ph_e, p) < 1e-14


@pytest.mark.parametrize("dt", [0.05, 0.3, -0.3, 1.0])
@pytest.mark.parametrize("p", [P, P.replace(delta=0.0), P.replace(eps=0.0), P.replace(delta=3e-2, eps=1e-3)],
                         ids=["table1", "delta0", "eps0", "fast"])
def test_exact_vs_solve_ivp_with_events(p, dt):
    """Starts in free play, contact and on ±β; single and multiple crossings; ~1e-11 relative.

    DOP853 at rtol 1e-12 is itself only good to ~1e-12 per 0.1 time unit here (a 30-digit mpmath
    Taylor reference agrees with flow_exact to ~4e-15 where DOP853 is off by 7e-11 at dt = 1);
    the tolerance is the solver's, not the map's.
    """
    tol_ivp = 2e-11 * max(1.0, 5.0 * abs(dt))
    th0 = np.array([s[1] for s in problems.FLOW_STARTS])
    ph0 = np.array([s[2] for s in problems.FLOW_STARTS])
    th, ph, n_p, n_m = rf.flow_exact_events(th0, ph0, T0, dt, p)
    ncross_total = 0
    for i, (name, a, b) in enumerate(problems.FLOW_STARTS):
        th_r, ph_r, times, _ = problems.sol_ivp(a, b, T0, dt, p)
        assert rel_err(th[i], ph[i], th_r, ph_r, p) < tol_ivp, name
        mine, _, _ = rf.crossings(a, b, T0, dt, p)
        assert len(mine) == len(times), name
        ncross_total += len(times)
    if abs(dt) >= 0.3:
        assert ncross_total >= 5  # the set does exercise crossings


def test_several_crossings_in_one_step():
    """A unit step with 4-5 crossings (free -> contact -> free -> other contact ...)."""
    th0, ph0 = 1e-3, 0.0
    times, bnd, reg = rf.crossings(th0, ph0, T0, 1.0, P)
    assert len(times) >= 4
    assert np.all(np.diff(times) > 0)
    th, ph, n_p, n_m = rf.flow_exact_events(th0, ph0, T0, 1.0, P)
    th_r, ph_r, t_r, _ = problems.sol_ivp(th0, ph0, T0, 1.0, P)
    assert len(t_r) == len(times)
    np.testing.assert_allclose(times, t_r, rtol=0, atol=1e-10)
    assert rel_err(th, ph, th_r, ph_r) < 2e-11
    # entries counted = free -> contact transitions in the list
    assert n_p == np.sum(reg == 1) and n_m == np.sum(reg == -1)


def test_crossing_time_vs_brentq_on_dense_ivp():
    """Crossing times vs an independent brentq on the solve_ivp dense solution of the first region."""
    for th0, ph0, dt in [(5e-4, 2e-3, 0.3), (7e-4, -2e-3, 0.3), (-7e-4, 1e-3, -0.3), (0.0, 8e-3, 0.2)]:
        times, bnd, _ = rf.crossings(th0, ph0, T0, dt, P)
        assert len(times) >= 1
        _, _, _, pieces = problems.sol_ivp(th0, ph0, T0, dt, P, dense=True, rtol=1e-13, atol=1e-16)
        ta, tb, region, dense = pieces[0]
        b = bnd[0] * P.beta
        # bracket: mid-piece (inside the start region) to just past the solver's event (extrapolated)
        lo, hi = sorted((0.5 * (ta + tb), tb + math.copysign(1e-6, dt)))
        tc = brentq(lambda t: dense(t)[0] - b, lo, hi, xtol=1e-16, rtol=1e-15)
        assert abs(tc - times[0]) < 1e-11 * max(1.0, abs(tc))


# ---------------------------------------------------------------------------------------------
# invariants
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("dt", [0.05, 0.3])
def test_forward_then_backward_returns(rng, dt):
    th0, ph0 = random_states(rng, 1000)
    th1, ph1, a, b = rf.flow_exact_events(th0, ph0, T0, dt, P)
    th2, ph2, a2, b2 = rf.flow_exact_events(th1, ph1, T0 + dt, -dt, P)
    # measured: max 5.9e-15 (Δt = 0.3) and 1.6e-15 (Δt = 0.05) over 20 seeds of 1000 states; margin ~17
    assert rel_err(th2, ph2, th0, ph0) < 1e-13
    # entries are counted in forward time whichever way the step runs
    np.testing.assert_array_equal(a, a2)
    np.testing.assert_array_equal(b, b2)
    assert a.sum() + b.sum() > 10


def _jacdet(th, ph, t0, dt, p, hth, hph):
    f = lambda a, b: np.array(rf.flow_exact(a, b, t0, dt, p))  # noqa: E731
    c1 = (f(th + hth, ph) - f(th - hth, ph)) / (2 * hth)
    c2 = (f(th, ph + hph) - f(th, ph - hph)) / (2 * hph)
    return c1[0] * c2[1] - c1[1] * c2[0]


def test_jacobian_determinant_liouville():
    """det D(flow) = exp(−δ Δt), also across Θ = ±β (continuous field); central FD with h = 1e-5·scale.

    FD error: truncation ~ (h/ℓ)² with ℓ ~ β the scale of the map's curvature -> ~1e-10, rounding
    ~ 1e-16/1e-5 = 1e-11. Measured: max |det − exp(−δΔt)| = 4.2e-10 over these 25 cases; the 1e-8 tolerance
    leaves a margin of ~24, and the check fails for any wrong crossing state.
    """
    n_crossing = 0
    for p, dt in [(P, 0.05), (P, 0.3), (P, -0.2), (P.replace(delta=3e-2), 0.3), (P.replace(delta=0.0), 0.3)]:
        for th0, ph0 in [(5e-4, 2e-3), (7e-4, -2e-3), (-7e-4, 1e-3), (0.0, 8e-3), (1e-3, 0.0)]:
            n_crossing += len(rf.crossings(th0, ph0, T0, dt, p)[0]) > 0
            d = _jacdet(th0, ph0, T0, dt, p, 1e-5 * p.beta, 1e-5 * V)
            assert abs(d - math.exp(-p.delta * dt)) < 1e-8, (th0, ph0, dt, d)
    assert n_crossing >= 15


@pytest.mark.parametrize("depth, n_expected", [(1e-9, 2), (-1e-9, 0)])
def test_grazing_contact_exit_inside_one_sampling_interval(ti_cpu, depth, n_expected):
    """A contact oscillation whose lowest point dips 1e-9 below β: the free excursion lasts ~1.5e-3,
    well inside one sampling interval (0.1/ω ≈ 6.7e-3); the turning-point search must find both
    crossings. The orbit is built independently with expm (contact dynamics, ε = 0)."""
    from scipy.optimize import minimize_scalar

    p = P.replace(eps=0.0)
    thstar = p.beta + p.contact_offset

    def theta_min(A):
        r = minimize_scalar(lambda t: problems.sol_expm(thstar + A, 0.0, 0.0, t, 1, p)[0],
                            bounds=(0.15, 0.27), method="bounded", options={"xatol": 1e-12})
        return r.fun, r.x

    A = brentq(lambda a: theta_min(a)[0] - (p.beta - depth), 0.9 * p.contact_offset, 1.2 * p.contact_offset,
               xtol=1e-22, rtol=1e-15)
    tmin = theta_min(A)[1]
    times, bnd, reg = rf.crossings(thstar + A, 0.0, 0.0, 0.3, p)
    assert len(times) == n_expected
    ev = flowmap.flow_events(np.array([thstar + A]), np.array([0.0]), 0.0, 0.3, p, engine="taichi")
    assert ev[2][0] == n_expected // 2 and ev[3][0] == 0   # one entry back into Θ > β
    if n_expected:
        assert list(bnd) == [1, 1] and list(reg) == [0, 1]
        assert times[0] < tmin < times[1] and times[1] - times[0] < 0.1 / p.omega
        # the first crossing lies on Θ = β of the independent contact solution; the second one too,
        # up to the effect of the excursion itself (free vs contact force 2κ·1e-9 over ~1.5e-3: ~1e-13)
        assert abs(problems.sol_expm(thstar + A, 0.0, 0.0, times[0], 1, p)[0] - p.beta) < 1e-18
        assert abs(problems.sol_expm(thstar + A, 0.0, 0.0, times[1], 1, p)[0] - p.beta) < 1e-12


def test_no_crossing_certificates_change_nothing(rng, monkeypatch):
    """The shortcut that skips the crossing search must give the same map as the full search."""
    th0, ph0 = random_states(rng, 3000)
    for dt in (0.01, 0.05, -0.05, 0.3):
        a = rf.flow_exact_events(th0, ph0, T0, dt, P)
        with monkeypatch.context() as m:
            m.setattr(rf, "_certified", lambda reg, *args: np.zeros(np.shape(reg), dtype=bool))
            b = rf.flow_exact_events(th0, ph0, T0, dt, P)
        assert rel_err(a[0], a[1], b[0], b[1]) < 1e-15
        np.testing.assert_array_equal(a[2] + a[3], b[2] + b[3])


def test_boundary_start_rule():
    """On Θ = β the start region follows the motion: moving in -> contact dynamics, out -> free."""
    b = P.beta
    c = rf.consts(P)
    reg = rf.start_region(np.array([b, b, -b, -b, b]), np.array([1e-3, -1e-3, -1e-3, 1e-3, 0.0]), 0.0, 1.0, c)
    np.testing.assert_array_equal(reg, [1, 0, -1, 0, 1])  # last: Φ = 0, acceleration 4πδ + ε > 0
    reg_b = rf.start_region(np.array([b, b]), np.array([1e-3, -1e-3]), 0.0, -1.0, c)
    np.testing.assert_array_equal(reg_b, [0, 1])
    # moving in: the map equals the contact-region closed form (no crossing for a short step)
    th, ph = rf.flow_exact(b, 1e-3, T0, 0.01, P)
    np.testing.assert_allclose([th, ph], problems.sol_expm(b, 1e-3, T0, 0.01, 1, P), rtol=1e-13)


def test_overdamped_and_critical_contact_do_not_crash():
    for p in (P.replace(delta=50.0), P.replace(delta=2.0 * math.sqrt(2.0 * P.kappa))):
        for th0, ph0, dt in [(1e-3, 0.0, 0.05), (5e-4, 3e-3, 0.3), (-8e-4, 1e-3, 0.2)]:
            th, ph = rf.flow_exact(th0, ph0, T0, dt, p)
            th_r, ph_r, _, _ = problems.sol_ivp(th0, ph0, T0, dt, p)
            assert np.isfinite(th) and rel_err(th, ph, th_r, ph_r, p) < 1e-9


def test_nan_in_nan_out_and_dt_zero():
    th, ph = rf.flow_exact(np.array([np.nan, 0.0]), np.array([0.0, 1e-3]), T0, 0.1, P)
    assert np.isnan(th[0]) and np.isfinite(th[1])
    th, ph = rf.flow_exact(np.array([1e-4]), np.array([2e-4]), T0, 0.0, P)
    assert th[0] == 1e-4 and ph[0] == 2e-4


# ---------------------------------------------------------------------------------------------
# RK4 with switch location (Sect. 5.2)
# ---------------------------------------------------------------------------------------------
def test_rk4_order_four_with_crossings():
    """Global error over T = 0.6 (1-3 crossings per path) at n = 60..480 steps (ωΔt = 0.15..0.02): slope ≈ 4."""
    # every path has a full contact bounce (several RK4 steps in contact); a path with only a short
    # contact piece (e.g. Θ0 = 7e-4, Φ0 = −2e-3) is pre-asymptotic here (pair slopes 4.8, 4.8, 4.3)
    th0 = np.array([5e-4, 6.5e-4, 0.0, 1e-3, -5e-4])
    ph0 = np.array([2e-3, 0.0, 1e-3, 0.0, -3e-3])
    t0, T = 0.2, 0.6
    ex = rf.flow_exact(th0, ph0, t0, T, P)
    assert all(len(rf.crossings(a, b, t0, T, P)[0]) >= 1 for a, b in zip(th0, ph0))
    ns = np.array([60, 120, 240, 480])
    errs = []
    for n in ns:
        _, TR, PR = flowmap.trajectory(th0, ph0, t0, t0 + T, T / n, P, scheme="rk4", engine="numpy")
        errs.append(np.maximum(np.abs(TR[-1] - ex[0]) / P.beta, np.abs(PR[-1] - ex[1]) / V))
    errs = np.array(errs)
    for j in range(th0.size):
        slope = -np.polyfit(np.log(ns), np.log(errs[:, j]), 1)[0]
        assert 3.5 <= slope <= 4.6, (j, slope, errs[:, j])
    assert errs[-1].max() < 1e-8   # Δt = 1.25e-3: RK4 is accurate, not just convergent


def test_rk4_order_four_in_contact_only():
    """Linear damped, forced oscillator (contact near its equilibrium Θ* = β + 4πδ/2κ), one period."""
    th0, ph0, T = 6.2e-4, 0.0, 0.45
    assert len(rf.crossings(th0, ph0, 0.0, T, P)[0]) == 0
    ex = problems.sol_expm(th0, ph0, 0.0, T, 1, P)
    ns = np.array([10, 20, 40, 80])
    errs = []
    for n in ns:
        _, TR, PR = flowmap.trajectory(th0, ph0, 0.0, T, T / n, P, scheme="rk4", engine="numpy")
        errs.append(max(abs(TR[-1] - ex[0]) / 2e-5, abs(PR[-1] - ex[1]) / 3e-4))  # the oscillation's scales
    slope = -np.polyfit(np.log(ns), np.log(errs), 1)[0]
    assert 3.5 <= slope <= 4.6, (slope, errs)


def test_rk4_local_order_five_across_switch():
    """One RK4 step whose middle is a crossing (free -> contact and contact -> free): local error O(Δt^5)."""
    for th0, ph0 in [(5e-4, 2e-3), (7e-4, -2e-3)]:
        tc = rf.crossings(th0, ph0, T0, 0.1, P)[0][0]
        thc, phc = rf.flow_exact(th0, ph0, T0, tc - T0, P)
        assert abs(thc - P.beta) < 1e-15
        dts = np.array([0.04, 0.02, 0.01, 0.005])
        errs = []
        for dt in dts:
            a, b = rf.flow_exact(thc, phc, tc, -dt / 2, P)
            e = rf.flow_exact(thc, phc, tc, dt / 2, P)
            r = rr.flow_rk4(a, b, tc - dt / 2, dt, P)
            errs.append(rel_err(*r, *e))
        slope = np.polyfit(np.log(dts), np.log(errs), 1)[0]
        assert 4.5 <= slope <= 5.6, (slope, errs)


# ---------------------------------------------------------------------------------------------
# Taichi funcs vs numpy twin
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("scheme", ["exact", "rk4"])
@pytest.mark.parametrize("dt", [0.05, -0.05, 0.01])
def test_taichi_vs_numpy(ti_cpu, rng, tol, scheme, dt):
    th0, ph0 = random_states(rng, 2000)
    th0[:4] = [P.beta, -P.beta, P.beta, 0.0]
    ph0[:4] = [1e-3, 1e-3, 0.0, 0.0]
    a = flowmap.flow(th0, ph0, T0, dt, P, scheme=scheme, engine="taichi")
    b = flowmap.flow(th0, ph0, T0, dt, P, scheme=scheme, engine="numpy")
    assert rel_err(*a, *b) <= 1e-12
    assert a[0].shape == th0.shape


@pytest.mark.parametrize("p", [P, P.replace(delta=0.0), P.replace(delta=50.0)], ids=["table1", "delta0", "over"])
def test_taichi_events_vs_numpy(ti_cpu, rng, p):
    th0, ph0 = random_states(rng, 2000, p)
    for dt in (0.3, -0.3):
        a = flowmap.flow_events(th0, ph0, 0.81, dt, p, engine="taichi")
        b = flowmap.flow_events(th0, ph0, 0.81, dt, p, engine="numpy")
        assert rel_err(a[0], a[1], b[0], b[1], p) <= 1e-12
        np.testing.assert_array_equal(a[2], b[2])
        np.testing.assert_array_equal(a[3], b[3])
        assert a[2].dtype == np.int64 and (a[2].sum() + a[3].sum()) > 100


def test_taichi_funcs_usable_in_user_kernel(ti_cpu):
    """The @ti.func API with scalar f64 args inside another kernel (how PI / MC call it)."""
    import taichi as ti
    from taichi_gear.kernels import flow as kf

    @ti.kernel
    def k(x: ti.types.ndarray(dtype=ti.f64, ndim=1), out: ti.types.ndarray(dtype=ti.f64, ndim=1),
          beta: ti.f64, delta: ti.f64, eps: ti.f64, kappa: ti.f64):
        for _ in range(1):
            e = kf.flow_exact_events(x[0], x[1], x[2], x[3], beta, delta, eps, kappa)
            q = kf.flow_step(kf.SCHEME_RK4, x[0], x[1], x[2], 0.01, beta, delta, eps, kappa, 0.0, 0.0)
            out[0], out[1], out[2], out[3], out[4], out[5] = e[0], e[1], e[2], e[3], q[0], q[1]

    out = np.zeros(6)
    k(np.array([5e-4, 2e-3, 0.37, 0.3]), out, P.beta, P.delta, P.eps, P.kappa)
    th, ph, n_p, n_m = rf.flow_exact_events(5e-4, 2e-3, 0.37, 0.3, P)
    q = rr.flow_rk4(5e-4, 2e-3, 0.37, 0.01, P)
    assert rel_err(out[0], out[1], th, ph) < 1e-12 and (out[2], out[3]) == (n_p, n_m) and n_p == 1
    assert rel_err(out[4], out[5], *q) < 1e-12


# ---------------------------------------------------------------------------------------------
# flowmap API
# ---------------------------------------------------------------------------------------------
def test_trajectory_and_crossing_times():
    t, TH, PH = flowmap.trajectory(5e-4, 2e-3, 0.1, 0.45, 0.1, P)
    np.testing.assert_allclose(t, [0.1, 0.2, 0.3, 0.4, 0.45], rtol=0, atol=1e-15)
    th, ph = rf.flow_exact(5e-4, 2e-3, 0.1, 0.35, P)
    assert rel_err(TH[-1], PH[-1], th, ph) < 1e-13
    tb, THb, PHb = flowmap.trajectory(TH[-1], PH[-1], 0.45, 0.1, 0.1, P)
    assert tb[0] == 0.45 and tb[-1] == 0.1
    assert rel_err(THb[-1], PHb[-1], 5e-4, 2e-3) < 1e-12
    times, bnd, reg = flowmap.crossing_times(5e-4, 2e-3, 0.1, 0.35, P)
    assert len(times) >= 1 and bnd[0] == 1 and reg[0] == 1
    # Θ of the trajectory at the crossing time is β
    th_c, _ = rf.flow_exact(5e-4, 2e-3, 0.1, times[0] - 0.1, P)
    assert abs(th_c - P.beta) < 1e-15


def test_bad_input_raises_paramerror():
    with pytest.raises(ParamError, match="scheme"):
        flowmap.flow(0.0, 0.0, 0.0, 0.1, P, scheme="euler")
    with pytest.raises(ParamError, match="engine"):
        flowmap.flow(0.0, 0.0, 0.0, 0.1, P, engine="cuda")
    with pytest.raises(ParamError, match="dt"):
        flowmap.flow(0.0, 0.0, 0.0, float("nan"), P)
    with pytest.raises(ParamError, match="t0"):
        flowmap.flow(0.0, 0.0, np.array([0.0, 1.0]), 0.1, P)
    with pytest.raises(ParamError, match="dt"):
        flowmap.trajectory(0.0, 0.0, 0.0, 1.0, -0.1, P)
    with pytest.raises(ParamError, match="GearParams"):
        flowmap.flow(0.0, 0.0, 0.0, 0.1, {"beta": 1})
    # forcing resonant with the undamped contact oscillator: exact map refuses, rk4 runs
    res = GearParams(kappa=2 * math.pi**2, delta=0.0, eps=1e-4)
    with pytest.raises(ParamError, match="resonant"):
        flowmap.flow(1e-3, 0.0, 0.0, 0.1, res, engine="numpy")
    assert np.isfinite(flowmap.flow(1e-3, 0.0, 0.0, 0.01, res, scheme="rk4", engine="numpy")[0])
