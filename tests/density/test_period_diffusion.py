"""The numerical-diffusion diagnostic of a stationary PDF over the period (``stationary.period_diffusion``)."""
import numpy as np
import pytest

from taichi_gear.density import diagnostics as D
from taichi_gear.density.pathint import PIOperator
from taichi_gear.density.stationary import period_diffusion, run_stationary
from taichi_gear.grid import default_grid
from taichi_gear.params import preset


@pytest.mark.parametrize("eps", [0.0, 1e-3])
def test_r_is_the_mean_over_the_steps_of_the_period(ti_cpu, eps):
    """With forcing r is the mean of every step's r on the PDF at that step's start (the steps differ); without, the
    steps are one map and r is step 0's."""
    p = preset("fast-relax").replace(eps=eps)
    g = default_grid(p, (48, 40))
    r = run_stationary(p, g, dt=0.25, tol=1e-7, progress=False)
    d = r.meta["diagnostics"]
    op = PIOperator(p, g, 0.25, "bspline", "exact", cache=False)
    ph = r.arrays["phases"]
    if eps == 0.0:
        assert d["r_steps"] == [d["r_step0"]] and d["r"] == d["r_step0"]
        return
    starts = [r.arrays["pdf"]] + [ph[k - 1] for k in range(1, op.K)]
    want = [D.numerical_diffusion(op, starts[k], k, warn=False)["r"] for k in range(op.K)]
    assert len(d["r_steps"]) == op.K == 4
    np.testing.assert_allclose(d["r_steps"], want, rtol=1e-12, atol=1e-15)
    assert d["r"] == pytest.approx(np.mean(want), rel=1e-12)
    assert len(set(np.round(want, 12))) > 1             # with forcing the steps' r differ
    again = period_diffusion(op, r.arrays["pdf"], ph)
    assert again["r"] == d["r"]
