"""The shipped ``sysid`` scenario (the flight controller's SYSTEMID mode: chirps and
doublets on every axis and the collective around a hover, one 60 s record) flown in
process, on every preset, on an airframe the flight controller is not told about (mass
+40 %, inertia x1.5, a motor 1.6x slower) and on a heavier custom airframe. Each preset's
flight is flown once (`helpers.sysid_flights.flown`) for both parts:

* the flight: the record stays inside its safety band, its chirps are in the motor
  commands across the whole band, and leaving the band aborts to ALT_HOLD within one
  cycle;
* the identification from its record: the issue's floors with either reference, and the
  held-out validation within 1.5x the log's noise floor. With the rotor-thrust reference
  the mass, inertia, motor time constant and drag are checked; with the mass reference
  the thrust and torque coefficients, from the same log without its battery voltage (as
  the flight controller's own log has it).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field, replace

import numpy as np
import pytest
from helpers.airframes import heavy_custom_airframe
from helpers.sysid_flights import CASES, FLOORS, ModeLog, flown, fly_case, identify_with_thrust
from helpers.sysid_flights import rel_error as _rel
from scipy import signal

from firmware_py.commander import FlightMode
from firmware_py.sysid import SysIdParams, chirp_frequency_hz
from quadbase.scenario import load_scenario
from quadsitl.identify.estimate import identify
from quadsitl.identify.record import Reference
from quadsitl.runner import RunConfig, run_scenario
from quadsitl.vehicles import vehicle_config_for
from simulator.airframe import get_airframe

AIRFRAMES = ["report", "report-plus", "quad250", "iris", "custom-heavy"]
P = SysIdParams()
ENTRY_S = 3.0  # the scenario's SYSTEMID event
RATE_HZ = 250.0
AFTER_ABORT_S = 10.0
"""An aborting flight ends this long after its abort (3.7 s into the scenario for the
tilt band, 24.6 s for the altitude band): the settling is judged on its last 2 s."""
ABORT_S = {"roll": 3.7, "altitude": 24.6}


@pytest.fixture(scope="module")
def folder(tmp_path_factory) -> str:
    return str(tmp_path_factory.mktemp("airframes"))


@dataclass
class Flight:
    columns: dict
    texts: list[str] = field(default_factory=list)
    cycles: list[tuple] = field(default_factory=list)  # (mode, sysid active, roll, pitch)


def _fly(airframe: str, tmp_path_factory, sid: dict | None = None,
         duration_s: float | None = None) -> Flight:
    """The custom heavy airframe's flight, or one with SYSTEMID parameters ``sid``
    (``duration_s``: the scenario cut short)."""
    if airframe == "custom-heavy":
        path, told = heavy_custom_airframe(tmp_path_factory.mktemp("heavy"))
        cfg = RunConfig(airframe=str(path), vehicle_overrides=told)
    else:
        cfg = RunConfig(airframe=airframe)
    scenario = load_scenario("sysid")
    if duration_s is not None:
        scenario = replace(scenario, duration_s=duration_s)
    modes = ModeLog()

    def built(plant, fc):
        if sid:
            fc.sysid.params = replace(fc.sysid.params, **sid)

    columns = run_scenario(scenario, cfg, observe=modes, built=built).columns
    return Flight(columns, modes.texts, modes.cycles)


@pytest.fixture(scope="module")
def flights(tmp_path_factory, folder):
    """``flights(airframe)``: a preset's flight is the identification's (flown once)."""
    cache: dict[str, Flight] = {}

    def get(airframe: str) -> Flight:
        if airframe not in cache:
            if airframe == "custom-heavy":
                cache[airframe] = _fly(airframe, tmp_path_factory)
            else:
                f = flown(airframe, folder, "sysid")
                cache[airframe] = Flight(f.columns, f.modes.texts, f.modes.cycles)
        return cache[airframe]
    return get


@pytest.mark.parametrize("case", CASES)
def test_sysid_flight_with_the_thrust_reference_meets_the_floors(case, folder):
    record, truth, base = fly_case(case, folder, "sysid")
    ident = identify_with_thrust(record, truth, base)
    assert _rel(ident.mass_kg.value, truth.mass_kg) <= FLOORS["mass"]
    for k in range(3):
        assert _rel(ident.inertia_kg_m2[k].value, truth.inertia_kg_m2[k][k]) <= FLOORS["inertia"]
        # identified from the flight, not kept from the base airframe
        assert math.isfinite(ident.drag_1_s[k].std_error)
        assert _rel(ident.drag_linear_n_s_m[k], truth.drag_linear_n_s_m[k]) <= FLOORS["drag"]
    assert _rel(ident.motor_time_constant_s.value, truth.motor_time_constant_s) <= FLOORS["tau"]
    assert ident.validation.passed, ident.validation.message
    assert max(ident.validation.ratios.values()) <= FLOORS["validation"]


@pytest.mark.parametrize("case", CASES)
def test_sysid_flight_with_the_mass_reference_meets_the_floors(case, folder):
    record, truth, base = fly_case(case, folder, "sysid")
    record = dataclasses.replace(record, battery_v=None)
    ident = identify(record, Reference(vehicle_config_for(base), mass_kg=truth.mass_kg),
                     base_airframe=base)
    assert _rel(ident.thrust_coeff_n_s2, truth.thrust_coeff_n_s2) <= FLOORS["thrust"]
    assert _rel(ident.torque_coeff_n_m_s2, truth.torque_coeff_n_m_s2) <= FLOORS["thrust"]
    for k in range(3):
        assert _rel(ident.inertia_kg_m2[k].value, truth.inertia_kg_m2[k][k]) <= FLOORS["inertia"]
    assert _rel(ident.motor_time_constant_s.value, truth.motor_time_constant_s) <= FLOORS["tau"]
    assert ident.validation.passed, ident.validation.message
    assert max(ident.validation.ratios.values()) <= FLOORS["validation"]


def _record(c: dict) -> np.ndarray:
    t = c["time_s"]
    return (t >= ENTRY_S) & (t < ENTRY_S + P.t_rec_s)


@pytest.mark.parametrize("airframe", AIRFRAMES)
def test_the_record_stays_inside_its_band_and_ends_in_alt_hold(flights, airframe):
    f = flights(airframe)
    c = f.columns
    rec = _record(c)
    assert not [t for t in f.texts if "aborted" in t]
    assert any(t.startswith("SYSTEMID done") for t in f.texts)
    assert f.cycles[-1][0] is FlightMode.ALT_HOLD and not f.cycles[-1][1]
    tilt_deg = max(np.abs(c["true_roll_deg"][rec]).max(), np.abs(c["true_pitch_deg"][rec]).max())
    entry_alt = c["est_altitude_m"][np.searchsorted(c["time_s"], ENTRY_S)]
    alt_off = np.abs(c["true_altitude_m"][rec] - entry_alt).max()
    assert tilt_deg < 0.8 * math.degrees(P.max_angle_rad)
    assert alt_off < 0.5 * P.alt_band_m
    esc = np.column_stack([c[f"esc_{i}"] for i in range(4)])[rec]
    assert esc.min() > 0.05 and esc.max() < 0.99  # the motors never saturate


def _patterns(airframe: str) -> dict[str, np.ndarray]:
    """Per-rotor sign of each axis (ESC order): roll -y, pitch +x, yaw spin, thrust 1."""
    name = "report" if airframe == "custom-heavy" else airframe
    rotors = vehicle_config_for(get_airframe(name)).rotors
    return {"roll": np.sign([-r.position_frd_m[1] for r in rotors]),
            "pitch": np.sign([r.position_frd_m[0] for r in rotors]),
            "yaw": np.array([float(r.spin) for r in rotors]),
            "thrust": np.ones(len(rotors))}


BANDS_HZ = [(P.f_start_hz, 1.0), (1.0, 3.0), (3.0, 8.0), (8.0, P.f_stop_hz)]


def _band_rms(x: np.ndarray, lo: float, hi: float) -> np.ndarray:
    sos = signal.butter(2, [lo, hi], btype="bandpass", fs=RATE_HZ, output="sos")
    return signal.sosfiltfilt(sos, x - x.mean())


ANGLE_COLUMN = {"roll": "true_roll_deg", "pitch": "true_pitch_deg", "yaw": "true_yaw_deg"}


@pytest.mark.parametrize("airframe", AIRFRAMES)
def test_each_axis_chirp_is_in_its_motor_pattern_across_the_band(flights, airframe):
    """In each quarter of the record the motors' pattern of its axis (e.g. left minus
    right rotors for roll) carries the chirp in every part of 0.3-12 Hz: band-passed to
    where the sweep is, its RMS is 5 times that of the same band in the ALT_HOLD hover
    before or after the record, and above 1 Hz (where the motor lag and the inertia
    show) at least 1 % of full command. Below 1 Hz a tilt needs little torque (it goes
    with the square of the frequency) and the controller answers most of the injected
    torque: there the vehicle's attitude swings at least 1 degree RMS, and the
    collective moves 1 % RMS."""
    c = flights(airframe).columns
    t = c["time_s"]
    esc = np.column_stack([c[f"esc_{i}"] for i in range(4)])
    before = (t > 0.5) & (t < ENTRY_S - 0.1)  # ALT_HOLD before and after the record
    after = t > ENTRY_S + P.t_rec_s + 0.5
    for k, (axis, pattern) in enumerate(_patterns(airframe).items()):
        combo = esc @ pattern / np.count_nonzero(pattern)
        t0 = ENTRY_S + k * P.segment_s
        f_t = chirp_frequency_hz(np.clip(t - t0, 0.0, P.chirp_s), P.f_start_hz,
                                 P.f_stop_hz, P.chirp_s)
        chirp = (t >= t0 + P.t_fade_in_s) & (t < t0 + P.chirp_s - P.t_fade_out_s)
        for lo, hi in BANDS_HZ:
            x = _band_rms(combo, lo, hi)
            sweep = chirp & (f_t >= lo) & (f_t < hi)
            rms = np.sqrt(np.mean(x[sweep] ** 2))
            quiet = min(np.sqrt(np.mean(x[before] ** 2)), np.sqrt(np.mean(x[after] ** 2)))
            assert rms > 5 * quiet, (axis, lo, hi, rms, quiet)
            if lo >= 1.0 or axis == "thrust":
                assert rms > 0.01, (axis, lo, hi, rms)
            else:
                swing = _band_rms(c[ANGLE_COLUMN[axis]], lo, hi)[sweep]
                assert np.sqrt(np.mean(swing ** 2)) > 1.0, (axis, lo, hi)


@pytest.mark.parametrize("sid, word", [({"max_angle_rad": 0.16}, "roll"),
                                       ({"alt_band_m": 0.1}, "altitude")])
def test_leaving_the_band_aborts_to_alt_hold_within_one_cycle(tmp_path_factory, sid, word):
    """A band tighter than the flight (tilt 9 degrees, 0.1 m of altitude): the cycle
    whose estimate leaves it injects nothing, the next one flies ALT_HOLD, a status text
    says why, and the vehicle settles level near where it was."""
    f = _fly("quad250" if word == "roll" else "custom-heavy", tmp_path_factory, sid,
             ABORT_S[word] + AFTER_ABORT_S)
    active = np.array([cy[1] for cy in f.cycles])
    first_off = int(np.argmin(active[np.argmax(active):])) + int(np.argmax(active))
    assert not active[first_off] and active[first_off - 1]
    assert f.cycles[first_off + 1][0] is FlightMode.ALT_HOLD
    if word == "roll":
        tilt = max(abs(f.cycles[first_off][2]), abs(f.cycles[first_off][3]))
        assert tilt > sid["max_angle_rad"]
        assert max(max(abs(r), abs(p)) for _, _, r, p in f.cycles[:first_off]) <= (
            sid["max_angle_rad"])
    aborts = [t for t in f.texts if t.startswith("SYSTEMID aborted")]
    assert len(aborts) == 1 and word in aborts[0] and aborts[0].endswith("ALT_HOLD")
    c = f.columns
    late = c["time_s"] > c["time_s"][-1] - 2.0
    assert np.abs(c["true_roll_deg"][late]).max() < 3.0
    assert np.ptp(c["true_altitude_m"][late]) < 0.3
