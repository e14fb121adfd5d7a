"""A plant airframe that is no preset, as a user would write it in a TOML file."""

CUSTOM_AIRFRAME_TOML = """
name = "custom"
mass_kg = 1.2
inertia_kg_m2 = [0.012, 0.013, 0.021]
frame = "x"
arm_length_m = 0.2
thrust_coeff_n_s2 = 8e-6
torque_coeff_n_m_s2 = 1.3e-7
rotor_inertia_kg_m2 = 3e-5
rotor_radius_m = 0.11
motor_time_constant_s = 0.03
rotor_speed_min_rad_s = 0.0
rotor_speed_max_rad_s = 1000.0
drag_linear_n_s_m = [0.2, 0.2, 0.3]

[battery]
cells = 4
capacity_mah = 3000.0
"""

HEAVY_SLOW_TOML = """
# The report airframe (OS4) with 40 % more mass, 1.5 times the inertia and motors of
# 80 ms instead of 50 ms: the gains tuned for the presets overshoot on it.
name = "heavy-slow"
mass_kg = 0.91
inertia_kg_m2 = [0.01125, 0.01125, 0.0195]
frame = "x"
arm_length_m = 0.23
thrust_coeff_n_s2 = 3.13e-5
torque_coeff_n_m_s2 = 7.5e-7
rotor_inertia_kg_m2 = 6e-5
rotor_radius_m = 0.15
motor_time_constant_s = 0.08
rotor_speed_min_rad_s = 0.0
rotor_speed_max_rad_s = 319.0
drag_linear_n_s_m = [0.25, 0.25, 0.25]
"""
"""Mass +40 %, inertia x1.5, a slower motor; the same rotors as ``report`` (full thrust
12.7 N: thrust-to-weight 1.43)."""


HEAVY_SIZED_TOML = (HEAVY_SLOW_TOML
                    .replace('name = "heavy-slow"', 'name = "heavy-sized"')
                    .replace("rotor_speed_max_rad_s = 319.0", "rotor_speed_max_rad_s = 377.5"))
"""The heavy, slow airframe with motors sized for its weight: top rotor speed x sqrt(1.4),
thrust-to-weight 2 again as on ``report`` (the 5 m step's figures are within reach)."""


def heavy_sized_airframe(folder) -> str:
    """:data:`HEAVY_SIZED_TOML` written to ``folder``; its path."""
    path = folder / "heavy-sized.toml"
    path.write_text(HEAVY_SIZED_TOML)
    return str(path)


def heavy_slow_airframe(folder) -> str:
    """:data:`HEAVY_SLOW_TOML` written to ``folder``; its path."""
    path = folder / "heavy-slow.toml"
    path.write_text(HEAVY_SLOW_TOML)
    return str(path)

AUTOTUNE_SCENARIO_TOML = """
name = "autotune-hover"
description = "AUTOTUNE from a hover at 5 m"
duration_s = 55.0
gains = "default"
start = "hover"
initial_altitude_m = 5.0
input = "setpoint"

[channels.altitude]
points = [[0.0, 5.0]]

[[events]]
t_s = 0.0
action = "arm"
[[events]]
t_s = 1.0
action = "mode"
name = "autotune"
"""
"""Hover at 5 m, AUTOTUNE from t = 1 s (its default axes take about 45 s)."""
HEAVY_MASS_SCALE = 1.4
HEAVY_INERTIA_SCALE = 1.5
HEAVY_MOTOR_TIME_CONSTANT_S = 0.05
"""The custom airframe made heavier than the flight controller is told: mass x1.4,
inertia x1.5 and a slower motor (0.05 s instead of CUSTOM's 0.03 s)."""


def heavy_custom_airframe(folder):
    """Write the heavy variant of :data:`CUSTOM_AIRFRAME_TOML` to ``folder``; return its
    path and the ``vehicle_overrides`` that tell the flight controller CUSTOM's own
    (lighter, faster) constants instead, as a user who did not weigh it would."""
    from pathlib import Path

    from quadsitl.vehicles import derived_vehicle_config
    from simulator.airframe import load_airframe

    base_path = Path(folder) / "custom.toml"
    base_path.write_text(CUSTOM_AIRFRAME_TOML)
    base = load_airframe(base_path)
    inertia = [row[k] * HEAVY_INERTIA_SCALE for k, row in enumerate(base.inertia_kg_m2)]
    text = (CUSTOM_AIRFRAME_TOML
            .replace('name = "custom"', 'name = "custom-heavy"')
            .replace("mass_kg = 1.2", f"mass_kg = {base.mass_kg * HEAVY_MASS_SCALE!r}")
            .replace("inertia_kg_m2 = [0.012, 0.013, 0.021]",
                     f"inertia_kg_m2 = [{', '.join(repr(v) for v in inertia)}]")
            .replace("motor_time_constant_s = 0.03",
                     f"motor_time_constant_s = {HEAVY_MOTOR_TIME_CONSTANT_S!r}"))
    path = Path(folder) / "custom-heavy.toml"
    path.write_text(text)
    told = derived_vehicle_config(base)
    overrides = {"mass_kg": told.mass_kg, "inertia_diag_kg_m2": told.inertia_diag_kg_m2,
                 "motor_time_constant_s": told.motor_time_constant_s,
                 "drag_1_s": told.drag_1_s}
    return path, overrides
