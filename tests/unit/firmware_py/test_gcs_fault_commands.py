"""Fault commands of firmware_py.gcs_commands: MAV_CMD_INJECT_FAILURE (420) and the
project's extension (MAV_CMD_USER_1, 31010) answered IN_PROGRESS, then finally, to
whoever sent them.

A ground station (pymavlink) talks to a `GcsLink` whose ``send`` callback collects what
goes out later (the final answers do not return from ``handle``); the shell's hook is
a test double that records the commands and answers when the test says.
"""

from __future__ import annotations

import math

import pytest
from helpers.gcs_station import QGC, Clock, Gcs, of_type
from pymavlink.dialects.v20 import common as mavlink

from firmware_py.gcs_link import GcsLink
from firmware_py.loop import FlightController
from quadbase.mav_commands import FAULT_EXTENSION_CMD, MAV_CMD_INJECT_FAILURE
from quadsitl.runner import vehicle_config_for
from simulator.airframe import PRESETS

M = mavlink
INJECT = MAV_CMD_INJECT_FAILURE
MOTOR_OFF = (M.FAILURE_UNIT_SYSTEM_MOTOR, M.FAILURE_TYPE_OFF, 1)
OTHER_GCS = ("127.0.0.1", 45001)


class Injector:
    """The shell's hook: records each call; answers ``at_once`` (a final result) or
    IN_PROGRESS, keeping ``done`` for the test to call."""

    def __init__(self, at_once: tuple[int, str] | None = None) -> None:
        self.at_once = at_once
        self.calls: list[tuple[int, tuple[float, ...]]] = []
        self.pending: list = []

    def __call__(self, command, params, done):
        self.calls.append((command, params))
        if self.at_once is not None:
            return self.at_once
        self.pending.append(done)
        return M.MAV_RESULT_IN_PROGRESS, ""


class Wire:
    """What the link sent through its ``send`` callback, decoded per address."""

    def __init__(self) -> None:
        self.sent: list[tuple[bytes, tuple[str, int]]] = []
        self.rx = mavlink.MAVLink(None)

    def __call__(self, data, address) -> None:
        self.sent.append((bytes(data), address))

    def take(self) -> list:
        """(message, address) of everything sent since the last take."""
        pairs = [(m, to) for data, to in self.sent for m in self.rx.parse_buffer(data) or []]
        self.sent.clear()
        return pairs


def at(pairs, address) -> list:
    """The messages of ``pairs`` sent to ``address``."""
    return [m for m, to in pairs if to == address]


@pytest.fixture
def clock():
    return Clock()


@pytest.fixture
def wire():
    return Wire()


@pytest.fixture
def link(clock, wire):
    link = GcsLink(FlightController(vehicle_config_for(PRESETS["report"])), clock=clock,
                   send=wire)
    assert link.params.set("SYS_FAILURE_EN", 1)[0]
    return link


@pytest.fixture
def injector(link):
    hook = Injector()
    link.failure_injector = hook
    return hook


@pytest.fixture
def gcs(link):
    return Gcs(link)


def acks(msgs):
    return [(m.command, m.result) for m in of_type(msgs, "COMMAND_ACK")]


def texts(msgs):
    return [m.text for m in of_type(msgs, "STATUSTEXT")]


def test_disabled_failure_injection_is_denied_at_once_and_never_reaches_the_plant(
        link, injector, gcs, wire):
    link.params.set("SYS_FAILURE_EN", 0)
    out = gcs.command(INJECT, *MOTOR_OFF)
    assert acks(out) == [(INJECT, M.MAV_RESULT_DENIED)]
    assert "failure injection disabled (SYS_FAILURE_EN)" in texts(out)
    assert injector.calls == [] and injector.pending == []
    wire.take()
    link.periodic()
    assert acks([m for m, _ in wire.take()]) == []  # no second answer


def test_a_forwarded_injection_is_in_progress_at_once_then_acked_with_the_plants_result(
        link, injector, gcs, wire):
    (ack,) = of_type(gcs.command(INJECT, *MOTOR_OFF, 4.0), "COMMAND_ACK")
    assert (ack.command, ack.result, ack.progress) == (INJECT, M.MAV_RESULT_IN_PROGRESS, 0)
    assert (ack.target_system, ack.target_component) == (255, 190)
    assert injector.calls == [(INJECT, (101.0, 1.0, 1.0, 4.0, 0.0, 0.0, 0.0))]
    wire.take()
    injector.pending[0](M.MAV_RESULT_ACCEPTED, "Fault injected: motor index=0 efficiency=0.0")
    to_gcs = at(wire.take(), gcs.address)
    assert [m.get_type() for m in to_gcs] == ["STATUSTEXT", "COMMAND_ACK"]  # why, then what
    assert texts(to_gcs) == ["Fault injected: motor index=0 efficiency=0.0"]
    assert of_type(to_gcs, "STATUSTEXT")[0].severity == M.MAV_SEVERITY_INFO
    final = of_type(to_gcs, "COMMAND_ACK")[0]
    assert (final.command, final.result) == (INJECT, M.MAV_RESULT_ACCEPTED)
    assert (final.target_system, final.target_component) == (255, 190)


def test_the_final_answer_goes_only_to_the_ground_station_that_asked(link, injector, wire):
    first, second = Gcs(link), Gcs(link, address=OTHER_GCS, sysid=254, compid=191)
    first.command(INJECT, *MOTOR_OFF)
    second.command(INJECT, M.FAILURE_UNIT_SENSOR_GPS, M.FAILURE_TYPE_OFF)
    wire.take()
    injector.pending[1](M.MAV_RESULT_UNSUPPORTED, "Fault refused: no GPS here")
    injector.pending[0](M.MAV_RESULT_ACCEPTED, "Fault injected: motor index=0 efficiency=0.0")
    sent = wire.take()
    to_first = of_type(at(sent, first.address), "COMMAND_ACK")
    to_second = of_type(at(sent, OTHER_GCS), "COMMAND_ACK")
    assert [(m.result, m.target_system, m.target_component) for m in to_first] == [
        (M.MAV_RESULT_ACCEPTED, 255, 190)]
    assert [(m.result, m.target_system, m.target_component) for m in to_second] == [
        (M.MAV_RESULT_UNSUPPORTED, 254, 191)]


def test_the_plants_refusal_is_the_final_result_with_its_reason_for_everyone(
        link, injector, gcs, wire):
    gcs.command(INJECT, M.FAILURE_UNIT_SYSTEM_BATTERY, M.FAILURE_TYPE_WRONG)
    wire.take()
    injector.pending[0](M.MAV_RESULT_DENIED, "Fault refused: this plant has no battery model")
    sent = wire.take()
    to_qgc = at(sent, QGC)  # another ground station hears why
    assert acks(at(sent, gcs.address)) == [(INJECT, M.MAV_RESULT_DENIED)]
    assert texts(to_qgc) == ["Fault refused: this plant has no battery model"]
    assert of_type(to_qgc, "STATUSTEXT")[0].severity == M.MAV_SEVERITY_WARNING
    assert acks(to_qgc) == []  # the ack is the asker's alone


def test_no_answer_from_the_plant_ends_in_failed_with_a_text(link, injector, gcs, wire):
    gcs.command(INJECT, *MOTOR_OFF)
    wire.take()
    injector.pending[0](M.MAV_RESULT_FAILED,
                        "Fault injection failed: simulator silent for 1 s")
    to_gcs = at(wire.take(), gcs.address)
    assert acks(to_gcs) == [(INJECT, M.MAV_RESULT_FAILED)]
    assert texts(to_gcs) == ["Fault injection failed: simulator silent for 1 s"]


def test_a_final_answer_without_a_text_still_says_the_result(link, injector, gcs, wire):
    gcs.command(INJECT, *MOTOR_OFF)
    wire.take()
    injector.pending[0](M.MAV_RESULT_FAILED, "")
    to_gcs = at(wire.take(), gcs.address)
    assert texts(to_gcs) == ["Failure injection: FAILED"]
    assert acks(to_gcs) == [(INJECT, M.MAV_RESULT_FAILED)]


def test_a_second_answer_from_the_hook_is_ignored(link, injector, gcs, wire):
    gcs.command(INJECT, *MOTOR_OFF)
    wire.take()
    injector.pending[0](M.MAV_RESULT_ACCEPTED, "Fault injected: motor index=0 efficiency=0.0")
    injector.pending[0](M.MAV_RESULT_FAILED, "late")
    assert acks(at(wire.take(), gcs.address)) == [(INJECT, M.MAV_RESULT_ACCEPTED)]


def test_a_retransmission_while_in_progress_is_answered_in_progress_and_not_forwarded(
        link, injector, gcs, clock):
    gcs.command(INJECT, *MOTOR_OFF)
    clock.t += 1.0  # the ground station's resend interval
    assert acks(gcs.command(INJECT, *MOTOR_OFF)) == [(INJECT, M.MAV_RESULT_IN_PROGRESS)]
    assert len(injector.calls) == 1


def _resend(gcs, command, *params, confirmation=1):
    """The ground station's retry of a command (MAVLink: confirmation counted up)."""
    p = list(params) + [0.0] * (7 - len(params))
    return gcs.send(gcs.mav.command_long_encode(1, 1, command, confirmation, *p))


def test_a_retransmission_after_the_final_accept_is_answered_from_the_cache(
        link, injector, gcs, wire, clock):
    gcs.command(INJECT, *MOTOR_OFF)
    injector.pending[0](M.MAV_RESULT_ACCEPTED, "Fault injected: motor index=0 efficiency=0.0")
    clock.t += 0.5
    assert acks(_resend(gcs, INJECT, *MOTOR_OFF)) == [(INJECT, M.MAV_RESULT_ACCEPTED)]
    assert len(injector.calls) == 1
    clock.t += 5.0  # after the window it is a new command
    assert acks(_resend(gcs, INJECT, *MOTOR_OFF)) == [(INJECT, M.MAV_RESULT_IN_PROGRESS)]
    assert len(injector.calls) == 2


def test_the_same_gust_sent_afresh_after_it_was_accepted_blows_again(link, injector, gcs,
                                                                      wire, clock):
    gust = (1.0, 8.0, 270.0, 4.0, 0.0, 0.0, 0.0)
    gcs.command(FAULT_EXTENSION_CMD, *gust)
    injector.pending[0](M.MAV_RESULT_ACCEPTED, "Fault injected: gust")
    clock.t += 0.5  # within the repeat window, but confirmation 0: a second gust
    out = gcs.command(FAULT_EXTENSION_CMD, *gust)
    assert acks(out) == [(FAULT_EXTENSION_CMD, M.MAV_RESULT_IN_PROGRESS)]
    assert injector.calls == [(FAULT_EXTENSION_CMD, gust)] * 2
    assert acks(_resend(gcs, FAULT_EXTENSION_CMD, *gust)) == [  # while that one is in
        (FAULT_EXTENSION_CMD, M.MAV_RESULT_IN_PROGRESS)]        # progress: not again
    assert len(injector.calls) == 2


def test_after_a_final_refusal_a_retry_is_forwarded_again(link, injector, gcs, clock):
    gcs.command(INJECT, *MOTOR_OFF)
    injector.pending[0](M.MAV_RESULT_DENIED, "Fault refused: busy")
    clock.t += 0.5
    assert acks(gcs.command(INJECT, *MOTOR_OFF)) == [(INJECT, M.MAV_RESULT_IN_PROGRESS)]
    assert len(injector.calls) == 2


def test_a_refusal_of_the_hook_is_the_only_answer_and_says_why(link, gcs, wire):
    link.failure_injector = Injector(at_once=(M.MAV_RESULT_UNSUPPORTED,
                                              "Fault refused: motor failure SLOW is not "
                                              "simulated"))
    out = gcs.command(INJECT, M.FAILURE_UNIT_SYSTEM_MOTOR, M.FAILURE_TYPE_SLOW, 1)
    assert acks(out) == [(INJECT, M.MAV_RESULT_UNSUPPORTED)]
    assert texts(out) == ["Fault refused: motor failure SLOW is not simulated"]
    wire.take()
    link.periodic()
    assert acks([m for m, _ in wire.take()]) == []


def test_a_hook_that_answers_while_it_runs_gives_one_final_ack(link, gcs, wire):
    def injector(command, params, done):
        done(M.MAV_RESULT_TEMPORARILY_REJECTED, "Fault refused: simulator not connected")
        return M.MAV_RESULT_IN_PROGRESS, ""

    link.failure_injector = injector
    out = gcs.command(INJECT, *MOTOR_OFF)
    assert acks(out) == [(INJECT, M.MAV_RESULT_TEMPORARILY_REJECTED)]
    assert texts(out) == ["Fault refused: simulator not connected"]


def test_the_fault_extension_goes_the_same_way(link, injector, gcs, wire):
    gust = (1.0, 8.0, 270.0, 4.0, 0.0, 0.0, 0.0)
    out = gcs.command(FAULT_EXTENSION_CMD, *gust)
    assert acks(out) == [(FAULT_EXTENSION_CMD, M.MAV_RESULT_IN_PROGRESS)]
    wire.take()
    assert injector.calls == [(FAULT_EXTENSION_CMD, gust)]
    injector.pending[0](M.MAV_RESULT_ACCEPTED, "Fault injected: gust 8 m/s")
    assert acks(at(wire.take(), gcs.address)) == [(FAULT_EXTENSION_CMD, M.MAV_RESULT_ACCEPTED)]


@pytest.mark.parametrize("command, params", [
    (FAULT_EXTENSION_CMD, (math.nan,)), (FAULT_EXTENSION_CMD, (1.5,)),
    (INJECT, (math.nan, 0, 0)), (INJECT, (0, math.nan, 0)), (INJECT, (1.5, 0, 0)),
    (INJECT, (-1, 0, 0)), (INJECT, (0, 0, 1e9)),
])
def test_fault_commands_with_garbage_parameters_are_denied_before_the_hook(
        link, injector, gcs, command, params):
    assert acks(gcs.command(command, *params)) == [(command, M.MAV_RESULT_DENIED)]
    assert injector.calls == []


def test_without_a_plant_link_failure_injection_is_unsupported(link, gcs):
    out = gcs.command(INJECT, *MOTOR_OFF)
    assert acks(out) == [(INJECT, M.MAV_RESULT_UNSUPPORTED)]
    assert "no plant link for failure injection" in texts(out)


def test_failure_injection_for_another_system_is_ignored(link, injector, gcs):
    assert gcs.command(INJECT, *MOTOR_OFF, target=(2, 1)) == []
    assert injector.calls == []


def test_failure_injection_by_command_int_too(link, injector, gcs, wire):
    out = gcs.send(gcs.mav.command_int_encode(1, 1, 0, INJECT, 0, 0, *MOTOR_OFF, 0, 0, 0, 0))
    assert acks(out) == [(INJECT, M.MAV_RESULT_IN_PROGRESS)]
    assert injector.calls[0][1][:3] == MOTOR_OFF
    wire.take()
    injector.pending[0](M.MAV_RESULT_ACCEPTED, "")
    assert acks(at(wire.take(), gcs.address)) == [(INJECT, M.MAV_RESULT_ACCEPTED)]
