"""The plant process's server: a `Plant` served to a flight controller over MAVLink 2 / UDP.

It follows the conventions of PX4's simulators (``simulator_mavlink`` on the firmware
side, the Gazebo-classic ``mavlink_interface`` plugin on the simulator side), so a PX4
firmware could fly this plant and our flight controller could fly PX4's.

One UDP socket bound to 127.0.0.1:4560 and one thread: :class:`HilServer` owns the
socket, the state of the link and the loop (wait for the flight controller, then the
lockstep or real-time scheduler until stopped or ``duration_s`` of simulated time). Its
parts, each with the rules it keeps:

* `simulator.hil_peer` - incoming datagrams, the lock onto one flight controller,
  strangers, silence, the packet-loss test aid;
* `simulator.hil_schedulers` - lockstep on the FC's replies (stale and late replies,
  the adaptive busy poll) or real-time pacing, and the actuator commands taken;
* `simulator.hil_sampler` - one physics period and the datagram of its sample
  (HIL_SENSOR, HIL_GPS, HIL_STATE_QUATERNION, BATTERY_STATUS), heartbeats, resends;
* `simulator.hil_commands` - COMMAND_LONG: MAV_CMD_INJECT_FAILURE (420), this
  project's fault extension (MAV_CMD_USER_1, 31010), the ground-truth stream; faults
  scheduled on simulated time;
* `simulator.hil_stats` - the counters' times and the live view (``--stats-every``);
* `simulator.hil_codec` - the hand-framed hot messages and the actuator-command rule;
* `simulator.hil_config` - `ServerConfig` and `ServerStats` (pure data).

Performance (one lockstep cycle, 2-core VM; see `ServerStats`): the plant's own work is
physics 25-30 us (one RK4 step at the default 250 Hz), sensors 12-20 us, encoding 8-20
us (HIL_SENSOR, and HIL_STATE_QUATERNION every sample when the FC logs truth: computing
it costs more than framing it), decode 3-5 us; the rest is the UDP round trip and the
FC. Hence the hand-framed messages (`frame_v2`, `decode_actuator_controls`: 5x cheaper
than pymavlink's pack and parse_buffer, byte-identical), one datagram per sample, and
the adaptive busy poll (`ServerConfig.busy_poll_s`).
"""

from __future__ import annotations

import logging
import math
import random
import select
import socket
import time
from collections.abc import Callable
from typing import TYPE_CHECKING

from pymavlink.dialects.v20 import common as mavlink

from quadbase.geo import LocalProjection
from quadbase.poll_chooser import PollChooser

from .hil_codec import (
    COMPONENT_ID,
    SYSTEM_ID,
    decode_actuator_controls,
    pack_battery_status,
    pack_hil_gps,
    sanitize_controls,
)
from .hil_commands import CommandsMixin
from .hil_config import JITTER_BIN_S, JITTER_BINS, ServerConfig, ServerStats
from .hil_peer import Address, PeerMixin
from .hil_sampler import SamplerMixin
from .hil_schedulers import RECENT_SAMPLES, SchedulerMixin
from .hil_stats import StatsMixin

if TYPE_CHECKING:
    from quadbase.faults import Fault

    from .plant import Plant
    from .sensors import BaroReading, MagReading

__all__ = [
    "JITTER_BINS",
    "JITTER_BIN_S",
    "HilServer",
    "ServerConfig",
    "ServerStats",
    "decode_actuator_controls",
    "pack_battery_status",
    "pack_hil_gps",
    "sanitize_controls",
]

log = logging.getLogger("quad-sim")

_RECV_BUFFER = 65536


class _Outbox:
    """The MAVLink object's file: each packed message goes out as one datagram."""

    def __init__(self, server: HilServer) -> None:
        self.server = server

    def write(self, buf: bytes) -> None:
        self.server._sendto(buf)


class HilServer(PeerMixin, SchedulerMixin, SamplerMixin, CommandsMixin, StatsMixin):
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
    stop_check : callable(now_s: float) -> bool, or None
        Called with the wall time [s, ``time.perf_counter``] at every wake-up of the
        loop (at least once a second); True stops the server as `request_stop` does
        (the process's ``--parent-pid`` watch, `quadbase.parent_watch`).
    """

    def __init__(self, plant: Plant, config: ServerConfig | None = None,
                 wake_sock: socket.socket | None = None,
                 stop_check: Callable[[float], bool] | None = None) -> None:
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
        self.stop_check = stop_check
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
        self._last_mag: MagReading | None = None
        self._last_baro: BaroReading | None = None
        self._cmd = (0.0,) * plant.n_rotors
        self._armed = False
        self._got_actuators = False
        self._fc_lockstep = True
        self._gt_interval_us: float | None = None
        self._gt_next_us = 0.0
        self._init_timing(time.perf_counter())
        self._battery = plant.battery if cfg.battery_rate_hz > 0.0 else None
        self._battery_every = max(1, round(cfg.sensor_rate_hz / cfg.battery_rate_hz)) \
            if cfg.battery_rate_hz > 0.0 else 0
        self._progress_every = round(cfg.progress_period_s * cfg.sensor_rate_hz)
        self._serve0: float | None = None  # when the first sample went out
        self._poll = PollChooser()
        self._drop = random.Random(cfg.drop_seed) if cfg.drop_rate > 0.0 else None
        self._stranger_log_at = -math.inf
        self._strangers_logged = 0  # stranger_datagrams at the last log line
        self._scheduled: list[tuple[float, Fault]] = []  # (sim time [s], fault)
        self._text_id = 0  # STATUSTEXT id of the latest chunked text

    def _init_timing(self, now: float) -> None:
        """The wall-clock state of the link and the pacing, as before the first sample."""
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
        self._sent_times = [-1.0] * RECENT_SAMPLES  # first send of sample k, at k % N
        self._next_stats = now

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
                self._check_stop()
        finally:
            self._finish_stats(wall0)
        return self.stats

    def _wait_for_fc(self) -> None:
        self._check_stop()
        while self._peer is None and not self._stop:
            self._pump(1.0)
            self._check_stop()

    def _check_stop(self) -> None:
        if self.stop_check is not None and self.stop_check(time.perf_counter()):
            self._stop = True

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
