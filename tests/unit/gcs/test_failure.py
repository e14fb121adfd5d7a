"""``quad-gcs failure`` and ``quad-gcs fly`` fault events against a fake vehicle."""

from __future__ import annotations

import threading

import pytest
from helpers.fake_vehicle import FakeVehicle
from pymavlink.dialects.v20 import common as mavlink

from gcs.cli import main
from gcs.failures import FailureSpecError, failure_params
from quadsitl.stack import free_udp_port

M = mavlink
INJECT = 420


@pytest.fixture
def port():
    return free_udp_port()


def _text(severity: int, text: str):
    return M.MAVLink_statustext_message(severity, text.encode(), 0, 0)


def _ack(result: int):
    return M.MAVLink_command_ack_message(INJECT, result, 0, 0, 255, 190)


def _failure_vehicle(result: int, *texts):
    """Acks MAV_CMD_INJECT_FAILURE with ``result``, then sends ``texts`` (severity, text)."""
    def respond(v, m):
        if m.get_type() == "COMMAND_LONG" and m.command == INJECT:
            return [_ack(result)] + [_text(s, t) for s, t in texts]
        return []
    return respond


def _run(port: int, *argv: str) -> int:
    return main(["--url", f"udpin:127.0.0.1:{port}", "--timeout", "5", *argv])


@pytest.mark.parametrize("unit, ftype, instance, params", [
    ("motor", "off", 1, (101, 1, 1)), ("gps", "off", 0, (4, 1, 0)),
    ("baro", "ok", 0, (3, 0, 0)), ("gyro", "garbage", 1, (0, 3, 1)),
    ("accel", "stuck", 0, (1, 2, 0)), ("mag", "wrong", 0, (2, 4, 0)),
    ("battery", "wrong", 0, (100, 4, 0)), ("motor", "intermittent", 4, (101, 7, 4)),
])
def test_names_map_to_the_mavlink_failure_unit_and_type_numbers(unit, ftype, instance, params):
    assert failure_params(unit, ftype, instance) == (*map(float, params), 0.0, 0.0, 0.0, 0.0)


@pytest.mark.parametrize("args, match", [
    (("rotor", "off", 0), "unknown failure unit 'rotor'"),
    (("motor", "broken", 0), "unknown failure type 'broken'"),
    (("motor", "off", -1), "instance"), (("motor", "off", 256), "instance"),
])
def test_bad_names_and_instances_are_refused_saying_what_is_allowed(args, match):
    with pytest.raises(FailureSpecError, match=match):
        failure_params(*args)


def test_an_injected_failure_prints_what_the_simulator_did(port, capsys):
    respond = _failure_vehicle(0, (6, "Fault injected: motor index=0 efficiency=0.0"))
    with FakeVehicle(port, respond) as vehicle:
        code = _run(port, "failure", "motor", "off", "--instance", "1")
        (cmd,) = [m for m in vehicle.of_type("COMMAND_LONG") if m.command == INJECT]
    out = capsys.readouterr().out
    assert code == 0
    assert out.strip() == ("failure motor off (instance 1): Fault injected: motor index=0 "
                           "efficiency=0.0")
    assert (cmd.param1, cmd.param2, cmd.param3) == (101, 1, 1)
    assert (cmd.target_system, cmd.target_component) == (1, 1)


def test_a_vehicle_that_injects_without_a_text_is_reported_accepted(port, capsys):
    with FakeVehicle(port, _failure_vehicle(0)):
        code = _run(port, "failure", "gps", "off")
    assert code == 0
    assert capsys.readouterr().out.strip() == "failure gps off (all): ACCEPTED"


def test_disabled_injection_exits_1_with_the_reason_and_how_to_enable_it(port, capsys):
    respond = _failure_vehicle(2, (4, "failure injection disabled (SYS_FAILURE_EN)"))
    with FakeVehicle(port, respond):
        code = _run(port, "failure", "motor", "off", "-i", "1")
    err = capsys.readouterr().err.strip()
    assert code == 1 and len(err.splitlines()) == 1
    assert err == ("quad-gcs: failure motor off (instance 1): DENIED: failure injection "
                   "disabled (SYS_FAILURE_EN); enable it with 'quad-gcs param set "
                   "SYS_FAILURE_EN 1'")


def test_a_failure_the_simulator_refuses_after_the_ack_exits_1(port, capsys):
    respond = _failure_vehicle(0, (4, "Fault refused: this plant has no battery model"))
    with FakeVehicle(port, respond):
        code = _run(port, "failure", "battery", "wrong")
    err = capsys.readouterr().err.strip()
    assert code == 1
    assert err == ("quad-gcs: failure battery wrong (all): Fault refused: this plant has no "
                   "battery model")


def test_an_unsupported_failure_names_the_vehicles_reason(port, capsys):
    respond = _failure_vehicle(3, (4, "Fault refused: motor failure SLOW is not simulated"),
                               (4, "Failure injection unit 101 type 5 instance 1: "
                                   "UNSUPPORTED"))
    with FakeVehicle(port, respond):
        code = _run(port, "failure", "motor", "slow", "-i", "1")
    err = capsys.readouterr().err.strip()
    assert code == 1
    assert err.endswith("UNSUPPORTED: Fault refused: motor failure SLOW is not simulated")


@pytest.mark.parametrize("argv", [("failure", "rotor", "off"), ("failure", "motor", "of"),
                                  ("failure", "motor", "off", "-i", "x"), ("failure", "motor")])
def test_bad_failure_usage_exits_2_before_connecting(argv, capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--url", "udpin:127.0.0.1:1", "--timeout", "0.1", *argv])
    assert exc.value.code == 2
    assert "failure" in capsys.readouterr().err


FAULT_SCENARIO = """
name = "fault-test"
duration_s = 2.0
input = "setpoint"
[channels.altitude]
points = [[0.0, 2.0]]
[[events]]
t_s = 0.0
action = "arm"
[[events]]
t_s = 1.0
action = "fault"
fault = { kind = "motor", index = 0 }
"""


def _fly_vehicle(enabled: float | None):
    """Ready (SYS_STATUS without the pre-arm bit), SYS_FAILURE_EN = ``enabled`` (None:
    no such parameter), everything else refused."""
    def respond(v, m):
        kind = m.get_type()
        out = [M.MAVLink_sys_status_message(0, 0, 0, 0, 12000, 0, 100, 0, 0, 0, 0, 0, 0)]
        if kind == "PARAM_REQUEST_READ":
            if enabled is None:
                out.append(_text(4, f"Param read: unknown parameter '{m.param_id}'"))
            else:
                out.append(M.MAVLink_param_value_message(
                    b"SYS_FAILURE_EN", enabled, M.MAV_PARAM_TYPE_INT32, 1, 0))
        elif kind == "COMMAND_LONG":
            out.append(M.MAVLink_command_ack_message(m.command, 2, 0, 0, 255, 190))
        return out
    return respond


def test_fly_with_faults_stops_before_take_off_when_injection_is_disabled(port, tmp_path,
                                                                         capsys):
    scenario = tmp_path / "fault-test.toml"
    scenario.write_text(FAULT_SCENARIO)
    with FakeVehicle(port, _fly_vehicle(0.0)) as vehicle:
        code = _run(port, "fly", str(scenario), "--out", str(tmp_path / "run"),
                    "--ready-timeout", "5")
        commands = [m.command for m in vehicle.of_type("COMMAND_LONG")]
        reads = [m.param_id for m in vehicle.of_type("PARAM_REQUEST_READ")]
    err = capsys.readouterr().err
    assert code == 1
    assert "SYS_FAILURE_EN is 0" in err and "quad-gcs param set SYS_FAILURE_EN 1" in err
    assert reads and set(reads) == {"SYS_FAILURE_EN"}
    assert commands == []  # no mode change, no arming, no take-off


def test_fly_without_fault_events_does_not_ask_for_the_parameter(port, tmp_path):
    scenario = tmp_path / "plain.toml"
    scenario.write_text(FAULT_SCENARIO.split("[[events]]\nt_s = 1.0")[0])
    with FakeVehicle(port, _fly_vehicle(0.0)) as vehicle:
        code = _run(port, "fly", str(scenario), "--out", str(tmp_path / "run"),
                    "--ready-timeout", "5")
        reads = vehicle.of_type("PARAM_REQUEST_READ")
    assert code == 1  # the fake refuses to arm
    assert reads == []


# ------------------------------------------------------------------ IN_PROGRESS, then final
def _progress_vehicle(final: int | None, *texts):
    """Acks MAV_CMD_INJECT_FAILURE IN_PROGRESS; then, 1.5 s later (past a resend), sends
    ``texts`` and the final ack ``final`` (None: never), as this flight controller does."""
    def respond(v, m):
        if m.get_type() != "COMMAND_LONG" or m.command != INJECT:
            return []
        if final is not None:
            replies = [_text(s, t) for s, t in texts] + [_ack(final)]
            threading.Timer(1.5, lambda: [v.send(r) for r in replies]).start()
        return [M.MAVLink_command_ack_message(INJECT, M.MAV_RESULT_IN_PROGRESS, 0, 0, 255,
                                              190)]
    return respond


def test_the_final_ack_after_in_progress_is_the_result_and_nothing_is_resent(port, capsys):
    respond = _progress_vehicle(0, (6, "Fault injected: motor index=0 efficiency=0.0"))
    with FakeVehicle(port, respond) as vehicle:
        code = _run(port, "failure", "motor", "off", "--instance", "1")
        sent = [m for m in vehicle.of_type("COMMAND_LONG") if m.command == INJECT]
    assert code == 0
    assert capsys.readouterr().out.strip() == ("failure motor off (instance 1): Fault "
                                               "injected: motor index=0 efficiency=0.0")
    assert len(sent) == 1  # IN_PROGRESS stops the resending


@pytest.mark.parametrize("final, text, tail", [
    (M.MAV_RESULT_UNSUPPORTED, "Fault refused: motor failure SLOW is not simulated",
     "UNSUPPORTED: Fault refused: motor failure SLOW is not simulated"),
    (M.MAV_RESULT_DENIED, "Fault refused: this plant has no battery model",
     "DENIED: Fault refused: this plant has no battery model"),
    (M.MAV_RESULT_FAILED, "Fault injection failed: simulator silent for 1 s",
     "FAILED: Fault injection failed: simulator silent for 1 s"),
])
def test_a_final_refusal_after_in_progress_exits_1_with_the_reason(port, capsys, final, text,
                                                                   tail):
    with FakeVehicle(port, _progress_vehicle(final, (4, text))):
        code = _run(port, "failure", "motor", "slow", "-i", "1")
    err = capsys.readouterr().err.strip()
    assert code == 1 and len(err.splitlines()) == 1
    assert err == f"quad-gcs: failure motor slow (instance 1): {tail}"


def _refusals_of_one_fault_event(port: int, answer) -> list[str]:
    """``quad-gcs fly``'s bookkeeping of one fault event (`gcs.fly.Flight`) against a
    vehicle that answers as ``answer(vehicle)`` says once the command has come."""
    import io
    import time

    from gcs.fly import Flight, Progress
    from gcs.link import VehicleLink
    from gcs.scenario_timing import EventStep, TimingParams
    from quadbase.scenario import parse_scenario

    def respond(v, m):
        if m.get_type() == "COMMAND_LONG" and m.command == INJECT:
            threading.Thread(target=answer, args=(v,), daemon=True).start()
        return []

    with FakeVehicle(port, respond):
        link = VehicleLink.connect(f"udpin:127.0.0.1:{port}", timeout_s=5.0)
        try:
            flight = Flight(link, parse_scenario(FAULT_SCENARIO), TimingParams(),
                            Progress(io.StringIO()))
            flight.queue.append(EventStep(1.0, "fault", note="motor 0 out",
                                          params=failure_params("motor", "off", 1)))
            end = time.monotonic() + 8.0
            flight.handle([], 1.0)
            while (flight.pending is not None or flight.queue) and time.monotonic() < end:
                flight.handle(link.poll(0.05), 1.0)
            flight.handle(link.poll(0.5), 1.0)  # texts that come after the final answer
        finally:
            link.close()
    assert flight.pending is None
    return flight.fault_refusals


def _in_progress_then_refused(v):
    import time

    v.send(M.MAVLink_command_ack_message(INJECT, M.MAV_RESULT_IN_PROGRESS, 0, 0, 255, 190))
    time.sleep(0.3)
    v.send(_text(4, "Fault refused: motor failure OFF is not simulated"))
    time.sleep(0.3)  # the final ack in a later poll than its text
    v.send(_ack(M.MAV_RESULT_UNSUPPORTED))


def _refused_at_once(v):
    v.send(_ack(M.MAV_RESULT_UNSUPPORTED))
    v.send(_text(4, "Fault refused: motor failure OFF is not simulated"))


def _accepted_then_refused(v):  # a vehicle without IN_PROGRESS
    import time

    v.send(_ack(M.MAV_RESULT_ACCEPTED))
    time.sleep(0.2)
    v.send(_text(4, "Fault refused: motor failure OFF is not simulated"))


@pytest.mark.parametrize("answer", [_in_progress_then_refused, _refused_at_once,
                                    _accepted_then_refused])
def test_fly_counts_a_refused_fault_event_once_however_the_vehicle_says_it(port, answer):
    refusals = _refusals_of_one_fault_event(port, answer)
    assert len(refusals) == 1, refusals
    assert "Fault refused: motor failure OFF is not simulated" in refusals[0]
