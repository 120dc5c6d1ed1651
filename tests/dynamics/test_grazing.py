"""Grazing crossings of Θ = ±β by the exact flow map: ``kernels.flow`` (``flow_exact_events_k``, also as the table
stepper's crossing step, ``kernels.mc_tab.advance_tab``) and its twin ``reference.flow``.

A segment that starts on the boundary moving into its region, and leaves it again within its first sampling
interval without a sign change of Φ that the sampling sees (Φ = 0 at the start, or two turning points in the
interval: a slow contact exit or entry, the trajectory back across the boundary within ~1e-4..1e-2 periods), has
the bracket [0, σ_k] with the gap 0 at σ = 0. Without the lift-off of ``_crossing`` its root is the start itself,
the state chatters between the two regions in segments of zero or round-off length and the step ends NaN after
MAX_SEGMENTS (one path in 1000 of the Monte Carlo stand-in β 6e-4, δ 3e-5, ε 1e-3, κ 110 in ~333 000 periods).
The inputs below are such steps, found by fuzzing states near grazing (Θ = ±β(1 ± 1e-16..1e-9), |Φ| <= 1e-5 or 0,
at random phases, also mapped back into the step); without the lift-off each ends NaN in the kernel, the twin or
both (their round-off at σ = 0 differs).

Independent reference: classical RK4 of eq. (11) with the dead zone B(Θ) of eq. (3) evaluated at every stage (no
regions, no crossing search), 2^14 steps per 0.05 periods (h ≈ 3e-6, ωh ≈ 5e-5). Its truncation error is below
1e-18 of the state's scale, also across the kinks of B (the field is continuous, only its derivative jumps: a
step across one errs by ~2κ|Φ|h⁴ < 1e-21); its rounding over 2^14 steps is ~√n·ε ≈ 1e-14 of the scale, and it
agrees with 4x as many steps to 5e-14. The tolerance 1e-12 (of β in Θ, of V = 3e-3 in Φ) is 20x that, and
below the error of the plausible wrong answer (the re-entry missed: the contact force 2κ·1e-12 over the ~1e-4
periods of the excursion changes Φ by ~1e-11 V).
"""
import math

import numpy as np
import pytest

from taichi_gear.dynamics import flowmap
from taichi_gear.grid import default_grid
from taichi_gear.params import GearParams
from taichi_gear.reference import flow as rf
from taichi_gear.reference import mc_tab as RT

V = 3e-3                      # contact speed scale (as test_flowmap.rel_err)
TOL = 1e-12                   # against the RK4 reference, of β and of V (module docstring)
PS = {
    "standin": GearParams(beta=6e-4, delta=3e-5, eps=1e-3, kappa=110.0, lam=0.0),   # the MC stand-in, no noise
    "eps3e-3_d3e-5": GearParams(delta=3e-5, eps=3e-3, lam=0.0),
    "eps1e-2_d1e-5": GearParams(delta=1e-5, eps=1e-2, lam=0.0),
    "eps1e-3_d1e-6": GearParams(delta=1e-6, eps=1e-3, lam=0.0),
}
# (parameters, dt, t0, Θ0, Φ0): steps that end NaN (kernel, twin or both) without the lift-off
STEPS = [
    ("standin", 0.05, 0.3, -6e-4, 0.0),
    ("standin", 0.05, 0.3, -6e-4, -1.3382012495143598e-12),
    ("standin", 0.05, 0.28419509627846246, 0.0006000000010206116, -7.786710713403002e-07),
    ("standin", 0.05, 0.6621105325886895, -0.0006, 3.388591377148362e-07),
    ("standin", 0.01, 0.3080902010856811, 0.0006, -5.7429988734724834e-11),
    ("standin", -0.05, 0.3261119417306628, 0.0006, 0.0),
    ("standin", -0.05, 0.3356209986240284, -0.0006000045482420376, -1.0377703000994127e-06),
    ("eps3e-3_d3e-5", 0.05, 0.25, 6e-4, -2.8118912713977336e-08),
    ("eps3e-3_d3e-5", 0.05, 0.25, 0.0006000000000000062, -1.933416083844469e-10),
    ("eps3e-3_d3e-5", 0.05, 0.7253692913986195, 0.0006, 0.0),
    ("eps3e-3_d3e-5", 0.05, 0.696686371012441, -0.0006000588868001694, 8.770514768457555e-06),
    ("eps1e-2_d1e-5", 0.05, 0.2312428932683173, -0.0005999086825955892, -1.3410973368766605e-05),
    ("eps1e-2_d1e-5", 0.01, 0.7447137916562285, 0.0006, 0.0),
    ("eps1e-2_d1e-5", 0.01, 0.7415117451763347, -0.0006000014681629151, 1.0032960422987655e-06),
    ("eps1e-3_d1e-6", 0.01, 0.7438599726987041, -0.0006, 1.5723161402155752e-09),
    ("eps1e-3_d1e-6", -0.05, 0.2551923163301435, 0.0006, -1.2235131154994799e-08),
    ("eps1e-3_d1e-6", -0.05, 0.28880340338801536, -0.0006000437141929647, -3.923094802001535e-06),
]
# longer steps (the PI's backward maps): checked for finiteness and kernel == twin only (the RK4 reference would
# need 2^18 steps there)
LONG_STEPS = [
    ("standin", 0.25, 0.21989134126460896, 0.0006006547683935207, -2.1899072916757757e-05),
    ("eps1e-2_d1e-5", -0.25, 0.30566364765441156, -0.0006012307829230826, -8.027248843008104e-05),
    ("eps1e-3_d1e-6", 0.25, 0.7175752880315005, -0.0006000026326689733, 2.174879409731874e-06),
    ("eps3e-3_d3e-5", -0.25, 0.748455372335906, 0.0006, 7.454214439258902e-07),
    ("eps3e-3_d3e-5", -0.25, 0.9214734971044579, 0.0006138217593754204, 0.0001495957269922116),
]
# (parameters, phase index k of a table step of dt 0.05, Θ0, Φ0): crossing steps of the table stepper (slow exits
# from the back-side contact) that end NaN without the lift-off
TAB_STEPS = [
    ("standin", 13, -0.0006000483040652909, 3.917317903350908e-06),
    ("standin", 13, -0.0006000413780919791, 3.7655526970741923e-06),
    ("eps3e-3_d3e-5", 14, -0.0006000018457123764, 5.641064624893933e-06),
    ("eps3e-3_d3e-5", 14, -0.0006000321039308369, 6.416365480873526e-06),
]


def rk4_reference(th, ph, t0, dt, p, n):
    """(Θ, Φ) after n classical RK4 steps of eq. (11) without noise, B(Θ) of eq. (3) at every stage; th, ph, t0,
    dt arrays (one step per entry)."""
    th, ph, t0, dt = (np.array(a, dtype=float) for a in (th, ph, t0, dt))
    h = dt / n

    def f(t, x, v):
        b = x - np.clip(x, -p.beta, p.beta)
        return v, 4.0 * math.pi * p.delta - p.delta * v - 2.0 * p.kappa * b + p.eps * np.cos(2.0 * math.pi * t)

    for i in range(n):
        t = t0 + i * h
        a1, b1 = f(t, th, ph)
        a2, b2 = f(t + 0.5 * h, th + 0.5 * h * a1, ph + 0.5 * h * b1)
        a3, b3 = f(t + 0.5 * h, th + 0.5 * h * a2, ph + 0.5 * h * b2)
        a4, b4 = f(t + h, th + h * a3, ph + h * b3)
        th, ph = th + h * (a1 + 2.0 * a2 + 2.0 * a3 + a4) / 6.0, ph + h * (b1 + 2.0 * b2 + 2.0 * b3 + b4) / 6.0
    return th, ph


def both_engines(cases):
    """Kernel and twin (Θ, Φ, n_plus, n_minus) of each case, stacked: two tuples of (len(cases),) arrays."""
    out = {"taichi": [], "numpy": []}
    for name, dt, t0, th, ph in cases:
        for eng in out:
            out[eng].append([a[0] for a in flowmap.flow_events(np.array([th]), np.array([ph]), t0, dt, PS[name],
                                                               engine=eng)])
    return tuple(tuple(np.array(c) for c in zip(*out[eng])) for eng in ("taichi", "numpy"))


def reference(cases):
    """(Θ, Φ) of the RK4 reference at the end of each case's step: 2^14 steps per 0.05 periods of the longest."""
    th = np.zeros(len(cases))
    ph = np.zeros(len(cases))
    for name in {c[0] for c in cases}:
        idx = [i for i, c in enumerate(cases) if c[0] == name]
        sel = [cases[i] for i in idx]
        n = 2 ** 14 * max(1, round(max(abs(c[1]) for c in sel) / 0.05))
        th[idx], ph[idx] = rk4_reference([c[3] for c in sel], [c[4] for c in sel], [c[2] for c in sel],
                                         [c[1] for c in sel], PS[name], n)
    return th, ph


def check_against_reference(cases, *results):
    """Each result's (Θ, Φ) within TOL of the RK4 reference (of β in Θ, of V in Φ)."""
    tr, pr = reference(cases)
    beta = np.array([PS[c[0]].beta for c in cases])
    for res in results:
        eth = float(np.max(np.abs(res[0] - tr) / beta))
        eph = float(np.max(np.abs(res[1] - pr))) / V
        assert eth < TOL and eph < TOL, (eth, eph)


def test_grazing_steps_are_finite_and_agree_with_rk4(ti_cpu, tol):
    """The grazing steps: finite, equal to the RK4 reference within TOL, kernel == twin to round-off with the same
    entry counts."""
    k, t = both_engines(STEPS)
    assert np.isfinite(k[0]).all() and np.isfinite(k[1]).all(), "kernel NaN"
    assert np.isfinite(t[0]).all() and np.isfinite(t[1]).all(), "twin NaN"
    check_against_reference(STEPS, k, t)
    assert np.max(np.abs(k[0] - t[0])) < tol["kernel_vs_reference"] * 6e-4
    assert np.max(np.abs(k[1] - t[1])) < tol["kernel_vs_reference"] * V
    assert np.array_equal(k[2], t[2]) and np.array_equal(k[3], t[3])


def test_long_grazing_steps_are_finite(ti_cpu, tol):
    k, t = both_engines(LONG_STEPS)
    assert np.isfinite(k[0]).all() and np.isfinite(t[0]).all()
    assert np.max(np.abs(k[0] - t[0])) < tol["kernel_vs_reference"] * 6e-4
    assert np.max(np.abs(k[1] - t[1])) < tol["kernel_vs_reference"] * V
    assert np.array_equal(k[2], t[2]) and np.array_equal(k[3], t[3])


def test_grazing_steps_need_few_segments(monkeypatch):
    """No chatter: every grazing step finishes within 6 region segments (the twin with MAX_SEGMENTS = 6)."""
    monkeypatch.setattr(rf, "MAX_SEGMENTS", 6)
    for name, dt, t0, th, ph in STEPS + LONG_STEPS:
        x, v, _, _ = rf.flow_exact_events(np.array([th]), np.array([ph]), t0, dt, PS[name])
        assert np.isfinite(x[0]) and np.isfinite(v[0]), (name, dt, t0, th, ph)


@pytest.mark.parametrize("name", ["standin", "eps3e-3_d3e-5"])
def test_rest_on_the_boundary_at_every_phase(ti_cpu, name):
    """Θ0 = ±β, Φ0 = 0 at 64 phases, steps of ±0.05: where the boundary acceleration 4πδ + ε cos 2πt changes sign
    within the step the state leaves its region and comes back (without the lift-off 4 of these 256 steps end NaN in
    the kernel, 2 in the twin); finite and equal to the RK4 reference."""
    p = PS[name]
    t0 = np.arange(64) / 64.0
    cases = [(name, dt, float(t), s * p.beta, 0.0) for dt in (0.05, -0.05) for t in t0 for s in (1.0, -1.0)]
    k, t = both_engines(cases)
    assert np.isfinite(k[0]).all() and np.isfinite(t[0]).all()
    check_against_reference(cases, k, t)


def test_table_stepper_grazing_steps(ti_cpu, tol):
    """The table stepper (kernels.mc_tab.advance_tab, no noise) on slow contact exits: its crossing steps are
    finite, equal the flow map to round-off (the same func in another kernel), and agree with the twin stepper and
    the RK4 reference."""
    import taichi as ti
    from taichi_gear.kernels import mc_tab as KT
    from taichi_gear.kernels import rng as KR
    dt, K = 0.05, 20
    Z = KR.zig_tables().to_numpy()
    for name in {c[0] for c in TAB_STEPS}:
        p = PS[name]
        for _, k, th0, ph0 in [c for c in TAB_STEPS if c[0] == name]:
            g = default_grid(p, (16, 12))
            tabs = [np.zeros(s) for s in ((2, 4), (2, K, 2), (K, 2), (KT.N_CONST,), (K, 4), (K,))]
            KT.build_tables(*tabs, dt, p.beta, p.delta, p.eps, p.kappa)
            th, ph = np.array([th0]), np.array([ph0])
            imp = np.zeros((1, 2), np.int32)
            sep = np.zeros((1, 2), np.int32)
            fb = np.zeros(1, np.int64)
            counts, outside = np.zeros((1,) + g.shape, np.int64), np.zeros(1, np.int64)
            KT.advance_tab(th, ph, imp, sep, 1, 0, 1, k, 1, dt, *tabs, *p.kernel_args, 0.0, 0, 0, counts, outside,
                           fb, g.theta_min, 1.0 / g.dtheta, g.phi_min, 1.0 / g.dphi, Z, ti.f64, 1, 1)
            assert fb[0] == 1 and np.isfinite(th[0]) and np.isfinite(ph[0])
            x, v, npl, nmi = flowmap.flow_events(np.array([th0]), np.array([ph0]), k * dt, dt, p)
            assert abs(th[0] - x[0]) < 1e-15 * p.beta and abs(ph[0] - v[0]) < 1e-15 * V   # two compilations
            assert imp[0, 0] == npl[0] and imp[0, 1] == nmi[0]
            tw = RT.advance_tab(np.array([th0]), np.array([ph0]), p, seed=1, s0=k, nsteps=1, dt=dt)
            assert abs(tw[0][0] - th[0]) < tol["kernel_vs_reference"] * p.beta
            assert abs(tw[1][0] - ph[0]) < tol["kernel_vs_reference"] * V
            assert np.array_equal(tw[4], imp) and np.array_equal(tw[5], sep)
            tr, pr = rk4_reference([th0], [ph0], [k * dt], [dt], p, 2 ** 14)
            assert abs(th[0] - tr[0]) < TOL * p.beta and abs(ph[0] - pr[0]) < TOL * V
