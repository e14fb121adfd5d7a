"""quad-gcs status names the parts SYS_STATUS reports unhealthy."""

from __future__ import annotations

from types import SimpleNamespace

from gcs.display import status_lines
from gcs.state import TelemetryState

GYRO, MAG, GPS, MOTORS, AHRS, PREARM = 0x1, 0x4, 0x20, 0x8000, 0x200000, 0x10000000


def _sys_status(present: int, enabled: int, health: int) -> SimpleNamespace:
    return SimpleNamespace(onboard_control_sensors_present=present,
                           onboard_control_sensors_enabled=enabled,
                           onboard_control_sensors_health=health, voltage_battery=12600,
                           current_battery=-1, battery_remaining=-1)


def _health_line(state: TelemetryState) -> str:
    (line,) = [ln for ln in status_lines(state, 0.0) if ln.startswith("health")]
    return line


def test_before_any_sys_status_health_is_unknown():
    assert _health_line(TelemetryState()) == "health: -"


def test_all_healthy_says_so():
    bits = GYRO | MAG | GPS | MOTORS
    s = TelemetryState().updated("SYS_STATUS", _sys_status(bits, bits, bits), 1.0)
    assert s.unhealthy_sensors == ()
    assert _health_line(s) == "health: all OK"


def test_unhealthy_parts_are_named_lowest_bit_first():
    bits = GYRO | MAG | GPS | MOTORS | AHRS | PREARM
    s = TelemetryState().updated("SYS_STATUS", _sys_status(bits, bits, MAG | GPS), 1.0)
    assert s.unhealthy_sensors == ("gyro", "motors", "AHRS", "pre-arm checks")
    assert _health_line(s) == "health: unhealthy gyro, motors, AHRS, pre-arm checks"


def test_a_part_not_enabled_or_not_present_is_not_called_unhealthy():
    # motor outputs disabled while disarmed, a GPS never seen: neither is a fault
    s = TelemetryState().updated(
        "SYS_STATUS", _sys_status(GYRO | MOTORS, GYRO, GYRO), 1.0)
    assert _health_line(s) == "health: all OK"


def test_a_later_sys_status_replaces_the_health():
    s = TelemetryState().updated("SYS_STATUS", _sys_status(GYRO, GYRO, 0), 1.0)
    assert _health_line(s) == "health: unhealthy gyro"
    s = s.updated("SYS_STATUS", _sys_status(GYRO, GYRO, GYRO), 2.0)
    assert _health_line(s) == "health: all OK"
