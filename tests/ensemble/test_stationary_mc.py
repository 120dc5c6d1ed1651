"""Stationary Monte Carlo (ensemble/stationary.py): the independent long-run check of stationary PI.

Against the exact stationary PDF of the unforced gear (ε = 0, p ∝ exp(−(2δ/λ²)(Φ²/2 + V(Θ)))): its upper
contact mass P(Θ > β) is a closed-form integral (``autogrid.exact_theta_support``). CPU backend.
"""
import numpy as np
import pytest

from taichi_gear.density.autogrid import exact_theta_support
from taichi_gear.ensemble.stationary import run_mc_stationary, stationary_mc_grid
from taichi_gear.params import GearParams, ParamError, preset

FAST = GearParams(eps=0.0, delta=0.1, lam=0.05)      # relaxes in 10 periods; P(Θ > β) = 0.761, many crossings


def test_grid_puts_beta_on_a_cell_edge():
    for p in (FAST, preset("table1"), preset("mesh-stiffness")):
        g = stationary_mc_grid(p)
        edge = (p.beta - g.theta_min) / g.dtheta
        assert abs(edge - round(edge)) < 1e-9 and g.theta_min < p.beta < g.theta_max


def test_stationary_mc_matches_the_exact_contact_mass(ti_cpu):
    exact = exact_theta_support(FAST)[2]
    r = run_mc_stationary(FAST, paths=4000, seed=3, progress=False)
    s = r.meta["stationary_mc"]
    print(f"\nstationary MC P(Θ>β) {s['p_upper']:.4f} ± {s['p_upper_se']:.4f}, exact {exact:.4f}")
    assert s["relax_periods"] == 45 and s["window_periods"] == 15 and s["relax_residual"] < 0.012
    assert s["p_upper_se"] < 0.01 and abs(s["p_upper"] - exact) < 4 * s["p_upper_se"] + 1e-3
    assert s["outside"] < 1e-3 and r.meta["mean_phases"] == 1 and "P(Θ>β) (phase 0)" in r.message


@pytest.mark.parametrize("bad, match", [(dict(batches=2), "^batches = 2"), (dict(window_periods=0), "window")])
def test_bad_arguments_are_named(bad, match):
    with pytest.raises(ParamError, match=match):
        run_mc_stationary(FAST, paths=10, progress=False, **bad)
    with pytest.raises(ParamError, match="delta"):
        run_mc_stationary(FAST.replace(delta=0.0), paths=10, progress=False)
