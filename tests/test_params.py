import math

import numpy as np
import pytest

from taichi_gear import backend
from taichi_gear.grid import Grid, default_grid, parse_grid, parse_range
from taichi_gear.initial import GaussInit, parse_init
from taichi_gear.io import read_result, save_result
from taichi_gear.model import backlash, exact_stationary_pdf, potential
from taichi_gear.params_cli import apply_sets
from taichi_gear.params import GearParams, ParamError, PRESETS, preset


def test_table1_defaults():
    p = preset("table1")
    assert (p.beta, p.delta, p.eps, p.kappa, p.lam) == (6e-4, 3e-4, 1e-4, 110.0, 1e-5)
    assert preset("low-damping").delta == 0.5e-4
    # the scales quoted in the brief: blob std 2.75e-5 in Θ and 4.1e-4 in Φ
    assert p.sigma_phi == pytest.approx(4.08e-4, rel=1e-3)
    assert p.sigma_theta == pytest.approx(2.75e-5, rel=1e-3)


@pytest.mark.parametrize("name,value", [("beta", 0.0), ("beta", -1e-4), ("kappa", -1.0), ("kappa", 0.0),
                                        ("delta", -1e-9), ("lam", -1.0), ("eps", -1e-3), ("beta", math.inf),
                                        ("delta", math.nan)])
def test_invalid_values_name_parameter_and_range(name, value):
    with pytest.raises(ParamError) as e:
        GearParams(**{name: value})
    assert name in str(e.value) and "allowed" in str(e.value)


def test_frozen_and_keyword_only():
    p = GearParams()
    with pytest.raises(Exception):
        p.beta = 1.0
    with pytest.raises(TypeError):
        GearParams(6e-4)  # positional


def test_sets_and_unknown_names():
    p = apply_sets(preset("table1"), ["kappa=50", "lam=1e-4"])
    assert p.kappa == 50 and p.lam == 1e-4
    with pytest.raises(ParamError, match="valid names: beta, delta, eps, kappa, lam"):
        apply_sets(preset("table1"), ["foo=1"])
    with pytest.raises(ParamError, match="valid presets"):
        preset("nope")
    with pytest.raises(ParamError, match="NAME=VALUE"):
        apply_sets(preset("table1"), ["kappa"])
    with pytest.raises(ParamError, match="kappa"):
        apply_sets(preset("table1"), ["kappa=abc"])


def test_backlash_eq3():
    b = 6e-4
    y = np.array([-2e-3, -b, -1e-4, 0.0, b, 1e-3])
    np.testing.assert_array_equal(backlash(y, b), [-2e-3 + b, 0, 0, 0, 0, 1e-3 - b])


def test_exact_pdf_is_boltzmann_and_contact_probability():
    p = PRESETS["unforced"]
    th = np.linspace(-2e-3, 2e-3, 20001)
    ph = np.linspace(-3e-3, 3e-3, 301)
    pdf = exact_stationary_pdf(th, ph, p)
    assert pdf.sum() * (th[1] - th[0]) * (ph[1] - ph[0]) == pytest.approx(1.0, rel=1e-12)
    m = pdf.sum(1) * (ph[1] - ph[0])
    # P(Θ > β) of the exact ε = 0 PDF: 0.58 (docs/numerics.md)
    assert m[th > p.beta].sum() * (th[1] - th[0]) == pytest.approx(0.58, abs=0.005)
    # log-density ratio between two nodes is −(2δ/λ²) ΔH
    a = 2 * p.delta / p.lam**2
    i, j = 12000, 12100
    assert np.log(m[i] / m[j]) == pytest.approx(-a * (potential(th[i], p) - potential(th[j], p)), rel=1e-6)
    with pytest.raises(ValueError):
        exact_stationary_pdf(th, ph, preset("table1"))


def test_grid_and_validation():
    g = default_grid(preset("table1"), (64, 32))
    assert g.theta.shape == (64,) and g.phi.shape == (32,)
    assert g.theta_min < -6e-4 and g.theta_max > 6e-4
    assert g.theta[1] - g.theta[0] == pytest.approx(g.dtheta)
    assert g.mass(np.ones(g.shape)) == pytest.approx((g.theta_max - g.theta_min) * (g.phi_max - g.phi_min))
    assert Grid.from_dict(g.to_dict()) == g
    with pytest.raises(ParamError, match="inverted"):
        parse_range("1,0", "--theta-range")
    with pytest.raises(ParamError, match="grid = "):
        parse_grid("4x4")
    with pytest.raises(ParamError, match="grid = "):
        parse_grid("abc")
    with pytest.raises(ParamError, match="n_theta"):
        Grid(theta_min=0, theta_max=1, n_theta=2, phi_min=0, phi_max=1, n_phi=16)


def test_initial_pdf_spec():
    p = preset("table1")
    ini = parse_init(None, p)
    g = default_grid(p, (128, 64))
    assert g.mass(ini.pdf(g)) == pytest.approx(ini.mass_on_grid(g), rel=1e-3)
    assert parse_init("gauss:0,0,1e-4,1e-3", p) == GaussInit(mt=0, mp=0, st=1e-4, sp=1e-3)
    with pytest.raises(ParamError, match="^init 'gauss:1,2'"):
        parse_init("gauss:1,2", p)
    with pytest.raises(ParamError, match="mass"):
        parse_init("gauss:0.01,0,1e-4,1e-4", p).check_on(g)


def test_result_round_trip(tmp_path):
    arrays = dict(theta=np.linspace(0, 1, 5), pdf=np.arange(6.0).reshape(2, 3))
    meta = dict(params=GearParams().to_dict(), scheme="x", nested={"a": [1, 2]})
    save_result(tmp_path / "r", arrays, meta)
    a2, m2 = read_result(tmp_path / "r")
    for k in arrays:
        np.testing.assert_array_equal(a2[k], arrays[k])
    assert m2["params"] == meta["params"] and m2["nested"] == meta["nested"] and "package_version" in m2
    assert GearParams(**m2["params"]) == GearParams()


def test_backend_bad_arch():
    with pytest.raises(ParamError, match="arch"):
        backend.init("tpu")


def test_backend_records_arch(ti_cpu):
    assert ti_cpu["arch"] in ("x64", "arm64") and ti_cpu["precision"] == "f64"
