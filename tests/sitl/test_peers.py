"""Real ground stations against the running stack: MAVProxy 1.8.x and MAVSDK-Python 4.x.

Each test starts the plant and the flight controller (real time, the ``stack`` fixture of
``conftest.py``) on free 127.0.0.1 ports, drives the peer as a user would and stops
exactly what it started. They need the ``sitl`` test dependencies (MAVProxy without its
GUI extras, MAVSDK-Python); a test whose peer cannot be imported is skipped with the
reason.

MAVProxy is driven through its interactive shell on a pipe: commands go to its stdin
(its ``--cmd`` runs before a ``udpin:`` link is up, so only settings go there) and the
test waits for the text MAVProxy prints in answer. Its stdin stays open until the end:
EOF on stdin makes it quit.
"""

from __future__ import annotations

import asyncio
import math
import time

import pytest
from helpers.mavproxy import ARM_TIMEOUT_S, MavProxy
from helpers.mavsdk_streams import first as _first

from quadsitl.stack import StackConfig

pytestmark = pytest.mark.slow

AIRFRAME = StackConfig().airframe  # the stack's: the FC serves its parameter table
HOME_LAT_DEG, HOME_LON_DEG, HOME_ALT_M = 47.397742, 8.545594, 488.0  # the plant's default
TAKEOFF_ALT_M = 3.0
HOLD_TOL_M = 0.5
HOLD_S = 4.0


def _param_count() -> int:
    """How many parameters the FC serves (its table, built as the process builds it)."""
    from firmware_py.gcs_link import GcsLink
    from firmware_py.loop import FlightController
    from quadsitl.vehicles import vehicle_config_for
    from simulator.airframe import get_airframe

    fc = FlightController(vehicle_config_for(get_airframe(AIRFRAME)), "default")
    return len(GcsLink(fc).params)


# MAVProxy ------------------------------------------------------------------------------
def test_mavproxy_sees_vehicle_fetches_params_arms_changes_mode_disarms(stack, tmp_path):
    pytest.importorskip("MAVProxy.mavproxy", reason="MAVProxy is not installed (pip install "
                        "--no-deps 'mavproxy==1.8.*' pyserial defusedxml pynmeagps)")
    n_params = _param_count()
    mp = MavProxy(stack.cfg.gcs_port, tmp_path)
    try:
        mp.expect(r"Detected vehicle 1:1", 15.0)
        # Heartbeat: quadrotor, ArduPilot; the mode named by the ArduCopter map.
        hb = mp.command("status HEARTBEAT", r"HEARTBEAT \{type : (\d+), autopilot : (\d+)")
        assert (int(hb.group(1)), int(hb.group(2))) == (2, 3)
        mp.expect(r"Mode ALT_HOLD", 5.0)
        # Parameters: MAVProxy fetches them at connect; FTP is off (our FC NAKs it anyway).
        received = mp.expect(r"Received (\d+) parameters", 15.0)
        assert int(received.group(1)) == n_params
        again = mp.send("param fetch")
        mp.expect(r"Requested parameter list", 5.0, again)
        assert int(mp.expect(r"Received (\d+) parameters", 15.0, again).group(1)) == n_params
        have = mp.command("param status", r"Have (\d+)/(\d+) params")
        assert (int(have.group(1)), int(have.group(2))) == (n_params, n_params)
        shown = mp.command("param show SYSID_THISMAV", r"SYSID_THISMAV\s+(\S+)")
        assert float(shown.group(1)) == 1.0  # an integer parameter, cast into the float
        shown = mp.command("param show ATT_VEL_BUF_LEN", r"ATT_VEL_BUF_LEN\s+(\S+)")
        assert float(shown.group(1)) == 256.0
        mp.send("param set MIS_TAKEOFF_ALT 3.5")  # silent on success: read it back
        time.sleep(0.5)
        shown = mp.command("param fetch MIS_TAKEOFF_ALT", r"MIS_TAKEOFF_ALT = (\S+)")
        assert float(shown.group(1)) == pytest.approx(3.5)
        # Arm (retry while the estimator converges), change mode armed, disarm.
        arm_s = mp.arm()
        print(f"MAVProxy: armed after {arm_s:.1f} s of retries")
        start = mp.send("mode GUIDED")
        mp.expect(r"DO_SET_MODE: ACCEPTED", 5.0, start)
        mp.expect(r"Mode GUIDED", 5.0, start)
        start = mp.send("mode ALT_HOLD")
        mp.expect(r"DO_SET_MODE: ACCEPTED", 5.0, start)
        mp.expect(r"Mode ALT_HOLD", 5.0, start)
        start = mp.send("disarm")
        mp.expect(r"COMPONENT_ARM_DISARM: ACCEPTED", 5.0, start)
        mp.expect(r"DISARMED", 5.0, start)
    finally:
        code = mp.close()
        print(f"MAVProxy exit code {code}; output:\n{mp.tail()}")


# MAVSDK --------------------------------------------------------------------------------
async def _collect(agen, duration_s: float) -> list:
    """Every item of ``agen`` for ``duration_s``."""
    items: list = []

    async def scan():
        async for item in agen:
            items.append(item)
    try:
        await asyncio.wait_for(scan(), duration_s)
    except asyncio.TimeoutError:
        pass
    finally:
        await agen.aclose()
    return items


async def _mavsdk_arm(action, action_error, denied) -> float:
    t0 = time.monotonic()
    while True:
        try:
            await action.arm()
            return time.monotonic() - t0
        except action_error as exc:
            if exc.result != denied or time.monotonic() - t0 > ARM_TIMEOUT_S:
                raise
        await asyncio.sleep(0.5)


async def _mavsdk_flight(api_port: int, autopilot: str) -> dict:
    from mavsdk.asyncio import Autopilot, ComponentType, Configuration, Mavsdk
    from mavsdk.asyncio.plugins.action import ActionAsync, ActionError, ActionResult
    from mavsdk.asyncio.plugins.param import ParamAsync
    from mavsdk.asyncio.plugins.telemetry import FlightMode, LandedState, TelemetryAsync

    times: dict = {}
    config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(config) as mavsdk:
        await mavsdk.add_any_connection(f"udpin://127.0.0.1:{api_port}")
        system = await mavsdk.first_autopilot(timeout_s=15.0)
        assert system is not None, "MAVSDK found no autopilot within 15 s"
        expected = {"ardupilot": Autopilot.ARDUPILOT, "generic": Autopilot.GENERIC,
                    "px4": Autopilot.PX4}[autopilot]
        assert await system.autopilot_type() == expected
        tel, action = TelemetryAsync(system), ActionAsync(system)

        pos = await _first(tel.subscribe_position(), lambda p: math.isfinite(p.latitude_deg),
                           10.0, "position")
        assert pos.latitude_deg == pytest.approx(HOME_LAT_DEG, abs=1e-4)
        assert pos.longitude_deg == pytest.approx(HOME_LON_DEG, abs=1e-4)
        assert pos.absolute_altitude_m == pytest.approx(HOME_ALT_M, abs=3.0)
        assert abs(pos.relative_altitude_m) < HOLD_TOL_M
        att = await _first(tel.subscribe_attitude_euler(), lambda a: math.isfinite(a.roll_deg),
                           10.0, "attitude")
        assert abs(att.roll_deg) < 3.0 and abs(att.pitch_deg) < 3.0 and -180 <= att.yaw_deg <= 180
        assert await _first(tel.subscribe_armed(), lambda a: True, 10.0, "armed state") is False
        if autopilot != "generic":  # generic: MAVSDK decodes custom_mode as PX4's
            mode = await _first(tel.subscribe_flight_mode(), lambda m: m != FlightMode.UNKNOWN,
                                10.0, "flight mode")
            assert mode == FlightMode.ALTCTL  # ALT_HOLD, the FC's start mode (both names)
        battery = await _first(tel.subscribe_battery(), lambda b: True, 10.0, "battery")
        assert battery.id == 0
        # The FC has no battery reading yet (HIL carries none) and sends "unknown" as
        # MAVLink says: BATTERY_STATUS cells UINT16_MAX, SYS_STATUS voltage UINT16_MAX mV,
        # remaining -1. MAVSDK shows that as 0 V (it sums the valid cells) or, until its
        # first BATTERY_STATUS, as 65.535 V (SYS_STATUS read without the check; seen).
        v, pct = battery.voltage_v, battery.remaining_percent
        unknown = math.isnan(v) or v == 0.0 or v == pytest.approx(65.535)
        assert unknown or 5.0 < v < 60.0, v
        assert math.isnan(pct) or pct == -1.0 or 0.0 <= pct <= 100.0, pct

        # Parameters: the whole table, integers decoded right for this autopilot type.
        params = ParamAsync(system)
        every = await params.get_all_params()
        assert len(every.int_params) + len(every.float_params) == _param_count()
        assert await params.get_param_int("SYSID_THISMAV") == 1
        assert await params.get_param_float("MIS_TAKEOFF_ALT") == pytest.approx(2.5)

        # Armable once the estimator converged (SYS_STATUS pre-arm bit); arm, retrying.
        health = await _first(tel.subscribe_health(), lambda h: h.is_armable, ARM_TIMEOUT_S,
                              "armable health")
        assert health.is_global_position_ok and health.is_home_position_ok
        times["arm_retry_s"] = await _mavsdk_arm(action, ActionError, ActionResult.COMMAND_DENIED)
        await action.set_takeoff_altitude(TAKEOFF_ALT_M)
        t0 = time.monotonic()
        await action.takeoff()
        if autopilot != "generic":  # ArduCopter's GUIDED (MAVSDK's OFFBOARD), PX4's TAKEOFF
            mode = await _first(tel.subscribe_flight_mode(), lambda m: True, 5.0, "flight mode")
            assert mode == (FlightMode.OFFBOARD if autopilot == "ardupilot"
                            else FlightMode.TAKEOFF)
        await _first(tel.subscribe_position(),
                     lambda p: abs(p.relative_altitude_m - TAKEOFF_ALT_M) < 0.5 * HOLD_TOL_M,
                     20.0, f"relative altitude near {TAKEOFF_ALT_M} m")
        times["climb_s"] = time.monotonic() - t0
        await asyncio.sleep(1.0)  # past the climb's overshoot: now it holds
        held = [p.relative_altitude_m for p in await _collect(tel.subscribe_position(), HOLD_S)]
        assert len(held) >= 2 * HOLD_S, f"only {len(held)} positions in {HOLD_S} s"
        assert max(abs(h - TAKEOFF_ALT_M) for h in held) < HOLD_TOL_M, held
        assert await _first(tel.subscribe_in_air(), lambda a: True, 10.0, "in-air state")

        t0 = time.monotonic()
        await action.land()
        await _first(tel.subscribe_armed(), lambda a: a is False, 30.0, "disarm after landing")
        times["land_s"] = time.monotonic() - t0
        pos = await _first(tel.subscribe_position(), lambda p: True, 5.0, "position")
        assert abs(pos.relative_altitude_m) < HOLD_TOL_M
        landed = await _first(tel.subscribe_landed_state(), lambda s: True, 10.0, "landed state")
        assert landed == LandedState.ON_GROUND
    return times


@pytest.mark.parametrize("stack", [{"autopilot": "ardupilot"}, {"autopilot": "generic"},
                                   {"autopilot": "px4"}],
                         ids=["ardupilot", "generic", "px4"], indirect=True)
def test_mavsdk_discovers_reads_telemetry_takes_off_holds_lands(stack):
    pytest.importorskip("mavsdk.asyncio",
                        reason="MAVSDK-Python 4 is not installed (pip install 'mavsdk>=4,<5')")
    t0 = time.monotonic()
    times = asyncio.run(asyncio.wait_for(_mavsdk_flight(stack.cfg.api_port, stack.cfg.autopilot),
                                       60.0))
    print(f"MAVSDK: {times}, {time.monotonic() - t0:.1f} s in all")


# pymavlink: guided targets ---------------------------------------------------------------
class _Gcs:
    """A ground station on pymavlink: listens where the FC sends its telemetry."""

    def __init__(self, port: int) -> None:
        from pymavlink import mavutil

        self.m = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255,
                                            source_component=190, dialect="common")
        self.texts: list[str] = []
        self.last: dict[str, object] = {}

    def recv(self, timeout_s: float):
        msg = self.m.recv_match(blocking=True, timeout=timeout_s)
        if msg is not None:
            self.last[msg.get_type()] = msg
            if msg.get_type() == "STATUSTEXT":
                self.texts.append(msg.text)
        return msg

    def wait(self, kind: str, accept, timeout_s: float, what: str, resend=None):
        """The first ``kind`` message that ``accept`` takes, within ``timeout_s``;
        ``resend()`` is called every 0.5 s meanwhile (a companion streams its targets)."""
        deadline = time.monotonic() + timeout_s
        next_send = time.monotonic() + 0.5
        while time.monotonic() < deadline:
            if resend is not None and time.monotonic() >= next_send:
                resend()
                next_send += 0.5
            msg = self.recv(0.1)
            if msg is not None and msg.get_type() == kind and accept(msg):
                return msg
        seen = self.last.get(kind)
        raise AssertionError(f"no {what} within {timeout_s} s; last {kind}: {seen}; "
                             f"texts: {self.texts[-8:]}")

    def watch(self, kind: str, seconds: float) -> list:
        """Every ``kind`` message for ``seconds``."""
        out, deadline = [], time.monotonic() + seconds
        while time.monotonic() < deadline:
            msg = self.recv(0.1)
            if msg is not None and msg.get_type() == kind:
                out.append(msg)
        return out

    def command(self, command: int, *params: float) -> int:
        p = list(params) + [0.0] * (7 - len(params))
        self.m.mav.command_long_send(1, 1, command, 0, *p)
        ack = self.wait("COMMAND_ACK", lambda a: a.command == command, 5.0, f"ack of {command}")
        return ack.result

    def position_target(self, z_m: float, mask: int = 0b110111111011) -> None:
        self.m.mav.set_position_target_local_ned_send(0, 1, 1, 1, mask, 0, 0, z_m,
                                                      0, 0, 0, 0, 0, 0, 0, 0)

    def attitude_target(self, roll_rad: float, pitch_rad: float, yaw_rad: float) -> None:
        from quadbase.rotations import euler_to_quat

        q = euler_to_quat(roll_rad, pitch_rad, yaw_rad)
        self.m.mav.set_attitude_target_send(0, 1, 1, 0b00000111, q, 0, 0, 0, 0.5)


def _altitude(msg) -> float:
    return -msg.z


def test_pymavlink_flies_guided_altitude_and_attitude_targets(stack):
    from pymavlink.dialects.v20 import common as mavlink

    M = mavlink
    g = _Gcs(stack.cfg.gcs_port)
    try:
        g.wait("HEARTBEAT", lambda h: h.get_srcSystem() == 1, 15.0, "heartbeat")
        g.m.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        t0 = time.monotonic()
        while g.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) != M.MAV_RESULT_ACCEPTED:
            assert time.monotonic() - t0 < ARM_TIMEOUT_S, g.texts[-5:]
            time.sleep(1.0)
        assert g.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, TAKEOFF_ALT_M) == 0
        # Taking off: ArduCopter's GUIDED on the wire, landed state TAKEOFF.
        g.wait("HEARTBEAT", lambda h: h.custom_mode == 4, 3.0, "GUIDED heartbeat")
        g.wait("EXTENDED_SYS_STATE", lambda s: s.landed_state == M.MAV_LANDED_STATE_TAKEOFF,
               3.0, "landed state TAKEOFF")
        g.wait("HEARTBEAT", lambda h: h.custom_mode == 5, 20.0,
               "LOITER after the take-off (COM_HOLD_MODE, with a position estimate)")
        # GUIDED with no target yet holds where it is.
        assert g.command(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 4) == 0
        held = [_altitude(p) for p in g.watch("LOCAL_POSITION_NED", 2.0)]
        assert held and max(abs(h - TAKEOFF_ALT_M) for h in held) < HOLD_TOL_M, held
        # An altitude target: followed, and streamed back as what the FC tracks.
        g.position_target(-5.0)
        g.wait("POSITION_TARGET_LOCAL_NED", lambda p: abs(p.z + 5.0) < 1e-3, 3.0,
               "position target z = -5")
        g.wait("LOCAL_POSITION_NED", lambda p: abs(_altitude(p) - 5.0) < 0.25, 15.0,
               "altitude 5 m")
        # An attitude target: roll 5 deg and a 40 deg heading; the altitude is held.
        def tilted():
            g.attitude_target(math.radians(5.0), 0.0, math.radians(40.0))

        tilted()
        g.wait("ATTITUDE", lambda a: abs(math.degrees(a.yaw) - 40.0) < 3.0
               and abs(math.degrees(a.roll) - 5.0) < 1.5, 6.0, "roll 5 deg, yaw 40 deg",
               resend=tilted)
        tracked = g.wait("ATTITUDE_TARGET", lambda a: True, 2.0, "attitude target",
                         resend=tilted)
        assert tracked.q == pytest.approx(list(_quat(5.0, 0.0, 40.0)), abs=1e-4)
        # The targets stop: after GUID_TIMEOUT (3 s) the FC levels, keeping the heading.
        g.wait("STATUSTEXT", lambda t: "timed out" in t.text, 6.0, "the attitude timeout")
        level = g.wait("ATTITUDE", lambda a: abs(math.degrees(a.roll)) < 1.5, 4.0,
                       "level again")
        assert abs(math.degrees(level.yaw) - 40.0) < 3.0
        # A bad target is refused with a reason and changes nothing.
        g.position_target(math.nan)
        g.wait("STATUSTEXT", lambda t: t.text.startswith("Position target refused"), 3.0,
               "the refusal")
        alts = [_altitude(p) for p in g.watch("LOCAL_POSITION_NED", 1.5)]
        assert alts and max(abs(a - 5.0) for a in alts) < HOLD_TOL_M, alts
        assert g.command(M.MAV_CMD_NAV_LAND) == 0
        g.wait("HEARTBEAT", lambda h: not h.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED, 30.0,
               "disarm after landing")
    finally:
        g.m.close()


def _quat(roll_deg: float, pitch_deg: float, yaw_deg: float):
    from quadbase.rotations import euler_to_quat

    return euler_to_quat(*(math.radians(a) for a in (roll_deg, pitch_deg, yaw_deg)))


# The flight log a ground-station tool reads --------------------------------------------
def test_a_lockstep_runs_tlog_holds_the_streams_per_simulated_second(tmp_path):
    """`quadsitl fly` (lockstep, faster than real time): flight.tlog has ATTITUDE at 20 Hz
    of simulated time, with timestamps that advance with simulated time."""
    from pymavlink import mavutil

    from quadsitl.runner import RunConfig
    from quadsitl.stack_runner import run_scenario_stack

    tlog = tmp_path / "flight.tlog"
    run = run_scenario_stack("report-altitude-step", RunConfig(), tmp_path / "run", tlog=tlog)
    sim_s = run.sim_stats["sim_time_s"]
    log = mavutil.mavlink_connection(str(tlog), dialect="common")
    stamps, counts = [], {}
    while (m := log.recv_match()) is not None:
        stamps.append(m._timestamp)
        counts[m.get_type()] = counts.get(m.get_type(), 0) + 1
    print(f"tlog: {sim_s:.1f} s simulated at {run.realtime_factor:.1f}x real time, {counts}")
    assert counts["ATTITUDE"] == pytest.approx(20.0 * sim_s, rel=0.02)
    assert counts["POSITION_TARGET_LOCAL_NED"] > 4.0 * (sim_s - 10.0)  # while flying
    assert stamps == sorted(stamps)
    assert stamps[-1] - stamps[0] == pytest.approx(sim_s, abs=0.1)
