"""The ground station's MAVLink connection to one vehicle (shell: sockets, clocks, pymavlink).

Interface (kept stable for the other ``gcs`` modules)::

    link = VehicleLink.connect(url, *, sysid=255, compid=190, target=None,
                               timeout_s=10.0, tlog_path=None,
                               signing_key=None)                  # or open_link(args)
    link.conn                 # the pymavlink mavutil connection
    link.target_system, link.target_component
    link.state                # gcs.state.TelemetryState, refreshed by poll()
    link.other_vehicles       # system ids of other vehicles heard on the link
    link.poll(timeout_s=0.0) -> list of messages received
    link.command_start(cmd_id, params7) -> PendingCommand   # non-blocking, see below
    link.command(cmd_id, params7, timeout_s=None, retries=3) -> CommandOutcome
    link.arm(force=False); link.disarm(force=False); link.set_mode(name)
    link.takeoff(alt_m); link.land()     # and arm_start, mode_start, takeoff_start, ...
    link.send_manual_control(x, y, z, r, buttons=0); link.send_rc_override(channels)
    link.param_get(name) / link.param_set(name, value) -> ParamValue
    link.param_list(pattern=None) -> dict NAME -> ParamValue
    link.mission_upload(items, mission_type) / link.mission_download(mission_type)
    link.mission_clear(mission_type); link.mission_set_current(seq)
    link.goto_global(lat, lon, alt_m); link.send_position_target_local(n, e, d)
    link.close()

``url`` is a pymavlink connection string: ``udpin:HOST:PORT`` (listen, the default
``udpin:127.0.0.1:14550`` is where the flight controller sends GCS telemetry),
``udpout:HOST:PORT`` (talk first), ``tcp:HOST:PORT``, a serial device. ``connect``
sends the GCS heartbeat (MAV_TYPE_GCS, MAV_AUTOPILOT_INVALID) at once and then at 1 Hz
from :meth:`VehicleLink.poll`, and waits up to ``timeout_s`` for the heartbeat of a
vehicle: component 1 (MAV_COMP_ID_AUTOPILOT1) of a system, of a type other than
MAV_TYPE_GCS and with an autopilot (not MAV_AUTOPILOT_INVALID), the first one heard or
the one of system ``target``. Heartbeats of other ground stations and of other
components (a camera, a gimbal, a companion computer) are never taken for the vehicle.
Other vehicles heard later are listed in :attr:`VehicleLink.other_vehicles`. Without a
vehicle in time :class:`LinkError` is raised with a one-line message. On a listening UDP
link that several vehicles send to (``quadsitl up --vehicles N``), everything is sent
to the address the chosen vehicle's messages come from, and to no other
(:class:`gcs.link_routing.SystemRouter`).

With ``signing_key`` (32 bytes, `quadbase.signing`) every message sent is signed
(MAVLink 2 signing: link id 0, time stamps from the clock, raised to the newest signed
message heard from the vehicle, as pymavlink does); what arrives is taken signed or
unsigned alike (the vehicle's checks are what keep strangers out).

This module is the connection (heartbeat, receiving, tlog, sticks);
:mod:`gcs.link_commands` adds the commands (:class:`~gcs.link_commands.PendingCommand`,
driven by every :meth:`VehicleLink.poll`, so a streaming loop never blocks on an ack)
and :mod:`gcs.link_params` the parameters, :mod:`gcs.link_mission` the mission protocol
and the go-to.

Every message received and sent is appended to ``tlog_path`` (when given) in the tlog
format of pymavlink and MAVProxy: an 8-byte big-endian time stamp [us since the Unix
epoch], then the raw MAVLink frame; ``mavlogdump.py`` reads it. It is flushed at most
:data:`quadbase.recording.FLUSH_INTERVAL_S` (0.5 s) after a message and on close, in
whole records, so a killed ground station leaves a log readable to the end.
"""

from __future__ import annotations

import math
import os
import struct
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from pymavlink import mavutil  # noqa: E402 - MAVLink 2, common dialect: see gcs/__init__.py

from quadbase.process_args import is_loopback  # noqa: E402
from quadbase.recording import RecordFile  # noqa: E402

from .commands import ARDUCOPTER, PX4, ModeTable  # noqa: E402
from .exits import DEFAULT_URL  # noqa: E402
from .link_commands import CommandError, LinkCommandsMixin, PendingCommand  # noqa: E402
from .link_mission import GotoMixin, MissionError, MissionMixin  # noqa: E402
from .link_params import ParamError, ParamsMixin, ParamValue  # noqa: E402
from .link_routing import SystemRouter  # noqa: E402
from .state import TelemetryState  # noqa: E402

__all__ = ["DEFAULT_URL", "CommandError", "LinkError", "MissionError", "NoHeartbeatError",
           "ParamError",
           "ParamValue", "PendingCommand", "VehicleLink", "describe_heartbeat",
           "is_vehicle_heartbeat", "mode_table_for", "open_link"]

M = mavutil.mavlink
HEARTBEAT_PERIOD_S = 1.0
AUTOPILOT_COMPONENT = 1
"""MAV_COMP_ID_AUTOPILOT1: the component whose heartbeat is the vehicle's."""


class LinkError(RuntimeError):
    """No vehicle (no heartbeat in time), a bad URL, or the link went silent."""


class NoHeartbeatError(LinkError):
    """No vehicle's heartbeat within the time allowed (the URL itself was fine)."""


def is_vehicle_heartbeat(msg: Any, target: int | None = None) -> bool:
    """True for the HEARTBEAT of a vehicle's autopilot (system ``target`` if given).

    A vehicle is component 1 of its system, not of type MAV_TYPE_GCS, with an autopilot
    (not MAV_AUTOPILOT_INVALID), and a system id > 0.
    """
    if msg.get_type() != "HEARTBEAT" or msg.get_srcComponent() != AUTOPILOT_COMPONENT:
        return False
    if msg.type == M.MAV_TYPE_GCS or msg.autopilot == M.MAV_AUTOPILOT_INVALID:
        return False
    system = msg.get_srcSystem()
    return system > 0 and (target is None or system == target)


def _enum_name(enum: str, value: int, prefix: str) -> str:
    entry = M.enums[enum].get(int(value))
    return entry.name.removeprefix(prefix) if entry is not None else str(value)


def describe_heartbeat(msg: Any) -> str:
    """``"vehicle 1 (QUADROTOR, ARDUPILOTMEGA)"`` for a vehicle's heartbeat."""
    return (f"vehicle {msg.get_srcSystem()} ({_enum_name('MAV_TYPE', msg.type, 'MAV_TYPE_')}, "
            f"{_enum_name('MAV_AUTOPILOT', msg.autopilot, 'MAV_AUTOPILOT_')})")


def mode_table_for(msg: Any) -> ModeTable:
    """Mode names for a heartbeat: PX4's for any vehicle whose autopilot says PX4 (as
    pymavlink decides), else ArduCopter's (ours) for copters, pymavlink's else."""
    if msg.autopilot == M.MAV_AUTOPILOT_PX4:
        return PX4
    mapping = mavutil.mode_mapping_bynumber(msg.type)
    if mapping is None or mapping == mavutil.mode_mapping_acm:
        return ARDUCOPTER
    return ModeTable.from_mapping(mapping)


def _check_id(name: str, value: int) -> int:
    if not isinstance(value, int) or not 1 <= value <= 255:
        raise ValueError(f"{name}: must be an integer 1..255, got {value!r}")
    return value


class VehicleLink(LinkCommandsMixin, ParamsMixin, MissionMixin, GotoMixin):
    """One MAVLink connection to one vehicle (use :meth:`connect`).

    Attributes
    ----------
    description : str
        Which vehicle it talks to (``"vehicle 1 (QUADROTOR, ARDUPILOTMEGA)"``).
    other_vehicles : set of int
        System ids of the other vehicles heard on the link (their heartbeats).
    """

    def __init__(self, conn: Any, *, target_system: int, target_component: int,
                 tlog: Any = None) -> None:
        self.conn = conn
        self.target_system = target_system
        self.target_component = target_component
        self.state = TelemetryState()
        self.bytewise_params = True
        self.description = f"vehicle {target_system}"
        self.other_vehicles: set[int] = set()
        self.on_close_note: Callable[[str], Any] | None = None
        self._in_flight: list[PendingCommand] = []
        self._tlog = tlog
        self._next_heartbeat = 0.0
        self._router = SystemRouter(conn, lambda: self.target_system)
        conn.mav.set_send_callback(self._on_send)

    # ------------------------------------------------------------------ connection
    @classmethod
    def connect(cls, url: str = DEFAULT_URL, *, sysid: int = 255, compid: int = 190,
                target: int | None = None, timeout_s: float = 10.0,
                tlog_path: str | Path | None = None,
                on_listen: Callable[[str], None] | None = None,
                signing_key: bytes | None = None) -> VehicleLink:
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
        on_listen : callable or None
            Called with a one-line note when ``url`` listens on an address other than
            loopback (reachable from the network).
        signing_key : bytes or None
            Sign every message with this 32-byte MAVLink 2 key (None: unsigned).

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
        if signing_key is not None and len(signing_key) != 32:
            raise ValueError(f"signing_key: 32 bytes, got {len(signing_key)}")
        try:
            conn = mavutil.mavlink_connection(url, source_system=sysid, source_component=compid,
                                              autoreconnect=False)
        except Exception as exc:  # pymavlink raises OSError, ValueError, serial errors...
            raise LinkError(f"cannot open {url!r}: {exc}") from None
        if signing_key is not None:  # before the first heartbeat goes out
            conn.setup_signing(bytes(signing_key), sign_outgoing=True, link_id=0,
                               allow_unsigned_callback=_accept_unsigned)
        exposed = network_listen_address(url)
        if exposed is not None and on_listen is not None:
            on_listen(f"listening on {exposed}: reachable from the network")
        tlog = None
        if tlog_path is not None:
            Path(tlog_path).parent.mkdir(parents=True, exist_ok=True)
            tlog = RecordFile(tlog_path)  # flushed at a bounded interval; close() closes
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
                heard = ", ".join(str(n) for n in sorted(self.other_vehicles))
                raise NoHeartbeatError(f"no heartbeat from {who} on {url} within "
                                       f"{timeout_s:g} s"
                                       + (f" (heard vehicle {heard})" if heard else ""))
            self._heartbeat_due()
            msg = self._recv(min(left, 0.2))
            if msg is None:
                continue
            if is_vehicle_heartbeat(msg, target):
                self.target_system = msg.get_srcSystem()
                self.target_component = msg.get_srcComponent()
                self.bytewise_params = msg.autopilot != M.MAV_AUTOPILOT_ARDUPILOTMEGA
                self.description = describe_heartbeat(msg)
                self.state = self.state.with_modes(mode_table_for(msg))
                self._update(msg)
                return
            if is_vehicle_heartbeat(msg):  # another vehicle than the one asked for
                self.other_vehicles.add(msg.get_srcSystem())

    def close(self) -> None:
        """Close the connection and the tlog (idempotent); tell :attr:`on_close_note`
        about other vehicles heard, when it is set."""
        note, self.on_close_note = self.on_close_note, None
        if note is not None and self.other_vehicles:
            others = ", ".join(str(n) for n in sorted(self.other_vehicles))
            note(f"talked to {self.description}, the first heard; also heard vehicle "
                 f"{others} (--sysid selects)")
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
        self._router.heard(msg)
        self._log(msg.get_msgbuf())
        return msg

    def _update(self, msg: Any) -> None:
        if msg.get_srcSystem() != self.target_system:
            if is_vehicle_heartbeat(msg):
                self.other_vehicles.add(msg.get_srcSystem())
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
        self._advance_commands(out)
        self._heartbeat_due()
        return out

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

def open_link(args: Any, *, tlog_path: str | Path | None = None) -> VehicleLink:
    """:meth:`VehicleLink.connect` with the CLI's common options (``args.url``,
    ``args.source_system``, ``args.compid``, ``args.sysid`` (the vehicle), ``args.timeout``,
    ``args.tlog``;
    ``tlog_path`` instead of ``args.tlog`` when given; the signing key of
    ``args.signing_key_file`` or else $QUADSITL_SIGNING_KEY). A listening URL bound to
    anything but loopback is announced on stderr (everything binds 127.0.0.1 unless
    told otherwise, and says so when it does not).

    Raises
    ------
    quadbase.signing.SigningKeyError
        The key file cannot be read or holds no key.
    """
    from quadbase.signing import load_key

    loaded = load_key(getattr(args, "signing_key_file", None), os.environ)
    link = VehicleLink.connect(args.url, sysid=args.source_system, compid=args.compid,
                               target=args.sysid, timeout_s=args.timeout,
                               tlog_path=tlog_path or getattr(args, "tlog", None),
                               on_listen=_stderr_note,
                               signing_key=None if loaded is None else loaded[0])
    if args.sysid is None:  # the vehicle was picked: say so if it was not the only one
        link.on_close_note = _stderr_note
    return link


def network_listen_address(url: str) -> str | None:
    """``HOST:PORT`` if ``url`` listens (``udpin:``, ``udp:``, ``tcpin:``) on an address
    other than loopback, else None."""
    scheme, _, rest = url.partition(":")
    if scheme not in ("udpin", "udp", "tcpin") or not rest:
        return None
    host = rest.rpartition(":")[0] or rest
    if is_loopback(host):
        return None
    return rest


def _accept_unsigned(mav: Any, msg_id: int) -> bool:
    """pymavlink's hook for messages that are unsigned (or fail its check): take them."""
    return True


def _stderr_note(text: str) -> None:
    print(f"quad-gcs: note: {text}", file=sys.stderr)
