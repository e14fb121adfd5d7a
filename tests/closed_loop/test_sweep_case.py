"""Sweep cases flown for real: the plant perturbations against their physics (the flight
controller keeps believing the nominal airframe), a case re-flown exactly by the command
its row gives, and failures that come back as rows."""

from __future__ import annotations

import json
import math
import shlex

import numpy as np
import pytest

from quadbase.scenario import load_scenario
from quadsitl.cli import main
from quadsitl.runner import run_scenario
from quadsitl.sweep.case import fly_case, reproduce_command, run_config
from simulator.airframe import get_airframe

pytestmark = pytest.mark.slow

HELD_FROM_S = 6.0  # the hover scenario's steady part: from here to its end (10 s)
_HOVERS: dict[tuple, dict[str, np.ndarray]] = {}
_ROWS: dict[str, dict] = {}


def _hover(**perturbation) -> dict[str, np.ndarray]:
    """The hover scenario (default gains: the PID with its altitude integrator) with a
    perturbation: the steady part's columns, the FC's thrust command (its belief) and the
    plant's true rotor speeds."""
    key = tuple(sorted(perturbation.items()))
    if key not in _HOVERS:
        scenario = load_scenario("hover")
        cfg = run_config({"scenario": "hover", "gains": "default", **perturbation}, scenario)
        thrust, speeds = [], []

        def observe(plant, fc, sample):
            thrust.append(fc.collective_thrust_norm)
            speeds.append(plant.rotor_speeds_rad_s)

        result = run_scenario(scenario, cfg, observe=observe)
        held = result.columns["time_s"] >= HELD_FROM_S
        out = {k: np.asarray(v)[held] for k, v in result.columns.items()}
        out["thrust_norm"] = np.asarray(thrust)[held]
        out["rotor_speeds"] = np.asarray(speeds)[held]
        _HOVERS[key] = out
    return _HOVERS[key]


def test_a_heavier_vehicle_holds_its_altitude_on_more_thrust_in_proportion():
    nominal, heavy = _hover(), _hover(mass_scale=1.3)
    alt0, alt1 = nominal["true_altitude_m"].mean(), heavy["true_altitude_m"].mean()
    assert abs(alt1 - alt0) < 0.02  # the integrator takes up the weight
    # thrust = m g: the true rotor speeds by sqrt(1.3) (thrust ~ w^2)
    ratio_w = heavy["rotor_speeds"].mean() / nominal["rotor_speeds"].mean()
    assert ratio_w == pytest.approx(math.sqrt(1.3), rel=2e-3)
    # the FC's command in its own units (fraction of the full thrust it believes in):
    # 1.3 times, plus the heavier draw's battery sag (1.7 % here), which it does not see
    ratio_cmd = heavy["thrust_norm"].mean() / nominal["thrust_norm"].mean()
    assert 1.3 <= ratio_cmd <= 1.3 * 1.025


def test_weaker_propellers_need_the_inverse_thrust_command():
    nominal, weak = _hover(), _hover(thrust_scale=0.8)
    assert abs(weak["true_altitude_m"].mean() - nominal["true_altitude_m"].mean()) < 0.02
    ratio_cmd = weak["thrust_norm"].mean() / nominal["thrust_norm"].mean()
    assert ratio_cmd == pytest.approx(1.0 / 0.8, rel=3e-3)
    # the same thrust from a smaller coefficient: rotor speeds by 1 / sqrt(0.8)
    ratio_w = weak["rotor_speeds"].mean() / nominal["rotor_speeds"].mean()
    assert ratio_w == pytest.approx(1.0 / math.sqrt(0.8), rel=2e-3)


def test_a_weak_motor_still_hovers_on_the_mixers_imbalance():
    nominal, weak = _hover(), _hover(motor_efficiency=0.7)
    assert abs(weak["true_altitude_m"].mean() - nominal["true_altitude_m"].mean()) < 0.02
    assert np.max(np.abs(weak["true_roll_deg"])) < 2.0
    assert np.max(np.abs(weak["true_pitch_deg"])) < 2.0
    # its thrust and torque both scale by 0.7, so the balance is four equal thrusts:
    # motor 0 turns sqrt(1 / 0.7) times as fast as the others
    w = weak["rotor_speeds"].mean(axis=0)
    assert w[0] / w[1:].mean() == pytest.approx(1.0 / math.sqrt(0.7), rel=5e-3)
    # and the ESC commands (linear in speed above the idle speed) say the same
    frame = get_airframe("report")
    w_min = frame.rotor_speed_min_rad_s
    esc = np.array([weak[f"esc_{k}"].mean() for k in range(4)])
    assert esc[0] > 1.15 * esc[1:].mean()
    assert (w[0] - w_min) / (w[1:].mean() - w_min) == pytest.approx(
        esc[0] / esc[1:].mean(), rel=0.02)


def _ground_scenario(tmp_path) -> str:
    """5 s on the ground, never armed: the sensors and the estimator alone."""
    path = tmp_path / "on-the-ground.toml"
    path.write_text('name = "on-the-ground"\nduration_s = 5.0\nstart = "ground"\n'
                    'input = "setpoint"\n[channels.altitude]\npoints = [[0.0, 0.0]]\n')
    return str(path)


def test_noise_scale_multiplies_the_gyro_noise_and_raises_the_estimators_error(tmp_path):
    scenario = load_scenario(_ground_scenario(tmp_path))
    gyro_std, rms = {}, {}
    for k in (1.0, 3.0):
        samples: list[tuple[float, float, float]] = []
        cfg = run_config({"scenario": scenario.source, "noise_scale": k}, scenario)
        result = run_scenario(scenario, cfg, observe=lambda p, fc, s, out=samples: out.append(
            (s.xgyro, s.ygyro, s.zgyro)))
        gyro_std[k] = np.std(np.asarray(samples), axis=0)  # at rest: the white noise
        row = fly_case({"scenario": scenario.source, "noise_scale": k})
        assert row["status"] == "ok"
        rms[k] = row["metric.estimator.attitude_rms_deg"]
        assert result.sim_time_s == row["sim_time_s"]
    assert np.allclose(gyro_std[3.0] / gyro_std[1.0], 3.0, rtol=0.1)  # 1250 samples
    assert rms[3.0] > 1.5 * rms[1.0]


def _nominal_step() -> dict:
    """The report's 5 m step as its scenario suggests it (report gains), flown once."""
    if "step" not in _ROWS:
        _ROWS["step"] = fly_case({"scenario": "report-altitude-step"})
    return _ROWS["step"]


def test_an_arming_the_noisy_estimator_refuses_is_not_passed():
    # x20 every sensor's noise: the attitude filter cannot converge in the warm-up
    row = fly_case({"scenario": "report-altitude-step", "noise_scale": 20.0})
    assert row["status"] == "ok" and row["passed"] is False
    nominal = _nominal_step()
    assert nominal["status"] == "ok" and nominal["passed"] is True
    assert nominal["metric.altitude_true.step_size"] == pytest.approx(5.0)


def test_a_flight_that_raises_is_a_failed_row():
    # a hovering start takes off after the warm-up: refused here, the run raises
    inputs = {"scenario": "hover", "gains": "default", "noise_scale": 20.0, "seed": 4}
    row = fly_case(dict(inputs))
    assert row["status"] == "failed" and row["passed"] is False
    assert row["error"].startswith("RuntimeError: could not arm") and "\n" not in row["error"]
    assert {k: row[k] for k in inputs} == inputs


def _flatten(metrics: dict) -> dict[str, float]:
    out = {}
    for section, suffix in (("channels", ""), ("channels_true", "_true")):
        for channel, values in metrics[section].items():
            for name, v in values.items():
                if not isinstance(v, str):
                    out[f"metric.{channel}{suffix}.{name}"] = math.nan if v is None else v
    for name, v in metrics["estimator"].items():
        out[f"metric.estimator.{name}"] = math.nan if v is None else v
    return out


def test_the_reproduce_command_flies_the_case_again_exactly(tmp_path, capsys):
    inputs = {"scenario": "hover", "airframe": "report", "gains": "report",
              "controller": "pid", "seed": 123456789, "mass_scale": 1.1234567890123,
              "inertia_scale": 0.91, "motor_efficiency": 0.93, "thrust_scale": 1.05,
              "wind_speed_m_s": 2.5, "wind_dir_deg": 237.5, "turbulence": "light",
              "noise_scale": 1.1}
    row = fly_case(dict(inputs))
    assert row["status"] == "ok", row["error"]
    words = shlex.split(reproduce_command(inputs))
    assert words[:2] == ["quadsitl", "fly"] and "--in-process" in words
    assert main(words[1:] + ["--out", str(tmp_path / "again")]) == 0
    metrics = json.loads((tmp_path / "again" / "metrics.json").read_text())
    again = _flatten(metrics)
    ours = {k: v for k, v in row.items() if k.startswith("metric.")}
    assert set(again) == set(ours) and len(ours) > 20
    for key, value in ours.items():
        assert value == again[key] or (math.isnan(value) and math.isnan(again[key])), key
    assert row["sim_time_s"] == metrics["sim_time_s"]
    # and a perturbation changes the flight (the command is not a no-op on them)
    plain = fly_case({k: v for k, v in inputs.items() if k in ("scenario", "gains", "seed")})
    assert plain["metric.estimator.attitude_rms_deg"] != row["metric.estimator.attitude_rms_deg"]


def test_a_vehicle_that_comes_down_is_not_passed():
    # the report gains saturate the weak motor in the 5 m climb: it rolls over and
    # falls; the flight itself runs to its end
    row = fly_case({"scenario": "report-altitude-step", "gains": "report",
                    "motor_efficiency": 0.7})
    assert row["status"] == "ok" and row["passed"] is False
    assert _nominal_step()["passed"] is True
