"""Parameter files a flight is flown with (``quadsitl fly --params``, ``quadsitl autotune``).

Two layouts are read: MAVProxy's and Mission Planner's ``NAME VALUE`` lines (what
``quad-gcs param load`` reads, and what :func:`write_param_file` writes) and
QGroundControl's tab-separated ``sysid compid NAME VALUE type`` (what ``quad-fc
--params`` reads and saves). In process the values are set in the flight controller's
parameter table and pushed into it before the flight (:func:`apply_params`), as a
ground station would set them; through the stack they go to the flight controller as
its ``--params`` file (:func:`write_fc_param_file`).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

from gcs.commands import ParamFileError, parse_param_file

__all__ = ["apply_params", "read_param_file", "write_fc_param_file", "write_param_file"]


def read_param_file(path: str | Path) -> list[tuple[str, float]]:
    """``(NAME, value)`` pairs of a parameter file in either layout.

    Raises
    ------
    ValueError
        The file is missing or a line is malformed (naming the file and line).
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ValueError(f"parameter file {str(path)!r}: {exc.strerror or exc}") from None
    lines = []
    for line in text.splitlines():
        body = line.split("#", 1)[0].split()
        if len(body) == 5 and body[0].isdigit() and body[1].isdigit():
            line = f"{body[2]} {body[3]}"  # QGroundControl's: sysid compid name value type
        lines.append(line)
    try:
        pairs = parse_param_file("\n".join(lines))
    except ParamFileError as exc:
        raise ValueError(f"parameter file {str(path)!r}: {exc}") from None
    if not pairs:
        raise ValueError(f"parameter file {str(path)!r}: no parameters in it")
    return pairs


def apply_params(fc: Any, values: Iterable[tuple[str, float]], where: str = "params") -> None:
    """Set ``values`` in a flight controller's parameter table and push them into it.

    Raises
    ------
    ValueError
        A name the flight controller does not have or a value it refuses (nothing is
        changed then), or a change it refuses to apply.
    """
    from firmware_py.params import ParamTable

    table = ParamTable.from_flight_controller(fc)
    trial = table.copy()
    for name, value in values:
        if name not in trial:
            raise ValueError(f"{where}: unknown parameter {name!r}")
        ok, reason = trial.set(name, value)
        if not ok:
            raise ValueError(f"{where}: {reason}")
    trial.apply_to(fc)
    if trial.refused:
        raise ValueError(f"{where}: {'; '.join(trial.refused)}")


def write_param_file(path: str | Path, values: Sequence[tuple[str, float]],
                     comments: Sequence[str] = ()) -> None:
    """Write ``NAME VALUE`` lines (``quad-gcs param load``, MAVProxy ``param load``),
    after ``comments`` as ``#`` lines; values are written so that they read back
    exactly."""
    lines = [f"# {c}" if c else "#" for c in comments]
    lines += [f"{name} {float(value)!r}" for name, value in values]
    Path(path).write_text("\n".join(lines) + "\n", encoding="utf-8")


def write_fc_param_file(path: str | Path, values: Sequence[tuple[str, float]],
                        sysid: int = 1) -> None:
    """Write ``values`` in the layout ``quad-fc --params`` reads (QGroundControl's,
    with each parameter's MAVLink type)."""
    from firmware_py.params import ParamType, specs

    types = {s.name: s.ptype for s in specs()}
    lines = []
    for name, value in values:
        ptype = types.get(name, ParamType.REAL32)
        text = str(int(value)) if ptype is ParamType.INT32 else repr(float(value))
        lines.append(f"{sysid}\t1\t{name}\t{text}\t{int(ptype)}")
    Path(path).write_text("\n".join(lines) + "\n", encoding="utf-8")
