"""Parameter fields that carry their unit and meaning next to their declaration.

Every parameter dataclass of the project (airframe, sensors, environment, faults, the
flight controller's gains and limits) declares its fields with :func:`param`; the
MAVLink parameter table (:mod:`firmware_py.params`) and the documentation read the
metadata (``unit``, ``doc`` and, where given, ``min`` and ``max``).
"""

from __future__ import annotations

import math
from dataclasses import MISSING, field, fields
from typing import Any

__all__ = ["REQUIRED", "check_ranges", "param"]

REQUIRED: Any = MISSING
"""``default`` of a field that has none (the caller must give it)."""


def param(default: Any, unit: str, doc: str, *, lo: float | None = None,
          hi: float | None = None, **kw: Any) -> Any:
    """A dataclass field with its unit and meaning in its metadata.

    Parameters
    ----------
    default : object
        The default value, or :data:`REQUIRED`.
    unit : str
        The unit ("1" for a ratio, "" for none).
    doc : str
        What the field means.
    lo, hi : float, optional
        Its valid range (metadata ``min`` and ``max``), where the dataclass checks it.
    **kw
        Passed to :func:`dataclasses.field` (e.g. ``default_factory``).
    """
    metadata: dict[str, Any] = {"unit": unit, "doc": doc}
    if lo is not None:
        metadata["min"] = lo
    if hi is not None:
        metadata["max"] = hi
    if default is not MISSING:
        kw["default"] = default
    return field(metadata=metadata, **kw)


def check_ranges(params: Any, whole: tuple[str, ...] = ()) -> None:
    """Raise ValueError naming the first field of the dataclass ``params`` that is not a
    finite number within its metadata's [min, max]; the fields named in ``whole`` must
    also be whole numbers and are stored as ``int`` (a frozen dataclass included).
    Call it from ``__post_init__``."""
    for f in fields(params):
        v = getattr(params, f.name)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise ValueError(f"{f.name}: must be a finite number, got {v!r}")
        lo, hi = f.metadata["min"], f.metadata["max"]
        if not lo <= v <= hi:
            raise ValueError(f"{f.name}: {v!r} {f.metadata['unit']} outside [{lo:g}, {hi:g}]")
        if f.name in whole:
            if v != int(v):
                raise ValueError(f"{f.name}: must be a whole number, got {v!r}")
            object.__setattr__(params, f.name, int(v))
