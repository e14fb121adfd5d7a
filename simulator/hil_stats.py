"""The plant server's statistics while it runs and when it stops.

:class:`StatsMixin` is part of :class:`simulator.hil_server.HilServer`. The counters
themselves are `simulator.hil_config.ServerStats`; this part stamps them with the run's
times, adds the vehicle's state for the live view (`ServerConfig.stats_path`, rewritten
every `ServerConfig.stats_period_s` of wall time: what tests and benchmarks poll), and
writes that view atomically.
"""

from __future__ import annotations

import json
import logging
import os
import time
from typing import TYPE_CHECKING, Any

from quadbase.poll_chooser import PollChooser

from .hil_config import ServerConfig, ServerStats

if TYPE_CHECKING:
    from .hil_peer import Address
    from .plant import Plant

__all__ = ["StatsMixin"]

log = logging.getLogger("quad-sim")


class StatsMixin:
    """`ServerStats` with the run's times; the live view of them."""

    # Set by HilServer.__init__.
    plant: Plant
    cfg: ServerConfig
    stats: ServerStats
    _poll: PollChooser
    _serve0: float | None  # when the first sample went out [s, perf_counter]
    _next_stats: float  # the next live-stats write [s, perf_counter]
    _armed: bool
    _motors_timed_out: bool
    _peer: Address | None

    def live_stats(self) -> dict[str, Any]:
        """`ServerStats.to_dict` now, with the vehicle's state (``vehicle``)."""
        now = time.perf_counter()
        st, plant = self.stats, self.plant
        st.sim_time_s = plant.time_s
        st.wall_time_s = 0.0 if self._serve0 is None else now - self._serve0
        out = st.to_dict(self.cfg.lockstep)
        out["vehicle"] = {
            "sim_time_s": plant.time_s,
            "position_ned_m": [float(v) for v in plant.position_ned_m],
            "velocity_ned_m_s": [float(v) for v in plant.velocity_ned_m_s],
            "rotor_speeds_rad_s": [float(v) for v in plant.rotor_speeds_rad_s],
            "landed": bool(plant.landed),
            "motors_enabled": bool(self._armed and not self._motors_timed_out),
            "peer": list(self._peer[:2]) if self._peer is not None else None,
        }
        return out

    def _write_live_stats(self) -> None:
        """``stats_path`` rewritten atomically (readers never see half a file)."""
        path = self.cfg.stats_path
        if path is None:
            return
        self._next_stats = time.perf_counter() + self.cfg.stats_period_s
        tmp = f"{path}.tmp"
        try:
            with open(tmp, "w", encoding="utf-8") as f:
                json.dump(self.live_stats(), f)
            os.replace(tmp, path)
        except OSError as exc:
            log.debug("cannot write %s: %s", path, exc)

    def _finish_stats(self, started_s: float) -> None:
        """Stamp the counters at the end of `run` (``started_s``: when it was called)."""
        end = time.perf_counter()
        first = end if self._serve0 is None else self._serve0
        self.stats.wall_time_s = end - first
        self.stats.startup_wait_s = first - started_s
        self.stats.sim_time_s = self.plant.time_s
        blocking, spinning = self._poll.epochs
        self.stats.poll_epochs = {"blocking": blocking, "spinning": spinning}
