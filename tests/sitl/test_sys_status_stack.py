"""SYS_STATUS of the real flight-controller process when its plant dies and comes back.

Real processes on free 127.0.0.1 ports (``quadsitl.hover_check.HoveringStack``); the
plant is killed with SIGKILL and started again. What is checked is what a ground
station sees: the sensor health bits of SYS_STATUS on the GCS link, and quad-gcs
status (listening where MAVSDK would) naming the unhealthy sensors.
"""

from __future__ import annotations

import subprocess
import sys
import time

import pytest
from helpers.waiting import wait_until
from pymavlink import mavutil

from quadsitl.hover_check import HoveringStack

pytestmark = pytest.mark.slow

M = mavutil.mavlink
SENSORS = (M.MAV_SYS_STATUS_SENSOR_3D_GYRO | M.MAV_SYS_STATUS_SENSOR_3D_ACCEL
           | M.MAV_SYS_STATUS_SENSOR_3D_MAG | M.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE)


def _sys_status_since(hs: HoveringStack, t_wall: float):
    """The latest SYS_STATUS if it arrived after ``t_wall`` (time.time()), else None."""
    msg = hs.conn.messages.get("SYS_STATUS")
    return msg if msg is not None and msg._timestamp > t_wall else None


def _sensor_health(hs: HoveringStack, t_wall: float) -> int | None:
    msg = _sys_status_since(hs, t_wall)
    if msg is None:
        return None
    assert msg.onboard_control_sensors_present & SENSORS == SENSORS
    return msg.onboard_control_sensors_health & SENSORS


def _quad_gcs_status(hs: HoveringStack) -> str:
    out = subprocess.run(
        [sys.executable, "-m", "gcs", "--url", f"udpin:127.0.0.1:{hs.cfg.api_port}",
         "--timeout", "5", "status", "--wait", "2.5"], capture_output=True, text=True,
        timeout=30)
    assert out.returncode == 0, out.stderr
    return out.stdout


def test_a_lost_plant_clears_the_sensor_health_bits_and_its_return_sets_them(tmp_path):
    with HoveringStack(tmp_path) as hs:
        assert wait_until(lambda: _sensor_health(hs, time.time() - 1.0) == SENSORS, 10.0), (
            hs.log_text()[-2000:])
        hs.stack.kill("sim")
        t_kill = time.time()
        # the FC declares the plant lost after --sim-timeout 0.5 s; SYS_STATUS is 1 Hz
        assert wait_until(lambda: _sensor_health(hs, t_kill + 0.5) == 0, 4.0), (
            hs.log_text()[-2000:])
        assert "health: unhealthy gyro, accel, mag, baro" in _quad_gcs_status(hs)
        hs.stack.restart("sim")
        t_restart = time.time()
        assert wait_until(lambda: _sensor_health(hs, t_restart) == SENSORS, 15.0), (
            hs.log_text()[-2000:])
        assert hs.stack.alive() == {"sim": True, "fc": True}
        assert "Traceback" not in hs.log_text()
