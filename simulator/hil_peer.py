"""The plant's link to its flight controller: incoming datagrams, the FC lock, silence.

Two parts of :class:`simulator.hil_server.HilServer`: :class:`FcPeer` (who the flight
controller is) and :class:`PacketLoss` (a test aid).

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
    counted and dropped, and neither counts as the FC talking (`FcPeer.parse`; the
    server gives a datagram that is exactly one HIL_ACTUATOR_CONTROLS to the hand
    decoder, `simulator.hil_codec`, and anything else to pymavlink's parser here).

Test aid: packet loss
    `ServerConfig.drop_rate` drops that fraction of the incoming HIL_ACTUATOR_CONTROLS
    (and of the outgoing sensor datagrams, `simulator.hil_sampler.PlantSampler`) at
    random, seeded, as a lossy link would: one `PacketLoss` draws for both directions.
    Meant for real-time mode; in lockstep every lost datagram costs a reply timeout.
"""

from __future__ import annotations

import logging
import math
import random
from typing import Any

from pymavlink.dialects.v20 import common as mavlink

from .hil_codec import Buffer
from .hil_config import ServerConfig, ServerStats

__all__ = ["Address", "FcPeer", "PacketLoss"]

Address = tuple[str, int]  # (host, port) of a UDP peer

log = logging.getLogger("quad-sim")


class FcPeer:
    """Who the flight controller is: the lock onto its address, strangers, its silences.

    Parameters
    ----------
    config : ServerConfig
        ``follow_any_fc``, ``dead_fc_s``, ``stranger_log_s``.
    counters : ServerStats
        Counts strangers, malformed and unknown messages, peer changes, silences.
    now_s : float
        Wall time [s, ``time.perf_counter``] the silence is measured from until the
        flight controller first talks.
    """

    def __init__(self, config: ServerConfig, counters: ServerStats, now_s: float) -> None:
        self._cfg = config
        self._stats = counters
        self._address: Address | None = None  # the flight controller, once it spoke
        self._last_rx = now_s  # when it last sent valid MAVLink [s, perf_counter]
        self._silent = False
        self._stranger_log_at = -math.inf
        self._strangers_logged = 0  # stranger_datagrams at the last log line
        self._rx = mavlink.MAVLink(None)  # pymavlink's parser of incoming datagrams
        self._rx.robust_parsing = True

    @property
    def address(self) -> Address | None:
        """The locked flight controller's (host, port); None until one has talked."""
        return self._address

    @property
    def last_rx_s(self) -> float:
        """When it last sent valid MAVLink [s, perf_counter]."""
        return self._last_rx

    def is_stranger(self, addr: Address, t_rx: float) -> bool:
        """True (counted, logged at most every ``stranger_log_s``) if a datagram from
        ``addr`` must be dropped unread: another address than the locked flight
        controller's while that one is alive (it talked within ``dead_fc_s``)."""
        cfg = self._cfg
        if (addr == self._address or self._address is None or cfg.follow_any_fc
                or t_rx - self._last_rx >= cfg.dead_fc_s):
            return False
        st = self._stats
        st.stranger_datagrams += 1
        if t_rx - self._stranger_log_at >= cfg.stranger_log_s:
            n = st.stranger_datagrams - self._strangers_logged
            if self._strangers_logged == 0:
                log.warning("datagram from %s:%d, not the flight controller at %s:%d: "
                            "dropped (strangers are counted, logged at most every %g s)",
                            *addr[:2], *self._address[:2], cfg.stranger_log_s)
            else:
                log.warning("%d datagrams from strangers dropped in the last %.0f s "
                            "(latest from %s:%d)", n, t_rx - self._stranger_log_at,
                            *addr[:2])
            self._stranger_log_at = t_rx
            self._strangers_logged = st.stranger_datagrams
        return True

    def parse(self, data: Buffer, addr: Address) -> list[Any]:
        """The valid messages of one datagram (pymavlink); bad and unknown ones are counted
        (an unknown message id cannot be checked, so it never counts as the FC talking)."""
        rx, st = self._rx, self._stats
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

    def heard(self, addr: Address, t_rx: float) -> int:
        """A datagram with valid MAVLink came from ``addr`` at ``t_rx`` [s, perf_counter]:
        the lock follows it (``addr`` has passed `is_stranger`).

        Returns how many link events it made: a new (or moved) flight controller, and
        its return after a silence (0, 1 or 2). Each one makes the server resend a sample
        that waits for its reply, unless this datagram carries the reply.
        """
        events = 0
        if addr != self._address:
            if self._address is None:
                log.info("flight controller at %s:%d", *addr[:2])
            else:
                self._stats.peer_changes += 1
                log.info("flight controller moved to %s:%d", *addr[:2])
            self._address = addr
            events += 1
        if self._silent:
            self._silent = False
            log.info("flight controller back after %.1f s", t_rx - self._last_rx)
            events += 1
        self._last_rx = t_rx
        return events

    def check_silence(self, now: float, sim_time_s: float) -> bool:
        """True while the flight controller has been silent for ``dead_fc_s`` (logged once
        per episode, with the simulated time ``sim_time_s`` [s])."""
        silent = now - self._last_rx >= self._cfg.dead_fc_s
        if silent and not self._silent:
            self._silent = True
            self._stats.fc_silences += 1
            log.warning("no datagram from the flight controller for %.1f s (sim time %.3f s):"
                        " waiting for it%s", now - self._last_rx, sim_time_s,
                        "" if self._cfg.follow_any_fc else
                        "; a new one may now take the link")
        return silent


class PacketLoss:
    """The ``drop_rate`` test aid: loses datagrams at random, seeded, as a lossy link.

    One generator draws for both directions (incoming HIL_ACTUATOR_CONTROLS, outgoing
    sensor datagrams), in the order they happen.

    Parameters
    ----------
    rate : float
        Fraction in [0, 1) lost; 0: nothing is ever lost (and nothing is drawn).
    seed : int
    counters : ServerStats
        ``dropped_in``, ``dropped_out``.
    """

    def __init__(self, rate: float, seed: int, counters: ServerStats) -> None:
        self._rate = rate
        self._rng = random.Random(seed) if rate > 0.0 else None
        self._stats = counters

    def lose_received(self) -> bool:
        """True if this incoming actuator message is lost."""
        if self._rng is not None and self._rng.random() < self._rate:
            self._stats.dropped_in += 1
            return True
        return False

    def lose_sent(self) -> bool:
        """True if this outgoing sensor datagram is lost."""
        if self._rng is not None and self._rng.random() < self._rate:
            self._stats.dropped_out += 1
            return True
        return False
