"""Fly a scenario through the three-process stack in lockstep, deterministically.

``quadsitl`` (this process) starts the plant (``python -m simulator``) and the flight
controller (``python -m firmware_py``) on free 127.0.0.1 ports and only waits:

- the flight controller flies the scenario on board, on HIL_SENSOR time, with the same
  :class:`firmware_py.scenario_driver.ScenarioDriver` as the in-process runner (warm-up,
  take-off for a hovering start, set-points and events), logs truth (the plant's
  HIL_STATE_QUATERNION, which it requests as PX4 does), estimate, set-points and ESC
  commands to a full-precision CSV, records its GCS-link traffic to a ``.tlog`` and exits
  after the scenario's last sample;
- the plant runs lockstep with ``--duration`` set to exactly the procedure's length
  (:func:`firmware_py.scenario_driver.procedure_samples` samples), so it stops on the same
  sample and sends none that the flight controller would not handle: in the counters of
  the two processes, samples sent == handled == answered. It is also the bound on the
  simulated time; the wall time is bounded by ``timeout_s``.

Why the result equals the in-process run: the plant steps the same physics with the same
seeds, every sample is handled exactly once, in order, and the scenario is applied at the
same sample times; nothing in the control path reads the wall clock. The in-process runner
rounds the sensor fields and ESC commands to float32 as the wire does
(``RunConfig.wire_precision``), so estimate, set-points and ESC commands are bit-identical.
The logged truth differs only by HIL_STATE_QUATERNION's resolution (1 cm, 1 mm, 1 cm/s,
float32 attitude); ``RunConfig(truth="hil")`` logs the in-process truth through the same
message and then the whole time series is identical.
"""

from __future__ import annotations

import json
import signal
import subprocess
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from firmware_py.onboard_scenario import read_log_csv
from firmware_py.scenario_driver import procedure_samples
from quadbase.recording import FLUSH_INTERVAL_S
from quadbase.scenario import Scenario, load_scenario, shipped_scenarios
from simulator.environment import WindParams

from .param_files import write_fc_param_file
from .runner import RunConfig, RunResult, RunStoppedError, config_for_scenario, interrupt_name
from .stack import Stack, StackConfig, free_udp_port

__all__ = ["StackRun", "run_scenario_stack", "stack_config_for"]

FC_LOG = "fc_log.csv"
FC_PARAMS = "fc_params.params"
"""The flight controller's ``--params`` file in the stack's work folder (a run with
``RunConfig.params_file`` or ``params``)."""
SIM_STATS = "sim_stats.json"
FC_STATS = "fc_stats.json"
STACK_LOG = "stack.log"
_EXIT_GRACE_S = 3.0  # one process done, the other still running: how long to wait for it
_NAMES = {"sim": "plant", "fc": "flight controller"}


@dataclass
class StackRun:
    """A finished stack run: the result (as the in-process runner's) and the counters.

    Attributes
    ----------
    result : RunResult
        Columns from the FC's log; ``sim_time_s``/``wall_time_s`` of the scenario part,
        as the FC measured them.
    samples : dict
        ``{"sent", "handled", "answered"}``: HIL_SENSOR samples the plant sent, the FC
        handled and answered with HIL_ACTUATOR_CONTROLS.
    sim_stats, fc_stats : dict
        The two processes' ``--stats`` files.
    work_dir : Path
        Where the FC's CSV, the stats and the processes' log (``stack.log``) are.
    """

    result: RunResult
    samples: dict
    sim_stats: dict
    fc_stats: dict
    work_dir: Path
    exit_codes: dict = field(default_factory=dict)

    @property
    def realtime_factor(self) -> float | None:
        """Simulated over wall time of the whole run (warm-up included), from the plant."""
        return self.sim_stats.get("realtime_factor")


def _scenario_arg(scenario: Scenario | str) -> str:
    """What the FC process's ``--scenario`` gets: a shipped name or an absolute path."""
    key = scenario if isinstance(scenario, str) else scenario.source
    stem = key[:-5] if key.endswith(".toml") else key
    if "/" not in key and "\\" not in key and stem in shipped_scenarios():
        return stem
    if Path(key).is_file():
        return str(Path(key).resolve())
    raise ValueError(f"scenario: {key!r} is neither a shipped scenario nor a file; the "
                     "stack's flight controller reads scenarios by name or path")


def _check_supported(cfg: RunConfig) -> None:
    unsupported = []
    if cfg.time_offset_us:
        unsupported.append("time_offset_us")
    if cfg.vehicle_overrides:
        unsupported.append("vehicle_overrides")
    if cfg.plant_mass_scale != 1.0 or cfg.plant_inertia_scale != 1.0:
        unsupported.append("plant_mass_scale/plant_inertia_scale")
    for name in ("motor_efficiency", "thrust_scale", "noise_scale"):
        if getattr(cfg, name) != 1.0:
            unsupported.append(name)
    w = cfg.wind
    if w is not None and w != WindParams(mean_wind_ned_m_s=w.mean_wind_ned_m_s,
                                         turbulence=w.turbulence):
        unsupported.append("wind (only mean_wind_ned_m_s and a named turbulence level)")
    if unsupported:
        raise ValueError(f"RunConfig: not supported through the stack: {unsupported}; "
                         "fly in process for these")


def stack_config_for(scenario: Scenario, cfg: RunConfig, work_dir: Path,
                     tlog: Path | None = None, scenario_arg: str | None = None
                     ) -> tuple[StackConfig, float]:
    """The stack's configuration for one scenario run, and its simulated length [s]
    (the plant's wind: ``cfg.wind``, else the scenario's)."""
    cfg = config_for_scenario(cfg, scenario)
    _check_supported(cfg)
    if scenario_arg is None:
        scenario_arg = _scenario_arg(scenario)
    period_s = 1.0 / cfg.control_rate_hz
    duration_s = procedure_samples(scenario, cfg.procedure, period_s) * period_s
    sim_args = ["--rate", repr(cfg.control_rate_hz), "--physics-rate",
                repr(cfg.physics_rate_hz), "--duration", repr(duration_s),
                "--stats-every", repr(FLUSH_INTERVAL_S)]
    if cfg.noise_free:
        sim_args.append("--noise-free")
    if cfg.ground_effect:
        sim_args.append("--ground-effect")
    if cfg.aerodynamics:
        sim_args.append("--aero")
    if cfg.gps_realistic or scenario.gps_realistic:
        sim_args.append("--gps-realistic")
    if cfg.wind is not None and cfg.wind.enabled:
        sim_args += ["--wind", ",".join(repr(float(v)) for v in cfg.wind.mean_wind_ned_m_s),
                     "--turbulence", cfg.wind.turbulence]
    fc_args = ["--scenario", scenario_arg, "--warmup", repr(cfg.warmup_s),
               "--hover-settle", repr(cfg.hover_settle_s), "--log-csv",
               str(work_dir / FC_LOG), "--log-every", str(cfg.log_every)]
    if scenario.log_sensors:
        fc_args.append("--log-sensors")
    values = cfg.parameter_values()
    if values:  # loaded by the flight controller at start, as quad-fc --params does
        write_fc_param_file(work_dir / FC_PARAMS, values)
        fc_args += ["--params", str(work_dir / FC_PARAMS)]
    stack_cfg = StackConfig(
        airframe=cfg.airframe or scenario.airframe or "report", gains=cfg.gains,
        controller=cfg.controller, realtime=False, seed=cfg.seed, sim_port=free_udp_port(),
        gcs_bind_port=free_udp_port(), gcs_port=free_udp_port(),
        api_bind_port=free_udp_port(), api_port=free_udp_port(),
        tlog=tlog, stats_dir=work_dir, sim_args=sim_args, fc_args=fc_args)
    return stack_cfg, duration_s


def _how(code: int | None) -> str:
    """``"was killed (SIGKILL)"`` or ``"exited with status 1"`` for an exit code."""
    if code is not None and code < 0:
        try:
            return f"was killed ({signal.Signals(-code).name})"
        except ValueError:
            return f"was killed (signal {-code})"
    return f"exited with status {code}"


def _wait(stack: Stack, timeout_s: float) -> str | None:
    """None when both processes exited within ``timeout_s``; else why not, as soon as
    that is known: a process that exits with a failure (a crash) is noticed within 20 ms;
    one that exits cleanly gets the other :data:`_EXIT_GRACE_S` to follow."""
    end = time.monotonic() + timeout_s
    one_done_at = None
    while time.monotonic() < end:
        alive = stack.alive()
        if not any(alive.values()):
            return None
        for name, p in stack.procs.items():
            if not alive[name] and p.returncode != 0:
                return f"the {_NAMES[name]} process {_how(p.returncode)}"
        if not all(alive.values()):
            one_done_at = one_done_at or time.monotonic()
            if time.monotonic() - one_done_at > _EXIT_GRACE_S:
                done = next(n for n, up in alive.items() if not up)
                return (f"the {_NAMES[done]} process finished but the other did not within "
                        f"{_EXIT_GRACE_S:g} s")
        time.sleep(0.02)
    return f"the stack did not finish within {timeout_s:g} s"


def _tail(path: Path, lines: int = 15) -> str:
    try:
        return "\n".join(path.read_text(errors="replace").splitlines()[-lines:])
    except OSError:
        return "(no log)"


def run_scenario_stack(scenario: Scenario | str, cfg: RunConfig | None = None,
                       work_dir: Path | str = "stack-run", *, tlog: Path | None = None,
                       timeout_s: float | None = None) -> StackRun:
    """Fly ``scenario`` through the plant and flight-controller processes in lockstep.

    Parameters
    ----------
    scenario : Scenario or str
        A scenario loaded from a file, or a shipped name or a path.
    cfg : RunConfig
        As for the in-process runner (a few robustness options are not supported here:
        ValueError).
    work_dir : Path
        Gets the FC's CSV, both processes' stats and their log (``stack.log``).
    tlog : Path or None
        Record all GCS-link MAVLink traffic there.
    timeout_s : float or None
        Wall-clock bound of the whole run [s] (default 30 s + the simulated time, i.e.
        at least real-time speed).

    Raises
    ------
    quadsitl.runner.RunStoppedError
        Interrupted (SIGINT, SIGTERM: a KeyboardInterrupt here), a process failed or
        died, or the run did not finish in time. Both processes are stopped first (the
        flight controller's SIGINT makes it write its log and stats); the error carries
        what was flown so far (the FC's CSV, streamed, so even a killed FC leaves its
        rows up to the last flush) and its message ends with the processes' last log
        lines.
    """
    cfg = cfg or RunConfig()
    scenario_obj = load_scenario(scenario) if isinstance(scenario, str) else scenario
    work_dir = Path(work_dir)
    work_dir.mkdir(parents=True, exist_ok=True)
    for name in (FC_LOG, SIM_STATS, FC_STATS, FC_PARAMS):
        (work_dir / name).unlink(missing_ok=True)
    if tlog is not None:
        Path(tlog).unlink(missing_ok=True)  # the FC appends
    stack_cfg, duration_s = stack_config_for(scenario_obj, cfg, work_dir, tlog,
                                             scenario_arg=_scenario_arg(scenario))
    timeout_s = 30.0 + duration_s if timeout_s is None else float(timeout_s)
    log_path = work_dir / STACK_LOG
    stack = Stack(stack_cfg)
    why, interrupted = None, None
    started = time.monotonic()
    with log_path.open("w") as log_fh:
        try:
            stack.start(stdout=subprocess.DEVNULL, stderr=log_fh)
            why = _wait(stack, timeout_s)
        except KeyboardInterrupt as exc:  # SIGINT, or SIGTERM through the CLI's handler
            interrupted = interrupt_name(exc)
            why = f"interrupted ({interrupted})"
        finally:
            try:
                codes = stack.stop()  # we stop them: their exit codes say how, not why
            except KeyboardInterrupt as exc:  # it came while they stopped; they are stopped
                codes = {name: p.returncode for name, p in stack.procs.items()}
                interrupted = interrupted or interrupt_name(exc)
                why = why or f"interrupted ({interrupted})"
    if why is None and (codes.get("fc") != 0 or codes.get("sim") != 0):
        why = f"stack processes failed (exit codes {codes})"
    if why is not None:
        stopped = _stopped(scenario_obj, work_dir, codes, time.monotonic() - started)
        tail = "" if interrupted else f"; last lines of {log_path}:\n{_tail(log_path)}"
        raise RunStoppedError(why, interrupted=interrupted, partial=stopped[0],
                              extra=stopped[1], details=tail)
    try:
        return _collect(scenario_obj, work_dir, codes)
    except RuntimeError as exc:
        partial, extra = _stopped(scenario_obj, work_dir, codes, time.monotonic() - started)
        raise RunStoppedError(str(exc), partial=partial, extra=extra) from None


def _read_json(path: Path) -> dict:
    """A stats file, or {} if it is missing or cut short (its writer was killed)."""
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return {}
    return data if isinstance(data, dict) else {}


def _stopped(scenario: Scenario, work_dir: Path, codes: dict, wall_s: float
             ) -> tuple[RunResult | None, dict]:
    """What a stopped run leaves: the rows of the FC's CSV (None if no scenario row was
    written) and the counters both processes wrote, for ``metrics.json``.

    The FC's own timing and events are used when its stats file was written (it was
    stopped, not killed); else the simulated time is that of the last row and the wall
    time is the whole run's as measured here (``timing`` says which).
    """
    sim, fc = _read_json(work_dir / SIM_STATS), _read_json(work_dir / FC_STATS)
    onboard = fc.get("onboard") or {}
    extra: dict[str, Any] = {
        "exit_codes": codes,
        "samples": {"sent": sim.get("samples_sent"), "handled": fc.get("sensor_handled"),
                    "answered": fc.get("actuator_sent")},
        "stack": {k: sim.get(k) for k in ("mode", "sim_time_s", "wall_time_s",
                                          "realtime_factor", "late_samples")}}
    try:
        columns = read_log_csv(work_dir / FC_LOG)
    except (OSError, ValueError):
        return None, extra
    t = columns.get("time_s", np.empty(0))
    if len(t) < 2:
        return None, extra
    if onboard.get("sim_time_s") is not None:
        sim_time_s, wall_time_s = onboard["sim_time_s"], onboard["wall_time_s"]
        extra["timing"] = "scenario, as the flight controller measured it"
    else:
        sim_time_s, wall_time_s = float(t[-1] + (t[1] - t[0])), wall_s
        extra["timing"] = ("simulated: the last row; wall: the whole run, measured by "
                           "quadsitl (the flight controller's figures were lost with it)")
    result = RunResult(
        columns, scenario, sim_time_s, wall_time_s, onboard.get("cycles"),
        [(e["t_s"], e["event"]) for e in onboard.get("events", [])],
        warmup_sim_s=onboard.get("warmup_sim_s", 0.0),
        warmup_wall_s=onboard.get("warmup_wall_s", 0.0))
    return result, extra


def _collect(scenario: Scenario, work_dir: Path, codes: dict) -> StackRun:
    sim = json.loads((work_dir / SIM_STATS).read_text())
    fc = json.loads((work_dir / FC_STATS).read_text())
    onboard = fc.get("onboard") or {}
    if not onboard.get("finished") or onboard.get("error"):
        raise RuntimeError(f"the flight controller did not finish the scenario: "
                           f"{onboard.get('error') or onboard.get('phase')}")
    columns = read_log_csv(work_dir / FC_LOG)
    result = RunResult(
        columns, scenario, onboard["sim_time_s"], onboard["wall_time_s"], onboard["cycles"],
        [(e["t_s"], e["event"]) for e in onboard["events"]],
        warmup_sim_s=onboard["warmup_sim_s"], warmup_wall_s=onboard["warmup_wall_s"])
    samples = {"sent": sim["samples_sent"], "handled": fc["sensor_handled"],
               "answered": fc["actuator_sent"]}
    return StackRun(result, samples, sim, fc, work_dir, codes)
