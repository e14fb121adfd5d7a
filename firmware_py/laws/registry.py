"""The laws this build has: how to build each, and each law's parameter dataclass.

A law module (``firmware_py/laws/<name>.py``) gives a parameter dataclass and a class
built as ``Law(vehicle, params)``; listing it here makes it selectable (``CTRL_LAW``,
``--controller``) and puts its parameters in the MAVLink table under its prefix.
"""

from __future__ import annotations

import functools

from . import LawKind
from .lqg import LqgLaw, LqgParams
from .lqr import LqrLaw, LqrParams
from .mpc import MpcLaw, MpcParams
from .selector import LawFactory
from .smc import SmcLaw, SmcParams

__all__ = ["LAW_FACTORIES", "LAW_PARAMS", "law_factories"]

LAW_FACTORIES: dict[LawKind, LawFactory] = {
    LawKind.LQR: LqrLaw,
    LawKind.LQG: LqgLaw,
    LawKind.MPC: MpcLaw,
    LawKind.SMC: SmcLaw,
}
"""LawKind -> ``factory(vehicle, params or None)``."""

LAW_PARAMS: dict[LawKind, tuple[str, type, str]] = {
    LawKind.LQR: ("lqr", LqrParams, "LQR"),
    LawKind.LQG: ("lqg", LqgParams, "LQG"),
    LawKind.MPC: ("mpc", MpcParams, "LMPC"),
    LawKind.SMC: ("smc", SmcParams, "SMC"),
}
"""LawKind -> (parameter block key, params dataclass, parameter-name prefix)."""


def law_factories(declination_rad: float = 0.0,
                  rate_hz: float = 250.0) -> dict[LawKind, LawFactory]:
    """A flight controller's own copy of :data:`LAW_FACTORIES`, with what the laws that
    read raw sensors need to know: the site's magnetic declination [rad] (LQG's heading)
    and the nominal sensor rate [Hz] its Kalman filter is designed for."""
    factories = dict(LAW_FACTORIES)
    factories[LawKind.LQG] = functools.partial(
        LqgLaw, declination_rad=declination_rad, rate_hz=rate_hz)
    return factories

