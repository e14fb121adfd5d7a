"""The plant's fault commands: fault injection now, or on simulated time.

:class:`FaultCommands` is part of :class:`simulator.hil_server.HilServer`, which answers
every COMMAND_LONG addressed to the plant (system 1, component 200, or 0 for any) with a
COMMAND_ACK addressed to its sender (COMMAND_LONGs for anyone else are ignored) and
gives the two fault commands to this part:

Faults (MAV_CMD_INJECT_FAILURE, COMMAND_LONG 420, as PX4's ``failure`` command)
    From the locked flight controller only (`simulator.hil_peer`): param1 FAILURE_UNIT,
    param2 FAILURE_TYPE, param3 instance (param4..7 as `quadbase.fault_wire`) are
    mapped with `quadbase.fault_wire.fault_from_mavlink` and applied to the plant
    at once; the COMMAND_ACK says ACCEPTED, or UNSUPPORTED / DENIED with the reason in a
    STATUSTEXT. This project's extension, MAV_CMD_USER_1 (31010,
    `quadbase.fault_wire.FAULT_EXTENSION_CMD`), carries what 420 cannot say (a
    gust, clearing faults) and is answered the same way; any other command number,
    31000 included, is UNSUPPORTED. Faults can also be scheduled
    on simulated time (``quad-sim --fault``).
"""

from __future__ import annotations

import logging
from typing import TYPE_CHECKING, Any

from pymavlink.dialects.v20 import common as mavlink

from quadbase.fault_wire import Unsupported, fault_from_extension, fault_from_mavlink
from quadbase.faults import Fault, describe

from .hil_config import ServerStats

if TYPE_CHECKING:
    from .hil_sampler import MavOutbox
    from .plant import Plant

__all__ = ["FaultCommands"]

log = logging.getLogger("quad-sim")


class FaultCommands:
    """Faults from the flight controller's commands, or scheduled on simulated time.

    It owns the schedule (soonest first) and the id of the latest chunked STATUSTEXT.

    Parameters
    ----------
    plant : Plant
        Where the faults go.
    counters : ServerStats
        ``faults_injected``, ``faults_refused``.
    outbox : MavOutbox
        For the STATUSTEXT that says what was done (or why not).
    """

    def __init__(self, plant: Plant, counters: ServerStats, outbox: MavOutbox) -> None:
        self._plant = plant
        self._stats = counters
        self._out = outbox
        self._scheduled: list[tuple[float, Fault]] = []  # (sim time [s], fault)
        self._text_id = 0  # STATUSTEXT id of the latest chunked text

    @property
    def pending(self) -> bool:
        """Scheduled faults wait for their time."""
        return bool(self._scheduled)

    def inject_failure(self, m: Any) -> int:
        """MAV_CMD_INJECT_FAILURE (COMMAND_LONG ``m``) from the flight controller: the
        MAV_RESULT; what was done (or why not) also goes back as a STATUSTEXT."""
        faults = fault_from_mavlink(m.param1, m.param2, m.param3, self._plant.n_rotors,
                                    (m.param4, m.param5, m.param6, m.param7))
        if isinstance(faults, Unsupported):
            return self._refuse(mavlink.MAV_RESULT_UNSUPPORTED, faults.reason,
                                "MAV_CMD_INJECT_FAILURE")
        try:
            texts = [self.inject_fault(f) for f in faults]
        except ValueError as exc:  # the plant cannot apply it (e.g. no battery model)
            return self._refuse(mavlink.MAV_RESULT_DENIED, str(exc), "MAV_CMD_INJECT_FAILURE")
        self._statustext(mavlink.MAV_SEVERITY_INFO, "Fault injected: " + "; ".join(texts))
        return mavlink.MAV_RESULT_ACCEPTED

    def fault_extension(self, m: Any) -> int:
        """This project's fault command, MAV_CMD_USER_1 (a gust, clearing faults: what
        MAV_CMD_INJECT_FAILURE cannot say; ``quadbase.fault_wire``): the MAV_RESULT."""
        try:
            fault = fault_from_extension((m.param1, m.param2, m.param3, m.param4, m.param5,
                                          m.param6, m.param7))
            text = self.inject_fault(fault)
        except ValueError as exc:
            return self._refuse(mavlink.MAV_RESULT_UNSUPPORTED, str(exc),
                                "MAV_CMD_USER_1 (fault extension)")
        self._statustext(mavlink.MAV_SEVERITY_INFO, "Fault injected: " + text)
        return mavlink.MAV_RESULT_ACCEPTED

    def inject_fault(self, fault: Fault | dict[str, Any]) -> str:
        """Put ``fault`` (`quadbase.faults`, or its dict form) in force now; its
        description. ValueError (nothing changed) if the plant cannot apply it."""
        text = self._plant.inject_fault(fault)
        self._stats.faults_injected += 1
        log.info("fault at sim time %.3f s: %s", self._plant.time_s, text)
        return text

    def schedule_fault(self, at_s: float, fault: Fault) -> None:
        """Inject ``fault`` when simulated time reaches ``at_s`` [s] (checked now)."""
        self._plant.faults.check(fault)
        self._scheduled.append((float(at_s), fault))
        self._scheduled.sort(key=lambda item: item[0])

    def apply_due(self) -> None:
        """Inject the scheduled faults whose time has come (a refused one is logged)."""
        plant = self._plant
        while self._scheduled and self._scheduled[0][0] <= plant.time_s + 1e-9:
            _, fault = self._scheduled.pop(0)
            try:
                self.inject_fault(fault)
            except ValueError as exc:
                self._stats.faults_refused += 1
                log.warning("scheduled fault %s not applied: %s", describe(fault), exc)

    def _refuse(self, result: int, reason: str, command: str) -> int:
        self._stats.faults_refused += 1
        log.warning("%s refused: %s", command, reason)
        self._statustext(mavlink.MAV_SEVERITY_WARNING, "Fault refused: " + reason)
        return result

    def _statustext(self, severity: int, text: str) -> None:
        """STATUSTEXT to the flight controller; a text over 50 bytes goes in chunks of
        50 with one non-zero ``id`` and ``chunk_seq`` 0, 1, ... (MAVLink 2's rule; the
        last chunk is shorter than 50 bytes, or empty)."""
        data = text.encode("utf-8", "replace")
        out = self._out
        if len(data) <= 50:
            out.send_message(mavlink.MAVLink_statustext_message(severity, data))
            return
        self._text_id = self._text_id % 0xFFFF + 1
        chunks = [data[i:i + 50] for i in range(0, len(data), 50)]
        if len(chunks[-1]) == 50:
            chunks.append(b"")
        for k, chunk in enumerate(chunks):
            out.send_message(mavlink.MAVLink_statustext_message(severity, chunk,
                                                                self._text_id, k))
