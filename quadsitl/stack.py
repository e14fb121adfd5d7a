"""Start and stop the SITL stack: the plant process and the flight-controller process.

``Stack`` launches ``python -m simulator`` and ``python -m firmware_py`` as children
(their own session each, so a Ctrl-C in the terminal reaches them once, from us), waits
for them with bounded timeouts and stops them with SIGINT, then SIGTERM, then SIGKILL:
nothing is left behind. Should this process die without stopping them (SIGKILL, a
crash), they stop themselves: each is started with ``--parent-pid`` (this process's
pid) and exits cleanly, within about a second, once its parent is gone
(`quadbase.parent_watch`).
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

__all__ = ["Stack", "StackConfig", "free_udp_port"]


def free_udp_port(host: str = "127.0.0.1") -> int:
    """A UDP port that is free on ``host`` right now."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind((host, 0))
        return s.getsockname()[1]


@dataclass
class StackConfig:
    """Ports and options of one stack (PX4's defaults)."""

    airframe: str = "report"
    gains: str = "default"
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


Redirect = int | IO[Any] | None
"""Where a child's output goes: a file descriptor, a file, ``subprocess.DEVNULL`` or
``subprocess.PIPE``, or None (this process's own)."""


class Stack:
    """The two processes of a running stack."""

    def __init__(self, cfg: StackConfig) -> None:
        self.cfg = cfg
        self.procs: dict[str, subprocess.Popen[bytes]] = {}
        self._out: tuple[Redirect, Redirect] = (None, None)  # the children's stdout, stderr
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
        fc = [sys.executable, "-m", "firmware_py", "--sim", f"{c.bind_host}:{c.sim_port}",
              *self._fc_vehicle_args(), "--gains", c.gains, "--sysid", str(c.sysid),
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

    def start(self, stdout: Redirect = None, stderr: Redirect = None) -> None:
        """Start the plant, then the flight controller (which talks first)."""
        self._out = (stdout, stderr)
        for name in self._commands():
            self.restart(name)

    def restart(self, name: str) -> None:
        """Start child ``name`` ("sim" or "fc") again with the same command (it must
        have exited: see `kill`); its output goes where `start` sent it."""
        old = self.procs.get(name)
        if old is not None and old.poll() is None:
            raise RuntimeError(f"{name} is still running")
        env = dict(os.environ)
        root = str(Path(__file__).resolve().parent.parent)
        env["PYTHONPATH"] = root + os.pathsep + env.get("PYTHONPATH", "")
        stdout, stderr = self._out
        self.procs[name] = subprocess.Popen(
            self._commands()[name], stdout=stdout, stderr=stderr, env=env,
            start_new_session=True)
        if name == "sim":
            time.sleep(0.3)
            if self.procs["sim"].poll() is not None:
                raise RuntimeError("the plant process exited at start (see its error)")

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

        Each wait is bounded (``timeout_s``, then 2 s, 2 s). A KeyboardInterrupt while it
        waits (SIGINT, or SIGTERM through the command line's handler) only moves that
        child on to the next signal: the stop is finished, then the interrupt is raised
        again, so that an impatient user never leaves a child running.
        """
        pending: KeyboardInterrupt | None = None
        for name in ("fc", "sim"):
            p = self.procs.get(name)
            if p is None or p.poll() is not None:
                continue
            for sig, wait in ((signal.SIGINT, timeout_s), (signal.SIGTERM, 2.0),
                              (signal.SIGKILL, 2.0)):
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
