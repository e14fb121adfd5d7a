"""Vehicle configuration seen by the flight controller: rotor geometry and thrust model.

This is the flight controller's belief about the airframe (what PX4 keeps in its
``CA_ROTOR*`` and ``THR_MDL_FAC`` parameters), not the plant's truth: the simulator has
its own airframe description and the two may differ on purpose.

Conventions
-----------
- Rotor positions are in body FRD (x forward, y right, z down), metres from the centre
  of mass. Thrust acts along body -z (up).
- ``spin = +1``: the propeller turns counter-clockwise seen from above. Its reaction
  torque on the body then points along body +z (down), i.e. a *positive* FRD yaw
  moment (nose right). ``spin = -1``: clockwise, negative yaw moment.
- Motor commands are normalized to [0, 1]. The relative thrust (thrust divided by
  ``max_thrust_per_rotor_n``) of a command ``c`` is ``f*c**2 + (1 - f)*c`` with
  ``f = thrust_model_factor`` (PX4's ``THR_MDL_FAC``). ``f = 1`` fits an ESC linear in
  rotor speed from zero speed (thrust = b*w**2); ``f = 0`` an ESC linear in thrust.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Mapping
from dataclasses import MISSING, asdict, dataclass, fields
from typing import Any

from quadbase.units import param

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on Python 3.10 only
    import tomli as tomllib

STANDARD_GRAVITY_M_S2 = 9.80665
"""Standard gravity [m/s^2] (CGPM 1901, ISO 80000-3)."""


def _require_finite(name: str, value: float, *, positive: bool = False) -> None:
    if not isinstance(value, (int, float)) or isinstance(value, bool):
        raise ValueError(f"{name}: expected a number, got {value!r}")
    if not math.isfinite(value):
        raise ValueError(f"{name}: must be finite, got {value!r}")
    if positive and value <= 0.0:
        raise ValueError(f"{name}: must be > 0, got {value!r}")
    if value < 0.0:
        raise ValueError(f"{name}: must be >= 0, got {value!r}")


@dataclass(frozen=True)
class RotorConfig:
    """One rotor: where it is and which way it turns.

    Parameters
    ----------
    position_frd_m : tuple of 3 float
        Rotor hub position in body FRD relative to the centre of mass [m].
    spin : int
        +1 counter-clockwise seen from above (positive FRD yaw reaction moment),
        -1 clockwise (negative yaw reaction moment).
    """

    position_frd_m: tuple[float, float, float] = param(MISSING, "m", "hub position, body FRD")
    spin: int = param(MISSING, "-", "+1 CCW seen from above (positive yaw moment), -1 CW")

    def __post_init__(self) -> None:
        pos = tuple(self.position_frd_m)
        if len(pos) != 3:
            raise ValueError(f"position_frd_m: expected 3 components, got {len(pos)}")
        for axis, value in zip("xyz", pos):
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ValueError(f"position_frd_m.{axis}: expected a number, got {value!r}")
            if not math.isfinite(value):
                raise ValueError(f"position_frd_m.{axis}: must be finite, got {value!r}")
        if isinstance(self.spin, bool) or self.spin not in (1, -1):
            raise ValueError(f"spin: must be +1 (CCW) or -1 (CW), got {self.spin!r}")
        object.__setattr__(self, "position_frd_m", tuple(float(v) for v in pos))
        object.__setattr__(self, "spin", int(self.spin))


@dataclass(frozen=True)
class VehicleConfig:
    """Airframe parameters the flight controller allocates with.

    Parameters
    ----------
    mass_kg : float
        Take-off mass [kg], > 0.
    rotors : tuple of RotorConfig
        Rotors in output (ESC channel) order; non-empty.
    max_thrust_per_rotor_n : float
        Thrust of one rotor at command 1 [N], > 0.
    yaw_moment_per_thrust_m : float
        Reaction torque divided by thrust, d/b [m], >= 0.
    thrust_model_factor : float
        PX4 ``THR_MDL_FAC`` in [0, 1]; relative thrust = f*c**2 + (1 - f)*c. Default 1
        (quadratic: ESC linear in rotor speed from zero).
    idle_command : float
        Command every motor gets at least while armed, in [0, 1). Default 0.05.
    gravity_m_s2 : float
        Gravity magnitude used for the hover thrust [m/s^2], > 0. Default standard
        gravity.
    motor_time_constant_s : float
        First-order lag of a rotor's thrust behind its command [s], >= 0 (model-based
        laws design with it; the PID sets do not use it). Default 0.05.
    drag_1_s : float
        Horizontal drag force per unit air speed over the mass [1/s], > 0: the rate at
        which a level vehicle's air speed decays (model-based estimators use it; a
        multirotor's accelerometer sees its tilt only through the drag). Default 0.3.
    """

    mass_kg: float = param(MISSING, "kg", "take-off mass")
    rotors: tuple[RotorConfig, ...] = param(MISSING, "-", "rotors in output (ESC) order")
    max_thrust_per_rotor_n: float = param(MISSING, "N", "thrust of one rotor at command 1")
    yaw_moment_per_thrust_m: float = param(MISSING, "m", "rotor reaction torque / thrust (d/b)")
    thrust_model_factor: float = param(1.0, "-", "THR_MDL_FAC: rel. thrust = f c^2 + (1-f) c")
    idle_command: float = param(0.05, "-", "minimum motor command while armed")
    gravity_m_s2: float = param(STANDARD_GRAVITY_M_S2, "m/s^2", "gravity magnitude")
    motor_time_constant_s: float = param(0.05, "s", "rotor thrust lag behind its command")
    drag_1_s: float = param(0.3, "1/s", "horizontal drag per air speed over the mass")
    inertia_diag_kg_m2: tuple[float, float, float] | None = param(
        None,
        "kg m^2",
        "Ixx, Iyy, Izz (scales the attitude gains); None: estimated as 0.25/0.25/0.45 "
        "m r^2 from the mass and the mean rotor distance r",
    )

    def __post_init__(self) -> None:
        _require_finite("mass_kg", self.mass_kg, positive=True)
        _require_finite("max_thrust_per_rotor_n", self.max_thrust_per_rotor_n, positive=True)
        _require_finite("yaw_moment_per_thrust_m", self.yaw_moment_per_thrust_m)
        _require_finite("thrust_model_factor", self.thrust_model_factor)
        if self.thrust_model_factor > 1.0:
            raise ValueError(
                f"thrust_model_factor: must be in [0, 1], got {self.thrust_model_factor!r}"
            )
        _require_finite("idle_command", self.idle_command)
        if self.idle_command >= 1.0:
            raise ValueError(f"idle_command: must be in [0, 1), got {self.idle_command!r}")
        _require_finite("gravity_m_s2", self.gravity_m_s2, positive=True)
        _require_finite("motor_time_constant_s", self.motor_time_constant_s)
        _require_finite("drag_1_s", self.drag_1_s, positive=True)
        rotors = tuple(self.rotors)
        if not rotors:
            raise ValueError("rotors: at least one rotor is required")
        for i, rotor in enumerate(rotors):
            if not isinstance(rotor, RotorConfig):
                raise ValueError(f"rotors[{i}]: expected a RotorConfig, got {rotor!r}")
        object.__setattr__(self, "rotors", rotors)
        inertia = self.inertia_diag_kg_m2
        if inertia is None:
            r2 = sum(r.position_frd_m[0] ** 2 + r.position_frd_m[1] ** 2 for r in rotors)
            mr2 = self.mass_kg * r2 / len(rotors)
            inertia = (0.25 * mr2, 0.25 * mr2, 0.45 * mr2)
        inertia_values = tuple(float(v) for v in inertia)
        if len(inertia_values) != 3:
            raise ValueError("inertia_diag_kg_m2: needs 3 values")
        for name, v in zip(("Ixx", "Iyy", "Izz"), inertia_values):
            _require_finite(f"inertia_diag_kg_m2 {name}", v, positive=True)
        object.__setattr__(self, "inertia_diag_kg_m2", inertia_values)

    @property
    def hover_thrust_n(self) -> float:
        """Total thrust that balances the weight, mass * gravity [N]."""
        return self.mass_kg * self.gravity_m_s2

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> VehicleConfig:
        """Build from a mapping (e.g. parsed TOML).

        Either give ``rotors`` as a list of ``{position_frd_m = [x, y, z], spin = +-1}``
        tables, or ``frame = "x"`` / ``"+"`` with ``arm_length_m`` for the standard
        quad layouts of :func:`quad_x` and :func:`quad_plus`. All other keys are the
        dataclass fields. Unknown keys raise ``ValueError``.
        """
        data = dict(data)
        frame = data.pop("frame", None)
        arm = data.pop("arm_length_m", None)
        unknown = sorted(set(data) - {f.name for f in fields(cls)})
        if unknown:
            raise ValueError(f"vehicle config: unknown key(s) {unknown}")
        required = {f.name for f in fields(cls) if f.default is MISSING} - {"rotors"}
        missing = sorted(required - set(data))
        if missing:
            raise ValueError(f"vehicle config: missing key(s) {missing}")
        if frame is not None:
            if "rotors" in data:
                raise ValueError("frame: give either 'frame' with 'arm_length_m' or 'rotors'")
            if arm is None:
                raise ValueError(f"arm_length_m: required with frame = {frame!r}")
            builders = {"x": quad_x, "+": quad_plus}
            if frame not in builders:
                raise ValueError(f"frame: expected 'x' or '+', got {frame!r}")
            return builders[frame](arm, **data)
        if arm is not None:
            raise ValueError("arm_length_m: only meaningful together with 'frame'")
        if "rotors" not in data:
            raise ValueError("rotors: required (or give 'frame' and 'arm_length_m')")
        rotors = []
        for i, rotor in enumerate(data["rotors"]):
            if not isinstance(rotor, Mapping) or set(rotor) != {"position_frd_m", "spin"}:
                raise ValueError(f"rotors[{i}]: needs exactly 'position_frd_m' and 'spin'")
            rotors.append(RotorConfig(tuple(rotor["position_frd_m"]), rotor["spin"]))
        data["rotors"] = tuple(rotors)
        return cls(**data)

    @classmethod
    def from_toml(cls, text: str) -> VehicleConfig:
        """Parse TOML text (see :meth:`from_dict` for the keys)."""
        return cls.from_dict(tomllib.loads(text))

    def to_toml(self) -> str:
        """TOML text that :meth:`from_toml` reads back exactly (floats as ``repr``)."""
        lines = []
        for key, value in self.to_dict().items():
            if key == "rotors":
                continue
            if isinstance(value, (list, tuple)):
                value = "[" + ", ".join(repr(float(v)) for v in value) + "]"
            lines.append(f"{key} = {value!r}" if not isinstance(value, str) else f"{key} = {value}")
        for rotor in self.rotors:
            lines += ["[[rotors]]",
                      "position_frd_m = [" + ", ".join(repr(v) for v in rotor.position_frd_m) + "]",
                      f"spin = {rotor.spin}"]
        return "\n".join(lines) + "\n"

    def to_dict(self) -> dict[str, Any]:
        """Plain-data form that :meth:`from_dict` reads back."""
        data = asdict(self)
        data["rotors"] = [
            {"position_frd_m": list(r["position_frd_m"]), "spin": r["spin"]}
            for r in data["rotors"]
        ]
        return data


def _quad(
    arm_length_m: float, layout: tuple[tuple[float, int], ...], **vehicle: Any
) -> VehicleConfig:
    """Rotors on a circle of radius ``arm_length_m`` at (azimuth deg from forward, spin)."""
    _require_finite("arm_length_m", arm_length_m, positive=True)
    rotors = tuple(
        RotorConfig(
            (
                arm_length_m * math.cos(math.radians(azimuth_deg)),
                arm_length_m * math.sin(math.radians(azimuth_deg)),
                0.0,
            ),
            spin,
        )
        for azimuth_deg, spin in layout
    )
    return VehicleConfig(rotors=rotors, **vehicle)


# Azimuth measured from body +x (forward) towards +y (right), i.e. clockwise seen from above.
_QUAD_X_LAYOUT = ((45.0, 1), (-135.0, 1), (-45.0, -1), (135.0, -1))
_QUAD_PLUS_LAYOUT = ((0.0, 1), (90.0, -1), (180.0, 1), (-90.0, -1))


def quad_x(arm_length_m: float, **vehicle: Any) -> VehicleConfig:
    """Quad-X in PX4 motor order.

    Motor 1 front-right CCW, 2 rear-left CCW, 3 front-left CW, 4 rear-right CW, each at
    +-45 deg from the x axis, ``arm_length_m`` [m] from the centre.

    Parameters
    ----------
    arm_length_m : float
        Centre-to-hub distance [m], > 0.
    **vehicle
        The remaining :class:`VehicleConfig` fields (``mass_kg``,
        ``max_thrust_per_rotor_n``, ``yaw_moment_per_thrust_m``, ...).
    """
    return _quad(arm_length_m, _QUAD_X_LAYOUT, **vehicle)


def quad_plus(arm_length_m: float, **vehicle: Any) -> VehicleConfig:
    """Quad-'+' in the report's order (Table 4.2).

    Motor 1 front, 2 right, 3 rear, 4 left; 1 and 3 CCW, 2 and 4 CW. Then roll torque
    is l*(T4 - T2) (right roll from the left rotor), pitch torque l*(T1 - T3) (nose up
    from the front rotor) and yaw torque k*(T1 - T2 + T3 - T4).

    Parameters
    ----------
    arm_length_m : float
        Centre-to-hub distance [m], > 0.
    **vehicle
        The remaining :class:`VehicleConfig` fields.
    """
    return _quad(arm_length_m, _QUAD_PLUS_LAYOUT, **vehicle)
