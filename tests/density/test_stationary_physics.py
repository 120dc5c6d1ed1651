"""Per-point physics and the gear ± of a stationary result (density.checked.run_stationary_checked,
density.physics), and the engineering summary of it (taichi-gear summary)."""
import math

import numpy as np
import pytest

from taichi_gear.params import GearParams

FAST = GearParams(eps=0.0, delta=3e-2, lam=1e-3)      # the fast-relax preset: ε = 0, an exact PDF


@pytest.fixture(scope="module")
def solved(ti_cpu, tmp_path_factory):
    from taichi_gear.density.checked import run_stationary_checked
    out = tmp_path_factory.mktemp("fast")
    return run_stationary_checked(FAST, max_nodes=5000, mixing=True, out_dir=out), out


def test_one_maximum_in_contact_as_the_exact_pdf(solved):
    """At ε = 0 the exact density ∝ exp(−(2δ/λ²)(Φ²/2 + V)) has one maximum, at Φ = 0 in the upper contact
    (V decreases through the free play and rises in contact): one maximum holding all the mass, at every phase."""
    r, _ = solved
    ph = r.meta["physics"]
    assert ph["n_maxima"] == 1 and ph["n_maxima_max"] == 1
    assert ph["maxima_regions"] == ["upper"] and ph["maxima_masses"][0] == pytest.approx(1.0, abs=1e-12)
    g = r.meta["grid"]
    assert abs(ph["maxima_phi"][0]) <= (g["phi_max"] - g["phi_min"]) / g["n_phi"]


def test_mixing_time_against_the_operator_decay(solved, ti_cpu):
    """|μ₂| of the period map against the decay of a zero-mass perturbation under P (power iteration on the
    deflated operator): after m periods its norm falls by about |μ₂|^m."""
    from taichi_gear.density.pathint import PIOperator
    from taichi_gear.grid import Grid
    r, _ = solved
    ph = r.meta["physics"]
    assert ph["mixing_converged"] and math.isfinite(ph["mixing_periods"])
    g = Grid(**r.meta["grid"])
    op = PIOperator(FAST, g, r.meta["dt"], "bspline", "exact", cache=False)
    p = np.asarray(r.arrays["pdf"], dtype=float)
    w = p / g.mass(p)
    rng = np.random.default_rng(3)
    x = rng.standard_normal(g.shape) * np.sqrt(np.abs(p))
    x -= w * g.mass(x)
    m = 60
    norms = []
    for _ in range(m):
        x = op.periods(x, 1, stats=False)
        x -= w * g.mass(x)
        norms.append(np.linalg.norm(x))
    rate = (norms[-1] / norms[m // 2 - 1]) ** (1.0 / (m - m // 2))
    assert rate == pytest.approx(ph["mu2_abs"], rel=0.02)


def test_gear_metrics_carry_an_estimate(solved):
    """The error-estimate solve also gives |fine − coarse| of the gear metrics; at ε = 0 the mean mesh force
    balances the mean drive, E[2κB(Θ)] = 4πδ (E[dΦ] = 0), within that ± (and within 1 % of it)."""
    r, _ = solved
    est = r.meta["error_estimate"]["gear"]
    gm = r.meta["gear"]
    assert "coarse_gear" not in r.meta["error_estimate"]
    assert set(est) >= {"dynamic_factor", "force_mean", "force_q999"}
    assert gm["force_mean"] == pytest.approx(4 * math.pi * FAST.delta, rel=0.01)
    # a quantile is a node's force: its ± is at least one Θ cell's step 2κΔΘ (the dynamic factor's over 4πδ)
    step = 2 * FAST.kappa * (1 + abs(FAST.kappa_amp)) * (r.meta["grid"]["theta_max"] - r.meta["grid"]["theta_min"]) \
        / r.meta["grid"]["n_theta"]
    assert all(est[k] >= step * (1 - 1e-12) for k in ("force_q50", "force_q99", "force_q999"))
    assert est["dynamic_factor"] >= step / (4 * math.pi * FAST.delta) * (1 - 1e-12)


def test_summary_command_prints_every_figure_with_its_error(solved, capsys):
    from taichi_gear import cli
    _, out = solved
    assert cli.main(["summary", str(out)]) == 0
    text = capsys.readouterr().out
    line = [ln for ln in text.splitlines() if ln.startswith("dynamic factor")][0]
    assert "±" in line and "not estimated" not in line
    assert text.splitlines()[-1].startswith("ok") or text.splitlines()[-1].startswith("warning")
    assert cli.main(["summary", str(out / "nothing")]) == 2


def test_mixing_needs_the_stationary_solve(tmp_path, no_kernels):
    from taichi_gear import cli
    assert cli.main(["pi", "--mixing", "--out", str(tmp_path / "x")]) == 2
