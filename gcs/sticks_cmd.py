"""``quad-gcs stick``: fly RC-style stick set-points from the command line or the keyboard.

Shell (clock, terminal, the link). ``stick --throttle T --roll R --pitch P --yaw Y --for
S [--rate HZ]`` sends the sticks as MANUAL_CONTROL (``--rc-override``:
RC_CHANNELS_OVERRIDE) at ``--rate`` for ``S`` seconds and prints what the vehicle did
(start, end and extremes of attitude and altitude). ``--mode NAME`` switches the flight
mode once the sticks are flowing (STABILIZE is refused without stick input).
``--interactive`` flies from the keyboard (keys: :data:`gcs.sticks.KEY_HELP`) in raw
terminal mode, showing the live state; the terminal is restored on any exit.

When the sticks stop (the command ends), the flight controller sees its stick input lost
after ``COM_RC_LOSS_T`` (0.5 s) and applies its RC-loss failsafe (landing, unless the
mode is exempt): as when a transmitter is switched off.

Commands sent while streaming (the mode switch, arm and disarm keys) use
:class:`PendingCommand`: the retry rules of :class:`gcs.commands.CommandRetry` without
blocking, so the sticks keep flowing while an acknowledgement is awaited.
"""

from __future__ import annotations

import argparse
import math
import os
import select
import sys
import termios
import time
import tty
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from pymavlink import mavutil

from .commands import CommandRetry, result_name
from .link import VehicleLink, open_link
from .sticks import (
    KEY_HELP,
    StickError,
    Sticks,
    apply_key,
    decode_keys,
    manual_control_axes,
    rc_override_channels,
    shaped,
    validate_sticks,
)

__all__ = ["PendingCommand", "StickStreamer", "register", "run"]

M = mavutil.mavlink
FORCE_MAGIC = 21196
EXIT_FAILED, EXIT_USAGE = 1, 2
DEFAULT_RATE_HZ = 25.0
MAX_RATE_HZ = 100.0
MODE_DELAY_S = 0.3
"""Sticks flow this long before ``--mode`` is sent (the FC must have seen them) [s]."""
REASON_WAIT_S = 0.3
_REDRAW_S = 0.2


def _usage(message: str) -> Exception:
    from .cli import CliError

    return CliError(message, EXIT_USAGE)


def _failed(message: str) -> Exception:
    from .cli import CliError

    return CliError(message, EXIT_FAILED)


# ------------------------------------------------------------------ non-blocking commands
class PendingCommand:
    """One COMMAND_LONG in flight, advanced by :meth:`feed` from a streaming loop.

    Parameters
    ----------
    link : VehicleLink
    label : str
        What to call it in messages (``"mode STABILIZE"``).
    command : int
        ``MAV_CMD`` number.
    params : sequence of 7 floats
    """

    def __init__(self, link: VehicleLink, label: str, command: int,
                 params: Sequence[float], *, retries: int = 3) -> None:
        self.link, self.label, self.command = link, label, command
        self.params = [float(v) for v in params]
        self.retry = CommandRetry(command, retries=retries, interval_s=1.0,
                                  progress_timeout_s=10.0)
        self.sent_s = time.monotonic()
        self._send(self.retry.start(self.sent_s))
        self.finished_s: float | None = None

    def _send(self, confirmation: int) -> None:
        self.link.conn.mav.command_long_send(self.link.target_system,
                                             self.link.target_component, self.command,
                                             confirmation, *self.params)

    def feed(self, msgs: Sequence[Any], now_s: float) -> None:
        """Hand over what the link received; resend when due."""
        for msg in msgs:
            if (msg.get_type() == "COMMAND_ACK" and msg.get_srcSystem() == self.link.target_system
                    and msg.target_system in (0, self.link.conn.source_system)):
                self.retry.on_ack(msg.command, msg.result, now_s)
        confirmation = self.retry.tick(now_s)
        if confirmation is not None:
            self._send(confirmation)
        if self.retry.done and self.finished_s is None:
            self.finished_s = now_s

    @property
    def accepted(self) -> bool:
        return self.retry.done and self.retry.outcome.accepted

    def settled(self, now_s: float) -> bool:
        """Done, and for a refusal the vehicle's reason had a moment to arrive."""
        if not self.retry.done:
            return False
        return self.accepted or self.reason() != "" or now_s - self.finished_s >= REASON_WAIT_S

    def reason(self) -> str:
        """The vehicle's latest warning-or-worse STATUSTEXT since the command was sent."""
        texts = [t for t in self.link.state.texts_since(self.sent_s) if t.severity <= 4]
        return texts[-1].text if texts else ""

    def message(self) -> str:
        """One line: ``"<label>: ACCEPTED"`` or the refusal with its reason."""
        outcome = self.retry.outcome
        if outcome is None:
            return f"{self.label}: waiting"
        if outcome.timed_out:
            return (f"{self.label}: no answer after {outcome.attempts} attempts "
                    f"({outcome.elapsed_s:.1f} s)")
        name = result_name(outcome.result)
        reason = "" if outcome.accepted else self.reason()
        return f"{self.label}: {name}" + (f": {reason}" if reason else "")


def arm_command(link: VehicleLink, arm: bool, force: bool = False) -> PendingCommand:
    """ARM/DISARM as a :class:`PendingCommand`."""
    label = ("arm" if arm else "disarm") + (" (force)" if force else "")
    return PendingCommand(link, label, M.MAV_CMD_COMPONENT_ARM_DISARM,
                          (1 if arm else 0, FORCE_MAGIC if force else 0, 0, 0, 0, 0, 0))


def mode_command(link: VehicleLink, name: str) -> PendingCommand:
    """DO_SET_MODE to ``name`` (the vehicle's mode table; UnknownModeError if absent)."""
    number = link.state.modes.number(name)
    return PendingCommand(link, f"mode {name.upper()}", M.MAV_CMD_DO_SET_MODE,
                          (M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, number, 0, 0, 0, 0, 0))


def takeoff_command(link: VehicleLink, altitude_m: float) -> PendingCommand:
    """NAV_TAKEOFF to ``altitude_m`` [m] above home."""
    return PendingCommand(link, f"takeoff {altitude_m:g} m", M.MAV_CMD_NAV_TAKEOFF,
                          (0, 0, 0, math.nan, math.nan, math.nan, altitude_m))


def land_command(link: VehicleLink) -> PendingCommand:
    """NAV_LAND where the vehicle is."""
    return PendingCommand(link, "land", M.MAV_CMD_NAV_LAND,
                          (0, 0, 0, math.nan, math.nan, math.nan, math.nan))


# ------------------------------------------------------------------ streaming
@dataclass
class _Extremes:
    first: float | None = None
    last: float | None = None
    low: float = math.inf
    high: float = -math.inf

    def add(self, value: float | None) -> None:
        if value is None:
            return
        if self.first is None:
            self.first = value
        self.last = value
        self.low, self.high = min(self.low, value), max(self.high, value)

    def text(self, name: str, unit: str) -> str:
        if self.first is None:
            return f"{name} -"
        return (f"{name} {self.first:.2f} -> {self.last:.2f}{unit} "
                f"(min {self.low:.2f}, max {self.high:.2f})")


class StickStreamer:
    """Sends sticks at a fixed rate and tracks what the vehicle does meanwhile.

    Parameters
    ----------
    link : VehicleLink
    rate_hz : float
        Send rate [Hz].
    rc_override : bool
        RC_CHANNELS_OVERRIDE instead of MANUAL_CONTROL.
    expo : float
        Stick curve for roll, pitch and yaw (:func:`gcs.sticks.apply_expo`).
    """

    def __init__(self, link: VehicleLink, rate_hz: float = DEFAULT_RATE_HZ, *,
                 rc_override: bool = False, expo: float = 0.0) -> None:
        self.link, self.period_s = link, 1.0 / rate_hz
        self.rc_override, self.expo = rc_override, expo
        self.sent = 0
        self._next_s = time.monotonic()
        self.roll, self.pitch, self.altitude = _Extremes(), _Extremes(), _Extremes()

    def send(self, sticks: Sticks) -> None:
        """Send one stick message now."""
        s = shaped(sticks, self.expo)
        if self.rc_override:
            self.link.send_rc_override(rc_override_channels(s))
        else:
            self.link.send_manual_control(*manual_control_axes(s))
        self.sent += 1

    def step(self, sticks: Sticks, until_s: float | None = None) -> list[Any]:
        """Send if due, then poll until the next send (or ``until_s``); the messages."""
        now = time.monotonic()
        if now >= self._next_s:
            self.send(sticks)
            self._next_s = max(self._next_s + self.period_s, now)
        stop = self._next_s if until_s is None else min(self._next_s, until_s)
        msgs = self.link.poll(max(0.0, stop - time.monotonic()))
        s = self.link.state
        self.roll.add(s.roll_deg)
        self.pitch.add(s.pitch_deg)
        self.altitude.add(s.altitude_m)
        return msgs

    def summary(self) -> str:
        return ", ".join((self.roll.text("roll", " deg"), self.pitch.text("pitch", " deg"),
                          self.altitude.text("altitude", " m")))


def stream_for(streamer: StickStreamer, sticks: Sticks, duration_s: float,
               mode: str | None = None) -> None:
    """Stream ``sticks`` for ``duration_s`` [s]; switch to ``mode`` once they flow.

    Raises CliError (exit 1) if the mode change is refused.
    """
    link = streamer.link
    start = time.monotonic()
    end = start + duration_s
    pending: PendingCommand | None = None
    while time.monotonic() < end or (mode is not None and (
            pending is None or not pending.settled(time.monotonic()))):
        msgs = streamer.step(sticks, until_s=end if pending is None else None)
        now = time.monotonic()
        if mode is not None and pending is None and now - start >= MODE_DELAY_S:
            pending = mode_command(link, mode)
        if pending is not None:
            pending.feed(msgs, now)
            if pending.settled(now) and not pending.accepted:
                raise _failed(pending.message())


def _check_args(args: argparse.Namespace) -> Sticks:
    try:
        sticks = validate_sticks(args.throttle, args.roll, args.pitch, args.yaw)
        shaped(sticks, args.expo)
    except StickError as exc:
        raise _usage(f"stick: {exc}") from None
    if not (math.isfinite(args.rate) and 0 < args.rate <= MAX_RATE_HZ):
        raise _usage(f"stick: --rate must be in (0, {MAX_RATE_HZ:g}] Hz, got {args.rate!r}")
    if args.interactive:
        return sticks
    if args.duration is None:
        raise _usage("stick: give --for SECONDS (or --interactive)")
    if not (math.isfinite(args.duration) and 0 < args.duration <= 3600):
        raise _usage(f"stick: --for must be in (0, 3600] s, got {args.duration!r}")
    return sticks


def run(args: argparse.Namespace) -> int:
    """The ``stick`` subcommand (see the module docstring); the exit code."""
    sticks = _check_args(args)
    if args.interactive:
        return run_interactive(args, sticks)
    with open_link(args) as link:
        if args.mode is not None:
            link.state.modes.number(args.mode)  # an unknown name fails before any stick
        streamer = StickStreamer(link, args.rate, rc_override=args.rc_override,
                                 expo=args.expo)
        t0 = time.monotonic()
        stream_for(streamer, sticks, args.duration, args.mode)
        elapsed = time.monotonic() - t0
        kind = "RC_CHANNELS_OVERRIDE" if args.rc_override else "MANUAL_CONTROL"
        s = link.state
        print(f"sent {streamer.sent} {kind} in {elapsed:.1f} s: throttle {sticks.throttle:.2f}"
              f" roll {sticks.roll:+.2f} pitch {sticks.pitch:+.2f} yaw {sticks.yaw:+.2f}")
        print(f"  {streamer.summary()}")
        print(f"  now {s.mode_name or '-'} {'ARMED' if s.armed else 'disarmed'}; stick input "
              "stops: the vehicle's RC-loss failsafe applies")
    return 0


# ------------------------------------------------------------------ interactive
class RawTerminal:
    """The terminal in raw (cbreak, no echo) mode for the ``with`` block; restored after."""

    def __init__(self, fd: int) -> None:
        self.fd = fd
        self._saved: list | None = None

    def __enter__(self) -> RawTerminal:
        self._saved = termios.tcgetattr(self.fd)
        tty.setraw(self.fd, termios.TCSANOW)
        return self

    def __exit__(self, *exc: Any) -> None:
        if self._saved is not None:
            termios.tcsetattr(self.fd, termios.TCSADRAIN, self._saved)

    def read_keys(self) -> list[str]:
        """Keys typed since the last call (non-blocking)."""
        data = b""
        while select.select([self.fd], [], [], 0)[0]:
            chunk = os.read(self.fd, 64)
            if not chunk:
                return ["eof"]
            data += chunk
        return decode_keys(data)


def _screen(link: VehicleLink, sticks: Sticks, note: str) -> str:
    from .display import status_lines

    lines = status_lines(link.state, time.monotonic(), system=link.target_system)
    lines += ["", f"sticks: throttle {sticks.throttle:4.2f}  roll {sticks.roll:+4.1f}  "
                  f"pitch {sticks.pitch:+4.1f}  yaw {sticks.yaw:+4.1f}", note, "", KEY_HELP]
    return "\x1b[H\x1b[2J" + "\r\n".join(lines) + "\r\n"


def interactive_loop(link: VehicleLink, streamer: StickStreamer, sticks: Sticks,
                     read_keys: Callable[[], list[str]], write: Callable[[str], Any]) -> str:
    """Fly from keys until quit; returns the last note (what happened last)."""
    pending: PendingCommand | None = None
    note, next_draw = "ready", 0.0
    while True:
        for key in read_keys():
            if key == "eof":
                return note
            sticks, action = apply_key(sticks, key, link.state.mode_name)
            if action is None:
                continue
            if action.kind == "quit":
                return note
            if pending is not None and not pending.retry.done:
                note = f"busy: {pending.label}"
                continue
            try:
                pending = (mode_command(link, action.mode) if action.kind == "mode"
                           else arm_command(link, action.kind == "arm"))
            except ValueError as exc:
                note = str(exc)
                continue
            note = f"{pending.label}: sent"
        msgs = streamer.step(sticks, until_s=time.monotonic() + 0.02)
        now = time.monotonic()
        if pending is not None and not pending.settled(now):
            pending.feed(msgs, now)
            if pending.settled(now):
                note = pending.message()
        if now >= next_draw:
            write(_screen(link, sticks, note))
            next_draw = now + _REDRAW_S


def run_interactive(args: argparse.Namespace, sticks: Sticks) -> int:
    """``stick --interactive``: needs a terminal on stdin."""
    fd = sys.stdin.fileno() if hasattr(sys.stdin, "fileno") else -1
    if fd < 0 or not os.isatty(fd):
        raise _usage("stick --interactive: stdin is not a terminal")
    with open_link(args) as link:
        streamer = StickStreamer(link, args.rate, rc_override=args.rc_override,
                                 expo=args.expo)

        def write(text: str) -> None:
            sys.stdout.write(text)
            sys.stdout.flush()

        with RawTerminal(fd) as term:
            try:
                note = interactive_loop(link, streamer, sticks, term.read_keys, write)
            finally:
                write("\x1b[H\x1b[2J")
        print(f"quit ({note}); stick input stops: the vehicle's RC-loss failsafe applies")
    return 0


def _float(text: str) -> float:
    """A number for a stick option; range checks come later, in one line."""
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None


def register(subparsers: Any) -> argparse.ArgumentParser:
    """Add the ``stick`` subcommand (``func=run``)."""
    p = subparsers.add_parser(
        "stick", help="send RC-style stick set-points (or fly from the keyboard)",
        description="Send throttle/roll/pitch/yaw sticks as MANUAL_CONTROL (or "
                    "RC_CHANNELS_OVERRIDE) for a time, or fly interactively.")
    p.add_argument("--throttle", type=_float, default=0.0, metavar="T",
                   help="throttle stick 0..1 (ALT_HOLD: 0.5 holds altitude)")
    p.add_argument("--roll", type=_float, default=0.0, metavar="R", help="-1..1, + right")
    p.add_argument("--pitch", type=_float, default=0.0, metavar="P",
                   help="-1..1, + forward (nose down)")
    p.add_argument("--yaw", type=_float, default=0.0, metavar="Y", help="-1..1, + right")
    p.add_argument("--for", dest="duration", type=_float, default=None, metavar="SECONDS",
                   help="how long to send them")
    p.add_argument("--rate", type=_float, default=DEFAULT_RATE_HZ, metavar="HZ",
                   help=f"send rate (default {DEFAULT_RATE_HZ:g} Hz)")
    p.add_argument("--rc-override", action="store_true",
                   help="send RC_CHANNELS_OVERRIDE (PWM, AETR) instead of MANUAL_CONTROL")
    p.add_argument("--expo", type=_float, default=0.0, metavar="E",
                   help="stick expo 0..1 for roll/pitch/yaw (default 0, linear)")
    p.add_argument("--mode", default=None, metavar="NAME",
                   help="switch to this flight mode once the sticks flow (e.g. STABILIZE)")
    p.add_argument("--interactive", action="store_true",
                   help="fly from the keyboard: " + KEY_HELP)
    p.set_defaults(func=run)
    return p
