"""The plant process (``python -m simulator``) over loopback UDP, the test playing the FC.

The slow tests start the real process on a free port and talk MAVLink 2 to it with
pymavlink as a PX4-style flight controller would (HEARTBEAT first, then one
HIL_ACTUATOR_CONTROLS per HIL_SENSOR). The others check the server's pure helpers.
"""

from __future__ import annotations

import json
import math
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import common as mavlink

from quadbase.geo import PX4_HOME, LocalProjection
from quadbase.hil_messages import BITS_ACCEL, BITS_BARO, BITS_GYRO, BITS_MAG
from quadbase.mavlink_frame import frame_v2
from quadsitl.stack import free_udp_port
from simulator.__main__ import main as sim_main
from simulator.build import build_plant
from simulator.hil_fields import hil_state_quaternion
from simulator.hil_server import (
    ServerConfig,
    build_server,
    decode_actuator_controls,
    sanitize_controls,
)
from simulator.sensors import isa_pressure_hpa

ROOT = Path(__file__).resolve().parents[2]
PERIOD_US = 4000  # 250 Hz
HOME_ALT_MM = round(PX4_HOME[2] * 1000)
G = 9.80665


# Helpers -------------------------------------------------------------------------------
class Sim:
    """``python -m simulator`` on a free port; killed (that process only) on exit."""

    def __init__(self, tmp_path: Path, *args: str) -> None:
        self.port = free_udp_port()
        self.stats_path = tmp_path / "stats.json"
        self.log_path = tmp_path / "sim.log"
        env = dict(os.environ, PYTHONPATH=str(ROOT))
        cmd = [sys.executable, "-m", "simulator", "--port", str(self.port),
               "--stats", str(self.stats_path), *args]
        self._log = open(self.log_path, "w")  # noqa: SIM115 - closed in close()
        self.proc = subprocess.Popen(cmd, cwd=ROOT, env=env, stdin=subprocess.DEVNULL,
                                     stdout=subprocess.DEVNULL, stderr=self._log)

    def stop(self, timeout_s: float = 5.0) -> int:
        """SIGTERM and wait (bounded); the exit status."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
        return self.proc.wait(timeout=timeout_s)

    def stats(self) -> dict:
        return json.loads(self.stats_path.read_text())

    def log(self) -> str:
        return self.log_path.read_text()

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(timeout=5)
        self._log.close()


@pytest.fixture
def start_sim(tmp_path):
    sims: list[Sim] = []

    def start(*args: str) -> Sim:
        folder = tmp_path / f"sim{len(sims)}"
        folder.mkdir()
        sim = Sim(folder, *args)
        sims.append(sim)
        return sim

    yield start
    for sim in sims:
        sim.close()


class FakeFC:
    """A flight controller played with pymavlink on its own UDP socket."""

    def __init__(self, port: int) -> None:
        self.addr = ("127.0.0.1", port)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
        self.rx = mavlink.MAVLink(None)
        self.rx.robust_parsing = True
        self.sensor = None  # the newest HIL_SENSOR received
        self.received: list = []  # every message received, in order

    def close(self) -> None:
        self.sock.close()

    def send(self, msg) -> None:
        self.sock.sendto(msg.pack(self.mav), self.addr)
        self.mav.seq = (self.mav.seq + 1) % 256

    def heartbeat(self, armed: bool = False) -> None:
        self.send(self.mav.heartbeat_encode(mavlink.MAV_TYPE_QUADROTOR,
                                            mavlink.MAV_AUTOPILOT_PX4, 128 if armed else 0, 0,
                                            mavlink.MAV_STATE_STANDBY))

    def recv(self, timeout_s: float, want: str | None = "HIL_SENSOR"):
        """Messages until one of type ``want`` (returned) or the timeout (None)."""
        deadline = time.monotonic() + timeout_s
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                return None
            self.sock.settimeout(left)
            try:
                data = self.sock.recv(65536)
            except TimeoutError:
                return None
            for m in self.rx.parse_buffer(data) or []:
                self.received.append(m)
                if m.get_type() == "HIL_SENSOR":
                    self.sensor = m
                if want is not None and m.get_type() == want:
                    return m

    def drain(self, quiet_s: float = 0.05) -> None:
        """Read for ``quiet_s`` without answering (the newest HIL_SENSOR is kept)."""
        self.recv(quiet_s, want=None)

    def hello(self, timeout_s: float = 15.0):
        """HEARTBEAT every 50 ms until the plant sends a HIL_SENSOR (it may still start)."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            self.heartbeat()
            m = self.recv(0.05)
            if m is not None:
                return m
        raise AssertionError("no HIL_SENSOR from the plant process")

    def reply(self, controls=(0.0, 0.0, 0.0, 0.0), armed: bool = True, lockstep: bool = True,
              time_usec: int | None = None) -> None:
        """HIL_ACTUATOR_CONTROLS as PX4 sends it (time_usec = the newest sample's)."""
        t = self.sensor.time_usec if time_usec is None else time_usec
        mode = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (
            mavlink.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0)
        ctrl = list(controls) + [0.0] * (16 - len(controls))
        self.send(self.mav.hil_actuator_controls_encode(t, ctrl, mode, 1 if lockstep else 0))

    def sync(self):
        """Connect and reach lockstep: after this, each `step` gets exactly one sample."""
        self.hello()
        self.reply(armed=False)  # the first reply ends the free run
        self.drain(0.1)  # free-run samples still in flight; the newest one waits
        return self.sensor

    def step(self, controls=(0.0,) * 4, armed: bool = True, timeout_s: float = 2.0):
        """Answer the newest sample; the next HIL_SENSOR (asserted to arrive)."""
        previous = self.sensor
        self.reply(controls, armed)
        m = self.recv(timeout_s)
        assert m is not None, f"no sample after the reply to t={previous.time_usec} us"
        return m

    def of_type(self, name: str) -> list:
        return [m for m in self.received if m.get_type() == name]


@pytest.fixture
def fc_for():
    fcs: list[FakeFC] = []

    def make(sim: Sim) -> FakeFC:
        fc = FakeFC(sim.port)
        fcs.append(fc)
        return fc

    yield make
    for fc in fcs:
        fc.close()


def cpu_seconds(pid: int) -> float:
    """User + system CPU time of a process [s] (Linux /proc)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


# Pure helpers --------------------------------------------------------------------------
@pytest.mark.parametrize("seq", [0, 1, 255])
@pytest.mark.parametrize("fields", [
    (0, 0.0, 0.0, -G, 0.0, 0.0, 0.0, 0.2, 0.0, 0.4, 955.0, 0.0, 488.0, 11.8, 0x1FFF, 0),
    (123456789012, 1.5, -2.0, -9.0, 0.1, -0.2, 0.3, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0x3F, 0),
    (4000, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0, 0),
])
def test_hil_sensor_frame_is_byte_identical_to_pymavlink(seq, fields):
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=200)
    mav.seq = seq
    expected = mav.hil_sensor_encode(*fields).pack(mav)
    cls = mavlink.MAVLink_hil_sensor_message
    assert frame_v2(cls.id, cls.crc_extra, cls.unpacker.pack(*fields), seq, 1, 200) == expected


@pytest.mark.parametrize("controls,mode,flags", [
    ([0.5, 0.6, 0.7, 0.8] + [0.0] * 12, 129, 1),
    ([0.0] * 16, 0, 0),  # all zero: the payload is truncated on the wire
    ([1.0] * 16, 1, 1),
])
def test_actuator_decoding_agrees_with_pymavlink(controls, mode, flags):
    fc = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    data = fc.hil_actuator_controls_encode(987654321, controls, mode, flags).pack(fc)
    ref = mavlink.MAVLink(None).parse_buffer(data)[0]
    t, f, ctrl, m = decode_actuator_controls(data)
    assert (t, f, list(ctrl), m) == (ref.time_usec, ref.flags, list(ref.controls), ref.mode)


def test_actuator_decoding_refuses_what_it_cannot_check():
    fc = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    good = fc.hil_actuator_controls_encode(1, [0.5] * 16, 129, 1).pack(fc)
    corrupt = bytearray(good)
    corrupt[12] ^= 0xFF
    heartbeat = fc.heartbeat_encode(0, 12, 0, 0, 0).pack(fc)
    for data in (corrupt, good[:-1], good + good, heartbeat, b"\x00" * 40, b""):
        assert decode_actuator_controls(data) is None


@pytest.mark.parametrize("controls,expected,nonfinite,clamped", [
    ([0.2, 0.4, 0.6, 0.8, 5.0], (0.2, 0.4, 0.6, 0.8), False, False),
    ([math.nan, 0.5, 0.5, 0.5], (0.0, 0.5, 0.5, 0.5), True, False),
    ([math.inf, -math.inf, 0.5, 0.5], (0.0, 0.0, 0.5, 0.5), True, False),
    ([-1.0, 1.5, 0.5, 0.5], (0.0, 1.0, 0.5, 0.5), False, True),
])
def test_controls_are_made_safe_for_the_plant(controls, expected, nonfinite, clamped):
    assert sanitize_controls(controls, 4) == (expected, nonfinite, clamped)


def test_ground_truth_at_rest_at_home_in_mavlink_units():
    proj = LocalProjection(*PX4_HOME)
    state = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    g = hil_state_quaternion(42, state, (0.0, 0.0, -G), proj, wind_ned_m_s=(3.0, 4.0, 0.0))
    assert (g.lat, g.lon, g.alt) == (round(PX4_HOME[0] * 1e7), round(PX4_HOME[1] * 1e7),
                                     HOME_ALT_MM)
    assert (g.xacc, g.yacc, g.zacc) == (0, 0, -1000)
    assert g.attitude_quaternion == (1.0, 0.0, 0.0, 0.0)
    assert g.true_airspeed == 500  # 5 m/s of wind past a vehicle at rest, in cm/s
    sigma = (1.0 - 0.0065 * PX4_HOME[2] / 288.15) ** 4.25588  # ISA density ratio
    assert g.ind_airspeed == pytest.approx(500 * math.sqrt(sigma), abs=1)  # 488 cm/s


def test_ground_truth_velocity_in_cm_s_saturates_at_int16():
    proj = LocalProjection(*PX4_HOME)
    state = (10.0, 0.0, -100.0, 1.25, -400.0, -2.0, 1.0, 0.0, 0.0, 0.0, 0.1, 0.2, 0.3)
    g = hil_state_quaternion(0, state, (0.0, 0.0, 0.0), proj)
    assert (g.vx, g.vy, g.vz) == (125, -32768, -200)
    assert g.alt == HOME_ALT_MM + 100_000
    assert g.lat > round(PX4_HOME[0] * 1e7)  # 10 m north
    assert (g.rollspeed, g.pitchspeed, g.yawspeed) == (0.1, 0.2, 0.3)


@pytest.mark.parametrize("argv,needle", [
    (["--rate", "abc"], "argument --rate"),
    (["--rate", "-5"], "argument --rate"),
    (["--wind", "1,2"], "argument --wind"),
    (["--turbulence", "gale"], "argument --turbulence"),
    (["--physics-rate", "600"], "must be a whole multiple of --rate 250"),
    (["--airframe", "no-such-frame"], "unknown airframe"),
    (["--home", "95,0,0"], "home_lat_deg"),
])
def test_bad_option_values_give_one_error_line_and_status_2(argv, needle, capsys):
    try:
        status = sim_main(argv)
    except SystemExit as exc:
        status = exc.code
    err = capsys.readouterr().err
    assert status == 2
    assert err.count("\n") == 1 and err.startswith("quad-sim: error: ") and needle in err


@pytest.mark.parametrize("fast_codec", [True, False])
def test_in_process_server_serves_both_codecs_alike(fast_codec):
    plant = build_plant(noise_free=True)
    server = build_server(plant, ServerConfig(port=0, duration_s=0.04, fast_codec=fast_codec))
    _, port = server.bind()
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    fc = FakeFC(port)
    try:
        fc.sync()
        while thread.is_alive():
            fc.reply((0.5,) * 4)
            fc.recv(0.2)
    finally:
        fc.close()
        thread.join(timeout=5)
        server.close()
    samples = fc.of_type("HIL_SENSOR")
    assert [m.time_usec for m in samples] == [PERIOD_US * k for k in range(10)]
    assert all(m.zacc == pytest.approx(-G, abs=1e-4) for m in samples)
    assert server.stats.samples_sent == 10 and server.stats.malformed_datagrams == 0


# End to end ----------------------------------------------------------------------------
@pytest.mark.slow
def test_samples_at_rest_are_in_px4_units(start_sim, fc_for):
    sim = start_sim("--noise-free")
    fc = fc_for(sim)
    m = fc.hello()
    assert (m.xacc, m.yacc) == pytest.approx((0.0, 0.0), abs=1e-6)
    assert m.zacc == pytest.approx(-G, abs=1e-4)
    assert (m.xgyro, m.ygyro, m.zgyro) == pytest.approx((0.0, 0.0, 0.0), abs=1e-6)
    assert m.abs_pressure == pytest.approx(isa_pressure_hpa(PX4_HOME[2]), abs=0.01)
    assert m.pressure_alt == pytest.approx(PX4_HOME[2], abs=0.1)
    assert m.temperature == pytest.approx(15.0 - 0.0065 * PX4_HOME[2], abs=0.01)
    assert math.hypot(m.xmag, m.ymag, m.zmag) == pytest.approx(0.48, rel=0.05)
    assert m.zmag > 0  # northern hemisphere: the field points down
    assert m.fields_updated == BITS_ACCEL | BITS_GYRO | BITS_MAG | BITS_BARO
    assert sim.stop() == 0


@pytest.mark.slow
def test_lockstep_sends_exactly_one_sample_per_reply(start_sim, fc_for):
    sim = start_sim()
    fc = fc_for(sim)
    sample = fc.sync()
    samples = []
    for _ in range(250):
        nxt = fc.step((0.5, 0.5, 0.5, 0.5))
        assert nxt.time_usec == sample.time_usec + PERIOD_US
        samples.append(nxt)
        sample = nxt
    fc.drain(0.3)  # no reply: the plant waits
    assert fc.sensor is sample
    fc.reply(time_usec=sample.time_usec - PERIOD_US)  # a late duplicate of the last reply
    fc.drain(0.3)
    assert fc.sensor is sample  # stale: it does not advance the plant
    bits = [s.fields_updated for s in samples]
    assert all(b & (BITS_ACCEL | BITS_GYRO) == BITS_ACCEL | BITS_GYRO for b in bits)
    assert sum(b & BITS_MAG == BITS_MAG for b in bits) == 100  # 100 Hz of 250 Hz
    assert sum(b & BITS_BARO == BITS_BARO for b in bits) == 50
    assert sim.stop() == 0
    stats = sim.stats()
    assert stats["replies"] >= 250
    assert stats["replies"] + stats["stale_replies"] == 250 + 2  # + sync + duplicate
    assert stats["late_samples"] == 0


@pytest.mark.slow
def test_disarmed_stays_on_the_ground_and_full_throttle_climbs(start_sim, fc_for):
    sim = start_sim("--noise-free")
    fc = fc_for(sim)
    fc.sync()
    fc.send(fc.mav.command_long_encode(0, 0, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                                       mavlink.MAVLINK_MSG_ID_HIL_STATE_QUATERNION, 5000,
                                       0, 0, 0, 0, 0))
    ack = fc.recv(2.0, want="COMMAND_ACK")
    assert ack is not None and ack.command == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED
    assert (ack.target_system, ack.target_component) == (1, 1)
    for _ in range(250):  # 1 s: full commands while disarmed
        s = fc.step((1.0,) * 4, armed=False)
    truth = fc.of_type("HIL_STATE_QUATERNION")
    assert 190 <= len(truth) <= 210  # every 5 ms of sim time
    assert {t.alt for t in truth} == {HOME_ALT_MM}
    assert s.pressure_alt == pytest.approx(PX4_HOME[2], abs=0.05)
    fc.received.clear()
    for _ in range(250):  # 1 s armed at full throttle: thrust-to-weight 2
        s = fc.step((1.0,) * 4, armed=True)
    alts = [t.alt for t in fc.of_type("HIL_STATE_QUATERNION")]
    assert all(b >= a for a, b in zip(alts, alts[1:]))
    assert alts[-1] - HOME_ALT_MM > 2000  # mm
    assert s.pressure_alt - PX4_HOME[2] > 2.0
    assert sim.stop() == 0


@pytest.mark.slow
def test_gps_comes_at_10_hz_of_sim_time(start_sim, fc_for):
    sim = start_sim("--busy-poll-us", "0")  # (and lockstep without the busy poll)
    fc = fc_for(sim)
    fc.sync()
    fc.received.clear()
    for _ in range(500):  # 2 s
        fc.step()
    gps = fc.of_type("HIL_GPS")
    times = [g.time_usec for g in gps]
    assert 19 <= len(gps) <= 20
    assert {b - a for a, b in zip(times, times[1:])} == {100_000}
    assert gps[-1].fix_type == 3
    assert gps[-1].alt == pytest.approx(HOME_ALT_MM, abs=3000)  # noisy, mm
    assert sim.stop() == 0


def _record(fc: FakeFC, start_us: int, stop_us: int) -> list:
    """Fly a time-scheduled FC (motors off, then armed at 0.7 from ``start_us``) and return
    the samples from ``start_us`` to ``stop_us``."""
    fc.hello()
    out = []
    while fc.sensor.time_usec < stop_us:
        t = fc.sensor.time_usec
        if t >= start_us:
            out.append(fc.sensor.get_payload())
        fc.reply((0.7,) * 4 if t >= start_us else (0.0,) * 4, armed=t >= start_us)
        assert fc.recv(2.0) is not None
    return out


@pytest.mark.slow
def test_runs_with_the_same_seed_are_identical(start_sim, fc_for):
    args = ("--seed", "7", "--wind", "1,0,0", "--turbulence", "light")
    sims = [start_sim(*args), start_sim(*args)]  # both start up at once
    runs = [_record(fc_for(sim), 300_000, 500_000) for sim in sims]
    assert len(runs[0]) == 50
    assert runs[0] == runs[1]


@pytest.mark.slow
def test_garbage_and_nan_commands_do_not_stop_it(start_sim, fc_for):
    sim = start_sim()
    fc = fc_for(sim)
    fc.sync()
    other = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        good = fc.mav.heartbeat_encode(0, 12, 0, 0, 0).pack(fc.mav)
        unknown = bytearray(good)
        unknown[7:10] = (0x50, 0xC3, 0x00)  # message id 50000
        for junk in (b"\x00garbage", good[:-3], bytes(unknown), os.urandom(300), b"\xfd"):
            fc.sock.sendto(junk, fc.addr)
            other.sendto(junk, fc.addr)
    finally:
        other.close()
    s = fc.step((math.nan, 0.5, math.inf, 0.5))
    s = fc.step((0.5, 0.5, 0.5, 0.5))
    assert s.zacc == pytest.approx(-G, abs=0.5)
    assert sim.stop() == 0
    stats = sim.stats()
    assert stats["malformed_datagrams"] >= 3  # the FC's own junk, parsed and counted
    assert stats["unknown_messages"] >= 1
    assert stats["stranger_datagrams"] == 5  # junk from elsewhere: dropped unread
    assert stats["nonfinite_controls"] == 1
    assert stats["peer_changes"] == 0  # garbage from elsewhere does not take the link


@pytest.mark.slow
def test_duration_stops_it_with_exact_counts(start_sim, fc_for):
    sim = start_sim("--duration", "0.2")
    fc = fc_for(sim)
    fc.hello()
    while sim.proc.poll() is None:
        fc.reply((0.3,) * 4)
        fc.recv(0.5)
    assert sim.proc.wait(timeout=5) == 0
    stats = sim.stats()
    assert stats["sim_time_s"] == pytest.approx(0.2)
    assert stats["samples_sent"] == 50  # t = 0 .. 0.196 s
    assert stats["mode"] == "lockstep"
    assert set(stats["cycle_us"]) == {"physics", "sensors", "encode", "send", "decode", "wait"}


@pytest.mark.slow
def test_sigterm_exits_0_promptly_and_writes_stats(start_sim, fc_for):
    sim = start_sim()
    fc = fc_for(sim)
    fc.sync()
    for _ in range(10):
        fc.step()
    t0 = time.monotonic()
    assert sim.stop(timeout_s=3.0) == 0
    assert time.monotonic() - t0 < 3.0
    stats = sim.stats()
    assert stats["replies"] >= 10 and stats["samples_sent"] >= 11
    assert "stopped" in sim.log()


@pytest.mark.slow
def test_sigterm_while_waiting_for_a_flight_controller(start_sim):
    sim = start_sim()
    deadline = time.monotonic() + 15
    while "listening on udp 127.0.0.1:" not in sim.log() and time.monotonic() < deadline:
        time.sleep(0.05)
    assert f"127.0.0.1:{sim.port}" in sim.log()
    assert sim.stop(timeout_s=3.0) == 0
    assert sim.stats()["samples_sent"] == 0


@pytest.mark.slow
def test_port_in_use_is_one_error_line_and_status_2(tmp_path):
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
        r = subprocess.run([sys.executable, "-m", "simulator", "--port", str(port)], cwd=ROOT,
                           env=dict(os.environ, PYTHONPATH=str(ROOT)), capture_output=True,
                           text=True, timeout=30)
    assert r.returncode == 2
    assert r.stderr == (f"quad-sim: error: UDP port {port} on 127.0.0.1 is in use "
                        "(another stack running?)\n")


@pytest.mark.slow
def test_a_silent_flight_controller_is_waited_for_without_spinning(start_sim, fc_for):
    sim = start_sim()
    fc = fc_for(sim)
    fc.sync()
    pending = fc.step()
    has_proc = Path(f"/proc/{sim.proc.pid}/stat").exists()
    cpu0 = cpu_seconds(sim.proc.pid) if has_proc else 0.0
    time.sleep(3.0)  # past the 1 s reply timeout and the 2 s dead-FC limit
    if has_proc:
        assert cpu_seconds(sim.proc.pid) - cpu0 < 0.3  # blocked, not busy
    fc.received.clear()
    fc.heartbeat()  # the FC is back: the pending sample comes again at once
    again = fc.recv(1.0)
    assert again is not None and again.time_usec == pending.time_usec
    fc.drain(0.1)  # earlier resends of the same sample
    assert fc.sensor.time_usec == pending.time_usec
    nxt = fc.step()
    assert nxt.time_usec == pending.time_usec + PERIOD_US
    log = sim.log()
    assert log.count("no datagram from the flight controller") == 1
    assert "flight controller back" in log
    assert sim.stop() == 0
    assert sim.stats()["late_samples"] == 1


@pytest.mark.slow
@pytest.mark.parametrize("args,lockstep_flag", [
    (("--realtime", "--fc-timeout", "0.2", "--epoch-time"), True),
    (("--fc-timeout", "0.2"), False),  # a lockstep plant facing an FC that is not
])
def test_wall_clock_pacing_holds_commands_then_spins_down(start_sim, fc_for, args,
                                                          lockstep_flag):
    sim = start_sim("--noise-free", *args)
    fc = fc_for(sim)
    first = fc.hello()
    if "--epoch-time" in args:
        assert abs(first.time_usec - time.time() * 1e6) < 10e6
    t0 = time.monotonic()
    while time.monotonic() - t0 < 0.5:  # replies at ~50 Hz, samples at 250 Hz
        fc.reply((1.0,) * 4, lockstep=lockstep_flag)
        fc.recv(0.02, want=None)
    climb = max(m.pressure_alt for m in fc.of_type("HIL_SENSOR")) - PX4_HOME[2]
    assert climb > 0.1  # full thrust held between the replies lifts it
    fc.received.clear()
    t0 = time.monotonic()
    fc.drain(0.6)  # no replies: samples keep coming, motors off after 0.2 s
    wall = time.monotonic() - t0
    samples = fc.of_type("HIL_SENSOR")
    n = len(samples)
    assert 0.6 * 250 * wall < n < 1.3 * 250 * wall
    assert {b.time_usec - a.time_usec for a, b in zip(samples, samples[1:])} == {PERIOD_US}
    assert sim.stop() == 0
    stats = sim.stats()
    assert stats["fc_timeouts"] == 1
    assert stats["jitter_us"]["samples"] > 0
    assert stats["fc_lockstep_flag"] is lockstep_flag


def _battery_at_samples(fc: FakeFC) -> list:
    """(sample index, BATTERY_STATUS) for each BATTERY_STATUS received: it travels in the
    datagram of the HIL_SENSOR that follows it."""
    out, pending = [], None
    for m in fc.received:
        if m.get_type() == "BATTERY_STATUS":
            pending = m
        elif m.get_type() == "HIL_SENSOR" and pending is not None:
            out.append((m.time_usec // PERIOD_US, pending))
            pending = None
    return out


@pytest.mark.slow
def test_battery_status_reports_the_plant_model_through_the_process(start_sim, fc_for):
    sim = start_sim()  # 5 Hz of sim time: one BATTERY_STATUS in 50 samples
    fc = fc_for(sim)
    k0 = fc.sync().time_usec // PERIOD_US  # on the ground, motors off until now
    command = 0.625  # exact in float32: the plant flies what the in-process plant flies
    for _ in range(300):
        fc.step((command,) * 4, armed=True)
    seen = [(k, m) for k, m in _battery_at_samples(fc) if k > k0]
    assert len(seen) == 6 and all(k % 50 == 0 for k, _ in seen)
    plant = build_plant()
    plant.motors_enabled = True
    steps = 0
    for k, m in seen:
        while steps < k - k0:
            plant.step(PERIOD_US * 1e-6, esc_commands=[command] * 4)
            steps += 1
        b = plant.battery_state
        assert [v for v in m.voltages if v != 0xFFFF] == [round(1000 * b.voltage_v / 3)] * 3
        assert m.current_battery == round(100 * b.current_a)
        assert m.battery_remaining == round(100 * b.state_of_charge)
        assert m.current_consumed == round(b.consumed_mah)
    assert seen[-1][1].current_battery > 100  # over 1 A: the motors draw (a small quad)
    assert seen[-1][1].voltages[0] < 4200  # the pack sags under load
    assert sim.stop() == 0
    assert sim.stats()["battery_sent"] >= 6


@pytest.mark.slow
def test_no_battery_status_when_switched_off(start_sim, fc_for):
    sim = start_sim("--battery-rate", "0")
    fc = fc_for(sim)
    fc.sync()
    for _ in range(100):
        fc.step()
    assert fc.of_type("BATTERY_STATUS") == []
    assert sim.stop() == 0 and sim.stats()["battery_sent"] == 0


@pytest.mark.slow
def test_real_time_replies_are_timed_against_their_samples(start_sim, fc_for):
    sim = start_sim("--realtime", "--noise-free")
    fc = fc_for(sim)
    fc.hello()
    answered = set()
    t0 = time.monotonic()
    while time.monotonic() - t0 < 1.0:  # answer every sample as it comes, as PX4 would
        if fc.sensor.time_usec not in answered:
            answered.add(fc.sensor.time_usec)
            fc.reply((0.0,) * 4, armed=False, lockstep=False)
        fc.recv(0.05)
    fc.reply((0.0,) * 4, armed=False, lockstep=False, time_usec=123)  # matches no sample
    fc.drain(0.1)
    assert sim.stop() == 0
    stats = sim.stats()
    lat = stats["latency_us"]
    assert lat["samples"] == len(answered) > 150  # ~250 in 1 s, each timed once
    assert stats["unmatched_replies"] == 1
    assert 0 < lat["p50"] <= lat["p99"] <= 10_000
    assert stats["jitter_us"]["p99"] is not None


# Strangers, faults, loss ---------------------------------------------------------------
def _command_long(fc: FakeFC, command: int, *params: float, target=(1, 200)) -> None:
    p = list(params) + [0.0] * (7 - len(params))
    fc.send(fc.mav.command_long_encode(*target, command, 0, *p))


def _ack(fc: FakeFC, command: int, timeout_s: float = 2.0):
    """The COMMAND_ACK for ``command`` (answering samples meanwhile, so lockstep goes on)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        for m in fc.of_type("COMMAND_ACK"):
            if m.command == command:
                return m
        fc.recv(0.05, want="COMMAND_ACK")
    return None


@pytest.mark.slow
def test_a_stranger_cannot_take_the_link_or_fly_the_motors(start_sim, fc_for):
    sim = start_sim("--noise-free")
    fc = fc_for(sim)
    fc.sync()
    stranger = fc_for(sim)
    for _ in range(20):  # valid MAVLink: heartbeats and a full-throttle, NaN command
        stranger.heartbeat(armed=True)
        stranger.reply((1.0, math.nan, 1.0, 1.0), time_usec=0) if stranger.sensor else \
            stranger.send(stranger.mav.hil_actuator_controls_encode(
                0, [1.0, math.nan, 1.0, 1.0] + [0.0] * 12, 128, 1))
    for _ in range(50):  # our FC keeps the vehicle on the ground, disarmed
        s = fc.step(armed=False)
    assert s.zacc == pytest.approx(-G, abs=1e-3)
    assert s.pressure_alt == pytest.approx(PX4_HOME[2], abs=0.05)
    assert stranger.recv(0.2) is None  # nothing was sent to the stranger
    assert sim.stop() == 0
    stats = sim.stats()
    assert stats["stranger_datagrams"] == 40
    assert stats["peer_changes"] == 0 and stats["nonfinite_controls"] == 0
    assert sim.log().count("not the flight controller") == 1  # logged once, not 40 times


@pytest.mark.slow
def test_a_new_flight_controller_takes_over_after_the_old_one_fell_silent(start_sim, fc_for):
    sim = start_sim()
    old = fc_for(sim)
    old.sync()
    pending = old.step()
    new = fc_for(sim)
    new.heartbeat()
    assert new.recv(0.3) is None  # the old FC is alive (talked within 2 s): locked
    time.sleep(2.3)  # the old FC is silent past the dead-FC limit
    m = new.hello(timeout_s=3.0)
    assert m.time_usec == pending.time_usec  # the pending sample, now sent to the new FC
    new.drain(0.1)
    nxt = new.step()
    assert nxt.time_usec == pending.time_usec + PERIOD_US
    assert sim.stop() == 0
    assert sim.stats()["peer_changes"] == 1
    assert "flight controller moved to" in sim.log()


FAILURE_UNIT_MOTOR, FAILURE_OFF, FAILURE_OK, INJECT = 101, 1, 0, 420


@pytest.mark.slow
def test_injected_motor_failure_acts_at_once_and_is_acknowledged(start_sim, fc_for):
    sim = start_sim("--noise-free")
    fc = fc_for(sim)
    fc.sync()
    _command_long(fc, INJECT, FAILURE_UNIT_MOTOR, FAILURE_OFF, 0)  # every motor off
    ack = _ack(fc, INJECT)
    assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED
    assert ack.target_system == 1 and ack.target_component == 1
    text = "".join(m.text for m in fc.of_type("STATUSTEXT"))
    assert text.startswith("Fault injected: motor index=0 efficiency=0.0; motor index=1"), text
    fc.drain(0.1)
    for _ in range(125):  # 0.5 s at full throttle with every motor failed: no lift
        s = fc.step((1.0,) * 4)
    assert s.pressure_alt == pytest.approx(PX4_HOME[2], abs=0.05)
    fc.received.clear()
    _command_long(fc, INJECT, FAILURE_UNIT_MOTOR, FAILURE_OK, 0)  # repaired
    assert _ack(fc, INJECT).result == mavlink.MAV_RESULT_ACCEPTED
    fc.drain(0.1)
    for _ in range(125):
        s = fc.step((1.0,) * 4)
    assert s.pressure_alt - PX4_HOME[2] > 0.2  # it climbs again
    assert sim.stop() == 0
    assert sim.stats()["faults_injected"] == 5  # four motors off, then one clear


@pytest.mark.slow
@pytest.mark.parametrize("params,result,needle", [
    ((999, 1, 0), mavlink.MAV_RESULT_UNSUPPORTED, "FAILURE_UNIT 999"),
    ((101, 1, 7), mavlink.MAV_RESULT_UNSUPPORTED, "4 motors"),
    ((4, 4, 0), mavlink.MAV_RESULT_UNSUPPORTED, "gps failure WRONG is not simulated"),
    ((math.nan, 1, 0), mavlink.MAV_RESULT_UNSUPPORTED, "integer"),
])
def test_impossible_failures_are_refused_with_the_reason(start_sim, fc_for, params, result,
                                                        needle):
    sim = start_sim()
    fc = fc_for(sim)
    fc.sync()
    _command_long(fc, INJECT, *params)
    ack = _ack(fc, INJECT)
    assert ack is not None and ack.result == result
    text = "".join(m.text for m in fc.of_type("STATUSTEXT"))  # 50-character chunks
    assert text.startswith("Fault refused") and needle in text, text
    assert sim.stop() == 0
    assert sim.stats()["faults_injected"] == 0


@pytest.mark.slow
def test_a_stranger_cannot_inject_failures(start_sim, fc_for):
    sim = start_sim()
    fc = fc_for(sim)
    fc.sync()
    stranger = fc_for(sim)
    _command_long(stranger, INJECT, FAILURE_UNIT_MOTOR, FAILURE_OFF, 0)
    assert stranger.recv(0.5, want="COMMAND_ACK") is None
    fc.step()
    assert sim.stop() == 0
    assert sim.stats()["faults_injected"] == 0


@pytest.mark.slow
def test_scheduled_fault_option_applies_at_its_time(start_sim, fc_for):
    sim = start_sim("--noise-free", "--fault", '0.1={"kind": "motor", "index": 0}')
    fc = fc_for(sim)
    fc.sync()
    for _ in range(30):
        fc.step()
    assert sim.stop() == 0
    assert sim.stats()["faults_injected"] == 1
    assert "fault at sim time 0.100 s: motor index=0" in sim.log()


@pytest.mark.slow
def test_drop_rate_loses_that_share_of_the_hil_datagrams(start_sim, fc_for):
    sim = start_sim("--realtime", "--drop-rate", "0.2", "--drop-seed", "3")
    fc = fc_for(sim)
    fc.hello()
    fc.received.clear()
    t0 = time.monotonic()
    replies = 0
    while time.monotonic() - t0 < 2.0:
        m = fc.recv(0.05)
        if m is not None:
            fc.reply((0.0,) * 4, armed=False)
            replies += 1
    n = len(fc.of_type("HIL_SENSOR"))
    assert sim.stop() == 0
    stats = sim.stats()
    assert stats["dropped_out"] == stats["samples_sent"] - n or abs(
        stats["dropped_out"] - (stats["samples_sent"] - n)) <= 3
    assert 0.15 < stats["dropped_out"] / stats["samples_sent"] < 0.25
    assert 0.15 < stats["dropped_in"] / replies < 0.25
    assert "test aid: losing 20 % of the HIL datagrams" in sim.log()


@pytest.mark.slow
@pytest.mark.parametrize("bind,note", [("127.0.0.1", "loopback only"),
                                       ("0.0.0.0", "reachable from the network")])
def test_the_plant_says_where_it_listens_and_who_can_reach_it(start_sim, bind, note):
    sim = start_sim("--bind", bind)
    deadline = time.monotonic() + 10
    while "listening" not in sim.log() and time.monotonic() < deadline:
        time.sleep(0.05)
    first = sim.log().splitlines()[0]
    assert f"listening on udp {bind}:{sim.port}, {note}" in first
    assert sim.stop() == 0
