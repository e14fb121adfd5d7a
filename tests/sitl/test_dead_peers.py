"""Dead, stalled, restarted and lossy peers of a hovering real-time stack.

Real processes on free 127.0.0.1 ports (``quadsitl.hover_check.HoveringStack``): the
vehicle hovers at 2 m, then one process is killed with SIGKILL (a crash: nothing is
flushed or said) and later started again, or the plant loses 20 % of the HIL datagrams.
What is checked is what a user sees: the plant's own state (its live stats: position,
motors), the flight controller's STATUSTEXTs and heartbeat on the ground-station link,
and whether the processes are alive and answer each other again.
"""

from __future__ import annotations

import time

import pytest
from helpers.waiting import wait_until
from pymavlink import mavutil

from quadsitl.hover_check import HoveringStack

pytestmark = pytest.mark.slow

SIM_TIMEOUT_S = 0.5  # quad-fc --sim-timeout default: the plant is reported lost
SIM_CUT_S = 2.0  # quad-fc --sim-cut default: the motors are cut
LOSS_BOUND_M = 0.3


def _text_after(hs: HoveringStack, t0: float, needle: str):
    return next((t for t, _, text in hs.texts if t >= t0 and needle in text), None)


def _answered(hs: HoveringStack) -> int:
    stats = hs.plant_stats()
    return stats["latency_us"]["samples"] if stats else 0


def _armed(hs: HoveringStack) -> bool:
    hb = hs.conn.messages.get("HEARTBEAT")
    return bool(hb and hb.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED)


def test_a_killed_fc_lets_the_vehicle_fall_and_a_restarted_one_rejoins(tmp_path):
    with HoveringStack(tmp_path) as hs:
        hs.hover(2.0, settle_s=2.0)
        up = hs.fresh_plant_stats()["vehicle"]
        assert -up["position_ned_m"][2] == pytest.approx(2.0, abs=0.3)
        hs.stack.kill("fc")
        t_kill = time.monotonic()

        def on_ground():
            v = hs.fresh_plant_stats()["vehicle"]
            return v if v["landed"] else None

        down = wait_until(on_ground, 5.0)
        fall_s = time.monotonic() - t_kill
        assert down is not None, hs.log_text()[-2000:]
        # motors off after the plant's 0.5 s FC timeout, then a free fall from 2 m (0.64 s)
        assert 0.9 < fall_s < 4.0
        assert not down["motors_enabled"]
        assert max(down["rotor_speeds_rad_s"]) < 50.0  # spun down
        assert hs.stack.alive()["sim"]
        assert "no actuator message for 0.5 s: motors off" in hs.log_text()
        answered = _answered(hs)
        hs.stack.restart("fc")
        assert wait_until(lambda: _answered(hs) > answered + 250, 20.0), hs.log_text()[-2000:]
        assert hs.stack.alive() == {"sim": True, "fc": True}
        assert "Traceback" not in hs.log_text()


def test_a_killed_plant_is_reported_the_motors_cut_and_a_restarted_one_rejoins(tmp_path):
    with HoveringStack(tmp_path) as hs:
        hs.hover(2.0, settle_s=2.0)
        assert _armed(hs)
        hs.stack.kill("sim")
        t_kill = time.monotonic()
        lost = wait_until(lambda: _text_after(hs, t_kill, "Simulator lost"), 3.0)
        assert lost is not None, hs.log_text()[-2000:]
        detect_s = lost - t_kill
        cut = wait_until(lambda: _text_after(hs, t_kill, "Failsafe: no sensor data"), 4.0)
        assert cut is not None, hs.log_text()[-2000:]
        cut_s = cut - t_kill
        print(f"plant death: reported after {detect_s:.2f} s, motors cut after {cut_s:.2f} s")
        # timed from the last sample, which left a few ms before the kill
        assert SIM_TIMEOUT_S - 0.05 <= detect_s < SIM_TIMEOUT_S + 0.5
        assert SIM_CUT_S - 0.05 <= cut_s < SIM_CUT_S + 0.5
        assert wait_until(lambda: not _armed(hs), 3.0)
        assert hs.stack.alive()["fc"]
        (tmp_path / "sim_stats.json").unlink()  # the dead plant's last word
        t_restart = time.monotonic()
        hs.stack.restart("sim")
        assert wait_until(lambda: _answered(hs) > 250, 15.0), hs.log_text()[-2000:]
        assert wait_until(lambda: _text_after(hs, t_restart, "Simulator restarted"), 3.0)
        assert hs.stack.alive() == {"sim": True, "fc": True}
        # a new vehicle on the ground: the restarted estimator says so
        assert wait_until(lambda: abs(hs.altitude_m() or 9.0) < 0.3, 5.0), hs.altitude_m()
        assert "Traceback" not in hs.log_text()


def test_hover_holds_with_a_fifth_of_the_hil_datagrams_lost(tmp_path):
    with HoveringStack(tmp_path, sim_args=["--drop-rate", "0.2", "--drop-seed", "1"]) as hs:
        hs.hover(2.0)
        before = hs.fresh_plant_stats()
        with hs.watch(reference_alt_m=2.0) as w:
            time.sleep(20.0)
        after = hs.fresh_plant_stats()
        print(f"20 % HIL loss: largest deviation from 2 m over 20 s: {w.max_deviation_m:.3f} m")
        sent = after["samples_sent"] - before["samples_sent"]
        lost = after["dropped_out"] - before["dropped_out"]
        assert 0.17 < lost / sent < 0.23  # the loss really happened
        assert w.max_deviation_m < LOSS_BOUND_M
        assert w.longest_gap_s < 1.0
        assert hs.stack.alive() == {"sim": True, "fc": True}
