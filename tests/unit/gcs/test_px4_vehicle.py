"""The ground station against a scripted vehicle whose heartbeat says PX4: PX4's mode
names and numbers (DO_SET_MODE's main and sub-mode), ArduCopter's names as aliases,
``mode --list``, ``status``, ``rtl``, ``goto`` and ``mission start``.

The scripted vehicle decides and reports modes as the flight controller's PX4
personality does (`firmware_py.autopilot_identity`), so a mode name that works here is
one the real vehicle takes and reports back under that name.
"""

from __future__ import annotations

import pytest
from helpers.fake_vehicle import FakeVehicle
from pymavlink.dialects.v20 import common as mavlink

from firmware_py.autopilot_identity import AutopilotIdentity
from gcs.cli import main
from quadsitl.stack import free_udp_port

M = mavlink
ALTCTL, POSCTL, OFFBOARD = 2 << 16, 3 << 16, 6 << 16
AUTO_LOITER, AUTO_MISSION, AUTO_RTL = 4 << 16 | 3 << 24, 4 << 16 | 4 << 24, 4 << 16 | 5 << 24
EXIT_USAGE = 2


@pytest.fixture
def port():
    return free_udp_port()


def _gcs(port: int, *argv: str) -> int:
    return main(["--url", f"udpin:127.0.0.1:{port}", "--timeout", "5", *argv])


class Px4Autopilot:
    """Arming, DO_SET_MODE (PX4's main mode in param2, sub-mode in param3, as the
    flight controller's PX4 personality decodes and reports them), MISSION_START
    unsupported; EXTENDED_SYS_STATE ``landed_state`` with each heartbeat when given."""

    def __init__(self, landed_state: int | None = None,
                 position: tuple[float, float, float, float] | None = None) -> None:
        self.identity = AutopilotIdentity.named("px4")
        self.landed_state = landed_state
        self.position = position  # lat, lon [deg], AMSL and above-home altitude [m]
        self.modes_asked: list[tuple[float, float]] = []

    def _telemetry(self) -> list:
        out = []
        if self.landed_state is not None:
            out.append(M.MAVLink_extended_sys_state_message(0, self.landed_state))
        if self.position is not None:
            lat, lon, amsl, rel = self.position
            out.append(M.MAVLink_global_position_int_message(
                0, round(lat * 1e7), round(lon * 1e7), round(amsl * 1e3), round(rel * 1e3),
                0, 0, 0, 0))
        return out

    def __call__(self, vehicle, msg) -> list:
        if msg.get_type() == "HEARTBEAT":
            return self._telemetry()
        if msg.get_type() == "COMMAND_INT" and msg.command == M.MAV_CMD_DO_REPOSITION:
            return [M.MAVLink_command_ack_message(msg.command, 0, 0, 0, 255, 190)]
        if msg.get_type() != "COMMAND_LONG":
            return []
        result = M.MAV_RESULT_ACCEPTED
        if msg.command == M.MAV_CMD_COMPONENT_ARM_DISARM:
            vehicle.armed = msg.param1 == 1
        elif msg.command == M.MAV_CMD_DO_SET_MODE:
            self.modes_asked.append((msg.param2, msg.param3))
            mode = self.identity.decode_mode(int(msg.param2), int(msg.param3))
            if mode is None:
                result = M.MAV_RESULT_UNSUPPORTED
            else:
                self.identity.mode_requested(int(msg.param2), int(msg.param3))
                vehicle.custom_mode = self.identity.custom_mode(mode)
        else:
            result = M.MAV_RESULT_UNSUPPORTED
        extra = [vehicle._heartbeat()] if result == M.MAV_RESULT_ACCEPTED else []
        return [M.MAVLink_command_ack_message(msg.command, result, 0, 0, 255, 190), *extra]


def _px4(port: int, script: Px4Autopilot, custom_mode: int = ALTCTL) -> FakeVehicle:
    return FakeVehicle(port, script, custom_mode, autopilot=M.MAV_AUTOPILOT_PX4)


@pytest.mark.parametrize("name, asked, shown", [
    ("ALTCTL", (2, 0), "ALTCTL"), ("rtl", (4, 5), "RTL"), ("POSCTL", (3, 0), "POSCTL"),
    ("MISSION", (4, 4), "MISSION"), ("OFFBOARD", (6, 0), "OFFBOARD"),
    ("LOITER", (4, 3), "LOITER"),  # PX4's LOITER: AUTO.LOITER (Hold)
    ("ALT_HOLD", (2, 0), "ALTCTL"), ("POSHOLD", (3, 0), "POSCTL"), ("AUTO", (4, 4), "MISSION"),
    ("GUIDED", (4, 3), "LOITER"), ("STABILIZE", (7, 0), "STABILIZED")])
def test_mode_sends_px4s_main_and_sub_mode_and_shows_px4s_name(port, capsys, name, asked,
                                                                shown):
    script = Px4Autopilot()
    start = POSCTL if shown == "ALTCTL" else ALTCTL
    with _px4(port, script, start):
        assert _gcs(port, "mode", name) == 0
    assert script.modes_asked == [asked]
    assert capsys.readouterr().out == f"Mode {shown}\n"


def test_rtl_on_a_px4_vehicle_is_never_arducopters_6_which_is_offboard(port, capsys):
    script = Px4Autopilot()
    with _px4(port, script) as vehicle:
        vehicle.armed = True
        assert _gcs(port, "rtl") == 0
        assert vehicle.custom_mode == AUTO_RTL
    assert script.modes_asked == [(4, 5)]
    assert capsys.readouterr().out == "Returning to launch (mode RTL)\n"


def test_a_mode_the_px4_vehicle_lacks_is_refused_before_sending(port, capsys):
    script = Px4Autopilot()
    with _px4(port, script):
        assert _gcs(port, "mode", "ACRO") == EXIT_USAGE
    assert script.modes_asked == []
    err = capsys.readouterr().err
    assert "unknown mode 'ACRO' (this vehicle flies: STABILIZED, ALTCTL," in err


def test_mode_list_shows_what_the_vehicle_offers_by_its_autopilot(port, capsys):
    with _px4(port, Px4Autopilot()):
        assert _gcs(port, "mode", "--list") == 0
    px4 = capsys.readouterr().out.splitlines()
    assert px4 == ["STABILIZED  (also STABILIZE)", "ALTCTL  (also ALT_HOLD)  (current)",
                   "POSCTL  (also POSHOLD)", "LOITER  (also GUIDED)", "MISSION  (also AUTO)",
                   "RTL", "LAND", "OFFBOARD"]
    with FakeVehicle(port, lambda v, m: []):  # ArduPilot, ALT_HOLD
        assert _gcs(port, "mode", "--list") == 0
    ardu = capsys.readouterr().out.splitlines()
    assert ardu == ["STABILIZE", "ALT_HOLD  (current)", "GUIDED", "LAND", "AUTO", "LOITER",
                    "RTL", "POSHOLD", "AUTOTUNE", "SYSTEMID"]


def test_status_names_the_px4_mode_the_heartbeat_carries(port, capsys):
    with _px4(port, Px4Autopilot(), OFFBOARD):
        assert _gcs(port, "status") == 0
    out = capsys.readouterr().out
    assert out.startswith("vehicle 1: OFFBOARD ")


def test_goto_switches_a_px4_vehicle_to_hold_and_sends_the_set_point(port, capsys):
    script = Px4Autopilot(landed_state=2)  # in the air
    with _px4(port, script, POSCTL) as vehicle:
        vehicle.armed = True
        assert _gcs(port, "goto", "--north", "5", "--east", "-3", "--alt", "8") == 0
        targets = vehicle.of_type("SET_POSITION_TARGET_LOCAL_NED")
    assert script.modes_asked == [(4, 3)]  # GUIDED: AUTO.LOITER, which takes set-points
    assert capsys.readouterr().out.splitlines()[0] == "Mode LOITER"
    assert targets and (targets[0].x, targets[0].y, targets[0].z) == (5.0, -3.0, -8.0)


@pytest.mark.parametrize("start", [AUTO_LOITER, OFFBOARD])
def test_goto_keeps_a_px4_vehicle_in_hold_or_offboard(port, capsys, start):
    script = Px4Autopilot(landed_state=2)
    with _px4(port, script, start) as vehicle:
        vehicle.armed = True
        assert _gcs(port, "goto", "--north", "1", "--east", "0", "--alt", "5") == 0
    assert script.modes_asked == []  # GUIDED already, in either PX4 form


def test_mission_start_on_a_px4_vehicle_arms_and_asks_for_auto_mission(port, capsys):
    script = Px4Autopilot()
    with _px4(port, script) as vehicle:
        assert _gcs(port, "mission", "start") == 0
        assert vehicle.armed and vehicle.custom_mode == AUTO_MISSION
    out = capsys.readouterr().out.splitlines()
    assert out[0] == "Armed (mode ALTCTL)"  # ALTCTL is ALT_HOLD: armed as it is
    assert out[1] == "Mission started (mode AUTO; mode MISSION)"
    assert script.modes_asked == [(4, 4)]


def test_a_global_goto_asks_a_px4_vehicle_with_do_reposition_at_its_amsl_altitude(port, capsys):
    script = Px4Autopilot(landed_state=2, position=(47.3977, 8.5456, 493.0, 5.0))
    with _px4(port, script, AUTO_LOITER) as vehicle:
        vehicle.armed = True
        assert _gcs(port, "goto", "47.3980", "8.5460", "20") == 0
        (cmd,) = vehicle.of_type("COMMAND_INT")
        assert vehicle.of_type("MISSION_ITEM_INT") == []  # ArduPilot's guided go-to is not
    assert (cmd.command, cmd.frame, cmd.x, cmd.y) == (
        M.MAV_CMD_DO_REPOSITION, M.MAV_FRAME_GLOBAL_INT, 473980000, 85460000)
    assert cmd.z == pytest.approx(508.0)  # 20 m above home, home at 493 - 5 m AMSL
    assert (cmd.param1, cmd.param2) == (-1, 1)  # default speed, may change mode
    assert capsys.readouterr().out == "Going to 47.3980000 8.5460000 at 20 m above home\n"


def test_a_global_goto_to_a_px4_vehicle_without_a_global_position_is_refused(port, capsys):
    script = Px4Autopilot(landed_state=2)
    with _px4(port, script, AUTO_LOITER) as vehicle:
        vehicle.armed = True
        assert _gcs(port, "goto", "47.3980", "8.5460", "20") == 1
        assert vehicle.of_type("COMMAND_INT") == []
    assert "home's altitude is unknown" in capsys.readouterr().err
