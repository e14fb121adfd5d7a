"""Command handling of the ground-station link: COMMAND_LONG/INT, SET_MODE, stream rates.

:class:`CommandHandler` is a part of :class:`firmware_py.gcs_link.GcsLink` (that module
lists the commands and their semantics). A handler in :data:`COMMANDS` takes the seven
parameters, the frame (COMMAND_INT only) and the peer and returns ``(result, reason,
extra messages)``; :meth:`CommandHandler._command` acks, answers retransmissions from the
cache and turns refusals of state-changing commands into STATUSTEXT.

Mode numbers on the wire are ArduCopter's (:attr:`FlightMode.custom_mode`), or PX4's
main and sub-modes with ``--autopilot px4`` (`firmware_py.autopilot_identity`). Take-off
runs inside GUIDED (4), as in ArduCopter, so DO_SET_MODE 4 during a take-off is accepted
and changes nothing (MAVSDK's ``takeoff()`` sends it before NAV_TAKEOFF, and a
retransmission must not end the climb). 12, the commander's internal TAKEOFF id, is no
ArduCopter mode and is refused like any unknown number; NAV_TAKEOFF starts a take-off.

Fault commands (MAV_CMD_INJECT_FAILURE 420 and the project's extension MAV_CMD_USER_1
31010, see `quadbase.fault_wire`) follow MAVLink's command protocol for
long-running commands: refused at once (DENIED while SYS_FAILURE_EN is 0, DENIED for
garbage parameters, or what the shell's :data:`FailureInjector` refuses at once), or
acked IN_PROGRESS (progress 0) at once and, when the plant has answered, acked again
with the final result, addressed to the ground station (system, component and
address) that sent the command, after a STATUSTEXT to everyone saying what the plant
did (INFO) or why not (WARNING). A retransmission while the command is in progress is
answered IN_PROGRESS and not forwarded again; one after an ACCEPTED final answer
(confirmation above 0: a retry of a ground station whose final ack was lost) is
answered from the cache like any accepted state-changing command, while the same
command sent afresh (confirmation 0: a second gust on purpose, MAVProxy's ``long``
twice) is carried out again.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from pymavlink.dialects.v20 import common as mavlink

from quadbase.mav_commands import FAULT_EXTENSION_CMD, MAV_CMD_INJECT_FAILURE

from .autopilot_identity import AutopilotIdentity
from .commander import FlightMode, MavResult, Severity
from .gcs_nav import NAV_COMMANDS
from .gcs_telemetry import BUILDERS, DATA_STREAMS
from .gcs_wire import (
    DEFAULT_RATES_HZ,
    FORCE_MAGIC,
    MAX_RATE_HZ,
    OFF_BY_DEFAULT,
    Destination,
    Handler,
    Output,
)

if TYPE_CHECKING:
    from .gcs_telemetry import HomeReference, TelemetryStreamer
    from .gcs_wire import LinkSession, LinkStats
    from .loop import FlightController
    from .params import LinkParams

__all__ = ["COMMANDS", "FAULT_EXTENSION_CMD", "MAV_CMD_INJECT_FAILURE", "CommandHandler",
           "FailureDone", "FailureInjector"]

M = mavlink

FAULT_COMMANDS = frozenset({MAV_CMD_INJECT_FAILURE, FAULT_EXTENSION_CMD})
IN_PROGRESS = int(M.MAV_RESULT_IN_PROGRESS)
_IN_PROGRESS_HOLD_S = 10.0
"""How long a command in progress answers its retransmissions with IN_PROGRESS at most
[s] (the shell answers within about a second; this only frees a hook that never does)."""
_STATEFUL_COMMANDS = frozenset({
    M.MAV_CMD_COMPONENT_ARM_DISARM, M.MAV_CMD_NAV_TAKEOFF, M.MAV_CMD_NAV_LAND,
    M.MAV_CMD_DO_SET_MODE, *FAULT_COMMANDS,
}) | frozenset(NAV_COMMANDS)

FailureDone = Callable[[int, str], None]
"""``done(result, text)``: the final MAV_RESULT of a forwarded fault command and the
plant's text (what it did, or why not)."""
FailureInjector = Callable[[int, tuple[float, ...], FailureDone], tuple[int, str]]
"""``injector(command, params7, done) -> (result, reason)``, set by the process shell:
carries out an enabled fault command (420 or 31010, param1..7 as received). It returns
MAV_RESULT_IN_PROGRESS when it has forwarded the command, and then calls ``done``
exactly once, later, from the shell's loop (within a bounded time: FAILED when the
plant does not answer); any other result is final at once, with ``reason`` for the
STATUSTEXT, and ``done`` is not called."""
MAX_INTERVAL_US = 3600e6
"""Longest stream interval SET_MESSAGE_INTERVAL accepts [us] (an hour; longer is absurd)."""


def _message_id(value: float) -> int | None:
    """A MAVLink message id from a command parameter: a whole number 0..16777215."""
    if not (math.isfinite(value) and value == int(value) and 0 <= value <= 0xFFFFFF):
        return None
    return int(value)


@dataclass
class _Cached:
    signature: bytes
    expires: float
    snapshot: tuple | None  # None: in progress, matches whatever the vehicle does
    result: int = MavResult.ACCEPTED


def _signature(p: tuple, frame: int | None) -> bytes:
    """What makes a command a retransmission of another (same sender, same number)."""
    return struct.pack("<7f", *(float(v) for v in p)) + bytes([frame or 0])


class CommandHandler:
    """COMMAND_LONG/COMMAND_INT, SET_MODE and REQUEST_DATA_STREAM of ``GcsLink``.

    Owns the cache of recent commands (retransmissions) and the shell's
    ``failure_injector``.

    Parameters
    ----------
    fc : FlightController
        Carries out the commands.
    session : LinkSession
        Acks, replies, addressing checks, status texts, and ``emit`` for the late final
        ack of a fault command.
    stats : LinkStats
        ``duplicate_commands`` is counted here.
    telemetry : TelemetryStreamer
        Builds the messages REQUEST_MESSAGE and the capabilities request ask for.
    home : HomeReference
        Home's altitude for a take-off in an AMSL frame.
    link_params : callable
        ``link_params()``: the link's parameters now (SYS_FAILURE_EN).
    autopilot : int
        ``MAV_AUTOPILOT_ARDUPILOTMEGA``, ``_PX4`` or ``_GENERIC`` (how mode numbers are
        read, `firmware_py.autopilot_identity`).
    clock : callable
        Wall time [s].
    command_repeat_window_s : float
        An accepted command repeated within this is a retransmission [s, wall].
    identity : AutopilotIdentity, optional
        The link's personality (shared with the telemetry, which reports the modes in
        the same numbering); default: built from ``autopilot``.

    Attributes
    ----------
    failure_injector : FailureInjector or None
        Set by the shell; None refuses fault commands (no plant link).
    """

    def __init__(self, fc: FlightController, session: LinkSession, stats: LinkStats,
                 telemetry: TelemetryStreamer, home: HomeReference,
                 link_params: Callable[[], LinkParams], autopilot: int,
                 clock: Callable[[], float], command_repeat_window_s: float,
                 identity: AutopilotIdentity | None = None) -> None:
        self.fc = fc
        self.identity = identity if identity is not None else AutopilotIdentity(autopilot)
        self._session = session
        self.stats = stats
        self._telemetry = telemetry
        self._home = home
        self._link_params = link_params
        self.autopilot = autopilot
        self._clock = clock
        self.command_repeat_window_s = command_repeat_window_s
        # (sysid, compid, command) -> the last accepted or in-progress one
        self._cmd_cache: dict[tuple[int, int, int], _Cached] = {}
        self.failure_injector: FailureInjector | None = None

    def handlers(self) -> dict[str, Handler]:
        """Message type -> handler ``(msg, peer, now)`` of the messages handled here."""
        return {"COMMAND_LONG": self.on_command_long, "COMMAND_INT": self.on_command_int,
                "SET_MODE": self.on_set_mode,
                "REQUEST_DATA_STREAM": self.on_request_data_stream}

    # ------------------------------------------------------------------ commands
    def on_command_long(self, msg: Any, peer: Destination, now: float) -> list[Output]:
        p = (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7)
        return self._command(msg, peer, int(msg.command), p, None, now)

    def on_command_int(self, msg: Any, peer: Destination, now: float) -> list[Output]:
        p = (msg.param1, msg.param2, msg.param3, msg.param4, float(msg.x), float(msg.y), msg.z)
        return self._command(msg, peer, int(msg.command), p, int(msg.frame), now)

    def _command(self, msg: Any, peer: Destination, command: int, p: tuple,
                 frame: int | None, now: float) -> list[Output]:
        if not self._session.targets_me(msg.target_system, msg.target_component):
            return []
        handler = COMMANDS.get(command)
        if handler is None:
            return [self._ack(peer, command, MavResult.UNSUPPORTED)]
        key = (peer.sysid, peer.compid, command)
        signature = _signature(p, frame)
        repeat = self._repeat_result(key, signature, now,
                                     fresh=not getattr(msg, "confirmation", 0))
        if repeat is not None:
            self.stats.duplicate_commands += 1
            return [self._ack(peer, command, repeat)]
        try:
            result, reason, extra = handler(self, p, frame, peer)
        except (ArithmeticError, ValueError, TypeError) as exc:  # e.g. absurd parameters
            result, reason, extra = MavResult.FAILED, f"Command {command} failed: {exc}", ()
        if command in _STATEFUL_COMMANDS:
            self._remember(key, signature, result, now)
        out = [self._ack(peer, command, result)]
        out.extend(self._session.reply(peer, m) for m in extra)
        if result not in (MavResult.ACCEPTED, IN_PROGRESS) and reason and (
                command in _STATEFUL_COMMANDS):
            # (refused requests for messages or rates are not worth a line in the GCS log)
            severity = Severity.CRITICAL if command == M.MAV_CMD_COMPONENT_ARM_DISARM else (
                Severity.WARNING)
            out.extend(self._session.texts_now(severity, reason))
        return out

    def _vehicle_snapshot(self) -> tuple:
        c = self.fc.commander
        return c.state, c.mode

    def _repeat_result(self, key: tuple[int, int, int], signature: bytes, now: float,
                       fresh: bool = False) -> int | None:
        """The answer to a retransmission (None: not one, run the command).

        A retransmission is the same command from the same sender while it is in
        progress (answered IN_PROGRESS), or within the window after it was accepted
        while nothing changed since (answered ACCEPTED; for a fault command only when it
        is not ``fresh``, i.e. its ``confirmation`` is above 0, as MAVLink's ground
        stations count it up on a resend: the same gust sent again with confirmation 0 is
        a second gust, not a retry after a lost ack). Only accepted and in-progress
        commands are remembered (a refused one did nothing, so running it again is safe
        and lets a retry succeed); an accepted entry stops matching once the vehicle's
        state or mode has changed (e.g. an auto-disarm after an accepted arm).
        """
        cached = self._cmd_cache.get(key)
        if cached is None or cached.signature != signature or now >= cached.expires:
            return None
        if cached.snapshot is not None and cached.snapshot != self._vehicle_snapshot():
            return None
        if fresh and cached.result == MavResult.ACCEPTED and key[2] in FAULT_COMMANDS:
            return None  # a fault again on purpose (a gust adds to the one before)
        return cached.result

    def _remember(self, key: tuple[int, int, int], signature: bytes, result: int,
                  now: float) -> None:
        for k in [k for k, v in self._cmd_cache.items() if v.expires <= now]:
            del self._cmd_cache[k]
        if result == MavResult.ACCEPTED:
            self._cmd_cache[key] = _Cached(signature, now + self.command_repeat_window_s,
                                           self._vehicle_snapshot())
        elif result == IN_PROGRESS:
            self._cmd_cache[key] = _Cached(signature, now + _IN_PROGRESS_HOLD_S, None,
                                           IN_PROGRESS)
        else:
            self._cmd_cache.pop(key, None)

    def _ack(self, peer: Destination, command: int, result: int,
             ids: tuple[int, int] | None = None) -> Output:
        """COMMAND_ACK to ``peer``, addressed to ``ids`` (default: its ids as last heard)."""
        system, component = ids if ids is not None else (peer.sysid, peer.compid)
        return self._session.reply(peer, mavlink.MAVLink_command_ack_message(
            command, int(result), 0, 0, system, component))

    def _cmd_arm_disarm(self, p: tuple, frame: int | None, peer: Destination) -> tuple:
        force = abs(p[1] - FORCE_MAGIC) < 0.5
        if p[0] == 1.0:
            r = self.fc.arm(force)
        elif p[0] == 0.0:
            r = self.fc.disarm(force)
        else:
            return MavResult.DENIED, f"Arm/disarm: param1 must be 1 or 0, got {p[0]:g}", ()
        return r.result, r.reason, ()

    def _cmd_takeoff(self, p: tuple, frame: int | None, peer: Destination) -> tuple:
        altitude = p[6]
        if math.isnan(altitude):
            altitude = self.fc.commander.params.takeoff_altitude_default_m
        elif frame in (M.MAV_FRAME_GLOBAL, M.MAV_FRAME_GLOBAL_INT):
            home = self._home.home
            if home is None:
                return MavResult.DENIED, "Takeoff denied: AMSL altitude but no home yet", ()
            altitude -= home.alt_amsl_m
        elif frame not in (None, M.MAV_FRAME_GLOBAL_RELATIVE_ALT,
                           M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT):
            return MavResult.DENIED, f"Takeoff denied: frame {frame} not supported", ()
        # PX4 holds (AUTO.LOITER, our GUIDED) after its AUTO.TAKEOFF; ArduCopter stays in
        # the mode the take-off began in (GUIDED) or goes to the hold mode.
        then = FlightMode.GUIDED if self.identity.is_px4 else None
        r = self.fc.takeoff(float(altitude), then)
        return r.result, r.reason, ()

    def _cmd_land(self, p: tuple, frame: int | None, peer: Destination) -> tuple:
        r = self.fc.land()
        return r.result, r.reason, ()

    def _cmd_set_mode(self, p: tuple, frame: int | None, peer: Destination) -> tuple:
        base, custom, sub = p[0], p[1], p[2]
        if not (math.isfinite(base) and int(base) & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED):
            return MavResult.DENIED, "Mode change denied: only custom modes are supported", ()
        if not (math.isfinite(custom) and custom == int(custom)):
            return MavResult.DENIED, f"Mode change denied: custom mode {custom!r}", ()
        sub_mode = int(sub) if math.isfinite(sub) else 0
        mode = self._translate_mode(int(custom), sub_mode)
        if mode is None:
            return (MavResult.UNSUPPORTED,
                    f"Mode change denied: unknown mode {int(custom)}", ())
        if mode is FlightMode.GUIDED and self.fc.commander.mode is FlightMode.TAKEOFF:
            return MavResult.ACCEPTED, "", ()  # taking off is GUIDED on the wire: keep climbing
        r = self.fc.set_mode(mode)
        if r.result == MavResult.ACCEPTED:
            self.identity.mode_requested(int(custom), sub_mode)
        return r.result, r.reason, ()

    def _translate_mode(self, custom: int, sub: int) -> FlightMode | None:
        """The mode a wire number means in this link's personality
        (:meth:`AutopilotIdentity.decode_mode`: ArduCopter's numbers, PX4's main and
        sub-mode, or GENERIC's mix); None if none."""
        return self.identity.decode_mode(custom, sub)

    def _cmd_request_message(self, p: tuple, frame: int | None, peer: Destination) -> tuple:
        msg_id = _message_id(p[0])
        if msg_id is None:
            return MavResult.DENIED, f"Request message: param1 {p[0]!r} not a message id", ()
        if msg_id not in BUILDERS:
            return MavResult.DENIED, f"Request message: message {msg_id} not available", ()
        msg = self._telemetry.build(msg_id)
        if msg is None:
            return MavResult.FAILED, "", ()
        return MavResult.ACCEPTED, "", (msg,)

    def _cmd_inject_failure(self, p: tuple, frame: int | None, peer: Destination,
                            command: int = MAV_CMD_INJECT_FAILURE) -> tuple:
        """A fault command (MAV_CMD_INJECT_FAILURE: param1 FAILURE_UNIT, param2
        FAILURE_TYPE, param3 instance; or :data:`FAULT_EXTENSION_CMD`): refused unless
        SYS_FAILURE_EN; then the shell's ``failure_injector`` decides, IN_PROGRESS while
        it forwards the command to the plant (the final ack follows, :meth:`_fault_done`).
        """
        if not self._link_params().failure_injection_enabled:
            return MavResult.DENIED, "failure injection disabled (SYS_FAILURE_EN)", ()
        names = (("unit", "type", "instance") if command == MAV_CMD_INJECT_FAILURE
                 else ("kind",))
        for name, v in zip(names, p):
            if not (math.isfinite(v) and v == int(v) and 0 <= v <= 0xFFFF):
                return (MavResult.DENIED,
                        f"Failure injection denied: {name} {v!r} not a whole number 0..65535",
                        ())
        injector = self.failure_injector
        if injector is None:
            return MavResult.UNSUPPORTED, "no plant link for failure injection", ()
        request = _FaultRequest(self._fault_done, peer, command, _signature(p, frame))
        result, reason = injector(command, tuple(float(v) for v in p), request.done)
        if request.early is not None:  # answered while the hook ran: that is final
            result, reason = request.early
        elif int(result) == IN_PROGRESS:
            request.phase = "waiting"
            return IN_PROGRESS, "", ()
        request.phase = "over"
        result = int(result)
        if result == MavResult.ACCEPTED:
            if reason:
                self._session.statustext(Severity.INFO, reason)
            return result, "", ()
        return result, reason or _result_text(command, result), ()

    def _fault_done(self, peer: Destination, key: tuple[int, int, int], signature: bytes,
                    result: int, text: str) -> None:
        """The final answer of an in-progress fault command: the plant's text to
        everyone, then the COMMAND_ACK to the ground station that sent it."""
        now = self._clock()
        cached = self._cmd_cache.get(key)
        if cached is not None and cached.result == IN_PROGRESS and (
                cached.signature == signature):
            self._remember(key, signature, result, now)
        accepted = result == MavResult.ACCEPTED
        text = text or ("" if accepted else _result_text(key[2], result))
        out = self._session.texts_now(Severity.INFO if accepted else Severity.WARNING,
                              text) if text else []
        out.append(self._ack(peer, key[2], result, ids=key[:2]))
        self._session.emit(out)

    def on_set_mode(self, msg: Any, peer: Destination, now: float) -> list[Output]:
        """SET_MODE (deprecated, still sent by some tools): as DO_SET_MODE, acked as such."""
        if not self._session.targets_me(msg.target_system):
            return []
        custom, sub = self.identity.split_custom_mode(int(msg.custom_mode))
        p = (float(msg.base_mode), float(custom), float(sub), 0.0, 0.0, 0.0, 0.0)
        result, reason, _ = self._cmd_set_mode(p, None, peer)
        out = [self._ack(peer, M.MAV_CMD_DO_SET_MODE, result)]
        if result != MavResult.ACCEPTED and reason:
            out.extend(self._session.texts_now(Severity.WARNING, reason))
        return out

    def _cmd_autopilot_capabilities(self, p: tuple, frame: int | None, peer: Destination) -> tuple:
        if p[0] != 1.0:  # param1 1: "request autopilot version"; nothing else is defined
            return MavResult.DENIED, f"Capabilities: param1 must be 1, got {p[0]!r}", ()
        return MavResult.ACCEPTED, "", (self._telemetry.autopilot_version(),)

    def _cmd_set_message_interval(self, p: tuple, frame: int | None, peer: Destination) -> tuple:
        dest = peer
        msg_id, interval_us = _message_id(p[0]), p[1]
        if msg_id not in DEFAULT_RATES_HZ and msg_id not in OFF_BY_DEFAULT:
            return MavResult.DENIED, f"Message interval: message {p[0]:g} not streamed", ()
        if interval_us == -1 and msg_id == M.MAVLINK_MSG_ID_HEARTBEAT:
            return MavResult.DENIED, "Message interval: HEARTBEAT cannot be disabled", ()
        if interval_us == -1 or (interval_us == 0 and msg_id in OFF_BY_DEFAULT):
            dest.intervals_s[msg_id] = None
        elif interval_us == 0:
            dest.intervals_s[msg_id] = 1.0 / DEFAULT_RATES_HZ[msg_id]
        elif math.isfinite(interval_us) and 0 < interval_us <= MAX_INTERVAL_US:
            dest.intervals_s[msg_id] = max(interval_us * 1e-6, 1.0 / MAX_RATE_HZ)
        else:
            return (MavResult.DENIED, f"Message interval: {interval_us!r} us (-1 off, 0 "
                    f"default, or 1..{MAX_INTERVAL_US:.0f})", ())
        dest.next_due.pop(msg_id, None)
        return MavResult.ACCEPTED, "", ()

    def _cmd_get_message_interval(self, p: tuple, frame: int | None, peer: Destination) -> tuple:
        msg_id = _message_id(p[0])
        if msg_id is None:
            return MavResult.DENIED, f"Message interval: param1 {p[0]!r} not a message id", ()
        interval = peer.intervals_s.get(msg_id, 0.0)
        interval_us = -1 if interval is None else round(interval * 1e6)
        return MavResult.ACCEPTED, "", (mavlink.MAVLink_message_interval_message(
            msg_id, interval_us),)

    # ------------------------------------------------------------------ streams
    def on_request_data_stream(self, msg: Any, peer: Destination, now: float) -> list[Output]:
        if not self._session.targets_me(msg.target_system, msg.target_component):
            return []
        stream = int(msg.req_stream_id)
        if stream == M.MAV_DATA_STREAM_ALL:
            ids = tuple(i for group in DATA_STREAMS.values() for i in group)
        else:
            ids = DATA_STREAMS.get(stream, ())
        rate = float(msg.req_message_rate)
        for msg_id in ids:
            if msg.start_stop and rate > 0:
                peer.intervals_s[msg_id] = 1.0 / min(rate, MAX_RATE_HZ)
            else:
                peer.intervals_s[msg_id] = None
            peer.next_due.pop(msg_id, None)
        return []


class _FaultRequest:
    """One fault command handed to the shell's injector: who sent it, and its ``done``.

    ``phase`` is "calling" while the hook runs (an answer then is kept in ``early`` and
    is the command's result), "waiting" after an IN_PROGRESS (the first answer becomes
    the final ack) and "over" after that (later answers are ignored).
    """

    def __init__(self, finish: Callable[[Destination, tuple[int, int, int], bytes, int, str],
                                        None],
                 peer: Destination, command: int, signature: bytes) -> None:
        self.finish, self.peer, self.signature = finish, peer, signature
        self.key = (peer.sysid, peer.compid, command)
        self.phase = "calling"
        self.early: tuple[int, str] | None = None

    def done(self, result: int, text: str) -> None:
        """:data:`FailureDone`: the final result and the plant's text."""
        if self.phase == "calling" and self.early is None:
            self.early = (int(result), str(text))
        elif self.phase == "waiting":
            self.phase = "over"
            self.finish(self.peer, self.key, self.signature, int(result), str(text))


def _fault_handler(command: int) -> Callable[..., tuple]:
    """The handler of a fault command, bound to its number (one handler for both)."""
    def handle(link: CommandHandler, p: tuple, frame: int | None, peer: Destination) -> tuple:
        return link._cmd_inject_failure(p, frame, peer, command)
    return handle


def _result_text(command: int, result: int) -> str:
    """``"Failure injection: DENIED"``-style text for a result that came without one."""
    entry = M.enums["MAV_RESULT"].get(int(result))
    name = entry.name.removeprefix("MAV_RESULT_") if entry is not None else str(result)
    what = "Failure injection" if command == MAV_CMD_INJECT_FAILURE else "Fault command"
    return f"{what}: {name}"


COMMANDS: dict[int, Callable[..., tuple]] = {
    M.MAV_CMD_COMPONENT_ARM_DISARM: CommandHandler._cmd_arm_disarm,
    M.MAV_CMD_NAV_TAKEOFF: CommandHandler._cmd_takeoff,
    M.MAV_CMD_NAV_LAND: CommandHandler._cmd_land,
    M.MAV_CMD_DO_SET_MODE: CommandHandler._cmd_set_mode,
    M.MAV_CMD_REQUEST_MESSAGE: CommandHandler._cmd_request_message,
    M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: CommandHandler._cmd_autopilot_capabilities,
    M.MAV_CMD_SET_MESSAGE_INTERVAL: CommandHandler._cmd_set_message_interval,
    M.MAV_CMD_GET_MESSAGE_INTERVAL: CommandHandler._cmd_get_message_interval,
    MAV_CMD_INJECT_FAILURE: _fault_handler(MAV_CMD_INJECT_FAILURE),
    FAULT_EXTENSION_CMD: _fault_handler(FAULT_EXTENSION_CMD),
    **NAV_COMMANDS,  # navigation: firmware_py.gcs_nav
}
