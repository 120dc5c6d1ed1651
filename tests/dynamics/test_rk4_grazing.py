"""Starts on Θ = ±β at rest through the RK4 scheme with switch location (Sect. 5.2, Fig. 5): ``kernels.rk4`` and
its twin ``reference.rk4``, as ``flow_rk4`` (constant κ) and ``flow_kt_events`` (κ(t) = κ(1 + a cos(2πt + ψ)),
``kt_substeps`` RK4 steps).

A start on the boundary with Φ = 0 gets the region its acceleration points into (the start-region rule). Where the
trajectory enters that region and leaves it again within the step (the boundary acceleration 4πδ + ε cos 2πt
changes sign early in the step), the RK4 end point lies outside and the switch time is the root of the mean slope
(Θ_RK4(τ) − β)/τ, whose value at τ = 0 is sgn·Φ = 0: without the lift-off of ``_switch_time``/``regions.lift_off`` the
root is τ = 0, a switch of zero length, and the state sits on the boundary at rest again, now in the other region,
whose RK4 end point lies outside too: it chatters between the two to MAX_SEGMENTS and ends NaN. Every such start
in a band of 8e-4 periods per boundary and direction chattered (δ 1e-5, ε 1e-2, Δt ±0.05), 365 of 1.2 million
fuzzed near-grazing starts; the inputs below were found by scanning t0 (Δt ±0.05, ±0.01, ±0.005 and the κ(t)
substeps) and each ended NaN in both the kernel and the twin before the lift-off.

Independent reference: classical RK4 of eq. (11) with B(Θ) of eq. (3) and the stiffness 2κ(1 + a cos(2πt + ψ))
evaluated at every stage (no regions, no switch search), step h = 1e-5 periods (ωh <= 2.4e-4). It agrees with
4x as many steps to < 3e-12 (of β in Θ, of V = 3e-3 in Φ; the rounding of 5000 steps). The scheme under test
errs by its own truncation error, one RK4 step of Δt per segment (ωΔt = 0.74 at Δt = 0.05): measured on these
inputs 6.0e-5 at |Δt| = 0.05, 2.0e-8 at 0.01, 6.2e-10 at 0.005 (the ratios 3000 and 32 are RK4's Δt⁵ local
error), and 1.1e-12 for the κ(t) flow (ω h <= 0.02 in each substep). ``fine_tol`` is about 3x these (10x for
κ(t)). The wrong answer the zero-length switch gave where it did not chatter (the step finished in the other
region) errs up to 3.9e-4 at Δt = 0.05 and 1.3e-10 with κ(t) on such starts, above it.
"""
import math

import numpy as np
import pytest

from taichi_gear.dynamics import flowmap
from taichi_gear.params import GearParams
from taichi_gear.reference import rk4 as rr

B = 6e-4                      # β of every parameter set below (the default)
V = 3e-3                      # contact speed scale (as test_grazing.V)
KVT = 1e-12                   # kernel vs twin, of β and of V (measured < 3.2e-16 on every input below)
PS = {
    "d1e-5_e1e-2": GearParams(delta=1e-5, eps=1e-2, lam=0.0),
    "d3e-5_e1e-3": GearParams(delta=3e-5, eps=1e-3, lam=0.0),
    "kt_d1e-5_e1e-2": GearParams(delta=1e-5, eps=1e-2, lam=0.0, kappa_amp=0.3, kappa_phase=0.7),
    "kt_d3e-5_e1e-3": GearParams(delta=3e-5, eps=1e-3, lam=0.0, kappa_amp=0.2),
}
# (parameters, dt, t0, Θ0, Φ0): steps that ended NaN (kernel and twin) before the lift-off
STEPS = [
    ("d1e-5_e1e-2", -0.05, 0.2693049519660915, -B, 0.0),
    ("d1e-5_e1e-2", 0.05, 0.234796652641631, B, 0.0),
    ("d1e-5_e1e-2", 0.05, 0.7307859973583689, -B, 0.0),
    ("d1e-5_e1e-2", -0.05, 0.764936047358369, B, 0.0),
    ("d1e-5_e1e-2", 0.01, 0.248662802641631, B, 0.0),
    ("d1e-5_e1e-2", -0.01, 0.255335712641631, -B, 0.0),
    ("d1e-5_e1e-2", 0.005, 0.746332712358369, -B, 0.0),
    ("d1e-5_e1e-2", -0.005, 0.7496668223583689, B, 0.0),
    ("d3e-5_e1e-3", 0.05, 0.2944836880179637, B, 0.0),
    ("d3e-5_e1e-3", -0.05, 0.3286369880179637, -B, 0.0),
    ("d3e-5_e1e-3", 0.01, 0.6851347919820363, -B, 0.0),
    ("d3e-5_e1e-3", -0.005, 0.6901445169820363, B, 0.0),
    ("kt_d1e-5_e1e-2", 0.05, 0.2516124508924062, B, 0.0),
    ("kt_d1e-5_e1e-2", -0.05, 0.7483875413975938, B, 0.0),
    ("kt_d1e-5_e1e-2", -0.05, 0.2523876526108558, -B, 0.0),
    ("kt_d1e-5_e1e-2", 0.05, 0.7476123359591441, -B, 0.0),
    ("kt_d3e-5_e1e-3", 0.05, 0.31111422923292303, B, 0.0),
    ("kt_d3e-5_e1e-3", -0.05, 0.31192724786300435, -B, 0.0),
]
# near-grazing starts beside them (one ulp or 1e-12 β into the contact, or |Φ| of 1e-13 or 3e-9): finite before
# and after, kept as a check that the lift-off leaves them as they were
NEAR = [(n, dt, t0, th + dth, ph + dph) for n, dt, t0, th, ph in STEPS[::3]
        for dth, dph in ((math.nextafter(th, 2.0 * th) - th, 0.0), (1e-12 * th, 0.0), (0.0, 1e-13), (0.0, -3e-9))]
# the bands of t0 (periods) where every start on ±β at rest chattered, δ 1e-5, ε 1e-2, Δt ±0.05: (Θ0, dt, band)
BANDS = [(B, 0.05, (0.234529402641631, 0.235331202641631)), (B, -0.05, (0.7646687973583689, 0.765470597358369)),
         (-B, -0.05, (0.268679852641631, 0.269481102641631)), (-B, 0.05, (0.730518897358369, 0.7313201473583689))]


def fine_tol(name, dt):
    """Tolerance against the fine RK4 reference, of β and V (module docstring): the scheme's truncation error."""
    if PS[name].kappa_amp != 0.0:
        return 1e-11
    return {0.05: 2e-4, 0.01: 6e-8, 0.005: 2e-9}[abs(dt)]


def fine_rk4(th, ph, t0, dt, p, h=1e-5):
    """(Θ, Φ) after round(|dt|/h) classical RK4 steps of eq. (11) without noise, B(Θ) of eq. (3) and the stiffness
    2κ(1 + a cos(2πt + ψ)) at every stage."""
    n = max(1, round(abs(dt) / h))
    step = dt / n

    def f(t, x, v):
        k = 2.0 * p.kappa * (1.0 + p.kappa_amp * math.cos(2.0 * math.pi * t + p.kappa_phase))
        b = x - min(max(x, -p.beta), p.beta)
        return v, 4.0 * math.pi * p.delta - p.delta * v - k * b + p.eps * math.cos(2.0 * math.pi * t)

    for i in range(n):
        t = t0 + i * step
        a1, b1 = f(t, th, ph)
        a2, b2 = f(t + 0.5 * step, th + 0.5 * step * a1, ph + 0.5 * step * b1)
        a3, b3 = f(t + 0.5 * step, th + 0.5 * step * a2, ph + 0.5 * step * b2)
        a4, b4 = f(t + step, th + step * a3, ph + step * b3)
        th, ph = th + step * (a1 + 2.0 * a2 + 2.0 * a3 + a4) / 6.0, ph + step * (b1 + 2.0 * b2 + 2.0 * b3 + b4) / 6.0
    return th, ph


def both_engines(name, dt, t0, th, ph):
    """((Θ, Φ, n_plus, n_minus) of the twin, the same of the kernel) of one step; the counts 0 for ``flow_rk4``."""
    p = PS[name]
    x, v = np.array([th]), np.array([ph])
    if p.kappa_amp == 0.0:
        tw = rr.flow_rk4(x, v, t0, dt, p) + (np.zeros(1), np.zeros(1))
        ke = flowmap.flow(x, v, t0, dt, p, scheme="rk4", engine="taichi") + (np.zeros(1), np.zeros(1))
    else:
        tw = rr.flow_kt_events(x, v, t0, dt, p)
        ke = flowmap.flow_events(x, v, t0, dt, p, engine="taichi")     # a != 0: kernels.rk4.flow_kt_events
    return tuple(float(a[0]) for a in tw), tuple(float(a[0]) for a in ke)


def check_kernel_equals_twin(cases):
    for case in cases:
        tw, ke = both_engines(*case)
        assert all(math.isfinite(a) for a in tw[:2]), ("twin NaN", case)
        assert all(math.isfinite(a) for a in ke[:2]), ("kernel NaN", case)
        assert abs(ke[0] - tw[0]) < KVT * B and abs(ke[1] - tw[1]) < KVT * V, (case, tw, ke)
        assert ke[2:] == tw[2:], (case, tw, ke)


def test_formerly_nan_steps_are_finite_kernel_equals_twin(ti_cpu):
    check_kernel_equals_twin(STEPS)


def test_near_grazing_starts_kernel_equals_twin(ti_cpu):
    check_kernel_equals_twin(NEAR)


@pytest.mark.parametrize("th0, dt, band", BANDS)
def test_rest_on_the_boundary_across_the_chatter_bands(ti_cpu, th0, dt, band):
    """Θ0 = ±β, Φ0 = 0 at 8 phases across each band where all such starts chattered: finite, kernel == twin."""
    check_kernel_equals_twin([("d1e-5_e1e-2", dt, float(t), th0, 0.0) for t in np.linspace(*band, 8)])


def test_formerly_nan_steps_agree_with_fine_rk4():
    """The twin (== the kernel, above) within the scheme's truncation error of the fine RK4 reference."""
    for case in STEPS + NEAR:
        name, dt, t0, th, ph = case
        p = PS[name]
        if p.kappa_amp == 0.0:
            x, v = rr.flow_rk4(np.array([th]), np.array([ph]), t0, dt, p)
        else:
            x, v, _, _ = rr.flow_kt_events(np.array([th]), np.array([ph]), t0, dt, p)
        tr, pr = fine_rk4(th, ph, t0, dt, p)
        err = max(abs(x[0] - tr) / p.beta, abs(v[0] - pr) / V)
        assert err < fine_tol(name, dt), (case, err)


def test_formerly_nan_steps_need_few_segments(monkeypatch):
    """No chatter: every step above finishes within 4 segments per (sub)step (the twin with MAX_SEGMENTS = 4)."""
    monkeypatch.setattr(rr, "MAX_SEGMENTS", 4)
    for name, dt, t0, th, ph in STEPS + NEAR:
        p = PS[name]
        if p.kappa_amp == 0.0:
            x, v = rr.flow_rk4(np.array([th]), np.array([ph]), t0, dt, p)
        else:
            x, v, _, _ = rr.flow_kt_events(np.array([th]), np.array([ph]), t0, dt, p)
        assert np.isfinite(x[0]) and np.isfinite(v[0]), (name, dt, t0, th, ph)
