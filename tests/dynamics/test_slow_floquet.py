"""Slow: Floquet multipliers of the periodic orbits found by ``find_orbits`` against an independent tangent-system
integration (scipy DOP853 of eq. (10) with its variational equations, restarted at Θ = ±β; ``problems``).

Run with ``python -m pytest -m slow tests/dynamics/test_slow_floquet.py``.
"""
import math

import numpy as np
import pytest

from taichi_gear.dynamics import orbits as orb
from taichi_gear.dynamics.deterministic import state_scales
from taichi_gear.params import GearParams
from problems import sol_ivp, sol_ivp_tangent

pytestmark = pytest.mark.slow

CASES = {"table1": GearParams(eps=1e-4, lam=0.0), "low-damping": GearParams(delta=0.5e-4, eps=1e-4, lam=0.0)}
MAX_PERIOD = 4
# measured: max relative difference of the multiplier moduli 5.8e-10 (Table 1, 11 orbits) and 1.8e-8 (δ = 0.5e-4,
# 35 orbits); the tolerance leaves a margin of ~50 and is far below the stability margin 1 − exp(−δm/2) >= 2.5e-5
MU_RTOL = 1e-6
DET_TOL = 1e-9          # det of the DOP853 monodromy vs exp(−δm): rtol 1e-12 over <= 4 periods
RETURN_TOL = 1e-8       # scaled |S^m(x) − x| by DOP853 at the package's orbit point (the search converges to 1e-12)


@pytest.fixture(scope="module", params=list(CASES))
def search(request, ti_cpu):
    p = CASES[request.param]
    return p, orb.find_orbits(p, MAX_PERIOD)


def _tangent(p, o):
    th, ph, J, nc = sol_ivp_tangent(o.theta0, o.phi0, 0.0, float(o.m), p)
    return th, ph, J, nc


def test_multipliers_match_tangent_integration(search):
    p, res = search
    assert len(res.orbits) >= 4
    st, sp = state_scales(p)
    n_impacting = 0
    worst = worst_ret = 0.0
    for o in res.orbits:
        th, ph, J, nc = _tangent(p, o)
        ret = math.hypot((th - o.theta0) / st, (ph - o.phi0) / sp)     # scaled, as the search measures it
        worst_ret = max(worst_ret, ret)
        assert ret < RETURN_TOL, (o.label, th - o.theta0, ph - o.phi0)
        mu = np.linalg.eigvals(J)
        ref = np.sort(np.abs(mu))[::-1]
        got = np.asarray(o.floquet, float)
        rel = np.max(np.abs(got - ref) / ref)
        worst = max(worst, rel)
        assert rel < MU_RTOL, (o.label, got, ref)
        # the stable/saddle label, decided independently
        assert o.stable == bool(ref.max() < 1.0), (o.label, ref)
        # Liouville for the tangent flow itself and for the package's multipliers (no saltation factor)
        assert abs(np.linalg.det(J) - math.exp(-p.delta * o.m)) < DET_TOL
        assert abs(np.prod(np.asarray(o.multipliers)) - math.exp(-p.delta * o.m)) < 1e-6
        n_impacting += (o.n_plus + o.n_minus) > 0 and nc > 0
    print(f"\n{len(res.orbits)} orbits, {n_impacting} impacting; max relative |mu| difference {worst:.2e}, "
          f"max scaled return distance by DOP853 {worst_ret:.2e}")
    assert n_impacting >= 3


def test_no_saltation_jump_at_the_switching_lines(search):
    """The tangent flow carried unchanged across Θ = ±β equals finite differences of the switched flow map.

    A saltation jump (needed where the vector field jumps at the switch) would show up as an O(1) difference;
    the field of eq. (10) is continuous (B is), so the two agree to the FD error."""
    p, res = search
    imp = [o for o in res.orbits if o.n_plus + o.n_minus > 0]
    o = max(imp, key=lambda q: q.n_plus + q.n_minus)
    _, _, J, nc = _tangent(p, o)
    assert nc >= 2
    hs = (1e-8, 1e-8)   # absolute steps in Θ and Φ (both ~1e-3 in size)
    Jfd = np.empty((2, 2))
    for k, h in enumerate(hs):
        e = np.zeros(2)
        e[k] = h
        a = np.array(sol_ivp(o.theta0 + e[0], o.phi0 + e[1], 0.0, float(o.m), p, rtol=1e-13, atol=1e-18)[:2])
        b = np.array(sol_ivp(o.theta0 - e[0], o.phi0 - e[1], 0.0, float(o.m), p, rtol=1e-13, atol=1e-18)[:2])
        Jfd[:, k] = (a - b) / (2 * h)
    err = np.abs(Jfd - J).max() / np.abs(J).max()
    print(f"\n{o.label}: {nc} crossings, FD vs tangent monodromy {err:.2e}")
    # measured 2.3e-6 (Table 1, P(3,2,2), 8 crossings) and 4.7e-5 (δ = 0.5e-4, P(3,5,0), 10 crossings: FD truncation
    # near grazing); a missing or spurious saltation term would change J by O(1)
    assert err < 1e-3


# stable orbits found (measured, default search grids): Table 1 11 orbits, 6 stable; δ = 0.5e-4 35 orbits, 17 stable
# (4, 3, 7, 3 for m = 1..4), among them the grazing P(2, 3, 0) (phase-0 point 7e-8 below β)
MIN_STABLE = {3e-4: (6, set()), 0.5e-4: (17, {1, 2, 3, 4})}
GRAZING = {0.5e-4: [(2, 3, 0)]}


def test_search_finds_the_stable_orbits(search):
    """Every stable orbit is confirmed periodic and stable by the tangent integration above; this checks that the
    search still finds as many as measured, and for δ = 0.5e-4 (Fig. 4) stable orbits of every m = 1..4. An
    independent search is reported to find one more stable period-2 orbit near the grazing boundary Θ ≈ β at
    δ = 0.5e-4 than the search found before its Newton retries at shifted sections: the stable P(2, 3, 0) whose
    phase-0 point lies next to β. It must be among the stable orbits, with its phase-0 point within 1e-6 of β."""
    p, res = search
    n_min, periods = MIN_STABLE[p.delta]
    stable = [o for o in res.orbits if o.stable]
    print(f"\n{len(res.orbits)} orbits, {len(stable)} stable")
    assert len(stable) >= n_min, orb.format_table(res.orbits)
    assert periods <= {o.m for o in stable}
    for m, npl, nmi in GRAZING.get(p.delta, []):
        hits = [o for o in stable if (o.m, o.n_plus, o.n_minus) == (m, npl, nmi)
                and min(abs(abs(a) - p.beta) for a, _ in o.points) < 1e-6]
        assert hits, orb.format_table(res.orbits)
