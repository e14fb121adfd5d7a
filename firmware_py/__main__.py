"""``quad-fc`` / ``python -m firmware_py``: the flight-controller process.

It connects to a PX4-style HIL simulator over UDP (default 127.0.0.1:4560), runs one
control cycle per HIL_SENSOR and answers each with HIL_ACTUATOR_CONTROLS; it serves
ground stations on PX4's ports: telemetry to UDP 14550 (QGroundControl, MAVProxy) from
18570 and to 14540 (MAVSDK) from 14580, answering whoever talks to it. Everything binds
to 127.0.0.1 unless told otherwise (and says at start whether each socket is loopback
only). Time for control comes only from the sensor samples; peer timeouts (RC, ground
station, the simulator itself) run on the wall clock.

The HIL socket takes datagrams only from the configured simulator address (``--sim``,
as PX4 sends to and listens for one simulator); others are counted and dropped unread.
Plant loss: with no HIL_SENSOR for ``--sim-timeout`` of wall time (0.5 s: 125 sensor
periods; in lockstep the plant drives time, so a stalled plant is a wall-time timeout
too) the FC says so (log and a CRITICAL STATUSTEXT on every ground-station link); after
``--sim-cut`` (2 s) it disarms (forced: without sensors nothing can fly, as PX4's
sensor-timeout failsafe) with a STATUSTEXT. When samples come again it says so; a
restarted simulator (its time went back) is a new vehicle on the ground: the estimator
restarts and the intake adopts the new time base. Ground-station datagrams are handled
after the HIL socket's and in bounded batches, so a flood of a GCS port cannot starve
the control loop.

Fault injection: :meth:`FcProcess.inject_failure` forwards a MAV_CMD_INJECT_FAILURE
(COMMAND_LONG 420, PX4's ``failure`` command) to the simulator over the HIL link and
hands the simulator's COMMAND_ACK (and its STATUSTEXT) back to the caller. A ground
station's MAV_CMD_INJECT_FAILURE or fault extension (31010; allowed by SYS_FAILURE_EN)
reaches it through ``GcsLink.failure_injector``: the command is checked here against
this vehicle (unit, type, instance, magnitudes, as the simulator will read them; a
refusal is answered at once, its reason in a STATUSTEXT), forwarded and answered
IN_PROGRESS; when the simulator answers, what it did goes to every ground station as a
STATUSTEXT, "Fault injected: ..." (INFO) or "Fault refused: ..." (WARNING), and its
result to the ground station that asked as the final COMMAND_ACK (FAILED, "Fault
injection failed: ...", when it does not answer within 1 s). The scenario's fault
events (``--scenario``) use the same forwarder (see `firmware_py.onboard`).

MAVLink 2 signing (`firmware_py.signing`): with a key (``--signing-key-file FILE``, a
file whose first line is a passphrase or 64 hex digits, or else the environment variable
QUADSITL_SIGNING_KEY; a key on the command line would show in ``ps``) everything sent to
ground stations is signed, and commands, parameter sets, sticks, modes and guided
targets are taken only validly signed; unsigned peers get read-only service (telemetry,
parameter and mission reads) unless ``--unsigned-peers none``. The key of a passphrase
is SHA-256 of it, as MAVProxy's ``signing key PASSPHRASE``. The start line says whether
signing is on.

With ``--scenario`` it flies a scenario on board, on sensor time (warm-up, take-off for
a hovering start, the scenario's set-points and events; see `firmware_py.onboard`), and
exits when it ends; ``--log-csv`` records truth (the simulator's HIL_STATE_QUATERNION),
estimate, set-points and ESC commands per sample.
"""

from __future__ import annotations

import argparse
import gc
import json
import logging
import math
import select
import signal
import socket
import sys
import time
from collections.abc import Callable
from pathlib import Path

from quadsitl.parent_watch import ParentWatch, add_parent_pid
from quadsitl.process_args import (
    OneLineErrorParser,
    add_airframe,
    add_busy_poll,
    add_home,
    add_stats,
    add_verbose,
    count,
    host_port,
    non_negative,
    positive,
)

log = logging.getLogger("quad-fc")

MAV_CMD_INJECT_FAILURE = 420
_SIM_COMMANDS = (MAV_CMD_INJECT_FAILURE, 31010)  # 31010 MAV_CMD_USER_1: the fault extension
_GCS_BATCH = 16  # ground-station datagrams per socket between looks at the HIL socket
_GCS_BUDGET_S = 1e-3  # ... and at most this long [s]
_STRANGER_LOG_S = 10.0  # HIL datagrams from strangers are logged at most this often [s]
_FAILURE_ACK_TIMEOUT_S = 1.0  # a forwarded failure without a simulator ACK fails [s]
GCS_MAX_DATAGRAM = 1600
"""Ground-station datagrams are cut to this many bytes before parsing (counted as
``gcs_truncated``): room for five full MAVLink 2 frames (280 bytes at most each; the
tools send one message per datagram). pymavlink takes 3-11 ms to comb a 64 KiB datagram
of garbage (measured), which would stall the one-thread control loop."""


def reach_note(host: str) -> str:
    """" (loopback only)" for 127.x, else a note that the socket is reachable from the
    network."""
    if host.startswith("127.") or host == "::1":
        return " (loopback only)"
    return " (reachable from the network)"


def build_parser() -> argparse.ArgumentParser:
    from firmware_py.scenario_driver import ProcedureParams

    procedure = ProcedureParams()
    p = OneLineErrorParser(prog="quad-fc", description=__doc__.splitlines()[0])
    p.add_argument("--sim", type=host_port, default=("127.0.0.1", 4560),
                   help="simulator HOST:PORT (default 127.0.0.1:4560)")
    p.add_argument("--hil-bind", type=host_port, default=("127.0.0.1", 0),
                   help="local HOST:PORT of the HIL socket (default 127.0.0.1, any port)")
    p.add_argument("--gcs-bind", type=host_port, default=("127.0.0.1", 18570),
                   help="local HOST:PORT of the ground-station link (default :18570)")
    p.add_argument("--gcs", type=host_port, default=("127.0.0.1", 14550),
                   help="where telemetry goes first (QGroundControl/MAVProxy, default :14550)")
    p.add_argument("--api-bind", type=host_port, default=("127.0.0.1", 14580),
                   help="local HOST:PORT of the API link (default :14580)")
    p.add_argument("--api", type=host_port, default=("127.0.0.1", 14540),
                   help="where API telemetry goes first (MAVSDK, default :14540)")
    p.add_argument("--no-api", action="store_true", help="no second (MAVSDK) link")
    add_airframe(p, "airframe preset or TOML file the controller is configured for")
    p.add_argument("--vehicle", type=Path, default=None,
                   help="flight-controller vehicle config TOML (overrides --airframe)")
    p.add_argument("--gains", choices=["default", "report"], default="default")
    p.add_argument("--sysid", type=int, default=1, help="MAVLink system id (1-255)")
    p.add_argument("--autopilot", choices=["ardupilot", "generic"], default="ardupilot",
                   help="HEARTBEAT autopilot type (see firmware_py/gcs_link.py)")
    p.add_argument("--params", type=Path, default=None,
                   help="parameter file loaded at start and saved at exit (.params)")
    p.add_argument("--declination", type=float, default=2.9,
                   help="magnetic declination at the site [deg, east positive]")
    add_stats(p)
    add_parent_pid(p)
    p.add_argument("--tlog", type=Path, default=None,
                   help="record telemetry (paced on sensor time) and ground-station "
                        "traffic to this .tlog (see firmware_py/tlog_recorder.py)")
    p.add_argument("--scenario", default=None, metavar="NAME|FILE",
                   help="fly this scenario on board on sensor time, then exit")
    p.add_argument("--warmup", type=non_negative, default=procedure.warmup_s, metavar="S",
                   help="scenario: sensor time on the ground first [s] (default "
                        f"{procedure.warmup_s:g}, as the in-process runner)")
    p.add_argument("--hover-settle", type=non_negative, default=procedure.hover_settle_s,
                   metavar="S", help="scenario starting in the air: take-off and settle "
                   f"time [s] (default {procedure.hover_settle_s:g})")
    p.add_argument("--log-csv", type=Path, default=None, metavar="FILE",
                   help="write truth, estimate, set-points and ESC commands per sample")
    p.add_argument("--log-every", type=count, default=1, metavar="N",
                   help="log one sample in N (default 1)")
    add_home(p, "the simulator's home point, origin of the logged NED position (default "
                "PX4's: 47.397742,8.545594,488)")
    p.add_argument("--sim-timeout", type=positive, default=0.5, metavar="S",
                   help="report the simulator lost after this long without HIL_SENSOR "
                        "[s wall] (default 0.5)")
    p.add_argument("--sim-cut", type=positive, default=2.0, metavar="S",
                   help="disarm (motors cut) after this long without HIL_SENSOR [s wall] "
                        "(default 2)")
    add_busy_poll(p, "lockstep: poll for the next sample this long before blocking [us] "
                     "(0: off)")
    p.add_argument("--signing-key-file", type=Path, default=None, metavar="FILE",
                   help="MAVLink 2 signing on with the key in FILE (first line: a "
                        "passphrase, as MAVProxy's 'signing key PASSPHRASE', or 64 hex "
                        "digits); default: $QUADSITL_SIGNING_KEY if set, else signing off")
    p.add_argument("--unsigned-peers", choices=["read-only", "none"], default="read-only",
                   help="with signing on, what unsigned peers get: read-only service "
                        "(telemetry, parameter and mission reads; the default) or none "
                        "(only the telemetry sent to --gcs and --api anyway)")
    add_verbose(p)
    return p


def resolve_address(what: str, addr: tuple[str, int]) -> tuple[str, int]:
    """A numeric (host, port), resolved once: replies come from numeric addresses, and a
    name looked up per datagram would cost a DNS query at 250 Hz."""
    host, port = addr
    try:
        infos = socket.getaddrinfo(host, port, socket.AF_INET, socket.SOCK_DGRAM)
    except OSError as exc:
        raise SystemExit(f"quad-fc: error: cannot resolve {what} address {host}:{port}: "
                         f"{exc.strerror or exc}") from None
    sockaddr = infos[0][4]  # AF_INET: (host, port)
    return str(sockaddr[0]), int(sockaddr[1])


class _Stop(Exception):  # noqa: N818 - a signal, not an error
    pass


class PlantWatch:
    """Wall-time watch of the simulator's HIL_SENSOR stream (times passed in, [s]).

    Parameters
    ----------
    timeout_s : float
        No sample for this long: the plant is lost (reported once per episode).
    cut_s : float
        No sample for this long: the motors are to be cut (once per episode).
    """

    def __init__(self, timeout_s: float, cut_s: float) -> None:
        self.timeout_s = timeout_s
        self.cut_s = max(cut_s, timeout_s)
        self.last_s: float | None = None  # wall time of the latest sample
        self.last_time_us: int | None = None
        self.lost = False
        self.cut = False
        self.losses = 0  # episodes
        self.restarts = 0  # the simulator's time went back

    def sample(self, now_s: float, time_us: int) -> str | None:
        """A HIL_SENSOR stamped ``time_us`` arrived at ``now_s``: "restarted" if its time
        went back (a new simulator), "back" if it ends a loss, else None."""
        event = None
        if self.last_time_us is not None and time_us < self.last_time_us:
            self.restarts += 1
            event = "restarted"
        elif self.lost:
            event = "back"
        self.last_s, self.last_time_us = now_s, time_us
        self.lost = self.cut = False
        return event

    def check(self, now_s: float) -> str | None:
        """"lost" or "cut" when that timeout has just passed, else None."""
        if self.last_s is None:
            return None
        silent = now_s - self.last_s
        if not self.lost and silent >= self.timeout_s:
            self.lost = True
            self.losses += 1
            return "lost"
        if self.lost and not self.cut and silent >= self.cut_s:
            self.cut = True
            return "cut"
        return None

    def silent_s(self, now_s: float) -> float:
        """How long since the latest sample [s] (0 before the first)."""
        return 0.0 if self.last_s is None else now_s - self.last_s


class FcProcess:
    """Sockets, the select loop and the wiring of the core to its links."""

    def __init__(self, args: argparse.Namespace) -> None:
        from pymavlink.dialects.v20 import common as mavlink

        from firmware_py.estimation import AttitudeFilterParams, EstimatorParams
        from firmware_py.gcs_link import GcsLink
        from firmware_py.gcs_wire import OutgoingSigning
        from firmware_py.hil_link import HilLink
        from firmware_py.loop import FlightController
        from firmware_py.params import ParamTable
        from simulator.hil import PollChooser

        self.args = args
        vehicle = _vehicle_config(args)
        estimator = EstimatorParams(
            attitude=AttitudeFilterParams(mag_declination_rad=math.radians(args.declination)))
        self.fc = FlightController(vehicle, args.gains, estimator=estimator)
        self.hil = HilLink(sysid=args.sysid)
        autopilot = (mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA if args.autopilot == "ardupilot"
                     else mavlink.MAV_AUTOPILOT_GENERIC)
        self.sockets: dict[str, socket.socket] = {}
        self.links = {}
        self.hil_sock = self._bind("HIL", args.hil_bind)
        self.sockets["hil"] = self.hil_sock
        specs = [("gcs", args.gcs_bind, resolve_address("--gcs", args.gcs))]
        if not args.no_api:
            specs.append(("api", args.api_bind, resolve_address("--api", args.api)))
        params = ParamTable.from_flight_controller(self.fc)  # both links share it
        self.signing = _signing(args)  # one replay state for every socket and sender
        for link_id, (name, bind, dest) in enumerate(specs):
            sock = self._bind(name.upper(), bind)
            self.sockets[name] = sock
            self.links[name] = GcsLink(self.fc, params=params, sysid=args.sysid,
                                       autopilot=autopilot, destinations=(dest,),
                                       send=self._sender(sock),
                                       signing=OutgoingSigning(self.signing, link_id))
        self._tlog = _tlog_recorder(args.tlog, self.links)
        if args.params is not None and args.params.exists():
            params.load(args.params)
            params.apply_to(self.fc)
            log.info("parameters loaded from %s", args.params)
        self.params = params
        self.onboard = _onboard(args, self.fc, self.forward_command)
        for link in self.links.values():
            link.failure_injector = self._gcs_failure
        self.exit_status = 0
        self.sim_addr = resolve_address("--sim", args.sim)
        self._next_hb = 0.0
        self._next_periodic = 0.0
        self._sim_heard = False
        self._busy_poll_s = max(0.0, args.busy_poll_us * 1e-6)
        self._replied_at: float | None = None
        self._gap_s = 0.0
        self._hil_buf = memoryview(bytearray(65536))  # one receive buffer, no per-cycle alloc
        self._poll = PollChooser()  # spin or block, whichever gives the shorter cycle
        self.plant_watch = PlantWatch(args.sim_timeout, args.sim_cut)
        self.parent_watch = ParentWatch(args.parent_pid)  # --parent-pid
        self.strangers = 0  # HIL datagrams from another address than --sim
        self.gcs_truncated = 0  # ground-station datagrams cut to GCS_MAX_DATAGRAM
        self._strangers_logged = 0
        self._stranger_log_at = -math.inf
        # commands forwarded to the simulator: (deadline [s, monotonic], command, callback)
        self._failure_waiters: list[tuple[float, int, Callable[[int, str], None]]] = []
        self._sim_text = ""

    def _bind(self, what: str, addr: tuple[str, int]) -> socket.socket:
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            sock.bind(addr)
        except OSError as exc:
            sock.close()
            raise SystemExit(f"quad-fc: error: cannot bind {what} socket to "
                             f"{addr[0]}:{addr[1]}: {exc.strerror or exc}") from None
        sock.setblocking(False)
        host, port = sock.getsockname()
        log.info("%s link bound to %s:%d%s", what, host, port, reach_note(host))
        return sock

    def _sender(self, sock: socket.socket):
        def send(data: bytes, address) -> None:
            try:
                sock.sendto(data, address)
            except OSError:
                pass  # a peer that went away: UDP, nothing to do
        return send

    # The loop --------------------------------------------------------------------
    def run(self) -> int:
        socks = list(self.sockets.values())
        names = {s: n for n, s in self.sockets.items()}
        try:
            while True:
                now = time.monotonic()
                self._housekeeping(now)
                if self._spin_for_sample():
                    continue
                timeout = max(0.0, min(self._next_hb, self._next_periodic) - time.monotonic())
                ready, _, _ = select.select(socks, [], [], timeout)
                if self.hil_sock in ready:  # the control loop first
                    self._drain(self.hil_sock, "hil")
                for sock in ready:
                    if sock is not self.hil_sock:
                        self._drain(sock, names[sock])
        except _Stop:
            pass
        finally:
            self.close()
        return self.exit_status

    def _spin_for_sample(self) -> bool:
        """Lockstep: poll the HIL socket for the next sample for a short while before
        blocking (a blocking receive costs a wake-up of 50-200 us on two cores; the
        plant answers in about the time it takes to step its physics). Adaptive like
        the plant's: spin 1.5 x the recent reply-to-sample gap + 30 us, at most
        ``--busy-poll-us``, and not at all when the plant is slower than that or when
        blocking has lately given the shorter cycle (`simulator.hil.PollChooser`)."""
        cap = self._busy_poll_s
        if cap <= 0.0 or self._replied_at is None or self._gap_s > cap or not self._poll.spin:
            return False
        until = self._replied_at + min(cap, 1.5 * self._gap_s + 30e-6)
        sock, buf = self.hil_sock, self._hil_buf
        clock = time.perf_counter
        while clock() < until:
            try:
                n, addr = sock.recvfrom_into(buf)
            except (BlockingIOError, InterruptedError):
                continue
            except OSError:
                return False
            self._on_hil(buf, n, addr)
            return True
        self._replied_at = None  # the plant is slow now: block until it sends
        return False

    def _housekeeping(self, now: float) -> None:
        if self.parent_watch.gone(now):  # quadsitl died: stop as on SIGTERM
            log.warning("%s", self.parent_watch.message)
            raise _Stop
        event = self.plant_watch.check(now)
        if event is not None:
            self._plant_event(event, now)
        if self._failure_waiters and now >= self._failure_waiters[0][0]:
            self._failure_waiters.pop(0)[2](  # MAV_RESULT_FAILED
                4, f"simulator silent for {_FAILURE_ACK_TIMEOUT_S:g} s")
        if now >= self._next_hb:
            self._send_sim(self.hil.heartbeat(self.fc.output.armed))
            if self.onboard is not None and self.onboard.wants_ground_truth:
                self._send_sim(self.hil.set_message_interval(115, 0))
            self._next_hb = now + 1.0
        if now >= self._next_periodic:
            lost = any(link.rc_lost(now) for link in self.links.values())
            self.fc.set_rc_lost(lost)
            for link in self.links.values():
                link.periodic(now)
            self._next_periodic = now + 0.02

    def _drain(self, sock: socket.socket, name: str) -> None:
        """Handle queued datagrams: up to 256 on the HIL socket, and on a ground-station
        socket up to `_GCS_BATCH` or `_GCS_BUDGET_S` (then the loop looks at the HIL
        socket again: a flooded GCS port cannot delay a sensor sample by more)."""
        hil, buf = name == "hil", self._hil_buf
        end = time.perf_counter() + _GCS_BUDGET_S
        for _ in range(256 if hil else _GCS_BATCH):
            if not hil and time.perf_counter() > end:
                return
            try:
                if hil:
                    n, addr = sock.recvfrom_into(buf)
                else:
                    data, addr = sock.recvfrom(65536)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                return  # e.g. ICMP port unreachable from a peer not yet up
            if hil:
                self._on_hil(buf, n, addr)
            else:
                if len(data) > GCS_MAX_DATAGRAM:
                    self.gcs_truncated += 1
                    data = data[:GCS_MAX_DATAGRAM]
                self.links[name].handle_datagram(data, addr)

    def _on_hil(self, buf, n: int, addr) -> None:
        """The ``n`` bytes in ``buf`` from ``addr`` on the HIL socket."""
        t_rx = time.perf_counter()
        if addr != self.sim_addr:  # checked before anything is copied or parsed
            self._stranger(addr, t_rx)
            return
        data = bytes(buf[:n])
        if not self._sim_heard:
            self._sim_heard = True
            log.info("simulator heard from %s:%d", *addr)
        for msg in self.hil.parse(data):
            kind = msg.get_msgId()
            if kind == 107:  # HIL_SENSOR
                self._on_sensor(msg, t_rx)
            elif kind == 113:  # HIL_GPS
                sample = self.hil.gps_sample(msg)
                if sample is not None:
                    self.links["gcs"].handle_gps(sample, forward=True)
                    if "api" in self.links:
                        self.links["api"].handle_gps(sample, forward=False)
            elif kind == 115 and self.onboard is not None:  # HIL_STATE_QUATERNION
                self.onboard.on_ground_truth(msg)
            elif kind == 147:  # BATTERY_STATUS (a plant that models its battery)
                self._on_battery(msg)
            elif kind == 253:  # STATUSTEXT: what the simulator did with a command
                self._on_sim_text(msg)
            elif kind == 77 and msg.command in _SIM_COMMANDS:  # COMMAND_ACK
                self._on_sim_ack(msg)
            else:
                self.hil.counters.other += 1

    def _on_sim_ack(self, msg) -> None:
        """The simulator's COMMAND_ACK of a forwarded command: to its oldest waiter."""
        text, self._sim_text = self._sim_text, ""
        for k, (_, command, callback) in enumerate(self._failure_waiters):
            if command == msg.command:
                del self._failure_waiters[k]
                callback(msg.result, text)
                return
        self.hil.counters.other += 1  # an ack nobody waits for (a late one)

    def _on_sim_text(self, msg) -> None:
        """A STATUSTEXT (or one 50-byte chunk of one) from the simulator."""
        chunk = _text(msg)
        chunked = getattr(msg, "id", 0) != 0
        if chunked and getattr(msg, "chunk_seq", 0) > 0:
            self._sim_text += chunk
        else:
            self._sim_text = chunk
        if not chunked or len(chunk) < 50:
            log.info("simulator: %s", self._sim_text)

    def _on_battery(self, msg) -> None:
        reading = self.hil.battery(msg)
        if reading is not None:
            for link in self.links.values():
                link.set_battery(reading.voltage_v, reading.current_a, reading.remaining)

    def _on_sensor(self, msg, t_rx: float) -> None:
        c = self.hil.counters
        c.sensor_received += 1
        event = self.plant_watch.sample(time.monotonic(), msg.time_usec)
        if event is not None:
            self._plant_event(event, time.monotonic())
        if self._replied_at is not None:  # how long the plant took to send this one
            self._gap_s += 0.1 * (t_rx - self._replied_at - self._gap_s)
        self._poll.cycle(t_rx)
        onboard = self.onboard
        if onboard is not None:
            onboard.before_sensor(msg.time_usec)
        try:
            out = self.fc.handle_sensor(msg)
        except Exception:  # noqa: BLE001 - the core never should; never die on a datagram
            c.bad_sensor += 1
            log.exception("control cycle failed; motors held at the last safe output")
            out = self.fc.output
        else:
            c.sensor_handled += 1
        reply = self.hil.actuator_controls(msg.time_usec, out.commands, out.armed)
        self._replied_at = ready = time.perf_counter()  # before the send, which may yield
        self._send_sim(reply)
        c.reply_s += ready - t_rx
        for link in self.links.values():
            link.after_cycle()
        if self._tlog is not None:
            self._tlog.after_cycle(msg.time_usec)
        done = onboard is not None and onboard.after_sensor(msg.time_usec)
        c.cycle_s += time.perf_counter() - t_rx
        if done:
            self.exit_status = onboard.exit_status
            raise _Stop  # the scenario is over: close() writes the log and the stats

    # The simulator's health, strangers, faults ---------------------------------------
    def _plant_event(self, event: str, now: float) -> None:
        """Act on a `PlantWatch` event: report, cut the motors, restart the estimator."""
        watch = self.plant_watch
        self.fc.set_sim_lost(watch.lost)  # SYS_STATUS: the sensors unhealthy while lost
        if event == "lost":
            self._announce(2, f"Simulator lost: no sensor data for {watch.timeout_s:g} s",
                           logging.WARNING)
        elif event == "cut":
            armed = self.fc.commander.armed
            if armed:
                self.fc.disarm(force=True)
            self._announce(2, f"Failsafe: no sensor data for {watch.cut_s:g} s"
                           + (", motors cut (disarmed)" if armed else ""), logging.ERROR)
        elif event == "back":
            self._announce(6, "Simulator back: sensor data again", logging.INFO)
        elif event == "restarted":
            note = ""
            if not self.fc.commander.armed:
                self.fc.estimator.reset()  # a new vehicle on the ground
                note = ": estimator restarted"
            self._announce(4, "Simulator restarted (new time base)" + note, logging.WARNING)

    def _announce(self, severity: int, text: str, level: int) -> None:
        """Log ``text`` and queue it as a STATUSTEXT on every ground-station link."""
        log.log(level, "%s", text)
        for link in self.links.values():
            link.statustext(severity, text)

    def _stranger(self, addr, now: float) -> None:
        """A HIL datagram from another address than the simulator's: count and drop it
        (logged at most every `_STRANGER_LOG_S`)."""
        self.strangers += 1
        if now - self._stranger_log_at < _STRANGER_LOG_S:
            return
        n = self.strangers - self._strangers_logged
        log.warning("%d HIL datagram(s) from %s:%d, not the simulator at %s:%d: dropped "
                    "(logged at most every %g s)", n, *addr[:2], *self.sim_addr,
                    _STRANGER_LOG_S)
        self._stranger_log_at, self._strangers_logged = now, self.strangers

    def inject_failure(self, params, on_result: Callable[[int, str], None]) -> None:
        """Forward a MAV_CMD_INJECT_FAILURE to the simulator over the HIL link.

        Parameters
        ----------
        params : sequence of 7 float
            param1..7 of the ground station's COMMAND_LONG 420 (FAILURE_UNIT,
            FAILURE_TYPE, instance, then the magnitudes of `simulator.faults_mavlink`).
        on_result : callable(result: int, text: str)
            Called exactly once, later, from the loop: with the simulator's COMMAND_ACK
            result (MAV_RESULT) and its STATUSTEXT (what it did, or why not), or with
            MAV_RESULT_FAILED (4) and a reason if it does not answer within 1 s;
            at once with MAV_RESULT_TEMPORARILY_REJECTED (1) while it is lost.
        """
        self.forward_command(MAV_CMD_INJECT_FAILURE, params, on_result)

    def forward_command(self, command: int, params,
                        on_result: Callable[[int, str], None]) -> None:
        """Send COMMAND_LONG ``command`` (param1..7 ``params``) to the simulator; then
        ``on_result`` as :meth:`inject_failure` describes (acks are matched by command,
        oldest first)."""
        p = [float(v) for v in params]
        if len(p) != 7:
            raise ValueError(f"params: 7 values (param1..7), got {len(p)}")
        if self.plant_watch.lost or not self._sim_heard:
            on_result(1, "simulator not connected")
            return
        self._send_sim(self.hil.command_long(command, p))
        self._failure_waiters.append((time.monotonic() + _FAILURE_ACK_TIMEOUT_S, int(command),
                                      on_result))

    def _gcs_failure(self, command: int, params, done: Callable[[int, str], None]
                     ) -> tuple[int, str]:
        """``GcsLink.failure_injector``: a ground station's enabled fault command
        (MAV_CMD_INJECT_FAILURE or the project's extension, MAV_CMD_USER_1 31010).

        Checked against this vehicle first, as the simulator will read it: refused at
        once (UNSUPPORTED with the reason; TEMPORARILY_REJECTED while the simulator is
        not connected). Else forwarded: IN_PROGRESS now, and ``done`` gets the
        simulator's COMMAND_ACK result with its STATUSTEXT ("Fault injected: ..." or
        "Fault refused: ..."), or FAILED if it does not answer in time; the link sends
        the final COMMAND_ACK to the ground station that asked."""
        from simulator.faults_mavlink import Unsupported, fault_command_faults

        p = _float32(params)
        faults = fault_command_faults(command, p, len(self.fc.output.commands))
        if isinstance(faults, Unsupported):
            log.warning("fault command %d refused: %s", command, faults.reason)
            return 3, f"Fault refused: {faults.reason}"  # MAV_RESULT_UNSUPPORTED
        if self.plant_watch.lost or not self._sim_heard:
            return 1, "Fault refused: simulator not connected"  # TEMPORARILY_REJECTED

        def answer(result: int, text: str) -> None:
            if result == 0:
                log.info("fault command %d: %s", command, text or "accepted")
                done(0, text or "Fault injected")
                return
            why = text or f"simulator answered MAV_RESULT {result}"
            if result == 4 and not text.startswith("Fault"):  # no answer in time
                why = f"Fault injection failed: {why}"
            elif not why.startswith("Fault refused"):
                why = f"Fault refused: {why}"
            log.warning("fault command %d: %s", command, why)
            done(result, why)

        self.forward_command(command, p, answer)
        return 5, ""  # MAV_RESULT_IN_PROGRESS: forwarded

    def _send_sim(self, data: bytes) -> None:
        try:
            self.hil_sock.sendto(data, self.sim_addr)
        except OSError:
            pass

    def close(self) -> None:
        if self.args.params is not None and self.params is not None:
            try:
                self.params.save(self.args.params)
            except OSError as exc:
                log.error("could not save parameters to %s: %s", self.args.params, exc)
        if self.onboard is not None:
            self.onboard.close()
            self.exit_status = self.exit_status or self.onboard.exit_status
        if self.args.stats is not None:
            stats = dict(vars(self.hil.counters))
            stats["poll_epochs"] = dict(zip(("blocking", "spinning"), self._poll.epochs))
            w = self.plant_watch
            stats["link"] = {"strangers": self.strangers, "gcs_truncated": self.gcs_truncated,
                             "sim_losses": w.losses,
                             "sim_restarts": w.restarts}
            stats["gcs"] = {n: vars(link.stats) for n, link in self.links.items()}
            if self.onboard is not None:
                stats["onboard"] = self.onboard.summary()
            self.args.stats.write_text(json.dumps(stats, indent=2, default=str) + "\n")
        for sock in self.sockets.values():
            sock.close()
        if self._tlog is not None:
            self._tlog.close()
        logging.shutdown()


def _text(msg) -> str:
    t = msg.text
    if isinstance(t, (bytes, bytearray)):
        t = t.decode("utf-8", "replace")
    return str(t).rstrip("\0")


def _tlog_recorder(path, links):
    """The ``--tlog`` recorder (None without it), tapping every GCS link's traffic."""
    if path is None:
        return None
    from firmware_py.tlog_recorder import TlogRecorder

    try:
        recorder = TlogRecorder(path, links["gcs"])
    except OSError as exc:
        raise SystemExit(f"quad-fc: error: cannot open --tlog {path}: "
                         f"{exc.strerror or exc}") from None
    for link in links.values():
        link.tap = recorder.record
    return recorder


def _signing(args):
    """The signing state of ``--signing-key-file`` / $QUADSITL_SIGNING_KEY (logged: on,
    with where the key came from, or off)."""
    import os

    from firmware_py.signing import Signing, SigningKeyError, load_key

    try:
        loaded = load_key(args.signing_key_file, os.environ)
    except SigningKeyError as exc:
        raise SystemExit(f"quad-fc: error: {exc}") from None
    if loaded is None:
        log.info("MAVLink signing off: any peer may command the vehicle "
                 "(--signing-key-file turns it on)")
        return Signing()
    read_only = args.unsigned_peers == "read-only"
    log.info("MAVLink signing on (key from %s): commands only from signed peers; "
             "unsigned peers get %s", loaded[1],
             "read-only service" if read_only else "nothing but telemetry")
    return Signing(loaded[0], unsigned_read_only=read_only)


def _float32(values) -> tuple[float, ...]:
    """``values`` as COMMAND_LONG's float32 params carry them."""
    import struct

    return struct.unpack(f"<{len(values)}f", struct.pack(f"<{len(values)}f", *values))


def _onboard(args, fc, forward):
    from firmware_py.onboard import Onboard

    try:
        return Onboard.from_args(args, fc, forward=forward)
    except ValueError as exc:
        raise SystemExit(f"quad-fc: error: {exc}") from None


def _vehicle_config(args):
    from firmware_py.config import VehicleConfig

    if args.vehicle is not None:
        try:
            return VehicleConfig.from_toml(args.vehicle.read_text())
        except (OSError, ValueError) as exc:
            raise SystemExit(f"quad-fc: error: vehicle config {args.vehicle}: {exc}") from None
    from quadsitl.vehicles import vehicle_config_for
    from simulator.airframe import get_airframe

    try:
        return vehicle_config_for(get_airframe(args.airframe))
    except ValueError as exc:
        raise SystemExit(f"quad-fc: error: {exc}") from None


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.INFO,
                        format="quad-fc: %(message)s", stream=sys.stderr)
    if not 1 <= args.sysid <= 255:
        print("quad-fc: error: --sysid must be in 1..255", file=sys.stderr)
        return 2
    try:
        proc = FcProcess(args)
    except SystemExit as exc:
        print(exc, file=sys.stderr)
        return 2

    def stop(signum, frame):
        raise _Stop

    signal.signal(signal.SIGINT, stop)
    signal.signal(signal.SIGTERM, stop)
    gc.collect()
    gc.freeze()  # start-up objects leave the collector's scans: no 10 ms pauses in flight
    return proc.run()


if __name__ == "__main__":
    sys.exit(main())
