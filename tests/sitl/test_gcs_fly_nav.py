"""``quad-gcs fly`` of navigation scenarios against the real stack, in real time.

Each test starts its own real-time stack (the ``stack`` fixture of ``conftest.py``: the
plant and flight-controller processes on free 127.0.0.1 ports), flies a scenario with
``quad-gcs fly`` as a user runs it, and reads what the vehicle did back from the
session's tlog with pymavlink: its LOCAL_POSITION_NED (metres from home), its
MISSION_ITEM_REACHED and its landed state.

The scenarios are the shipped ``goto`` and ``mission-square`` made shorter (a 20 m
go-to, a two-corner mission), written by the tests: ``quad-gcs fly`` flies on the wall
clock, and the shipped ones take 50 s and 110 s. The shipped ones fly on every preset
in process (`tests/closed_loop/test_navigation_matrix.py`), and through the stack with
``quadsitl fly`` (`tests/sitl/test_navigation_stack.py`).
"""

from __future__ import annotations

import json
import math

import pytest
from helpers.tlogs import tlog_messages as _messages
from pymavlink import mavutil

pytestmark = pytest.mark.slow

M = mavutil.mavlink
VEHICLE = 1
ARRIVAL_M = 1.0  # a go-to arrives within 1 m; RTL lands within 1 m of home
RTL_ALT_M = 5.0  # the mission's altitude


def _of(msgs: list, kind: str, system: int = VEHICLE) -> list:
    return [m for m in msgs if m.get_type() == kind and m.get_srcSystem() == system]


def _distance_m(msg, north_m: float, east_m: float) -> float:
    return math.hypot(msg.x - north_m, msg.y - east_m)


GOTO = """
name = "goto-short"
duration_s = 24.0
start = "hover"
initial_altitude_m = 5.0
input = "events"

[[events]]
t_s = 0.0
action = "arm"

[[events]]
t_s = 1.0
action = "goto"
north_m = 12.0
east_m = 16.0
altitude_m = 5.0

[[events]]
t_s = 12.0
action = "goto"
north_m = 0.0
east_m = 0.0
altitude_m = 5.0
"""

MISSION = """
name = "mission-short"
duration_s = 46.0  # RTL at RTL_ALT 5 m (the test sets it): home, 5 s loiter, descend,
# disarm (39 s in process)
start = "ground"
input = "events"

[[events]]
t_s = 0.0
action = "arm"

[[events]]
t_s = 0.0
action = "takeoff"
altitude_m = 5.0

[[events]]
t_s = 0.0
action = "mission"
waypoints = [[10.0, 0.0, 5.0], [10.0, 10.0, 5.0]]
speed_m_s = 5.0
acceptance_radius_m = 2.0
rtl = true

[[events]]
t_s = 8.0
action = "mode"
name = "auto"
"""


def test_fly_goto_arrives_within_a_metre_of_each_target_and_comes_back(stack, tmp_path):
    run = tmp_path / "goto"
    scenario = tmp_path / "goto-short.toml"
    scenario.write_text(GOTO)
    proc = stack.gcs("fly", str(scenario), "--out", str(run), timeout_s=120.0)
    assert proc.returncode == 0, (proc.stdout, proc.stderr)
    msgs = _messages(run / "flight.tlog")
    # what the ground station streamed: position-only targets out, then back home
    sent = [m for m in msgs if m.get_type() == "SET_POSITION_TARGET_LOCAL_NED"
            and m.get_srcSystem() == 255 and m.type_mask == 0x0DF8]
    out = [m for m in sent if (m.x, m.y) == (12.0, 16.0)]
    back = [m for m in sent if (m.x, m.y) == (0.0, 0.0)]
    assert len(out) > 40 and len(back) > 40, (len(out), len(back))
    assert all(m.z == -5.0 for m in sent)
    assert out[-1]._timestamp < back[0]._timestamp
    # where the vehicle was (its LOCAL_POSITION_NED, from home) when each leg ended
    local = _of(msgs, "LOCAL_POSITION_NED")
    at_turn = [m for m in local if m._timestamp <= back[0]._timestamp][-1]
    assert _distance_m(at_turn, 12.0, 16.0) < ARRIVAL_M, (at_turn.x, at_turn.y)
    assert abs(at_turn.z + 5.0) < ARRIVAL_M
    end = [m for m in local if m._timestamp <= back[-1]._timestamp][-1]
    assert _distance_m(end, 0.0, 0.0) < ARRIVAL_M, (end.x, end.y)
    texts = [m.text for m in _of(msgs, "STATUSTEXT")]
    assert not any("not flown" in t or "ignored" in t for t in texts), texts
    metrics = json.loads((run / "metrics.json").read_text())
    assert metrics["complete"] and metrics["error"] is None
    gotos = metrics["position"]["gotos"]
    assert len(gotos) == 2 and all(g["arrival_time_s"] is not None for g in gotos), gotos
    assert (run / "track_2d.png").stat().st_size > 1000


def test_fly_a_mission_reaches_every_waypoint_and_lands_at_home(stack, tmp_path):
    run = tmp_path / "mission"
    scenario = tmp_path / "mission-short.toml"
    scenario.write_text(MISSION)
    # RTL home at the mission's 5 m, not the default 15 m: no climb, a third of the descent
    stack.gcs.ok("param", "set", "RTL_ALT", f"{RTL_ALT_M * 100:g}")
    proc = stack.gcs("fly", str(scenario), "--out", str(run), timeout_s=180.0)
    assert proc.returncode == 0, (proc.stdout, proc.stderr)
    msgs = _messages(run / "flight.tlog")
    # the upload: home, DO_CHANGE_SPEED, two waypoints from home (LOCAL_NED), RTL
    items = [m for m in msgs if m.get_type() == "MISSION_ITEM_INT" and m.get_srcSystem() == 255]
    by_seq = {m.seq: m for m in items}
    assert sorted(by_seq) == list(range(5)), sorted(by_seq)
    assert by_seq[1].command == M.MAV_CMD_DO_CHANGE_SPEED and by_seq[1].param2 == 5.0
    assert [by_seq[k].frame for k in range(2, 4)] == [M.MAV_FRAME_LOCAL_NED] * 2
    assert by_seq[4].command == M.MAV_CMD_NAV_RETURN_TO_LAUNCH
    reached = {m.seq for m in _of(msgs, "MISSION_ITEM_REACHED")}
    assert {2, 3} <= reached, sorted(reached)
    # landed at home: on the ground (or disarmed) at the end, within 1 m of home
    last = _of(msgs, "LOCAL_POSITION_NED")[-1]
    assert _distance_m(last, 0.0, 0.0) < ARRIVAL_M, (last.x, last.y)
    landed = _of(msgs, "EXTENDED_SYS_STATE")[-1].landed_state
    armed = _of(msgs, "HEARTBEAT")[-1].base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
    assert landed == M.MAV_LANDED_STATE_ON_GROUND or not armed, (landed, armed)
    metrics = json.loads((run / "metrics.json").read_text())
    assert metrics["complete"] and metrics["error"] is None
    assert metrics["position"]["all_waypoints_reached"] is True
    events = [e["event"] for e in metrics["events"]]
    assert any(e.startswith("mission 2 waypoints: uploaded mission 5 items") for e in events)
