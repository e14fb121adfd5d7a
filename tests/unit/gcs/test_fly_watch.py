"""``quad-gcs fly`` notices a vehicle that went away: its heartbeat stopped (a dead
flight controller) or its clock stands still while it talks (a dead simulator)."""

from __future__ import annotations

from dataclasses import replace
from types import SimpleNamespace

import pytest

from gcs.fly import CLOCK_STALLED_S, VEHICLE_SILENT_S, Flight, FlyError
from gcs.scenario_timing import TimingParams
from gcs.state import TelemetryState
from quadbase.scenario import load_scenario


class Msg:
    def __init__(self, kind: str, system: int = 1, **fields: int) -> None:
        self.kind, self.system = kind, system
        self.__dict__.update(fields)

    def get_type(self) -> str:
        return self.kind

    def get_srcSystem(self) -> int:  # noqa: N802 - pymavlink's name
        return self.system


class Rig:
    """A Flight over a link that only has a state: the test says what arrives when."""

    def __init__(self) -> None:
        self.link = SimpleNamespace(target_system=1, state=TelemetryState())
        self.flight = Flight(self.link, load_scenario("hover"), TimingParams(), progress=None)
        self.boot_ms = 10_000

    def tick(self, now: float, *, heartbeat: bool = True, attitude: bool = True,
             clock_moves: bool = True, system: int = 1) -> None:
        """20 Hz of telemetry at ``now`` [s]."""
        if heartbeat:
            self.link.state = replace(self.link.state, heartbeat_time_s=now)
        if clock_moves:
            self.boot_ms += 50
        msgs = [Msg("ATTITUDE", system, time_boot_ms=self.boot_ms)] if attitude else []
        self.flight.check_alive(msgs, now)

    def run(self, start: float, seconds: float, **kwargs) -> float:
        t = start
        for _ in range(round(seconds * 20)):
            t += 0.05
            self.tick(t, **kwargs)
        return t


def test_a_vehicle_that_streams_and_beats_is_alive():
    Rig().run(0.0, 30.0)


def test_a_clock_that_stands_still_while_the_vehicle_talks_stops_the_run():
    rig = Rig()
    t = rig.run(0.0, 5.0)
    t = rig.run(t, CLOCK_STALLED_S - 0.1, clock_moves=False)
    with pytest.raises(FlyError, match=r"vehicle 1 stopped in time: its clock .* 2\.\d s"):
        rig.run(t, 0.2, clock_moves=False)


def test_silence_is_a_gone_vehicle_not_a_stopped_clock():
    rig = Rig()
    t = rig.run(0.0, 5.0)
    t = rig.run(t, VEHICLE_SILENT_S - 0.1, heartbeat=False, attitude=False)
    with pytest.raises(FlyError, match=r"vehicle 1 is gone: no heartbeat for 3\.\d s"):
        rig.run(t, 0.2, heartbeat=False, attitude=False)
