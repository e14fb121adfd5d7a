"""Selecting the control law: on the ground at once, in flight only bumplessly, a law
that fails hands over to the PID within the cycle, and a refusal says why."""

from __future__ import annotations

import math

import pytest
from helpers.flying_vehicle import hovering

from firmware_py.commander_types import Severity
from firmware_py.control import Controller, Setpoint
from firmware_py.laws import LawDesignError, LawKind
from firmware_py.laws.selector import LawParams, LawSelector
from firmware_py.params import ParamTable
from firmware_py.vehicle_presets import load_vehicle

VEHICLE = load_vehicle("report")
HOVER_N = VEHICLE.hover_thrust_n
SP = Setpoint(altitude_m=3.0)
ARGS = (SP, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 3.0, 0.0, 0.004, None)


class ConstantLaw:
    """A law that always asks for the same U1..U4."""

    name = "constant"

    def __init__(self, u=(HOVER_N + 1.0, 0.01, 0.0, 0.0), ready=True):
        self.u = u
        self.ready = ready
        self.seeded = None
        self.events: list = []

    def update(self, *args):
        return self.u

    def reset(self):
        pass

    def seed(self, u):
        self.seeded = u


class RaisingLaw(ConstantLaw):
    def update(self, *args):
        raise ZeroDivisionError("singular")


def _selector(factories=None, blend_s=0.5):
    said: list[tuple[Severity, str]] = []
    sel = LawSelector(VEHICLE, Controller("default", VEHICLE), factories or {},
                      lambda sev, text: said.append((sev, text)), LawParams(blend_s=blend_s))
    return sel, said


def test_the_pid_flies_by_default_and_is_called_directly():
    sel, _ = _selector()
    assert sel.kind is LawKind.PID and sel.law is sel.pid and not sel.guarded


def test_on_the_ground_a_law_is_switched_to_at_once():
    law = ConstantLaw()
    sel, _ = _selector({LawKind.LQR: lambda v, p: law})
    assert sel.select(LawKind.LQR, flying=False) == ""
    assert sel.law is law and sel.kind is LawKind.LQR and sel.guarded
    assert sel.update(*ARGS) == law.u


def test_a_law_this_build_lacks_is_refused_with_the_reason():
    sel, _ = _selector()
    reason = sel.select(LawKind.MPC, flying=False)
    assert "MPC" in reason and "not available" in reason
    assert sel.kind is LawKind.PID


def test_a_design_that_fails_is_refused_and_the_law_in_force_stays():
    def fails(vehicle, params):
        raise LawDesignError("no stabilising Riccati solution")
    sel, _ = _selector({LawKind.LQR: fails})
    assert "Riccati" in sel.select(LawKind.LQR, flying=False)
    assert sel.law is sel.pid
    with pytest.raises(LawDesignError, match="Riccati"):
        LawSelector(VEHICLE, Controller("default", VEHICLE), {LawKind.LQR: fails},
                    lambda s, t: None, LawParams(law=LawKind.LQR))


def test_in_flight_a_switch_cross_fades_from_the_old_output_to_the_new():
    new = ConstantLaw()
    sel, _ = _selector({LawKind.SMC: lambda v, p: new}, blend_s=0.5)
    before = sel.update(*ARGS)  # the PID in hover
    assert sel.select(LawKind.SMC, flying=True) == ""
    assert new.seeded == before  # it takes over from the output in force
    outputs = [sel.update(*ARGS) for _ in range(200)]  # 0.8 s at 250 Hz
    first_step = abs(outputs[0][0] - before[0])
    assert first_step < 0.02 * abs(new.u[0] - before[0]) + 0.05  # no step at the switch
    assert outputs[115] != new.u and outputs[130] == new.u  # 0.5 s later: the new law's
    assert sel.law is new


def test_a_law_that_is_not_ready_is_refused_in_flight_but_not_on_the_ground():
    sel, _ = _selector({LawKind.LQG: lambda v, p: ConstantLaw(ready=False)})
    assert "not ready" in sel.select(LawKind.LQG, flying=True)
    assert sel.kind is LawKind.PID
    assert sel.select(LawKind.LQG, flying=False) == ""


@pytest.mark.parametrize("law", [ConstantLaw((math.nan, 0.0, 0.0, 0.0)),
                                 ConstantLaw((HOVER_N, math.inf, 0.0, 0.0)), RaisingLaw()],
                         ids=["nan", "inf", "raises"])
def test_a_law_that_fails_in_flight_hands_over_to_the_pid_in_the_same_cycle(law):
    sel, said = _selector({LawKind.LQR: lambda v, p: law})
    sel.select(LawKind.LQR, flying=False)
    u = sel.update(*ARGS)
    assert all(math.isfinite(x) for x in u)
    assert u[0] == pytest.approx(HOVER_N, rel=0.05)  # the PID's hover output
    assert sel.kind is LawKind.PID and sel.fallbacks == 1
    assert said[-1][0] is Severity.CRITICAL and "PID takes over" in said[-1][1]


def test_a_laws_own_messages_become_status_texts():
    law = ConstantLaw()
    sel, said = _selector({LawKind.MPC: lambda v, p: law})
    sel.select(LawKind.MPC, flying=False)
    assert said == [(Severity.INFO, "Control law MPC")]
    said.clear()
    law.events.append((Severity.WARNING, "MPC: solver at its iteration cap, falling back"))
    sel.update(*ARGS)
    assert said == [(Severity.WARNING, "MPC: solver at its iteration cap, falling back")]
    assert law.events == []


def test_law_params_reject_an_unknown_law_and_a_bad_blend_time():
    with pytest.raises(ValueError, match="no control law"):
        LawParams(law=9)
    with pytest.raises(ValueError, match="blend_s"):
        LawParams(blend_s=math.nan)


def test_ctrl_law_through_the_parameter_table_switches_a_hovering_vehicle():
    flight = hovering(3.0)
    fc = flight.fc
    law = ConstantLaw((HOVER_N, 0.0, 0.0, 0.0))
    fc.laws.factories[LawKind.SMC] = lambda v, p: law
    table = ParamTable.from_flight_controller(fc)
    assert table.get("CTRL_LAW") == 0
    assert table.set("CTRL_LAW", int(LawKind.SMC), armed=True) == (True, "")
    table.apply_to(fc)
    assert table.refused == [] and fc.laws.kind is LawKind.SMC
    flight.run(1.0)
    assert fc.laws.law is law
    assert all(0.0 <= c <= 1.0 for out in flight.outputs for c in out)


def test_ctrl_law_refused_by_the_flight_controller_reads_back_the_law_in_force():
    flight = hovering(3.0)
    fc = flight.fc

    def fails(vehicle, params):
        raise LawDesignError("no stabilising Riccati solution for this vehicle")
    fc.laws.factories[LawKind.MPC] = fails
    table = ParamTable.from_flight_controller(fc)
    assert table.set("CTRL_LAW", int(LawKind.MPC), armed=True)[0]  # in range
    table.apply_to(fc)
    assert table.refused and "Riccati" in table.refused[0]
    assert table.get("CTRL_LAW") == 0 and fc.laws.kind is LawKind.PID
