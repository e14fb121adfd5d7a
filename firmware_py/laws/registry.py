"""The laws this build has: how to build each, and each law's parameter dataclass.

A law module (``firmware_py/laws/<name>.py``) gives a parameter dataclass and a class
built as ``Law(vehicle, params)``; listing it here makes it selectable (``CTRL_LAW``,
``--controller``) and puts its parameters in the MAVLink table under its prefix.
"""

from __future__ import annotations

from . import LawKind
from .selector import LawFactory
from .smc import SmcLaw, SmcParams

__all__ = ["LAW_FACTORIES", "LAW_PARAMS", "law_factories"]

LAW_FACTORIES: dict[LawKind, LawFactory] = {
    LawKind.SMC: SmcLaw,
}
"""LawKind -> ``factory(vehicle, params or None)``."""

LAW_PARAMS: dict[LawKind, tuple[str, type, str]] = {
    LawKind.SMC: ("smc", SmcParams, "SMC"),
}
"""LawKind -> (parameter block key, params dataclass, parameter-name prefix)."""


def law_factories() -> dict[LawKind, LawFactory]:
    """A copy of :data:`LAW_FACTORIES` (a flight controller's own)."""
    return dict(LAW_FACTORIES)

