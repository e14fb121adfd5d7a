"""Configuration and counters of the plant's HIL server (`simulator.hil_server`).

Pure data: the options of the link and its pacing (`ServerConfig`), the counters and
time sums of a run with the histograms of the real-time pacing lateness and of the
sensor-to-actuator latency (`ServerStats`, written by ``quad-sim --stats``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

__all__ = ["JITTER_BINS", "JITTER_BIN_S", "ServerConfig", "ServerStats"]


@dataclass(frozen=True)
class ServerConfig:
    """How the server talks and paces (the plant's own options live in the `Plant`).

    Attributes
    ----------
    host, port : str, int
        UDP address to bind.
    sensor_rate_hz : float
        HIL_SENSOR rate [Hz]; the plant's physics rate must be a whole multiple of it.
    lockstep : bool
        Lockstep (True) or real-time pacing (False).
    duration_s : float or None
        Stop when simulated time reaches this [s]; None: run until stopped.
    epoch_time : bool
        time_usec from the Unix time of the first sample instead of 0.
    fc_timeout_s : float
        Real-time: motors spin down after this long without actuator messages [s wall].
    reply_timeout_s : float
        Lockstep: a sample unanswered this long is counted late and resent [s wall].
    dead_fc_s : float
        Lockstep: FC silent this long: log once, wait blocking [s wall].
    busy_poll_s : float
        Lockstep: longest non-blocking poll for a reply before a blocking select, which
        saves the wake-up latency [s wall]; 0 disables. The poll lasts 1.5 times the
        recent mean reply time (+30 us) and stops once the FC answers more slowly than
        this, so a slow or dead FC costs no spinning. On the 2-core test machine it
        took an echo FC from 15.5x to 21x real time (median of 5) when the cores were
        free, and halved the speed of the stack when other jobs kept them busy, so
        whether to poll at all is measured as the run goes (`quadbase.poll_chooser.PollChooser`:
        the mode with the shorter recent lockstep cycle; ``poll_epochs`` in the stats).
    heartbeat_period_s : float
        HEARTBEAT period [s wall].
    battery_rate_hz : float
        BATTERY_STATUS rate [Hz of simulated time] (a plant without a battery model sends
        none); 0 disables.
    progress_period_s : float
        Record (simulated time, wall time) in `ServerStats.progress` every this much
        simulated time [s] (the real-time factor per window of a long run); 0 disables.
    fast_codec : bool
        Frame the outgoing HIL messages and decode HIL_ACTUATOR_CONTROLS with `frame_v2`
        / `decode_actuator_controls` (same bytes, ~6x faster) instead of pymavlink.
    follow_any_fc : bool
        Talk to the latest sender of valid MAVLink (the Gazebo plugin's rule) instead of
        locking onto the first flight controller until it has been silent for
        ``dead_fc_s``.
    stranger_log_s : float
        Datagrams from strangers (not the locked flight controller) are logged at most
        once per this long [s wall].
    drop_rate : float
        Test aid: fraction in [0, 1) of outgoing sensor datagrams and incoming
        HIL_ACTUATOR_CONTROLS dropped at random (a lossy link).
    drop_seed : int
        Seed of the drops.
    stats_path : str or None
        Write `ServerStats.to_dict` (plus the vehicle's position) as JSON to this file
        every ``stats_period_s`` of wall time while running (a live view for tests and
        benchmarks); None: only at exit, by the process.
    stats_period_s : float
        Period of those writes [s wall].
    """

    host: str = "127.0.0.1"
    port: int = 4560
    sensor_rate_hz: float = 250.0
    lockstep: bool = True
    duration_s: float | None = None
    epoch_time: bool = False
    fc_timeout_s: float = field(default=0.5, metadata={"unit": "s"})
    reply_timeout_s: float = field(default=1.0, metadata={"unit": "s"})
    dead_fc_s: float = field(default=2.0, metadata={"unit": "s"})
    busy_poll_s: float = field(default=300e-6, metadata={"unit": "s"})
    heartbeat_period_s: float = field(default=1.0, metadata={"unit": "s"})
    battery_rate_hz: float = field(default=5.0, metadata={"unit": "Hz"})
    progress_period_s: float = field(default=60.0, metadata={"unit": "s"})
    fast_codec: bool = True
    follow_any_fc: bool = False
    stranger_log_s: float = field(default=10.0, metadata={"unit": "s"})
    drop_rate: float = field(default=0.0, metadata={"unit": "1"})
    drop_seed: int = 0
    stats_path: str | None = None
    stats_period_s: float = field(default=1.0, metadata={"unit": "s"})

    def __post_init__(self) -> None:
        if not (math.isfinite(self.drop_rate) and 0.0 <= self.drop_rate < 1.0):
            raise ValueError(f"drop_rate must be in [0, 1), got {self.drop_rate!r}")
        for name in ("sensor_rate_hz", "fc_timeout_s", "reply_timeout_s", "dead_fc_s",
                     "heartbeat_period_s", "stranger_log_s", "stats_period_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0.0):
                raise ValueError(f"{name} must be a positive number, got {v!r}")
        for name in ("busy_poll_s", "battery_rate_hz", "progress_period_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0.0):
                raise ValueError(f"{name} must be >= 0, got {v!r}")
        if self.duration_s is not None and not (self.duration_s > 0.0 and
                                                math.isfinite(self.duration_s)):
            raise ValueError(f"duration_s must be a positive number, got {self.duration_s!r}")
        if not 0 <= self.port <= 65535:
            raise ValueError(f"port must be in 0..65535, got {self.port!r}")


@dataclass
class ServerStats:
    """Counters of one run (``--stats`` writes `to_dict` as JSON).

    Datagrams and messages: ``datagrams_received``; ``malformed_datagrams`` (bad CRC,
    bad prefix, truncated, unparsable); ``unknown_messages`` (ids outside the common
    dialect); ``ignored_messages`` (valid, not for the plant). Sent: ``samples_sent``
    (HIL_SENSOR, first sends), ``gps_sent``, ``ground_truth_sent``, ``heartbeats_sent``,
    ``acks_sent``, ``resends``. Actuators: ``actuator_messages`` (all), ``replies``
    (lockstep replies that advanced the plant), ``stale_replies``, ``late_samples``
    (unanswered within the reply timeout), ``nonfinite_controls`` / ``clamped_controls``
    (messages with such a channel). Link: ``fc_silences`` (dead-FC episodes),
    ``fc_timeouts`` (real-time motor spin-downs), ``peer_changes``, ``stranger_datagrams``
    (from an address other than the locked flight controller's, dropped unread),
    ``dropped_out`` / ``dropped_in`` (the ``drop_rate`` test aid), ``faults_injected`` /
    ``faults_refused`` (MAV_CMD_INJECT_FAILURE), ``send_errors``,
    ``overruns`` (wall-clock pacing resynchronised), ``battery_sent``. Times [s]: ``*_s``
    sums per phase, ``jitter_*`` of the wall-clock pacing (how late each period's step
    was), ``latency_*`` from the first send of a HIL_SENSOR to the receipt of the first
    HIL_ACTUATOR_CONTROLS that carries its ``time_usec`` (``unmatched_replies``: replies
    that match no recent sample, or a sample already answered), ``sim_time_s``,
    ``wall_time_s`` (from the first sample to the end; the real-time factor is
    ``sim_time_s / wall_time_s``) and ``startup_wait_s`` (before it, waiting for the
    flight controller's first datagram).
    ``progress``: ``[sim_time_s, wall_time_s, work_s]`` every
    `ServerConfig.progress_period_s` (``work_s``: the plant's own time so far, physics,
    sensors, encode and decode; not the send, which can include waking the FC).
    ``fc_lockstep_flag``: HIL_ACTUATOR_CONTROLS.flags bit 0 of the latest message.
    """

    datagrams_received: int = 0
    malformed_datagrams: int = 0
    unknown_messages: int = 0
    ignored_messages: int = 0
    samples_sent: int = 0
    gps_sent: int = 0
    ground_truth_sent: int = 0
    heartbeats_sent: int = 0
    acks_sent: int = 0
    resends: int = 0
    actuator_messages: int = 0
    replies: int = 0
    stale_replies: int = 0
    late_samples: int = 0
    nonfinite_controls: int = 0
    clamped_controls: int = 0
    fc_silences: int = 0
    fc_timeouts: int = 0
    peer_changes: int = 0
    stranger_datagrams: int = 0
    dropped_out: int = 0
    dropped_in: int = 0
    faults_injected: int = 0
    faults_refused: int = 0
    send_errors: int = 0
    overruns: int = 0
    battery_sent: int = 0
    unmatched_replies: int = 0
    physics_s: float = 0.0
    sensors_s: float = 0.0
    encode_s: float = 0.0
    send_s: float = 0.0
    decode_s: float = 0.0
    wait_s: float = 0.0
    jitter_sum_s: float = 0.0
    jitter_max_s: float = 0.0
    jitter_n: int = 0
    jitter_hist: list[int] = field(default_factory=lambda: [0] * (JITTER_BINS + 1))
    latency_sum_s: float = 0.0
    latency_max_s: float = 0.0
    latency_n: int = 0
    latency_hist: list[int] = field(default_factory=lambda: [0] * (JITTER_BINS + 1))
    sim_time_s: float = 0.0
    wall_time_s: float = 0.0
    startup_wait_s: float = 0.0
    progress: list[list[float]] = field(default_factory=list)
    poll_epochs: dict[str, int] = field(default_factory=dict)
    fc_lockstep_flag: bool | None = None

    def add_jitter(self, late_s: float) -> None:
        """One paced step ``late_s`` after its deadline."""
        self.jitter_sum_s += late_s
        self.jitter_n += 1
        _count(self.jitter_hist, late_s)
        if late_s > self.jitter_max_s:
            self.jitter_max_s = late_s

    def add_latency(self, latency_s: float) -> None:
        """One sample answered ``latency_s`` after it was sent."""
        self.latency_sum_s += latency_s
        self.latency_n += 1
        _count(self.latency_hist, latency_s)
        if latency_s > self.latency_max_s:
            self.latency_max_s = latency_s

    def to_dict(self, lockstep: bool) -> dict[str, Any]:
        """The counters plus derived figures: mean cost per sample (physics, sensors,
        encode, send) or per actuator message (decode) or lockstep reply (wait) [us],
        pacing jitter [us], real-time factor."""
        timing = {"physics_s", "sensors_s", "encode_s", "send_s", "decode_s", "wait_s"}
        for kind in ("jitter", "latency"):
            timing.update(f"{kind}_{x}" for x in ("sum_s", "max_s", "n", "hist"))
        out = {k: v for k, v in self.__dict__.items() if k not in timing}
        out["mode"] = "lockstep" if lockstep else "realtime"
        out["realtime_factor"] = (self.sim_time_s / self.wall_time_s
                                  if self.wall_time_s > 0 else None)
        per_sample = 1e6 / max(1, self.samples_sent)
        out["cycle_us"] = {
            "physics": self.physics_s * per_sample,
            "sensors": self.sensors_s * per_sample,
            "encode": self.encode_s * per_sample,
            "send": self.send_s * per_sample,
            "decode": 1e6 * self.decode_s / max(1, self.actuator_messages),
            "wait": 1e6 * self.wait_s / max(1, self.replies),
        }
        out["jitter_us"] = _summary_us(self.jitter_sum_s, self.jitter_max_s, self.jitter_n,
                                       self.jitter_hist)
        out["latency_us"] = _summary_us(self.latency_sum_s, self.latency_max_s,
                                        self.latency_n, self.latency_hist)
        out["histograms_10us"] = {  # non-empty bins: {bin index: count}, see JITTER_BIN_S
            "jitter": _sparse(self.jitter_hist), "latency": _sparse(self.latency_hist)}
        return out


JITTER_BIN_S = 10e-6  # histograms of the pacing lateness and the latency: 10 us bins ...
JITTER_BINS = 1000  # ... up to 10 ms, then one overflow bin


def _sparse(hist: list[int]) -> dict[str, int]:
    return {str(k): n for k, n in enumerate(hist) if n}


def _count(hist: list[int], value_s: float) -> None:
    k = int(value_s / JITTER_BIN_S)
    hist[k if 0 <= k < JITTER_BINS else (0 if k < 0 else JITTER_BINS)] += 1


def _summary_us(sum_s: float, max_s: float, n: int,
                hist: list[int]) -> dict[str, float | None]:
    """Mean, max, p50, p99 [us] and the count of a histogrammed duration."""
    return {"mean": 1e6 * sum_s / n if n else None, "max": 1e6 * max_s if n else None,
            "p50": _percentile_us(hist, 0.50), "p99": _percentile_us(hist, 0.99),
            "samples": n}


def _percentile_us(hist: list[int], q: float) -> float | None:
    """The ``q`` quantile [us] of a lateness histogram (upper edge of its bin); None
    when empty; the overflow bin reads as its lower edge (10 ms)."""
    total = sum(hist)
    if not total:
        return None
    need = q * total
    seen = 0
    for k, count in enumerate(hist):
        seen += count
        if seen >= need:
            return 1e6 * JITTER_BIN_S * min(k + 1, JITTER_BINS)
    return 1e6 * JITTER_BIN_S * JITTER_BINS
