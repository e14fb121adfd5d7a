"""Identification data from a ground station's log: MAVProxy records a tlog of the running
stack with ``set streamrate 50`` while the vehicle takes off and hovers; the reader
(`quadsitl.identify.tlog_reader`) finds in it the IMU and motor commands at the
requested rate, with the hover's physics (specific force g, the vehicle's hover
command), and the same samples as the flight controller's own ``--tlog``.

Needs MAVProxy (skipped with the reason without it); the stack runs in real time (the
ground-station streams are paced on the wall clock).
"""

from __future__ import annotations

import time

import numpy as np
import pytest
from helpers.mavproxy import MavProxy

from firmware_py.mixer import command_for_relative_thrust
from quadsitl.identify.tlog_reader import read_tlog
from quadsitl.vehicles import vehicle_config_for
from simulator.airframe import get_airframe

pytestmark = pytest.mark.slow

G = 9.80665
TAKEOFF_ALT_M = 3.0
HOVER_WALL_S = 10.0  # recorded after the climb
STREAM_RATE_HZ = 50


def _hover_rows(rec, altitude_m: float) -> np.ndarray:
    """Rows of a steady hover: armed, within 0.3 m of the altitude, climb under 0.2 m/s."""
    return (rec.armed & (np.abs(rec.altitude_m - altitude_m) < 0.3)
            & (np.abs(rec.velocity_ned_m_s[:, 2]) < 0.2))


def _fly_and_record(stack, tmp_path):
    tlog = tmp_path / "mav.tlog"
    mp = MavProxy(stack.cfg.gcs_port, tmp_path, tlog=tlog)
    try:
        mp.expect(r"Detected vehicle 1:1", 15.0)
        mp.send(f"set streamrate {STREAM_RATE_HZ}")
        mp.arm()
        start = mp.send("mode GUIDED")
        mp.expect(r"Mode GUIDED", 5.0, start)
        start = mp.send(f"takeoff {TAKEOFF_ALT_M:g}")
        mp.expect(r"NAV_TAKEOFF: ACCEPTED", 5.0, start)
        time.sleep(6.0 + HOVER_WALL_S)  # the climb, then the hover
    finally:
        code = mp.close()
        print(f"MAVProxy exit code {code}; output:\n{mp.tail(20)}")
    return tlog


def test_a_mavproxy_tlog_at_streamrate_50_holds_the_hovers_imu_and_commands(make_stack,
                                                                         tmp_path):
    pytest.importorskip("MAVProxy.mavproxy", reason="MAVProxy is not installed (pip install "
                        "--no-deps 'mavproxy==1.8.*' pyserial defusedxml pynmeagps)")
    stack = make_stack(tlog=tmp_path / "fc.tlog").launch()
    mav_tlog = _fly_and_record(stack, tmp_path)
    assert stack.alive() == {"sim": True, "fc": True}, stack.log_tail()
    stack.close()  # the flight controller closes its own log
    rec, own = read_tlog(mav_tlog), read_tlog(tmp_path / "fc.tlog")
    print(f"MAVProxy tlog: {len(rec)} rows over {rec.duration_s:.1f} s at "
          f"{rec.meta['imu_rate_hz']:.1f} Hz ({rec.meta['imu_message']} + "
          f"{rec.meta['output_message']}); FC tlog: {len(own)} rows at "
          f"{own.meta['imu_rate_hz']:.1f} Hz")
    assert rec.meta["imu_message"] == "RAW_IMU" and rec.meta["system_id"] == 1
    assert rec.meta["imu_rate_hz"] == pytest.approx(STREAM_RATE_HZ, rel=0.2)
    assert rec.meta["output_rate_hz"] == pytest.approx(STREAM_RATE_HZ, rel=0.2)

    vehicle = vehicle_config_for(get_airframe(stack.cfg.airframe))
    hover_cmd = command_for_relative_thrust(
        vehicle.hover_thrust_n / (len(vehicle.rotors) * vehicle.max_thrust_per_rotor_n),
        vehicle.thrust_model_factor)
    for name, r in (("MAVProxy", rec), ("FC", own)):
        hover = _hover_rows(r, TAKEOFF_ALT_M)
        assert hover.sum() > 5 * r.meta["imu_rate_hz"], f"{name}: under 5 s of hover"
        accel = np.median(r.accel_frd_m_s2[hover], axis=0)
        gyro = np.median(r.gyro_frd_rad_s[hover], axis=0)
        command = float(np.mean(r.motor_commands[hover]))
        print(f"{name}: hover specific force {accel} m/s^2, rates {gyro} rad/s, mean "
              f"command {command:.4f} (the vehicle's hover command {hover_cmd:.4f})")
        assert accel[2] == pytest.approx(-G, rel=0.02)
        assert np.hypot(accel[0], accel[1]) < 0.3
        assert np.abs(gyro).max() < 0.05
        assert command == pytest.approx(hover_cmd, rel=0.03)

    common, i, j = np.intersect1d(rec.time_s, own.time_s, return_indices=True)
    print(f"{len(common)} IMU samples in both logs")
    assert len(common) > 50
    assert np.array_equal(rec.accel_frd_m_s2[i], own.accel_frd_m_s2[j])
    assert np.array_equal(rec.gyro_frd_rad_s[i], own.gyro_frd_rad_s[j])
    assert rec.motor_commands[i] == pytest.approx(own.motor_commands[j], abs=1e-9)
