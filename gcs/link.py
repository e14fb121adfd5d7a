"""The ground station's MAVLink connection to one vehicle (shell: sockets, clocks, pymavlink).

Interface (kept stable for the other ``gcs`` modules)::

    link = VehicleLink.connect(url, *, sysid=255, compid=190, target=None,
                               timeout_s=10.0, tlog_path=None)   # or open_link(args)
    link.conn                 # the pymavlink mavutil connection
    link.target_system, link.target_component
    link.state                # gcs.state.VehicleState, refreshed by poll()
    link.poll(timeout_s=0.0) -> list of messages received
    link.command(cmd_id, params7, timeout_s=None, retries=3) -> CommandOutcome
    link.arm(force=False); link.disarm(force=False); link.set_mode(name)
    link.takeoff(alt_m); link.land()
    link.send_manual_control(x, y, z, r, buttons=0); link.send_rc_override(channels)
    link.param_get(name) / link.param_set(name, value) -> ParamValue
    link.param_list(pattern=None) -> dict NAME -> ParamValue
    link.close()

``url`` is a pymavlink connection string: ``udpin:HOST:PORT`` (listen, the default
``udpin:127.0.0.1:14550`` is where the flight controller sends GCS telemetry),
``udpout:HOST:PORT`` (talk first), ``tcp:HOST:PORT``, a serial device. ``connect``
sends the GCS heartbeat (MAV_TYPE_GCS, MAV_AUTOPILOT_INVALID) at once and then at 1 Hz
from :meth:`VehicleLink.poll`, and waits up to ``timeout_s`` for the heartbeat of a
vehicle (any non-GCS component, or system ``target``); without one it raises
:class:`LinkError` with a one-line message.

Commands follow the MAVLink command protocol (:class:`gcs.commands.CommandRetry`):
COMMAND_LONG, resent with ``confirmation`` + 1 about every second, ``retries`` times;
ACK IN_PROGRESS extends the wait. A refusal raises :class:`CommandError`, whose
message names the command, the MAV_RESULT and the vehicle's reason (the STATUSTEXT it
sends with a refusal, when one comes within a fraction of a second).

Parameters: PARAM_REQUEST_READ / PARAM_SET / PARAM_REQUEST_LIST with retries; a set is
verified by the PARAM_VALUE echo, and a refusal (the vehicle answers with its old value
and a STATUSTEXT) raises :class:`ParamError` with the vehicle's reason. Integer
parameters travel C-cast in the float for ArduPilot and byte-wise otherwise.

Every message received and sent is appended to ``tlog_path`` (when given) in the tlog
format of pymavlink and MAVProxy: an 8-byte big-endian time stamp [us since the Unix
epoch], then the raw MAVLink frame; ``mavlogdump.py`` reads it.
"""

from __future__ import annotations

import fnmatch
import math
import os
import struct
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

os.environ.setdefault("MAVLINK20", "1")  # before pymavlink is imported: send MAVLink 2
from pymavlink import mavutil  # noqa: E402

from .commands import (  # noqa: E402
    ARDUCOPTER,
    CommandOutcome,
    CommandRetry,
    ModeTable,
    check_param_name,
    decode_param_value,
    echo_matches,
    encode_param_value,
    format_value,
)
from .state import VehicleState  # noqa: E402

__all__ = ["CommandError", "LinkError", "ParamError", "ParamValue", "VehicleLink", "open_link"]

M = mavutil.mavlink
DEFAULT_URL = "udpin:127.0.0.1:14550"
FORCE_MAGIC = 21196  # COMPONENT_ARM_DISARM param2: bypass checks (MAVLink common.xml)
HEARTBEAT_PERIOD_S = 1.0
COMMAND_INTERVAL_S = 1.0
REASON_WAIT_S = 0.3
"""How long to wait after a refusal for the STATUSTEXT that explains it [s]."""
STATE_WAIT_S = 3.0
"""How long to wait for the heartbeat to show an accepted arm/disarm/mode [s]."""
PARAM_RETRY_S = 1.0
_TYPE_NAMES = {M.MAV_PARAM_TYPE_UINT8: "UINT8", M.MAV_PARAM_TYPE_INT8: "INT8",
               M.MAV_PARAM_TYPE_UINT16: "UINT16", M.MAV_PARAM_TYPE_INT16: "INT16",
               M.MAV_PARAM_TYPE_UINT32: "UINT32", M.MAV_PARAM_TYPE_INT32: "INT32",
               M.MAV_PARAM_TYPE_REAL32: "REAL32"}


class LinkError(RuntimeError):
    """No vehicle (no heartbeat in time), a bad URL, or the link went silent."""


class CommandError(RuntimeError):
    """A command the vehicle refused or did not answer.

    Attributes
    ----------
    outcome : CommandOutcome
        How it ended (``outcome.name`` is the MAV_RESULT name or ``"TIMEOUT"``).
    reason : str
        The vehicle's STATUSTEXT about it ("" when none came).
    """

    def __init__(self, message: str, outcome: CommandOutcome, reason: str = "") -> None:
        super().__init__(message)
        self.outcome = outcome
        self.reason = reason


class ParamError(RuntimeError):
    """An unknown parameter, a refused value or no answer."""


@dataclass(frozen=True)
class ParamValue:
    """One parameter as the vehicle reports it: ``name``, ``value``, MAV_PARAM_TYPE
    ``param_type``, ``index`` and the vehicle's parameter ``count``."""

    name: str
    value: float
    param_type: int
    index: int
    count: int

    @property
    def type_name(self) -> str:
        """``"REAL32"``, ``"INT32"``, ..."""
        return _TYPE_NAMES.get(self.param_type, str(self.param_type))

    def __str__(self) -> str:
        return f"{self.name} = {format_value(self.value)}"


def _is_vehicle(msg: Any, target: int | None) -> bool:
    if msg.get_type() != "HEARTBEAT":
        return False
    if target is not None:
        return msg.get_srcSystem() == target and msg.type != M.MAV_TYPE_GCS
    return msg.type != M.MAV_TYPE_GCS and msg.autopilot != M.MAV_AUTOPILOT_INVALID


def _mode_table(msg: Any) -> ModeTable:
    """Mode names for a heartbeat: ArduCopter's (ours) for copters, pymavlink's else."""
    mapping = mavutil.mode_mapping_bynumber(msg.type)
    if mapping is None or mapping == mavutil.mode_mapping_acm:
        return ARDUCOPTER
    return ModeTable.from_mapping(mapping)


def _check_id(name: str, value: int) -> int:
    if not isinstance(value, int) or not 1 <= value <= 255:
        raise ValueError(f"{name}: must be an integer 1..255, got {value!r}")
    return value


class VehicleLink:
    """One MAVLink connection to one vehicle (use :meth:`connect`)."""

    def __init__(self, conn: Any, *, target_system: int, target_component: int,
                 tlog: Any = None) -> None:
        self.conn = conn
        self.target_system = target_system
        self.target_component = target_component
        self.state = VehicleState()
        self.bytewise_params = True
        self._tlog = tlog
        self._next_heartbeat = 0.0
        conn.mav.set_send_callback(self._on_send)

    # ------------------------------------------------------------------ connection
    @classmethod
    def connect(cls, url: str = DEFAULT_URL, *, sysid: int = 255, compid: int = 190,
                target: int | None = None, timeout_s: float = 10.0,
                tlog_path: str | Path | None = None) -> VehicleLink:
        """Open ``url`` and wait for a vehicle's heartbeat.

        Parameters
        ----------
        url : str
            pymavlink connection string (``udpin:HOST:PORT``, ``udpout:HOST:PORT``, ...).
        sysid, compid : int
            This ground station's MAVLink system and component ids (1..255).
        target : int or None
            The vehicle's system id (None: the first vehicle heard).
        timeout_s : float
            How long to wait for the vehicle's heartbeat [s] (> 0).
        tlog_path : path or None
            Append every message to this tlog.

        Raises
        ------
        LinkError
            The URL cannot be opened or no vehicle heartbeat came in ``timeout_s``.
        """
        _check_id("sysid", sysid)
        _check_id("compid", compid)
        if target is not None:
            _check_id("target", target)
        if not (math.isfinite(timeout_s) and timeout_s > 0):
            raise ValueError(f"timeout_s: must be a finite number > 0, got {timeout_s!r}")
        try:
            conn = mavutil.mavlink_connection(url, source_system=sysid, source_component=compid,
                                              autoreconnect=False)
        except Exception as exc:  # pymavlink raises OSError, ValueError, serial errors...
            raise LinkError(f"cannot open {url!r}: {exc}") from None
        tlog = None
        if tlog_path is not None:
            Path(tlog_path).parent.mkdir(parents=True, exist_ok=True)
            tlog = open(tlog_path, "ab")  # noqa: SIM115 - closed by close()
        link = cls(conn, target_system=target or 0, target_component=0, tlog=tlog)
        try:
            link._wait_for_vehicle(url, target, timeout_s)
        except BaseException:
            link.close()
            raise
        return link

    def _wait_for_vehicle(self, url: str, target: int | None, timeout_s: float) -> None:
        end = time.monotonic() + timeout_s
        while True:
            left = end - time.monotonic()
            if left <= 0:
                who = "a vehicle" if target is None else f"vehicle {target}"
                raise LinkError(f"no heartbeat from {who} on {url} within {timeout_s:g} s")
            self._heartbeat_due()
            msg = self._recv(min(left, 0.2))
            if msg is not None and _is_vehicle(msg, target):
                self.target_system = msg.get_srcSystem()
                self.target_component = msg.get_srcComponent()
                self.bytewise_params = msg.autopilot != M.MAV_AUTOPILOT_ARDUPILOTMEGA
                self.state = self.state.with_modes(_mode_table(msg))
                self._update(msg)
                return

    def close(self) -> None:
        """Close the connection and the tlog (idempotent)."""
        if self._tlog is not None:
            self._tlog.close()
            self._tlog = None
        if self.conn is not None:
            try:
                self.conn.close()
            finally:
                self.conn = None

    def __enter__(self) -> VehicleLink:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    # ------------------------------------------------------------------ receiving
    def _log(self, buf: bytes) -> None:
        if self._tlog is not None and buf:
            self._tlog.write(struct.pack(">Q", int(time.time() * 1e6)) + bytes(buf))

    def _on_send(self, msg: Any) -> None:
        self._log(msg.get_msgbuf())

    def _recv(self, timeout_s: float) -> Any:
        """One message (or None), logged; blocks up to ``timeout_s`` [s]."""
        if timeout_s > 0:
            msg = self.conn.recv_match(blocking=True, timeout=timeout_s)
        else:
            msg = self.conn.recv_match(blocking=False)
        if msg is None or msg.get_type() == "BAD_DATA":
            return None
        self._log(msg.get_msgbuf())
        return msg

    def _update(self, msg: Any) -> None:
        if msg.get_srcSystem() != self.target_system:
            return
        if msg.get_type() == "HEARTBEAT" and msg.get_srcComponent() != self.target_component:
            return  # another component of the vehicle (a camera, a gimbal)
        self.state = self.state.updated(msg.get_type(), msg, time.monotonic())

    def _heartbeat_due(self) -> None:
        now = time.monotonic()
        if now >= self._next_heartbeat:
            self._next_heartbeat = now + HEARTBEAT_PERIOD_S
            self.conn.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0,
                                         M.MAV_STATE_ACTIVE)

    def poll(self, timeout_s: float = 0.0) -> list[Any]:
        """Read what is pending (waiting up to ``timeout_s`` [s] for the first message).

        Updates :attr:`state`, writes the tlog and sends the 1 Hz GCS heartbeat.
        Returns the messages received, in order (from every system).
        """
        self._heartbeat_due()
        out: list[Any] = []
        first = self._recv(timeout_s)
        while first is not None:
            out.append(first)
            self._update(first)
            first = self._recv(0.0)
        self._heartbeat_due()
        return out

    def _wait(self, until_s: float) -> list[Any]:
        """Poll until a message arrives or ``until_s`` (monotonic) passes."""
        return self.poll(max(0.0, min(until_s - time.monotonic(), 0.1)))

    # ------------------------------------------------------------------ commands
    def _send_command(self, command: int, params7: Sequence[float], confirmation: int) -> None:
        p = [float(v) for v in params7]
        self.conn.mav.command_long_send(self.target_system, self.target_component, command,
                                        confirmation, *p)

    def command(self, cmd_id: int, params7: Sequence[float], *, timeout_s: float | None = None,
                retries: int = 3) -> CommandOutcome:
        """Send COMMAND_LONG ``cmd_id`` with the retry rules; the outcome when ACCEPTED.

        Parameters
        ----------
        cmd_id : int
            ``MAV_CMD`` number.
        params7 : sequence of 7 floats
            param1..param7 (NaN for unused ones where the command allows it).
        timeout_s : float or None
            Longest wait after an IN_PROGRESS ack [s] (None: 10 s).
        retries : int
            Resends when no ack comes within a second.

        Raises
        ------
        CommandError
            Not ACCEPTED (``outcome.name`` DENIED, TEMPORARILY_REJECTED, ... or TIMEOUT).
        """
        if len(params7) != 7:
            raise ValueError(f"params7: expected 7 values, got {len(params7)}")
        retry = CommandRetry(cmd_id, retries=retries, interval_s=COMMAND_INTERVAL_S,
                             progress_timeout_s=10.0 if timeout_s is None else timeout_s)
        sent_at = time.monotonic()
        self.poll()  # drop stale acks of earlier commands
        self._send_command(cmd_id, params7, retry.start(time.monotonic()))
        while not retry.done:
            for msg in self._wait(retry.next_event_s() or time.monotonic()):
                if (msg.get_type() == "COMMAND_ACK" and msg.get_srcSystem() == self.target_system
                        and msg.target_system in (0, self.conn.source_system)):
                    retry.on_ack(msg.command, msg.result, time.monotonic())
            confirmation = retry.tick(time.monotonic())
            if confirmation is not None:
                self._send_command(cmd_id, params7, confirmation)
        outcome = retry.outcome
        assert outcome is not None
        if outcome.accepted:
            return outcome
        reason = "" if outcome.timed_out else self._reason_since(sent_at)
        name = _command_name(cmd_id)
        if outcome.timed_out:
            message = (f"{name}: no answer from vehicle {self.target_system} after "
                       f"{outcome.attempts} attempts ({outcome.elapsed_s:.1f} s)")
        else:
            message = f"{name}: {outcome.name}" + (f": {reason}" if reason else "")
        raise CommandError(message, outcome, reason)

    def _reason_since(self, since_s: float) -> str:
        """The latest warning-or-worse STATUSTEXT since ``since_s``, waiting briefly."""
        end = time.monotonic() + REASON_WAIT_S
        while True:
            texts = [t for t in self.state.texts_since(since_s) if t.severity <= 4]
            if texts or time.monotonic() >= end:
                return texts[-1].text if texts else ""
            self._wait(end)

    def wait_state(self, predicate: Any, timeout_s: float) -> bool:
        """Poll until ``predicate(state)`` holds (True) or ``timeout_s`` passes (False)."""
        end = time.monotonic() + timeout_s
        while not predicate(self.state):
            if time.monotonic() >= end:
                return False
            self._wait(end)
        return True

    def arm(self, force: bool = False) -> CommandOutcome:
        """Arm (``force``: bypass the pre-arm checks); waits for the armed heartbeat."""
        out = self.command(M.MAV_CMD_COMPONENT_ARM_DISARM,
                           (1, FORCE_MAGIC if force else 0, 0, 0, 0, 0, 0))
        self.wait_state(lambda s: s.armed is True, STATE_WAIT_S)
        return out

    def disarm(self, force: bool = False) -> CommandOutcome:
        """Disarm (``force``: even in flight); waits for the disarmed heartbeat."""
        out = self.command(M.MAV_CMD_COMPONENT_ARM_DISARM,
                           (0, FORCE_MAGIC if force else 0, 0, 0, 0, 0, 0))
        self.wait_state(lambda s: s.armed is False, STATE_WAIT_S)
        return out

    def set_mode(self, name: str) -> CommandOutcome:
        """Switch to flight mode ``name`` (DO_SET_MODE with the custom mode number).

        Raises
        ------
        gcs.commands.UnknownModeError
            A name the vehicle's mode table does not have (nothing is sent).
        """
        number = self.state.modes.number(name)
        out = self.command(M.MAV_CMD_DO_SET_MODE,
                           (M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, number, 0, 0, 0, 0, 0))
        self.wait_state(lambda s: s.custom_mode == number, STATE_WAIT_S)
        return out

    def takeoff(self, alt_m: float) -> CommandOutcome:
        """NAV_TAKEOFF to ``alt_m`` [m] above home."""
        if not math.isfinite(alt_m):
            raise ValueError(f"takeoff altitude: must be finite, got {alt_m!r}")
        return self.command(M.MAV_CMD_NAV_TAKEOFF, (0, 0, 0, math.nan, math.nan, math.nan, alt_m))

    def land(self) -> CommandOutcome:
        """NAV_LAND where the vehicle is."""
        return self.command(M.MAV_CMD_NAV_LAND, (0, 0, 0, math.nan, math.nan, math.nan, math.nan))

    # ------------------------------------------------------------------ sticks
    def send_manual_control(self, x: int, y: int, z: int, r: int, buttons: int = 0) -> None:
        """MANUAL_CONTROL: x pitch, y roll, r yaw in -1000..1000, z throttle 0..1000."""
        self.conn.mav.manual_control_send(self.target_system, int(x), int(y), int(z), int(r),
                                          int(buttons))
        self._heartbeat_due()

    def send_rc_override(self, channels: Sequence[int]) -> None:
        """RC_CHANNELS_OVERRIDE of up to 18 channels [us] (0 = leave the channel as it is)."""
        if len(channels) > 18:
            raise ValueError(f"channels: at most 18, got {len(channels)}")
        values = [int(c) for c in channels] + [0] * (18 - len(channels))
        self.conn.mav.rc_channels_override_send(self.target_system, self.target_component,
                                                *values)
        self._heartbeat_due()

    # ------------------------------------------------------------------ parameters
    def _param_value(self, msg: Any) -> ParamValue:
        value = decode_param_value(msg.param_value, msg.param_type, bytewise=self.bytewise_params)
        name = msg.param_id if isinstance(msg.param_id, str) else msg.param_id.decode()
        return ParamValue(name.split("\x00", 1)[0], value, int(msg.param_type),
                          int(msg.param_index), int(msg.param_count))

    def _param_messages(self, msgs: list[Any]) -> list[ParamValue]:
        return [self._param_value(m) for m in msgs
                if m.get_type() == "PARAM_VALUE" and m.get_srcSystem() == self.target_system]

    def _param_request(self, name: str, *, retries: int, action: Any,
                       match: Any) -> ParamValue:
        """Send ``action()`` until a PARAM_VALUE for ``name`` passes ``match`` or a
        STATUSTEXT naming the parameter says why not."""
        sent_at = time.monotonic()
        for _ in range(retries + 1):
            action()
            end = time.monotonic() + PARAM_RETRY_S
            while time.monotonic() < end:
                for p in self._param_messages(self._wait(end)):
                    if p.name == name:
                        return match(p)
                why = self._param_refusal(name, sent_at)
                if why:
                    raise ParamError(why)
        raise ParamError(f"{name}: no answer from vehicle {self.target_system} "
                         f"after {retries + 1} attempts")

    def _param_refusal(self, name: str, since_s: float) -> str:
        for t in reversed(self.state.texts_since(since_s)):
            if t.text.startswith("Param") and name in t.text.upper():
                return t.text
        return ""

    def param_get(self, name: str, *, retries: int = 3) -> ParamValue:
        """The vehicle's value of parameter ``name`` (PARAM_REQUEST_READ).

        Raises
        ------
        ParamError
            Unknown name (with the vehicle's reason) or no answer.
        """
        pid = check_param_name(name)
        return self._param_request(
            pid, retries=retries,
            action=lambda: self.conn.mav.param_request_read_send(
                self.target_system, self.target_component, pid.encode(), -1),
            match=lambda p: p)

    def param_set(self, name: str, value: float, *, retries: int = 3) -> ParamValue:
        """Set parameter ``name`` to ``value`` and verify the vehicle's echo.

        Raises
        ------
        ParamError
            Unknown name, a value the vehicle refuses (its reason, e.g. "out of range"),
            an echo of another value, or no answer.
        """
        current = self.param_get(name, retries=retries)
        wire = encode_param_value(value, current.param_type, bytewise=self.bytewise_params)

        def check(p: ParamValue) -> ParamValue:
            if echo_matches(value, p.value, p.param_type):
                return p
            self.wait_state(lambda s: bool(self._param_refusal(current.name, sent_at)),
                            REASON_WAIT_S)
            why = self._param_refusal(current.name, sent_at)
            raise ParamError(why or f"{current.name}: the vehicle kept {format_value(p.value)}"
                             f" instead of {format_value(value)}")

        sent_at = time.monotonic()
        return self._param_request(
            current.name, retries=retries,
            action=lambda: self.conn.mav.param_set_send(
                self.target_system, self.target_component, current.name.encode(), wire,
                current.param_type),
            match=check)

    def param_list(self, pattern: str | None = None, *, timeout_s: float = 20.0
                   ) -> dict[str, ParamValue]:
        """All parameters (or those whose name matches the glob ``pattern``), by name.

        Missing ones after the list are asked for one by one until ``timeout_s`` [s].
        """
        seen: dict[int, ParamValue] = {}
        count = None
        end = time.monotonic() + timeout_s
        self.conn.mav.param_request_list_send(self.target_system, self.target_component)
        quiet_until = time.monotonic() + PARAM_RETRY_S
        while count is None or len(seen) < count:
            now = time.monotonic()
            if now >= end:
                got = f"{len(seen)} of {count}" if count is not None else "none"
                raise ParamError(f"parameter list incomplete after {timeout_s:g} s ({got})")
            new = self._param_messages(self._wait(min(end, quiet_until)))
            for p in new:
                if 0 <= p.index < p.count:
                    seen[p.index] = p
                    count = p.count
            if new:
                quiet_until = time.monotonic() + PARAM_RETRY_S
            elif time.monotonic() >= quiet_until:
                self._request_missing(seen, count)
                quiet_until = time.monotonic() + PARAM_RETRY_S
        out = {p.name: p for p in seen.values()}
        if pattern:
            out = {k: v for k, v in out.items() if fnmatch.fnmatchcase(k, pattern.upper())}
        return dict(sorted(out.items()))

    def _request_missing(self, seen: dict[int, ParamValue], count: int | None) -> None:
        if count is None:
            self.conn.mav.param_request_list_send(self.target_system, self.target_component)
            return
        for index in [i for i in range(count) if i not in seen][:20]:
            self.conn.mav.param_request_read_send(self.target_system, self.target_component,
                                                  b"", index)


def _command_name(cmd_id: int) -> str:
    entry = M.enums["MAV_CMD"].get(cmd_id)
    name = entry.name if entry is not None else f"command {cmd_id}"
    return name.removeprefix("MAV_CMD_")


def open_link(args: Any) -> VehicleLink:
    """:meth:`VehicleLink.connect` with the CLI's common options (``args.url``,
    ``args.sysid``, ``args.compid``, ``args.target``, ``args.timeout``, ``args.tlog``)."""
    return VehicleLink.connect(args.url, sysid=args.sysid, compid=args.compid,
                               target=args.target, timeout_s=args.timeout,
                               tlog_path=getattr(args, "tlog", None))
