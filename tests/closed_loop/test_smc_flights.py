"""The sliding-mode law flying the report's steps in process (plant and estimator in the
loop): the floors the PID's `default` gains set on the report airframe, stable flight on
the robustness set (mass +30 %, inertia +-30 %, 5 m/s wind with moderate turbulence,
IMU and barometer noise x3, every preset), and no chattering at the motors (the
boundary layer's effect, against the ideal sign() law)."""

from __future__ import annotations

from dataclasses import replace
from functools import cache

import numpy as np
import pytest
from helpers.motor_out import (
    CONTROLLED_DESCENT_M_S,
    MOTOR_50_AIRFRAMES,
    max_airborne_descent_m_s,
    max_tilt_deg,
    motor_at_half,
)

from firmware_py.failure_detector import FailureKind
from firmware_py.laws.smc import SmcLaw, SmcParams
from quadbase.control_metrics import HighFrequency, motor_high_frequency
from quadbase.metrics import channel_metrics
from quadsitl.runner import RunConfig, RunResult, run_scenario
from simulator.environment import WindParams
from simulator.sensor_suite import SensorSuite

pytestmark = pytest.mark.slow

STEPS = {"report-altitude-step": "altitude", "report-roll-step": "roll",
         "report-pitch-step": "pitch", "report-yaw-step": "yaw"}
FLOORS = {  # (rise [s], overshoot [%], settling [s]) at most: the default PID's figures
    "altitude": (None, 1.0, 1.6),
    "roll": (0.15, 5.0, 0.55),
    "pitch": (0.15, 5.0, 0.55),
    "yaw": (0.485, 5.0, 0.71),
}
NOISE_SCALE = 3.0
SIGN_LAW = replace(SmcParams(), alt_layer_m_s=0.0, rp_layer_rad_s=0.0, yaw_layer_rad_s=0.0)
CHATTER_RMS_MAX = 0.01
"""Motor-command RMS above 20 Hz [command, 0..1] the law may show on the hover and the
roll step (the default PID shows about 0.003, the sign() law over 0.05)."""


def _scaled_noise(plant, scale: float) -> None:
    """The plant's IMU and barometer white noise times ``scale`` (the magnetometer's
    stays: times 3 the attitude filter's convergence check refuses to arm, with any
    law), same seed."""
    c = plant.sensors.config
    imu = replace(
        c.imu, accel_noise_density_m_s2_sqrt_hz=scale * c.imu.accel_noise_density_m_s2_sqrt_hz,
        gyro_noise_density_rad_s_sqrt_hz=scale * c.imu.gyro_noise_density_rad_s_sqrt_hz)
    baro = replace(c.baro, noise_std_hpa=scale * c.baro.noise_std_hpa)
    plant.sensors = SensorSuite(replace(c, imu=imu, baro=baro), seed=1)
    plant.sensors.reset()


@cache
def _flight(scenario: str, case: str = "nominal", params: SmcParams | None = None) -> RunResult:
    cfg = {
        "nominal": RunConfig(airframe="report"),
        "mass+30%": RunConfig(airframe="report", plant_mass_scale=1.3),
        "inertia-30%": RunConfig(airframe="report", plant_inertia_scale=0.7),
        "inertia+30%": RunConfig(airframe="report", plant_inertia_scale=1.3),
        "wind 5 m/s": RunConfig(airframe="report", wind=WindParams(
            mean_wind_ned_m_s=(0.0, -5.0, 0.0), turbulence="moderate")),
        "noise x3": RunConfig(airframe="report"),
        "report-plus": RunConfig(airframe="report-plus"),
        "quad250": RunConfig(airframe="quad250"),
        "iris": RunConfig(airframe="iris"),
    }[case]

    def built(plant, fc) -> None:
        if case == "noise x3":
            _scaled_noise(plant, NOISE_SCALE)
        fc.controller = SmcLaw(fc.vehicle, params)

    return run_scenario(scenario, cfg, built=built)


def _chatter(r: RunResult) -> HighFrequency:
    return motor_high_frequency(r.columns, [f"esc_{i}" for i in range(4)])


@pytest.mark.parametrize("scenario", sorted(STEPS))
def test_smc_meets_the_default_pid_figures_on_the_report_steps(scenario):
    channel = STEPS[scenario]
    m = channel_metrics(_flight(scenario).columns, [channel], "est")[channel]
    rise, overshoot, settling = FLOORS[channel]
    if rise is not None:
        assert m["rise_time_s"] is not None and m["rise_time_s"] <= rise
    assert m["overshoot_pct"] <= overshoot
    assert m["settling_time_s"] is not None and m["settling_time_s"] <= settling


ROBUSTNESS = ["mass+30%", "inertia-30%", "inertia+30%", "wind 5 m/s", "noise x3",
              "report-plus", "quad250", "iris"]


@pytest.mark.parametrize("case", ROBUSTNESS)
def test_smc_stays_stable_on_the_robustness_set(case):
    """The roll step flown to the end: the roll follows 12 degrees and back (true
    state) with a settled hold, the altitude held within 0.3 m, every command finite."""
    r = _flight("report-roll-step", case)
    c = r.columns
    motors = np.array([c[f"esc_{i}"] for i in range(4)])
    assert np.all(np.isfinite(motors))
    m = channel_metrics(c, ["roll"], "true")["roll"]
    assert m["rise_time_s"] is not None and m["rise_time_s"] < 0.3
    assert m["overshoot_pct"] < 15.0
    t = c["time_s"]
    held = (t > 3.5) & (t < 5.0)  # the later part of the 12-degree hold
    assert np.max(np.abs(c["true_roll_deg"][held] - 12.0)) < 1.5
    assert np.max(np.abs(c["true_pitch_deg"])) < 3.0
    assert np.max(np.abs(c["true_altitude_m"] - c["sp_altitude_m"])) < 0.3
    end = t > t[-1] - 2.0
    assert np.max(np.abs(c["true_roll_deg"][end])) < 1.5


@pytest.mark.parametrize("case", ["mass+30%", "noise x3"])
def test_smc_altitude_step_is_offset_free_on_a_heavier_or_noisier_vehicle(case):
    c = _flight("report-altitude-step", case).columns
    late = c["time_s"] > 8.0
    assert np.max(np.abs(c["true_altitude_m"][late] - 5.0)) < 0.25
    m = channel_metrics(c, ["altitude"], "est")["altitude"]
    assert m["overshoot_pct"] < 5.0


@pytest.mark.parametrize("scenario", ["hover", "report-roll-step"])
def test_the_boundary_layer_keeps_the_motors_from_chattering(scenario):
    smooth = _chatter(_flight(scenario))
    ideal = _chatter(_flight(scenario, params=SIGN_LAW))
    assert smooth.rms_high <= CHATTER_RMS_MAX
    assert ideal.rms_high >= 5.0 * smooth.rms_high  # sign() chatters at the control rate


class _Recorder:
    """The PID in force, remembering its last output (what a selector hands over)."""

    def __init__(self, law) -> None:
        self.law, self.last_u = law, None

    def update(self, *args):
        self.last_u = self.law.update(*args)
        return self.last_u

    def reset(self) -> None:
        self.law.reset()


def test_a_seeded_smc_takes_over_from_the_pid_in_hover_without_a_bump():
    swap_s = 4.0
    state: dict = {}

    def built(plant, fc) -> None:
        fc.controller = _Recorder(fc.controller)

    def observe(plant, fc, sample) -> None:
        if "law" not in state and sample.time_usec * 1e-6 >= state.setdefault(
                "t0", sample.time_usec * 1e-6) + swap_s:
            law = SmcLaw(fc.vehicle)
            law.seed(fc.controller.last_u)
            state["law"], fc.controller = law, law

    c = run_scenario("hover", RunConfig(airframe="report"), observe=observe,
                     built=built).columns
    assert "law" in state
    t = c["time_s"]
    k = int(np.searchsorted(t, swap_s))
    motors = np.array([c[f"esc_{i}"] for i in range(4)])
    step = np.max(np.abs(np.diff(motors[:, k - 5:k + 5], axis=1)))
    usual = np.max(np.abs(np.diff(motors[:, k - 200:k - 5], axis=1)))
    assert step <= 1.5 * usual  # the take-over is no larger than the noise's steps
    after = (t > swap_s) & (t < swap_s + 2.0)
    assert np.max(np.abs(c["true_altitude_m"][after] - 2.0)) < 0.1
    assert np.max(np.abs(c["true_roll_deg"][after])) < 1.0


@pytest.mark.parametrize("airframe", MOTOR_50_AIRFRAMES)
def test_smc_flies_on_with_a_motor_at_half_thrust(airframe):
    """At 50 % the weak rotor's maximum is 1.0 (report), 2.0 (quad250) and 0.96 (iris)
    times its hover share. With the yaw rate bounded, the four rotors of an X quad must
    give equal thrust, so the report airframe (at the sagging battery's voltage) and the
    iris cannot hold 10 m: the law keeps its heading and descends under control instead
    of letting the mixer trade yaw for collective until the vehicle spins up. The iris
    still has to trade some yaw for thrust to keep the descent slower than the impact
    rate, so it spins up past the detector's yaw-rate limit; it must not flip or hit."""
    r, kinds = motor_at_half(airframe, "smc")
    c = r.columns
    assert np.all(np.isfinite(np.array([c[f"esc_{i}"] for i in range(4)])))
    assert max_tilt_deg(r) < 60.0
    assert FailureKind.IMPACT not in kinds
    assert max_airborne_descent_m_s(r) < CONTROLLED_DESCENT_M_S  # never an impact's
    if airframe != "iris":
        assert FailureKind.LOSS_OF_CONTROL not in kinds
        yaw = np.abs(c["true_yaw_deg"])  # the heading is kept (and back after the fault)
        assert np.max(yaw) < 30.0
        assert np.max(yaw[c["time_s"] > c["time_s"][-1] - 2.0]) < 5.0
    if airframe == "quad250":  # thrust to spare: the altitude is held
        assert np.max(np.abs(c["true_altitude_m"] - 10.0)) < 0.5
