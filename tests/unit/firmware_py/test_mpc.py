"""The MPC law (firmware_py.laws.mpc): its QP respects the rotor and tilt limits, a solve
that gives no solution falls back and says so, bad input never reaches the mixer."""

from __future__ import annotations

import math
import subprocess
import sys
from dataclasses import fields, replace
from types import SimpleNamespace

import numpy as np
import pytest

from firmware_py.commander_types import Severity
from firmware_py.control import Setpoint
from firmware_py.laws.mpc import MpcLaw, MpcParams, _channel_model
from firmware_py.mixer import effectiveness_matrix, relative_thrust
from firmware_py.vehicle_presets import load_vehicle

osqp = pytest.importorskip("osqp")

DT_S = 0.004
TIMING_FREE = MpcParams(deadline_s=0.1, max_iter=4000)
"""Solves bounded by iterations only (no wall-clock deadline on a loaded test machine)."""


@pytest.fixture(scope="module")
def vehicle():
    return load_vehicle("report")


def _rotor_thrusts(vehicle, u):
    """Per-rotor thrust [N] the mixer's allocation gives for U1..U4."""
    return np.linalg.pinv(effectiveness_matrix(vehicle)) @ np.asarray(u, dtype=float)


def _fly(law, sp, n=1, altitude_m=1.0, euler=(0.0, 0.0, 0.0), rates=(0.0, 0.0, 0.0)):
    out = None
    for _ in range(n):
        out = law.update(sp, euler, rates, altitude_m, 0.0, DT_S)
    return out


def test_importing_the_module_does_not_import_osqp():
    code = ("import sys, firmware_py.laws.mpc as m; m.MpcParams(); "
            "sys.exit(1 if 'osqp' in sys.modules else 0)")
    assert subprocess.run([sys.executable, "-c", code]).returncode == 0


def test_missing_solver_is_a_design_error(vehicle, monkeypatch):
    """Without osqp the law cannot be built, and says why (the selector stays on the PID)."""
    from firmware_py.laws import LawDesignError

    monkeypatch.setitem(sys.modules, "osqp", None)
    with pytest.raises(LawDesignError, match="osqp"):
        MpcLaw(vehicle)


def test_plan_keeps_every_rotor_within_idle_and_full_thrust_for_a_demand_beyond_them(vehicle):
    """A 30 m climb with a 40 degree roll asks far more than the rotors give: every step
    of the plan still allocates to thrusts in [idle, full], and the plan uses full
    thrust (the demand is beyond the limits, not inside them)."""
    law = MpcLaw(vehicle, TIMING_FREE)
    sp = Setpoint(altitude_m=31.0, roll_rad=math.radians(40.0), yaw_rad=0.5)
    u = _fly(law, sp)
    assert law.fallbacks == 0
    t_max = vehicle.max_thrust_per_rotor_n
    idle = relative_thrust(vehicle.idle_command, vehicle.thrust_model_factor) * t_max
    tol = 1e-9 * t_max
    plan = law.predicted_inputs
    assert plan is not None
    thrusts = np.array([_rotor_thrusts(vehicle, step) for step in plan])
    assert thrusts.min() >= idle - tol
    assert thrusts.max() <= t_max + tol
    assert thrusts.max() >= 0.95 * t_max
    first = _rotor_thrusts(vehicle, u)  # a solving cycle: the output is the plan's first
    assert first.min() >= idle - tol and first.max() <= t_max + tol


def test_predicted_tilt_stays_within_the_limit(vehicle):
    params = replace(TIMING_FREE, tilt_max_rad=math.radians(20.0))
    law = MpcLaw(vehicle, params)
    _fly(law, Setpoint(altitude_m=1.0, roll_rad=math.radians(60.0), pitch_rad=-1.0))
    roll, pitch = law.predicted_states[:, 3], law.predicted_states[:, 6]
    assert np.abs(roll).max() <= params.tilt_max_rad + 0.01
    assert np.abs(pitch).max() <= params.tilt_max_rad + 0.01
    assert roll[-1] >= 0.5 * params.tilt_max_rad  # flown towards the limit, not held level


def test_climb_rate_setpoint_is_planned_at_that_rate(vehicle):
    law = MpcLaw(vehicle, TIMING_FREE)
    law.seed((vehicle.hover_thrust_n, 0.0, 0.0, 0.0))
    _fly(law, Setpoint(altitude_m=None, climb_rate_m_s=1.0))
    climb = law.predicted_states[-1, 1]
    assert climb == pytest.approx(1.0, abs=0.1)


def test_yaw_rate_setpoint_is_planned_at_that_rate(vehicle):
    law = MpcLaw(vehicle, TIMING_FREE)
    law.seed((vehicle.hover_thrust_n, 0.0, 0.0, 0.0))
    _fly(law, Setpoint(altitude_m=1.0, yaw_rate_rad_s=0.5))
    assert law.predicted_states[-1, 10] == pytest.approx(0.5, abs=0.05)


def test_direct_throttle_sets_the_collective(vehicle):
    law = MpcLaw(vehicle, TIMING_FREE)
    u = _fly(law, Setpoint(throttle=0.6), n=6)
    full = vehicle.max_thrust_per_rotor_n * len(vehicle.rotors)
    assert u[0] == pytest.approx(0.6 * full)
    assert law.predicted_inputs[:, 0] == pytest.approx(np.full(law.params.horizon, 0.6 * full),
                                                       abs=1e-2 * full)


def test_hover_at_the_setpoint_gives_the_hover_thrust_and_no_torque(vehicle):
    law = MpcLaw(vehicle, TIMING_FREE)
    law.seed((vehicle.hover_thrust_n, 0.0, 0.0, 0.0))
    u = _fly(law, Setpoint(altitude_m=1.0), n=25)
    assert u[0] == pytest.approx(vehicle.hover_thrust_n, rel=1e-2)
    assert max(abs(v) for v in u[1:]) <= 1e-3


def test_seed_continues_from_the_other_laws_output(vehicle):
    """Taking over at the set-point, the first output is the last law's output."""
    law = MpcLaw(vehicle, TIMING_FREE)
    u_prev = (1.05 * vehicle.hover_thrust_n, 0.01, -0.01, 0.002)
    law.seed(u_prev)
    u = _fly(law, Setpoint(altitude_m=1.0))
    assert u == pytest.approx(u_prev, rel=0.02, abs=2e-3)


def test_discrete_model_is_the_double_integrator_without_lag():
    """With no thrust lag the channel is a double integrator: x+ = x + h v + h^2/2 b u."""
    h, b = 0.02, 3.0
    a, bu, w = _channel_model(h, 0.0, b)
    assert a[0][:2] == [1.0, h] and a[1][:2] == [0.0, 1.0]
    assert bu[0] == pytest.approx(0.5 * h * h * b) and bu[1] == pytest.approx(h * b)
    assert w == [0.5 * h * h, h, 0.0]


def test_discrete_lag_reaches_63_percent_in_one_time_constant():
    a, bu, _ = _channel_model(0.05, 0.05, 1.0)
    assert bu[2] == pytest.approx(1.0 - math.exp(-1.0))
    assert a[2][2] == pytest.approx(math.exp(-1.0))


def _failed(status):
    return lambda raise_error=False: SimpleNamespace(
        x=np.full(1, np.nan), y=None,
        info=SimpleNamespace(iter=7, status_val=status, status=status.name.lower(),
                             prim_res=math.inf))


@pytest.mark.parametrize("status", [osqp.SolverStatus.OSQP_PRIMAL_INFEASIBLE,
                                    osqp.SolverStatus.OSQP_MAX_ITER_REACHED,
                                    osqp.SolverStatus.OSQP_TIME_LIMIT_REACHED])
def test_failed_solve_falls_back_and_says_so_once_per_episode(vehicle, monkeypatch, status):
    law = MpcLaw(vehicle, TIMING_FREE)
    law.seed((vehicle.hover_thrust_n, 0.0, 0.0, 0.0))
    solver = law._qp._solver
    real_solve = solver.solve
    monkeypatch.setattr(solver, "solve", _failed(status))
    sp = Setpoint(altitude_m=1.5, roll_rad=0.1)
    outs = [_fly(law, sp) for _ in range(30)]  # 6 solves at 50 Hz, all failing
    assert law.fallbacks == 6
    warnings = [e for e in law.events if e[0] is Severity.WARNING]
    assert len(warnings) == 1 and "falling back" in warnings[0][1]
    assert all(math.isfinite(v) for u in outs for v in u)
    assert outs[0][0] > vehicle.hover_thrust_n  # the fallback climbs towards 1.5 m
    assert outs[0][1] > 0.0  # and rolls towards 0.1 rad
    monkeypatch.setattr(solver, "solve", real_solve)
    _fly(law, sp, n=5)  # a solve succeeds: the episode ends
    monkeypatch.setattr(solver, "solve", _failed(status))
    _fly(law, sp, n=5)
    assert len([e for e in law.events if "falling back" in e[1]]) == 2


def test_non_finite_solution_falls_back(vehicle, monkeypatch):
    law = MpcLaw(vehicle, TIMING_FREE)
    solver = law._qp._solver
    ok = osqp.SolverStatus.OSQP_SOLVED
    monkeypatch.setattr(solver, "solve", _failed(ok))  # "solved", but x is NaN
    u = _fly(law, Setpoint(altitude_m=1.0))
    assert law.fallbacks == 1 and all(map(math.isfinite, u))
    assert "non-finite" in law.events[0][1]


NAN = float("nan")


@pytest.mark.parametrize("case", [
    dict(euler=(NAN, 0.0, 0.0)), dict(rates=(0.0, math.inf, 0.0)), dict(altitude_m=NAN),
    dict(climb=NAN), dict(dt=NAN), dict(dt=0.0),
    dict(sp=Setpoint(altitude_m=NAN)), dict(sp=Setpoint(roll_rad=NAN)),
    dict(sp=Setpoint(yaw_rate_rad_s=NAN)), dict(sp=Setpoint(throttle=NAN)),
])
def test_non_finite_input_gives_a_finite_output(vehicle, case):
    law = MpcLaw(vehicle, TIMING_FREE)
    good = law.update(Setpoint(altitude_m=1.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 1.0, 0.0,
                      DT_S)
    for _ in range(3):
        u = law.update(case.get("sp", Setpoint(altitude_m=1.0)),
                       case.get("euler", (0.0, 0.0, 0.0)), case.get("rates", (0.0, 0.0, 0.0)),
                       case.get("altitude_m", 1.0), case.get("climb", 0.0),
                       case.get("dt", DT_S))
        assert all(map(math.isfinite, u))
        assert u == good  # the last output is held
    assert len(law.events) == 1 and "non-finite" in law.events[0][1]
    u = _fly(law, Setpoint(altitude_m=1.0))  # and the law flies on once input is finite
    assert all(map(math.isfinite, u))


@pytest.mark.parametrize("name", [f.name for f in fields(MpcParams)])
def test_params_reject_nan_and_out_of_range(name):
    f = {f.name: f for f in fields(MpcParams)}[name]
    with pytest.raises(ValueError, match=name):
        MpcParams(**{name: NAN})
    with pytest.raises(ValueError, match=name):
        MpcParams(**{name: f.metadata["max"] * 2.0 + 1.0})
    with pytest.raises(ValueError, match=name):
        MpcParams(**{name: f.metadata["min"] - 1.0})


@pytest.mark.parametrize("name", ["horizon", "max_iter"])
def test_params_reject_fractional_counts(name):
    with pytest.raises(ValueError, match=name):
        MpcParams(**{name: 20.5})


def test_params_accept_a_whole_float_count():
    assert replace(MpcParams(), horizon=20.0).horizon == 20
