"""Parameter fields that carry their unit and meaning next to their declaration.

Every parameter dataclass of the project (airframe, sensors, environment, faults, the
flight controller's gains and limits) declares its fields with :func:`param`; the
MAVLink parameter table (:mod:`firmware_py.params`) and the documentation read the
metadata (``unit``, ``doc`` and, where given, ``min`` and ``max``).
"""

from __future__ import annotations

from dataclasses import MISSING, field
from typing import Any

__all__ = ["REQUIRED", "param"]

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
