"""The plant process's server: a `Plant` served to a flight controller over MAVLink 2 / UDP.

It follows the conventions of PX4's simulators (``simulator_mavlink`` on the firmware
side, the Gazebo-classic ``mavlink_interface`` plugin on the simulator side), so a PX4
firmware could fly this plant and our flight controller could fly PX4's.

Link
    One UDP socket bound to 127.0.0.1:4560. The server waits for the flight controller's
    first MAVLink datagram (PX4 sends HEARTBEAT first) and then locks onto its address:
    datagrams from any other address (strangers) are counted, logged at most every
    `ServerConfig.stranger_log_s`, and dropped unread, so another sender cannot take the
    link, fly the motors or make them time out. A new flight controller (a restarted one
    on a new port) is accepted once the current one has been silent for
    `ServerConfig.dead_fc_s` (2 s), or at once with `ServerConfig.follow_any_fc` (the
    Gazebo plugin's rule: the latest sender of valid MAVLink).

Faults (MAV_CMD_INJECT_FAILURE, COMMAND_LONG 420, as PX4's ``failure`` command)
    From the locked flight controller only: param1 FAILURE_UNIT, param2 FAILURE_TYPE,
    param3 instance (param4..7 as `simulator.faults_mavlink`) are mapped with
    `simulator.faults_mavlink.fault_from_mavlink` and applied to the plant at once; the
    COMMAND_ACK says ACCEPTED, or UNSUPPORTED / DENIED with the reason in a STATUSTEXT.

Test aid: packet loss
    `ServerConfig.drop_rate` drops that fraction of the outgoing sensor datagrams and of
    the incoming HIL_ACTUATOR_CONTROLS at random (seeded), as a lossy link would. Meant
    for real-time mode; in lockstep every lost datagram costs a reply timeout.

Out (system 1, component 200 = MAV_COMP_ID_IMU, the ids PX4's Gazebo plugin uses)
    HIL_SENSOR every sensor period (PX4 units, ``fields_updated`` as `simulator.hil`),
    HIL_GPS at the GPS rate, HIL_STATE_QUATERNION (ground truth) only after the FC asks
    for message 115 with MAV_CMD_SET_MESSAGE_INTERVAL (PX4 asks for 5000 us) or
    MAV_CMD_REQUEST_MESSAGE, HEARTBEAT at 1 Hz of wall time (MAV_TYPE_GENERIC,
    MAV_AUTOPILOT_INVALID, as the Gazebo plugin's), COMMAND_ACK to every COMMAND_LONG
    addressed to it. BATTERY_STATUS (an extra that PX4's Gazebo plugin does not send:
    cell voltages, current, charge used, energy, remaining charge; `simulator.hil`) at
    `ServerConfig.battery_rate_hz` of simulated time (5 Hz) when the plant models a
    battery. The messages of one sample go out as one datagram of MAVLink frames (PX4
    parses a datagram frame after frame), HIL_GPS, HIL_STATE_QUATERNION and
    BATTERY_STATUS before HIL_SENSOR, so an FC that runs its cycle on HIL_SENSOR already
    has them; a resend repeats HIL_SENSOR alone.

In
    HIL_ACTUATOR_CONTROLS: ``controls[0..n-1]`` in [0, 1] are the ESC commands in the
    airframe's rotor order (PX4's quad-X order for the presets). Motors spin only while
    ``mode`` has MAV_MODE_FLAG_SAFETY_ARMED (128). A non-finite command (NaN, +-inf) is
    a fault, not a command: that motor gets 0 (stopped); a finite one outside [0, 1] is
    clamped. Both are counted; nothing non-finite reaches the plant.

Lockstep (default), as PX4's simulators
    After the first FC datagram the server free-runs: it sends samples at the sensor
    rate paced by the wall clock, the physics advancing with the motors off, until the
    first HIL_ACTUATOR_CONTROLS arrives. From then on each actuator reply advances the
    physics by exactly one sensor period and the next HIL_SENSOR goes out at once.

    ``flags`` bit 0 (HIL_ACTUATOR_CONTROLS_FLAGS_LOCKSTEP) is set by PX4 when its
    lockstep scheduler runs. A reply with the bit clear comes from an FC that runs on its
    own clock: lockstepping on it would make simulated time follow its output rate, so
    the server then paces with the wall clock as in real-time mode (logged once) and
    returns to lockstep when the bit comes back.

    Stale replies: a reply whose ``time_usec`` equals the time of an earlier sample than
    the newest one (PX4 stamps its reply with the lockstep clock, i.e. the time of the
    sample it answers) answers an old sample (the free-run overlap, a resent sample): its
    commands are kept but it does not advance the plant. ``time_usec`` 0 or a time that
    matches no sample counts as a reply to the newest sample.

    Timeouts (wall clock): a sample without a reply after `ServerConfig.reply_timeout_s`
    (1 s, the Gazebo plugin's poll timeout) is counted late and resent. After
    `ServerConfig.dead_fc_s` (2 s) without any datagram from the FC the server logs once
    and waits with a blocking receive (heartbeat and a resend once a second, no
    spinning); when the FC talks again the pending sample is resent at once.

Real-time mode
    Samples are paced by the wall clock (the jitter is measured), the last actuator
    command is held between replies, and the motors spin down if no actuator message
    came for `ServerConfig.fc_timeout_s` (0.5 s).

Timing (both modes): each HIL_ACTUATOR_CONTROLS is matched by its ``time_usec`` to the
recent HIL_SENSOR it answers; the time from that sample's first send to its first reply
goes into a latency histogram (`ServerStats`; replies that match nothing are counted).

``time_usec`` is simulation time in microseconds from 0 (or from the Unix time of the
first sample with ``epoch_time``), exactly ``k`` sensor periods at sample ``k``.

Robustness: every datagram is parsed on its own (a truncated frame never joins the
next one); malformed datagrams (bad prefix or CRC, truncated) and unknown message ids
are counted and dropped, and neither counts as the FC talking. COMMAND_LONGs other than
SET_MESSAGE_INTERVAL / REQUEST_MESSAGE for message 115 get MAV_RESULT_UNSUPPORTED (or
DENIED for another message id).

Performance (one lockstep cycle, 2-core VM; see `ServerStats`): the plant's own work is
physics 25-30 us (one RK4 step at the default 250 Hz), sensors 12-20 us, encoding 8-20
us (HIL_SENSOR, and HIL_STATE_QUATERNION every sample when the FC logs truth: computing
it costs more than framing it), decode 3-5 us; the rest is the UDP round trip and the
FC. Hence the hand-framed messages (`frame_v2`, `decode_actuator_controls`: 5x cheaper
than pymavlink's pack and parse_buffer, byte-identical), one datagram per sample, and
the adaptive busy poll (`ServerConfig.busy_poll_s`).
"""

from __future__ import annotations

import json
import logging
import math
import os
import random
import select
import socket
import struct
import time
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

from pymavlink.dialects.v20 import common as mavlink
from pymavlink.generator import mavcrc

from .faults import Fault, describe
from .faults_mavlink import (
    FAULT_EXTENSION_CMD,
    MAV_CMD_INJECT_FAILURE,
    Unsupported,
    fault_from_extension,
    fault_from_mavlink,
)
from .geo import LocalProjection
from .hil import (
    BatteryStatus,
    HilGps,
    PollChooser,
    battery_status,
    hil_gps,
    hil_sensor_fields,
    hil_state_quaternion_fields,
)
from .hil_config import JITTER_BIN_S, JITTER_BINS, ServerConfig, ServerStats

if TYPE_CHECKING:
    from .battery import Battery
    from .plant import Plant
    from .sensors import BaroSample, GpsSample, MagSample

Address = tuple[str, int]  # (host, port) of a UDP peer
Buffer = bytes | bytearray | memoryview

__all__ = [
    "JITTER_BINS",
    "JITTER_BIN_S",
    "HilServer",
    "ServerConfig",
    "ServerStats",
    "decode_actuator_controls",
    "frame_v2",
    "pack_battery_status",
    "pack_hil_gps",
    "sanitize_controls",
]

log = logging.getLogger("quad-sim")

SYSTEM_ID = 1
COMPONENT_ID = mavlink.MAV_COMP_ID_IMU  # 200, as PX4's Gazebo plugin
LOCKSTEP_FLAG = 1  # HIL_ACTUATOR_CONTROLS.flags bit 0
ARMED_FLAG = mavlink.MAV_MODE_FLAG_SAFETY_ARMED
GROUND_TRUTH_ID = mavlink.MAVLINK_MSG_ID_HIL_STATE_QUATERNION  # 115
_RECENT_SAMPLES = 256  # how far back a reply's time_usec is recognised as stale
_RECV_BUFFER = 65536


def sanitize_controls(controls: Sequence[float], n: int) -> tuple[tuple[float, ...], bool, bool]:
    """ESC commands in [0, 1] from the first ``n`` HIL_ACTUATOR_CONTROLS channels.

    Returns ``(commands, nonfinite, clamped)``: a non-finite value (NaN, +-inf) gives 0
    (motor stopped) and sets ``nonfinite``; a finite value outside [0, 1] is clamped and
    sets ``clamped``.
    """
    out: list[float] = []
    nonfinite = clamped = False
    for c in controls[:n]:
        if c - c != 0.0:  # NaN or +-inf
            nonfinite = True
            c = 0.0
        elif c < 0.0:
            clamped = True
            c = 0.0
        elif c > 1.0:
            clamped = True
            c = 1.0
        out.append(c)
    if len(out) < n:
        raise ValueError(f"controls need {n} channels, got {len(out)}")
    return tuple(out), nonfinite, clamped


# Hot-path codec ------------------------------------------------------------------------
# pymavlink spends ~5 us building and packing a HIL_SENSOR and ~7 us (parse_buffer) on
# one HIL_ACTUATOR_CONTROLS; framing them here from the MAVLink 2 wire format takes
# ~1 us each. Anything else, and any actuator datagram that is not exactly one unsigned
# MAVLink 2 frame with a good checksum, goes through pymavlink's parse_buffer. The
# flight controller has its own codec (`firmware_py.hil_link`): neither process imports
# the other, each stays plug-compatible with PX4's.

_crc16 = mavcrc.mcrf4xx or (lambda data, crc=0xFFFF: mavcrc.x25crc(data).crc)
_HIL_SENSOR = mavlink.MAVLink_hil_sensor_message
_HS_ID = _HIL_SENSOR.id
_HS_CRC_EXTRA = _HIL_SENSOR.crc_extra
_HS_PACK = _HIL_SENSOR.unpacker.pack
_GPS = mavlink.MAVLink_hil_gps_message
_GPS_PACK = _GPS.unpacker.pack
_GT = mavlink.MAVLink_hil_state_quaternion_message
_GT_PACK = _GT.unpacker.pack
_BAT = mavlink.MAVLink_battery_status_message
_BAT_PACK = _BAT.unpacker.pack
_ACT = mavlink.MAVLink_hil_actuator_controls_message
_ACT_ID = _ACT.id
_ACT_CRC_EXTRA = bytes((_ACT.crc_extra,))
_ACT_STRUCT = _ACT.unpacker  # time_usec, flags, controls[16], mode (wire order)
_ACT_LEN = _ACT_STRUCT.size
_CRC_STRUCT = struct.Struct("<H")


def frame_v2(msg_id: int, crc_extra: int, payload: bytes, seq: int,
             sysid: int = SYSTEM_ID, compid: int = COMPONENT_ID) -> bytes:
    """One unsigned MAVLink 2 frame: header, payload without trailing zeros, CRC.

    Byte for byte what pymavlink's ``pack`` produces for the same message and sequence.
    """
    body = payload.rstrip(b"\0") or b"\0"
    core = bytes((len(body), 0, 0, seq, sysid, compid,
                  msg_id & 0xFF, (msg_id >> 8) & 0xFF, msg_id >> 16)) + body
    return b"\xfd" + core + _CRC_STRUCT.pack(_crc16(core + bytes((crc_extra,))))


def decode_actuator_controls(data: Buffer) -> tuple[int, int, tuple[float, ...], int] | None:
    """(time_usec, flags, controls (16), mode) of a datagram holding exactly one unsigned
    MAVLink 2 HIL_ACTUATOR_CONTROLS with a valid checksum; None for anything else."""
    n = len(data)
    if n < 12 or data[0] != 0xFD or data[2] != 0 or data[7] != _ACT_ID or data[8] or data[9]:
        return None
    plen = data[1]
    if n != plen + 12 or plen > _ACT_LEN:
        return None
    raw = bytes(data)
    if _crc16(raw[1:10 + plen] + _ACT_CRC_EXTRA) != raw[10 + plen] | (raw[11 + plen] << 8):
        return None
    v = _ACT_STRUCT.unpack(raw[10:10 + plen] + bytes(_ACT_LEN - plen))
    return v[0], v[1], v[2:18], v[18]


def pack_hil_gps(g: HilGps) -> bytes:
    """HIL_GPS payload (wire order) from a `simulator.hil.HilGps`."""
    return _GPS_PACK(g.time_usec, g.lat, g.lon, g.alt, g.eph, g.epv, g.vel, g.vn, g.ve,
                     g.vd, g.cog, g.fix_type, g.satellites_visible, g.id, g.yaw)


def pack_battery_status(b: BatteryStatus) -> bytes:
    """BATTERY_STATUS payload (wire order) from a `simulator.hil.BatteryStatus`."""
    return _BAT_PACK(b.current_consumed, b.energy_consumed, b.temperature, *b.voltages,
                     b.current_battery, b.id, b.battery_function, b.type,
                     b.battery_remaining, b.time_remaining, b.charge_state,
                     *b.voltages_ext, b.mode, b.fault_bitmask)


class _Outbox:
    """The MAVLink object's file: each packed message goes out as one datagram."""

    def __init__(self, server: HilServer) -> None:
        self.server = server

    def write(self, buf: bytes) -> None:
        self.server._sendto(buf)


class HilServer:
    """Serve one `simulator.plant.Plant` (with a sensor suite) to a flight controller.

    Parameters
    ----------
    plant : Plant
        Reset, with ``sensors`` set; its physics rate must be a whole multiple of
        ``config.sensor_rate_hz``.
    config : ServerConfig
    wake_sock : socket.socket or None
        A non-blocking socket that becomes readable to interrupt a wait (the read end of
        a socket pair given to ``signal.set_wakeup_fd``); the signal handler calls
        `request_stop`.
    """

    def __init__(self, plant: Plant, config: ServerConfig | None = None,
                 wake_sock: socket.socket | None = None) -> None:
        self.plant = plant
        self.cfg = cfg = config or ServerConfig()
        if plant.sensors is None:
            raise ValueError("plant needs a sensor suite")
        if plant.n_rotors > 16:
            raise ValueError(f"HIL_ACTUATOR_CONTROLS has 16 channels, the airframe "
                             f"{plant.n_rotors} rotors")
        self.period_s = 1.0 / cfg.sensor_rate_hz
        n_sub = round(self.period_s / plant.dt_s)
        if n_sub < 1 or abs(n_sub * plant.dt_s - self.period_s) > 1e-9 * self.period_s:
            raise ValueError(
                f"physics rate {plant.config.physics_rate_hz:g} Hz must be a whole multiple "
                f"of the sensor rate {cfg.sensor_rate_hz:g} Hz")
        self.n_sub = n_sub
        self.h_s = self.period_s / n_sub
        self.period_us = 1e6 * self.period_s
        gps = plant.sensors.config.gps
        self.projection = LocalProjection(gps.home_lat_deg, gps.home_lon_deg,
                                          gps.home_alt_amsl_m)
        self.stats = ServerStats()
        self.wake_sock = wake_sock
        self.sock: socket.socket | None = None
        self.mav = mavlink.MAVLink(_Outbox(self), srcSystem=SYSTEM_ID, srcComponent=COMPONENT_ID)
        self.rx = mavlink.MAVLink(None)
        self.rx.robust_parsing = True
        self._buf = bytearray(_RECV_BUFFER)
        self._view = memoryview(self._buf)
        self._stop = False
        self._done = False
        self._peer: Address | None = None  # the flight controller, once it spoke
        self._k = 0  # index of the newest sample sent
        self._t0_us = 0
        self._last_mag: MagSample | None = None
        self._last_baro: BaroSample | None = None
        self._cmd = (0.0,) * plant.n_rotors
        self._armed = False
        self._got_actuators = False
        self._fc_lockstep = True
        self._gt_interval_us: float | None = None
        self._gt_next_us = 0.0
        now = time.perf_counter()
        self._sent_at = now
        self._answered = True
        self._late_counted = False
        self._last_sample = b""
        self._last_rx = now
        self._last_act = -math.inf
        self._fc_silent = False
        self._resend_at = math.inf
        self._next_hb = now
        self._deadline = now
        self._motors_timed_out = False
        self._reply_s = 0.0  # running mean of the time from a sample to its reply [s]
        self._sent_times = [-1.0] * _RECENT_SAMPLES  # first send of sample k, at k % N
        self._battery = plant.battery if cfg.battery_rate_hz > 0.0 else None
        self._battery_every = max(1, round(cfg.sensor_rate_hz / cfg.battery_rate_hz)) \
            if cfg.battery_rate_hz > 0.0 else 0
        self._progress_every = round(cfg.progress_period_s * cfg.sensor_rate_hz)
        self._serve0: float | None = None  # when the first sample went out
        self._poll = PollChooser()
        self._drop = random.Random(cfg.drop_seed) if cfg.drop_rate > 0.0 else None
        self._stranger_log_at = -math.inf
        self._strangers_logged = 0  # stranger_datagrams at the last log line
        self._next_stats = now
        self._scheduled: list[tuple[float, Fault]] = []  # (sim time [s], fault)
        self._text_id = 0  # STATUSTEXT id of the latest chunked text

    # Socket ----------------------------------------------------------------------------
    def bind(self) -> tuple[str, int]:
        """Create and bind the UDP socket; the bound (host, port). OSError on failure."""
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            sock.bind((self.cfg.host, self.cfg.port))
        except OSError:
            sock.close()
            raise
        sock.setblocking(False)
        self.sock = sock
        return sock.getsockname()[:2]

    def close(self) -> None:
        """Close the socket (idempotent)."""
        if self.sock is not None:
            self.sock.close()
            self.sock = None

    def request_stop(self) -> None:
        """Ask `run` to return at its next wake-up (safe from a signal handler)."""
        self._stop = True

    def _send_sensor(self, buf: bytes) -> None:
        """Send a sensor datagram (or lose it, with the ``drop_rate`` test aid)."""
        if self._drop is not None and self._drop.random() < self.cfg.drop_rate:
            self.stats.dropped_out += 1
            return
        self._sendto(buf)

    def _sendto(self, buf: bytes) -> None:
        sock, peer = self.sock, self._peer
        if sock is None or peer is None:
            raise RuntimeError("nothing to send to: not bound, or no flight controller yet")
        try:
            sock.sendto(buf, peer)
        except OSError as exc:  # e.g. ECONNREFUSED reported for an earlier datagram
            self.stats.send_errors += 1
            log.debug("send failed: %s", exc)

    # Main loop -------------------------------------------------------------------------
    @property
    def lockstep_active(self) -> bool:
        """True while samples wait for actuator replies (else paced by the wall clock)."""
        return self.cfg.lockstep and self._got_actuators and self._fc_lockstep

    def run(self) -> ServerStats:
        """Serve until stopped or ``duration_s`` of simulated time; the run's counters."""
        if self.sock is None:
            self.bind()
        wall0 = time.perf_counter()
        try:
            self._wait_for_fc()
            if not self._stop:
                now = time.perf_counter()
                self._t0_us = int(time.time() * 1e6) if self.cfg.epoch_time else 0
                self._deadline = now + self.period_s
                self._next_hb = now
                self._serve0 = now
                self._send_sample(now)
            while not (self._stop or self._done):
                if self.lockstep_active:
                    self._lockstep_wait()
                else:
                    self._paced_wait()
                if self.cfg.stats_path is not None and time.perf_counter() >= self._next_stats:
                    self._write_live_stats()
        finally:
            end = time.perf_counter()
            first = end if self._serve0 is None else self._serve0
            self.stats.wall_time_s = end - first
            self.stats.startup_wait_s = first - wall0
            self.stats.sim_time_s = self.plant.time_s
            blocking, spinning = self._poll.epochs
            self.stats.poll_epochs = {"blocking": blocking, "spinning": spinning}
        return self.stats

    def _wait_for_fc(self) -> None:
        while self._peer is None and not self._stop:
            self._pump(1.0)

    def _check_silence(self, now: float) -> bool:
        """True while the flight controller has been silent for ``dead_fc_s`` (logged once
        per episode)."""
        silent = now - self._last_rx >= self.cfg.dead_fc_s
        if silent and not self._fc_silent:
            self._fc_silent = True
            self.stats.fc_silences += 1
            log.warning("no datagram from the flight controller for %.1f s (sim time %.3f s):"
                        " waiting for it%s", now - self._last_rx, self.plant.time_s,
                        "" if self.cfg.follow_any_fc else
                        "; a new one may now take the link")
        return silent

    def live_stats(self) -> dict[str, Any]:
        """`ServerStats.to_dict` now, with the vehicle's state (``vehicle``)."""
        now = time.perf_counter()
        st, plant = self.stats, self.plant
        st.sim_time_s = plant.time_s
        st.wall_time_s = 0.0 if self._serve0 is None else now - self._serve0
        out = st.to_dict(self.cfg.lockstep)
        out["vehicle"] = {
            "sim_time_s": plant.time_s,
            "position_ned_m": [float(v) for v in plant.position_ned_m],
            "velocity_ned_m_s": [float(v) for v in plant.velocity_ned_m_s],
            "rotor_speeds_rad_s": [float(v) for v in plant.rotor_speeds_rad_s],
            "landed": bool(plant.landed),
            "motors_enabled": bool(self._armed and not self._motors_timed_out),
            "peer": list(self._peer[:2]) if self._peer is not None else None,
        }
        return out

    def _write_live_stats(self) -> None:
        """``stats_path`` rewritten atomically (readers never see half a file)."""
        path = self.cfg.stats_path
        if path is None:
            return
        self._next_stats = time.perf_counter() + self.cfg.stats_period_s
        tmp = f"{path}.tmp"
        try:
            with open(tmp, "w", encoding="utf-8") as f:
                json.dump(self.live_stats(), f)
            os.replace(tmp, path)
        except OSError as exc:
            log.debug("cannot write %s: %s", path, exc)

    def _lockstep_wait(self) -> None:
        cfg = self.cfg
        now = time.perf_counter()
        if now >= self._next_hb:
            self._heartbeat(now)
        silent = self._check_silence(now)
        if now >= self._resend_at:
            if not self._late_counted:
                self._late_counted = True
                self.stats.late_samples += 1
                level = logging.WARNING if self.stats.late_samples == 1 else logging.DEBUG
                log.log(level, "no reply to the sample at sim time %.3f s within %.1f s: "
                        "resending", self.plant.time_s, cfg.reply_timeout_s)
            self._resend(now, cfg.heartbeat_period_s if silent else cfg.reply_timeout_s)
        if silent:
            self._pump(min(self._resend_at, self._next_hb) - now)
            return
        if self._poll.spin and self._reply_s <= cfg.busy_poll_s and cfg.busy_poll_s > 0.0:
            spin = min(cfg.busy_poll_s, 1.5 * self._reply_s + 30e-6)
            if self._busy_poll(self._sent_at + spin):
                return
        wake = min(self._resend_at, self._next_hb, self._last_rx + cfg.dead_fc_s)
        self._pump(wake - time.perf_counter())

    def _busy_poll(self, until: float) -> bool:
        """Receive without blocking until ``until``; True if a datagram was handled."""
        sock, view, perf = self.sock, self._view, time.perf_counter
        if sock is None:
            raise RuntimeError("not bound: call bind() first")
        while True:
            try:
                n, addr = sock.recvfrom_into(view)
            except BlockingIOError:
                if perf() >= until:
                    return False
                continue
            except OSError as exc:
                log.debug("receive failed: %s", exc)
                return False
            self._datagram(view[:n], addr)
            self._drain()
            return True

    def _paced_wait(self) -> None:
        now = time.perf_counter()
        if now >= self._next_hb:
            self._heartbeat(now)
        if self._got_actuators or self._peer is not None:
            self._check_silence(now)
        if now < self._deadline:
            self._pump(min(self._deadline, self._next_hb) - now)
            return
        late = now - self._deadline
        st = self.stats
        st.add_jitter(late)
        if late > max(0.1, 5 * self.period_s):
            st.overruns += 1
            log.debug("%.1f ms behind the wall clock: resynchronising", late * 1e3)
            self._deadline = now
        self._deadline += self.period_s
        self._update_motor_timeout(now)
        self._advance(now)

    def _update_motor_timeout(self, now: float) -> None:
        timed_out = self._got_actuators and now - self._last_act > self.cfg.fc_timeout_s
        if timed_out and not self._motors_timed_out:
            self.stats.fc_timeouts += 1
            log.warning("no actuator message for %.1f s: motors off", self.cfg.fc_timeout_s)
        self._motors_timed_out = timed_out

    def _pump(self, timeout_s: float) -> None:
        """Block up to ``timeout_s`` for datagrams (or the wake fd); handle all queued."""
        sock, wake = self.sock, self.wake_sock
        if sock is None:
            raise RuntimeError("not bound: call bind() first")
        fds = [sock] if wake is None else [sock, wake]
        ready, _, _ = select.select(fds, [], [], max(0.0, timeout_s))
        if wake is not None and wake in ready:
            try:
                while wake.recv(512):
                    pass
            except OSError:  # BlockingIOError: drained
                pass
        if sock in ready:
            self._drain()

    def _drain(self) -> None:
        sock, view = self.sock, self._view
        if sock is None:
            raise RuntimeError("not bound: call bind() first")
        while not self._done:
            try:
                n, addr = sock.recvfrom_into(view)
            except BlockingIOError:
                return
            except OSError as exc:
                log.debug("receive failed: %s", exc)
                return
            self._datagram(view[:n], addr)

    # Incoming --------------------------------------------------------------------------
    def _datagram(self, data: Buffer, addr: Address) -> None:
        t_rx = time.perf_counter()
        st = self.stats
        st.datagrams_received += 1
        if addr != self._peer and self._is_stranger(addr, t_rx):
            return
        if self.cfg.fast_codec:
            act = decode_actuator_controls(data)
            if act is not None:
                st.decode_s += time.perf_counter() - t_rx
                if self._lose_actuators():
                    return
                if addr != self._peer or self._fc_silent:
                    self._from_fc(addr, t_rx, True)
                self._last_rx = t_rx
                self._actuators(*act, t_rx)
                return
        msgs = self._parse(data, addr)
        st.decode_s += time.perf_counter() - t_rx
        if not msgs:
            return
        has_act = any(m.get_msgId() == _ACT_ID for m in msgs)
        if has_act and self._lose_actuators():
            msgs = [m for m in msgs if m.get_msgId() != _ACT_ID]
            has_act = False
            if not msgs:
                return
        self._from_fc(addr, t_rx, has_act)
        for m in msgs:
            if self._done:
                return
            mid = m.get_msgId()
            if mid == _ACT_ID:
                self._actuators(m.time_usec, m.flags, m.controls, m.mode, t_rx)
            elif mid == mavlink.MAVLINK_MSG_ID_COMMAND_LONG:
                self._command(m)
            elif mid != mavlink.MAVLINK_MSG_ID_HEARTBEAT:
                st.ignored_messages += 1

    def _is_stranger(self, addr: Address, t_rx: float) -> bool:
        """True (counted, logged at most every ``stranger_log_s``) if a datagram from
        ``addr`` must be dropped unread: another address than the locked flight
        controller's while that one is alive (it talked within ``dead_fc_s``)."""
        cfg = self.cfg
        if self._peer is None or cfg.follow_any_fc or t_rx - self._last_rx >= cfg.dead_fc_s:
            return False
        st = self.stats
        st.stranger_datagrams += 1
        if t_rx - self._stranger_log_at >= cfg.stranger_log_s:
            n = st.stranger_datagrams - self._strangers_logged
            if self._strangers_logged == 0:
                log.warning("datagram from %s:%d, not the flight controller at %s:%d: "
                            "dropped (strangers are counted, logged at most every %g s)",
                            *addr[:2], *self._peer[:2], cfg.stranger_log_s)
            else:
                log.warning("%d datagrams from strangers dropped in the last %.0f s "
                            "(latest from %s:%d)", n, t_rx - self._stranger_log_at,
                            *addr[:2])
            self._stranger_log_at = t_rx
            self._strangers_logged = st.stranger_datagrams
        return True

    def _lose_actuators(self) -> bool:
        """The ``drop_rate`` test aid: True if this actuator message is lost."""
        if self._drop is not None and self._drop.random() < self.cfg.drop_rate:
            self.stats.dropped_in += 1
            return True
        return False

    def _parse(self, data: Buffer, addr: Address) -> list[Any]:
        """The valid messages of one datagram (pymavlink); bad and unknown ones are counted
        (an unknown message id cannot be checked, so it never counts as the FC talking)."""
        rx, st = self.rx, self.stats
        try:
            msgs = rx.parse_buffer(data) or []
        except Exception as exc:  # a datagram must never stop the loop
            log.debug("unparsable datagram from %s: %s", addr, exc)
            msgs = None
        bad = msgs is None or rx.buf_len() > 0  # an exception, or a truncated frame
        if bad:  # every datagram starts afresh
            rx.buf = bytearray()
            rx.buf_index = 0
            rx.expected_length = mavlink.HEADER_LEN_V1 + 2
        valid: list[Any] = []
        for m in msgs or ():
            if isinstance(m, mavlink.MAVLink_unknown):  # an id not in the dialect: no CRC
                st.unknown_messages += 1
            elif m.get_type() == "BAD_DATA":
                bad = True
            else:
                valid.append(m)
        if bad:
            st.malformed_datagrams += 1
            log.debug("malformed datagram from %s (%d bytes)", addr, len(data))
        return valid

    def _from_fc(self, addr: Address, t_rx: float, has_reply: bool) -> None:
        """Book-keeping for a datagram with valid MAVLink from ``addr``."""
        if addr != self._peer:
            if self._peer is None:
                log.info("flight controller at %s:%d", *addr[:2])
            else:
                self.stats.peer_changes += 1
                log.info("flight controller moved to %s:%d", *addr[:2])
            self._peer = addr
            if not self._answered and not has_reply:
                self._resend(t_rx, self.cfg.reply_timeout_s)
        if self._fc_silent:
            self._fc_silent = False
            log.info("flight controller back after %.1f s", t_rx - self._last_rx)
            if not self._answered and not has_reply:
                self._resend(t_rx, self.cfg.reply_timeout_s)
        self._last_rx = t_rx

    def _actuators(self, time_usec: int, flags: int, controls: Sequence[float], mode: int,
                   t_rx: float) -> None:
        """One HIL_ACTUATOR_CONTROLS: take its commands; in lockstep, advance if fresh."""
        st = self.stats
        st.actuator_messages += 1
        cmd, nonfinite, clamped = sanitize_controls(controls, self.plant.n_rotors)
        st.nonfinite_controls += nonfinite
        st.clamped_controls += clamped
        if nonfinite and st.nonfinite_controls == 1:
            log.warning("non-finite actuator command: that motor is stopped")
        self._cmd = cmd
        self._armed = bool(mode & ARMED_FLAG)
        self._last_act = t_rx
        self._time_reply(time_usec, t_rx)
        self._motors_timed_out = False
        fc_lockstep = bool(flags & LOCKSTEP_FLAG)
        if fc_lockstep != self._fc_lockstep or st.fc_lockstep_flag is None:
            if self.cfg.lockstep and not fc_lockstep:
                log.warning("the flight controller does not run lockstep (flags bit 0 "
                            "clear): pacing with the wall clock")
            elif self.cfg.lockstep and st.fc_lockstep_flag is False:
                log.info("the flight controller runs lockstep again")
            if self.cfg.lockstep and not fc_lockstep:  # paced from now on
                self._deadline = t_rx + self.period_s
            self._fc_lockstep = fc_lockstep
            st.fc_lockstep_flag = fc_lockstep
        first = not self._got_actuators
        self._got_actuators = True
        if not self.lockstep_active:
            return
        if first:
            log.info("first actuator reply at sim time %.3f s: lockstep", self.plant.time_s)
        if self._is_stale(time_usec):
            st.stale_replies += 1
            return
        if self._answered:  # no sample waits (a reply before the first sample)
            st.stale_replies += 1
            return
        self._answered = True
        self._resend_at = math.inf
        st.replies += 1
        wait = t_rx - self._sent_at
        st.wait_s += wait
        self._reply_s += 0.05 * (wait - self._reply_s)  # running mean of the reply time
        self._poll.cycle(t_rx)
        self._advance(t_rx)

    def _time_reply(self, time_usec: int, t_rx: float) -> None:
        """Latency of the first reply to the recent sample stamped ``time_usec``."""
        j = round((time_usec - self._t0_us) / self.period_us)
        slot = j % _RECENT_SAMPLES
        sent = self._sent_times[slot]
        if (sent < 0.0 or not self._k - _RECENT_SAMPLES < j <= self._k
                or self._t0_us + round(j * self.period_us) != time_usec):
            self.stats.unmatched_replies += 1
            return
        self._sent_times[slot] = -1.0
        self.stats.add_latency(t_rx - sent)

    def _is_stale(self, time_usec: int) -> bool:
        """True if ``time_usec`` is the time of one of the samples before the newest."""
        if not time_usec:
            return False
        j = round((time_usec - self._t0_us) / self.period_us)
        return (max(0, self._k - _RECENT_SAMPLES) <= j < self._k
                and self._t0_us + round(j * self.period_us) == time_usec)

    def _command(self, m: Any) -> None:
        if m.target_system not in (0, SYSTEM_ID) or m.target_component not in (0, COMPONENT_ID):
            self.stats.ignored_messages += 1
            return
        result = mavlink.MAV_RESULT_UNSUPPORTED
        if m.command == MAV_CMD_INJECT_FAILURE:
            result = self._inject_failure(m)
        elif m.command == FAULT_EXTENSION_CMD:
            result = self._fault_extension(m)
        elif m.command == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL:
            result = self._set_interval(m.param1, m.param2)
        elif m.command == mavlink.MAV_CMD_REQUEST_MESSAGE:
            result = mavlink.MAV_RESULT_DENIED
            if m.param1 == GROUND_TRUTH_ID:
                self._send_ground_truth(self._sample_time_us())
                result = mavlink.MAV_RESULT_ACCEPTED
        self.mav.send(self.mav.command_ack_encode(
            m.command, result, 0, 0, m.get_srcSystem(), m.get_srcComponent()))
        self.stats.acks_sent += 1

    def _inject_failure(self, m: Any) -> int:
        """MAV_CMD_INJECT_FAILURE from the flight controller: the MAV_RESULT; what was
        done (or why not) also goes back as a STATUSTEXT."""
        faults = fault_from_mavlink(m.param1, m.param2, m.param3, self.plant.n_rotors,
                                    (m.param4, m.param5, m.param6, m.param7))
        if isinstance(faults, Unsupported):
            return self._refuse_failure(mavlink.MAV_RESULT_UNSUPPORTED, faults.reason)
        try:
            texts = [self.inject_fault(f) for f in faults]
        except ValueError as exc:  # the plant cannot apply it (e.g. no battery model)
            return self._refuse_failure(mavlink.MAV_RESULT_DENIED, str(exc))
        self._statustext(mavlink.MAV_SEVERITY_INFO, "Fault injected: " + "; ".join(texts))
        return mavlink.MAV_RESULT_ACCEPTED

    def _fault_extension(self, m: Any) -> int:
        """This project's fault command (a gust, clearing faults: what
        MAV_CMD_INJECT_FAILURE cannot say; ``simulator.faults_mavlink``)."""
        try:
            fault = fault_from_extension((m.param1, m.param2, m.param3, m.param4, m.param5,
                                          m.param6, m.param7))
            text = self.inject_fault(fault)
        except ValueError as exc:
            return self._refuse_failure(mavlink.MAV_RESULT_UNSUPPORTED, str(exc))
        self._statustext(mavlink.MAV_SEVERITY_INFO, "Fault injected: " + text)
        return mavlink.MAV_RESULT_ACCEPTED

    def _refuse_failure(self, result: int, reason: str) -> int:
        self.stats.faults_refused += 1
        log.warning("MAV_CMD_INJECT_FAILURE refused: %s", reason)
        self._statustext(mavlink.MAV_SEVERITY_WARNING, "Fault refused: " + reason)
        return result

    def _statustext(self, severity: int, text: str) -> None:
        """STATUSTEXT to the flight controller; a text over 50 bytes goes in chunks of
        50 with one non-zero ``id`` and ``chunk_seq`` 0, 1, ... (MAVLink 2's rule; the
        last chunk is shorter than 50 bytes, or empty)."""
        data = text.encode("utf-8", "replace")
        if len(data) <= 50:
            self.mav.send(self.mav.statustext_encode(severity, data))
            return
        self._text_id = self._text_id % 0xFFFF + 1
        chunks = [data[i:i + 50] for i in range(0, len(data), 50)]
        if len(chunks[-1]) == 50:
            chunks.append(b"")
        for k, chunk in enumerate(chunks):
            self.mav.send(self.mav.statustext_encode(severity, chunk, self._text_id, k))

    def inject_fault(self, fault: Fault | dict[str, Any]) -> str:
        """Put ``fault`` (`simulator.faults`, or its dict form) in force now; its
        description. ValueError (nothing changed) if the plant cannot apply it."""
        text = self.plant.inject_fault(fault)
        self.stats.faults_injected += 1
        log.info("fault at sim time %.3f s: %s", self.plant.time_s, text)
        return text

    def schedule_fault(self, at_s: float, fault: Fault) -> None:
        """Inject ``fault`` when simulated time reaches ``at_s`` [s] (checked now)."""
        self.plant.faults.check(fault)
        self._scheduled.append((float(at_s), fault))
        self._scheduled.sort(key=lambda item: item[0])

    def _due_faults(self) -> None:
        while self._scheduled and self._scheduled[0][0] <= self.plant.time_s + 1e-9:
            _, fault = self._scheduled.pop(0)
            try:
                self.inject_fault(fault)
            except ValueError as exc:
                self.stats.faults_refused += 1
                log.warning("scheduled fault %s not applied: %s", describe(fault), exc)

    def _set_interval(self, message_id: float, interval_us: float) -> int:
        """MAV_CMD_SET_MESSAGE_INTERVAL: only HIL_STATE_QUATERNION (115) can be set."""
        if message_id != GROUND_TRUTH_ID or not math.isfinite(interval_us):
            return mavlink.MAV_RESULT_DENIED
        if interval_us < 0:
            self._gt_interval_us = None
            log.info("ground truth (HIL_STATE_QUATERNION) off")
        else:
            self._gt_interval_us = interval_us if interval_us > 0 else self.period_us
            self._gt_next_us = self._sample_time_us()
            log.info("ground truth (HIL_STATE_QUATERNION) every %.0f us of sim time",
                     self._gt_interval_us)
        return mavlink.MAV_RESULT_ACCEPTED

    # Outgoing --------------------------------------------------------------------------
    def _sample_time_us(self) -> int:
        return self._t0_us + round(self._k * self.period_us)

    def _advance(self, now: float) -> None:
        """Physics for one sensor period with the held commands, then the next sample."""
        t0 = time.perf_counter()
        plant = self.plant
        plant.motors_enabled = self._armed and not self._motors_timed_out
        h = self.h_s
        plant.step(h, esc_commands=self._cmd)
        for _ in range(self.n_sub - 1):
            plant.step(h)
        self._k += 1
        if self._scheduled:
            self._due_faults()
        t1 = time.perf_counter()
        self.stats.physics_s += t1 - t0
        if self._progress_every and self._k % self._progress_every == 0:
            st = self.stats
            serve0 = t1 if self._serve0 is None else self._serve0  # set before any step
            st.progress.append([plant.time_s, t1 - serve0,
                                st.physics_s + st.sensors_s + st.encode_s + st.decode_s])
        if self.cfg.duration_s is not None and \
                self._k * self.period_s >= self.cfg.duration_s - 1e-9:
            self._done = True
            return
        if t1 >= self._next_hb:
            self._heartbeat(t1)
        self._send_sample(t1)

    def _send_sample(self, t_start: float) -> None:
        """Read the sensors at the current state and send what is due in one datagram:
        HIL_GPS, HIL_STATE_QUATERNION and BATTERY_STATUS when due, HIL_SENSOR last."""
        st = self.stats
        plant = self.plant
        t_us = self._sample_time_us()
        readings = plant.read_sensors(self.period_s)
        t1 = time.perf_counter()
        frames: list[bytes] = []
        if readings.gps is not None:
            frames.append(self._gps_frame(t_us, readings.gps))
            st.gps_sent += 1
        if self._gt_interval_us is not None and t_us >= self._gt_next_us:
            frames.append(self._ground_truth_frame(t_us))
            while self._gt_next_us <= t_us:
                self._gt_next_us += self._gt_interval_us
        battery = self._battery
        if battery is not None and self._k % self._battery_every == 0:
            frames.append(self._battery_frame(battery))
        if readings.mag is not None:
            self._last_mag = readings.mag
        if readings.baro is not None:
            self._last_baro = readings.baro
        fields = hil_sensor_fields(t_us, readings, self._last_mag, self._last_baro)
        if self.cfg.fast_codec:
            buf = self._frame(_HS_ID, _HS_CRC_EXTRA, _HS_PACK(*fields))
        else:
            buf = self._pack(self.mav.hil_sensor_encode(*fields))
        datagram = b"".join(frames) + buf if frames else buf
        t2 = time.perf_counter()
        self._send_sensor(datagram)
        t3 = time.perf_counter()
        st.samples_sent += 1
        st.sensors_s += t1 - t_start
        st.encode_s += t2 - t1
        st.send_s += t3 - t2
        self._last_sample = buf  # a resend repeats HIL_SENSOR alone
        self._sent_at = t3
        self._sent_times[self._k % _RECENT_SAMPLES] = t3
        self._answered = False
        self._late_counted = False
        self._resend_at = t3 + self.cfg.reply_timeout_s

    def _frame(self, msg_id: int, crc_extra: int, payload: bytes) -> bytes:
        """A hand-framed message with the next sequence number."""
        mav = self.mav
        buf = frame_v2(msg_id, crc_extra, payload, mav.seq)
        mav.seq = (mav.seq + 1) & 0xFF
        return buf

    def _pack(self, msg: Any) -> bytes:
        """A pymavlink-packed message with the next sequence number."""
        buf = msg.pack(self.mav)
        self.mav.seq = (self.mav.seq + 1) & 0xFF
        return buf

    def _gps_frame(self, t_us: int, gps: GpsSample) -> bytes:
        g = hil_gps(t_us, gps)
        if self.cfg.fast_codec:
            return self._frame(_GPS.id, _GPS.crc_extra, pack_hil_gps(g))
        return self._pack(self.mav.hil_gps_encode(
            g.time_usec, g.fix_type, g.lat, g.lon, g.alt, g.eph, g.epv, g.vel, g.vn, g.ve,
            g.vd, g.cog, g.satellites_visible, g.id, g.yaw))

    def _ground_truth_frame(self, t_us: int) -> bytes:
        plant = self.plant
        f = hil_state_quaternion_fields(t_us, plant.state, plant.specific_force_frd_m_s2(),
                                        self.projection, plant.wind_ned_m_s)
        self.stats.ground_truth_sent += 1
        if self.cfg.fast_codec:
            return self._frame(_GT.id, _GT.crc_extra, _GT_PACK(*f))
        return self._pack(self.mav.hil_state_quaternion_encode(f[0], f[1:5], *f[5:]))

    def _battery_frame(self, battery: Battery) -> bytes:
        b = battery_status(battery.reading(), battery.spec)
        self.stats.battery_sent += 1
        if self.cfg.fast_codec:
            return self._frame(_BAT.id, _BAT.crc_extra, pack_battery_status(b))
        return self._pack(self.mav.battery_status_encode(*b))

    def _resend(self, now: float, next_in_s: float) -> None:
        self.stats.resends += 1
        self._send_sensor(self._last_sample)
        self._resend_at = now + next_in_s

    def _send_ground_truth(self, t_us: int) -> None:
        self._sendto(self._ground_truth_frame(t_us))

    def _heartbeat(self, now: float) -> None:
        self.mav.send(self.mav.heartbeat_encode(
            mavlink.MAV_TYPE_GENERIC, mavlink.MAV_AUTOPILOT_INVALID, 0, 0,
            mavlink.MAV_STATE_ACTIVE))
        self.stats.heartbeats_sent += 1
        self._next_hb = now + self.cfg.heartbeat_period_s

