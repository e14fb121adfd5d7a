"""The plant server's statistics while it runs and when it stops.

:class:`RunStats` is part of :class:`simulator.hil_server.HilServer`. The counters
themselves are `simulator.hil_config.ServerStats` (one record that every part counts
into); this part stamps them with the run's times, records the progress of a long run,
adds the vehicle's state for the live view (`ServerConfig.stats_path`, rewritten every
`ServerConfig.stats_period_s` of wall time: what tests and benchmarks poll), and writes
that view atomically.
"""

from __future__ import annotations

import json
import logging
import os
import time
from typing import TYPE_CHECKING, Any

from .hil_config import ServerConfig, ServerStats

if TYPE_CHECKING:
    from .hil_peer import Address
    from .plant import Plant

__all__ = ["RunStats"]

log = logging.getLogger("quad-sim")


class RunStats:
    """`ServerStats` with the run's times and progress; the live view of them.

    Parameters
    ----------
    plant : Plant
        The vehicle whose state the live view shows (read only).
    config : ServerConfig
        ``progress_period_s``, ``sensor_rate_hz``, ``stats_path``, ``stats_period_s``,
        ``lockstep``.
    counters : ServerStats
        The run's counters (owned here; the other parts count into them).
    now_s : float
        Wall time [s, ``time.perf_counter``] at construction: the first live write's.
    """

    def __init__(self, plant: Plant, config: ServerConfig, counters: ServerStats,
                 now_s: float) -> None:
        self._plant = plant
        self._cfg = config
        self.counters = counters
        self._serve0: float | None = None  # when the first sample went out [s, perf_counter]
        self._next_write = now_s  # the next live-stats write [s, perf_counter]
        self._progress_every = round(config.progress_period_s * config.sensor_rate_hz)

    def first_sample(self, now: float) -> None:
        """The first sample went out at ``now``: the run's wall time counts from here."""
        self._serve0 = now

    def progress(self, k: int, now: float) -> None:
        """Sample ``k`` has been stepped at ``now``: every ``progress_period_s`` of
        simulated time, record (simulated time, wall time, the plant's own work time)."""
        if self._progress_every and k % self._progress_every == 0:
            st = self.counters
            serve0 = now if self._serve0 is None else self._serve0  # set before any step
            st.progress.append([self._plant.time_s, now - serve0,
                                st.physics_s + st.sensors_s + st.encode_s + st.decode_s])

    def live_due(self, now: float) -> bool:
        """True if the live view is to be rewritten at ``now``."""
        return self._cfg.stats_path is not None and now >= self._next_write

    def live_stats(self, motors_enabled: bool, peer: Address | None) -> dict[str, Any]:
        """`ServerStats.to_dict` now, with the vehicle's state (``vehicle``), whether its
        motors may spin and the flight controller's address."""
        now = time.perf_counter()
        st, plant = self.counters, self._plant
        st.sim_time_s = plant.time_s
        st.wall_time_s = 0.0 if self._serve0 is None else now - self._serve0
        out = st.to_dict(self._cfg.lockstep)
        out["vehicle"] = {
            "sim_time_s": plant.time_s,
            "position_ned_m": [float(v) for v in plant.position_ned_m],
            "velocity_ned_m_s": [float(v) for v in plant.velocity_ned_m_s],
            "rotor_speeds_rad_s": [float(v) for v in plant.rotor_speeds_rad_s],
            "landed": bool(plant.landed),
            "motors_enabled": bool(motors_enabled),
            "peer": list(peer[:2]) if peer is not None else None,
        }
        return out

    def write_live(self, motors_enabled: bool, peer: Address | None) -> None:
        """``stats_path`` rewritten atomically (readers never see half a file)."""
        path = self._cfg.stats_path
        if path is None:
            return
        self._next_write = time.perf_counter() + self._cfg.stats_period_s
        tmp = f"{path}.tmp"
        try:
            with open(tmp, "w", encoding="utf-8") as f:
                json.dump(self.live_stats(motors_enabled, peer), f)
            os.replace(tmp, path)
        except OSError as exc:
            log.debug("cannot write %s: %s", path, exc)

    def finish(self, started_s: float, poll_epochs: dict[str, int]) -> None:
        """Stamp the counters at the end of the run (``started_s``: when it was called;
        ``poll_epochs``: the lockstep wait's epochs blocking and spinning)."""
        end = time.perf_counter()
        first = end if self._serve0 is None else self._serve0
        st = self.counters
        st.wall_time_s = end - first
        st.startup_wait_s = first - started_s
        st.sim_time_s = self._plant.time_s
        st.poll_epochs = poll_epochs
