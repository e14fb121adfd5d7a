"""``quadsitl identify LOG``: read a log, check it, identify the airframe, write the files.

Exit codes: :data:`EXIT_OK` (the fit passed its validation; the model files are
written), :data:`EXIT_BAD_LOG` (the log cannot be used or fitted: the message says what
is missing and how to record it; nothing is written), :data:`EXIT_USAGE` (a bad option:
no scale reference, an unknown airframe, an unreadable vehicle file, an output folder
that cannot be written),
:data:`EXIT_NOT_VALIDATED` (the fit failed its held-out validation: the report is
written, saying why, and no airframe, vehicle or parameter file).

Which vehicle: the base airframe (what a log cannot fix: rotor top speed and inertia,
propeller radius, battery) is ``--airframe`` (a preset name or an airframe TOML), by
default the airframe the log records (a run folder's ``metrics.json``). The flight
controller's vehicle file the log was flown with (geometry, spins, d/b, idle command)
is ``--vehicle FILE``, by default what ``quadsitl`` tells the flight controller for
that airframe (`quadsitl.vehicles.vehicle_config_for`).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from .record import FlightRecord, Reference

__all__ = ["EXIT_BAD_LOG", "EXIT_NOT_VALIDATED", "EXIT_OK", "EXIT_USAGE", "add_parser",
           "default_out_dir", "run"]

EXIT_OK, EXIT_BAD_LOG, EXIT_USAGE, EXIT_NOT_VALIDATED = 0, 1, 2, 3

HOLDOUT_RANGE = (0.05, 0.5)
"""Allowed ``--holdout`` fractions (the estimator's range)."""


class UsageError(Exception):
    """A bad option value (exit :data:`EXIT_USAGE`)."""


def _holdout(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    lo, hi = HOLDOUT_RANGE
    if not lo <= value <= hi:
        raise argparse.ArgumentTypeError(f"must be in [{lo:g}, {hi:g}], got {value:g}")
    return value


def _positive(text: str) -> float:
    from quadbase.process_args import positive

    return positive(text)


def add_parser(sub: Any) -> argparse.ArgumentParser:
    """Add ``identify`` to ``quadsitl``'s subcommands."""
    p = sub.add_parser(
        "identify", help="identify the airframe from a flight log and write an airframe "
        "file, a vehicle file, parameters and a report",
        description="Estimate mass, rotor thrust, THR_MDL_FAC, inertia, motor time "
        "constant, drag and IMU biases from a flight log, validate them on its held-out "
        "end, and write the airframe (quadsitl fly --airframe), the flight controller's "
        "vehicle file (quad-fc --vehicle), a parameter file (quad-gcs param load) and a "
        "report.",
        epilog=f"exit status: {EXIT_OK} validated, {EXIT_BAD_LOG} the log cannot be used, "
        f"{EXIT_USAGE} bad option, {EXIT_NOT_VALIDATED} the fit failed its validation "
        "(report only)")
    p.add_argument("log", metavar="LOG", help="a run folder (quadsitl fly --out DIR), a "
                   "quad-fc --log-csv file or a .tlog")
    scale = p.add_mutually_exclusive_group(required=True)
    scale.add_argument("--mass-kg", type=_positive, default=None, metavar="M",
                       help="the weighed take-off mass [kg] (the scale: the rotor thrust "
                            "is estimated)")
    scale.add_argument("--rotor-thrust-n", type=_positive, default=None, metavar="T",
                       help="one rotor's thrust at full command [N] (a thrust stand, a "
                            "datasheet; the mass is estimated)")
    p.add_argument("--airframe", default=None, metavar="NAME_OR_TOML",
                   help="base airframe, a preset or an airframe TOML (default: the one "
                        "the log records)")
    p.add_argument("--vehicle", type=Path, default=None, metavar="FILE",
                   help="the flight controller's vehicle file the log was flown with "
                        "(default: the airframe's, as quadsitl fly tells it)")
    p.add_argument("--out", type=Path, default=None, metavar="DIR",
                   help="output folder (default: LOG/identification for a run folder, "
                        "else LOG's name with -identification)")
    p.add_argument("--pwm-range", type=_positive, nargs=2, default=None,
                   metavar=("MIN_US", "MAX_US"),
                   help="a .tlog's PWM of motor command 0 and 1 [us] (MOT_PWM_MIN, "
                        "MOT_PWM_MAX; default 1000 2000)")
    p.add_argument("--holdout", type=_holdout, default=0.25, metavar="F",
                   help="fraction of the log, at its end, held out for the validation "
                        "(default 0.25)")
    p.set_defaults(func=run)
    return p


def _tlog_options(args: argparse.Namespace) -> dict[str, float]:
    """What ``--pwm-range`` tells the tlog reader (refused for another kind of log)."""
    if args.pwm_range is None:
        return {}
    lo, hi = args.pwm_range
    if Path(args.log).suffix.lower() != ".tlog":
        raise UsageError("--pwm-range: only for a .tlog (a CSV holds commands in [0, 1])")
    if not lo < hi:
        raise UsageError(f"--pwm-range: MIN_US must be below MAX_US, got {lo:g} {hi:g}")
    return {"pwm_min_us": lo, "pwm_max_us": hi}


def default_out_dir(log: Path) -> Path:
    """Where the outputs go without ``--out``."""
    if log.is_dir():
        return log / "identification"
    return log.with_name(log.stem + "-identification")


def _estimator() -> Callable[..., Any]:
    """The estimator's ``identify`` (:mod:`.estimate`), imported when a fit is due."""
    import importlib

    return importlib.import_module(f"{__package__}.estimate").identify


def run(args: argparse.Namespace) -> int:
    """``quadsitl identify``: its exit status (module docstring)."""
    from .checks import check_record
    from .readers import read_log
    from .record import IdentificationError

    try:
        record = read_log(args.log, **_tlog_options(args))
        airframe, vehicle = _vehicle(args, record)
        reference = _reference(args, vehicle)
        checked = check_record(record, reference)
        ident = _estimator()(checked.record, reference, base_airframe=airframe,
                             holdout=args.holdout)
    except UsageError as exc:
        print(f"quadsitl identify: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except IdentificationError as exc:
        print(f"quadsitl identify: error: {exc}", file=sys.stderr)
        print("nothing written", file=sys.stderr)
        return EXIT_BAD_LOG
    out = args.out if args.out is not None else default_out_dir(Path(args.log))
    try:
        return _write(ident, record, out, _reference_text(reference), checked.notes)
    except OSError as exc:
        print(f"quadsitl identify: error: cannot write to {out}: {exc.strerror or exc}",
              file=sys.stderr)
        return EXIT_USAGE


def _vehicle(args: argparse.Namespace, record: FlightRecord) -> tuple[Any, Any]:
    """The base airframe and the flight controller's vehicle file (module docstring)."""
    from firmware_py.config import VehicleConfig
    from simulator.airframe import get_airframe

    from ..vehicles import vehicle_config_for

    name = args.airframe or record.airframe
    if name is None:
        raise UsageError(f"{record.source}: the log does not say which airframe flew it: "
                         "give --airframe NAME_OR_TOML (a preset or an airframe file)")
    try:
        airframe = get_airframe(name)
    except ValueError as exc:
        how = "" if args.airframe else " (the airframe the log records; give --airframe)"
        raise UsageError(f"{exc}{how}") from None
    if args.vehicle is None:
        return airframe, vehicle_config_for(airframe)
    try:
        return airframe, VehicleConfig.from_toml(Path(args.vehicle).read_text())
    except OSError as exc:
        raise UsageError(f"--vehicle {args.vehicle}: {exc.strerror or exc}") from None
    except ValueError as exc:  # tomllib.TOMLDecodeError is a ValueError
        raise UsageError(f"--vehicle {args.vehicle}: {exc}") from None


def _reference(args: argparse.Namespace, vehicle: Any) -> Reference:
    from .record import Reference

    try:
        return Reference(vehicle, mass_kg=args.mass_kg,
                         max_thrust_per_rotor_n=args.rotor_thrust_n)
    except ValueError as exc:
        raise UsageError(str(exc)) from None


def _reference_text(ref: Reference) -> str:
    scale = (f"the weighed mass, {ref.mass_kg:g} kg (--mass-kg)" if ref.mass_kg is not None
             else f"the rotor thrust at full command, {ref.max_thrust_per_rotor_n:g} N "
                  "(--rotor-thrust-n)")
    return f"{scale}; d/b = {ref.yaw_moment_per_thrust_m:.4g} m from the vehicle file"


def _truth(record: FlightRecord) -> dict[str, float] | None:
    """The true values of a simulated log whose own record names its airframe."""
    if not record.truth or record.airframe is None:
        return None
    from simulator.airframe import get_airframe

    from .report import truth_values

    try:
        airframe = get_airframe(record.airframe)
    except ValueError:
        return None
    return truth_values(airframe, record.truth, record.gyro_frd_rad_s)


def _write(ident: Any, record: FlightRecord, out: Path, reference_text: str,
           notes: tuple[str, ...]) -> int:
    """Write the files (the model files only for a validated fit), print the table."""
    from .outputs import remove_model_files, write_model_files
    from .report import summary, write_report

    val = ident.validation
    header = [f"Identified by `quadsitl identify` from {record.source}",
              f"scale: {reference_text}",
              f"validation: {val.message}" if val.message else "validation: passed"]
    removed: list[Path] = []
    if ident.passed:
        name = f"{ident.base_airframe.name}-identified"
        written = write_model_files(out, ident.airframe(name), ident.vehicle(), header)
    else:
        written, removed = [], remove_model_files(out)
    notes = notes + tuple(f"removed {p.name}, written by an earlier run (this fit failed "
                          "its validation)" for p in removed)
    truth = _truth(record)
    files = write_report(ident, out, source=record.source, reference_text=reference_text,
                         truth=truth, notes=notes, written=written)
    print(summary(ident, truth))
    for note in notes:
        print(f"note: {note}")
    print("written: " + ", ".join(str(p) for p in [*written, *files]))
    if not ident.passed:
        print("quadsitl identify: the fit failed its held-out validation: no airframe, "
              f"vehicle or parameter file written (see {files[-2]})", file=sys.stderr)
        return EXIT_NOT_VALIDATED
    return EXIT_OK
