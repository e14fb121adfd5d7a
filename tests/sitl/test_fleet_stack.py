"""``quadsitl up --vehicles 3`` in real time, as a user runs it: one MAVProxy on the
shared ground-station port sees the three systems and changes the mode of vehicle 2
alone, ``quad-gcs status --all`` lists them, ``quad-gcs --sysid 2`` commands vehicle 2
alone, MAVSDK connects to each vehicle on its own API port and all three take off,
hover and land at the same time; Ctrl-C stops every process.

The base ports are free 127.0.0.1 ports with room for the three instances above each
(`quadsitl.stack.free_udp_port_runs`);
the children ``up`` starts are recorded from ``/proc`` and any left at the end are
killed (`helpers.up_process.Up`).
"""

from __future__ import annotations

import asyncio
import math
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from helpers.mavproxy import ARM_TIMEOUT_S, MavProxy
from helpers.mavsdk_streams import first as _first
from helpers.up_process import ROOT, Up, alive

from quadsitl.stack import free_udp_port_runs

pytestmark = [pytest.mark.slow,
              pytest.mark.skipif(not Path("/proc/self/status").exists(),
                                 reason="watches the processes through /proc (Linux)")]

VEHICLES = 3
TAKEOFF_ALT_M = 2.5
HOLD_S = 3.0
HOLD_TOL_M = 0.6


def _quad_gcs(gcs_port: int, *args: str) -> str:
    """``quad-gcs --url udpin:127.0.0.1:PORT ARGS``, which must succeed; its stdout."""
    done = subprocess.run([sys.executable, "-m", "gcs", "--url", f"udpin:127.0.0.1:{gcs_port}",
                           "--timeout", "10", *args],
                          capture_output=True, text=True, timeout=60, cwd=ROOT)
    print(f"$ quad-gcs {' '.join(args)} -> {done.returncode}\n{done.stdout}{done.stderr}")
    assert done.returncode == 0, done.stderr
    return done.stdout


async def _fly(api_port: int, sysid: int) -> dict:
    """One vehicle through MAVSDK on its API port: arm, take off, hold, land."""
    from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
    from mavsdk.asyncio.plugins.action import ActionAsync, ActionError, ActionResult
    from mavsdk.asyncio.plugins.param import ParamAsync
    from mavsdk.asyncio.plugins.telemetry import TelemetryAsync

    config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(config) as mavsdk:
        await mavsdk.add_any_connection(f"udpin://127.0.0.1:{api_port}")
        system = await mavsdk.first_autopilot(timeout_s=20.0)
        tel, action = TelemetryAsync(system), ActionAsync(system)
        assert await ParamAsync(system).get_param_int("SYSID_THISMAV") == sysid
        await _first(tel.subscribe_health(), lambda h: h.is_armable, ARM_TIMEOUT_S + 10,
                     f"vehicle {sysid} armable")
        t0 = time.monotonic()
        while True:
            try:
                await action.arm()
                break
            except ActionError as exc:
                if exc.result != ActionResult.COMMAND_DENIED or \
                        time.monotonic() - t0 > ARM_TIMEOUT_S:
                    raise
            await asyncio.sleep(0.5)
        await action.set_takeoff_altitude(TAKEOFF_ALT_M)
        await action.takeoff()
        took_off = time.monotonic()
        await _first(tel.subscribe_position(),
                     lambda p: p.relative_altitude_m > TAKEOFF_ALT_M - 0.3, 25.0,
                     f"vehicle {sysid} at the take-off altitude")
        await asyncio.sleep(1.0)
        held: list[float] = []
        end = time.monotonic() + HOLD_S
        await _first(tel.subscribe_position(),
                     lambda p: held.append(p.relative_altitude_m) or time.monotonic() > end,
                     HOLD_S + 5.0, f"vehicle {sysid} hovering")
        await action.land()
        landing = time.monotonic()
        await _first(tel.subscribe_armed(), lambda a: a is False, 40.0,
                     f"vehicle {sysid} disarmed after landing")
        return {"took_off": took_off, "landing": landing, "landed": time.monotonic(),
                "held": held}


async def _fly_all(api_ports: list[int]) -> list[dict]:
    return list(await asyncio.gather(*(_fly(p, k + 1) for k, p in enumerate(api_ports))))


def test_three_vehicles_are_seen_by_one_mavproxy_and_fly_together_through_mavsdk(tmp_path):
    pytest.importorskip("mavsdk.asyncio", reason="MAVSDK-Python 4 is not installed")
    pytest.importorskip("MAVProxy.mavproxy", reason="MAVProxy is not installed")
    sim, gcs_bind, api_bind, api, gcs = free_udp_port_runs(5, VEHICLES)
    up = Up(["--vehicles", str(VEHICLES), "--sim-port", str(sim), "--gcs-bind-port",
             str(gcs_bind), "--gcs-port", str(gcs), "--api-bind-port", str(api_bind),
             "--api-port", str(api)])
    try:
        up.wait_for(lambda: f"{VEHICLES} vehicles up" in up.output
                    and "stops them all" in up.output)
        for k in range(VEHICLES):
            assert f"udpin://0.0.0.0:{api + k}" in up.output  # how to reach each one
        # One MAVProxy on the shared port sees every system, and commands one of them:
        # its command reaches all three (pymavlink answers every sender), two ignore it.
        mp = MavProxy(gcs, tmp_path, modules="param,mode")
        try:
            for k in range(VEHICLES):
                mp.expect(rf"Detected vehicle {k + 1}:1", 30.0)
            mp.expect(r"Set vehicle 2", 5.0, mp.send("vehicle 2"))
            mp.expect(r"DO_SET_MODE: ACCEPTED", 10.0, mp.send("mode GUIDED"))
        finally:
            mp.close()
        # quad-gcs lists the three: vehicle 2 alone in GUIDED.
        listed = _quad_gcs(gcs, "status", "--all", "--wait", "2")
        assert [line.split()[1:4:2] for line in listed.splitlines()] == [
            ["1", "ALT_HOLD"], ["2", "GUIDED"], ["3", "ALT_HOLD"]]
        # quad-gcs --sysid 2 puts it back, and only it.
        _quad_gcs(gcs, "--sysid", "2", "mode", "ALT_HOLD")
        listed = _quad_gcs(gcs, "status", "--all", "--wait", "1.5")
        assert [line.split()[3] for line in listed.splitlines()] == ["ALT_HOLD"] * VEHICLES
        # MAVSDK: each vehicle on its own API port; all in the air at once.
        flights = asyncio.run(asyncio.wait_for(
            _fly_all([api + k for k in range(VEHICLES)]), 150.0))
        up_at = max(f["took_off"] for f in flights)
        assert all(f["landing"] > up_at for f in flights), "not all in the air together"
        for k, f in enumerate(flights):
            assert f["held"] and max(abs(h - TAKEOFF_ALT_M) for h in f["held"]) < HOLD_TOL_M, \
                (k + 1, f["held"])
            assert all(math.isfinite(h) for h in f["held"])
        # Ctrl-C stops them all.
        up.proc.send_signal(signal.SIGINT)
        assert up.finish() == 0, up.output
        assert "quadsitl: stopped (SIGINT" in up.output
        assert len(up.children) == 2 * VEHICLES
        assert not [pid for pid in up.children if alive(pid)], "a child outlived up"
    finally:
        up.kill_all()
        print(up.output[-4000:])
