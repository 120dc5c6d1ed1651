"""The stationary error estimate against the exact ε = 0 PDF, and the parameter-study script's smoke run."""

import pytest
from problems import load_script

from taichi_gear.trust import DEFAULT_TOL


def _study():
    return load_script("param_study_eps0")


def test_param_study_quick_smoke(ti_cpu, capsys, tmp_path):
    rows = _study().main(["--quick", "--max-points", "1", "--json", str(tmp_path / "s.json")])
    out = capsys.readouterr().out
    assert len(rows) == 1 and "| δ | λ |" in out and (tmp_path / "s.json").exists()
    r = rows[0]
    # the first quick point (δ = 3e-2, fast relaxation) on 6 cells per σ: its true L1 error against the exact ε = 0
    # PDF (measured 0.0033) is within half the tolerance, so the estimate must not call it unreliable, and the
    # estimate is no gross under-estimate of that true error (the slow test's rule; measured 0.0085)
    assert r["l1"] <= DEFAULT_TOL / 2, r["l1"]
    assert r["status"] != "unreliable", r["message"]
    assert r["estimate"] >= 0.5 * r["l1"], (r["estimate"], r["l1"])


# ε = 0 cases that relax fast (δ >= 3e-3) on deliberately coarse grids (5-8 cells per σ) so that the errors are
# of the size of the tolerance; the estimate (difference to the solve with 0.75x the cells and 2x the step)
# should bound the true L1 error of the period-mean PDF in most of them.
BOUND_CASES = [
    (dict(delta=3e-2, lam=1e-3, beta=6e-4, kappa=110.0), 5.0),
    (dict(delta=3e-2, lam=1e-4, beta=3e-4, kappa=300.0), 6.0),
    (dict(delta=1e-2, lam=3e-4, beta=1e-3, kappa=50.0), 5.0),
    (dict(delta=1e-2, lam=3e-5, beta=6e-4, kappa=200.0), 6.0),
    (dict(delta=3e-3, lam=1e-4, beta=6e-4, kappa=110.0), 6.0),
    (dict(delta=3e-3, lam=1e-3, beta=4e-4, kappa=150.0), 8.0),
]


@pytest.mark.slow
def test_error_estimate_bounds_the_true_error_in_most_eps0_cases(ti_cpu):
    study = _study()
    rows = [study.run_point(kw, n_sigma=n) for kw, n in BOUND_CASES]
    bounded = sum(r["bounded"] for r in rows)
    assert bounded >= len(rows) - 1, [(r["l1"], r["estimate"]) for r in rows]
    for r in rows:   # never 'ok' with an error beyond the tolerance
        assert not (r["status"] == "ok" and r["l1"] > 0.02)
        assert r["estimate"] >= 0.5 * r["l1"]   # never a gross under-estimate


@pytest.mark.slow
@pytest.mark.parametrize("lam, goal", [(1e-4, 0.0134), (1e-5, 0.02)])
def test_table1_eps0_stationary_on_defaults(ti_cpu, lam, goal):
    """`pi --preset table1 --set eps=0 --set lam=... --stationary` on the defaults (tens of minutes on 2 cores)."""
    r = _study().run_point(dict(delta=3e-4, lam=lam, beta=6e-4, kappa=110.0))
    assert r["l1"] <= goal and r["status"] != "unreliable"


@pytest.mark.slow
def test_fast_transient_keeps_its_mass_on_defaults(ti_cpu, tmp_path):
    """`pi --set eps=0 --set delta=3e-2 --set lam=1e-3 --periods 300`: the first impacts stay on the grid."""
    from taichi_gear.metrics import l1_distance
    from taichi_gear.density.transient import run_pi_checked
    from taichi_gear.model import exact_stationary_pdf
    from taichi_gear.params import GearParams
    p = GearParams(eps=0.0, delta=3e-2, lam=1e-3)
    res, v = run_pi_checked(p, periods=300, dt=0.05, progress=False)
    bk = res.meta["bookkeeping"]
    assert bk["mass_lost_total"] <= 1e-3
    a = res.arrays
    assert l1_distance(a["pdf"], exact_stationary_pdf(a["theta"], a["phi"], p), a["theta"], a["phi"])["joint"] <= 0.01
    assert v.status != "unreliable"
