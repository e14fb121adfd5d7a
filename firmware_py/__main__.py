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

Fault injection: :meth:`SimulatorLink.inject_failure` forwards a MAV_CMD_INJECT_FAILURE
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
events (``--scenario``) use the same forwarder (see `firmware_py.onboard_scenario`).

MAVLink 2 signing (`quadbase.signing`): with a key (``--signing-key-file FILE``, a
file whose first line is a passphrase or 64 hex digits, or else the environment variable
QUADSITL_SIGNING_KEY; a key on the command line would show in ``ps``) everything sent to
ground stations is signed, and commands, parameter sets, sticks, modes and guided
targets are taken only validly signed; unsigned peers get read-only service (telemetry,
parameter and mission reads) unless ``--unsigned-peers none``. The key of a passphrase
is SHA-256 of it, as MAVProxy's ``signing key PASSPHRASE``. The start line says whether
signing is on.

With ``--scenario`` it flies a scenario on board, on sensor time (warm-up, take-off for
a hovering start, the scenario's set-points and events; see `firmware_py.onboard_scenario`), and
exits when it ends; ``--log-csv`` records truth (the simulator's HIL_STATE_QUATERNION),
estimate, set-points and ESC commands per sample.

The shell is in four modules: the options (`firmware_py.fc_args`), what they make at
start (`firmware_py.fc_setup`), the loop and the control cycle
(`firmware_py.fc_process`) and the simulator side: plant watch, strangers, fault
forwarding (`firmware_py.fc_sim_link`); this one parses, installs the signal handlers
and runs the loop.
"""

from __future__ import annotations

import sys

__all__ = ["main"]


def main(argv: list[str] | None = None) -> int:
    """Run the flight controller until SIGINT/SIGTERM, a lost parent or the end of the
    scenario: the exit status (0, the scenario's status, 2 on a bad option or a socket
    that cannot be bound, 130 for a SIGINT while it starts, before it handles it)."""
    try:
        return _main(argv)
    except KeyboardInterrupt:  # while starting (importing, binding)
        print("quad-fc: interrupted (SIGINT) while starting", file=sys.stderr, flush=True)
        return 130


def _main(argv: list[str] | None) -> int:
    import logging
    import signal

    from firmware_py.fc_args import build_parser
    from firmware_py.fc_process import FcProcess, _Stop

    args = build_parser().parse_args(argv)
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.INFO,
                        format="quad-fc: %(message)s", stream=sys.stderr)
    if not 1 <= args.sysid <= 255:
        print(f"quad-fc: error: --sysid must be in 1..255, got {args.sysid}", file=sys.stderr)
        return 2
    from firmware_py.laws import LawDesignError

    try:
        proc = FcProcess(args)
    except SystemExit as exc:
        print(exc, file=sys.stderr)
        return 2
    except LawDesignError as exc:  # --controller that cannot fly this vehicle
        print(f"quad-fc: error: --controller {args.controller}: {exc}", file=sys.stderr)
        return 2

    def stop(signum, frame):
        if not proc.stop_requested:  # later signals must not cut short the close
            proc.stop_requested = True
            raise _Stop

    signal.signal(signal.SIGINT, stop)
    signal.signal(signal.SIGTERM, stop)
    return proc.run(on_start=_serving(args.ready_fd, proc.fc.prepare_motor_out))


def _serving(ready_fd: int | None, prepare):
    """What the loop does first, inside its stop handling (a signal meanwhile stops it
    cleanly): ``prepare()`` (the motor-out designs, so that no solver runs in the loop
    when a rotor dies), start-up objects leave the collector's scans (no 10 ms pauses in
    flight), then the parent hears that this process serves (``--ready-fd``)."""
    import gc

    from quadbase.parent_watch import tell_ready

    def start() -> None:
        prepare()
        gc.collect()
        gc.freeze()
        tell_ready(ready_fd)
    return start


if __name__ == "__main__":
    sys.exit(main())
