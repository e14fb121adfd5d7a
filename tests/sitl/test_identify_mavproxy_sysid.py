"""Identification from a ground station's tlog of an excitation flight: MAVProxy records
the real-time stack with ``set streamrate 50`` while the vehicle takes off and flies
SYSTEMID (all axes, its record shortened to 40 s by ``SID_T_REC_S``); ``quadsitl
identify`` of that tlog recovers the rotor thrust at full command from the weighed mass,
and the mass from the rotor thrust, within the issue's 5 % of the plant's truth.

At 50 Hz the held-out validation is marginal (the yaw-rate prediction error about 1.5x
its noise floor, the limit): ``identify`` exits 3 and writes the report holding the
estimates and no airframe file, or, validated, exits 0 with the airframe file; either
way the estimates are in the report. The flight controller's own ``--tlog`` of the same
flight is identified the same way (its figures printed; the 5 % holds for it too).

Needs MAVProxy (skipped with the reason without it); the stack runs in real time (the
ground-station streams are paced on the wall clock).
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import pytest
from helpers.mavproxy import MavProxy

from quadsitl.cli import main
from simulator.airframe import get_airframe

pytestmark = pytest.mark.slow
pytest.importorskip("MAVProxy.mavproxy", reason="MAVProxy is not installed (pip install "
                    "--no-deps 'mavproxy==1.8.*' pyserial defusedxml pynmeagps)")

AIRFRAME = "report"
MASS_KG = get_airframe(AIRFRAME).mass_kg
TAKEOFF_ALT_M = 6.0
CLIMB_WALL_S = 8.0  # the climb to the take-off altitude and its settling
RECORD_S = 40  # SID_T_REC_S: the 60 s default shortened (the fit still holds)
STREAM_RATE_HZ = 50
EXIT_OK, EXIT_NOT_VALIDATED = 0, 3
BOUND = 0.05  # the floor for a ground station's tlog


def _true_thrust_n() -> float:
    a = get_airframe(AIRFRAME)
    return a.thrust_coeff_n_s2 * a.rotor_speed_max_rad_s**2


def _fly_sysid(stack, tmp_path: Path) -> Path:
    """Arm, take off and fly SYSTEMID's record with MAVProxy recording; its tlog."""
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
        time.sleep(CLIMB_WALL_S)
        start = mp.send("mode SYSTEMID")
        mp.expect(rf"SYSTEMID: all_axes for {RECORD_S} s", 5.0, start)
        mp.expect(rf"SYSTEMID done \({RECORD_S} s recorded\)", RECORD_S + 15.0, start)
    finally:
        code = mp.close()
        print(f"MAVProxy exit code {code}; output:\n{mp.tail(20)}")
    return tlog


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
        make_stack, tmp_path):
    stack = make_stack(tlog=tmp_path / "fc.tlog").launch()
    mav_tlog = _fly_sysid(stack, tmp_path)
    assert stack.alive() == {"sim": True, "fc": True}, stack.log_tail()
    stack.close()  # the flight controller closes its own log
    thrust_true = _true_thrust_n()
    errors = {}
    for name, tlog in (("MAVProxy", mav_tlog), ("FC", tmp_path / "fc.tlog")):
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
