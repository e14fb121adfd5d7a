"""firmware_py.onboard_scenario's flight log CSV: streamed in batches at most one flush interval
apart, the same bytes as the whole-file writer, read back without a torn last row."""

from __future__ import annotations

import pytest

from firmware_py.flight_log import COLUMNS
from firmware_py.loop import FlightController
from firmware_py.onboard_scenario import OnboardScenario, read_log_csv, write_log_csv
from quadbase.hil_messages import HilSensor
from quadbase.recording import FLUSH_INTERVAL_S
from quadsitl.runner import vehicle_config_for
from simulator.airframe import PRESETS

G = 9.80665
PERIOD_US = 4000


def sample(t_us: int) -> HilSensor:
    """A vehicle at rest, level."""
    return HilSensor(t_us, 0.0, 0.0, -G, 0.0, 0.0, 0.0, 0.216, 0.0, 0.429, 954.6, 0.0, 500.0,
                     15.0, 0x1FFF)


class Clock:
    def __init__(self) -> None:
        self.t = 10.0

    def __call__(self) -> float:
        return self.t


class Rig:
    """A flight controller logging every sample to a CSV, on a wall clock that advances
    as fast as sensor time (real time)."""

    def __init__(self, path) -> None:
        self.fc = FlightController(vehicle_config_for(PRESETS["report"]))
        self.clock = Clock()
        self.onboard = OnboardScenario(self.fc, log_csv=path, clock=self.clock)
        self.t_us = 1_000_000

    def step(self) -> None:
        self.onboard.before_sensor(self.t_us)
        self.fc.handle_sensor(sample(self.t_us))
        self.onboard.after_sensor(self.t_us)
        self.t_us += PERIOD_US
        self.clock.t += PERIOD_US * 1e-6


def test_the_header_is_on_disk_before_the_first_sample(tmp_path):
    path = tmp_path / "log.csv"
    Rig(path)
    header = path.read_text().splitlines()
    assert header[0].split(",") == list(COLUMNS)
    assert read_log_csv(path)["time_s"].size == 0


def test_rows_reach_the_file_at_most_one_interval_after_they_are_logged(tmp_path):
    path = tmp_path / "log.csv"
    rig = Rig(path)
    sizes, worst_s = set(), 0.0
    for k in range(1500):  # 6 s
        rig.step()
        on_disk = read_log_csv(path)["time_s"] if k % 25 == 0 else None
        if on_disk is not None:
            logged_s = k * PERIOD_US * 1e-6
            last_s = on_disk[-1] if on_disk.size else -PERIOD_US * 1e-6
            worst_s = max(worst_s, logged_s - last_s)
            sizes.add(on_disk.size)
    assert FLUSH_INTERVAL_S - 0.1 < worst_s <= FLUSH_INTERVAL_S + PERIOD_US * 1e-6
    assert len(sizes) <= 6 / FLUSH_INTERVAL_S + 2  # batches, not a write per row
    rig.onboard.close()
    assert read_log_csv(path)["time_s"].size == 1500


def test_the_streamed_file_is_the_whole_file_writers_bytes(tmp_path):
    rig = Rig(tmp_path / "streamed.csv")
    for _ in range(700):
        rig.step()
    rig.onboard.close()
    assert rig.onboard.log is not None
    write_log_csv(tmp_path / "whole.csv", rig.onboard.log.columns())
    assert (tmp_path / "streamed.csv").read_bytes() == (tmp_path / "whole.csv").read_bytes()


def test_a_torn_last_row_is_left_out_and_a_missing_header_is_an_error(tmp_path):
    path = tmp_path / "log.csv"
    path.write_text("time_s,x\n0,1\n0.5,2\n1,")
    cols = read_log_csv(path)
    assert cols["time_s"].tolist() == [0.0, 0.5] and cols["x"].tolist() == [1.0, 2.0]
    path.write_text("time_s,x")
    with pytest.raises(ValueError, match="no header line"):
        read_log_csv(path)


def test_an_unwritable_log_path_is_refused_at_start(tmp_path):
    fc = FlightController(vehicle_config_for(PRESETS["report"]))
    with pytest.raises(ValueError, match="--log-csv .*cannot write"):
        OnboardScenario(fc, log_csv=tmp_path / "missing" / "log.csv")
