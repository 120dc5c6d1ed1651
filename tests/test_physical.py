"""Physical units (taichi_gear.physical): the map of a gear in SI units onto β, δ, ε, κ, λ of eqs. (9)-(11), its
inverse for reporting, the example gear of Table 1, bad input, the TOML file and the --physical helper."""
import argparse
import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from taichi_gear.params_cli import add_physical_argument, apply_sets
from taichi_gear.params import GearParams, ParamError, preset
from taichi_gear.physical import (EXAMPLE_GEAR, MeshScales, PhysicalGear, from_physical, read_toml, scales,
                                  to_params, to_physical)

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE_TOML = ROOT / "docs" / "examples" / "gear.toml"
TABLE1 = dict(beta=6e-4, delta=3e-4, eps=1e-4, kappa=110.0, lam=1e-5)
ULP = 2.3e-16   # one unit in the last place, relative: the map is a few float divisions

# the same kind of gear written with the other alternative of every pair
OTHER_FORMS = dict(mesh_stiffness=2.0e8, equivalent_mass=1.3, base_radius_1=0.05, backlash_half=30e-6,
                   damping_ratio=0.04, speed_rpm=3000.0, excitation_order=25.0, load_torque=80.0,
                   ste_amplitude=2e-6, noise_force=0.3)


def _close(a: PhysicalGear, b: PhysicalGear, rel=1e-13):
    for f in dataclasses.fields(PhysicalGear):
        x, y = getattr(a, f.name), getattr(b, f.name)
        assert (x is None) == (y is None), f.name
        if x is not None:
            assert x == pytest.approx(y, rel=rel, abs=0.0), f.name


def test_example_gear_gives_table1_to_the_last_digit():
    p = to_params(EXAMPLE_GEAR)
    for name, v in TABLE1.items():
        assert abs(getattr(p, name) - v) <= 2 * ULP * v, (name, getattr(p, name))
    s = scales(EXAMPLE_GEAR)
    assert (s.mass, s.frequency, s.length) == (0.5, 900.0, 0.04)
    assert EXAMPLE_GEAR.damping_ratio_value == pytest.approx(1.0113e-5, rel=1e-4)   # Table 1's δ is very light
    # the inverse gives the example back
    _close(to_physical(p, s), EXAMPLE_GEAR.canonical(), rel=4 * ULP)


@pytest.mark.parametrize("gear", [EXAMPLE_GEAR, PhysicalGear(**OTHER_FORMS)], ids=["example", "other-forms"])
def test_round_trip_physical_dimensionless_physical(gear):
    p, s = to_params(gear), scales(gear)
    back = to_physical(p, s)
    _close(back, gear.canonical())
    q = to_params(back)
    for name in TABLE1:
        assert getattr(q, name) == pytest.approx(getattr(p, name), rel=1e-13)
    assert from_physical(**gear.to_dict()) == p


def test_round_trip_dimensionless_physical_dimensionless(rng):
    for _ in range(20):
        p = GearParams(beta=10 ** rng.uniform(-5, -2), delta=10 ** rng.uniform(-5, 0), eps=10 ** rng.uniform(-6, -1),
                       kappa=10 ** rng.uniform(0, 4), lam=10 ** rng.uniform(-7, -3))
        s = MeshScales(mass=10 ** rng.uniform(-2, 2), frequency=10 ** rng.uniform(0, 4),
                       length=10 ** rng.uniform(-3, 0))
        g = to_physical(p, s)
        q, t = to_params(g), scales(g)
        for name in TABLE1:
            assert getattr(q, name) == pytest.approx(getattr(p, name), rel=1e-13)
        for name in ("mass", "frequency", "length"):
            assert getattr(t, name) == pytest.approx(getattr(s, name), rel=1e-13)


def test_the_alternatives_by_hand():
    g = PhysicalGear(**OTHER_FORMS)
    w = 2 * math.pi * 3000.0 / 60.0 * 25.0
    c = 2 * 0.04 * math.sqrt(2.0e8 * 1.3)
    assert g.frequency == 1250.0
    assert g.damping_coefficient == pytest.approx(c, rel=1e-15)
    assert g.mesh_force_static == pytest.approx(80.0 / 0.05, rel=1e-15)
    assert g.excitation_force == pytest.approx(1.3 * 2e-6 * w * math.sqrt(w * w + (c / 1.3) ** 2), rel=1e-14)
    two = PhysicalGear(**{**EXAMPLE_GEAR.to_dict(), "inertia_2": 4.8e-3, "base_radius_2": 0.08})
    assert two.mass == pytest.approx(1.6e-3 * 4.8e-3 / (1.6e-3 * 0.08**2 + 4.8e-3 * 0.04**2), rel=1e-14)


def test_units_of_every_group_cancel():
    """The dimensional check of the map (module docstring, step 4-5): exponents of (kg, m, s) of each group."""
    kg, m, s = np.eye(3)
    N = kg + m - 2 * s
    unit = dict(k=N - m, mass=kg, Omega=-s, c=N + s - m, b=m, F=N, sigma_F=N + 0.5 * s)
    L = unit["F"] - (unit["c"] + unit["Omega"])                       # L = F_s / (4π c Ω)
    np.testing.assert_array_equal(L, m)
    groups = dict(beta=unit["b"] - L, delta=unit["c"] - unit["mass"] - unit["Omega"],
                  eps=unit["F"] - unit["mass"] - 2 * unit["Omega"] - L,
                  kappa=unit["k"] - unit["mass"] - 2 * unit["Omega"],
                  lam=unit["sigma_F"] - unit["mass"] - L - 1.5 * unit["Omega"])
    for name, e in groups.items():
        np.testing.assert_array_equal(e, 0.0, err_msg=name)


def test_one_derived_quantity_by_hand():
    """The contact natural frequency and the static deflection of the example gear, worked out by hand."""
    p, s = to_params(EXAMPLE_GEAR), scales(EXAMPLE_GEAR)
    # f_n = sqrt(k/m)/(2π) = sqrt(8.91e7 / 0.5)/(2π) = 13349.16 rad/s / 2π = 2124.6 Hz
    assert math.sqrt(8.91e7 / 0.5) / (2 * math.pi) == pytest.approx(2124.6, abs=0.05)
    # dimensionless: ω = sqrt(2κ) = sqrt(220) = 14.832 rad per period -> 14.832/(2π) cycles x 900 Hz
    assert s.per_second(p.omega / (2 * math.pi)) == pytest.approx(2124.6, abs=0.05)
    # static deflection F_s/k = 61.0726 N / 8.91e7 N/m = 0.68544 µm = L · 4πδ/(2κ)
    assert s.displacement_um(p.contact_offset) == pytest.approx(0.68544, abs=5e-6)
    # at Θ = β + 4πδ/(2κ) the mesh force 2κB(Θ) is the static force 4πδ, in N F_s = 19.44π = 61.0726 N
    assert s.mesh_force(p.beta + p.contact_offset, p) == pytest.approx(61.0726, abs=5e-5)
    assert s.newtons(4 * math.pi * p.delta) == pytest.approx(EXAMPLE_GEAR.mesh_force_static, rel=1e-14)
    # rates: 1 per period = 900 per second = 3.24e6 per hour; time: 1 period = 1/900 s; speed Φ = 1: LΩ = 36 m/s
    assert (s.per_second(1.0), s.per_hour(1.0), s.seconds(1.0)) == pytest.approx((900.0, 3.24e6, 1 / 900.0))
    assert s.velocity(1.0) == pytest.approx(36.0)
    np.testing.assert_allclose(s.mesh_force(np.array([0.0, -1e-3]), p), [0.0, 8.91e7 * 0.04 * (-4e-4)])


@pytest.mark.parametrize("change,name", [
    (dict(equivalent_mass=-0.5), "equivalent_mass"), (dict(mesh_stiffness=0.0), "mesh_stiffness"),
    (dict(damping=-1.0), "damping"), (dict(noise_force=-1e-3), "noise_force"),
    (dict(backlash_half=math.nan), "backlash_half"), (dict(forcing_frequency=math.inf), "forcing_frequency"),
    (dict(static_force="60 N"), "static_force"), (dict(force_amplitude=True), "force_amplitude"),
])
def test_bad_input_names_the_parameter_and_its_range(change, name):
    base = dict(mesh_stiffness=8.91e7, equivalent_mass=0.5, backlash_half=24e-6, damping=0.135,
                forcing_frequency=900.0, static_force=61.07, force_amplitude=1.62, noise_force=0.0054)
    with pytest.raises(ParamError) as e:
        PhysicalGear(**{**base, **change})
    assert name in str(e.value) and "allowed" in str(e.value)


def test_missing_or_doubled_alternatives_are_named():
    base = EXAMPLE_GEAR.to_dict()
    with pytest.raises(ParamError, match="backlash_half or backlash_total.*given: backlash_half, backlash_total"):
        PhysicalGear(**{**base, "backlash_half": 24e-6})
    with pytest.raises(ParamError, match="damping or damping_ratio.*given: none"):
        PhysicalGear(**{k: v for k, v in base.items() if k != "damping"})
    with pytest.raises(ParamError, match="missing: base_radius_2"):
        PhysicalGear(**{k: v for k, v in base.items() if k != "base_radius_2"})
    with pytest.raises(ParamError, match="load_torque needs base_radius_1"):
        PhysicalGear(**{**OTHER_FORMS, "base_radius_1": None})
    # a gear whose dimensionless value is out of GearParams' range: the message names both
    with pytest.raises(ParamError, match=r"beta .* out of range.*from the physical gear: m = 0.5 kg"):
        to_params(PhysicalGear(**{**base, "backlash_total": 0.1}))
    with pytest.raises(ParamError, match="scale length"):
        MeshScales(mass=1.0, frequency=1.0, length=-1.0)


def test_toml_example_file_and_bad_files(tmp_path):
    assert read_toml(EXAMPLE_TOML) == EXAMPLE_GEAR
    t = tmp_path / "g.toml"
    t.write_text("[gear]\nmesh_stiffness = 8.91e7\nequivalent_mass = 0.5\nbacklash_half = 24e-6\ndamping = 0.135\n"
                 "forcing_frequency = 900.0\nstatic_force = 61.07256118578558\nforce_amplitude = 1.62\n")
    assert to_params(read_toml(t)).kappa == pytest.approx(110.0, rel=1e-15)
    t.write_text("mesh_stifness = 1e8\n")
    with pytest.raises(ParamError, match="unknown key 'mesh_stifness'; valid keys: mesh_stiffness"):
        read_toml(t)
    t.write_text("mesh_stiffness = = 1\n")
    with pytest.raises(ParamError, match="not readable TOML"):
        read_toml(t)
    t.write_text("equivalent_mass = 0.5\n")
    with pytest.raises(ParamError, match="mesh_stiffness"):
        read_toml(t)
    with pytest.raises(ParamError, match="does not exist"):
        read_toml(tmp_path / "none.toml")


def test_physical_option_helpers():
    parser = argparse.ArgumentParser()
    add_physical_argument(parser)
    args = parser.parse_args(["--physical", str(EXAMPLE_TOML)])
    p = apply_sets(preset("mesh-stiffness"), ["lam=2e-5"], physical=args.physical)
    assert p.lam == 2e-5 and p.kappa_amp == 0.2                      # --set on top; the modulation from the preset
    for name in ("beta", "delta", "eps", "kappa"):
        assert getattr(p, name) == pytest.approx(TABLE1[name], rel=1e-15)
    assert apply_sets(preset("table1"), []) == preset("table1")       # without --physical: unchanged
