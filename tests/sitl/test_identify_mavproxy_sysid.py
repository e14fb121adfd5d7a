"""Identification from a ground station's tlog of an excitation flight: MAVProxy records
the real-time stack with ``set streamrate 50`` while the vehicle takes off, hovers and
flies SYSTEMID (all axes, its record shortened to 40 s by ``SID_T_REC_S``).

One flight (a module fixture: the stack runs in real time, so it is flown once) for two
checks:

* the reader (`quadsitl.identify.tlog_reader`) finds in the tlog the IMU and motor
  commands at the requested rate, with the hover's physics (specific force g, the
  vehicle's hover command) before SYSTEMID starts, and the same samples as the flight
  controller's own ``--tlog``;
* ``quadsitl identify`` of that tlog recovers the rotor thrust at full command from the
  weighed mass, and the mass from the rotor thrust, within the issue's 5 % of the plant's
  truth. At 50 Hz the held-out validation is marginal (the yaw-rate prediction error
  about 1.5x its noise floor, the limit): ``identify`` exits 3 and writes the report
  holding the estimates and no airframe file, or, validated, exits 0 with the airframe
  file; either way the estimates are in the report. The flight controller's own
  ``--tlog`` of the same flight is identified the same way (its figures printed; the 5 %
  holds for it too).

Needs MAVProxy (skipped with the reason without it); the stack runs in real time (the
ground-station streams are paced on the wall clock).
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
import pytest
from helpers.mavproxy import MavProxy

from firmware_py.mixer import command_for_relative_thrust
from gcs.plot import iter_tlog
from quadsitl.cli import main
from quadsitl.identify.record import FlightRecord
from quadsitl.identify.tlog_reader import record_from_messages, vehicle_streams
from quadsitl.vehicles import vehicle_config_for
from simulator.airframe import get_airframe

pytestmark = pytest.mark.slow
pytest.importorskip("MAVProxy.mavproxy", reason="MAVProxy is not installed (pip install "
                    "--no-deps 'mavproxy==1.8.*' pyserial defusedxml pynmeagps)")

G = 9.80665
AIRFRAME = "report"
MASS_KG = get_airframe(AIRFRAME).mass_kg
TAKEOFF_ALT_M = 6.0
CLIMB_WALL_S = 8.0  # the climb to the take-off altitude and its settling
HOVER_WALL_S = 4.0  # more steady hover (the reader's check needs 5 s of it)
SYSTEMID_MODE = 25  # ArduCopter's custom mode number, in the heartbeat
RECORD_S = 40  # SID_T_REC_S: the 60 s default shortened (the fit still holds)
STREAM_RATE_HZ = 50
EXIT_OK, EXIT_NOT_VALIDATED = 0, 3
BOUND = 0.05  # the floor for a ground station's tlog


def _true_thrust_n() -> float:
    a = get_airframe(AIRFRAME)
    return a.thrust_coeff_n_s2 * a.rotor_speed_max_rad_s**2


def _fly_sysid(stack, tmp_path: Path) -> Path:
    """Arm, take off, hover and fly SYSTEMID's record with MAVProxy recording; its tlog."""
    tlog = tmp_path / "mav.tlog"
    mp = MavProxy(stack.cfg.gcs_port, tmp_path, tlog=tlog)
    try:
        mp.expect(r"Detected vehicle 1:1", 15.0)
        mp.send(f"set streamrate {STREAM_RATE_HZ}")
        mp.expect(r"Received \d+ parameters", 30.0)  # MAVProxy sets only known ones
        mp.send(f"param set SID_T_REC_S {RECORD_S}")
        mp.arm()
        mp.command("mode GUIDED", r"Mode GUIDED")
        mp.command(f"takeoff {TAKEOFF_ALT_M:g}", r"NAV_TAKEOFF: ACCEPTED")
        time.sleep(CLIMB_WALL_S + HOVER_WALL_S)
        start = mp.send("mode SYSTEMID")
        mp.expect(rf"SYSTEMID: all_axes for {RECORD_S} s", 5.0, start)
        mp.expect(rf"SYSTEMID done \({RECORD_S} s recorded\)", RECORD_S + 15.0, start)
    finally:
        code = mp.close()
        print(f"MAVProxy exit code {code}; output:\n{mp.tail(20)}")
    return tlog


@pytest.fixture(scope="module")
def flown(module_make_stack, tmp_path_factory) -> tuple[Path, Path, str]:
    """The flight, once for the module: (MAVProxy's tlog, the FC's tlog, the stack's
    airframe)."""
    folder = tmp_path_factory.mktemp("sysid-tlog")
    stack = module_make_stack(tlog=folder / "fc.tlog").launch()
    mav_tlog = _fly_sysid(stack, folder)
    assert stack.alive() == {"sim": True, "fc": True}, stack.log_tail()
    stack.close()  # the flight controller closes its own log
    return mav_tlog, folder / "fc.tlog", stack.cfg.airframe


def _read(tlog: Path) -> tuple[FlightRecord, float]:
    """The tlog's flight record and the vehicle time [s] of its first SYSTEMID
    heartbeat."""
    records = list(iter_tlog(tlog))
    times_s, heartbeats = vehicle_streams(records, None).streams["HEARTBEAT"]
    start = [t for t, m in zip(times_s, heartbeats) if m.custom_mode == SYSTEMID_MODE]
    assert start, f"{tlog.name}: no SYSTEMID heartbeat"
    return record_from_messages(records, source=str(tlog)), float(start[0])


def _hover_rows(rec, altitude_m: float, before_s: float) -> np.ndarray:
    """Rows of a steady hover before ``before_s``: armed, within 0.3 m of the altitude,
    climb under 0.2 m/s."""
    return (rec.armed & (np.abs(rec.altitude_m - altitude_m) < 0.3)
            & (np.abs(rec.velocity_ned_m_s[:, 2]) < 0.2) & (rec.time_s < before_s))


def test_a_mavproxy_tlog_at_streamrate_50_holds_the_hovers_imu_and_commands(flown):
    mav_tlog, fc_tlog, airframe = flown
    (rec, rec_sysid_s), (own, own_sysid_s) = _read(mav_tlog), _read(fc_tlog)
    print(f"MAVProxy tlog: {len(rec)} rows over {rec.duration_s:.1f} s at "
          f"{rec.meta['imu_rate_hz']:.1f} Hz ({rec.meta['imu_message']} + "
          f"{rec.meta['output_message']}); FC tlog: {len(own)} rows at "
          f"{own.meta['imu_rate_hz']:.1f} Hz")
    assert rec.meta["imu_message"] == "RAW_IMU" and rec.meta["system_id"] == 1
    assert rec.meta["imu_rate_hz"] == pytest.approx(STREAM_RATE_HZ, rel=0.2)
    assert rec.meta["output_rate_hz"] == pytest.approx(STREAM_RATE_HZ, rel=0.2)

    vehicle = vehicle_config_for(get_airframe(airframe))
    hover_cmd = command_for_relative_thrust(
        vehicle.hover_thrust_n / (len(vehicle.rotors) * vehicle.max_thrust_per_rotor_n),
        vehicle.thrust_model_factor)
    for name, r, sysid_s in (("MAVProxy", rec, rec_sysid_s), ("FC", own, own_sysid_s)):
        hover = _hover_rows(r, TAKEOFF_ALT_M, sysid_s)
        assert hover.sum() > 5 * r.meta["imu_rate_hz"], f"{name}: under 5 s of hover"
        accel = np.median(r.accel_frd_m_s2[hover], axis=0)
        gyro = np.median(r.gyro_frd_rad_s[hover], axis=0)
        command = float(np.mean(r.motor_commands[hover]))
        print(f"{name}: {hover.sum() / r.meta['imu_rate_hz']:.1f} s of hover, specific "
              f"force {accel} m/s^2, rates {gyro} rad/s, mean command {command:.4f} (the "
              f"vehicle's hover command {hover_cmd:.4f})")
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


def _identify(tlog: Path, out: Path, scale: list[str]) -> tuple[int, dict[str, float]]:
    """``quadsitl identify TLOG --airframe report SCALE``: exit status, estimates."""
    code = main(["identify", str(tlog), "--airframe", AIRFRAME, *scale, "--out", str(out)])
    assert code in (EXIT_OK, EXIT_NOT_VALIDATED), f"{tlog.name}: refused (exit {code})"
    assert (code == EXIT_OK) == (out / "airframe.toml").is_file()
    report = json.loads((out / "identification.json").read_text())
    assert (out / "identification.md").is_file()
    assert report["validation"]["passed"] == (code == EXIT_OK)
    return code, {row["parameter"]: row["estimate"] for row in report["estimates"]}


def test_mavproxy_tlog_of_a_sysid_flight_gives_mass_and_thrust_within_5_percent(
        flown, tmp_path):
    mav_tlog, fc_tlog, _ = flown
    thrust_true = _true_thrust_n()
    errors = {}
    for name, tlog in (("MAVProxy", mav_tlog), ("FC", fc_tlog)):
        out_t, out_m = tmp_path / f"{name}-thrust", tmp_path / f"{name}-mass"
        code_t, est_t = _identify(tlog, out_t, ["--mass-kg", f"{MASS_KG:g}"])
        code_m, est_m = _identify(tlog, out_m, ["--rotor-thrust-n", f"{thrust_true:.6g}"])
        thrust, mass = est_t["max_thrust_per_rotor_n"], est_m["mass_kg"]
        errors[name] = (thrust / thrust_true - 1.0, mass / MASS_KG - 1.0, code_t, code_m)
        print(f"{name}: rotor thrust {thrust:.4f} N (truth {thrust_true:.4f}, "
              f"{100 * errors[name][0]:+.2f} %), mass {mass:.4f} kg (truth {MASS_KG:g}, "
              f"{100 * errors[name][1]:+.2f} %); exit {code_t}, {code_m}")
    for name, (thrust_err, mass_err, _, _) in errors.items():
        assert abs(thrust_err) < BOUND, name
        assert abs(mass_err) < BOUND, name
