"""Start and stop the SITL stack: the plant process and the flight-controller process.

``Stack`` launches ``python -m simulator`` and ``python -m firmware_py`` as children
(their own session each, so a Ctrl-C in the terminal reaches them once, from us), waits
for them with bounded timeouts and stops them with SIGINT, then SIGTERM, then SIGKILL:
nothing is left behind.

Each child is started with ``--ready-fd FD``, the write end of a pipe: it writes "ready"
there once its sockets are bound and its stop signals are handled
(`quadbase.parent_watch.tell_ready`). `start` starts the plant, waits for its word,
then does the same for the flight controller, so that when it returns both are serving;
a child that exits first (a port in use, a bad option: it has said why on its stderr)
is a `StartError`. A child that has not said "ready" is stopped with SIGTERM, not SIGINT:
until it handles the signals itself, SIGTERM ends it silently, where SIGINT would print a
KeyboardInterrupt traceback from whatever it was importing.

Should this process die without stopping them (SIGKILL, a crash), they stop themselves:
each is started with ``--parent-pid`` (this process's pid) and exits cleanly, within
about a second, once its parent is gone (`quadbase.parent_watch`).
"""

from __future__ import annotations

import os
import select
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

__all__ = ["Stack", "StackConfig", "StartError", "free_udp_port", "free_udp_port_runs"]


def free_udp_port(host: str = "127.0.0.1") -> int:
    """A UDP port that is free on ``host`` right now."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind((host, 0))
        return s.getsockname()[1]


def free_udp_port_runs(count: int, length: int, host: str = "127.0.0.1") -> list[int]:
    """``count`` base ports, each the first of ``length`` consecutive UDP ports free on
    ``host`` right now, no two runs overlapping (the base ports of ``quadsitl up
    --vehicles length``)."""
    bases: list[int] = []
    taken: set[int] = set()
    while len(bases) < count:
        base = free_udp_port(host)
        run = set(range(base, base + length))
        if base + length > 65536 or run & taken or not _all_free(run, host):
            continue
        bases.append(base)
        taken |= run
    return bases


def _all_free(ports: set[int], host: str) -> bool:
    socks: list[socket.socket] = []
    try:
        for port in ports:
            sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            socks.append(sock)
            sock.bind((host, port))
    except OSError:
        return False
    finally:
        for sock in socks:
            sock.close()
    return True


@dataclass
class StackConfig:
    """Ports and options of one stack (PX4's defaults)."""

    airframe: str = "report"
    gains: str = "default"
    controller: str = "pid"  # the FC's --controller (control law, firmware_py.laws)
    realtime: bool = True
    seed: int = 1
    sysid: int = 1
    sim_port: int = 4560
    gcs_bind_port: int = 18570
    gcs_port: int = 14550
    api_bind_port: int = 14580
    api_port: int = 14540
    bind_host: str = "127.0.0.1"
    gcs_host: str = "127.0.0.1"
    autopilot: str = "ardupilot"
    tlog: Path | None = None
    signing_key_file: Path | None = None  # the FC's --signing-key-file (MAVLink 2 signing)
    unsigned_peers: str = "read-only"  # with signing: what unsigned peers get ("none")
    stats_dir: Path | None = None
    sim_args: list[str] = field(default_factory=list)
    fc_args: list[str] = field(default_factory=list)
    start_timeout_s: float = 30.0  # [s, wall] for each child to say "ready" (imports, binds)
    gps_realistic: bool = False  # the plant's --gps-realistic (a wandering GPS)
    aerodynamics: bool = False  # the plant's --aero (hub forces, flapping, translational lift)
    home: tuple[float, float, float] | None = None  # the plant's --home (lat, lon [deg], alt [m])


NAMES = {"sim": "plant", "fc": "flight controller"}
"""The children, in the order they are started, and how messages name them."""


class StartError(RuntimeError):
    """A child exited (or did not say "ready" in time) while the stack was starting.

    Attributes
    ----------
    name : str
        "sim" or "fc".
    returncode : int or None
        Its exit status (None: still running, it timed out).
    explained : bool
        It exited with status 2, the processes' status for a bad option or an address
        that cannot be bound, after printing a one-line error: nothing to add to it.
    """

    def __init__(self, name: str, returncode: int | None, timeout_s: float) -> None:
        self.name, self.returncode = name, returncode
        self.explained = returncode == 2
        if returncode is None:
            what = f"did not come up within {timeout_s:g} s"
        elif returncode < 0:
            what = f"was killed ({signal.Signals(-returncode).name}) while starting"
        else:
            what = f"exited at start (status {returncode}; see its error)"
        super().__init__(f"the {NAMES[name]} process {what}")


Redirect = int | IO[Any] | None
"""Where a child's output goes: a file descriptor, a file, ``subprocess.DEVNULL`` or
``subprocess.PIPE``, or None (this process's own)."""


class Stack:
    """The two processes of a running stack."""

    def __init__(self, cfg: StackConfig) -> None:
        self.cfg = cfg
        self.procs: dict[str, subprocess.Popen[bytes]] = {}
        self._out: tuple[Redirect, Redirect] = (None, None)  # the children's stdout, stderr
        self._ready_fds: dict[str, int] = {}  # read ends of the pipes of unready children
        self._unready: set[str] = set()  # children that closed the pipe without a word
        self._launching: threading.Thread | None = None  # the last start (`_launch`)
        self._vehicle_file: Path | None = None  # the FC's vehicle file for a custom airframe

    def _fc_vehicle_args(self) -> list[str]:
        """The FC's vehicle: its own file of a preset (``--airframe NAME``), or for an
        airframe file the configuration a user would enter for it (``--vehicle``,
        derived here: the FC never reads the plant's airframe)."""
        from firmware_py.vehicle_presets import vehicle_presets

        if self.cfg.airframe in vehicle_presets():
            return ["--airframe", self.cfg.airframe]
        if self._vehicle_file is None:
            from simulator.airframe import get_airframe

            from .vehicles import derived_vehicle_config

            text = derived_vehicle_config(get_airframe(self.cfg.airframe)).to_toml()
            fd, name = tempfile.mkstemp(prefix="quadsitl-vehicle-", suffix=".toml")
            with os.fdopen(fd, "w") as fh:
                fh.write(text)
            self._vehicle_file = Path(name)
        return ["--vehicle", str(self._vehicle_file)]

    def _commands(self) -> dict[str, list[str]]:
        c = self.cfg
        sim = [sys.executable, "-m", "simulator", "--airframe", c.airframe, "--seed", str(c.seed),
               "--bind", c.bind_host, "--port", str(c.sim_port)]
        if c.realtime:
            sim.append("--realtime")
        if c.gps_realistic:
            sim.append("--gps-realistic")
        if c.aerodynamics:
            sim.append("--aero")
        if c.home is not None:
            sim += ["--home", ",".join(repr(float(v)) for v in c.home)]
        # The plant answers from the address the FC sent to; bound to every interface
        # (0.0.0.0), it is reached, and answers, on loopback.
        sim_host = "127.0.0.1" if c.bind_host in ("0.0.0.0", "") else c.bind_host
        fc = [sys.executable, "-m", "firmware_py", "--sim", f"{sim_host}:{c.sim_port}",
              *self._fc_vehicle_args(), "--gains", c.gains, "--controller", c.controller,
              "--sysid", str(c.sysid),
              "--gcs-bind", f"{c.bind_host}:{c.gcs_bind_port}",
              "--gcs", f"{c.gcs_host}:{c.gcs_port}",
              "--api-bind", f"{c.bind_host}:{c.api_bind_port}",
              "--api", f"{c.gcs_host}:{c.api_port}", "--autopilot", c.autopilot]
        if c.tlog is not None:
            fc += ["--tlog", str(c.tlog)]
        if c.signing_key_file is not None:
            fc += ["--signing-key-file", str(c.signing_key_file)]
        if c.unsigned_peers != "read-only":
            fc += ["--unsigned-peers", c.unsigned_peers]
        if c.stats_dir is not None:
            sim += ["--stats", str(Path(c.stats_dir) / "sim_stats.json")]
            fc += ["--stats", str(Path(c.stats_dir) / "fc_stats.json")]
        parent = ["--parent-pid", str(os.getpid())]  # they stop if we die
        return {"sim": sim + parent + c.sim_args, "fc": fc + parent + c.fc_args}

    def start(self, stdout: Redirect = None, stderr: Redirect = None,
              cancel: Callable[[], bool] | None = None) -> bool:
        """Start the plant, then the flight controller (which talks first), each once the
        one before has said "ready"; True when both are serving.

        ``cancel`` is asked every 50 ms while a child starts: when it says True, this
        returns False at once (`stop` then stops what was started). A child that exits
        or stays silent for ``start_timeout_s`` raises `StartError`.
        """
        self._out = (stdout, stderr)
        for name in NAMES:
            self._launch(name)
            if not self.wait_ready(name, cancel):
                return False
        return True

    def restart(self, name: str) -> None:
        """Start child ``name`` ("sim" or "fc") again with the same command (it must
        have exited: see `kill`) and wait until it is ready; its output goes where
        `start` sent it. `StartError` if it does not come up."""
        self._launch(name)
        self.wait_ready(name)

    def _launch(self, name: str) -> None:
        """Start child ``name`` with its ready pipe. The start runs in a thread of its
        own, so that a stop signal's exception, raised in this (the main) thread, cannot
        come between the fork and the record of the child: `stop` waits for the thread,
        then stops whatever it started."""
        old = self.procs.get(name)
        if old is not None and old.poll() is None:
            raise RuntimeError(f"{name} is still running")
        self._close_ready(name)
        self._unready.discard(name)
        errors: list[BaseException] = []
        self._launching = threading.Thread(target=self._popen, args=(name, errors),
                                           name=f"start {name}", daemon=True)
        self._launching.start()
        self._launching.join()
        if errors:
            raise errors[0]

    def _popen(self, name: str, errors: list[BaseException]) -> None:
        env = dict(os.environ)
        root = str(Path(__file__).resolve().parent.parent)
        env["PYTHONPATH"] = root + os.pathsep + env.get("PYTHONPATH", "")
        stdout, stderr = self._out
        read_fd, write_fd = os.pipe()
        try:
            self.procs[name] = subprocess.Popen(
                self._commands()[name] + ["--ready-fd", str(write_fd)], stdout=stdout,
                stderr=stderr, env=env, start_new_session=True, pass_fds=(write_fd,))
        except Exception as exc:  # noqa: BLE001 - handed to the main thread
            os.close(read_fd)
            errors.append(exc)
            return
        finally:
            os.close(write_fd)
        self._ready_fds[name] = read_fd

    def wait_ready(self, name: str, cancel: Callable[[], bool] | None = None) -> bool:
        """Wait until child ``name`` says "ready" (True), ``cancel()`` says True (False),
        or it exits or ``start_timeout_s`` passes (`StartError`)."""
        end = time.monotonic() + self.cfg.start_timeout_s
        while name in self._ready_fds:
            if cancel is not None and cancel():
                return False
            left = end - time.monotonic()
            if left <= 0.0:
                raise StartError(name, None, self.cfg.start_timeout_s)
            self._poll_ready(name, min(0.05, left))
        if name in self._unready:
            p = self.procs[name]
            try:
                p.wait(timeout=5.0)  # it closed the pipe unready: it is exiting
            except subprocess.TimeoutExpired:
                pass
            raise StartError(name, p.poll(), self.cfg.start_timeout_s)
        return True

    def _poll_ready(self, name: str, timeout_s: float = 0.0) -> None:
        """Read child ``name``'s ready pipe for up to ``timeout_s``: its word, or its end
        (the child exited unready), closes it."""
        fd = self._ready_fds[name]
        if not select.select([fd], [], [], timeout_s)[0]:
            return
        if not os.read(fd, 64).startswith(b"ready"):
            self._unready.add(name)
        self._close_ready(name)

    def _close_ready(self, name: str) -> None:
        fd = self._ready_fds.pop(name, None)
        if fd is not None:
            os.close(fd)

    def ready(self, name: str) -> bool:
        """Whether child ``name`` has said "ready" (a child this stack did not launch,
        put in `procs` by hand, counts as ready)."""
        if name in self._ready_fds:
            self._poll_ready(name)
        return name not in self._ready_fds and name not in self._unready

    def kill(self, name: str, timeout_s: float = 5.0) -> int:
        """SIGKILL child ``name`` (a crash: nothing is flushed or closed); its status."""
        p = self.procs[name]
        if p.poll() is None:
            p.kill()
        return p.wait(timeout=timeout_s)

    def alive(self) -> dict[str, bool]:
        return {name: p.poll() is None for name, p in self.procs.items()}

    def wait_any(self, timeout_s: float | None = None) -> str | None:
        """Block until a child exits (its name) or ``timeout_s`` passes (None)."""
        end = None if timeout_s is None else time.monotonic() + timeout_s
        while end is None or time.monotonic() < end:
            for name, p in self.procs.items():
                if p.poll() is not None:
                    return name
            time.sleep(0.1)
        return None

    def stop(self, timeout_s: float = 5.0) -> dict[str, int]:
        """SIGINT each child (FC first), then SIGTERM, then SIGKILL; their exit codes.

        Each wait is bounded (``timeout_s``, then 2 s, 2 s). A child that has not said
        "ready" gets SIGTERM first (it ends silently before it handles the signals, where
        SIGINT would print a traceback), then SIGKILL. A KeyboardInterrupt while it
        waits (SIGINT, or SIGTERM through the command line's handler) only moves that
        child on to the next signal: the stop is finished, then the interrupt is raised
        again, so that an impatient user never leaves a child running.
        """
        pending: KeyboardInterrupt | None = None
        try:
            if self._launching is not None:
                self._launching.join(timeout=30.0)  # a child being started: its pid
        except KeyboardInterrupt as exc:
            pending = exc
        for name in ("fc", "sim"):
            p = self.procs.get(name)
            if p is None or p.poll() is not None:
                continue
            steps = [(signal.SIGINT, timeout_s), (signal.SIGTERM, 2.0), (signal.SIGKILL, 2.0)]
            if not self.ready(name):
                steps = [(signal.SIGTERM, timeout_s), (signal.SIGKILL, 2.0)]
            for sig, wait in steps:
                try:
                    p.send_signal(sig)
                    p.wait(timeout=wait)
                    break
                except ProcessLookupError:
                    break
                except subprocess.TimeoutExpired:
                    continue
                except KeyboardInterrupt as exc:
                    pending = pending or exc
        if self._vehicle_file is not None:
            self._vehicle_file.unlink(missing_ok=True)
            self._vehicle_file = None
        for name in list(self._ready_fds):  # stopped before they said a word
            self._close_ready(name)
            self._unready.add(name)
        if pending is not None:
            raise pending
        return {name: p.returncode for name, p in self.procs.items()}

    def __enter__(self) -> Stack:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()


def connection_help(cfg: StackConfig, signing: str | None = None) -> str:
    """What to type to connect the usual tools to this stack; ``signing`` is where the
    flight controller's signing key comes from ("file K", "$QUADSITL_SIGNING_KEY"), None
    when signing is off. The key itself is never shown."""
    mavproxy = f"mavproxy.py --master=udpin:127.0.0.1:{cfg.gcs_port}"
    gcs = f"quad-gcs --url udpin:127.0.0.1:{cfg.gcs_port} status"
    if signing is not None:
        mavproxy += ", then type: signing key PASSPHRASE"
        if cfg.signing_key_file is not None:
            gcs = gcs.replace(" status", f" --signing-key-file {cfg.signing_key_file} status")
    lines = [
        f"  QGroundControl: listens on UDP {cfg.gcs_port} by default: just start it",
        f"  MAVProxy:       {mavproxy}",
        f"  MAVSDK:         await drone.connect('udpin://0.0.0.0:{cfg.api_port}')"
        f"  (4.x: add_any_connection(\"udpin://0.0.0.0:{cfg.api_port}\"))",
        f"  quad-gcs:       {gcs}",
    ]
    if signing is not None:
        unsigned = ("can still watch telemetry and read parameters"
                    if cfg.unsigned_peers == "read-only" else "get telemetry only")
        lines.append(f"MAVLink signing is on (key from {signing}): only signed peers can "
                     f"command the vehicle; tools without the key {unsigned}. MAVProxy's "
                     "PASSPHRASE is the key's passphrase (one word; MAVProxy cannot take "
                     "a hex key); quad-gcs also reads $QUADSITL_SIGNING_KEY.")
    return "\n".join(lines)
