"""scripts/sweep_vs_alone.py: which side of a map point it reads, and when a point agrees with its solve alone."""
import json

import numpy as np
import xarray as xr

from problems import load_script


def _sweep():
    dims = ("delta", "eps")
    pi_meta = json.dumps(dict(status="ok"))
    mc_meta = json.dumps(dict(pi=dict(status="unreliable", metrics=dict(mass_upper=0.3, mass_upper_error=0.02))))
    return xr.Dataset(dict(method=(dims, np.array([["PI", "MC"]], dtype=object)),
                           result_status=(dims, np.array([["warning", "ok"]], dtype=object)),
                           job_meta=(dims, np.array([[pi_meta, mc_meta]], dtype=object)),
                           pi_mass_upper=(dims, [[0.5, 0.3]]), mass_upper=(dims, [[0.5, 0.25]]),
                           mass_upper_error=(dims, [[0.004, 0.001]]), error_estimate=(dims, [[0.012, 0.08]]),
                           nodes=(dims, [[1000.0, 2000.0]]), wall_s=(dims, [[5.0, 60.0]])),
                      coords=dict(delta=[3e-4], eps=[1e-4, 1e-3]),
                      attrs=dict(base_params=json.dumps(dict(beta=6e-4, delta=3e-4, eps=1e-4, kappa=110.0, lam=1e-5))))


def test_the_map_side_is_the_pi_answer_also_of_a_stand_in_point():
    mod, ds = load_script("sweep_vs_alone"), _sweep()
    assert mod.map_points(ds, "pi", None) == [(0, 0)] and mod.map_points(ds, "all", None) == [(0, 0), (0, 1)]
    assert mod.map_points(ds, "pi", "0,1; 0,0") == [(0, 1), (0, 0)]
    a, b = mod.map_side(ds, 0, 0), mod.map_side(ds, 0, 1)
    assert (a["status"], a["p"], a["pm"], a["standin"]) == ("warning", 0.5, 0.004, False)
    assert (b["status"], b["p"], b["pm"], b["standin"]) == ("unreliable", 0.3, 0.02, True)   # not the MC value
    p = mod.params_of(ds, 0, 1)
    assert (p.delta, p.eps, p.beta, p.kappa) == (3e-4, 1e-3, 6e-4, 110.0)


def test_a_point_agrees_only_with_the_same_status_and_p_within_both_bounds():
    mod = load_script("sweep_vs_alone")
    side = lambda status, p, pm: dict(status=status, p=p, pm=pm)
    assert mod.agree(side("ok", 0.50, 0.004), side("ok", 0.506, 0.003))["agrees"]
    assert not mod.agree(side("ok", 0.50, 0.004), side("ok", 0.508, 0.003))["p_within"]
    r = mod.agree(side("ok", 0.50, 0.004), side("warning", 0.50, 0.003))
    assert not r["agrees"] and not r["same_status"] and r["p_within"]
    assert not mod.agree(side("ok", 0.5, float("nan")), side("ok", 0.5, 0.003))["agrees"]
