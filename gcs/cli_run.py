"""What each core ``quad-gcs`` subcommand does (shell: prints, clocks, the link).

Each function takes the parsed arguments (see :func:`gcs.cli.build_parser`) and returns
the exit code; failures raise :class:`gcs.exits.CliError`, :class:`gcs.link.LinkError`,
:class:`gcs.link.CommandError` or :class:`gcs.link.ParamError`, which
:func:`gcs.cli.main` turns into one line on stderr and the exit code.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from .commands import (
    WaitCondition,
    check_param_name,
    echo_matches,
    format_param_file,
    format_value,
    parse_param_file,
    parse_param_value,
)
from .display import CSV_COLUMNS, csv_row, fleet_line, status_lines
from .exits import EXIT_FAILED, EXIT_USAGE, CliError, TerminatedError
from .failures import (
    FaultCommand,
    clear_command,
    enable_hint,
    failure_command,
    gust_command,
    gust_from_ned,
    simulator_result,
)
from .link import VehicleLink, is_vehicle_heartbeat, mode_table_for, open_link
from .link_commands import REASON_WAIT_S
from .state import TelemetryState

__all__ = ["arm", "disarm", "failure", "gust", "inject_failure", "land", "mode", "param_get",
           "param_list", "param_load", "param_save", "param_set", "send_fault_command",
           "status", "status_all", "takeoff", "wait", "watch"]

FAILURE_RESULT_WAIT_S = 2.0
"""After a failure injection acked ACCEPTED at once (no IN_PROGRESS first), how long to
wait for a STATUSTEXT that says what the vehicle's simulator did [s]."""
SILENT_S = 5.0
"""A vehicle whose heartbeat is older than this is reported lost by ``wait`` [s]."""
_CLEAR = "\x1b[H\x1b[2J"
_HIDE_CURSOR, _SHOW_CURSOR = "\x1b[?25l", "\x1b[?25h"


def _failure(message: str, code: int | None = None) -> Exception:
    return CliError(message, EXIT_FAILED if code is None else code)


def _gather(link: VehicleLink, seconds: float) -> None:
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        link.poll(min(0.1, max(0.0, end - time.monotonic())))


# ------------------------------------------------------------------ telemetry
def status(args: argparse.Namespace) -> int:
    """Print one snapshot after ``args.wait`` seconds of telemetry (``args.all``: one
    line per vehicle heard, `status_all`)."""
    if getattr(args, "all", False):
        return status_all(args)
    with open_link(args) as link:
        _gather(link, args.wait)
        print("\n".join(status_lines(link.state, time.monotonic(), system=link.target_system)))
    return 0


def status_all(args: argparse.Namespace) -> int:
    """One line per vehicle heard (`gcs.display.fleet_line`), in system-id order: the
    link waits for a first vehicle (``--timeout``; ``--sysid`` names the one to wait
    for), then gathers everyone's telemetry for ``args.wait`` seconds."""
    states: dict[int, TelemetryState] = {}
    with open_link(args) as link:
        link.on_close_note = None  # every vehicle is listed: nothing to point out
        states[link.target_system] = link.state
        end = time.monotonic() + args.wait
        while (left := end - time.monotonic()) > 0:
            for msg in link.poll(min(0.1, left)):
                _note_vehicle(states, msg, time.monotonic())
        now = time.monotonic()
        states[link.target_system] = link.state
    for system in sorted(states):
        print(fleet_line(system, states[system], now))
    return 0


def _note_vehicle(states: dict[int, TelemetryState], msg, now_s: float) -> None:
    """``msg`` into the state of its vehicle: a new one from its autopilot's heartbeat,
    then whatever its autopilot component sends."""
    system = msg.get_srcSystem()
    if system not in states:
        if not is_vehicle_heartbeat(msg):
            return
        states[system] = TelemetryState().with_modes(mode_table_for(msg))
    if msg.get_srcComponent() == 1:
        states[system] = states[system].updated(msg.get_type(), msg, now_s)


def watch(args: argparse.Namespace) -> int:
    """Refresh the state ``args.rate`` times a second until Ctrl-C/SIGTERM, ``--count``
    refreshes or ``--for`` seconds (exit 0 in every case). Each refresh (``--csv``: each
    row) is flushed as it is written, in one piece: a live view, so a reader of the
    stream, or of the file it goes to, has every row up to the stop, whole, even when
    the process is killed."""
    out = sys.stdout
    tty = out.isatty() and not args.csv
    link = None
    try:
        link = open_link(args)
        if tty:
            out.write(_HIDE_CURSOR)
        if args.csv:
            out.write(",".join(CSV_COLUMNS) + "\n")
        start = time.monotonic()
        end = None if args.duration is None else start + args.duration
        period = 1.0 / args.rate
        shown = 0
        while args.count is None or shown < args.count:
            due = start + (shown + 1) * period
            if end is not None and due > end + 1e-9:
                break
            _gather(link, max(0.0, due - time.monotonic()))
            now = time.monotonic()
            if args.csv:
                out.write(",".join(csv_row(link.state, now - start, now)) + "\n")
            else:
                lines = status_lines(link.state, now, system=link.target_system)
                out.write((_CLEAR if tty else "") + "\n".join(lines) + "\n" + (
                    "" if tty else "\n"))
            out.flush()
            shown += 1
    except (KeyboardInterrupt, TerminatedError):
        pass
    finally:
        if tty:
            out.write(_SHOW_CURSOR)
            out.flush()
        if link is not None:
            link.close()
    return 0


# ------------------------------------------------------------------ commands
def arm(args: argparse.Namespace) -> int:
    """Arm; fails with the vehicle's reason when it refuses."""
    with open_link(args) as link:
        link.arm(force=args.force)
        print("Armed" + (" (checks bypassed)" if args.force else "") + _mode_suffix(link))
    return 0


def disarm(args: argparse.Namespace) -> int:
    """Disarm; fails while flying unless ``--force``."""
    with open_link(args) as link:
        link.disarm(force=args.force)
        print("Disarmed")
    return 0


def takeoff(args: argparse.Namespace) -> int:
    """Start a takeoff to ``args.alt`` metres above home."""
    with open_link(args) as link:
        link.takeoff(args.alt)
        print(f"Taking off to {args.alt:g} m" + _mode_suffix(link))
    return 0


def land(args: argparse.Namespace) -> int:
    """Switch to landing (the vehicle disarms itself after touchdown)."""
    with open_link(args) as link:
        link.land()
        print("Landing")
    return 0


def mode(args: argparse.Namespace) -> int:
    """Change mode and check that the heartbeat shows it; ``--list``: the modes the
    vehicle offers (from its heartbeat's autopilot), one a line with their aliases."""
    if args.name is None and not args.list:
        raise _failure("mode: give a mode NAME (or --list)", 2)
    if args.name is not None and args.name.strip().upper() == "TAKEOFF":
        raise _failure("mode TAKEOFF: a take-off is no flight mode; use "
                       "'quad-gcs takeoff ALT' (NAV_TAKEOFF: flown in GUIDED, or as "
                       "AUTO.TAKEOFF by a PX4 vehicle)", 2)
    with open_link(args) as link:
        modes = link.state.modes
        if args.list:
            for name in modes.offered:
                aliases = modes.aliases_of(name)
                current = "  (current)" if name == link.state.mode_name else ""
                print(name + (f"  (also {', '.join(aliases)})" if aliases else "") + current)
            return 0
        modes.number(args.name)
        link.set_mode(args.name)
        if not link.state.in_mode(args.name):
            raise _failure(f"mode {args.name.upper()} accepted, but the vehicle still reports "
                           f"{link.state.mode_name}")
        print(f"Mode {link.state.mode_name}")
    return 0


def inject_failure(link: VehicleLink, unit: str, failure_type: str,
                   instance: int = 0) -> str:
    """Send one MAV_CMD_INJECT_FAILURE and wait for its final answer; the one-line result
    (:func:`send_fault_command`).

    Raises
    ------
    gcs.failures.FailureSpecError
        An unknown unit or type, a bad instance (nothing is sent).
    """
    return send_fault_command(link, failure_command(unit, failure_type, instance))


def send_fault_command(link: VehicleLink, fault: FaultCommand) -> str:
    """Send one fault command (MAV_CMD_INJECT_FAILURE, or the fault extension
    MAV_CMD_USER_1) and wait for its final answer; ``"LABEL: RESULT"``.

    This flight controller answers IN_PROGRESS at once and, when its simulator has
    answered, the final result after a STATUSTEXT saying what was done (``Fault
    injected: ...``) or why not; that text is printed with the result. A vehicle that
    acks ACCEPTED at once (PX4, which injects in its own process) may still report a
    refusal later: then up to :data:`FAILURE_RESULT_WAIT_S` is given for such a text,
    and a vehicle that sends none is reported as ACCEPTED.

    Raises
    ------
    gcs.exits.CliError
        Refused or failed (DENIED, UNSUPPORTED, FAILED, ...: exit 1), by the vehicle
        (with its reason, and the hint to set SYS_FAILURE_EN when that is why) or by its
        simulator.
    gcs.link.CommandError
        No answer (exit 4).
    """
    label = fault.label
    link.poll()  # acks and texts from before the command are not its answer
    pending = link.command_start(fault.command, fault.params, label=label)
    while not pending.settled(time.monotonic()):
        link.poll(max(0.0, min(pending.next_event_s() - time.monotonic(), 0.1)))
    outcome = pending.outcome
    assert outcome is not None, "settled commands have an outcome"
    if outcome.timed_out:
        pending.result()  # raises CommandError: exit 4
    found = simulator_result(link.state.texts_since(pending.sent_s))
    if not outcome.accepted:
        reason = found[1] if found is not None and not found[0] else pending.reason()
        text = f"{label}: {outcome.name}" + (f": {reason}" if reason else "")
        raise _failure(text + enable_hint(reason))
    wait_s = REASON_WAIT_S if pending.progressed else FAILURE_RESULT_WAIT_S
    end = time.monotonic() + wait_s
    while found is None and time.monotonic() < end:  # the text comes before the final ack
        link.poll(min(0.1, max(0.0, end - time.monotonic())))
        found = simulator_result(link.state.texts_since(pending.sent_s))
    if found is None:
        return f"{label}: ACCEPTED"
    if not found[0]:  # accepted at once, refused later (a vehicle without IN_PROGRESS)
        raise _failure(f"{label}: {found[1]}")
    return f"{label}: {found[1]}"


def failure(args: argparse.Namespace) -> int:
    """Inject a failure (MAV_CMD_INJECT_FAILURE), as PX4's ``failure`` command; ``failure
    clear [TARGET]`` ends faults (the fault extension, MAV_CMD_USER_1)."""
    from .failures import FailureSpecError

    try:
        if args.unit == "clear":
            fault = clear_command(args.type or "all", args.instance)
        else:
            if args.type is None:
                raise FailureSpecError(f"{args.unit}: a TYPE is needed (e.g. 'failure "
                                       f"{args.unit} off'; 'ok' ends the failure)")
            fault = failure_command(args.unit, args.type, args.instance)
    except FailureSpecError as exc:
        raise _failure(f"failure: {exc}", EXIT_USAGE) from None
    with open_link(args) as link:
        print(send_fault_command(link, fault))
    return 0


def gust(args: argparse.Namespace) -> int:
    """A wind gust now (the fault extension, MAV_CMD_USER_1): ``--speed``/``--from`` or
    the air velocity's ``--north``/``--east`` components, ``--down``, ``--duration``."""
    from .failures import FailureSpecError

    polar = (args.speed, args.from_deg)
    ned = (args.north, args.east)
    try:
        if any(v is not None for v in polar) and any(v is not None for v in ned):
            raise FailureSpecError("use --speed and --from, or --north and --east, not both")
        if any(v is not None for v in polar):
            if None in polar:
                raise FailureSpecError("--speed and --from go together (from: where the "
                                       "gust comes from, deg clockwise from north)")
            speed, from_deg = polar
        elif any(v is not None for v in ned) or args.down:
            speed, from_deg = gust_from_ned(args.north or 0.0, args.east or 0.0)
        else:
            raise FailureSpecError("say how strong: --speed M/S --from DEG, or --north, "
                                   "--east, --down [m/s]")
        fault = gust_command(speed, from_deg, args.duration, args.down or 0.0, args.shape)
    except FailureSpecError as exc:
        raise _failure(f"gust: {exc}", EXIT_USAGE) from None
    with open_link(args) as link:
        print(send_fault_command(link, fault))
    return 0


def _mode_suffix(link: VehicleLink) -> str:
    s = link.state
    if s.mode_name is None:
        return ""
    return f" (mode {s.mode_name}" + (f", {s.activity})" if s.activity else ")")


def wait(args: argparse.Namespace) -> int:
    """Poll until the condition holds for ``args.hold`` seconds, at most ``args.max_s``."""
    try:
        cond = WaitCondition(alt_m=args.alt, within_m=args.within, landed=args.landed,
                             armed=args.armed, mode=args.mode)
    except ValueError as exc:
        raise _failure(str(exc), 2) from None
    with open_link(args) as link:
        if cond.mode is not None:
            link.state.modes.number(cond.mode)  # an unknown name fails now, not after --max
        start = time.monotonic()
        held_since = None
        while True:
            link.poll(0.05)
            now = time.monotonic()
            if link.state.heartbeat_age_s(now) > SILENT_S:
                raise _failure(f"wait: vehicle {link.target_system} silent for "
                               f"{link.state.heartbeat_age_s(now):.1f} s", 4)
            unmet = cond.unmet(link.state)
            if not unmet:
                held_since = now if held_since is None else held_since
                if now - held_since >= args.hold:
                    break
            else:
                held_since = None
            if now - start > args.max_s:
                raise _failure(f"wait: gave up after {args.max_s:g} s: {'; '.join(unmet)}")
        s = link.state
        alt = "-" if s.altitude_m is None else f"{s.altitude_m:.2f} m"
        print(f"Reached after {now - start:.1f} s: altitude {alt}, mode {s.mode_text}, "
              f"{'armed' if s.armed else 'disarmed'}, {s.landed_name or 'landed state unknown'}")
    return 0


# ------------------------------------------------------------------ parameters
def param_list(args: argparse.Namespace) -> int:
    """Print ``NAME VALUE`` for every (matching) parameter."""
    with open_link(args) as link:
        params = link.param_list(args.pattern)
    if args.pattern and not params:
        raise _failure(f"no parameter matches {args.pattern!r}")
    print(format_param_file((p.name, p.value) for p in params.values()), end="")
    return 0


def param_get(args: argparse.Namespace) -> int:
    """Print ``NAME VALUE`` of one parameter."""
    name = check_param_name(args.name)
    with open_link(args) as link:
        p = link.param_get(name)
    print(f"{p.name} {format_value(p.value)}")
    return 0


def param_set(args: argparse.Namespace) -> int:
    """Set one parameter; the vehicle's echo must show the new value."""
    name = check_param_name(args.name)
    value = parse_param_value(args.value)
    with open_link(args) as link:
        old = link.param_get(name)
        new = link.param_set(name, value)
    print(f"{new.name} {format_value(new.value)} (was {format_value(old.value)})")
    return 0


def param_save(args: argparse.Namespace) -> int:
    """Write the (matching) parameters to ``args.file``."""
    with open_link(args) as link:
        params = link.param_list(args.pattern)
    path = Path(args.file)
    path.write_text(f"# {len(params)} parameters of vehicle {link.target_system}\n"
                    + format_param_file((p.name, p.value) for p in params.values()))
    print(f"Saved {len(params)} parameters to {path}")
    return 0


def param_load(args: argparse.Namespace) -> int:
    """Set every parameter in ``args.file`` that differs; all names are checked first."""
    wanted = parse_param_file(Path(args.file).read_text())
    if not wanted:
        raise _failure(f"{args.file}: no parameters in the file", 2)
    with open_link(args) as link:
        current = link.param_list()
        unknown = [name for name, _ in wanted if name not in current]
        if unknown:
            raise _failure(f"{args.file}: unknown parameter(s) {', '.join(unknown)}; "
                           "nothing was changed")
        changed = 0
        for name, value in wanted:
            p = current[name]
            if echo_matches(value, p.value, p.param_type):
                continue
            link.param_set(name, value)
            changed += 1
    print(f"Loaded {len(wanted)} parameters from {args.file} ({changed} changed)")
    return 0
