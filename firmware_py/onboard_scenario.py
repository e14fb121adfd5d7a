"""The flight-controller process's onboard scenario and flight log (``--scenario``,
``--log-csv``): a shell around :class:`firmware_py.scenario_driver.ScenarioDriver` and
:class:`firmware_py.flight_log.FlightLog`.

Why on board: in lockstep the only clock is HIL_SENSOR's ``time_usec``. A ground station
sending set-points over the GCS link would apply them at whatever sample happens to be
in flight when its datagram arrives, so two runs would differ. Run in the FC process,
the scenario is applied just before the cycle of the sample whose time it is due at,
exactly as the in-process runner applies it: the same flight, sample for sample.

The scenario file is read with `quadbase.scenario` (its format lives there, once); the
driver itself only reads the scenario's attributes.

Faults: a scenario's ``fault`` events belong to the plant, so they cross the HIL link as
COMMAND_LONGs (through the process's ``forward(command, params7, on_result)``), sent
before the actuator reply of the sample they are due at. The simulator parses its
datagrams in order, so in lockstep it applies the fault after that sample was taken and
before the reply lets it step: the same plant time as the in-process runner, which
injects the fault between the controller's cycle and the plant's step. Most faults are
MAV_CMD_INJECT_FAILURE (420, `quadbase.fault_wire`); a wind gust and clearing
"all" faults (or the gust) have no MAVLink failure unit and go as this project's
extension, MAV_CMD_USER_1 (31010, ``quadbase.mav_commands.FAULT_EXTENSION_CMD``).
The line for the run's log is the fault's description, as in process; a COMMAND_ACK
other than ACCEPTED is logged and added to the run's events as ``fault: refused by the
simulator``.

Ground truth: with ``--log-csv`` the process asks the simulator for HIL_STATE_QUATERNION
(MAV_CMD_SET_MESSAGE_INTERVAL for id 115, interval 0 = at the simulator's default rate,
which for ours is every sample; as PX4 asks for it) with every HIL-link heartbeat until
the first one arrives. The simulator sends it before the HIL_SENSOR of the same sample,
so each logged row pairs a sample with the truth at its time; a row whose latest truth
has another time is counted (``ground_truth.mismatched``). The truth's lat/lon/alt are
turned into NED around ``home`` (the simulator's home point, PX4's by default).

CSV: header of names, then one row per logged sample with every value at full float64
precision (``%.17g``, lossless). The time column is scenario time [s] (sample time since
the first sample without a scenario). The header is written at start; the loop only
keeps rows in memory (cheap) and they are formatted and appended in batches, at most
:data:`~quadbase.recording.FLUSH_INTERVAL_S` (0.5 s of wall time) apart and when the
process stops (SIGINT, SIGTERM, the scenario's end). A killed process leaves a CSV of
whole rows up to at most that interval before it died (:func:`read_log_csv` drops a
torn last row, should a write have been cut).
"""

from __future__ import annotations

import logging
import os
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from quadbase.fault_wire import fault_command
from quadbase.recording import FLUSH_INTERVAL_S, RecordFile

from .flight_log import FlightLog
from .scenario_driver import Phase, ProcedureParams, ScenarioDriver

__all__ = ["GROUND_TRUTH_ID", "OnboardScenario", "read_log_csv",
           "write_log_csv"]

log = logging.getLogger("quad-fc")

GROUND_TRUTH_ID = 115  # HIL_STATE_QUATERNION
def write_log_csv(path: Path, columns: dict[str, np.ndarray]) -> None:
    """Columns as CSV at full precision, written to a temporary file then renamed."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    names = list(columns)
    table = np.column_stack([columns[n] for n in names]) if names else np.empty((0, 0))
    with tmp.open("w", newline="") as fh:
        fh.write(",".join(names) + "\n")
        if table.size:
            np.savetxt(fh, table, fmt="%.17g", delimiter=",")
    os.replace(tmp, path)


def read_log_csv(path: Path) -> dict[str, np.ndarray]:
    """The columns of a CSV written by :func:`write_log_csv` or streamed by
    :class:`OnboardScenario` (bit-exact); a last row without its newline (a writer killed
    in the middle of it) is left out.

    Raises
    ------
    ValueError
        The file has no complete header line.
    """
    with Path(path).open() as fh:
        header = fh.readline()
        if not header.endswith("\n"):
            raise ValueError(f"{path}: no header line (empty or cut short)")
        names = header.strip().split(",")
        rows = [line for line in fh if line.strip()]
    if rows and not rows[-1].endswith("\n"):
        rows.pop()
    if not rows:
        return {n: np.empty(0) for n in names}
    table = np.loadtxt(rows, delimiter=",", ndmin=2)
    return {n: table[:, k].copy() for k, n in enumerate(names)}


class OnboardScenario:
    """Scenario and log of one FC process.

    Parameters
    ----------
    fc : firmware_py.loop.FlightController
    scenario : ScenarioLike or None
        Fly this scenario (None: only log, from the first sample, until stopped).
    procedure : ProcedureParams or None
    log_csv : Path or None
        Where to stream the time series (None: no log, no ground truth); truncated and
        given its header at once.
    log_every : int
        One row every this many samples.
    home : (float, float, float)
        Latitude, longitude [deg] and altitude AMSL [m] of the simulator's home point.
    forward : callable or None
        ``forward(command, params7, on_result)`` sends a COMMAND_LONG to the simulator
        and later calls ``on_result(mav_result, text)`` once (the process's
        ``SimulatorLink.forward_command``); the scenario's faults go through it. None: fault
        events are logged as not applied.
    clock : callable, optional
        Wall time [s] for the run's timing and the CSV's batches (default
        ``time.perf_counter``).
    sensors : bool
        Log the sensor columns too (`firmware_py.flight_log.SENSOR_COLUMNS`; also on
        for a scenario with ``log_sensors``).
    """

    def __init__(self, fc: Any, scenario: Any = None, procedure: ProcedureParams | None = None,
                 log_csv: Path | None = None, log_every: int = 1,
                 home: tuple[float, float, float] | None = None,
                 forward: Callable[..., None] | None = None,
                 clock: Callable[[], float] | None = None, sensors: bool = False) -> None:
        from quadbase.geo import PX4_HOME, LocalProjection
        from quadbase.hil_messages import state_from_hil_state_quaternion

        self.fc = fc
        self.scenario = scenario
        self._forward = forward
        sink = self._send_fault if forward is not None else None
        self.driver = (ScenarioDriver(scenario, procedure, fault_sink=sink)
                       if scenario is not None else None)
        self.faults: list[dict[str, Any]] = []  # each fault sent and the simulator's answer
        self.log_csv = Path(log_csv) if log_csv is not None else None
        setpoints = scenario is not None and scenario.input == "setpoint"
        navigation = bool(getattr(scenario, "navigation", False))
        self._projection = LocalProjection(*(home or PX4_HOME))
        sensors = sensors or bool(getattr(scenario, "log_sensors", False))
        self.log = (FlightLog(log_every, setpoints=setpoints, navigation=navigation,
                              truth_frame=self._projection, sensors=sensors)
                    if log_csv is not None else None)
        self._decode = state_from_hil_state_quaternion
        self._truth = None  # latest HIL_STATE_QUATERNION
        self.truth_received = 0
        self.truth_mismatched = 0
        self._phase: Phase | None = None
        self._fresh = False
        self._first_us: int | None = None
        self._last_us: int | None = None
        self._wall: dict[str, float] = {}
        self._clock = clock or time.perf_counter
        self.exit_status = 0
        self._csv: RecordFile | None = None
        self._csv_rows = 0  # rows of the log already in the file
        self._csv_format = ""
        self._csv_due_s = 0.0  # clock time of the next batch [s]
        if self.log is not None and self.log_csv is not None:
            self._open_csv(self.log, self.log_csv)

    @classmethod
    def from_args(cls, args: Any, fc: Any,
                  forward: Callable[..., None] | None = None) -> OnboardScenario | None:
        """From the process's options (``--scenario``, ``--log-csv``, ...); None if unused."""
        if args.scenario is None and args.log_csv is None:
            return None
        scenario = None
        if args.scenario is not None:
            from quadbase.scenario import load_scenario

            scenario = load_scenario(args.scenario)
        procedure = ProcedureParams(warmup_s=args.warmup, hover_settle_s=args.hover_settle)
        return cls(fc, scenario, procedure, args.log_csv, args.log_every, args.home,
                   forward=forward, sensors=getattr(args, "log_sensors", False))

    # The streamed CSV -------------------------------------------------------------------
    def _open_csv(self, flight_log: FlightLog, path: Path) -> None:
        names = list(flight_log.columns())
        try:
            self._csv = RecordFile(path, truncate=True)
            self._csv.write((",".join(names) + "\n").encode())
            self._csv.flush()
        except OSError as exc:
            raise ValueError(f"--log-csv {path}: cannot write: {exc.strerror or exc}") from None
        self._csv_format = ",".join(["%.17g"] * len(names)) + "\n"

    def _write_rows(self, now: float) -> None:
        """Append the rows logged since the last batch (formatted as :func:`write_log_csv`
        formats them); the next batch is due :data:`FLUSH_INTERVAL_S` after ``now``."""
        self._csv_due_s = now + FLUSH_INTERVAL_S
        csv, flight_log = self._csv, self.log
        if csv is None or flight_log is None or len(flight_log) == self._csv_rows:
            return
        table = np.column_stack(list(flight_log.columns(self._csv_rows).values()))
        self._csv_rows = len(flight_log)
        fmt = self._csv_format
        try:
            csv.write("".join(fmt % tuple(row) for row in table.tolist()).encode())
            csv.flush()
        except OSError as exc:
            log.error("cannot write %s: %s; the flight log stops here", self.log_csv, exc)
            self._csv, self.exit_status = None, self.exit_status or 1
            try:
                csv.close()  # what it still holds cannot be written either
            except OSError:
                pass

    # Faults ------------------------------------------------------------------------------
    def _send_fault(self, event: Any) -> str:
        """The driver's fault sink: send the event's fault to the simulator now (before
        this sample's actuator reply); its description for the log."""
        from quadbase.faults import describe

        driver, forward = self.driver, self._forward
        assert driver is not None and forward is not None, "the sink needs both"
        fault = event.fault_spec
        command, params = fault_command(fault, len(self.fc.output.commands))
        record: dict[str, Any] = {"t_s": driver.scenario_time_s,
                                  "fault": describe(fault), "command": command,
                                  "result": None, "text": ""}
        self.faults.append(record)
        forward(command, params, lambda result, text: self._fault_answer(record,
                                                                               result, text))
        return record["fault"]

    def _fault_answer(self, record: dict[str, Any], result: int, text: str) -> None:
        """The simulator's COMMAND_ACK for a fault sent by :meth:`_send_fault`."""
        record["result"], record["text"] = int(result), text
        if result == 0:  # MAV_RESULT_ACCEPTED
            return
        names = {1: "TEMPORARILY_REJECTED", 2: "DENIED", 3: "UNSUPPORTED", 4: "FAILED"}
        why = text or names.get(int(result), f"MAV_RESULT {int(result)}")
        log.warning("fault %s refused by the simulator: %s", record["fault"], why)
        if self.driver is not None:
            t = self.driver.scenario_time_s
            self.driver.events.append((record["t_s"] if t is None else t,
                                       f"fault: refused by the simulator: {why}"))

    # Hooks of the process's loop ---------------------------------------------------------
    @property
    def wants_ground_truth(self) -> bool:
        """True while the log needs ground truth and none has come yet."""
        return self.log is not None and self._truth is None

    def on_ground_truth(self, msg: Any) -> None:
        """A HIL_STATE_QUATERNION from the simulator."""
        self._truth = msg
        self.truth_received += 1

    def before_sensor(self, time_us: int) -> None:
        """Before ``fc.handle_sensor`` of the sample at ``time_us``: apply what is due."""
        self._fresh = self._last_us is None or time_us > self._last_us
        if not self._fresh:
            return  # a resent sample: already handled
        now = self._clock()
        if now >= self._csv_due_s:
            self._write_rows(now)
        if self._first_us is None:
            self._first_us = time_us
            self._wall["first"] = now
        self._last_us = time_us
        if self.driver is not None:
            self._phase = self.driver.before_sample(self.fc, time_us)
            if self._phase is Phase.SCENARIO and "scenario" not in self._wall:
                self._wall["scenario"] = now
                log.info("scenario %s starts at sensor time %.3f s", self.scenario.name,
                         time_us / 1e6)

    def after_sensor(self, time_us: int, sample: Any = None) -> bool:
        """After the cycle (and its reply) for the sample at ``time_us`` (``sample``:
        that HIL_SENSOR, for the sensor columns); True: stop now."""
        if not self._fresh:
            return False
        d, flight_log = self.driver, self.log
        if flight_log is not None:
            if d is None:
                assert self._first_us is not None, "set by before_sensor"
                self._add_row(flight_log, (time_us - self._first_us) / 1e6, time_us, None,
                              sample)
            elif self._phase is Phase.SCENARIO:
                assert d.scenario_time_s is not None, "set by the driver in SCENARIO"
                self._add_row(flight_log, d.scenario_time_s, time_us, d.setpoint, sample)
        if d is None or not d.finished:
            return False
        self._wall["end"] = self._clock()
        if d.error:
            log.error("scenario %s: %s", self.scenario.name, d.error)
            self.exit_status = 1
        else:
            log.info("scenario %s done at sensor time %.3f s", self.scenario.name,
                     time_us / 1e6)
        return True

    def _add_row(self, flight_log: FlightLog, t_s: float, time_us: int,
                 sp: dict[str, float] | None, sample: Any = None) -> None:
        truth = self._truth
        if truth is None:
            state = None
            self.truth_mismatched += 1
        else:
            if truth.time_usec != time_us:
                self.truth_mismatched += 1
            state = self._decode(truth, self._projection)
        flight_log.add(t_s, state, self.fc, sp, sample)

    # Exit ------------------------------------------------------------------------------
    def summary(self) -> dict:
        """The run's bookkeeping for the process's ``--stats`` file."""
        d, wall = self.driver, self._wall
        out: dict[str, Any] = {
            "log_csv": str(self.log_csv) if self.log_csv is not None else None,
            "rows": len(self.log) if self.log is not None else 0,
            "ground_truth": {"received": self.truth_received,
                             "mismatched": self.truth_mismatched},
            "cycles": self.fc.cycles,
            "faults": self.faults,
        }
        if d is None:
            return out
        end = wall.get("end", self._clock())
        start = wall.get("scenario")
        out.update(
            name=self.scenario.name, phase=d.phase.value, finished=d.finished, error=d.error,
            events=[{"t_s": t, "event": text} for t, text in d.events],
            first_us=d.first_us, start_us=d.start_us, period_us=d.period_us,
            sim_time_s=d.scenario_elapsed_s,
            wall_time_s=end - start if start is not None else 0.0,
            warmup_sim_s=((d.start_us - d.first_us) / 1e6
                          if d.start_us is not None and d.first_us is not None else 0.0),
            warmup_wall_s=(start - wall["first"]) if start is not None else 0.0,
        )
        return out

    def close(self) -> None:
        """Append the CSV's last rows and close it (what was logged so far, if stopped
        early; idempotent)."""
        csv = self._csv
        if csv is None:
            return
        self._write_rows(self._clock())
        self._csv = None
        try:
            csv.close()
        except OSError as exc:
            log.error("cannot write %s: %s", self.log_csv, exc)
            self.exit_status = self.exit_status or 1
