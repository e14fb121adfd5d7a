"""A real-time stack hovering on free ports, watched from a ground-station socket.

Robustness tests and ``bench/fuzz.py`` use :class:`HoveringStack` to put the vehicle in
a hover and then check that whatever they do to it (hostile datagrams, bad content)
leaves the hover alone::

    with HoveringStack(log_dir) as hs:
        hs.hover(altitude_m=2.0)
        with hs.watch() as w:
            ...                      # attack a port
        assert w.max_deviation_m < 0.3 and all(hs.stack.alive().values())

The altitude is the flight controller's LOCAL_POSITION_NED (what a ground station
sees); the watcher also notices when the telemetry stops (a stalled or dead FC).
"""

from __future__ import annotations

import json
import math
import subprocess
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

from pymavlink import mavutil

from quadsitl.stack import Stack, StackConfig, free_udp_port

__all__ = ["HoveringStack", "Watch", "distinct_free_ports", "loop_figures"]

GCS_SYSID = 255
STATS_PERIOD_S = 0.25  # the plant rewrites its stats (and the vehicle's state) this often
ARM_TIMEOUT_S = 30.0  # the FC refuses to arm until its estimator converged (~6-8 s)


def distinct_free_ports(n: int) -> list[int]:
    """``n`` different UDP ports free on 127.0.0.1 right now."""
    ports: list[int] = []
    while len(ports) < n:
        port = free_udp_port()
        if port not in ports:
            ports.append(port)
    return ports


def _diff(after: dict[str, int], before: dict[str, int]) -> dict[int, int]:
    return {int(k): n - before.get(k, 0) for k, n in after.items() if n - before.get(k, 0) > 0}


def loop_figures(before: dict[str, Any], after: dict[str, Any],
                 period_s: float = 0.004) -> dict[str, Any]:
    """The control loop between two of the plant's live stats (real time).

    Returns ``samples`` (HIL_SENSOR sent), ``answered`` (first replies matched to them),
    ``late`` (samples not answered within one sensor period ``period_s``: a reply later
    than that or none), ``max_latency_us`` (upper edge of the slowest reply's 10 us
    histogram bin; None without replies) and ``max_pacing_late_us`` (the plant's own
    wake-up lateness, likewise).
    """
    lat = _diff(after["histograms_10us"]["latency"], before["histograms_10us"]["latency"])
    jit = _diff(after["histograms_10us"]["jitter"], before["histograms_10us"]["jitter"])
    samples = after["samples_sent"] - before["samples_sent"]
    bin_us = 10.0
    in_time = sum(n for k, n in lat.items() if (k + 1) * bin_us <= 1e6 * period_s)
    return {"samples": samples, "answered": sum(lat.values()), "late": samples - in_time,
            "max_latency_us": (max(lat) + 1) * bin_us if lat else None,
            "max_pacing_late_us": (max(jit) + 1) * bin_us if jit else None}


@dataclass
class Watch:
    """What the watcher saw: altitude samples and the longest telemetry gap."""

    reference_alt_m: float
    samples: list[tuple[float, float]] = field(default_factory=list)
    longest_gap_s: float = 0.0

    @property
    def max_deviation_m(self) -> float:
        """Largest |altitude - reference| seen [m] (inf if nothing was seen)."""
        if not self.samples:
            return math.inf
        return max(abs(a - self.reference_alt_m) for _, a in self.samples)


class HoveringStack:
    """Plant + FC in real time on free ports, with a ground-station link to the FC.

    Parameters
    ----------
    log_dir : Path
        Where the two processes' output goes (``stack.log``).
    airframe, seed : str, int
        As :class:`quadsitl.stack.StackConfig`.
    """

    def __init__(self, log_dir: Path, *, airframe: str = "report", seed: int = 1,
                 fc_args: list[str] | None = None, sim_args: list[str] | None = None) -> None:
        sim, gcs_bind, gcs, api_bind, api, hil = distinct_free_ports(6)
        self.log_path = Path(log_dir) / "stack.log"
        self.cfg = StackConfig(
            airframe=airframe, seed=seed, realtime=True, sim_port=sim, gcs_bind_port=gcs_bind,
            gcs_port=gcs, api_bind_port=api_bind, api_port=api, stats_dir=Path(log_dir),
            fc_args=["--hil-bind", f"127.0.0.1:{hil}", *(fc_args or [])],
            sim_args=["--stats-every", str(STATS_PERIOD_S), *(sim_args or [])])
        self._stats_path = Path(log_dir) / "sim_stats.json"  # the plant's live stats
        self.ports = {"plant": sim, "fc-hil": hil, "fc-gcs": gcs_bind, "fc-api": api_bind}
        self.stack = Stack(self.cfg)
        self.conn: Any = None  # the pymavlink connection, once entered
        self._lock = threading.Lock()
        self._alt_m: float | None = None
        self._alt_t = 0.0
        self._reader: threading.Thread | None = None
        self._stop = threading.Event()
        self._log: TextIO | None = None
        self.texts: list[tuple[float, int, str]] = []  # STATUSTEXT: (monotonic s, severity, text)

    # Life cycle -------------------------------------------------------------------------
    def __enter__(self) -> HoveringStack:
        self._log = open(self.log_path, "w")  # noqa: SIM115 - closed in __exit__
        self.stack.start(stdout=self._log, stderr=subprocess.STDOUT)
        self.conn = mavutil.mavlink_connection(
            f"udpin:127.0.0.1:{self.cfg.gcs_port}", source_system=GCS_SYSID,
            source_component=190)
        if self.conn.wait_heartbeat(timeout=15) is None:
            self.__exit__(None, None, None)
            raise RuntimeError(f"no heartbeat from the flight controller (see {self.log_path})")
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        if self._reader is not None:
            self._reader.join(timeout=2.0)
        if self.conn is not None:
            self.conn.close()
        self.stack.stop()
        if self._log is not None:
            self._log.close()

    def log_text(self) -> str:
        """The processes' output so far."""
        if self._log is not None:
            self._log.flush()
        return self.log_path.read_text(errors="replace")

    def plant_stats(self) -> dict[str, Any] | None:
        """The plant's latest live stats (`simulator.hil_server.HilServer.live_stats`:
        counters, histograms, ``vehicle``), or None if none was written yet."""
        try:
            stats: dict[str, Any] = json.loads(self._stats_path.read_text())
            return stats
        except (OSError, ValueError):
            return None

    def fresh_plant_stats(self, timeout_s: float = 2.0) -> dict[str, Any]:
        """Plant stats written after this call (waits up to ``timeout_s``)."""
        path = self._stats_path
        t0 = time.time()
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            try:
                if path.stat().st_mtime > t0:
                    stats = self.plant_stats()
                    if stats is not None:
                        return stats
            except OSError:
                pass
            time.sleep(0.05)
        raise RuntimeError(f"the plant wrote no stats for {timeout_s} s")

    # Telemetry --------------------------------------------------------------------------
    def _read(self) -> None:
        last_hb = 0.0
        while not self._stop.is_set():
            now = time.monotonic()
            if now - last_hb > 0.5:
                last_hb = now
                self._send(lambda m: m.heartbeat_send(
                    mavutil.mavlink.MAV_TYPE_GCS, mavutil.mavlink.MAV_AUTOPILOT_INVALID,
                    0, 0, 0))
            with self._lock:
                msg = self.conn.recv_match(type=["LOCAL_POSITION_NED", "STATUSTEXT"],
                                           blocking=True, timeout=0.1)
            if msg is None:
                continue
            if msg.get_type() == "STATUSTEXT":
                self.texts.append((time.monotonic(), msg.severity, msg.text))
            elif math.isfinite(msg.z):
                self._alt_m, self._alt_t = -msg.z, time.monotonic()

    def _send(self, fn: Callable[[Any], object]) -> None:
        with self._lock:
            fn(self.conn.mav)

    def altitude_m(self, max_age_s: float = 1.0) -> float | None:
        """The latest altitude [m, up], or None if none this recent."""
        if self._alt_m is None or time.monotonic() - self._alt_t > max_age_s:
            return None
        return self._alt_m

    # Flying -----------------------------------------------------------------------------
    def _command(self, command: int, *params: float) -> None:
        p = list(params) + [0.0] * (7 - len(params))
        self._send(lambda m: m.command_long_send(
            self.conn.target_system, 1, command, 0, *p))

    def hover(self, altitude_m: float = 2.0, settle_s: float = 6.0) -> float:
        """Arm, take off to ``altitude_m`` and settle; the hover altitude [m].

        Raises RuntimeError if the vehicle does not arm or reach the altitude in time.
        """
        M = mavutil.mavlink
        deadline = time.monotonic() + ARM_TIMEOUT_S
        while not self._armed():
            if time.monotonic() > deadline:
                raise RuntimeError("the vehicle did not arm (estimator not converged?)")
            self._command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)
            time.sleep(0.5)
        self._command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan, altitude_m)
        deadline = time.monotonic() + 15.0
        while True:
            alt = self.altitude_m()
            if alt is not None and abs(alt - altitude_m) < 0.1:
                break
            if time.monotonic() > deadline:
                raise RuntimeError(f"no hover at {altitude_m} m (altitude {alt})")
            time.sleep(0.1)
        time.sleep(settle_s)
        alt = self.altitude_m()
        if alt is None:
            raise RuntimeError("telemetry stopped while settling")
        return alt

    def _armed(self) -> bool:
        hb = self.conn.messages.get("HEARTBEAT")
        return bool(hb and hb.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED)

    @contextmanager
    def watch(self, reference_alt_m: float | None = None,
              period_s: float = 0.05) -> Iterator[Watch]:
        """Sample the altitude while the body runs; yields the :class:`Watch`."""
        ref = reference_alt_m if reference_alt_m is not None else self.altitude_m()
        if ref is None:
            raise RuntimeError("no altitude to watch (telemetry stopped)")
        w = Watch(ref)
        done = threading.Event()

        def sample() -> None:
            last = time.monotonic()
            while not done.is_set():
                alt = self.altitude_m(max_age_s=math.inf)
                now = time.monotonic()
                if alt is not None and self._alt_t > last:
                    w.longest_gap_s = max(w.longest_gap_s, self._alt_t - last)
                    last = self._alt_t
                    w.samples.append((now, alt))
                done.wait(period_s)
            w.longest_gap_s = max(w.longest_gap_s, time.monotonic() - last)

        t = threading.Thread(target=sample, daemon=True)
        t.start()
        try:
            yield w
        finally:
            time.sleep(0.5)  # see the aftermath too
            done.set()
            t.join(timeout=2.0)
