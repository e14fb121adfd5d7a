"""The flight controller's side of the HIL link: what comes from the simulator besides
the control cycle, and the commands forwarded to it.

`PlantWatch` times the simulator's HIL_SENSOR stream on the wall clock (lost, motors cut,
back, restarted); `SimulatorLink` is the part of `firmware_py.fc_process.FcProcess` that
takes the HIL socket's datagrams (only from the simulator's address: others are counted
and dropped unread), reports the plant's health on every ground-station link, and
forwards fault commands (MAV_CMD_INJECT_FAILURE, the extension MAV_CMD_USER_1 31010) to
the simulator, matching its COMMAND_ACK and STATUSTEXT to the caller that waits.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from quadbase.mav_commands import FAULT_EXTENSION_CMD, MAV_CMD_INJECT_FAILURE

if TYPE_CHECKING:
    from firmware_py.gcs_link import GcsLink
    from firmware_py.hil_link import HilLink
    from firmware_py.loop import FlightController

log = logging.getLogger("quad-fc")

_SIM_COMMANDS = (MAV_CMD_INJECT_FAILURE, FAULT_EXTENSION_CMD)
_STRANGER_LOG_S = 10.0  # HIL datagrams from strangers are logged at most this often [s]
_FAILURE_ACK_TIMEOUT_S = 1.0  # a forwarded failure without a simulator ACK fails [s]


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


class SimulatorLink:
    """The flight controller's conversation with its simulator over the HIL socket,
    besides the control cycle: datagrams in, plant health, fault forwarding.

    Owns the simulator's address, whether it was heard, the `PlantWatch`, the count of
    strangers and the commands forwarded to the simulator that wait for its answer.

    Parameters
    ----------
    hil : HilLink
        The HIL codec (its counters are the process's too).
    fc : FlightController
        Told when the plant is lost, disarmed at the motor cut, its estimator restarted
        for a new plant on the ground.
    links : dict of str to GcsLink
        The ground-station links: GPS (forwarded to the flight controller through
        ``"gcs"`` only), battery readings and the plant's health texts go to them.
    send : callable
        ``send(data)``: one datagram to the simulator (errors are the callable's to
        swallow).
    sim_addr : (host, port)
        The simulator's address; datagrams from any other are dropped unread.
    timeout_s, cut_s : float
        The plant is lost after ``timeout_s``, the motors are cut after ``cut_s``
        without HIL_SENSOR [s, wall].
    on_sensor : callable
        ``on_sensor(msg, t_rx)``: the control cycle for one HIL_SENSOR received at
        ``t_rx`` [s, perf_counter] (the process's).

    Attributes
    ----------
    on_ground_truth : callable or None
        ``on_ground_truth(msg)`` gets every HIL_STATE_QUATERNION (None: ignored);
        set by the shell.
    strangers : int
        HIL datagrams from another address than the simulator's.
    """

    def __init__(self, hil: HilLink, fc: FlightController, links: dict[str, GcsLink],
                 send: Callable[[bytes], Any], sim_addr: tuple[str, int], timeout_s: float,
                 cut_s: float, on_sensor: Callable[[Any, float], None]) -> None:
        self.hil = hil
        self.fc = fc
        self.links = links
        self.send = send
        self.sim_addr = sim_addr
        self._on_sensor = on_sensor
        self.on_ground_truth: Callable[[Any], None] | None = None
        self._heard = False
        self.plant_watch = PlantWatch(timeout_s, cut_s)
        self.strangers = 0
        self._strangers_logged = 0
        self._stranger_log_at = -math.inf
        # commands forwarded to the simulator: (deadline [s, monotonic], command, callback)
        self._failure_waiters: list[tuple[float, int, Callable[[int, str], None]]] = []
        self._sim_text = ""

    @property
    def heard(self) -> bool:
        """A datagram came from the simulator's address."""
        return self._heard

    @property
    def ack_deadline_s(self) -> float | None:
        """When the oldest forwarded command fails without an answer [s, monotonic]
        (None: nothing waits)."""
        return self._failure_waiters[0][0] if self._failure_waiters else None

    def housekeeping(self, now: float) -> None:
        """The wall-clock checks at ``now`` [s, monotonic]: the plant's silence (lost,
        motors cut) and the forwarded commands' time-outs."""
        event = self.plant_watch.check(now)
        if event is not None:
            self._plant_event(event)
        self._expire_failures(now)

    def sensor_arrived(self, now: float, time_us: int) -> None:
        """A HIL_SENSOR stamped ``time_us`` arrived at ``now`` [s, monotonic]: the plant is
        there (back, or restarted if its time went back)."""
        event = self.plant_watch.sample(now, time_us)
        if event is not None:
            self._plant_event(event)

    # The HIL socket's datagrams -----------------------------------------------------
    def receive(self, buf, n: int, addr) -> None:
        """The ``n`` bytes in ``buf`` from ``addr`` on the HIL socket."""
        t_rx = time.perf_counter()
        if addr != self.sim_addr:  # checked before anything is copied or parsed
            self._stranger(addr, t_rx)
            return
        data = bytes(buf[:n])
        if not self._heard:
            self._heard = True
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
            elif kind == 115 and self.on_ground_truth is not None:  # HIL_STATE_QUATERNION
                self.on_ground_truth(msg)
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
            if reading.voltage_v is not None:
                self.fc.battery_voltage_v = reading.voltage_v
            for link in self.links.values():
                link.set_battery(reading.voltage_v, reading.current_a, reading.remaining)


    # The simulator's health, strangers, faults ---------------------------------------
    def _plant_event(self, event: str) -> None:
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
            FAILURE_TYPE, instance, then the magnitudes of `quadbase.fault_wire`).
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
        if self.plant_watch.lost or not self._heard:
            on_result(1, "simulator not connected")
            return
        self.send(self.hil.command_long(command, p))
        self._failure_waiters.append((time.monotonic() + _FAILURE_ACK_TIMEOUT_S, int(command),
                                      on_result))

    def fault_command(self, command: int, params, done: Callable[[int, str], None]
                      ) -> tuple[int, str]:
        """``GcsLink.failure_injector``: a ground station's enabled fault command
        (MAV_CMD_INJECT_FAILURE or the project's extension, MAV_CMD_USER_1 31010).

        Checked against this vehicle first, as the simulator will read it: refused at
        once (UNSUPPORTED with the reason; TEMPORARILY_REJECTED while the simulator is
        not connected). Else forwarded: IN_PROGRESS now, and ``done`` gets the
        simulator's COMMAND_ACK result with its STATUSTEXT ("Fault injected: ..." or
        "Fault refused: ..."), or FAILED if it does not answer in time; the link sends
        the final COMMAND_ACK to the ground station that asked."""
        from quadbase.fault_wire import Unsupported, fault_command_faults, float32_params

        p = float32_params(params)
        faults = fault_command_faults(command, p, len(self.fc.output.commands))
        if isinstance(faults, Unsupported):
            log.warning("fault command %d refused: %s", command, faults.reason)
            return 3, f"Fault refused: {faults.reason}"  # MAV_RESULT_UNSUPPORTED
        if self.plant_watch.lost or not self._heard:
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

    def _expire_failures(self, now: float) -> None:
        """Fail the oldest forwarded command whose simulator ACK is overdue at ``now``."""
        if self._failure_waiters and now >= self._failure_waiters[0][0]:
            self._failure_waiters.pop(0)[2](  # MAV_RESULT_FAILED
                4, f"simulator silent for {_FAILURE_ACK_TIMEOUT_S:g} s")


def _text(msg) -> str:
    t = msg.text
    if isinstance(t, (bytes, bytearray)):
        t = t.decode("utf-8", "replace")
    return str(t).rstrip("\0")
