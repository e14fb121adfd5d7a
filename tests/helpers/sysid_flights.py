"""In-process flights recorded as :class:`quadsitl.identify.record.FlightRecord`, the
way a log reader would give them: what the flight controller saw and sent (the raw
HIL_SENSOR gyro and accelerometer, its motor commands, armed state, velocity, attitude
and altitude estimates) plus the pack voltage a power module reads, every control
cycle from the warm-up on the ground (disarmed, at rest) to the scenario's end; the
plant's truth rides along for the tests."""

from __future__ import annotations

import dataclasses
import math
import struct
from pathlib import Path

import numpy as np

from quadsitl.identify.record import FlightRecord
from quadsitl.runner import RunConfig, RunResult, run_scenario, vehicle_config_for
from simulator.airframe import PRESETS, Airframe

SCENARIOS = Path(__file__).parent / "scenarios"
SYSID_DOUBLETS = SCENARIOS / "sysid-doublets.toml"
"""60 s of doublets on every axis and the collective around a 10 m hover."""

_NAN3 = (math.nan, math.nan, math.nan)


class _Recorder:
    """Wraps the flight controller's ``handle_sensor`` to keep one row per cycle."""

    def __init__(self) -> None:
        self.rows: list[tuple] = []
        self.truth: list[tuple] = []

    def built(self, plant, fc) -> None:
        handle = fc.handle_sensor
        n = plant.n_rotors
        packer = struct.Struct(f"<{n}f")

        def recording(msg):
            out = handle(msg)
            self._row(plant, fc, msg, packer.unpack(packer.pack(*out.commands)), out.armed)
            return out

        fc.handle_sensor = recording

    def _row(self, plant, fc, msg, commands, armed) -> None:
        att, alt, pos = fc.attitude, fc.altitude, fc.position
        attitude = (att.roll_rad, att.pitch_rad, att.yaw_rad) if att is not None else _NAN3
        altitude = alt.altitude_m if alt is not None else math.nan
        if pos is not None and pos.valid and alt is not None:
            velocity = (pos.vel_north_m_s, pos.vel_east_m_s, -alt.climb_rate_m_s)
        else:
            velocity = _NAN3
        volts = plant.battery.voltage_v if plant.battery is not None else math.nan
        self.rows.append((msg.time_usec * 1e-6, (msg.xgyro, msg.ygyro, msg.zgyro),
                          (msg.xacc, msg.yacc, msg.zacc), commands, bool(armed),
                          velocity, attitude, altitude, round(volts, 3)))
        s = plant.state
        self.truth.append((*s[10:13], *s[3:6], *plant.rotor_speeds_rad_s,
                           *plant.sensors.imu.gyro_bias_rad_s,
                           *plant.sensors.imu.accel_bias_m_s2))

    def record(self, source: str, airframe: str) -> FlightRecord:
        cols = list(zip(*self.rows))
        truth = np.array(self.truth)
        n = truth.shape[1] - 12
        names = (["true_p_rad_s", "true_q_rad_s", "true_r_rad_s", "true_vn_m_s",
                  "true_ve_m_s", "true_vd_m_s"] + [f"true_w{i}_rad_s" for i in range(n)]
                 + [f"true_gyro_bias_{a}_rad_s" for a in "xyz"]
                 + [f"true_accel_bias_{a}_m_s2" for a in "xyz"])
        return FlightRecord(
            time_s=np.array(cols[0]), gyro_frd_rad_s=np.array(cols[1]),
            accel_frd_m_s2=np.array(cols[2]), motor_commands=np.array(cols[3]),
            armed=np.array(cols[4]), source=source, velocity_ned_m_s=np.array(cols[5]),
            attitude_rad=np.array(cols[6]), altitude_m=np.array(cols[7]),
            battery_v=np.array(cols[8]), airframe=airframe,
            truth={name: truth[:, k] for k, name in enumerate(names)})


class ModeLog:
    """An ``observe`` hook: the flight controller's status texts, in order, and per
    cycle (mode, SYSTEMID active, estimated roll [rad], estimated pitch [rad])."""

    def __init__(self) -> None:
        self.texts: list[str] = []
        self.cycles: list[tuple] = []
        self._status = None

    def __call__(self, plant, fc, sample) -> None:
        status = fc.status
        if status is not self._status:
            self._status = status
            self.texts.extend(text for _, text in status.events)
        att = fc.attitude
        self.cycles.append((status.mode, fc.sysid.active, att.roll_rad, att.pitch_rad))


def record_flight(scenario: str | Path = SYSID_DOUBLETS, cfg: RunConfig | None = None,
                  tlog: Path | None = None, observe: ModeLog | None = None) -> FlightRecord:
    """Fly ``scenario`` in process and return its record (from the warm-up on); with
    ``tlog``, the flight controller's own tlog recorder writes there too (RAW_IMU and
    SERVO_OUTPUT_RAW at 50 Hz of sensor time, as ``quad-fc --tlog`` writes them)."""
    return _record_run(scenario, cfg or RunConfig(), tlog, observe)[0]


def _record_run(scenario: str | Path, cfg: RunConfig, tlog: Path | None,
                observe: ModeLog | None) -> tuple[FlightRecord, RunResult]:
    rec = _Recorder()
    with _TlogHook(tlog) as hook:
        def built(plant, fc) -> None:
            rec.built(plant, fc)
            hook.built(plant, fc)

        result = run_scenario(str(scenario), cfg, built=built, observe=observe)
    return rec.record(f"in-process {Path(str(scenario)).stem}", cfg.airframe or "report"), result


def airframe_toml(airframe) -> str:
    """TOML text that :func:`simulator.airframe.load_airframe` reads back as
    ``airframe``."""
    lines = [f'name = "{airframe.name}"']
    for f in dataclasses.fields(airframe):
        value = getattr(airframe, f.name)
        if f.name in ("name", "rotors", "battery"):
            continue
        if f.name == "inertia_kg_m2":
            value = "[" + ", ".join("[" + ", ".join(repr(float(v)) for v in row) + "]"
                                    for row in value) + "]"
        elif isinstance(value, tuple):
            value = "[" + ", ".join(repr(float(v)) for v in value) + "]"
        elif isinstance(value, bool):
            value = "true" if value else "false"
        else:
            value = repr(value)
        lines.append(f"{f.name} = {value}")
    for rotor in airframe.rotors:
        lines += ["[[rotors]]", "position_frd_m = [" + ", ".join(
            repr(float(v)) for v in rotor.position_frd_m) + "]", f"spin = {rotor.spin}"]
    if airframe.battery is not None:
        lines.append("[battery]")
        lines += [f"{f.name} = {getattr(airframe.battery, f.name)!r}"
                  for f in dataclasses.fields(airframe.battery)]
    return "\n".join(lines) + "\n"


def unseen_airframe(base: str = "report", mass_scale: float = 1.4,
                    inertia_scale: float = 1.5, motor_scale: float = 1.6) -> Airframe:
    """A preset made heavier, with more inertia and a slower motor (the issue's custom
    airframe the flight controller is not told about)."""
    preset = PRESETS[base]
    return preset.scaled(mass_scale, inertia_scale).with_changes(
        name=f"{base}-unseen",
        motor_time_constant_s=preset.motor_time_constant_s * motor_scale)


def unseen_run_config(folder: Path, airframe: Airframe, told: str = "report",
                      **kw) -> RunConfig:
    """A run of ``airframe`` (written to ``folder``) whose flight controller is told the
    preset ``told``'s vehicle file."""
    path = folder / f"{airframe.name}.toml"
    path.write_text(airframe_toml(airframe), encoding="utf-8")
    believed = vehicle_config_for(PRESETS[told])
    overrides = {name: getattr(believed, name) for name in (
        "mass_kg", "max_thrust_per_rotor_n", "inertia_diag_kg_m2", "motor_time_constant_s",
        "drag_1_s", "thrust_model_factor", "yaw_moment_per_thrust_m")}
    return RunConfig(airframe=str(path), vehicle_overrides=overrides, **kw)


class _TlogHook:
    """A ``built`` hook that puts the flight controller's tlog recorder on a GCS link
    whose wall clock advances 4 ms a cycle (the link sends nowhere); closes the log on
    leaving the ``with``. Without a path it does nothing."""

    def __init__(self, path: Path | None) -> None:
        self.path = path
        self.recorder = None

    def built(self, plant, fc) -> None:
        if self.path is None:
            return
        from firmware_py.gcs_link import GcsLink
        from firmware_py.tlog_recorder import TlogRecorder

        wall = [1000.0]
        link = GcsLink(fc, clock=lambda: wall[0], send=lambda data, address: None)
        recorder = self.recorder = TlogRecorder(self.path, link,
                                                wall_clock=lambda: 1.7e9 + wall[0])
        handle = fc.handle_sensor

        def recording(msg):
            out = handle(msg)
            wall[0] += 0.004
            link.after_cycle()
            recorder.after_cycle(msg.time_usec)
            return out

        fc.handle_sensor = recording

    def __enter__(self) -> _TlogHook:
        return self

    def __exit__(self, *exc) -> None:
        if self.recorder is not None:
            self.recorder.close()


CASES = ("report", "report-plus", "quad250", "iris", "report-unseen")
"""Every preset and the unseen airframe (the report preset changed, its flight
controller told the preset's vehicle file): the issue's identification cases."""
FLOORS = {"mass": 0.02, "thrust": 0.03, "inertia": 0.10, "tau": 0.15, "drag": 0.20,
          "validation": 1.5}
"""The issue's accuracy floors (relative) and the validation's RMS over noise floor."""


@dataclasses.dataclass(frozen=True)
class Flown:
    """One flight of :func:`flown`."""

    record: FlightRecord
    truth: Airframe
    base: Airframe
    tlog: Path | None
    """The flight controller's own tlog (None unless asked for)."""
    columns: dict[str, np.ndarray]
    """The runner's logged columns."""
    modes: ModeLog


_FLOWN: dict[tuple[str, str, str], Flown] = {}


def flown(case: str, folder: str, scenario: str | Path = SYSID_DOUBLETS, *,
          tlog: bool = False) -> Flown:
    """``scenario`` flown on one of :data:`CASES` (the unseen airframe's file written to
    ``folder``), once per test process: the runs are deterministic, and the tests derive
    from the record with ``dataclasses.replace`` and never change it. With ``tlog``, the
    flight controller's own tlog of the same flight is written too (a flight flown
    without it is flown again, once, with it)."""
    key = (case, folder, str(scenario))
    flight = _FLOWN.get(key)
    if flight is None or (tlog and flight.tlog is None):
        flight = _FLOWN[key] = _fly_case(case, folder, str(scenario), tlog)
    return flight


def fly_case(case: str, folder: str, scenario: str | Path = SYSID_DOUBLETS, *,
             tlog: bool = False) -> tuple[FlightRecord, Airframe, Airframe]:
    """(record, true airframe, base airframe) of :func:`flown`'s flight."""
    flight = flown(case, folder, scenario, tlog=tlog)
    return flight.record, flight.truth, flight.base


def _fly_case(case: str, folder: str, scenario: str, tlog: bool) -> Flown:
    path = Path(folder) / f"{case}-{Path(scenario).stem}.tlog" if tlog else None
    if case.endswith("-unseen"):
        told = case.removesuffix("-unseen")
        base, truth = PRESETS[told], unseen_airframe(told)
        cfg = unseen_run_config(Path(folder), truth, told=told)
    else:
        base = truth = PRESETS[case]
        cfg = RunConfig(airframe=case)
    modes = ModeLog()
    record, result = _record_run(scenario, cfg, path, modes)
    return Flown(record, truth, base, path, result.columns, modes)


def rel_error(value: float, truth: float) -> float:
    """``|value / truth - 1|``."""
    return abs(value / truth - 1.0)


def identify_with_thrust(record: FlightRecord, truth: Airframe, base: Airframe):
    """The identification of ``record`` with the true rotor thrust as the reference."""
    from quadsitl.identify.estimate import identify
    from quadsitl.identify.record import Reference

    t_max = truth.thrust_coeff_n_s2 * truth.rotor_speed_max_rad_s**2
    return identify(record, Reference(vehicle_config_for(base), max_thrust_per_rotor_n=t_max),
                    base_airframe=base)
