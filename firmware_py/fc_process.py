"""The flight-controller process: its sockets, the select loop and the control cycle.

`FcProcess` binds the HIL socket and the ground-station links, wires the core
(`firmware_py.loop.FlightController`) to them and runs one thread: housekeeping on the
wall clock (parent and plant watch, heartbeats, the links' periodic work), then the HIL
socket's datagrams (one control cycle per HIL_SENSOR, answered by HIL_ACTUATOR_CONTROLS),
then the ground stations' in bounded batches. The simulator side (plant health, fault
forwarding) is a part of its own, `firmware_py.fc_sim_link.SimulatorLink` (``sim``); the
objects made from the options come from `firmware_py.fc_setup`.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import select
import socket
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from firmware_py.fc_args import resolve_address
from firmware_py.fc_setup import (
    PeerAddress,
    bind_udp,
    onboard_from_args,
    signing_from_args,
    tlog_recorder,
    udp_sender,
    vehicle_config,
)
from firmware_py.fc_sim_link import SimulatorLink
from firmware_py.load_shed import ShareLimiter
from quadbase.parent_watch import ParentWatch

log = logging.getLogger("quad-fc")

_GCS_BATCH = 16  # ground-station datagrams per socket between looks at the HIL socket
_GCS_BUDGET_S = 1e-3  # ... and at most this long [s]
GCS_SHARE = 0.1
"""Largest share of wall time spent on ground-station input (`firmware_py.load_shed`):
under a flood the ground-station sockets go unread for a while, so the control loop is
never starved of the CPU by them."""
STATS_EVERY_S = 1.0
"""``--stats`` is rewritten this often [s, wall time] while running, so a killed flight
controller leaves its counters at most this old (``"final": false``)."""
GCS_MAX_DATAGRAM = 1600
"""Ground-station datagrams are cut to this many bytes before parsing (counted as
``gcs_truncated``): room for five full MAVLink 2 frames (280 bytes at most each; the
tools send one message per datagram). pymavlink takes 3-11 ms to comb a 64 KiB datagram
of garbage (measured), which would stall the one-thread control loop."""


class _Stop(BaseException):  # noqa: N818 - a signal, not an error
    """Stop the loop (raised by the stop signals' handler, the parent watch, the end of
    the scenario); a BaseException, as KeyboardInterrupt, so that no ``except Exception``
    on the way (a control cycle's guard) takes it for a failure."""


class FcProcess:
    """Sockets, the select loop and the wiring of the core to its links.

    Parameters
    ----------
    args : argparse.Namespace
        The options of `firmware_py.fc_args.build_parser`. A bad one (an address that
        does not resolve or bind, an unreadable file) raises ``SystemExit`` with a
        one-line message.
    send_sim : callable, optional
        ``send_sim(data)``: one datagram to the simulator (default: on the HIL socket
        to ``--sim``, send errors ignored; a test passes a list's ``append``).

    Attributes
    ----------
    sim : SimulatorLink
        The simulator side: HIL datagrams, plant health, fault forwarding.
    links : dict of str to GcsLink
        The ground-station links, ``"gcs"`` and (unless ``--no-api``) ``"api"``.
    """

    def __init__(self, args: argparse.Namespace,
                 send_sim: Callable[[bytes], Any] | None = None) -> None:
        from firmware_py.build import build_flight_controller
        from firmware_py.hil_link import HilLink
        from firmware_py.params import ParamTable
        from quadbase.poll_chooser import PollChooser

        self.args = args
        self.fc = build_flight_controller(vehicle_config(args), args.gains,
                                          mag_declination_deg=args.declination,
                                          law=getattr(args, "controller", "pid"))
        self.hil = HilLink(sysid=args.sysid)
        self.sockets: dict[str, socket.socket] = {}
        self.hil_sock = bind_udp("HIL", args.hil_bind)
        self.sockets["hil"] = self.hil_sock
        params = ParamTable.from_flight_controller(self.fc)  # both links share it
        self.links = self._open_links(args, params)
        self._tlog = tlog_recorder(args.tlog, self.links)
        if args.params is not None and args.params.exists():
            params.load(args.params)
            params.apply_to(self.fc)
            log.info("parameters loaded from %s", args.params)
        self.params = params
        sim_addr = resolve_address("--sim", args.sim)
        self.sim = SimulatorLink(self.hil, self.fc, self.links,
                                 send_sim or _sender(self.hil_sock, sim_addr), sim_addr,
                                 args.sim_timeout, args.sim_cut, self._on_sensor)
        self.onboard = onboard_from_args(args, self.fc, self.sim.forward_command)
        if self.onboard is not None:
            self.sim.on_ground_truth = self.onboard.on_ground_truth
        for link in self.links.values():
            link.failure_injector = self.sim.fault_command
        self.exit_status = 0
        self._next_hb = 0.0
        self._next_periodic = 0.0
        self._busy_poll_s = max(0.0, args.busy_poll_us * 1e-6)
        self._replied_at: float | None = None
        self._gap_s = 0.0
        self._hil_buf = memoryview(bytearray(65536))  # one receive buffer, no per-cycle alloc
        self._poll = PollChooser()  # spin or block, whichever gives the shorter cycle
        self.parent_watch = ParentWatch(args.parent_pid)  # --parent-pid
        self.gcs_truncated = 0  # ground-station datagrams cut to GCS_MAX_DATAGRAM
        self.gcs_share = ShareLimiter(GCS_SHARE)
        self.stop_requested = False  # set by the stop signals' handler (`__main__`)
        self._next_stats = time.monotonic() + STATS_EVERY_S

    def _open_links(self, args: argparse.Namespace, params) -> dict:
        """The ground-station links (``gcs``, and ``api`` unless ``--no-api``), each on
        a socket of its own, sharing ``params`` and one signing state."""
        from firmware_py.autopilot_identity import AutopilotIdentity
        from firmware_py.gcs_link import GcsLink
        from firmware_py.gcs_wire import OutgoingSigning

        identity = AutopilotIdentity.named(args.autopilot)  # one for both links
        self.identity = identity  # the mission protocol reads its convention here
        now = time.monotonic()
        specs = [("gcs", args.gcs_bind, PeerAddress("--gcs", args.gcs, now=now))]
        if not args.no_api:
            specs.append(("api", args.api_bind, PeerAddress("--api", args.api, now=now)))
        self.signing = signing_from_args(args)  # one replay state for every socket and sender
        links = {}
        self._unresolved: dict[str, PeerAddress] = {}  # looked up again by housekeeping
        for link_id, (name, bind, dest) in enumerate(specs):
            sock = bind_udp(name.upper(), bind)
            self.sockets[name] = sock
            if dest.address is None:
                self._unresolved[name] = dest
            links[name] = GcsLink(self.fc, params=params, sysid=args.sysid,
                                  identity=identity,
                                  destinations=() if dest.address is None else (dest.address,),
                                  send=udp_sender(sock),
                                  signing=OutgoingSigning(self.signing, link_id))
        return links

    # The loop --------------------------------------------------------------------
    def run(self, on_start: Callable[[], None] | None = None) -> int:
        """Serve until stopped (`_Stop`: a signal, the parent's death, the scenario's
        end); ``on_start`` is called first, inside the stop handling. Closes everything
        (`close`) and returns the exit status."""
        try:
            if on_start is not None:
                on_start()
            every = list(self.sockets.values())
            hil_only = [self.hil_sock]
            names = {s: n for n, s in self.sockets.items()}
            while True:
                now = time.monotonic()
                self.housekeeping(now)
                if self._spin_for_sample():
                    continue
                now = time.monotonic()
                wake = min(self._next_hb, self._next_periodic)
                socks = every
                pc = time.perf_counter()
                if not self.gcs_share.allowed(pc):
                    socks = hil_only  # the ground stations' budget is spent: wait it out
                    wake = min(wake, now + self.gcs_share.resume_at(pc) - pc)
                timeout = max(0.0, wake - now)
                ready, _, _ = select.select(socks, [], [], timeout)
                if self.hil_sock in ready:  # the control loop first
                    self.drain(self.hil_sock, "hil")
                for sock in ready:
                    if sock is not self.hil_sock:
                        self.drain(sock, names[sock])
        except _Stop:
            pass
        finally:
            self.stop_requested = True  # a stop signal now must not cut the close short
            self.close()
        return self.exit_status

    def _spin_for_sample(self) -> bool:
        """Lockstep: poll the HIL socket for the next sample for a short while before
        blocking (a blocking receive costs a wake-up of 50-200 us on two cores; the
        plant answers in about the time it takes to step its physics). Adaptive like
        the plant's: spin 1.5 x the recent reply-to-sample gap + 30 us, at most
        ``--busy-poll-us``, and not at all when the plant is slower than that or when
        blocking has lately given the shorter cycle (`quadbase.poll_chooser.PollChooser`)."""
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
            self.sim.receive(buf, n, addr)
            return True
        self._replied_at = None  # the plant is slow now: block until it sends
        return False

    def housekeeping(self, now: float) -> None:
        """The loop's wall-clock work at ``now`` [s, monotonic]: the parent and plant
        watch, heartbeats to the simulator, ground-station names that resolve late, the
        links' periodic work, the stats file."""
        if self.stop_requested:  # a signal's _Stop was swallowed on its way: stop now
            raise _Stop
        if self.parent_watch.gone(now):  # quadsitl died: stop as on SIGTERM
            log.warning("%s", self.parent_watch.message)
            raise _Stop
        self.sim.housekeeping(now)
        for name, peer in list(self._unresolved.items()):
            address = peer.poll(now)
            if address is not None:  # the ground station's name resolves now
                self.links[name].add_destination(address)
                del self._unresolved[name]
        if now >= self._next_hb:
            self.sim.send(self.hil.heartbeat(self.fc.output.armed))
            if self.onboard is not None and self.onboard.wants_ground_truth:
                self.sim.send(self.hil.set_message_interval(115, 0))
            self._next_hb = now + 1.0
        if now >= self._next_periodic:
            lost = any(link.rc_lost(now) for link in self.links.values())
            self.fc.set_rc_lost(lost)
            for link in self.links.values():
                link.periodic(now)
            self._next_periodic = now + 0.02
        if self.args.stats is not None and now >= self._next_stats:
            self._write_stats(final=False)
            self._next_stats = now + STATS_EVERY_S

    def drain(self, sock: socket.socket, name: str) -> None:
        """Handle queued datagrams: up to 256 on the HIL socket, and on a ground-station
        socket up to `_GCS_BATCH` or `_GCS_BUDGET_S` (then the loop looks at the HIL
        socket again: a flooded GCS port cannot delay a sensor sample by more; the time
        spent is taken from `gcs_share`)."""
        hil, buf = name == "hil", self._hil_buf
        start = time.perf_counter()
        end = start + _GCS_BUDGET_S
        try:
            self._drain_batch(sock, name, hil, buf, end)
        finally:
            if not hil:
                self.gcs_share.spend(start, time.perf_counter())

    def _drain_batch(self, sock: socket.socket, name: str, hil: bool, buf, end: float) -> None:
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
                self.sim.receive(buf, n, addr)
            else:
                if len(data) > GCS_MAX_DATAGRAM:
                    self.gcs_truncated += 1
                    data = data[:GCS_MAX_DATAGRAM]
                self.links[name].handle_datagram(data, addr)


    def _on_sensor(self, msg, t_rx: float) -> None:
        c = self.hil.counters
        c.sensor_received += 1
        self.sim.sensor_arrived(time.monotonic(), msg.time_usec)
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
        self.sim.send(reply)
        c.reply_s += ready - t_rx
        for link in self.links.values():
            link.after_cycle()
        if self._tlog is not None:
            self._tlog.after_cycle(msg.time_usec)
        done = onboard is not None and onboard.after_sensor(msg.time_usec, msg)
        c.cycle_s += time.perf_counter() - t_rx
        if done and onboard is not None:
            self.exit_status = onboard.exit_status
            raise _Stop  # the scenario is over: close() writes the log and the stats


    def _write_stats(self, final: bool) -> None:
        """Write ``--stats`` whole (a temporary file renamed over it, so a reader or a
        kill never sees half a file); ``final`` at exit, when the on-board summary joins."""
        stats = dict(vars(self.hil.counters))
        stats["final"] = final
        stats["poll_epochs"] = dict(zip(("blocking", "spinning"), self._poll.epochs))
        w = self.sim.plant_watch
        stats["link"] = {"strangers": self.sim.strangers, "gcs_truncated": self.gcs_truncated,
                         "gcs_paused_s": round(self.gcs_share.paused_s, 3),
                         "gcs_pauses": self.gcs_share.pauses,
                         "sim_losses": w.losses,
                         "sim_restarts": w.restarts}
        stats["gcs"] = {n: vars(link.stats) for n, link in self.links.items()}
        if final and self.onboard is not None:
            stats["onboard"] = self.onboard.summary()
        path = Path(self.args.stats)
        tmp = path.with_name(path.name + ".tmp")
        try:
            tmp.write_text(json.dumps(stats, indent=2, default=str) + "\n")
            os.replace(tmp, path)
        except OSError as exc:
            log.error("could not write the stats to %s: %s", path, exc)

    def close(self) -> None:
        if self.args.params is not None and self.params is not None:
            try:
                self.params.refresh(self.fc)  # what the vehicle flies (e.g. AUTOTUNE's)
                self.params.save(self.args.params)
            except OSError as exc:
                log.error("could not save parameters to %s: %s", self.args.params, exc)
        if self.onboard is not None:
            self.onboard.close()
            self.exit_status = self.exit_status or self.onboard.exit_status
        if self.args.stats is not None:
            self._write_stats(final=True)
        for sock in self.sockets.values():
            sock.close()
        if self._tlog is not None:
            self._tlog.close()
        logging.shutdown()


def _sender(sock: socket.socket, address: tuple[str, int]) -> Callable[[bytes], None]:
    """``send(data)`` to ``address`` on ``sock``, ignoring a send error (UDP: a simulator
    not up yet, or gone)."""
    def send(data: bytes) -> None:
        try:
            sock.sendto(data, address)
        except OSError:
            pass
    return send
