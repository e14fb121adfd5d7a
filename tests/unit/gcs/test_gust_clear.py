"""``quad-gcs gust`` and ``quad-gcs failure clear``: the fault extension MAV_CMD_USER_1
(31010) against a fake vehicle that answers as this flight controller does."""

from __future__ import annotations

import threading

import pytest
from helpers.fake_vehicle import FakeVehicle
from pymavlink.dialects.v20 import common as mavlink

from gcs.cli import main
from gcs.failures import FailureSpecError, clear_command, gust_command, gust_from_ned
from quadbase.fault_wire import fault_from_extension
from quadbase.faults import ClearFaults, WindGust
from quadsitl.stack import free_udp_port

M = mavlink
USER_1 = M.MAV_CMD_USER_1


@pytest.fixture
def port():
    return free_udp_port()


def _run(port: int, *argv: str) -> int:
    return main(["--url", f"udpin:127.0.0.1:{port}", "--timeout", "5", *argv])


def _ack(result: int):
    return M.MAVLink_command_ack_message(USER_1, result, 0, 0, 255, 190)


def _vehicle(final: int, text: str, in_progress: bool = True):
    """Answers MAV_CMD_USER_1 IN_PROGRESS, then after 0.3 s ``text`` and the ack
    ``final`` (as this flight controller forwards it to its plant); with ``in_progress``
    False, ``final`` and ``text`` at once (a refusal)."""
    def respond(v, m):
        if m.get_type() != "COMMAND_LONG" or m.command != USER_1:
            return []
        replies = [M.MAVLink_statustext_message(6 if final == 0 else 4, text.encode(), 0, 0),
                   _ack(final)]
        if not in_progress:
            return replies[::-1]
        threading.Timer(0.3, lambda: [v.send(r) for r in replies]).start()
        return [_ack(M.MAV_RESULT_IN_PROGRESS)]
    return respond


def _sent(vehicle) -> list[tuple[float, ...]]:
    return [(m.param1, m.param2, m.param3, m.param4, m.param5, m.param6, m.param7)
            for m in vehicle.of_type("COMMAND_LONG") if m.command == USER_1]


GUST_TEXT = "Fault injected: gust amplitude_m_s=8.0"  # one STATUSTEXT (50 bytes)


@pytest.mark.parametrize("argv", [
    ("gust", "--speed", "8", "--from", "270", "--duration", "4"),
    ("gust", "--north", "0", "--east", "8", "--duration", "4"),  # air moving east
])
def test_a_gust_is_in_progress_then_accepted_and_prints_what_the_plant_did(port, capsys,
                                                                          argv):
    with FakeVehicle(port, _vehicle(M.MAV_RESULT_ACCEPTED, GUST_TEXT)) as vehicle:
        code = _run(port, *argv)
        sent = _sent(vehicle)
    assert code == 0
    assert capsys.readouterr().out.strip() == f"gust 8 m/s from 270 deg, 4 s (1-cos): {GUST_TEXT}"
    assert sent == [pytest.approx((1, 8, 270, 4, 0, 0, 0))]  # once: IN_PROGRESS came
    assert fault_from_extension(sent[0]) == WindGust(8.0, 270.0, 4.0)


@pytest.mark.parametrize("argv, fault", [
    (("failure", "clear"), ClearFaults("all")),
    (("failure", "clear", "gust"), ClearFaults("gust")),
    (("failure", "CLEAR", "Motor", "-i", "2"), ClearFaults("motor", 1)),
])
def test_failure_clear_sends_the_extensions_clear(port, capsys, argv, fault):
    text = f"Fault injected: clear target={fault.target} index={fault.index}"
    with FakeVehicle(port, _vehicle(M.MAV_RESULT_ACCEPTED, text)) as vehicle:
        code = _run(port, *argv)
        sent = _sent(vehicle)
    assert code == 0
    assert capsys.readouterr().out.strip().endswith(f": {text}")
    assert len(sent) == 1 and fault_from_extension(sent[0]) == fault


def test_a_vehicle_with_injection_disabled_refuses_and_the_hint_says_how(port, capsys):
    respond = _vehicle(M.MAV_RESULT_DENIED, "failure injection disabled (SYS_FAILURE_EN)",
                       in_progress=False)
    with FakeVehicle(port, respond):
        code = _run(port, "gust", "--speed", "8", "--from", "270")
    err = capsys.readouterr().err.strip()
    assert code == 1 and len(err.splitlines()) == 1
    assert err == ("quad-gcs: gust 8 m/s from 270 deg, 2 s (1-cos): DENIED: failure "
                   "injection disabled (SYS_FAILURE_EN); enable it with 'quad-gcs param set "
                   "SYS_FAILURE_EN 1'")


def test_a_clear_the_plant_refuses_after_in_progress_exits_1(port, capsys):
    text = "Fault refused: clear motor 6: 4 motors"
    with FakeVehicle(port, _vehicle(M.MAV_RESULT_UNSUPPORTED, text)):
        code = _run(port, "failure", "clear", "motor", "-i", "6")
    assert code == 1
    assert capsys.readouterr().err.strip() == (
        f"quad-gcs: failure clear motor (instance 6): UNSUPPORTED: {text}")


@pytest.mark.parametrize("argv, words", [
    (("gust",), "say how strong"),
    (("gust", "--speed", "3"), "--speed and --from go together"),
    (("gust", "--speed", "3", "--from", "0", "--east", "1"), "not both"),
])
def test_a_gust_without_a_clear_velocity_exits_2_before_connecting(capsys, argv, words):
    code = main(["--url", "udpin:127.0.0.1:1", "--timeout", "0.1", *argv])
    err = capsys.readouterr().err
    assert code == 2 and words in err and "no vehicle" not in err


@pytest.mark.parametrize("argv, words", [
    (("failure", "clear", "rotor"), "unknown clear target 'rotor'"),
    (("failure", "clear", "baro", "-i", "1"), "only picks a motor"),
    (("failure", "motor"), "a TYPE is needed"),
    (("failure", "motor", "all"), "unknown failure type 'all'"),
    (("gust", "--speed", "-1", "--from", "0"), "argument --speed"),
    (("gust", "--north", "nan"), "argument --north"),
    (("gust", "--north", "1", "--duration", "0"), "argument --duration"),
    (("gust", "--north", "1", "--shape", "square"), "invalid choice"),
])
def test_bad_fault_arguments_are_usage_errors(capsys, argv, words):
    with pytest.raises(SystemExit) as exc:
        main(["--url", "udpin:127.0.0.1:1", "--timeout", "0.1", *argv])
    assert exc.value.code == 2
    assert words in capsys.readouterr().err


@pytest.mark.parametrize("north, east, speed, from_deg", [
    (0.0, 8.0, 8.0, 270.0),  # moving east: from the west
    (3.0, 0.0, 3.0, 180.0),  # moving north: from the south
    (-3.0, -3.0, 18.0 ** 0.5, 45.0),  # moving south-west: from the north-east
    (0.0, 0.0, 0.0, 0.0),
])
def test_an_air_velocity_is_a_speed_and_the_direction_it_comes_from(north, east, speed,
                                                                   from_deg):
    assert gust_from_ned(north, east) == pytest.approx((speed, from_deg))
    if speed:  # and the plant's gust blows that way
        gust = WindGust(speed, gust_from_ned(north, east)[1], 1.0)
        assert gust.velocity_ned_m_s == pytest.approx((north, east, 0.0), abs=1e-12)


def test_the_commands_carry_the_extensions_layout_and_refuse_bad_values():
    g = gust_command(3.5, 45.0, 1.5, down_m_s=-1.0, shape="step")
    assert (g.command, g.params) == (31010, (1.0, 3.5, 45.0, 1.5, -1.0, 1.0, 0.0))
    assert clear_command("all").params == (2.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    for bad in (lambda: gust_command(-1.0, 0.0, 1.0), lambda: gust_command(1.0, 0.0, 0.0),
                lambda: gust_command(1.0, float("nan"), 1.0),
                lambda: gust_command(1.0, 0.0, 1.0, shape="square"),
                lambda: clear_command("motor", 256)):
        with pytest.raises(FailureSpecError):
            bad()
