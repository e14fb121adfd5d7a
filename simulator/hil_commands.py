"""The plant's answers to commands: fault injection and the ground-truth stream.

:class:`CommandsMixin` is part of :class:`simulator.hil_server.HilServer`. Every
COMMAND_LONG addressed to the plant (system 1, component 200, or 0 for any) gets a
COMMAND_ACK addressed to its sender; COMMAND_LONGs for anyone else are ignored.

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

Ground truth
    HIL_STATE_QUATERNION goes out only after the FC asks for message 115 with
    MAV_CMD_SET_MESSAGE_INTERVAL (PX4 asks for 5000 us; 0: every sample, -1: off) or
    once with MAV_CMD_REQUEST_MESSAGE. Either command for another message id is
    answered DENIED; any other command UNSUPPORTED.
"""

from __future__ import annotations

import logging
import math
from typing import TYPE_CHECKING, Any

from pymavlink.dialects.v20 import common as mavlink

from quadbase.fault_wire import Unsupported, fault_from_extension, fault_from_mavlink
from quadbase.faults import Fault, describe
from quadbase.mav_commands import FAULT_EXTENSION_CMD, MAV_CMD_INJECT_FAILURE

from .hil_codec import COMPONENT_ID, GROUND_TRUTH_ID, SYSTEM_ID
from .hil_config import ServerStats

if TYPE_CHECKING:
    from .plant import Plant

__all__ = ["CommandsMixin"]

log = logging.getLogger("quad-sim")


class CommandsMixin:
    """COMMAND_LONG from the flight controller; faults now or on simulated time."""

    # Set by HilServer.__init__.
    plant: Plant
    stats: ServerStats
    mav: Any  # pymavlink MAVLink object (encoders, the outbox)
    period_us: float
    _gt_interval_us: float | None
    _gt_next_us: float
    _scheduled: list[tuple[float, Fault]]  # (sim time [s], fault), soonest first
    _text_id: int  # STATUSTEXT id of the latest chunked text

    if TYPE_CHECKING:  # provided by SamplerMixin
        def _sample_time_us(self) -> int: ...
        def _send_ground_truth(self, t_us: int) -> None: ...

    def _command(self, m: Any) -> None:
        if m.target_system not in (0, SYSTEM_ID) or m.target_component not in (0, COMPONENT_ID):
            self.stats.ignored_messages += 1
            return
        result = mavlink.MAV_RESULT_UNSUPPORTED
        if m.command == MAV_CMD_INJECT_FAILURE:
            result = self._inject_failure(m)
        elif m.command == FAULT_EXTENSION_CMD:
            result = self._fault_extension(m)
        elif m.command == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL:
            result = self._set_interval(m.param1, m.param2)
        elif m.command == mavlink.MAV_CMD_REQUEST_MESSAGE:
            result = mavlink.MAV_RESULT_DENIED
            if m.param1 == GROUND_TRUTH_ID:
                self._send_ground_truth(self._sample_time_us())
                result = mavlink.MAV_RESULT_ACCEPTED
        self.mav.send(self.mav.command_ack_encode(
            m.command, result, 0, 0, m.get_srcSystem(), m.get_srcComponent()))
        self.stats.acks_sent += 1

    def _inject_failure(self, m: Any) -> int:
        """MAV_CMD_INJECT_FAILURE from the flight controller: the MAV_RESULT; what was
        done (or why not) also goes back as a STATUSTEXT."""
        faults = fault_from_mavlink(m.param1, m.param2, m.param3, self.plant.n_rotors,
                                    (m.param4, m.param5, m.param6, m.param7))
        if isinstance(faults, Unsupported):
            return self._refuse_failure(mavlink.MAV_RESULT_UNSUPPORTED, faults.reason,
                                        "MAV_CMD_INJECT_FAILURE")
        try:
            texts = [self.inject_fault(f) for f in faults]
        except ValueError as exc:  # the plant cannot apply it (e.g. no battery model)
            return self._refuse_failure(mavlink.MAV_RESULT_DENIED, str(exc),
                                        "MAV_CMD_INJECT_FAILURE")
        self._statustext(mavlink.MAV_SEVERITY_INFO, "Fault injected: " + "; ".join(texts))
        return mavlink.MAV_RESULT_ACCEPTED

    def _fault_extension(self, m: Any) -> int:
        """This project's fault command, MAV_CMD_USER_1 (a gust, clearing faults: what
        MAV_CMD_INJECT_FAILURE cannot say; ``quadbase.fault_wire``)."""
        try:
            fault = fault_from_extension((m.param1, m.param2, m.param3, m.param4, m.param5,
                                          m.param6, m.param7))
            text = self.inject_fault(fault)
        except ValueError as exc:
            return self._refuse_failure(mavlink.MAV_RESULT_UNSUPPORTED, str(exc),
                                        "MAV_CMD_USER_1 (fault extension)")
        self._statustext(mavlink.MAV_SEVERITY_INFO, "Fault injected: " + text)
        return mavlink.MAV_RESULT_ACCEPTED

    def _refuse_failure(self, result: int, reason: str, command: str) -> int:
        self.stats.faults_refused += 1
        log.warning("%s refused: %s", command, reason)
        self._statustext(mavlink.MAV_SEVERITY_WARNING, "Fault refused: " + reason)
        return result

    def _statustext(self, severity: int, text: str) -> None:
        """STATUSTEXT to the flight controller; a text over 50 bytes goes in chunks of
        50 with one non-zero ``id`` and ``chunk_seq`` 0, 1, ... (MAVLink 2's rule; the
        last chunk is shorter than 50 bytes, or empty)."""
        data = text.encode("utf-8", "replace")
        if len(data) <= 50:
            self.mav.send(self.mav.statustext_encode(severity, data))
            return
        self._text_id = self._text_id % 0xFFFF + 1
        chunks = [data[i:i + 50] for i in range(0, len(data), 50)]
        if len(chunks[-1]) == 50:
            chunks.append(b"")
        for k, chunk in enumerate(chunks):
            self.mav.send(self.mav.statustext_encode(severity, chunk, self._text_id, k))

    def inject_fault(self, fault: Fault | dict[str, Any]) -> str:
        """Put ``fault`` (`quadbase.faults`, or its dict form) in force now; its
        description. ValueError (nothing changed) if the plant cannot apply it."""
        text = self.plant.inject_fault(fault)
        self.stats.faults_injected += 1
        log.info("fault at sim time %.3f s: %s", self.plant.time_s, text)
        return text

    def schedule_fault(self, at_s: float, fault: Fault) -> None:
        """Inject ``fault`` when simulated time reaches ``at_s`` [s] (checked now)."""
        self.plant.faults.check(fault)
        self._scheduled.append((float(at_s), fault))
        self._scheduled.sort(key=lambda item: item[0])

    def _due_faults(self) -> None:
        while self._scheduled and self._scheduled[0][0] <= self.plant.time_s + 1e-9:
            _, fault = self._scheduled.pop(0)
            try:
                self.inject_fault(fault)
            except ValueError as exc:
                self.stats.faults_refused += 1
                log.warning("scheduled fault %s not applied: %s", describe(fault), exc)

    def _set_interval(self, message_id: float, interval_us: float) -> int:
        """MAV_CMD_SET_MESSAGE_INTERVAL: only HIL_STATE_QUATERNION (115) can be set."""
        if message_id != GROUND_TRUTH_ID or not math.isfinite(interval_us):
            return mavlink.MAV_RESULT_DENIED
        if interval_us < 0:
            self._gt_interval_us = None
            log.info("ground truth (HIL_STATE_QUATERNION) off")
        else:
            self._gt_interval_us = interval_us if interval_us > 0 else self.period_us
            self._gt_next_us = self._sample_time_us()
            log.info("ground truth (HIL_STATE_QUATERNION) every %.0f us of sim time",
                     self._gt_interval_us)
        return mavlink.MAV_RESULT_ACCEPTED
