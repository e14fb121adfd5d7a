"""The files an identification writes: the airframe, the vehicle file, the parameters.

- :data:`AIRFRAME_FILE`: the identified airframe in :mod:`simulator.airframe`'s TOML
  layout (every field, with its unit; ``quadsitl fly --airframe FILE`` flies it).
- :data:`VEHICLE_FILE`: the flight controller's vehicle file for it
  (:class:`firmware_py.config.VehicleConfig`'s TOML; ``quad-fc --vehicle FILE``): mass,
  rotor thrust, THR_MDL_FAC, inertia, motor time constant, drag. The flight controller
  takes these from its vehicle file, not from parameters.
- :data:`PARAM_FILE`: ``NAME VALUE`` lines that ``quad-gcs param load FILE`` loads: the
  flight-controller parameters that follow from the identified vehicle
  (:func:`identified_params`: ``COM_HOVER_THR``, the hover thrust).

Only a result that passed its validation gets these files (:func:`write_model_files`);
:func:`remove_model_files` takes an earlier run's out of the folder when a new fit fails,
so that the folder never holds a model its report does not vouch for.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

from simulator.airframe import Airframe

__all__ = ["AIRFRAME_FILE", "MODEL_FILES", "PARAM_FILE", "VEHICLE_FILE", "airframe_toml",
           "identified_params", "param_file_text", "remove_model_files",
           "write_model_files"]

AIRFRAME_FILE = "airframe.toml"
VEHICLE_FILE = "vehicle.toml"
PARAM_FILE = "identified.param"
MODEL_FILES = (AIRFRAME_FILE, VEHICLE_FILE, PARAM_FILE)
"""The files written only from a validated fit."""


def airframe_toml(airframe: Airframe, header: Iterable[str] = ()) -> str:
    """TOML text of ``airframe`` that :func:`simulator.airframe.load_airframe` reads
    back to an equal airframe (floats as ``repr``; each field's unit as a comment).

    ``header`` lines are written first, as comments."""
    lines = [f"# {line}" if line else "#" for line in header]
    tables: list[str] = []
    for f in dataclasses.fields(airframe):
        value = getattr(airframe, f.name)
        if f.name == "rotors":
            for rotor in value:
                tables += ["", "[[rotors]]", *_table_lines(rotor)]
        elif dataclasses.is_dataclass(value):
            tables += ["", f"[{f.name}]", *_table_lines(value)]
        elif value is not None:
            lines.append(_key_line(f, value))
    return "\n".join(lines + tables) + "\n"


def _table_lines(obj: Any) -> list[str]:
    return [_key_line(f, getattr(obj, f.name)) for f in dataclasses.fields(obj)]


def _key_line(f: dataclasses.Field, value: Any) -> str:
    unit = f.metadata.get("unit", "")
    doc = f.metadata.get("doc", "")
    comment = f"  # {doc} [{unit}]" if unit and unit != "1" else (f"  # {doc}" if doc else "")
    return f"{f.name} = {_toml_value(value)}{comment}"


def _toml_value(value: Any) -> str:
    if isinstance(value, np.generic):  # a numpy scalar a computed field may hold
        value = value.item()
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            raise ValueError(f"airframe: a value TOML cannot carry: {value!r}")
        return repr(value)
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, (tuple, list)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    raise ValueError(f"airframe: cannot write {type(value).__name__} {value!r} as TOML")


def identified_params(vehicle: Any) -> dict[str, float]:
    """Flight-controller parameters that follow from an identified vehicle file.

    ``COM_HOVER_THR``: the collective thrust that carries the weight, as a fraction of
    full thrust, ``m g / (n T_max)`` (what the commander's landing detector compares
    the thrust with)."""
    n = len(vehicle.rotors)
    hover = vehicle.mass_kg * vehicle.gravity_m_s2 / (n * vehicle.max_thrust_per_rotor_n)
    return {"COM_HOVER_THR": min(max(hover, 0.0), 1.0)}


def param_file_text(params: dict[str, float], header: Iterable[str] = ()) -> str:
    """A parameter file ``quad-gcs param load`` reads (``NAME VALUE``, ``#`` comments)."""
    from gcs.commands import format_param_file

    lines = [f"# {line}" if line else "#" for line in header]
    return "\n".join(lines) + ("\n" if lines else "") + format_param_file(params.items())


def write_model_files(out_dir: Path, airframe: Airframe, vehicle: Any,
                      header: Iterable[str] = ()) -> list[Path]:
    """Write :data:`MODEL_FILES` into ``out_dir`` (created); return their paths."""
    out_dir.mkdir(parents=True, exist_ok=True)
    header = list(header)
    paths = [out_dir / name for name in MODEL_FILES]
    paths[0].write_text(airframe_toml(airframe, header))
    paths[1].write_text("\n".join(f"# {h}" if h else "#" for h in header)
                        + ("\n" if header else "") + vehicle.to_toml())
    paths[2].write_text(param_file_text(identified_params(vehicle), header))
    return paths


def remove_model_files(out_dir: Path) -> list[Path]:
    """Remove :data:`MODEL_FILES` an earlier run left in ``out_dir``; return them."""
    removed = []
    for name in MODEL_FILES:
        path = out_dir / name
        if path.is_file():
            path.unlink()
            removed.append(path)
    return removed
