"""analysis.summary: engineering names with their ± from the result's meta (stationary PI, time-stepped PI,
stationary Monte Carlo), SI values through a physical gear, a saved result read back."""
import math

import numpy as np
import pytest

from taichi_gear.analysis.summary import ENTRIES, NOT_ESTIMATED, summary
from taichi_gear.io import save_result
from taichi_gear.params import GearParams, ParamError
from taichi_gear.physical import EXAMPLE_GEAR, scales

PARAMS = GearParams().to_dict()
GEAR = dict(force_mean=0.00377, force_rms=0.00607, force_q50=0.0016, force_q99=0.0181, force_q999=0.0259,
            force_static=4 * math.pi * 3e-4, dynamic_factor=0.0259 / (4 * math.pi * 3e-4), dte_mean=-2.3e-5,
            dte_rms=6.46e-5, separations_per_period=1.5237, backside_impacts_per_period=0.0,
            free_at_cycle_start=0.4296, contact_loss_per_cycle=1 - 0.5704 * math.exp(-1.5237))
METRICS = dict(mass_upper=0.5704, mass_lower=0.0, mass_free=0.4296, impacts_upper=1.5237, impacts_lower=0.0,
               force_mean=0.00377, force_std=0.00476, regime="one-sided impacts (upper)")
ERRORS = dict(mass_upper=8.9e-4, mass_lower=7.7e-4, mass_free=8.9e-4, impacts_upper=1.6e-4, impacts_lower=0.0,
              force_mean=1.2e-7, force_std=2e-6)


def stationary_meta(status="ok"):
    return dict(kind="stationary", status=status, message="all checks passed", params=PARAMS, metrics=METRICS,
                gear=GEAR, error_estimate=dict(metrics=ERRORS, l1=0.0034))


def test_stationary_entries_take_the_metric_errors():
    s = summary(stationary_meta())
    assert [e.key for e in s.entries] == list(ENTRIES)
    assert (s["contact_loss"].value, s["contact_loss"].error) == (0.4296, 8.9e-4)
    assert (s["separations"].value, s["separations"].error) == (1.5237, 1.6e-4)      # the error of impacts_upper
    assert "exits = entries" in s["separations"].error_source
    assert s["force_mean"].error == 1.2e-7 and s["force_static"].error == 0.0
    assert s["force_q999"].error is None and s["force_q999"].error_source == NOT_ESTIMATED
    assert s["dynamic_factor"].value == pytest.approx(6.87, abs=0.01)
    lines = s.lines()
    assert lines[-1] == "ok: all checks passed"
    assert "P(contact loss) (P(|Θ| <= β), free-play mass) = 0.4296 ± 0.00089" in lines[0]
    assert "(± not estimated)" in s["te_rms"].text()


def test_si_values_through_the_example_gear():
    s = summary(stationary_meta(), gear=EXAMPLE_GEAR)
    sc = scales(EXAMPLE_GEAR)
    v, e, u = s["separations"].si
    assert u == ("per s", "per h") and v == pytest.approx((1.5237 * 900, 1.5237 * 900 * 3600))
    assert e == pytest.approx((1.6e-4 * 900, 1.6e-4 * 900 * 3600))
    assert s["force_static"].si[0][0] == pytest.approx(EXAMPLE_GEAR.mesh_force_static, rel=1e-12)   # 61.07 N
    assert s["te_rms"].si == ((pytest.approx(sc.displacement_um(6.46e-5)),), None, ("µm",))
    assert s["contact_loss"].si is None
    with pytest.raises(ParamError, match="does not give the result's parameters"):
        summary(dict(stationary_meta(), params=GearParams(kappa=50.0).to_dict()), gear=EXAMPLE_GEAR)


def test_time_stepped_pi_takes_the_gear_errors():
    gear_err = {k: 0.01 * abs(v) for k, v in GEAR.items()}
    meta = dict(kind="pi", status="warning", message="m", params=PARAMS, gear=GEAR,
                error_estimate=dict(metrics=ERRORS, fine_metrics=METRICS, gear=gear_err))
    s = summary(meta)
    assert s["force_q999"].error == pytest.approx(0.01 * 0.0259)
    assert s["separations"].error == pytest.approx(0.01 * 1.5237) and "gear metrics" in s["separations"].error_source
    assert s["contact_loss"].value == 0.4296


def test_monte_carlo_standard_errors_and_unreliable():
    smc = dict(p_upper=0.583, p_upper_bound=0.003, p_lower=0.001,
               per_start=[dict(p_lower_se=4e-4), dict(p_lower_se=3e-4)])
    meta = dict(kind="mc", status="unreliable", message="not yet stationary", params=PARAMS, stationary_mc=smc,
                gear=dict(GEAR, separations_std_error=0.004, backside_impacts_std_error=0.0))
    s = summary(meta)
    assert s["contact_loss"].value == pytest.approx(1 - 0.583 - 0.001)
    assert s["contact_loss"].error == pytest.approx(0.003 + 5e-4 / 2)
    assert (s["separations"].error, s["separations"].error_source) == (0.004, "Monte Carlo standard error")
    assert s["force_q50"].error is None
    assert all("n/a (unreliable)" in line for line in s.lines()[:-1])


def test_a_saved_result_and_missing_quantities(tmp_path):
    save_result(tmp_path / "r", dict(theta=np.zeros(2)), stationary_meta())
    assert summary(tmp_path / "r").to_dict()["entries"]["contact_loss"]["value"] == 0.4296
    bare = summary(dict(kind="pi", status="ok", message="", params=PARAMS))
    assert bare["separations"].value is None and bare["separations"].text().endswith("not measured")
    with pytest.raises(ParamError, match="result"):
        summary(42)
