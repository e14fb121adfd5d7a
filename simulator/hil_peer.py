"""The plant's link to its flight controller: incoming datagrams, the FC lock, silence.

:class:`PeerMixin` is part of :class:`simulator.hil_server.HilServer`.

Lock
    The server waits for the flight controller's first MAVLink datagram (PX4 sends
    HEARTBEAT first) and then locks onto its address: datagrams from any other address
    (strangers) are counted, logged at most every `ServerConfig.stranger_log_s`, and
    dropped unread, so another sender cannot take the link, fly the motors or make them
    time out. A new flight controller (a restarted one on a new port) is accepted once
    the current one has been silent for `ServerConfig.dead_fc_s` (2 s), or at once with
    `ServerConfig.follow_any_fc` (the Gazebo plugin's rule: the latest sender of valid
    MAVLink).

Robustness
    Every datagram is parsed on its own (a truncated frame never joins the next one);
    malformed datagrams (bad prefix or CRC, truncated) and unknown message ids are
    counted and dropped, and neither counts as the FC talking. A datagram that is
    exactly one HIL_ACTUATOR_CONTROLS takes the hand decoder (`simulator.hil_codec`),
    anything else pymavlink's parser.

Test aid: packet loss
    `ServerConfig.drop_rate` drops that fraction of the incoming HIL_ACTUATOR_CONTROLS
    (and of the outgoing sensor datagrams, `HilServer._send_sensor`) at random, seeded,
    as a lossy link would. Meant for real-time mode; in lockstep every lost datagram
    costs a reply timeout.
"""

from __future__ import annotations

import logging
import random
import time
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

from pymavlink.dialects.v20 import common as mavlink

from .hil_codec import ACT_ID, Buffer, decode_actuator_controls
from .hil_config import ServerConfig, ServerStats

if TYPE_CHECKING:
    from .plant import Plant

__all__ = ["Address", "PeerMixin"]

Address = tuple[str, int]  # (host, port) of a UDP peer

log = logging.getLogger("quad-sim")


class PeerMixin:
    """Datagrams from the flight controller: who may talk, what they hold."""

    # Set by HilServer.__init__.
    plant: Plant
    cfg: ServerConfig
    stats: ServerStats
    rx: Any  # pymavlink MAVLink parser of incoming datagrams
    _peer: Address | None  # the flight controller, once it spoke
    _last_rx: float  # when it last sent valid MAVLink [s, perf_counter]
    _fc_silent: bool
    _answered: bool  # the newest sample has had its reply
    _done: bool
    _drop: random.Random | None  # the drop_rate test aid's generator
    _stranger_log_at: float
    _strangers_logged: int  # stranger_datagrams at the last log line

    if TYPE_CHECKING:  # provided by SchedulerMixin and CommandsMixin
        def _actuators(self, time_usec: int, flags: int, controls: Sequence[float],
                       mode: int, t_rx: float) -> None: ...
        def _resend(self, now: float, next_in_s: float) -> None: ...
        def _command(self, m: Any) -> None: ...

    def _datagram(self, data: Buffer, addr: Address) -> None:
        t_rx = time.perf_counter()
        st = self.stats
        st.datagrams_received += 1
        if addr != self._peer and self._is_stranger(addr, t_rx):
            return
        if self.cfg.fast_codec:
            act = decode_actuator_controls(data)
            if act is not None:
                st.decode_s += time.perf_counter() - t_rx
                if self._lose_actuators():
                    return
                if addr != self._peer or self._fc_silent:
                    self._from_fc(addr, t_rx, True)
                self._last_rx = t_rx
                self._actuators(*act, t_rx)
                return
        msgs = self._parse(data, addr)
        st.decode_s += time.perf_counter() - t_rx
        if not msgs:
            return
        has_act = any(m.get_msgId() == ACT_ID for m in msgs)
        if has_act and self._lose_actuators():
            msgs = [m for m in msgs if m.get_msgId() != ACT_ID]
            has_act = False
            if not msgs:
                return
        self._from_fc(addr, t_rx, has_act)
        for m in msgs:
            if self._done:
                return
            mid = m.get_msgId()
            if mid == ACT_ID:
                self._actuators(m.time_usec, m.flags, m.controls, m.mode, t_rx)
            elif mid == mavlink.MAVLINK_MSG_ID_COMMAND_LONG:
                self._command(m)
            elif mid != mavlink.MAVLINK_MSG_ID_HEARTBEAT:
                st.ignored_messages += 1

    def _is_stranger(self, addr: Address, t_rx: float) -> bool:
        """True (counted, logged at most every ``stranger_log_s``) if a datagram from
        ``addr`` must be dropped unread: another address than the locked flight
        controller's while that one is alive (it talked within ``dead_fc_s``)."""
        cfg = self.cfg
        if self._peer is None or cfg.follow_any_fc or t_rx - self._last_rx >= cfg.dead_fc_s:
            return False
        st = self.stats
        st.stranger_datagrams += 1
        if t_rx - self._stranger_log_at >= cfg.stranger_log_s:
            n = st.stranger_datagrams - self._strangers_logged
            if self._strangers_logged == 0:
                log.warning("datagram from %s:%d, not the flight controller at %s:%d: "
                            "dropped (strangers are counted, logged at most every %g s)",
                            *addr[:2], *self._peer[:2], cfg.stranger_log_s)
            else:
                log.warning("%d datagrams from strangers dropped in the last %.0f s "
                            "(latest from %s:%d)", n, t_rx - self._stranger_log_at,
                            *addr[:2])
            self._stranger_log_at = t_rx
            self._strangers_logged = st.stranger_datagrams
        return True

    def _lose_actuators(self) -> bool:
        """The ``drop_rate`` test aid: True if this actuator message is lost."""
        if self._drop is not None and self._drop.random() < self.cfg.drop_rate:
            self.stats.dropped_in += 1
            return True
        return False

    def _parse(self, data: Buffer, addr: Address) -> list[Any]:
        """The valid messages of one datagram (pymavlink); bad and unknown ones are counted
        (an unknown message id cannot be checked, so it never counts as the FC talking)."""
        rx, st = self.rx, self.stats
        try:
            msgs = rx.parse_buffer(data) or []
        except Exception as exc:  # a datagram must never stop the loop
            log.debug("unparsable datagram from %s: %s", addr, exc)
            msgs = None
        bad = msgs is None or rx.buf_len() > 0  # an exception, or a truncated frame
        if bad:  # every datagram starts afresh
            rx.buf = bytearray()
            rx.buf_index = 0
            rx.expected_length = mavlink.HEADER_LEN_V1 + 2
        valid: list[Any] = []
        for m in msgs or ():
            if isinstance(m, mavlink.MAVLink_unknown):  # an id not in the dialect: no CRC
                st.unknown_messages += 1
            elif m.get_type() == "BAD_DATA":
                bad = True
            else:
                valid.append(m)
        if bad:
            st.malformed_datagrams += 1
            log.debug("malformed datagram from %s (%d bytes)", addr, len(data))
        return valid

    def _from_fc(self, addr: Address, t_rx: float, has_reply: bool) -> None:
        """Book-keeping for a datagram with valid MAVLink from ``addr``."""
        if addr != self._peer:
            if self._peer is None:
                log.info("flight controller at %s:%d", *addr[:2])
            else:
                self.stats.peer_changes += 1
                log.info("flight controller moved to %s:%d", *addr[:2])
            self._peer = addr
            if not self._answered and not has_reply:
                self._resend(t_rx, self.cfg.reply_timeout_s)
        if self._fc_silent:
            self._fc_silent = False
            log.info("flight controller back after %.1f s", t_rx - self._last_rx)
            if not self._answered and not has_reply:
                self._resend(t_rx, self.cfg.reply_timeout_s)
        self._last_rx = t_rx

    def _check_silence(self, now: float) -> bool:
        """True while the flight controller has been silent for ``dead_fc_s`` (logged once
        per episode)."""
        silent = now - self._last_rx >= self.cfg.dead_fc_s
        if silent and not self._fc_silent:
            self._fc_silent = True
            self.stats.fc_silences += 1
            log.warning("no datagram from the flight controller for %.1f s (sim time %.3f s):"
                        " waiting for it%s", now - self._last_rx, self.plant.time_s,
                        "" if self.cfg.follow_any_fc else
                        "; a new one may now take the link")
        return silent
