"""Airframes: the physical constants of a quadrotor, as frozen dataclasses.

Every field carries its unit in its name and in ``metadata``. Positions are in the body
FRD frame (x forward, y right, z down) relative to the centre of mass. A rotor's ``spin``
is +1 when it turns counter-clockwise seen from above (its angular velocity points up,
along -z body) and -1 when clockwise; the reaction torque of a CCW rotor yaws the body
nose-right (positive yaw in NED/FRD), so ``yaw torque = spin * d * w**2``.

Presets (see :data:`PRESETS`):

``report``
    The report's airframe. The report (chapters 4-6) gives no constants, so this takes
    the OS4 micro-quadrotor of Bouabdallah, whose model the report follows (its
    reference [1]): m = 0.65 kg, l = 0.23 m, Ixx = Iyy = 7.5e-3, Izz = 1.3e-2 kg m^2,
    Jr = 6e-5 kg m^2, b = 3.13e-5 N s^2, d = 7.5e-7 N m s^2 (Bouabdallah & Siegwart,
    "Backstepping and sliding-mode techniques applied to an indoor micro quadrotor",
    ICRA 2005, Table 1). The maximum rotor speed is chosen so that the thrust-to-weight
    ratio at full command is 2, as the report's motor sizing asks (Section 3.2.2).
    Linear drag 0.25 N s/m per axis (Luukkonen, "Modelling and control of quadcopter",
    Aalto University 2011, Table 1). Flown as an 'x' frame (the report's controller mixes
    for the x orientation, Table 4.3) in PX4's motor order.
``report-plus``
    The same constants as a '+' frame numbered as the report's Table 4.2.
``quad250``
    A 250-class FPV quad (5-inch props, 2206-class motors, 4S 1300 mAh): representative
    build figures, mass 0.55 kg, arm 0.125 m, thrust-to-weight about 4. Inertia from a
    point-mass model of motors and arms plus a central box; thrust coefficient from
    typical 5-inch propeller static-thrust tables (about 5.4 N per rotor at 2900 rad/s,
    about 28,000 rpm on 4S), torque coefficient about 1.7 % of it per metre.
``iris``
    PX4's Gazebo Iris (3DR Iris-like, 1.5 kg): inertia, rotor positions, motor and moment
    constants and maximum rotor speed from PX4's ``iris.sdf`` (motorConstant 5.84e-6,
    momentConstant 0.06, maxRotVelocity 1100 rad/s, timeConstantUp/Down 0.0125/0.025 s,
    averaged here to one time constant), 3S 5100 mAh battery.

Aerodynamic coefficients (used only when the plant's ``aerodynamics`` option is on,
:mod:`simulator.aerodynamics`; an airframe file may set them, all default 0):

=============  ================  ===========  ==============  ============
preset         hub force c_h     flapping     sigma a         hub height
               [N s^2/m]         k_f [rad]    [1]             [m]
=============  ================  ===========  ==============  ============
report(-plus)  1.3e-4            0.68         0.57            0.03
quad250        1.5e-5            1.1          1.03            0.015
iris           8.06428e-5        0.63         0.57            0.023
=============  ================  ===========  ==============  ============

* ``iris``: c_h is the ``rotorDragCoefficient`` of PX4's ``iris.sdf`` (its Gazebo
  motor model applies ``-|w| c v_perp`` per rotor, the same law), and the hub height
  the rotor links' z offset there (0.023 m).
* ``report`` and ``quad250``: c_h scaled from the iris figure by blade-element
  similarity, ``c_h = sigma C_d0 rho A R / 4`` (Leishman, "Principles of Helicopter
  Aerodynamics", 2nd ed., the H-force of a rotor in edgewise flow), i.e. by ``R^3``
  times the solidity ratio (three blades on the quad250); hub heights are estimates
  of the builds (motor tops over the centre of mass).
* ``k_f``: first-harmonic flapping of a centre-hinged rotor,
  ``a1s / mu = 8 theta_0.75 / 3 + 2 lambda_h`` (Leishman; Mahony et al. 2012, the
  blade-flapping section), with ``theta_0.75 = atan(P / (2 pi 0.75 R))`` from the
  propeller pitch P (iris 10x4.7, quad250 5x4.5, report: pitch/diameter 0.45 assumed)
  and ``lambda_h = sqrt(b / (2 rho A)) / R``. Stiff fixed-pitch propellers flap less,
  so these are upper bounds.
* ``sigma a``: solidity ``N c / (pi R)`` (N blades of chord c at 0.75 R: 2 x 20 mm on
  the iris and the report's 0.3 m rotors, 3 x 12 mm on the quad250) times the lift
  slope a = 5.7 /rad (2 pi with a 0.9 finite-blade factor).
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Any

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

from quadbase.units import REQUIRED, param

__all__ = [
    "Airframe",
    "BatterySpec",
    "PRESETS",
    "Rotor",
    "airframe_from_dict",
    "get_airframe",
    "load_airframe",
    "quad_plus",
    "quad_x",
]


def _f(unit: str, doc: str, default: Any = REQUIRED, **kw: Any) -> Any:
    return param(default, unit, doc, **kw)  # unit first: most airframe fields are required


@dataclass(frozen=True)
class Rotor:
    """One rotor: where it is and which way it turns."""

    position_frd_m: tuple[float, float, float] = _f("m", "rotor hub position, body FRD")
    spin: int = _f("1", "+1 counter-clockwise seen from above, -1 clockwise")


@dataclass(frozen=True)
class BatterySpec:
    """A LiPo pack: open-circuit voltage falls linearly with charge used (per cell)."""

    cells: int = _f("1", "cells in series", default=3)
    capacity_mah: float = _f("mAh", "rated capacity", default=2200.0)
    internal_resistance_ohm: float = _f("ohm", "pack internal resistance", default=0.03)
    cell_full_v: float = _f("V", "open-circuit cell voltage when full", default=4.2)
    cell_empty_v: float = _f("V", "open-circuit cell voltage when empty", default=3.3)
    efficiency: float = _f("1", "motor+ESC electrical-to-shaft efficiency", default=0.7)


@dataclass(frozen=True)
class Airframe:
    """Physical constants of a multirotor (SI units, body FRD).

    ``rotors`` are in ESC/command order: on the MAVLink wire this is PX4's quad-X order
    for x frames. Thrust of rotor i is ``thrust_coeff_n_s2 * w_i**2`` along -z body; its
    reaction torque is ``spin_i * torque_coeff_n_m_s2 * w_i**2`` about +z body.
    ``rotor_speed_max_rad_s`` is reached at full command and full battery voltage.
    """

    name: str = _f("", "airframe name")
    mass_kg: float = _f("kg", "total mass")
    inertia_kg_m2: tuple[tuple[float, float, float], ...] = _f(
        "kg m^2", "inertia tensor about the centre of mass, body FRD (3x3, symmetric)"
    )
    rotors: tuple[Rotor, ...] = _f("", "rotors in command order")
    thrust_coeff_n_s2: float = _f("N s^2", "b: thrust = b w^2")
    torque_coeff_n_m_s2: float = _f("N m s^2", "d: reaction torque = d w^2")
    rotor_inertia_kg_m2: float = _f("kg m^2", "Jr: rotor + motor bell inertia about its axis")
    rotor_radius_m: float = _f("m", "propeller radius (ground effect)")
    motor_time_constant_s: float = _f("s", "first-order rotor speed lag")
    rotor_speed_min_rad_s: float = _f("rad/s", "lowest rotor speed while spinning")
    rotor_speed_max_rad_s: float = _f("rad/s", "rotor speed at full command, full battery")
    drag_linear_n_s_m: tuple[float, float, float] = _f(
        "N s/m", "linear drag per body axis on air-relative velocity (report Eq. 4-18 A)"
    )
    drag_quadratic_n_s2_m2: tuple[float, float, float] = _f(
        "N s^2/m^2", "quadratic drag per body axis", default=(0.0, 0.0, 0.0)
    )
    rotor_figure_of_merit: float = _f(
        "1", "hover figure of merit (ideal/actual power), sets the shaft power", default=0.6
    )
    thrust_linear_esc: bool = _f(
        "", "False: command linear in rotor speed; True: linear in thrust", default=False
    )
    battery: BatterySpec | None = _f("", "battery pack, None for an ideal supply", default=None)
    hub_force_coeff_n_s2_m: float = _f(
        "N s^2/m", "c_h: hub (H-) force of a rotor = -c_h w v_inplane (aerodynamics option)",
        default=0.0)
    flapping_coeff_rad: float = _f(
        "rad", "k_f: blade-flapping tilt = k_f * advance ratio (aerodynamics option)",
        default=0.0)
    blade_lift_slope_solidity: float = _f(
        "1", "sigma a: blade lift slope x rotor solidity, the thrust's inflow dependence "
        "(translational lift; aerodynamics option, 0: off)", default=0.0)
    hub_height_m: float = _f(
        "m", "height of the rotor hubs above the centre of mass (aerodynamics option)",
        default=0.0)

    def __post_init__(self) -> None:
        _validate(self)

    # Derived quantities -------------------------------------------------------------
    @property
    def weight_n(self) -> float:
        """Weight at standard gravity [N]."""
        return self.mass_kg * 9.80665

    @property
    def max_thrust_n(self) -> float:
        """Total thrust at full command and full battery [N]."""
        return len(self.rotors) * self.thrust_coeff_n_s2 * self.rotor_speed_max_rad_s**2

    @property
    def thrust_to_weight(self) -> float:
        """Thrust-to-weight ratio at full command."""
        return self.max_thrust_n / self.weight_n

    @property
    def hover_rotor_speed_rad_s(self) -> float:
        """Rotor speed at which the rotors together carry the weight [rad/s]."""
        return math.sqrt(self.weight_n / (len(self.rotors) * self.thrust_coeff_n_s2))

    @property
    def frame(self) -> str:
        """'+' when a rotor lies on the x axis, 'x' otherwise (informative only)."""
        on_axis = any(abs(r.position_frd_m[1]) < 1e-9 for r in self.rotors)
        return "+" if on_axis else "x"

    def with_changes(self, **changes) -> Airframe:
        """A copy with some fields replaced (validated again)."""
        return replace(self, **changes)

    def scaled(self, mass: float = 1.0, inertia: float = 1.0) -> Airframe:
        """A copy with mass and inertia multiplied (for robustness studies)."""
        inertia_kg_m2 = tuple((r[0] * inertia, r[1] * inertia, r[2] * inertia)
                              for r in self.inertia_kg_m2)
        return replace(self, mass_kg=self.mass_kg * mass, inertia_kg_m2=inertia_kg_m2)


# Validation -------------------------------------------------------------------------

_POSITIVE = (
    "mass_kg",
    "thrust_coeff_n_s2",
    "torque_coeff_n_m_s2",
    "rotor_radius_m",
    "motor_time_constant_s",
    "rotor_speed_max_rad_s",
    "rotor_figure_of_merit",
)
_NON_NEGATIVE = (
    "rotor_inertia_kg_m2",
    "rotor_speed_min_rad_s",
    "hub_force_coeff_n_s2_m",
    "flapping_coeff_rad",
    "blade_lift_slope_solidity",
)


def _finite_number(name: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"airframe field '{name}' must be a number, got {value!r}")
    if not math.isfinite(value):
        raise ValueError(f"airframe field '{name}' must be finite, got {value!r}")
    return float(value)


def _validate(a: Airframe) -> None:
    for name in _POSITIVE:
        if _finite_number(name, getattr(a, name)) <= 0.0:
            raise ValueError(f"airframe field '{name}' must be positive, got {getattr(a, name)}")
    for name in _NON_NEGATIVE:
        if _finite_number(name, getattr(a, name)) < 0.0:
            raise ValueError(
                f"airframe field '{name}' must not be negative, got {getattr(a, name)}"
            )
    _finite_number("hub_height_m", a.hub_height_m)
    if a.rotor_figure_of_merit > 1.0:
        raise ValueError("airframe field 'rotor_figure_of_merit' must not exceed 1")
    if a.rotor_speed_min_rad_s >= a.rotor_speed_max_rad_s:
        raise ValueError("airframe field 'rotor_speed_min_rad_s' must be below the maximum")
    inertia = a.inertia_kg_m2
    if len(inertia) != 3 or any(len(row) != 3 for row in inertia):
        raise ValueError("airframe field 'inertia_kg_m2' must be 3x3")
    for i in range(3):
        for j in range(3):
            _finite_number(f"inertia_kg_m2[{i}][{j}]", inertia[i][j])
            if abs(inertia[i][j] - inertia[j][i]) > 1e-12 * (1.0 + abs(inertia[i][j])):
                raise ValueError("airframe field 'inertia_kg_m2' must be symmetric")
    try:
        import numpy as np

        eig = np.linalg.eigvalsh(np.array(inertia, dtype=float))
    except np.linalg.LinAlgError as exc:  # pragma: no cover
        raise ValueError(f"airframe field 'inertia_kg_m2': {exc}") from exc
    if eig.min() <= 0.0:
        raise ValueError("airframe field 'inertia_kg_m2' must be positive definite")
    if len(a.rotors) < 3:
        raise ValueError("airframe field 'rotors' needs at least 3 rotors")
    for k, r in enumerate(a.rotors):
        if len(r.position_frd_m) != 3:
            raise ValueError(f"airframe field 'rotors[{k}].position_frd_m' needs 3 values")
        for c, v in enumerate(r.position_frd_m):
            _finite_number(f"rotors[{k}].position_frd_m[{c}]", v)
        if r.spin not in (1, -1):
            raise ValueError(f"airframe field 'rotors[{k}].spin' must be +1 or -1, got {r.spin}")
    for name in ("drag_linear_n_s_m", "drag_quadratic_n_s2_m2"):
        values = getattr(a, name)
        if len(values) != 3:
            raise ValueError(f"airframe field '{name}' needs 3 values")
        for c, v in enumerate(values):
            if _finite_number(f"{name}[{c}]", v) < 0.0:
                raise ValueError(f"airframe field '{name}[{c}]' must not be negative, got {v}")
    if a.battery is not None:
        _validate_battery(a.battery)


def _validate_battery(b: BatterySpec) -> None:
    if not isinstance(b.cells, int) or isinstance(b.cells, bool) or b.cells < 1:
        raise ValueError(f"airframe field 'battery.cells' must be a positive integer: {b.cells!r}")
    for name in ("capacity_mah", "cell_full_v", "cell_empty_v", "efficiency"):
        if _finite_number(f"battery.{name}", getattr(b, name)) <= 0.0:
            raise ValueError(f"airframe field 'battery.{name}' must be positive")
    if _finite_number("battery.internal_resistance_ohm", b.internal_resistance_ohm) < 0.0:
        raise ValueError("airframe field 'battery.internal_resistance_ohm' must not be negative")
    if b.cell_empty_v >= b.cell_full_v:
        raise ValueError("airframe field 'battery.cell_empty_v' must be below cell_full_v")
    if b.efficiency > 1.0:
        raise ValueError("airframe field 'battery.efficiency' must not exceed 1")


# Geometry helpers -------------------------------------------------------------------


def quad_x(arm_length_m: float) -> tuple[Rotor, ...]:
    """Rotors of an 'x' quad in PX4's order (report Table 4.3 geometry).

    1 front-right CCW, 2 rear-left CCW, 3 front-left CW, 4 rear-right CW, each at
    ``arm_length_m`` from the centre on the +-45 degree diagonals.
    """
    a = arm_length_m * math.sqrt(0.5)
    return (
        Rotor((a, a, 0.0), 1),
        Rotor((-a, -a, 0.0), 1),
        Rotor((a, -a, 0.0), -1),
        Rotor((-a, a, 0.0), -1),
    )


def quad_plus(arm_length_m: float) -> tuple[Rotor, ...]:
    """Rotors of a '+' quad numbered as the report's Table 4.2.

    1 front, 2 right, 3 rear, 4 left; 1 and 3 turn CCW, 2 and 4 CW, so that
    U2 ~ w4^2 - w2^2 rolls right, U3 ~ w1^2 - w3^2 pitches nose up and
    U4 ~ w1^2 - w2^2 + w3^2 - w4^2 yaws nose right (NED/FRD).
    """
    L = arm_length_m
    return (
        Rotor((L, 0.0, 0.0), 1),
        Rotor((0.0, L, 0.0), -1),
        Rotor((-L, 0.0, 0.0), 1),
        Rotor((0.0, -L, 0.0), -1),
    )


def _diag(ixx: float, iyy: float, izz: float) -> tuple[tuple[float, float, float], ...]:
    return ((ixx, 0.0, 0.0), (0.0, iyy, 0.0), (0.0, 0.0, izz))


def _speed_for_tw(mass_kg: float, b: float, n: int, tw: float) -> float:
    return math.sqrt(tw * mass_kg * 9.80665 / (n * b))


# Presets ----------------------------------------------------------------------------

_OS4: dict[str, Any] = dict(
    mass_kg=0.65,
    inertia_kg_m2=_diag(7.5e-3, 7.5e-3, 1.3e-2),
    thrust_coeff_n_s2=3.13e-5,
    torque_coeff_n_m_s2=7.5e-7,
    rotor_inertia_kg_m2=6e-5,
    rotor_radius_m=0.15,
    motor_time_constant_s=0.05,
    rotor_speed_min_rad_s=0.0,
    rotor_speed_max_rad_s=_speed_for_tw(0.65, 3.13e-5, 4, 2.0),
    drag_linear_n_s_m=(0.25, 0.25, 0.25),
    battery=BatterySpec(cells=3, capacity_mah=2200.0, internal_resistance_ohm=0.05),
    hub_force_coeff_n_s2_m=1.3e-4,
    flapping_coeff_rad=0.68,
    blade_lift_slope_solidity=0.57,
    hub_height_m=0.03,
)

PRESETS: dict[str, Airframe] = {
    "report": Airframe(name="report", rotors=quad_x(0.23), **_OS4),
    "report-plus": Airframe(name="report-plus", rotors=quad_plus(0.23), **_OS4),
    "quad250": Airframe(
        name="quad250",
        mass_kg=0.55,
        inertia_kg_m2=_diag(2.6e-3, 2.6e-3, 4.6e-3),
        rotors=quad_x(0.125),
        thrust_coeff_n_s2=6.4e-7,
        torque_coeff_n_m_s2=1.1e-8,
        rotor_inertia_kg_m2=5e-6,
        rotor_radius_m=0.0635,
        motor_time_constant_s=0.025,
        rotor_speed_min_rad_s=0.0,
        rotor_speed_max_rad_s=_speed_for_tw(0.55, 6.4e-7, 4, 4.0),
        drag_linear_n_s_m=(0.10, 0.10, 0.15),
        battery=BatterySpec(cells=4, capacity_mah=1300.0, internal_resistance_ohm=0.06),
        hub_force_coeff_n_s2_m=1.5e-5,
        flapping_coeff_rad=1.1,
        blade_lift_slope_solidity=1.03,
        hub_height_m=0.015,
    ),
    "iris": Airframe(
        name="iris",
        mass_kg=1.5,
        inertia_kg_m2=_diag(0.029125, 0.029125, 0.055225),
        rotors=(
            Rotor((0.13, 0.22, 0.0), 1),
            Rotor((-0.13, -0.20, 0.0), 1),
            Rotor((0.13, -0.22, 0.0), -1),
            Rotor((-0.13, 0.20, 0.0), -1),
        ),
        thrust_coeff_n_s2=5.84e-6,
        torque_coeff_n_m_s2=5.84e-6 * 0.06,
        rotor_inertia_kg_m2=2.7e-5,
        rotor_radius_m=0.128,
        motor_time_constant_s=0.02,
        rotor_speed_min_rad_s=0.0,
        rotor_speed_max_rad_s=1100.0,
        drag_linear_n_s_m=(0.3, 0.3, 0.3),
        battery=BatterySpec(cells=3, capacity_mah=5100.0, internal_resistance_ohm=0.025),
        hub_force_coeff_n_s2_m=8.06428e-5,
        flapping_coeff_rad=0.63,
        blade_lift_slope_solidity=0.57,
        hub_height_m=0.023,
    ),
}


def get_airframe(name_or_path: str | Path) -> Airframe:
    """A preset by name, or an airframe loaded from a TOML file path."""
    key = str(name_or_path)
    if key in PRESETS:
        return PRESETS[key]
    path = Path(key)
    if path.suffix == ".toml" or path.exists():
        return load_airframe(path)
    raise ValueError(f"unknown airframe {key!r}: use one of {sorted(PRESETS)} or a .toml path")


# TOML -------------------------------------------------------------------------------

def load_airframe(path: str | Path) -> Airframe:
    """Load an airframe from a TOML file; errors name the file and the bad field.

    Layout::

        name = "my-quad"
        mass_kg = 1.2
        inertia_kg_m2 = [0.01, 0.01, 0.02]          # diagonal, or a 3x3 list
        thrust_coeff_n_s2 = 1e-5
        ...
        frame = "x"                                 # with arm_length_m, or:
        [[rotors]]
        position_frd_m = [0.1, 0.1, 0.0]
        spin = 1
        [battery]
        cells = 3
    """
    path = Path(path)
    try:
        with path.open("rb") as fh:
            data = tomllib.load(fh)
    except FileNotFoundError:
        raise ValueError(f"airframe file {str(path)!r} not found") from None
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"airframe file {str(path)!r} is not valid TOML: {exc}") from None
    try:
        return airframe_from_dict(data, default_name=path.stem)
    except ValueError as exc:
        raise ValueError(f"{path}: {exc}") from None


def airframe_from_dict(data: dict, default_name: str = "custom") -> Airframe:
    """Build an :class:`Airframe` from plain data (the TOML layout)."""
    data = dict(data)
    known = {f.name for f in fields(Airframe)} | {"frame", "arm_length_m"}
    unknown = sorted(set(data) - known)
    if unknown:
        raise ValueError(f"unknown airframe field(s) {unknown}")
    data.setdefault("name", default_name)
    frame = data.pop("frame", None)
    arm = data.pop("arm_length_m", None)
    if "rotors" in data:
        data["rotors"] = tuple(_rotor_from_dict(k, r) for k, r in enumerate(data["rotors"]))
    elif frame is not None:
        if arm is None:
            raise ValueError("airframe field 'arm_length_m' is missing (needed with 'frame')")
        arm = _finite_number("arm_length_m", arm)
        if arm <= 0:
            raise ValueError("airframe field 'arm_length_m' must be positive")
        if frame not in ("x", "+"):
            raise ValueError(f"airframe field 'frame' must be 'x' or '+', got {frame!r}")
        data["rotors"] = quad_x(arm) if frame == "x" else quad_plus(arm)
    if "inertia_kg_m2" in data:
        data["inertia_kg_m2"] = _inertia(data["inertia_kg_m2"])
    for name in ("drag_linear_n_s_m", "drag_quadratic_n_s2_m2"):
        if name in data:
            data[name] = tuple(data[name])
    if "battery" in data:
        data["battery"] = _battery_from_dict(data["battery"])
    missing = [
        f.name
        for f in fields(Airframe)
        if f.name not in data and f.default is f.default_factory  # both MISSING
    ]
    if missing:
        raise ValueError(f"airframe field(s) missing: {missing}")
    return Airframe(**data)


def _rotor_from_dict(k: int, r: dict) -> Rotor:
    if not isinstance(r, dict) or "position_frd_m" not in r or "spin" not in r:
        raise ValueError(f"airframe field 'rotors[{k}]' needs position_frd_m and spin")
    return Rotor(tuple(r["position_frd_m"]), r["spin"])


def _inertia(value) -> tuple[tuple[float, float, float], ...]:
    if len(value) == 3 and all(isinstance(v, (int, float)) for v in value):
        for c, v in enumerate(value):
            _finite_number(f"inertia_kg_m2[{c}]", v)
        return _diag(*value)
    return tuple(tuple(row) for row in value)


def _battery_from_dict(d: dict) -> BatterySpec:
    known = {f.name for f in fields(BatterySpec)}
    unknown = sorted(set(d) - known)
    if unknown:
        raise ValueError(f"unknown battery field(s) {unknown}")
    return BatterySpec(**d)
