"""The flight controller's factory: its control cycle built from what a user configures.

:func:`build_flight_controller` is the one place that turns a vehicle configuration, a
gain set and the site's magnetic declination into a
:class:`~firmware_py.loop.FlightController` (sensor intake, estimator, controllers,
mixer, commander, failure detector and the loop's stick shaping). The flight-controller
process, the in-process runner, the benchmarks and the tests build theirs with it, so a
flight controller flies the same wherever it is built. Its MAVLink parameter table is
generated from the result (:meth:`firmware_py.params.ParamTable.from_flight_controller`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from .commander import CommanderParams
from .config import VehicleConfig
from .control import GainSet
from .estimation import AttitudeFilterParams, EstimatorParams
from .failure_detector import FailureDetectorParams
from .intake import IntakeParams
from .laws import LawKind
from .loop import FlightController, LoopParams

__all__ = ["build_flight_controller"]


def build_flight_controller(
    vehicle: VehicleConfig,
    gains: str | GainSet = "default",
    *,
    mag_declination_deg: float = 0.0,
    intake: IntakeParams | None = None,
    commander: CommanderParams | None = None,
    loop: LoopParams | None = None,
    detector: FailureDetectorParams | None = None,
    law: str | LawKind = LawKind.PID,
    law_settings: Mapping[LawKind, Any] | None = None,
) -> FlightController:
    """A flight controller for ``vehicle``, configured as a user configures a real one.

    Parameters
    ----------
    vehicle : VehicleConfig
        What the flight controller believes about its vehicle (mass, rotors, thrust,
        inertia).
    gains : str or GainSet
        "default", "report" or a custom :class:`~firmware_py.control.GainSet`.
    mag_declination_deg : float
        Magnetic declination at the site [deg, east positive]: the angle from true to
        magnetic north that the attitude filter takes off the magnetometer's heading (as
        PX4 takes it from its magnetic model for the position).
    intake, commander, loop, detector : optional
        The other blocks' parameters (default: their defaults).
    law : str or LawKind
        The control law that flies ("pid" with ``gains``, "lqr", "lqg", "mpc", "smc").
    law_settings : mapping LawKind -> that law's params dataclass, optional
        Parameters of the laws other than their defaults (e.g. ``LMPC_DEADLINE``).

    Returns
    -------
    FlightController
        Reset, before its first cycle.

    Raises
    ------
    ValueError
        A non-finite declination (or a bad parameter of a block), an unknown law, or a
        law that cannot be designed for ``vehicle`` (:class:`~firmware_py.laws.
        LawDesignError`).
    """
    declination_rad = math.radians(mag_declination_deg)
    estimator = EstimatorParams(attitude=AttitudeFilterParams(
        mag_declination_rad=declination_rad))
    return FlightController(vehicle, gains, intake=intake, estimator=estimator,
                            commander=commander, loop=loop, detector=detector, law=law,
                            law_settings=law_settings)
