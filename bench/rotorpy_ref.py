"""RotorPy reference timing for the plant benchmark.

RotorPy (``pip install rotorpy``, the ``bench`` extra) is an optional third-party
multirotor simulator. This module converts our airframe constants into the parameter
dictionary of its ``rotorpy.vehicles.multirotor.Multirotor`` and times
``Multirotor.step`` at a 1 kHz physics rate, so that the benchmark can print our plant's
cost next to a well-known Python implementation on the same airframe.

Conventions found in RotorPy 3.0 (``rotorpy/vehicles/multirotor.py``):

* World frame z up (gravity is ``[0, 0, -m g]`` with g = 9.81 m/s^2); body frame x
  forward, z along the thrust (FLU). We pair our NED world with NWU and our FRD body with
  FLU, both through ``D = diag(1, -1, -1)`` (a half turn about x), so yaw 0 means nose
  north in both simulators.
* Quaternions are scalar-last ``[x, y, z, w]`` (SciPy's ``Rotation.from_quat``),
  rotating body vectors into the world. Our Hamilton ``(w, x, y, z)`` maps to
  ``[x, -y, -z, w]``.
* Rotor ``i`` gives thrust ``k_eta w_i^2`` along +z body and yaw moment
  ``rotor_directions[i] k_m w_i^2`` about +z body (up). A counter-clockwise rotor (seen
  from above) yaws the body clockwise seen from above, i.e. about -z FLU, so
  ``rotor_directions = -spin`` with our ``spin = +1`` for CCW.
* Motor lag: ``d w / dt = (w_cmd - w) / tau_m`` with ``w_cmd`` and the state clipped to
  ``[rotor_speed_min, rotor_speed_max]``; the control abstraction
  ``'cmd_motor_speeds'`` takes ``{'cmd_motor_speeds': array(4)}`` in rad/s.
* ``step(state, control, t_step)`` calls ``scipy.integrate.solve_ivp`` (RK45 unless
  ``integrator_kwargs`` says otherwise) once per step, holding the command constant,
  then renormalises the quaternion. The state dict has ``x``, ``v`` (world, m and m/s),
  ``q`` (scalar-last), ``w`` (body rates FLU, rad/s), ``wind`` (world, m/s) and
  ``rotor_speeds`` (rad/s); its packing is fixed at 4 rotors.
* Aerodynamics (``aero=True``): parasitic drag ``-|v| diag(c_Dx, c_Dy, c_Dz) v`` at the
  centre of mass, rotor drag ``-w_i diag(k_d, k_d, k_z) v_i`` at each hub (``v_i`` the
  hub's body-frame airspeed), translational lift ``k_h (v_ix^2 + v_iy^2)`` and a blade
  flapping moment ``k_flap``. ``aero=False`` drops all of them. There is no rotor
  gyroscopic term and no linear body drag. Ground contact is off unless
  ``enable_ground=True``; wind is zero unless a wind profile writes ``state['wind']``.

For the benchmark our linear body drag ``c`` (N s/m) is expressed through RotorPy's rotor
drag at hover speed ``w_hover`` (at standard gravity, as our plant hovers):
``k_d = c_xy / (n w_hover)`` and ``k_z = c_z / (n w_hover)`` give exactly ``-c v`` for
translation at hover rotor speed (plus a small rate damping from the hubs' ``w x r``
airspeed, which our plant lacks); quadratic drag, translational lift and flapping are
zero. Rotor inertia has no counterpart in RotorPy and is only
validated.

Timing caveat: at an *exact* equilibrium (all derivatives zero) ``solve_ivp``'s initial
step heuristic picks 1e-6 s and needs four RK45 sub-steps (26 derivative evaluations) per
1 ms step instead of one (8 evaluations), about 2.5x slower. Hover commands computed with
standard gravity (our plant's hover) differ from RotorPy's 9.81 m/s^2 by a 3.4e-3 m/s^2
residual sink, which keeps the state off that artefact as any real flight would.
"""

from __future__ import annotations

import importlib.util
import math
import statistics
import time
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike

__all__ = [
    "ROTORPY_GRAVITY_M_S2",
    "STANDARD_GRAVITY_M_S2",
    "have_rotorpy",
    "hover_speed_rad_s",
    "rotorpy_body_rates_frd",
    "rotorpy_hover_drift",
    "rotorpy_params",
    "rotorpy_params_from_airframe",
    "rotorpy_state",
    "time_rotorpy_step",
]

#: Gravity RotorPy's ``Multirotor`` uses (a constant in its source) [m/s^2].
ROTORPY_GRAVITY_M_S2 = 9.81
#: Standard gravity, which our plant uses [m/s^2].
STANDARD_GRAVITY_M_S2 = 9.80665

_D = np.array([1.0, -1.0, -1.0])  # FRD <-> FLU and NED <-> NWU (half turn about x)


def have_rotorpy() -> bool:
    """True when ``rotorpy.vehicles.multirotor`` can be imported."""
    if importlib.util.find_spec("rotorpy") is None:
        return False
    try:
        import rotorpy.vehicles.multirotor  # noqa: F401
    except ImportError:
        return False
    return True


# Validation helpers -----------------------------------------------------------------


def _number(name: str, value, *, positive: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise ValueError(f"{name} must be a number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"{name} must be finite, got {value!r}")
    if value < 0.0 or (positive and value == 0.0):
        raise ValueError(f"{name} must be {'positive' if positive else 'non-negative'}: {value}")
    return value


def _vector(name: str, value: ArrayLike, length: int) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.shape != (length,):
        raise ValueError(f"{name} must have shape ({length},), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {arr.tolist()}")
    return arr


def _per_axis(name: str, value) -> np.ndarray:
    arr = np.full(3, float(value)) if np.ndim(value) == 0 else _vector(name, value, 3)
    for c, v in enumerate(arr):
        _number(f"{name}[{c}]", v)
    return arr


def _positive_int(name: str, value) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ValueError(f"{name} must be a positive integer, got {value!r}")
    return int(value)


# Parameters -------------------------------------------------------------------------


def hover_speed_rad_s(
    mass_kg: float,
    thrust_coeff_n_s2: float,
    n_rotors: int = 4,
    gravity_m_s2: float = STANDARD_GRAVITY_M_S2,
) -> float:
    """Rotor speed ``sqrt(m g / (n b))`` at which the rotors carry the weight [rad/s]."""
    m = _number("mass_kg", mass_kg, positive=True)
    b = _number("thrust_coeff_n_s2", thrust_coeff_n_s2, positive=True)
    g = _number("gravity_m_s2", gravity_m_s2, positive=True)
    return math.sqrt(m * g / (_positive_int("n_rotors", n_rotors) * b))


def rotorpy_params(
    mass_kg: float,
    inertia_diag_kg_m2: ArrayLike,
    rotor_positions_frd_m: Sequence[Sequence[float]],
    rotor_spins: Sequence[int],
    thrust_coeff_n_s2: float,
    torque_coeff_n_m_s2: float,
    motor_time_constant_s: float,
    rotor_speed_min_rad_s: float,
    rotor_speed_max_rad_s: float,
    rotor_inertia_kg_m2: float = 0.0,
    linear_drag_n_s_m: float | Sequence[float] = 0.0,
) -> dict:
    """RotorPy ``quad_params`` for one of our quadrotors.

    Parameters
    ----------
    mass_kg : float
        Total mass [kg].
    inertia_diag_kg_m2 : array_like of 3 float
        Principal moments Ixx, Iyy, Izz about body FRD axes [kg m^2] (unchanged in FLU).
    rotor_positions_frd_m : sequence of 4 (x, y, z)
        Rotor hub positions, body FRD, relative to the centre of mass [m], in our
        command order (kept as RotorPy's r1..r4).
    rotor_spins : sequence of 4 int
        +1 counter-clockwise seen from above, -1 clockwise.
    thrust_coeff_n_s2 : float
        b in thrust = b w^2 [N s^2] (RotorPy ``k_eta``).
    torque_coeff_n_m_s2 : float
        d in reaction torque = d w^2 [N m s^2] (RotorPy ``k_m``).
    motor_time_constant_s : float
        First-order rotor speed lag [s] (RotorPy ``tau_m``).
    rotor_speed_min_rad_s, rotor_speed_max_rad_s : float
        Rotor speed limits [rad/s].
    rotor_inertia_kg_m2 : float
        Jr [kg m^2]; validated only, RotorPy has no rotor gyroscopic term.
    linear_drag_n_s_m : float or sequence of 3 float
        Linear body drag per FRD axis [N s/m], mapped onto RotorPy's rotor drag at hover
        speed (see the module docstring). x and y must be equal (one ``k_d``).

    Returns
    -------
    dict
        Keys read by ``Multirotor``: mass, Ixx..Iyz, num_rotors, rotor_pos (FLU),
        rotor_directions, rI, c_Dx/c_Dy/c_Dz, k_eta, k_m, k_d, k_z, k_h, k_flap, tau_m,
        rotor_speed_min, rotor_speed_max, motor_noise_std.
    """
    m = _number("mass_kg", mass_kg, positive=True)
    inertia = _vector("inertia_diag_kg_m2", inertia_diag_kg_m2, 3)
    if np.any(inertia <= 0.0):
        raise ValueError(f"inertia_diag_kg_m2 must be positive, got {inertia.tolist()}")
    pos = np.asarray(rotor_positions_frd_m, dtype=float)
    if pos.shape != (4, 3) or not np.all(np.isfinite(pos)):
        raise ValueError(f"rotor_positions_frd_m must be 4 finite (x, y, z), got {pos.shape}")
    spins = list(rotor_spins)
    if len(spins) != 4 or any(s not in (1, -1) or isinstance(s, bool) for s in spins):
        raise ValueError(f"rotor_spins must be four values of +1 or -1, got {spins!r}")
    b = _number("thrust_coeff_n_s2", thrust_coeff_n_s2, positive=True)
    d = _number("torque_coeff_n_m_s2", torque_coeff_n_m_s2, positive=True)
    tau = _number("motor_time_constant_s", motor_time_constant_s, positive=True)
    w_min = _number("rotor_speed_min_rad_s", rotor_speed_min_rad_s)
    w_max = _number("rotor_speed_max_rad_s", rotor_speed_max_rad_s, positive=True)
    if w_min >= w_max:
        raise ValueError(f"rotor_speed_min_rad_s ({w_min}) must be below the maximum ({w_max})")
    _number("rotor_inertia_kg_m2", rotor_inertia_kg_m2)
    drag = _per_axis("linear_drag_n_s_m", linear_drag_n_s_m)
    if drag[0] != drag[1]:
        raise ValueError(f"linear_drag_n_s_m x and y must be equal for RotorPy, got {drag}")
    w_hover = hover_speed_rad_s(m, b, 4)
    if not w_min <= w_hover <= w_max:
        raise ValueError(f"hover speed {w_hover:.1f} rad/s is outside [{w_min}, {w_max}]")
    return {
        "mass": m,
        "Ixx": float(inertia[0]),
        "Iyy": float(inertia[1]),
        "Izz": float(inertia[2]),
        "Ixy": 0.0,
        "Iyz": 0.0,
        "Ixz": 0.0,
        "num_rotors": 4,
        "rotor_pos": {f"r{i + 1}": pos[i] * _D for i in range(4)},
        "rotor_directions": -np.array(spins, dtype=float),
        "rI": np.zeros(3),
        "c_Dx": 0.0,
        "c_Dy": 0.0,
        "c_Dz": 0.0,
        "k_eta": b,
        "k_m": d,
        "k_d": float(drag[0]) / (4 * w_hover),
        "k_z": float(drag[2]) / (4 * w_hover),
        "k_h": 0.0,
        "k_flap": 0.0,
        "tau_m": tau,
        "rotor_speed_min": w_min,
        "rotor_speed_max": w_max,
        "motor_noise_std": 0.0,
    }


def rotorpy_params_from_airframe(airframe) -> dict:
    """:func:`rotorpy_params` for a ``simulator.airframe.Airframe`` (4 rotors).

    Raises ``ValueError`` for what RotorPy cannot represent here: products of inertia,
    quadratic drag, or unequal x/y linear drag.
    """
    inertia = np.asarray(airframe.inertia_kg_m2, dtype=float)
    if np.any(inertia != np.diag(np.diag(inertia))):
        raise ValueError("airframe.inertia_kg_m2 must be diagonal for RotorPy")
    if any(v != 0.0 for v in airframe.drag_quadratic_n_s2_m2):
        raise ValueError("airframe.drag_quadratic_n_s2_m2 must be zero for RotorPy")
    return rotorpy_params(
        mass_kg=airframe.mass_kg,
        inertia_diag_kg_m2=np.diag(inertia),
        rotor_positions_frd_m=[r.position_frd_m for r in airframe.rotors],
        rotor_spins=[r.spin for r in airframe.rotors],
        thrust_coeff_n_s2=airframe.thrust_coeff_n_s2,
        torque_coeff_n_m_s2=airframe.torque_coeff_n_m_s2,
        motor_time_constant_s=airframe.motor_time_constant_s,
        rotor_speed_min_rad_s=airframe.rotor_speed_min_rad_s,
        rotor_speed_max_rad_s=airframe.rotor_speed_max_rad_s,
        rotor_inertia_kg_m2=airframe.rotor_inertia_kg_m2,
        linear_drag_n_s_m=airframe.drag_linear_n_s_m,
    )


def rotorpy_state(
    params: dict,
    position_ned_m: Sequence[float] = (0.0, 0.0, 0.0),
    velocity_ned_m_s: Sequence[float] = (0.0, 0.0, 0.0),
    quat_wxyz: Sequence[float] = (1.0, 0.0, 0.0, 0.0),
    rates_frd_rad_s: Sequence[float] = (0.0, 0.0, 0.0),
    rotor_speeds_rad_s: Sequence[float] | None = None,
) -> dict:
    """A RotorPy state dict from our NED/FRD state.

    Rotor speeds default to the standard-gravity hover speed of ``params``.
    """
    q = _vector("quat_wxyz", quat_wxyz, 4)
    norm = float(np.linalg.norm(q))
    if norm == 0.0:
        raise ValueError("quat_wxyz must not be zero")
    q = q / norm
    if rotor_speeds_rad_s is None:
        speeds = np.full(4, hover_speed_rad_s(params["mass"], params["k_eta"], 4))
    else:
        speeds = _vector("rotor_speeds_rad_s", rotor_speeds_rad_s, 4)
    return {
        "x": _vector("position_ned_m", position_ned_m, 3) * _D,
        "v": _vector("velocity_ned_m_s", velocity_ned_m_s, 3) * _D,
        "q": np.array([q[1], -q[2], -q[3], q[0]]),
        "w": _vector("rates_frd_rad_s", rates_frd_rad_s, 3) * _D,
        "wind": np.zeros(3),
        "rotor_speeds": speeds.copy(),
    }


# Simulation -------------------------------------------------------------------------


def _vehicle(params: dict, aero: bool, integrator_kwargs: dict | None):
    if not have_rotorpy():
        raise RuntimeError("RotorPy is not installed: pip install rotorpy (the 'bench' extra)")
    from rotorpy.vehicles.multirotor import Multirotor

    return Multirotor(
        params,
        initial_state=rotorpy_state(params),
        control_abstraction="cmd_motor_speeds",
        aero=aero,
        enable_ground=False,
        integrator_kwargs=integrator_kwargs,
    )


def _run(vehicle, state: dict, speeds: np.ndarray, dt_s: float, n_steps: int) -> dict:
    control = {"cmd_motor_speeds": speeds}
    for _ in range(n_steps):
        state = vehicle.step(state, control, dt_s)
    return state


def rotorpy_hover_drift(
    params: dict, duration_s: float = 1.0, dt_s: float = 0.001, aero: bool = True
) -> dict:
    """Fly RotorPy from rest at constant standard-gravity hover speeds; how far it got.

    Returns a dict of floats: ``position_m`` and ``velocity_m_s`` (norms), ``down_m``
    (NED z displacement, positive down), ``tilt_rad`` (angle of the body z axis from
    vertical) and ``rate_rad_s`` (body rate norm). With a right conversion the vehicle
    only sinks by ``(9.81 - 9.80665) t^2 / 2`` (1.7 mm after 1 s, less a little drag).
    """
    dt = _number("dt_s", dt_s, positive=True)
    n = max(1, round(_number("duration_s", duration_s, positive=True) / dt))
    vehicle = _vehicle(params, aero, None)
    state = rotorpy_state(params)
    state = _run(vehicle, state, state["rotor_speeds"].copy(), dt, n)
    x, y, _, _ = state["q"]
    cos_tilt = 1.0 - 2.0 * (x * x + y * y)
    return {
        "position_m": float(np.linalg.norm(state["x"])),
        "down_m": float(-state["x"][2]),
        "velocity_m_s": float(np.linalg.norm(state["v"])),
        "tilt_rad": math.acos(max(-1.0, min(1.0, cos_tilt))),
        "rate_rad_s": float(np.linalg.norm(state["w"])),
    }


def rotorpy_body_rates_frd(
    params: dict,
    speed_offsets_rad_s: Sequence[float],
    duration_s: float = 0.05,
    dt_s: float = 0.001,
) -> np.ndarray:
    """Body rates (FRD, rad/s) after commanding hover speeds plus offsets from hover.

    A convention check: raising the left rotors must give a positive roll rate, the
    front rotors a positive pitch rate, and the counter-clockwise rotors a positive
    (nose-right) yaw rate.
    """
    offsets = _vector("speed_offsets_rad_s", speed_offsets_rad_s, 4)
    dt = _number("dt_s", dt_s, positive=True)
    n = max(1, round(_number("duration_s", duration_s, positive=True) / dt))
    vehicle = _vehicle(params, False, None)
    state = rotorpy_state(params)
    state = _run(vehicle, state, state["rotor_speeds"] + offsets, dt, n)
    return np.asarray(state["w"], dtype=float) * _D


def time_rotorpy_step(
    params: dict,
    dt_s: float = 0.001,
    n_steps: int = 100,
    repeats: int = 15,
    warmup_steps: int = 30,
    aero: bool = True,
    integrator_kwargs: dict | None = None,
) -> float:
    """Median wall time of one ``Multirotor.step`` [microseconds].

    The vehicle starts at hover with standard-gravity hover speed commands (see the
    module docstring for why not RotorPy's own g). ``warmup_steps`` steps are run
    untimed, then ``repeats`` batches of ``n_steps`` closed-loop steps (each step fed
    the state the previous one returned) are timed with ``time.perf_counter``; the
    median over batches of the mean step time is returned. ``aero=True`` is the fair
    setting when our plant has body drag (RotorPy computes drag only on that path);
    ``integrator_kwargs`` go to ``solve_ivp`` (None: RotorPy's default, RK45).
    """
    dt = _number("dt_s", dt_s, positive=True)
    n = _positive_int("n_steps", n_steps)
    reps = _positive_int("repeats", repeats)
    if isinstance(warmup_steps, bool) or not isinstance(warmup_steps, int) or warmup_steps < 0:
        raise ValueError(f"warmup_steps must be a non-negative integer, got {warmup_steps!r}")
    vehicle = _vehicle(params, aero, integrator_kwargs)
    state = rotorpy_state(params)
    speeds = state["rotor_speeds"].copy()
    state = _run(vehicle, state, speeds, dt, warmup_steps)
    per_step_us = []
    for _ in range(reps):
        start = time.perf_counter()
        state = _run(vehicle, state, speeds, dt, n)
        per_step_us.append((time.perf_counter() - start) / n * 1e6)
    return statistics.median(per_step_us)


# Command line -----------------------------------------------------------------------


def _os4_x_params() -> dict:
    """Bouabdallah's OS4 constants as an x frame in PX4 quad-X order."""
    a = 0.23 * math.sqrt(0.5)
    return rotorpy_params(
        mass_kg=0.65,
        inertia_diag_kg_m2=(7.5e-3, 7.5e-3, 1.3e-2),
        rotor_positions_frd_m=((a, a, 0.0), (-a, -a, 0.0), (a, -a, 0.0), (-a, a, 0.0)),
        rotor_spins=(1, 1, -1, -1),
        thrust_coeff_n_s2=3.13e-5,
        torque_coeff_n_m_s2=7.5e-7,
        motor_time_constant_s=0.05,
        rotor_speed_min_rad_s=0.0,
        rotor_speed_max_rad_s=319.4,
        rotor_inertia_kg_m2=6e-5,
        linear_drag_n_s_m=0.25,
    )


def main() -> None:
    """Print RotorPy's hover drift, convention checks and step time for the OS4 x quad."""
    if not have_rotorpy():
        print("RotorPy not installed: pip install rotorpy")
        return
    from importlib.metadata import version

    params = _os4_x_params()
    print(f"RotorPy {version('rotorpy')}, OS4 x frame, 1 kHz steps")
    drift = rotorpy_hover_drift(params)
    # Analytic sink under the gravity mismatch with linear drag k = c_z / m, t = 1 s.
    accel = ROTORPY_GRAVITY_M_S2 - STANDARD_GRAVITY_M_S2
    k = params["k_z"] * 4 * hover_speed_rad_s(params["mass"], params["k_eta"]) / params["mass"]
    sink = accel / k * (1.0 - (1.0 - math.exp(-k)) / k)
    print("hover drift after 1 s: " + ", ".join(f"{k} {v:.3e}" for k, v in drift.items()))
    print(f"  expected: down {sink:.3e} m (9.81 vs 9.80665 m/s^2 with drag), all else 0")
    for name, offsets in (
        ("roll (left rotors +5)", (0, 5, 5, 0)),
        ("pitch (front rotors +5)", (5, 0, 5, 0)),
        ("yaw (CCW rotors +5)", (5, 5, 0, 0)),
    ):
        rates = rotorpy_body_rates_frd(params, offsets)
        print(f"{name:24s} body rates FRD after 50 ms: {np.array2string(rates, precision=4)}")
    for aero in (True, False):
        us = time_rotorpy_step(params, aero=aero)
        print(f"Multirotor.step (aero={aero}): {us:.1f} us/step")


if __name__ == "__main__":
    main()
