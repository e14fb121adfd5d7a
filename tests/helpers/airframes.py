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
