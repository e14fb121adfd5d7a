"""How the ground station shows a :class:`gcs.state.TelemetryState` (pure core).

:func:`status_lines` is the human view of ``status`` and ``watch``; :data:`CSV_COLUMNS`
and :func:`csv_row` the machine-readable one (``watch --csv``): one row per refresh,
empty cells for values not heard yet, SI units and degrees, named in the header.
"""

from __future__ import annotations

import math
from typing import Any

from .state import TelemetryState

__all__ = ["CSV_COLUMNS", "csv_row", "fleet_line", "status_lines"]

CSV_COLUMNS = (
    "time_s", "heartbeat_age_s", "mode", "armed", "landed_state", "altitude_m", "climb_m_s",
    "roll_deg", "pitch_deg", "yaw_deg", "north_m", "east_m", "lat_deg", "lon_deg",
    "groundspeed_m_s", "throttle_pct", "battery_v", "battery_a", "battery_pct",
    "gps_fix", "gps_sats", "motor1_us", "motor2_us", "motor3_us", "motor4_us", "last_text",
    "mission_seq", "mission_total", "wp_dist_m",
)
"""Columns of ``watch --csv``."""

_FIX_NAMES = {0: "no GPS", 1: "no fix", 2: "2D fix", 3: "3D fix", 4: "DGPS", 5: "RTK float",
              6: "RTK fixed"}


def _num(value: float | None, fmt: str, unit: str = "") -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "-"
    return f"{value:{fmt}}{unit}"


def status_lines(state: TelemetryState, now_s: float, *, system: int | None = None,
                 texts: int = 5) -> list[str]:
    """Lines describing ``state`` at ``now_s`` [s, the clock of its time stamps].

    Parameters
    ----------
    state : TelemetryState
        The snapshot.
    now_s : float
        Current time, for the heartbeat age [s].
    system : int or None
        The vehicle's system id, shown in the first line.
    texts : int
        How many of the last STATUSTEXTs to show.
    """
    s = state
    armed = {True: "ARMED", False: "disarmed", None: "-"}[s.armed]
    who = f"vehicle {system}" if system is not None else "vehicle"
    age = s.heartbeat_age_s(now_s)
    lines = [
        f"{who}: {s.mode_text or '-'}  {armed}  {s.landed_name or '-'}  "
        f"{s.system_status_name or '-'}  (heartbeat {_num(age, '.1f', ' s')} ago)",
        f"altitude {_num(s.altitude_m, '7.2f', ' m')}   climb {_num(s.climb_m_s, '6.2f', ' m/s')}"
        f"   ground speed {_num(s.groundspeed_m_s, '5.2f', ' m/s')}",
        f"attitude roll {_num(s.roll_deg, '7.2f')}  pitch {_num(s.pitch_deg, '7.2f')}  "
        f"yaw {_num(s.yaw_deg, '7.2f')} deg",
        f"position N {_num(s.north_m, '.2f')}  E {_num(s.east_m, '.2f')} m   "
        f"lat {_num(s.lat_deg, '.7f')}  lon {_num(s.lon_deg, '.7f')}",
    ]
    if s.target_altitude_m is not None or s.target_roll_deg is not None:
        lines.append(
            f"set-point altitude {_num(s.target_altitude_m, '.2f', ' m')}  "
            f"roll {_num(s.target_roll_deg, '.1f')}  pitch {_num(s.target_pitch_deg, '.1f')}"
            f"  yaw {_num(s.target_yaw_deg, '.1f')} deg")
    if s.mission_seq is not None or s.wp_dist_m is not None:
        lines.append(_mission_line(s))
    fix = "-" if s.gps_fix_type is None else _FIX_NAMES.get(s.gps_fix_type, str(s.gps_fix_type))
    lines += [
        f"battery {_num(s.battery_voltage_v, '.2f', ' V')}  "
        f"{_num(s.battery_current_a, '.1f', ' A')}  {_num(s.battery_remaining_pct, '.0f', ' %')}"
        f"   GPS {fix}, {_num(s.gps_satellites, 'd')} sats, hdop {_num(s.gps_hdop, '.1f')}",
        f"throttle {_num(s.throttle_pct, '.0f', ' %')}   motors "
        + (" ".join(str(v) for v in s.motor_outputs_us) + " us" if s.motor_outputs_us else "-"),
        _health_line(s),
    ]
    shown = s.texts[-texts:] if texts > 0 else ()
    lines.append("messages:" + ("" if shown else " -"))
    lines += [f"  [{t.severity_name}] {t.text}" for t in shown]
    return lines


_AUTOPILOT_NAMES = {0: "generic", 3: "ArduPilot", 12: "PX4"}
"""MAV_AUTOPILOT values (common.xml) by the short name ``status --all`` shows."""


def fleet_line(system: int, state: TelemetryState, now_s: float) -> str:
    """One vehicle of ``status --all`` in one line: system id, autopilot, mode, armed,
    battery, latitude/longitude, altitude above home, GPS fix and heartbeat age.

    Parameters
    ----------
    system : int
        The vehicle's system id.
    state : TelemetryState
        What was heard from it.
    now_s : float
        Current time, for the heartbeat age [s].
    """
    s = state
    autopilot = ("-" if s.autopilot is None
                 else _AUTOPILOT_NAMES.get(s.autopilot, f"autopilot {s.autopilot}"))
    armed = {True: "ARMED", False: "disarmed", None: "-"}[s.armed]
    fix = "-" if s.gps_fix_type is None else _FIX_NAMES.get(s.gps_fix_type, str(s.gps_fix_type))
    return (f"vehicle {system:3d}  {autopilot:<9}  {s.mode_text or '-':<10}  {armed:<8}  "
            f"battery {_num(s.battery_voltage_v, '.2f', ' V')} "
            f"{_num(s.battery_remaining_pct, '.0f', ' %')}  "
            f"lat {_num(s.lat_deg, '.7f')} lon {_num(s.lon_deg, '.7f')}  "
            f"alt {_num(s.altitude_m, '.2f', ' m')}  GPS {fix} "
            f"({_num(s.gps_satellites, 'd')} sats)  "
            f"heartbeat {_num(s.heartbeat_age_s(now_s), '.1f', ' s')} ago")


def _mission_line(s: TelemetryState) -> str:
    """``mission item 2/4   waypoint 12.3 m away`` (MISSION_CURRENT, NAV_CONTROLLER_OUTPUT);
    ``-`` for what has not been heard."""
    item = "-" if s.mission_seq is None else str(s.mission_seq)
    if s.mission_seq is not None and s.mission_total is not None:
        item += f"/{s.mission_total}"
    return f"mission item {item}   waypoint {_num(s.wp_dist_m, '.1f', ' m')} away"


def _health_line(s: TelemetryState) -> str:
    """``health: all OK``, ``health: unhealthy gyro, accel, AHRS`` (SYS_STATUS), or
    ``health: -`` before the first SYS_STATUS."""
    bad = s.unhealthy_sensors
    if bad is None:
        return "health: -"
    return "health: " + ("unhealthy " + ", ".join(bad) if bad else "all OK")


def _cell(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return "1" if value else "0"
    if isinstance(value, float):
        return "" if math.isnan(value) else f"{value:.10g}"
    text = str(value)
    if any(c in text for c in ',"\n'):
        text = '"' + text.replace('"', '""') + '"'
    return text


def csv_row(state: TelemetryState, time_s: float, now_s: float) -> list[str]:
    """One ``watch --csv`` row (cells as text, in :data:`CSV_COLUMNS` order).

    ``time_s`` is the row's time stamp [s, e.g. since ``watch`` started]; ``now_s`` the
    current time on the clock of the state's time stamps [s].
    """
    s = state
    age = s.heartbeat_age_s(now_s)
    motors = list(s.motor_outputs_us or ()) + [None] * 4
    last = s.texts[-1].text if s.texts else None
    values = [
        round(time_s, 3), None if math.isinf(age) else round(age, 3), s.mode_name, s.armed,
        s.landed_name, s.altitude_m, s.climb_m_s, s.roll_deg, s.pitch_deg, s.yaw_deg,
        s.north_m, s.east_m, s.lat_deg, s.lon_deg, s.groundspeed_m_s, s.throttle_pct,
        s.battery_voltage_v, s.battery_current_a, s.battery_remaining_pct, s.gps_fix_type,
        s.gps_satellites, *motors[:4], last, s.mission_seq, s.mission_total, s.wp_dist_m,
    ]
    return [_cell(v) for v in values]
