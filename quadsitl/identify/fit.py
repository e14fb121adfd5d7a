"""The fit behind :func:`quadsitl.identify.estimate.identify` (work in progress)."""

from __future__ import annotations

from simulator.airframe import Airframe

from .record import FlightRecord, IdentificationError, Reference


def run_identification(record: FlightRecord, reference: Reference, *,
                       base_airframe: Airframe, holdout: float = 0.25):
    raise IdentificationError("identification is not implemented yet")
