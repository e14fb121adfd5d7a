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
