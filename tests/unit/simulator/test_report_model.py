"""The report's Euler-angle model (Eq. 4-16, 4-18) against the full quaternion model:
they agree near hover and part where the report's simplifications stop holding."""

from __future__ import annotations

import numpy as np
import pytest

from simulator.airframe import PRESETS
from simulator.plant import Plant, PlantConfig
from simulator.report_model import ReportModel

CFG = PlantConfig(battery=False, ground=False)


def _fly(cls, speeds_factors, duration_s, attitude=(0.0, 0.0, 0.0), rates=(0.0, 0.0, 0.0)):
    frame = PRESETS["report"]
    plant = cls(frame, CFG)
    w = frame.hover_rotor_speed_rad_s
    plant.reset(
        position_ned_m=(0, 0, -10),
        attitude=attitude,
        body_rates_frd_rad_s=rates,
        rotor_speeds_rad_s=[w] * 4,
    )
    plant.advance(duration_s, rotor_speed_commands=[w * f for f in speeds_factors])
    return plant


def test_report_model_hovers_like_the_full_model():
    for cls in (Plant, ReportModel):
        plant = _fly(cls, (1, 1, 1, 1), 5.0)
        assert np.abs(plant.position_ned_m - (0, 0, -10)).max() < 1e-9


def test_models_agree_near_hover():
    """A small roll-pitch-yaw manoeuvre (a few degrees): trajectories within 1 mm."""
    factors = (1.0005, 0.9995, 1.0008, 0.9992)
    full = _fly(Plant, factors, 1.0)
    report = _fly(ReportModel, factors, 1.0)
    assert np.degrees(np.abs(full.euler_rad)).max() > 1.0  # it did move
    assert np.abs(full.position_ned_m - report.position_ned_m).max() < 1e-3
    assert np.degrees(np.abs(full.euler_rad - report.euler_rad)).max() < 0.05


def test_models_part_at_large_angles_with_yaw_rate():
    """Rolled 40 degrees and yawing: Euler rates are not body rates (Eq. 4-5), so the
    report's model, which integrates body-like rates as Euler rates, goes elsewhere."""
    kwargs = dict(attitude=(np.radians(40), 0.0, 0.0), rates=(0.0, 0.0, 1.0))
    full = _fly(Plant, (1, 1, 1, 1), 1.0, **kwargs)
    report = _fly(ReportModel, (1, 1, 1, 1), 1.0, **kwargs)
    assert np.degrees(np.abs(full.euler_rad - report.euler_rad)).max() > 10.0


@pytest.mark.parametrize("rotor", range(4))
def test_report_model_torque_signs_match_the_full_model(rotor):
    factors = [1.0] * 4
    factors[rotor] = 1.02
    full = _fly(Plant, factors, 0.05)
    report = _fly(ReportModel, factors, 0.05)
    assert np.sign(full.body_rates_frd_rad_s) == pytest.approx(
        np.sign(report.body_rates_frd_rad_s)
    )
