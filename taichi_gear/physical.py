"""A gear pair in physical units and its map onto the dimensionless model of eqs. (9)-(11).

The model in SI units, along the line of action (x the mesh deflection, m; t in s)::

    m ẍ + c ẋ + k B_b(x) = F_s + F_a cos(2πΩt) + σ_F ξ(t)            (1)-(8), in translation

with m the equivalent mass, c the mesh damping, k the mean mesh stiffness, B_b the dead zone of eq. (3) of
half-width b (half the total backlash), F_s the static mesh force, F_a cos(2πΩt) the excitation at the forcing
frequency Ω (Hz) and ξ white noise, E[ξ(t)ξ(s)] = δ(t − s). The map, step by step
(every group is checked to be dimensionless in its line):

1. Equivalent mass. Two gears of inertias I₁, I₂ (kg m²) on base radii r₁, r₂ (m), x = r₁θ₁ − r₂θ₂ + e(t)
   (eq. (6) in translation): subtracting the two equations (1) gives ẍ − ë = r₁T₁/I₁ + r₂T₂/I₂ − F (r₁²/I₁ +
   r₂²/I₂), so m = I₁I₂ / (I₁r₂² + I₂r₁²)  [kg m² · kg m² / (kg m² · m²) = kg]. A load torque T₁ on gear 1
   balanced by the output torque gives F_s = T₁/r₁  [N m / m = N].
2. Excitation. A static transmission error (or eccentricity) e(t) = e₀ cos 2πΩt enters as m ë + c ė, eq. (8);
   its amplitude is F_a = m e₀ ω √(ω² + (c/m)²), ω = 2πΩ  [kg · m · s⁻¹ · s⁻¹ = N]. The phase of the c ė part,
   atan(c/(mω)), only shifts the time origin and is dropped, as eq. (8) does. A given force amplitude is F_a.
3. Time. t̃ = Ω t: the forcing period is 1 (eq. (9)); d/dt = Ω d/dt̃, so ẋ = LΩ Φ and ẍ = LΩ² Φ̇.
4. Length. x = L Θ. Dividing (1) by m Ω² L gives eq. (9) with
   δ = c / (m Ω)                  [N s m⁻¹ / (kg s⁻¹) = 1],
   κ = k / (2 m Ω²)               [N m⁻¹ / (kg s⁻²) = 1]    (the contact force is 2κB(Θ)),
   β = b / L                      [m / m = 1],
   ε = F_a / (m Ω² L)             [N / (kg s⁻² m) = 1],
   and a constant term F_s / (m Ω² L) that eq. (9) writes 4πδ. That fixes the length scale:
   L = F_s / (4π c Ω)             [N / (N s m⁻¹ · s⁻¹) = m].
   In the paper's own drive (equal gears, shaft friction d, torque F = 4πdΩ of eq. (5)) this is L = r and Θ
   is the relative rotation in radians; for a gear with its own load L is the deflection unit that makes the
   mean drive read 4πδ. The static deflection is then Θ − β = 2πδ/κ, i.e. x − b = F_s/k, as it must be.
5. Noise. With W(t) standard Brownian motion in seconds, W̃(t̃) = √Ω W(t̃/Ω) is standard in periods; dividing
   dẋ = … dt + (σ_F/m) dW by LΩ gives dΦ = … dt̃ + λ dW̃ with
   λ = σ_F / (m L Ω^{3/2})        [N s^½ / (kg m s^{-3/2}) = 1].
   σ_F (N s^½) is the force noise intensity: its two-sided spectral density is σ_F² N²/Hz (one-sided 2σ_F²).

Back to physical units for reporting (``MeshScales``): a time t̃ is t̃/Ω s, a displacement Θ (the dynamic
transmission error, relative to the mesh) is LΘ m, a velocity Φ is LΩΦ m/s, a force f of eq. (9) (2κB(Θ),
4πδ) is m Ω² L f N, and a rate per period is Ω per second and 3600 Ω per hour.

``EXAMPLE_GEAR`` is a 30-tooth pair at 1800 rpm excited at the mesh frequency (Ω = 900 Hz) whose numbers give
Table 1 (β = 6e-4, δ = 3e-4, ε = 1e-4, κ = 110, λ = 1e-5): L = r = 40 mm. Its damping ratio
ζ = c/(2√(km)) = 1.0e-5 shows how light Table 1's δ is; ζ = 0.05 would be δ ≈ 1.5.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from taichi_gear.params import GearParams, ParamError

__all__ = ["PhysicalGear", "MeshScales", "to_params", "from_physical", "scales", "to_physical", "read_toml",
           "EXAMPLE_GEAR", "SECONDS_PER_HOUR"]

SECONDS_PER_HOUR = 3600.0
MAX_PHYSICAL = 1e15   # finite upper bound of every physical input (SI units): beyond any gear, below overflow

# name -> (description with its unit, allowed-range text, predicate); None values are "not given"
_RULES = {
    "mesh_stiffness": ("mean mesh stiffness k (N/m)", "0 < mesh_stiffness", lambda v: v > 0),
    "equivalent_mass": ("equivalent mass m (kg)", "0 < equivalent_mass", lambda v: v > 0),
    "inertia_1": ("inertia I1 of gear 1 (kg m^2)", "0 < inertia_1", lambda v: v > 0),
    "inertia_2": ("inertia I2 of gear 2 (kg m^2)", "0 < inertia_2", lambda v: v > 0),
    "base_radius_1": ("base radius r1 of gear 1 (m)", "0 < base_radius_1", lambda v: v > 0),
    "base_radius_2": ("base radius r2 of gear 2 (m)", "0 < base_radius_2", lambda v: v > 0),
    "backlash_half": ("half backlash b (m)", "0 < backlash_half", lambda v: v > 0),
    "backlash_total": ("total backlash 2b (m)", "0 < backlash_total", lambda v: v > 0),
    "damping": ("mesh damping c (N s/m)", "0 < damping", lambda v: v > 0),
    "damping_ratio": ("damping ratio zeta = c/(2 sqrt(k m))", "0 < damping_ratio", lambda v: v > 0),
    "forcing_frequency": ("forcing frequency Omega (Hz)", "0 < forcing_frequency", lambda v: v > 0),
    "speed_rpm": ("speed of gear 1 (rpm)", "0 < speed_rpm", lambda v: v > 0),
    "excitation_order": ("forcing cycles per revolution of gear 1 (1: eccentricity, z1: mesh frequency)",
                         "0 < excitation_order", lambda v: v > 0),
    "static_force": ("static mesh force F_s (N)", "0 < static_force", lambda v: v > 0),
    "load_torque": ("load torque T1 on gear 1 (N m)", "0 < load_torque", lambda v: v > 0),
    "ste_amplitude": ("static transmission error amplitude e0 (m)", "0 <= ste_amplitude", lambda v: v >= 0),
    "force_amplitude": ("excitation force amplitude F_a (N)", "0 <= force_amplitude", lambda v: v >= 0),
    "noise_force": ("force noise intensity sigma_F (N s^0.5)", "0 <= noise_force", lambda v: v >= 0),
}
# groups of which exactly one way must be given: (what, alternatives)
_ONE_OF = (("the backlash", ("backlash_half", "backlash_total")),
           ("the damping", ("damping", "damping_ratio")),
           ("the forcing frequency", ("forcing_frequency", "speed_rpm")),
           ("the load", ("static_force", "load_torque")),
           ("the excitation amplitude", ("force_amplitude", "ste_amplitude")))
_INERTIAS = ("inertia_1", "inertia_2", "base_radius_1", "base_radius_2")


@dataclass(frozen=True, kw_only=True)
class PhysicalGear:
    """A spur-gear pair in SI units (the translational form of eqs. (1)-(8); see the module docstring).

    Each quantity can be given in one of two ways; exactly one of each pair is required.

    Parameters
    ----------
    mesh_stiffness : float
        Mean mesh stiffness k (N/m); κ = k/(2mΩ²).
    equivalent_mass : float, optional
        Equivalent mass m (kg) along the line of action; or all four of ``inertia_1``, ``inertia_2`` (kg m²),
        ``base_radius_1``, ``base_radius_2`` (m), giving m = I₁I₂/(I₁r₂² + I₂r₁²).
    backlash_half, backlash_total : float
        Half backlash b (m), or the total backlash 2b; β = b/L (eq. (3)).
    damping, damping_ratio : float
        Mesh damping c (N s/m), or the ratio ζ with c = 2ζ√(km); δ = c/(mΩ).
    forcing_frequency, speed_rpm : float
        Ω (Hz), or the speed n of gear 1 (rpm) with Ω = ``excitation_order`` · n/60.
    excitation_order : float
        Forcing cycles per revolution of gear 1 (default 1: the eccentricity of the paper, eq. (8); the number
        of teeth z₁ for an excitation at the mesh frequency). Used with ``speed_rpm`` only.
    static_force, load_torque : float
        Static mesh force F_s (N), or the load torque T₁ on gear 1 (N m) with F_s = T₁/r₁ (needs
        ``base_radius_1``); sets the length scale L = F_s/(4πcΩ).
    force_amplitude, ste_amplitude : float
        Excitation force amplitude F_a (N), or the amplitude e₀ (m) of the static transmission error
        e(t) = e₀ cos 2πΩt with F_a = m e₀ ω √(ω² + (c/m)²), ω = 2πΩ; ε = F_a/(mΩ²L).
    noise_force : float
        Force noise intensity σ_F (N s^½), white noise σ_F ξ(t) on the mesh; λ = σ_F/(m L Ω^{3/2}) (default 0).
    """

    mesh_stiffness: float
    equivalent_mass: float | None = None
    inertia_1: float | None = None
    inertia_2: float | None = None
    base_radius_1: float | None = None
    base_radius_2: float | None = None
    backlash_half: float | None = None
    backlash_total: float | None = None
    damping: float | None = None
    damping_ratio: float | None = None
    forcing_frequency: float | None = None
    speed_rpm: float | None = None
    excitation_order: float = 1.0
    static_force: float | None = None
    load_torque: float | None = None
    force_amplitude: float | None = None
    ste_amplitude: float | None = None
    noise_force: float = 0.0

    def __post_init__(self):
        for name, (desc, rng, ok) in _RULES.items():
            v = getattr(self, name)
            if v is None:
                continue
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise ParamError(f"physical parameter {name} ({desc}) must be a number, got {v!r}; "
                                 f"allowed: {rng} <= {MAX_PHYSICAL:g}")
            v = float(v)
            if not (math.isfinite(v) and ok(v) and v <= MAX_PHYSICAL):
                raise ParamError(f"physical parameter {name} ({desc}) = {v!r} is out of range; "
                                 f"allowed: {rng} <= {MAX_PHYSICAL:g}, finite")
            object.__setattr__(self, name, v)
        for what, names in _ONE_OF:
            given = [n for n in names if getattr(self, n) is not None]
            if len(given) != 1:
                raise ParamError(f"{what}: give exactly one of {' or '.join(names)} (given: "
                                 f"{', '.join(given) or 'none'})")
        four = [n for n in _INERTIAS if getattr(self, n) is not None]
        if self.equivalent_mass is None and len(four) < 4:
            missing = [n for n in _INERTIAS if n not in four]
            raise ParamError(f"the mass: give equivalent_mass, or all of {', '.join(_INERTIAS)} "
                             f"(missing: {', '.join(missing)})")
        if self.equivalent_mass is not None and ("inertia_1" in four or "inertia_2" in four):
            raise ParamError("the mass: give equivalent_mass or inertia_1/inertia_2 with the base radii, not both")
        if self.load_torque is not None and self.base_radius_1 is None:
            raise ParamError("load_torque needs base_radius_1 (F_s = T1/r1); allowed: base_radius_1 > 0, "
                             "or give static_force")

    # ---- the canonical quantities (SI) -------------------------------------------------------
    @property
    def mass(self) -> float:
        """Equivalent mass m = I₁I₂/(I₁r₂² + I₂r₁²) (kg), or ``equivalent_mass``."""
        if self.equivalent_mass is not None:
            return self.equivalent_mass
        i1, i2, r1, r2 = self.inertia_1, self.inertia_2, self.base_radius_1, self.base_radius_2
        return 1.0 / (r1 * r1 / i1 + r2 * r2 / i2)

    @property
    def frequency(self) -> float:
        """Forcing frequency Ω (Hz): one forcing period is one unit of the dimensionless time, eq. (9)."""
        if self.forcing_frequency is not None:
            return self.forcing_frequency
        return self.excitation_order * self.speed_rpm / 60.0

    @property
    def damping_coefficient(self) -> float:
        """Mesh damping c (N s/m), from ``damping_ratio`` as c = 2ζ√(km)."""
        if self.damping is not None:
            return self.damping
        return 2.0 * self.damping_ratio * math.sqrt(self.mesh_stiffness * self.mass)

    @property
    def half_backlash(self) -> float:
        """Half backlash b (m)."""
        return self.backlash_half if self.backlash_half is not None else 0.5 * self.backlash_total

    @property
    def mesh_force_static(self) -> float:
        """Static mesh force F_s (N), T₁/r₁ from a load torque."""
        return self.static_force if self.static_force is not None else self.load_torque / self.base_radius_1

    @property
    def excitation_force(self) -> float:
        """Excitation force amplitude F_a (N); from a transmission error, m e₀ ω √(ω² + (c/m)²), ω = 2πΩ."""
        if self.force_amplitude is not None:
            return self.force_amplitude
        w, m = 2.0 * math.pi * self.frequency, self.mass
        return m * self.ste_amplitude * w * math.hypot(w, self.damping_coefficient / m)

    @property
    def length(self) -> float:
        """Length scale L = F_s/(4πcΩ) (m): the mean drive F_s/(mΩ²L) reads 4πδ as in eq. (9)."""
        return self.mesh_force_static / (4.0 * math.pi * self.damping_coefficient * self.frequency)

    @property
    def damping_ratio_value(self) -> float:
        """ζ = c/(2√(km))."""
        return self.damping_coefficient / (2.0 * math.sqrt(self.mesh_stiffness * self.mass))

    def canonical(self) -> "PhysicalGear":
        """The same gear written with equivalent_mass, damping, forcing_frequency, backlash_half, static_force,
        force_amplitude and noise_force: the form ``to_physical`` gives back."""
        return PhysicalGear(mesh_stiffness=self.mesh_stiffness, equivalent_mass=self.mass,
                            backlash_half=self.half_backlash, damping=self.damping_coefficient,
                            forcing_frequency=self.frequency, static_force=self.mesh_force_static,
                            force_amplitude=self.excitation_force, noise_force=self.noise_force)

    def to_dict(self) -> dict:
        """The given fields (None left out)."""
        return {k: v for k, v in dataclasses.asdict(self).items() if v is not None}


@dataclass(frozen=True, kw_only=True)
class MeshScales:
    """The three scales of the map (module docstring): mass m (kg), forcing frequency Ω (Hz), length L (m).

    The methods take dimensionless values (floats or arrays) of eqs. (9)-(11) and give SI values.
    """

    mass: float
    frequency: float
    length: float

    def __post_init__(self):
        for name in ("mass", "frequency", "length"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and 0 < v):
                raise ParamError(f"scale {name} = {v!r} is out of range; allowed: 0 < {name}, finite")
            object.__setattr__(self, name, float(v))

    @property
    def force(self) -> float:
        """Force unit m Ω² L (N): a force f of eq. (9) is f · this."""
        return self.mass * self.frequency ** 2 * self.length

    def seconds(self, t):
        """Dimensionless time (periods) -> s: t/Ω."""
        return np.asarray(t, dtype=float) / self.frequency if np.ndim(t) else float(t) / self.frequency

    def displacement_m(self, theta):
        """Θ -> mesh deflection (dynamic transmission error) x = LΘ (m)."""
        return np.asarray(theta, dtype=float) * self.length if np.ndim(theta) else float(theta) * self.length

    def displacement_um(self, theta):
        """Θ -> transmission error in µm: 1e6 LΘ."""
        return self.displacement_m(theta) * 1e6

    def velocity(self, phi):
        """Φ -> mesh deflection rate ẋ = LΩΦ (m/s)."""
        return np.asarray(phi, dtype=float) * (self.length * self.frequency) if np.ndim(phi) else \
            float(phi) * self.length * self.frequency

    def newtons(self, f):
        """A force of eq. (9) (2κB(Θ), 4πδ, ε) -> N: f · mΩ²L."""
        return np.asarray(f, dtype=float) * self.force if np.ndim(f) else float(f) * self.force

    def mesh_force(self, theta, params: GearParams):
        """The mesh force 2κB(Θ) of the state Θ (eq. (3); constant κ) in N: k L B(Θ) = mΩ²L · 2κB(Θ)."""
        th = np.asarray(theta, dtype=float)
        b = np.where(th > params.beta, th - params.beta, np.where(th < -params.beta, th + params.beta, 0.0))
        f = self.newtons(2.0 * params.kappa * b)
        return f if np.ndim(theta) else float(f)

    def per_second(self, rate):
        """A rate per forcing period -> per second: rate · Ω."""
        return np.asarray(rate, dtype=float) * self.frequency if np.ndim(rate) else float(rate) * self.frequency

    def per_hour(self, rate):
        """A rate per forcing period -> per hour: rate · 3600 Ω."""
        return self.per_second(rate) * SECONDS_PER_HOUR


def scales(gear: PhysicalGear) -> MeshScales:
    """The scales (m, Ω, L) of ``gear``: L = F_s/(4πcΩ), step 4 of the module docstring."""
    return MeshScales(mass=gear.mass, frequency=gear.frequency, length=gear.length)


def to_params(gear: PhysicalGear, base: GearParams | None = None) -> GearParams:
    """The dimensionless parameters of eqs. (9)-(11) of ``gear`` (steps 1-5 of the module docstring).

    β = b/L, δ = c/(mΩ), ε = F_a/(mΩ²L), κ = k/(2mΩ²), λ = σ_F/(m L Ω^{3/2}), L = F_s/(4πcΩ). The fields beyond
    the paper (the stiffness modulation) come from ``base`` (default: none). A value outside GearParams' range
    raises ParamError naming the dimensionless parameter and the physical inputs behind it.
    """
    if not isinstance(gear, PhysicalGear):
        raise ParamError(f"`gear` must be a PhysicalGear, got {type(gear).__name__}")
    m, w, L, c = gear.mass, gear.frequency, gear.length, gear.damping_coefficient
    values = dict(beta=gear.half_backlash / L, delta=c / (m * w), eps=gear.excitation_force / (m * w * w * L),
                  kappa=gear.mesh_stiffness / (2.0 * m * w * w), lam=gear.noise_force / (m * L * w ** 1.5))
    try:
        return (base or GearParams()).replace(**values)
    except ParamError as e:
        raise ParamError(f"{e} (from the physical gear: m = {m:.6g} kg, Omega = {w:.6g} Hz, L = {L:.6g} m)") from None


def from_physical(**fields) -> GearParams:
    """``GearParams`` from physical fields, the constructor form of ``to_params(PhysicalGear(**fields))``."""
    return to_params(PhysicalGear(**fields))


def to_physical(params: GearParams, s: MeshScales) -> PhysicalGear:
    """The inverse of ``to_params``: the canonical ``PhysicalGear`` of ``params`` at the scales ``s``.

    k = 2κmΩ², c = δmΩ, b = βL, F_s = 4πδ · mΩ²L, F_a = ε · mΩ²L, σ_F = λ m L Ω^{3/2}.
    """
    m, w, L = s.mass, s.frequency, s.length
    return PhysicalGear(mesh_stiffness=2.0 * params.kappa * m * w * w, equivalent_mass=m,
                        backlash_half=params.beta * L, damping=params.delta * m * w, forcing_frequency=w,
                        static_force=4.0 * math.pi * params.delta * s.force, force_amplitude=params.eps * s.force,
                        noise_force=params.lam * m * L * w ** 1.5)


def read_toml(path) -> PhysicalGear:
    """A ``PhysicalGear`` from a TOML file whose top-level keys are its fields (SI units, see ``PhysicalGear``).

    An optional ``[gear]`` table holds them instead. A missing file, a syntax error or an unknown key raise
    ParamError naming the file and the valid keys.
    """
    try:
        import tomllib  # lazy: absent before Python 3.11, where only --physical needs it
    except ModuleNotFoundError:   # Python 3.10
        raise ParamError("--physical needs Python >= 3.11 (tomllib); allowed: run under Python 3.11+") from None
    path = Path(path)
    try:
        with open(path, "rb") as f:
            data = tomllib.load(f)
    except FileNotFoundError:
        raise ParamError(f"physical gear file {str(path)!r} does not exist; allowed: a TOML file") from None
    except (OSError, tomllib.TOMLDecodeError, UnicodeDecodeError) as e:
        raise ParamError(f"physical gear file {str(path)!r} is not readable TOML ({e}); allowed: a TOML file "
                         f"like docs/examples/gear.toml") from None
    if isinstance(data.get("gear"), dict) and len(data) == 1:
        data = data["gear"]
    names = [f.name for f in dataclasses.fields(PhysicalGear)]
    bad = [k for k in data if k not in names]
    if bad:
        raise ParamError(f"physical gear file {str(path)!r}: unknown key {bad[0]!r}; valid keys: {', '.join(names)}")
    try:
        return PhysicalGear(**data)
    except TypeError as e:   # a required key is missing
        raise ParamError(f"physical gear file {str(path)!r}: {e}; valid keys: {', '.join(names)}") from None
    except ParamError as e:
        raise ParamError(f"physical gear file {str(path)!r}: {e}") from None


# A 30-tooth pair (I = 1.6e-3 kg m², r = 40 mm: m = 0.5 kg) at 1800 rpm, excited at the mesh frequency
# (30 x 30 Hz = 900 Hz), with the load F_s = 4πcΩr for which L = r; its numbers give Table 1 exactly
# (β = 24 µm / 40 mm, δ = 0.135/(0.5·900), ε = 1.62/(0.5·900²·0.04), κ = 8.91e7/(2·0.5·900²), λ = 0.0054/(0.5·0.04·900^1.5)).
EXAMPLE_GEAR = PhysicalGear(mesh_stiffness=8.91e7, inertia_1=1.6e-3, inertia_2=1.6e-3, base_radius_1=0.04,
                            base_radius_2=0.04, backlash_total=48e-6, damping=0.135, speed_rpm=1800.0,
                            excitation_order=30.0, static_force=19.44 * math.pi, force_amplitude=1.62,
                            noise_force=0.0054)
