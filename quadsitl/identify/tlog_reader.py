"""A telemetry log (.tlog) as a :class:`~.record.FlightRecord`: identification from what a
ground station recorded.

Reads the ``.tlog`` of MAVProxy, QGroundControl, ``quad-gcs`` or the flight controller's
own ``--tlog`` (one format: an 8-byte time stamp before each MAVLink packet), decoded by
pymavlink's ``mavutil``.

Which vehicle
    The sender of an autopilot HEARTBEAT (component 1, not a ground station), or the
    given ``system_id``; with several vehicles in the log, the one that sent IMU
    messages. Only its own messages are read (a log also holds what ground stations
    and other components sent).
Which messages, in which units
    IMU: the first IMU (``id`` 0) of HIGHRES_IMU (SI units, PX4's), RAW_IMU or
    SCALED_IMU, whichever the log has most of (in that order among equals); rows with a
    non-finite value are left out. RAW_IMU is read in SCALED_IMU's units, milli-g and
    mrad/s, as ArduPilot fills it; an autopilot that sends raw sensor counts in it is
    refused (its median specific force is then not about 1 g). Motor commands:
    SERVO_OUTPUT_RAW (port 0, channels 1..n in ESC order) or ACTUATOR_OUTPUT_STATUS, as
    PWM mapped to ``(pwm - pwm_min_us) / (pwm_max_us - pwm_min_us)`` clipped to [0, 1]
    (ArduCopter's MOT_PWM_MIN/MAX default and this flight controller's 1000..2000 us;
    ACTUATOR_OUTPUT_STATUS values that never exceed 1 are taken as commands already).
    The number of rotors comes from the HEARTBEAT's MAV_TYPE unless given. Armed:
    HEARTBEAT ``base_mode``. Attitude: ATTITUDE. Velocity and altitude:
    LOCAL_POSITION_NED (else GLOBAL_POSITION_INT). Battery: SYS_STATUS (else the sum
    of BATTERY_STATUS's cell voltages).
Time
    The vehicle's clock (time since boot): ``time_usec`` or ``time_boot_ms`` of each
    message; the IMU stream is the time base (one row per IMU message, ``time_s`` its
    time since boot). Messages without a time (HEARTBEAT, SYS_STATUS, BATTERY_STATUS)
    are placed at their log time stamp plus the clock offset of the vehicle's latest
    timed message before them, so a lockstep run faster than real time reads right.
    A message that repeats its stream's time, or steps back a little, is dropped;
    SERVO_OUTPUT_RAW's 32-bit microseconds are unwrapped; a step back of more than a
    second (the vehicle rebooted) is refused.
Alignment
    Motor commands are interpolated linearly onto the IMU times (``commands="hold"``:
    the last one at or before each); continuous estimates are interpolated; armed and
    battery hold their last value. IMU rows outside the command stream, or where it
    has a gap longer than ``max_gap_s``, are left out.

Bad input raises :class:`~.record.IdentificationError` with what is missing and how to
record it (the raw-sensor and servo-output streams: ``set streamrate 50`` in MAVProxy,
MAV_CMD_SET_MESSAGE_INTERVAL for a message).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from gcs.tlog import MAV_AUTOPILOT_INVALID, MAV_MODE_FLAG_SAFETY_ARMED, MAV_TYPE_GCS, TlogRecord

from .record import FlightRecord, IdentificationError

__all__ = ["IMU_MESSAGES", "OUTPUT_MESSAGES", "TlogStreams", "read_tlog", "record_from_messages"]

G_M_S2 = 9.80665
"""Standard gravity [m/s^2]: a milli-g (RAW_IMU, SCALED_IMU) is G_M_S2 / 1000."""
IMU_MESSAGES = ("HIGHRES_IMU", "RAW_IMU", "SCALED_IMU")
"""IMU messages read, in order of preference."""
OUTPUT_MESSAGES = ("SERVO_OUTPUT_RAW", "ACTUATOR_OUTPUT_STATUS")
"""Motor-output messages read, in order of preference."""
MIN_DURATION_S = 2.0
MIN_SAMPLES = 20
MAX_REBOOT_STEP_S = 1.0
AUTOPILOT_COMPONENT = 1
UINT16_MAX = 65535
ROTORS_OF_MAV_TYPE = {2: 4, 3: 2, 13: 6, 14: 8, 15: 3, 29: 12, 35: 10}
"""MAV_TYPE -> rotor count (QUADROTOR, COAXIAL, HEXAROTOR, OCTOROTOR, TRICOPTER,
DODECAROTOR, DECAROTOR)."""

HOW_TO_RECORD = (
    "record with the vehicle streaming them to the ground station: in MAVProxy "
    "'set streamrate 50' (REQUEST_DATA_STREAM of every group: RAW_IMU comes in "
    "RAW_SENSORS, SERVO_OUTPUT_RAW in RC_CHANNELS), in QGroundControl raise the "
    "'Raw sensors' and 'RC channels' stream rates, or MAV_CMD_SET_MESSAGE_INTERVAL "
    "with message 27 (RAW_IMU) or 105 (HIGHRES_IMU) and 36 (SERVO_OUTPUT_RAW) at "
    "20000 us (50 Hz); the flight controller's own --tlog carries both at 50 Hz")

_TIMED_US = {"HIGHRES_IMU", "RAW_IMU", "SERVO_OUTPUT_RAW", "ACTUATOR_OUTPUT_STATUS"}
_TIMED_MS = {"SCALED_IMU", "ATTITUDE", "LOCAL_POSITION_NED", "GLOBAL_POSITION_INT"}
_UNTIMED = {"HEARTBEAT", "SYS_STATUS", "BATTERY_STATUS"}
_WRAP_US = {"SERVO_OUTPUT_RAW": 1 << 32}  # uint32 time_usec


@dataclass
class TlogStreams:
    """One vehicle's messages of a log, per type: vehicle times [s] and messages."""

    system: int
    component: int
    heartbeat: Any
    """The vehicle's first HEARTBEAT."""
    streams: dict[str, tuple[np.ndarray, list[Any]]]

    @property
    def vehicle_type(self) -> int:
        """MAV_TYPE of the vehicle's HEARTBEAT."""
        return int(self.heartbeat.type)

    def get(self, name: str) -> tuple[np.ndarray, list[Any]] | None:
        """The ``name`` stream (None if the log has fewer than one of it)."""
        s = self.streams.get(name)
        return s if s is not None and len(s[0]) else None


def read_tlog(path: str | Path, *, system_id: int | None = None, n_rotors: int | None = None,
              pwm_min_us: float = 1000.0, pwm_max_us: float = 2000.0,
              commands: str = "interpolate", max_gap_s: float = 0.5,
              min_duration_s: float = MIN_DURATION_S) -> FlightRecord:
    """The flight record of a ``.tlog`` (see the module docstring).

    Parameters
    ----------
    path : str or Path
        The log.
    system_id : int, optional
        The vehicle's MAVLink system id (None: the vehicle of the log).
    n_rotors : int, optional
        Motor channels (None: from the HEARTBEAT's MAV_TYPE).
    pwm_min_us, pwm_max_us : float
        The PWM [us] of command 0 and of command 1 (MOT_PWM_MIN, MOT_PWM_MAX).
    commands : {"interpolate", "hold"}
        How motor commands are put on the IMU times.
    max_gap_s : float
        Longest gap [s] in the command stream that rows are kept across.
    min_duration_s : float
        Shortest log [s] of IMU with commands accepted.

    Raises
    ------
    IdentificationError
        The file is missing or holds no vehicle, no IMU or no motor-output messages,
        too short a flight, or IMU values that are not in the units read.
    """
    from gcs.plot import PlotError, iter_tlog  # pymavlink's reader (a shell)

    try:
        records = list(iter_tlog(path))
    except PlotError as exc:
        raise IdentificationError(str(exc)) from None
    except OSError as exc:
        raise IdentificationError(f"tlog {str(path)!r}: {exc.strerror or exc}") from None
    return record_from_messages(records, source=f"{path} (tlog)", system_id=system_id,
                                n_rotors=n_rotors, pwm_min_us=pwm_min_us,
                                pwm_max_us=pwm_max_us, commands=commands,
                                max_gap_s=max_gap_s, min_duration_s=min_duration_s)


def record_from_messages(records: Iterable[TlogRecord], *, source: str = "tlog",
                         system_id: int | None = None, n_rotors: int | None = None,
                         pwm_min_us: float = 1000.0, pwm_max_us: float = 2000.0,
                         commands: str = "interpolate", max_gap_s: float = 0.5,
                         min_duration_s: float = MIN_DURATION_S) -> FlightRecord:
    """The flight record of a log's decoded messages, in log order (the parameters of
    :func:`read_tlog`; ``source`` names the log in messages)."""
    if commands not in ("interpolate", "hold"):
        raise ValueError(f"commands: 'interpolate' or 'hold', got {commands!r}")
    if not (math.isfinite(pwm_min_us) and math.isfinite(pwm_max_us)
            and pwm_max_us > pwm_min_us):
        raise ValueError(f"PWM range: need pwm_min_us < pwm_max_us, got {pwm_min_us!r}, "
                         f"{pwm_max_us!r}")
    streams = vehicle_streams(list(records), system_id, source)
    imu_name, t_imu, gyro, accel = _imu(streams, source)
    out_name, t_out, cmd = _outputs(streams, _rotor_count(streams, n_rotors, source),
                                    pwm_min_us, pwm_max_us, source)
    keep = _covered(t_imu, t_out, commands, max_gap_s)
    keep[keep] = np.isfinite(_align(t_imu[keep], t_out, cmd, commands)).all(axis=1)
    t = t_imu[keep]
    if len(t) < MIN_SAMPLES or t[-1] - t[0] < min_duration_s:
        span = float(t[-1] - t[0]) if len(t) > 1 else 0.0
        raise IdentificationError(
            f"{source}: only {span:.1f} s ({len(t)} samples) of IMU with motor commands; "
            f"need at least {min_duration_s:g} s and {MIN_SAMPLES} samples: fly longer "
            f"and {HOW_TO_RECORD}")
    record = FlightRecord(
        time_s=t, gyro_frd_rad_s=gyro[keep], accel_frd_m_s2=accel[keep],
        motor_commands=_align(t, t_out, cmd, commands), armed=_armed(streams, t),
        source=f"{source}, vehicle {streams.system}:{streams.component}, {imu_name} "
               f"+ {out_name}")
    _estimates(record, streams, t, max_gap_s)
    record.meta.update(
        imu_message=imu_name, output_message=out_name, system_id=streams.system,
        component_id=streams.component, pwm_range_us=(pwm_min_us, pwm_max_us),
        command_alignment=commands, imu_rate_hz=_rate_hz(t_imu),
        gaps_over_max_s=int(np.sum(np.diff(t) > max_gap_s)),
        output_rate_hz=_rate_hz(t_out),
        counts={k: len(v[0]) for k, v in sorted(streams.streams.items())})
    return record


# Which vehicle, and its streams on its own clock -----------------------------------------
def vehicle_streams(records: Sequence[TlogRecord], system_id: int | None,
                    source: str = "tlog") -> TlogStreams:
    """The vehicle's streams (see "Which vehicle" and "Time" in the module docstring)."""
    vehicles: dict[int, Any] = {}
    for r in records:
        if (r.type == "HEARTBEAT" and r.src_component == AUTOPILOT_COMPONENT
                and getattr(r.msg, "type", None) != MAV_TYPE_GCS
                and getattr(r.msg, "autopilot", None) != MAV_AUTOPILOT_INVALID):
            vehicles.setdefault(r.src_system, r.msg)
    if system_id is not None:
        if system_id not in vehicles:
            raise IdentificationError(f"{source}: no vehicle HEARTBEAT of system {system_id} "
                                      f"(vehicles in the log: {sorted(vehicles) or 'none'})")
        system = system_id
    else:
        system = _pick_vehicle(records, vehicles, source)
    own = [r for r in records if r.src_system == system
           and r.src_component == AUTOPILOT_COMPONENT
           and r.type in _TIMED_US | _TIMED_MS | _UNTIMED]
    return TlogStreams(system, AUTOPILOT_COMPONENT, vehicles[system], _streams(own, source))


def _pick_vehicle(records: Sequence[TlogRecord], vehicles: dict[int, Any], source: str) -> int:
    if not vehicles:
        raise IdentificationError(f"{source}: no vehicle HEARTBEAT (autopilot, component 1) "
                                  "in the log: is it a MAVLink telemetry log (.tlog)?")
    if len(vehicles) == 1:
        return next(iter(vehicles))
    with_imu = sorted({r.src_system for r in records
                       if r.type in IMU_MESSAGES and r.src_system in vehicles})
    if len(with_imu) == 1:
        return with_imu[0]
    raise IdentificationError(f"{source}: the log holds vehicles {sorted(vehicles)}; say which "
                              "one (its MAVLink system id)")


def _own_time_s(r: TlogRecord) -> float | None:
    if r.type in _TIMED_US:
        return float(r.msg.time_usec) * 1e-6
    if r.type in _TIMED_MS:
        return float(r.msg.time_boot_ms) * 1e-3
    return None


def _streams(own: Sequence[TlogRecord], source: str) -> dict[str, tuple[np.ndarray, list]]:
    """Per type: vehicle times [s] (strictly increasing) and messages."""
    offset = None  # vehicle time minus log time stamp of the latest timed message [s]
    raw: dict[str, tuple[list[float], list[Any]]] = {}
    for r in own:
        if r.type == "SERVO_OUTPUT_RAW" and getattr(r.msg, "port", 0) != 0:
            continue
        t = _own_time_s(r)
        if t is None:
            if offset is None:
                continue  # before the vehicle's clock is known
            t = r.t_s + offset
        elif r.type not in _WRAP_US:
            offset = t - r.t_s
        times, msgs = raw.setdefault(r.type, ([], []))
        times.append(t)
        msgs.append(r.msg)
    return {name: _increasing(name, np.asarray(times), msgs, source)
            for name, (times, msgs) in raw.items()}


def _increasing(name: str, t: np.ndarray, msgs: list, source: str
                ) -> tuple[np.ndarray, list]:
    """Unwrapped (32-bit microseconds), repeats and small back-steps dropped; a large
    back-step (a reboot) refused."""
    wrap_s = _WRAP_US.get(name, 0) * 1e-6
    if wrap_s:
        back = np.diff(t) < -wrap_s / 2
        t = t + wrap_s * np.concatenate(([0], np.cumsum(back)))
    keep, last = [], -math.inf
    for k, tk in enumerate(t):
        if tk > last:
            keep.append(k)
            last = tk
        elif last - tk > MAX_REBOOT_STEP_S and name not in _UNTIMED:
            raise IdentificationError(
                f"{source}: {name} time goes back {last - tk:.1f} s (the vehicle rebooted?): "
                "split the log at the reboot and read each part")
    return t[keep], [msgs[k] for k in keep]


# The IMU and the motor commands -----------------------------------------------------------
def _imu(streams: TlogStreams, source: str) -> tuple[str, np.ndarray, np.ndarray, np.ndarray]:
    """(message name, times [s], gyro [rad/s] (N, 3), specific force [m/s^2] (N, 3)) of
    the first IMU (``id`` 0), from the IMU message the log has most of (the first of
    :data:`IMU_MESSAGES` among equals); rows with a non-finite value dropped."""
    found: list[tuple[int, int, str, np.ndarray, list]] = []
    for rank, name in enumerate(IMU_MESSAGES):
        s = streams.get(name)
        if s is not None:
            first = np.array([getattr(m, "id", 0) == 0 for m in s[1]], dtype=bool)
            msgs = [m for m, k in zip(s[1], first) if k]
            found.append((-len(msgs), rank, name, s[0][first], msgs))
    found = [f for f in found if f[0] < 0]
    if not found:
        raise IdentificationError(
            f"{source}: no IMU messages ({', '.join(IMU_MESSAGES)}) from vehicle "
            f"{streams.system}:{streams.component}: {HOW_TO_RECORD}")
    _, _, name, t, msgs = min(found, key=lambda f: (f[0], f[1]))
    gyro = np.array([(m.xgyro, m.ygyro, m.zgyro) for m in msgs], dtype=float)
    accel = np.array([(m.xacc, m.yacc, m.zacc) for m in msgs], dtype=float)
    if name != "HIGHRES_IMU":
        gyro, accel = gyro * 1e-3, accel * (G_M_S2 * 1e-3)
    finite = np.isfinite(gyro).all(axis=1) & np.isfinite(accel).all(axis=1)
    if not finite.any():
        raise IdentificationError(f"{source}: every {name} message holds a non-finite value")
    _check_units(name, accel[finite], source)
    return name, t[finite], gyro[finite], accel[finite]


def _check_units(name: str, accel: np.ndarray, source: str) -> None:
    """The median specific force of a flight is about 1 g; not so: not the units read."""
    median_g = float(np.median(np.linalg.norm(accel, axis=1))) / G_M_S2
    if not 0.5 <= median_g <= 2.0:
        unit = "m/s^2" if name == "HIGHRES_IMU" else "milli-g (as ArduPilot fills it)"
        raise IdentificationError(
            f"{source}: {name}'s accelerometer read in {unit} has a median of "
            f"{median_g:.3g} g, not about 1 g: raw sensor counts are not read; record "
            "SCALED_IMU or HIGHRES_IMU instead")


def _rotor_count(streams: TlogStreams, n_rotors: int | None, source: str) -> int:
    if n_rotors is not None:
        if isinstance(n_rotors, bool) or not isinstance(n_rotors, int) or n_rotors < 1:
            raise ValueError(f"n_rotors: a positive int, got {n_rotors!r}")
        return n_rotors
    n = ROTORS_OF_MAV_TYPE.get(streams.vehicle_type)
    if n is None:
        raise IdentificationError(f"{source}: the vehicle's MAV_TYPE {streams.vehicle_type} "
                                  "is not a multirotor this reads; give the rotor count")
    return n


def _outputs(streams: TlogStreams, n: int, pwm_min_us: float, pwm_max_us: float,
             source: str) -> tuple[str, np.ndarray, np.ndarray]:
    """(message name, times [s], commands in [0, 1] (N, n)), from the output message the
    log has most of (SERVO_OUTPUT_RAW among equals)."""
    servo, status = streams.get("SERVO_OUTPUT_RAW"), streams.get("ACTUATOR_OUTPUT_STATUS")
    if servo is not None and (status is None or len(servo[0]) >= len(status[0])):
        if n > 16:
            raise IdentificationError(f"{source}: {n} rotors, SERVO_OUTPUT_RAW has 16 outputs")
        t, msgs = servo
        pwm = np.array([[getattr(m, f"servo{k + 1}_raw") for k in range(n)] for m in msgs],
                       dtype=float)
        return "SERVO_OUTPUT_RAW", t, _pwm_to_command(pwm, pwm_min_us, pwm_max_us)
    if status is not None:
        if n > 32:
            raise IdentificationError(f"{source}: {n} rotors, ACTUATOR_OUTPUT_STATUS has 32")
        t, msgs = status
        values = np.array([list(m.actuator)[:n] for m in msgs], dtype=float)
        if np.nanmax(values) <= 1.0:  # commands already
            return "ACTUATOR_OUTPUT_STATUS", t, np.clip(values, 0.0, 1.0)
        return "ACTUATOR_OUTPUT_STATUS", t, _pwm_to_command(values, pwm_min_us, pwm_max_us)
    raise IdentificationError(
        f"{source}: no motor-output messages ({', '.join(OUTPUT_MESSAGES)}) from vehicle "
        f"{streams.system}:{streams.component}: {HOW_TO_RECORD}")


def _pwm_to_command(pwm_us: np.ndarray, lo: float, hi: float) -> np.ndarray:
    return np.clip((pwm_us - lo) / (hi - lo), 0.0, 1.0)


def _covered(t: np.ndarray, t_out: np.ndarray, commands: str, max_gap_s: float) -> np.ndarray:
    """IMU rows the command stream covers (no gap over ``max_gap_s`` around them)."""
    k = np.searchsorted(t_out, t, side="right") - 1  # the last command at or before
    after = np.clip(k + 1, 0, len(t_out) - 1)
    ok = (k >= 0) & (t - t_out[np.clip(k, 0, None)] <= max_gap_s)
    if commands == "interpolate":
        exact = (k >= 0) & (t == t_out[np.clip(k, 0, None)])
        bracket = (k + 1 < len(t_out)) & (t_out[after] - t_out[np.clip(k, 0, None)] <= max_gap_s)
        ok &= exact | bracket
    return ok


def _align(t: np.ndarray, t_out: np.ndarray, cmd: np.ndarray, commands: str) -> np.ndarray:
    if commands == "hold":
        k = np.searchsorted(t_out, t, side="right") - 1
        return cmd[np.clip(k, 0, None)]
    return np.column_stack([np.interp(t, t_out, cmd[:, j]) for j in range(cmd.shape[1])])


def _rate_hz(t: np.ndarray) -> float:
    return float(1.0 / np.median(np.diff(t))) if len(t) > 1 else math.nan


# Armed state and the flight controller's estimates ---------------------------------------
def _hold(t: np.ndarray, ts: np.ndarray, values: np.ndarray, before: float = math.nan
          ) -> np.ndarray:
    """The last value at or before each time (``before`` ahead of the first)."""
    k = np.searchsorted(ts, t, side="right") - 1
    out = np.asarray(values, dtype=float)[np.clip(k, 0, None)]
    return np.where(k >= 0, out, before)


def _interp(t: np.ndarray, ts: np.ndarray, values: np.ndarray, max_gap_s: float) -> np.ndarray:
    out = np.interp(t, ts, np.asarray(values, dtype=float))
    out[(t < ts[0] - max_gap_s) | (t > ts[-1] + max_gap_s)] = math.nan
    return out


def _armed(streams: TlogStreams, t: np.ndarray) -> np.ndarray:
    """HEARTBEAT's armed bit held (the first heartbeat's before it, and throughout if
    none came once the vehicle's clock was known)."""
    s = streams.get("HEARTBEAT")
    if s is None:
        armed = bool(streams.heartbeat.base_mode & MAV_MODE_FLAG_SAFETY_ARMED)
        return np.full(len(t), armed, dtype=bool)
    ts, msgs = s
    bits = np.array([bool(m.base_mode & MAV_MODE_FLAG_SAFETY_ARMED) for m in msgs], dtype=float)
    return _hold(t, ts, bits, before=bits[0]).astype(bool)


def _estimates(record: FlightRecord, streams: TlogStreams, t: np.ndarray,
               max_gap_s: float) -> None:
    """Attitude, velocity, altitude and battery columns from the log's estimates."""
    s = streams.get("ATTITUDE")
    if s is not None:
        ts, msgs = s
        rpy = np.unwrap(np.array([(m.roll, m.pitch, m.yaw) for m in msgs], dtype=float), axis=0)
        att = np.column_stack([_interp(t, ts, rpy[:, j], max_gap_s) for j in range(3)])
        record.attitude_rad = np.mod(att + math.pi, 2 * math.pi) - math.pi
    position = _position(streams)
    if position is not None:
        ts, vel, alt = position
        record.velocity_ned_m_s = np.column_stack(
            [_interp(t, ts, vel[:, j], max_gap_s) for j in range(3)])
        record.altitude_m = _interp(t, ts, alt, max_gap_s)
    record.battery_v = _battery(streams, t)


def _position(streams: TlogStreams) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """(times [s], velocity NED [m/s] (N, 3), altitude above home [m]) of
    LOCAL_POSITION_NED, else GLOBAL_POSITION_INT; None without either."""
    s = streams.get("LOCAL_POSITION_NED")
    if s is not None:
        ts, msgs = s
        return (ts, np.array([(m.vx, m.vy, m.vz) for m in msgs], dtype=float),
                np.array([-m.z for m in msgs], dtype=float))
    s = streams.get("GLOBAL_POSITION_INT")
    if s is not None:
        ts, msgs = s
        return (ts, np.array([(m.vx, m.vy, m.vz) for m in msgs], dtype=float) * 0.01,
                np.array([m.relative_alt for m in msgs], dtype=float) * 1e-3)
    return None


def _battery(streams: TlogStreams, t: np.ndarray) -> np.ndarray | None:
    """SYS_STATUS's voltage, else BATTERY_STATUS's cells summed [V], held; None without."""
    s = streams.get("SYS_STATUS")
    if s is not None:
        volts = [math.nan if m.voltage_battery == UINT16_MAX else m.voltage_battery * 1e-3
                 for m in s[1]]
        if not all(math.isnan(v) for v in volts):
            return _hold(t, s[0], np.asarray(volts))
    s = streams.get("BATTERY_STATUS")
    if s is not None:
        volts = [_cells_v(m) for m in s[1]]
        if not all(math.isnan(v) for v in volts):
            return _hold(t, s[0], np.asarray(volts))
    return None


def _cells_v(m: Any) -> float:
    cells = [v for v in (*m.voltages, *getattr(m, "voltages_ext", ())) if v not in
             (UINT16_MAX, 0)]
    return sum(cells) * 1e-3 if cells else math.nan
