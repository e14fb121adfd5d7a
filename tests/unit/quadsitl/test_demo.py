"""The demo's summary line names what it measured."""

from __future__ import annotations

from quadsitl.demo import headline


def test_headline_names_the_step_it_measured():
    cm = {"transition": "step", "t_step_s": 8.0, "step_size": 2.5, "settling_time_s": 3.38,
          "tracking_rms": 1.5}
    assert headline("altitude", cm) == "altitude step +2.5 m at 8 s settles in 3.38 s"


def test_headline_without_a_settled_step_gives_the_tracking_rms_with_its_unit():
    cm = {"transition": "ramp", "t_step_s": 1.0, "step_size": 12.0, "settling_time_s": None,
          "tracking_rms": 0.734}
    assert headline("yaw", cm) == "yaw tracking RMS 0.73 deg"
