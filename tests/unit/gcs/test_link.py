"""``VehicleLink`` against a scripted vehicle on loopback: retries, acks, parameters, tlog.

The vehicle is a UDP socket in a thread that sends heartbeats to the link's free
127.0.0.1 port and answers what it receives as each test scripts it; every wait is
bounded and the thread stops at the end of its test.
"""

from __future__ import annotations

import math
import threading
import time

import pytest
from helpers.fake_vehicle import FakeVehicle
from pymavlink.dialects.v20 import common as mavlink

from gcs.commands import UnknownModeError
from gcs.link import CommandError, LinkError, ParamError, VehicleLink
from quadsitl.stack import free_udp_port

M = mavlink
ARM = M.MAV_CMD_COMPONENT_ARM_DISARM


@pytest.fixture
def port():
    return free_udp_port()


def _connect(port: int, **kw) -> VehicleLink:
    return VehicleLink.connect(f"udpin:127.0.0.1:{port}", timeout_s=5.0, **kw)


def _ack(result: int):
    return M.MAVLink_command_ack_message(ARM, result, 0, 0, 255, 190)


def test_connect_finds_the_vehicle_and_sends_gcs_heartbeats(port):
    with FakeVehicle(port, lambda v, m: []) as vehicle, _connect(port) as link:
        assert (link.target_system, link.target_component) == (1, 1)
        assert link.state.mode_name == "ALT_HOLD" and link.state.armed is False
        end = time.monotonic() + 2.5
        while time.monotonic() < end:
            link.poll(0.1)
        beats = vehicle.of_type("HEARTBEAT")
    assert 2 <= len(beats) <= 4  # 1 Hz
    assert (beats[0].type, beats[0].autopilot) == (M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID)
    assert beats[0].get_srcSystem() == 255 and beats[0].get_srcComponent() == 190


def test_no_heartbeat_from_the_wanted_system_is_a_link_error(port):
    with FakeVehicle(port, lambda v, m: []), pytest.raises(
            LinkError, match="no heartbeat from vehicle 7 on .* within 1 s"):
        VehicleLink.connect(f"udpin:127.0.0.1:{port}", target=7, timeout_s=1.0)


@pytest.mark.slow  # seconds of real waiting
def test_unanswered_command_is_resent_with_confirmation_then_times_out(port):
    with FakeVehicle(port, lambda v, m: []) as vehicle, _connect(port) as link:
        start = time.monotonic()
        with pytest.raises(CommandError, match="no answer from vehicle 1 after 4 attempts") as e:
            link.command(ARM, (1, 0, 0, 0, 0, 0, 0), retries=3)
        elapsed = time.monotonic() - start
    sent = vehicle.of_type("COMMAND_LONG")
    assert [m.confirmation for m in sent] == [0, 1, 2, 3]
    assert e.value.outcome.timed_out and 3.5 < elapsed < 6.0


def test_ack_after_a_lost_first_try_is_accepted(port):
    def respond(v, m):
        if m.get_type() == "COMMAND_LONG" and m.confirmation >= 1:
            return [_ack(M.MAV_RESULT_ACCEPTED)]
        return []

    with FakeVehicle(port, respond) as vehicle, _connect(port) as link:
        outcome = link.command(ARM, (1, 0, 0, 0, 0, 0, 0))
    assert outcome.accepted and outcome.attempts == 2
    assert [m.confirmation for m in vehicle.of_type("COMMAND_LONG")] == [0, 1]


@pytest.mark.slow  # seconds of real waiting
def test_in_progress_ack_extends_the_wait_without_resending(port):
    def respond(v, m):
        if m.get_type() != "COMMAND_LONG":
            return []
        threading.Timer(2.5, lambda: v.send(_ack(M.MAV_RESULT_ACCEPTED))).start()
        return [_ack(M.MAV_RESULT_IN_PROGRESS)]

    with FakeVehicle(port, respond) as vehicle, _connect(port) as link:
        outcome = link.command(ARM, (1, 0, 0, 0, 0, 0, 0))
    assert outcome.accepted and outcome.attempts == 1 and outcome.elapsed_s > 2.0
    assert len(vehicle.of_type("COMMAND_LONG")) == 1


def test_refusal_carries_the_result_name_and_the_vehicles_reason(port):
    def respond(v, m):
        if m.get_type() != "COMMAND_LONG":
            return []
        return [_ack(M.MAV_RESULT_DENIED),
                M.MAVLink_statustext_message(M.MAV_SEVERITY_CRITICAL,
                                             b"Arming denied: battery low", 0, 0)]

    with FakeVehicle(port, respond), _connect(port) as link, pytest.raises(CommandError) as e:
        link.arm()
    assert str(e.value) == "COMPONENT_ARM_DISARM: DENIED: Arming denied: battery low"
    assert e.value.outcome.name == "DENIED" and e.value.reason == "Arming denied: battery low"


def test_force_arm_sends_the_magic_number(port):
    def respond(v, m):
        if m.get_type() == "COMMAND_LONG":
            v.armed = True
            return [_ack(M.MAV_RESULT_ACCEPTED)]
        return []

    with FakeVehicle(port, respond) as vehicle, _connect(port) as link:
        link.arm(force=True)
        assert link.state.armed is True  # waited for the armed heartbeat
    sent = vehicle.of_type("COMMAND_LONG")[0]
    assert (sent.command, sent.param1, sent.param2) == (ARM, 1, 21196)


def test_unknown_mode_name_sends_nothing(port):
    with (FakeVehicle(port, lambda v, m: []) as vehicle, _connect(port) as link,
          pytest.raises(UnknownModeError)):
        link.set_mode("HOVER")
    assert vehicle.of_type("COMMAND_LONG") == []


def _param_vehicle(table: dict[str, float], limit: float):
    names = sorted(table)

    def value(name):
        return M.MAVLink_param_value_message(name.encode(), table[name],
                                             M.MAV_PARAM_TYPE_REAL32, len(names),
                                             names.index(name))

    def respond(v, m):
        kind = m.get_type()
        if kind == "PARAM_REQUEST_LIST":
            return [value(n) for n in names]
        if kind == "PARAM_REQUEST_READ":
            name = names[m.param_index] if m.param_index >= 0 else m.param_id
            if name not in table:
                return [M.MAVLink_statustext_message(
                    4, f"Param read: unknown parameter '{name}'".encode(), 0, 0)]
            return [value(name)]
        if kind == "PARAM_SET":
            if abs(m.param_value) > limit:
                return [M.MAVLink_statustext_message(
                    4, f"Param set: {m.param_id}: out of range".encode(), 0, 0),
                        value(m.param_id)]
            table[m.param_id] = m.param_value
            return [value(m.param_id)]
        return []

    return respond


def test_param_set_is_verified_by_the_echo(port):
    table = {"ALT_P": 4.0, "ALT_I": 1.0}
    with FakeVehicle(port, _param_vehicle(table, 100.0)), _connect(port) as link:
        p = link.param_set("alt_p", 4.3)
        assert p.name == "ALT_P" and p.value == pytest.approx(4.3, rel=1e-6)
        assert link.param_get("ALT_P").value == pytest.approx(4.3, rel=1e-6)
        assert set(link.param_list()) == {"ALT_I", "ALT_P"}
        assert set(link.param_list("*_I")) == {"ALT_I"}


def test_param_refusals_carry_the_vehicles_reason(port):
    with FakeVehicle(port, _param_vehicle({"ALT_P": 4.0}, 100.0)), _connect(port) as link:
        with pytest.raises(ParamError, match="ALT_P: out of range"):
            link.param_set("ALT_P", 1e9)
        with pytest.raises(ParamError) as exc:
            link.param_get("NOPE")
        assert str(exc.value) == "unknown parameter NOPE"  # nothing close to suggest


@pytest.mark.parametrize("verb", ["get", "set"])
def test_an_unknown_parameter_is_named_with_the_vehicles_closest_names(port, verb):
    table = {"ALT_P": 4.0, "ALT_I": 1.0, "ATT_P": 0.006, "YAW_D": 0.03}
    with (FakeVehicle(port, _param_vehicle(table, 100.0)), _connect(port) as link,
          pytest.raises(ParamError) as exc):
        link.param_get("ALT_PP") if verb == "get" else link.param_set("ALT_PP", 6)
    assert str(exc.value).startswith("unknown parameter ALT_PP; did you mean ALT_P")
    assert "YAW_D" not in str(exc.value)


def test_tlog_has_what_was_sent_and_received_with_timestamps(port, tmp_path):
    tlog = tmp_path / "s.tlog"
    before_us = time.time() * 1e6
    with FakeVehicle(port, lambda v, m: []), _connect(port, tlog_path=tlog) as link:
        link.send_manual_control(100, -200, 500, 0)
        link.poll(0.5)
    from pymavlink import mavutil

    log = mavutil.mavlink_connection(str(tlog))
    kinds = []
    while (msg := log.recv_match()) is not None:
        kinds.append((msg.get_type(), msg.get_srcSystem()))
        assert before_us / 1e6 - 1 <= msg._timestamp <= time.time() + 1
    assert ("HEARTBEAT", 1) in kinds and ("HEARTBEAT", 255) in kinds
    assert ("MANUAL_CONTROL", 255) in kinds


def test_bad_connect_arguments_are_refused():
    with pytest.raises(ValueError, match="sysid"):
        VehicleLink.connect("udpin:127.0.0.1:1", sysid=0)
    with pytest.raises(ValueError, match="timeout_s"):
        VehicleLink.connect("udpin:127.0.0.1:1", timeout_s=math.nan)


# ------------------------------------------------------------------ which vehicle
def silent(vehicle, msg) -> list:
    """A vehicle that answers nothing."""
    return []


def test_a_ground_station_and_other_components_are_not_taken_for_the_vehicle(port):
    with (FakeVehicle(port, silent, sysid=254, compid=190, mav_type=M.MAV_TYPE_GCS,
                      autopilot=M.MAV_AUTOPILOT_INVALID),
          FakeVehicle(port, silent, compid=154, mav_type=M.MAV_TYPE_GIMBAL,
                      autopilot=M.MAV_AUTOPILOT_INVALID),
          FakeVehicle(port, silent, compid=191, mav_type=M.MAV_TYPE_ONBOARD_CONTROLLER),
          FakeVehicle(port, silent, sysid=3, mav_type=M.MAV_TYPE_GCS),
          FakeVehicle(port, silent, custom_mode=4, delay_s=1.0)):
        start = time.monotonic()
        with _connect(port) as link:
            assert time.monotonic() - start > 0.8  # it waited for the autopilot itself
            assert (link.target_system, link.target_component) == (1, 1)
            assert link.description == "vehicle 1 (QUADROTOR, ARDUPILOTMEGA)"
            link.poll(0.5)
            assert link.state.mode_name == "GUIDED"  # the companion's heartbeat is not it
            assert link.other_vehicles == set()


def test_the_first_vehicle_heard_is_picked_and_target_selects_the_other(port):
    with (FakeVehicle(port, silent, sysid=2, custom_mode=9),
          FakeVehicle(port, silent, custom_mode=0, delay_s=0.5)):
        with _connect(port) as link:
            assert link.target_system == 2
            end = time.monotonic() + 1.5
            while time.monotonic() < end:
                link.poll(0.1)
            assert link.other_vehicles == {1} and link.state.mode_name == "LAND"
        with _connect(port, target=1) as link:
            assert link.target_system == 1 and link.state.mode_name == "STABILIZE"


def test_the_cli_says_which_vehicle_it_picked_when_it_heard_two(port, capsys):
    from gcs.cli import main

    # Vehicle 1 starts 1.5 s after vehicle 2 (heartbeats every 0.3 s), well after the CLI
    # bound its port and heard vehicle 2, and well inside the 3 s of gathering.
    with (FakeVehicle(port, silent, sysid=2), FakeVehicle(port, silent, delay_s=1.5)):
        code = main(["--url", f"udpin:127.0.0.1:{port}", "--timeout", "5", "status",
                     "--wait", "3"])
    out, err = capsys.readouterr()
    assert code == 0 and out.startswith("vehicle 2: ALT_HOLD")
    assert err.strip() == ("quad-gcs: note: talked to vehicle 2 (QUADROTOR, ARDUPILOTMEGA), "
                           "the first heard; also heard vehicle 1 (--sysid selects)")


# ------------------------------------------------------------------ non-blocking commands
def test_a_command_in_flight_does_not_stop_the_stick_stream(port):
    def respond(v, m):  # the first try is lost; the resend is answered after 0.4 s
        if m.get_type() == "COMMAND_LONG" and m.confirmation >= 1:
            threading.Timer(0.4, lambda: v.send(_ack(M.MAV_RESULT_ACCEPTED))).start()
        return []

    with FakeVehicle(port, respond) as vehicle, _connect(port) as link:
        start = time.monotonic()
        pending = link.command_start(ARM, (1, 0, 0, 0, 0, 0, 0), label="arm")
        assert time.monotonic() - start < 0.1 and not pending.done
        with pytest.raises(ValueError, match="arm: still waiting"):
            link.command_start(ARM, (1, 0, 0, 0, 0, 0, 0))  # acks could not be told apart
        while not pending.settled(time.monotonic()) and time.monotonic() - start < 5:
            link.send_manual_control(0, 0, 500, 0)
            link.poll(0.04)
        assert pending.accepted and pending.outcome.attempts == 2
        assert pending.message() == "arm: ACCEPTED"
        time.sleep(0.1)
    sticks = [t for t, m in vehicle.received if m.get_type() == "MANUAL_CONTROL"]
    assert len(sticks) > 20 and max(b - a for a, b in zip(sticks, sticks[1:])) < 0.2
    assert [m.confirmation for m in vehicle.of_type("COMMAND_LONG")] == [0, 1]


def test_a_refused_command_in_flight_reports_the_vehicles_reason(port):
    def respond(v, m):
        if m.get_type() != "COMMAND_LONG":
            return []
        return [_ack(M.MAV_RESULT_TEMPORARILY_REJECTED),
                M.MAVLink_statustext_message(M.MAV_SEVERITY_WARNING, b"Not now", 0, 0)]

    with FakeVehicle(port, respond), _connect(port) as link:
        pending = link.arm_start(True)
        while not pending.settled(time.monotonic()):
            link.poll(0.05)
        assert not pending.accepted
        assert pending.message() == "arm: TEMPORARILY_REJECTED: Not now"
        with pytest.raises(CommandError, match="arm: TEMPORARILY_REJECTED: Not now"):
            pending.result()
