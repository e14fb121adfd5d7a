"""The plant process's server: a `Plant` served to a flight controller over MAVLink 2 / UDP.

It follows the conventions of PX4's simulators (``simulator_mavlink`` on the firmware
side, the Gazebo-classic ``mavlink_interface`` plugin on the simulator side), so a PX4
firmware could fly this plant and our flight controller could fly PX4's.

One UDP socket bound to 127.0.0.1:4560 and one thread. :class:`HilServer` runs the loop
(wait for the flight controller, then the lockstep or real-time wait until stopped or
``duration_s`` of simulated time), hands each datagram and each due event to the part
that owns it, and answers COMMAND_LONG (a COMMAND_ACK to its sender for every command
addressed to the plant). The parts own their state and talk only through their methods;
:func:`build_server` composes them:

* `UdpEndpoint` (here) - the socket;
* `simulator.hil_peer.FcPeer` - the lock onto one flight controller, strangers, silence,
  the parser of incoming datagrams; `simulator.hil_peer.PacketLoss` - the packet-loss
  test aid;
* `simulator.hil_schedulers.PlantScheduler` - lockstep on the FC's replies (stale and
  late replies, the adaptive busy poll) or real-time pacing, and the actuator commands
  taken; `simulator.hil_schedulers.SampleClock` - the samples' numbers and times;
* `simulator.hil_sampler.PlantSampler` - one physics period and the datagram of its
  sample (HIL_SENSOR, HIL_GPS, HIL_STATE_QUATERNION, BATTERY_STATUS), heartbeats,
  resends, the ground-truth stream; `simulator.hil_sampler.MavOutbox` - one sequence
  number over all that is sent, through the injectable ``send``;
* `simulator.hil_commands.FaultCommands` - MAV_CMD_INJECT_FAILURE (420) and this
  project's fault extension (MAV_CMD_USER_1, 31010); faults scheduled on simulated time;
* `simulator.hil_stats.RunStats` - the counters' times and the live view
  (``--stats-every``);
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
import select
import socket
import time
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

from pymavlink.dialects.v20 import common as mavlink

from quadbase.mav_commands import FAULT_EXTENSION_CMD, MAV_CMD_INJECT_FAILURE

from .hil_codec import (
    ACT_ID,
    COMPONENT_ID,
    GROUND_TRUTH_ID,
    SYSTEM_ID,
    Buffer,
    decode_actuator_controls,
    pack_battery_status,
    pack_hil_gps,
    sanitize_controls,
)
from .hil_commands import FaultCommands
from .hil_config import JITTER_BIN_S, JITTER_BINS, ServerConfig, ServerStats
from .hil_peer import Address, FcPeer, PacketLoss
from .hil_sampler import MavOutbox, PlantSampler, Send
from .hil_schedulers import PlantScheduler, SampleClock
from .hil_stats import RunStats

if TYPE_CHECKING:
    from quadbase.faults import Fault

    from .plant import Plant

__all__ = [
    "JITTER_BINS",
    "JITTER_BIN_S",
    "HilServer",
    "ServerConfig",
    "ServerStats",
    "UdpEndpoint",
    "build_server",
    "decode_actuator_controls",
    "pack_battery_status",
    "pack_hil_gps",
    "sanitize_controls",
]

log = logging.getLogger("quad-sim")

_RECV_BUFFER = 65536


class UdpEndpoint:
    """The plant's UDP socket: bound on demand, non-blocking.

    Parameters
    ----------
    host, port : str, int
        Address to bind (port 0: any free port).
    counters : ServerStats
        ``send_errors``.
    """

    def __init__(self, host: str, port: int, counters: ServerStats) -> None:
        self._host, self._port = host, port
        self._stats = counters
        self._sock: socket.socket | None = None

    @property
    def sock(self) -> socket.socket | None:
        """The bound socket (None before `bind` and after `close`)."""
        return self._sock

    def bind(self) -> tuple[str, int]:
        """Create and bind the UDP socket; the bound (host, port). OSError on failure."""
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            sock.bind((self._host, self._port))
        except OSError:
            sock.close()
            raise
        sock.setblocking(False)
        self._sock = sock
        return sock.getsockname()[:2]

    def close(self) -> None:
        """Close the socket (idempotent)."""
        if self._sock is not None:
            self._sock.close()
            self._sock = None

    def send_to(self, buf: bytes, addr: Address | None) -> None:
        """Send one datagram to ``addr`` (a failed send is counted and logged at debug
        level: e.g. ECONNREFUSED reported for an earlier datagram)."""
        sock = self._sock
        if sock is None or addr is None:
            raise RuntimeError("nothing to send to: not bound, or no flight controller yet")
        try:
            sock.sendto(buf, addr)
        except OSError as exc:
            self._stats.send_errors += 1
            log.debug("send failed: %s", exc)


def build_server(plant: Plant, config: ServerConfig | None = None, *,
                 send: Send | None = None, wake_sock: socket.socket | None = None,
                 stop_check: Callable[[float], bool] | None = None) -> HilServer:
    """A `HilServer` for ``plant``, its parts composed.

    Parameters
    ----------
    plant : Plant
        Reset, with ``sensors`` set; its physics rate must be a whole multiple of
        ``config.sensor_rate_hz``.
    config : ServerConfig
    send : callable(bytes) -> None, or None
        Sends one datagram to the flight controller; None: the server's socket, to the
        locked flight controller's address. A test passes e.g. ``list.append`` and
        hands the server datagrams with `HilServer.handle_datagram`.
    wake_sock, stop_check
        As `HilServer`.

    Raises
    ------
    ValueError
        The plant has no sensor suite, more than 16 rotors, or a physics rate that is
        not a whole multiple of the sensor rate.
    """
    cfg = config or ServerConfig()
    now = time.perf_counter()
    counters = ServerStats()
    endpoint = UdpEndpoint(cfg.host, cfg.port, counters)
    peer = FcPeer(cfg, counters, now)

    def send_to_fc(buf: bytes) -> None:
        endpoint.send_to(buf, peer.address)

    loss = PacketLoss(cfg.drop_rate, cfg.drop_seed, counters)
    outbox = MavOutbox(send_to_fc if send is None else send)
    clock = SampleClock(cfg.sensor_rate_hz)
    sampler = PlantSampler(plant, cfg, counters, clock, outbox, loss, now)
    scheduler = PlantScheduler(cfg, counters, clock, plant.n_rotors, now)
    return HilServer(plant, cfg, endpoint=endpoint, peer=peer, loss=loss, clock=clock,
                     scheduler=scheduler, sampler=sampler,
                     faults=FaultCommands(plant, counters, outbox),
                     stats=RunStats(plant, cfg, counters, now), outbox=outbox,
                     wake_sock=wake_sock, stop_check=stop_check)


class HilServer:
    """Serve one `simulator.plant.Plant` (with a sensor suite) to a flight controller.

    Built by :func:`build_server`; the parts are its keyword arguments.

    Parameters
    ----------
    plant : Plant
    config : ServerConfig
    endpoint, peer, loss, clock, scheduler, sampler, faults, stats, outbox
        The parts (`UdpEndpoint`, `FcPeer`, `PacketLoss`, `SampleClock`,
        `PlantScheduler`, `PlantSampler`, `FaultCommands`, `RunStats`, `MavOutbox`),
        sharing the config and one `ServerStats`.
    wake_sock : socket.socket or None
        A non-blocking socket that becomes readable to interrupt a wait (the read end of
        a socket pair given to ``signal.set_wakeup_fd``); the signal handler calls
        `request_stop`.
    stop_check : callable(now_s: float) -> bool, or None
        Called with the wall time [s, ``time.perf_counter``] at every wake-up of the
        loop (at least once a second); True stops the server as `request_stop` does
        (the process's ``--parent-pid`` watch, `quadbase.parent_watch`).
    """

    def __init__(self, plant: Plant, config: ServerConfig, *, endpoint: UdpEndpoint,
                 peer: FcPeer, loss: PacketLoss, clock: SampleClock,
                 scheduler: PlantScheduler, sampler: PlantSampler, faults: FaultCommands,
                 stats: RunStats, outbox: MavOutbox,
                 wake_sock: socket.socket | None = None,
                 stop_check: Callable[[float], bool] | None = None) -> None:
        self.plant = plant
        self.cfg = config
        self.endpoint = endpoint
        self.peer = peer
        self.loss = loss
        self.clock = clock
        self.scheduler = scheduler
        self.sampler = sampler
        self.faults = faults
        self.run_stats = stats
        self.outbox = outbox
        self.wake_sock = wake_sock
        self.stop_check = stop_check
        self._view = memoryview(bytearray(_RECV_BUFFER))
        self._stop = False
        self._done = False

    # What the process and the tests use ------------------------------------------------
    @property
    def stats(self) -> ServerStats:
        """The run's counters."""
        return self.run_stats.counters

    @property
    def lockstep_active(self) -> bool:
        """True while samples wait for actuator replies (else paced by the wall clock)."""
        return self.scheduler.lockstep_active

    def bind(self) -> tuple[str, int]:
        """Create and bind the UDP socket; the bound (host, port). OSError on failure."""
        return self.endpoint.bind()

    def close(self) -> None:
        """Close the socket (idempotent)."""
        self.endpoint.close()

    def request_stop(self) -> None:
        """Ask `run` to return at its next wake-up (safe from a signal handler)."""
        self._stop = True

    def schedule_fault(self, at_s: float, fault: Fault) -> None:
        """Inject ``fault`` when simulated time reaches ``at_s`` [s] (checked now)."""
        self.faults.schedule_fault(at_s, fault)

    def live_stats(self) -> dict[str, Any]:
        """`ServerStats.to_dict` now, with the vehicle's state (``vehicle``)."""
        return self.run_stats.live_stats(self.scheduler.motors_on, self.peer.address)

    # Main loop -------------------------------------------------------------------------
    def run(self) -> ServerStats:
        """Serve until stopped or ``duration_s`` of simulated time; the run's counters."""
        if self.endpoint.sock is None:
            self.bind()
        wall0 = time.perf_counter()
        live = self.cfg.stats_path is not None
        try:
            self._wait_for_fc()
            if not self._stop:
                self.start(time.perf_counter())
            while not (self._stop or self._done):
                if self.scheduler.lockstep_active:
                    self._lockstep_wait()
                else:
                    self._paced_wait()
                if live and self.run_stats.live_due(time.perf_counter()):
                    self.run_stats.write_live(self.scheduler.motors_on, self.peer.address)
                self._check_stop()
        finally:
            self.run_stats.finish(wall0, self.scheduler.poll_epochs)
        return self.stats

    def start(self, now: float) -> None:
        """Start serving at wall time ``now`` [s, perf_counter]: sample 0's time stamp,
        the pacing and heartbeat schedules, and sample 0 sent (`run` calls it once the
        flight controller has talked)."""
        self.clock.start(int(time.time() * 1e6) if self.cfg.epoch_time else 0)
        self.scheduler.start(now)
        self.sampler.start(now)
        self.run_stats.first_sample(now)
        self._send_sample(now)

    def _wait_for_fc(self) -> None:
        self._check_stop()
        while self.peer.address is None and not self._stop:
            self._pump(1.0)
            self._check_stop()

    def _check_stop(self) -> None:
        if self.stop_check is not None and self.stop_check(time.perf_counter()):
            self._stop = True

    # Waits -----------------------------------------------------------------------------
    def _lockstep_wait(self) -> None:
        cfg, sched, sampler, peer = self.cfg, self.scheduler, self.sampler, self.peer
        now = time.perf_counter()
        if now >= sampler.next_heartbeat_s:
            sampler.heartbeat(now)
        silent = peer.check_silence(now, self.plant.time_s)
        if sched.overdue(now, self.plant.time_s):
            self._resend(now, cfg.heartbeat_period_s if silent else cfg.reply_timeout_s)
        if silent:
            self._pump(min(sched.resend_at_s, sampler.next_heartbeat_s) - now)
            return
        until = sched.spin_until()
        if until is not None and self._busy_poll(until):
            return
        wake = min(sched.resend_at_s, sampler.next_heartbeat_s, peer.last_rx_s + cfg.dead_fc_s)
        self._pump(wake - time.perf_counter())

    def _paced_wait(self) -> None:
        sched, sampler = self.scheduler, self.sampler
        now = time.perf_counter()
        if now >= sampler.next_heartbeat_s:
            sampler.heartbeat(now)
        if sched.got_actuators or self.peer.address is not None:
            self.peer.check_silence(now, self.plant.time_s)
        if sched.pace(now):
            self._advance(now)
        else:
            self._pump(min(sched.deadline_s, sampler.next_heartbeat_s) - now)

    def _busy_poll(self, until: float) -> bool:
        """Receive without blocking until ``until``; True if a datagram was handled."""
        sock, view, perf = self.endpoint.sock, self._view, time.perf_counter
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
            self.handle_datagram(view[:n], addr)
            self._drain()
            return True

    def _pump(self, timeout_s: float) -> None:
        """Block up to ``timeout_s`` for datagrams (or the wake fd); handle all queued."""
        sock, wake = self.endpoint.sock, self.wake_sock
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
        sock, view = self.endpoint.sock, self._view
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
            self.handle_datagram(view[:n], addr)

    # Datagrams in ----------------------------------------------------------------------
    def handle_datagram(self, data: Buffer, addr: Address) -> None:
        """One datagram from ``addr``, received now: dropped if from a stranger; its
        actuator commands, commands and heartbeats handled (the plant advances and the
        next sample goes out when it is a fresh lockstep reply)."""
        t_rx = time.perf_counter()
        st = self.stats
        st.datagrams_received += 1
        peer = self.peer
        if peer.is_stranger(addr, t_rx):
            return
        if self.cfg.fast_codec:
            act = decode_actuator_controls(data)
            if act is not None:
                st.decode_s += time.perf_counter() - t_rx
                if self.loss.lose_received():
                    return
                peer.heard(addr, t_rx)
                self._actuators(*act, t_rx)
                return
        msgs = peer.parse(data, addr)
        st.decode_s += time.perf_counter() - t_rx
        if not msgs:
            return
        has_act = any(m.get_msgId() == ACT_ID for m in msgs)
        if has_act and self.loss.lose_received():
            msgs = [m for m in msgs if m.get_msgId() != ACT_ID]
            has_act = False
            if not msgs:
                return
        events = peer.heard(addr, t_rx)
        if not has_act:  # a new or returning FC: the waiting sample again, at once
            for _ in range(events):
                if self.scheduler.awaiting_reply:
                    self._resend(t_rx, self.cfg.reply_timeout_s)
        for m in msgs:
            if self._done:
                return
            mid = m.get_msgId()
            if mid == ACT_ID:
                self._actuators(m.time_usec, m.flags, m.controls, m.mode, t_rx)
            elif mid == mavlink.MAVLINK_MSG_ID_COMMAND_LONG:
                self._command(m)
            elif mid != mavlink.MAVLINK_MSG_ID_HEARTBEAT:
                st.ignored_messages += 1

    def _actuators(self, time_usec: int, flags: int, controls: Sequence[float], mode: int,
                   t_rx: float) -> None:
        if self.scheduler.actuators(time_usec, flags, controls, mode, t_rx,
                                    self.plant.time_s):
            self._advance(t_rx)

    def _command(self, m: Any) -> None:
        """COMMAND_LONG: answered with a COMMAND_ACK if addressed to the plant."""
        st = self.stats
        if m.target_system not in (0, SYSTEM_ID) or m.target_component not in (0, COMPONENT_ID):
            st.ignored_messages += 1
            return
        result = mavlink.MAV_RESULT_UNSUPPORTED
        if m.command == MAV_CMD_INJECT_FAILURE:
            result = self.faults.inject_failure(m)
        elif m.command == FAULT_EXTENSION_CMD:
            result = self.faults.fault_extension(m)
        elif m.command == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL:
            # only HIL_STATE_QUATERNION's (the ground truth) can be set
            result = mavlink.MAV_RESULT_DENIED
            if m.param1 == GROUND_TRUTH_ID and math.isfinite(m.param2):
                self.sampler.set_ground_truth_interval(m.param2)
                result = mavlink.MAV_RESULT_ACCEPTED
        elif m.command == mavlink.MAV_CMD_REQUEST_MESSAGE:
            result = mavlink.MAV_RESULT_DENIED
            if m.param1 == GROUND_TRUTH_ID:
                self.sampler.send_ground_truth()
                result = mavlink.MAV_RESULT_ACCEPTED
        self.outbox.send_message(mavlink.MAVLink_command_ack_message(
            m.command, result, 0, 0, m.get_srcSystem(), m.get_srcComponent()))
        st.acks_sent += 1

    # Samples out -----------------------------------------------------------------------
    def _advance(self, now: float) -> None:
        """Physics for one sensor period with the held commands, then the next sample."""
        sched, clock = self.scheduler, self.clock
        t0 = time.perf_counter()
        self.sampler.step(sched.commands, sched.motors_on)
        if self.faults.pending:
            self.faults.apply_due()
        t1 = time.perf_counter()
        self.stats.physics_s += t1 - t0
        self.run_stats.progress(clock.k, t1)
        duration_s = self.cfg.duration_s
        if duration_s is not None and clock.elapsed_s() >= duration_s - 1e-9:
            self._done = True
            return
        if t1 >= self.sampler.next_heartbeat_s:
            self.sampler.heartbeat(t1)
        self._send_sample(t1)

    def _send_sample(self, t_start: float) -> None:
        self.scheduler.sample_sent(self.sampler.send_sample(t_start))

    def _resend(self, now: float, next_in_s: float) -> None:
        self.sampler.resend()
        self.scheduler.resent(now, next_in_s)
