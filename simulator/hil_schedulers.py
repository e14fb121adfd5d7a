"""The plant's two schedulers: lockstep on the flight controller's replies, or real time.

:class:`SchedulerMixin` is part of :class:`simulator.hil_server.HilServer`; it decides
when the physics advances (`simulator.hil_sampler` advances it and sends the next
sample).

Lockstep (default), as PX4's simulators
    After the first FC datagram the server free-runs: it sends samples at the sensor
    rate paced by the wall clock, the physics advancing with the motors off, until the
    first HIL_ACTUATOR_CONTROLS arrives. From then on each actuator reply advances the
    physics by exactly one sensor period and the next HIL_SENSOR goes out at once.

    ``flags`` bit 0 (HIL_ACTUATOR_CONTROLS_FLAGS_LOCKSTEP) is set by PX4 when its
    lockstep scheduler runs. A reply with the bit clear comes from an FC that runs on its
    own clock: lockstepping on it would make simulated time follow its output rate, so
    the server then paces with the wall clock as in real-time mode (logged once) and
    returns to lockstep when the bit comes back.

    Stale replies: a reply whose ``time_usec`` equals the time of an earlier sample than
    the newest one (PX4 stamps its reply with the lockstep clock, i.e. the time of the
    sample it answers) answers an old sample (the free-run overlap, a resent sample): its
    commands are kept but it does not advance the plant. ``time_usec`` 0 or a time that
    matches no sample counts as a reply to the newest sample.

    Timeouts (wall clock): a sample without a reply after `ServerConfig.reply_timeout_s`
    (1 s, the Gazebo plugin's poll timeout) is counted late and resent. After
    `ServerConfig.dead_fc_s` (2 s) without any datagram from the FC the server logs once
    and waits with a blocking receive (heartbeat and a resend once a second, no
    spinning); when the FC talks again the pending sample is resent at once.

    The wait for a reply first polls without blocking for a while adapted to the FC's
    recent reply time (`ServerConfig.busy_poll_s`; a blocking receive costs a wake-up),
    when that has lately given the shorter cycle (`quadbase.poll_chooser.PollChooser`).

Real-time mode
    Samples are paced by the wall clock (the jitter is measured), the last actuator
    command is held between replies, and the motors spin down if no actuator message
    came for `ServerConfig.fc_timeout_s` (0.5 s).

In (both modes)
    HIL_ACTUATOR_CONTROLS: ``controls[0..n-1]`` in [0, 1] are the ESC commands in the
    airframe's rotor order (PX4's quad-X order for the presets). Motors spin only while
    ``mode`` has MAV_MODE_FLAG_SAFETY_ARMED (128). A non-finite command (NaN, +-inf) is
    a fault, not a command: that motor gets 0 (stopped); a finite one outside [0, 1] is
    clamped (`simulator.hil_codec.sanitize_controls`). Both are counted; nothing
    non-finite reaches the plant.

    Each HIL_ACTUATOR_CONTROLS is matched by its ``time_usec`` to the recent HIL_SENSOR
    it answers; the time from that sample's first send to its first reply goes into a
    latency histogram (`ServerStats`; replies that match nothing are counted).
"""

from __future__ import annotations

import logging
import math
import socket
import time
from collections.abc import Sequence
from typing import TYPE_CHECKING

from quadbase.poll_chooser import PollChooser

from .hil_codec import ARMED_FLAG, LOCKSTEP_FLAG, Buffer, sanitize_controls
from .hil_config import ServerConfig, ServerStats

if TYPE_CHECKING:
    from .hil_peer import Address
    from .plant import Plant

__all__ = ["RECENT_SAMPLES", "SchedulerMixin"]

RECENT_SAMPLES = 256  # how far back a reply's time_usec is recognised (latency, stale)

log = logging.getLogger("quad-sim")


class SchedulerMixin:
    """When the plant advances: on each fresh lockstep reply, or on the wall clock."""

    # Set by HilServer.__init__.
    plant: Plant
    cfg: ServerConfig
    stats: ServerStats
    sock: socket.socket | None
    period_s: float
    period_us: float
    _view: memoryview  # the receive buffer
    _poll: PollChooser
    _k: int  # index of the newest sample sent
    _t0_us: int
    _cmd: tuple[float, ...]  # the held ESC commands
    _armed: bool
    _got_actuators: bool
    _fc_lockstep: bool  # the latest reply had flags bit 0
    _peer: Address | None
    _sent_at: float  # the newest sample's latest send [s, perf_counter]
    _sent_times: list[float]  # first send of sample k at k % RECENT_SAMPLES; -1: answered
    _answered: bool
    _late_counted: bool
    _last_rx: float
    _last_act: float  # the latest actuator message [s, perf_counter]
    _resend_at: float
    _next_hb: float
    _deadline: float  # the paced loop's next step [s, perf_counter]
    _motors_timed_out: bool
    _reply_s: float  # running mean of the time from a sample to its reply [s]

    if TYPE_CHECKING:  # provided by HilServer, PeerMixin and SamplerMixin
        def _pump(self, timeout_s: float) -> None: ...
        def _drain(self) -> None: ...
        def _datagram(self, data: Buffer, addr: Address) -> None: ...
        def _check_silence(self, now: float) -> bool: ...
        def _heartbeat(self, now: float) -> None: ...
        def _resend(self, now: float, next_in_s: float) -> None: ...
        def _advance(self, now: float) -> None: ...

    @property
    def lockstep_active(self) -> bool:
        """True while samples wait for actuator replies (else paced by the wall clock)."""
        return self.cfg.lockstep and self._got_actuators and self._fc_lockstep

    # Lockstep --------------------------------------------------------------------------
    def _lockstep_wait(self) -> None:
        cfg = self.cfg
        now = time.perf_counter()
        if now >= self._next_hb:
            self._heartbeat(now)
        silent = self._check_silence(now)
        if now >= self._resend_at:
            if not self._late_counted:
                self._late_counted = True
                self.stats.late_samples += 1
                level = logging.WARNING if self.stats.late_samples == 1 else logging.DEBUG
                log.log(level, "no reply to the sample at sim time %.3f s within %.1f s: "
                        "resending", self.plant.time_s, cfg.reply_timeout_s)
            self._resend(now, cfg.heartbeat_period_s if silent else cfg.reply_timeout_s)
        if silent:
            self._pump(min(self._resend_at, self._next_hb) - now)
            return
        if self._poll.spin and self._reply_s <= cfg.busy_poll_s and cfg.busy_poll_s > 0.0:
            spin = min(cfg.busy_poll_s, 1.5 * self._reply_s + 30e-6)
            if self._busy_poll(self._sent_at + spin):
                return
        wake = min(self._resend_at, self._next_hb, self._last_rx + cfg.dead_fc_s)
        self._pump(wake - time.perf_counter())

    def _busy_poll(self, until: float) -> bool:
        """Receive without blocking until ``until``; True if a datagram was handled."""
        sock, view, perf = self.sock, self._view, time.perf_counter
        if sock is None:
            raise RuntimeError("not bound: call bind() first")
        while True:
            try:
                n, addr = sock.recvfrom_into(view)
            except BlockingIOError:
                if perf() >= until:
                    return False
                continue
            except OSError as exc:
                log.debug("receive failed: %s", exc)
                return False
            self._datagram(view[:n], addr)
            self._drain()
            return True

    # Real time -------------------------------------------------------------------------
    def _paced_wait(self) -> None:
        now = time.perf_counter()
        if now >= self._next_hb:
            self._heartbeat(now)
        if self._got_actuators or self._peer is not None:
            self._check_silence(now)
        if now < self._deadline:
            self._pump(min(self._deadline, self._next_hb) - now)
            return
        late = now - self._deadline
        st = self.stats
        st.add_jitter(late)
        if late > max(0.1, 5 * self.period_s):
            st.overruns += 1
            log.debug("%.1f ms behind the wall clock: resynchronising", late * 1e3)
            self._deadline = now
        self._deadline += self.period_s
        self._update_motor_timeout(now)
        self._advance(now)

    def _update_motor_timeout(self, now: float) -> None:
        timed_out = self._got_actuators and now - self._last_act > self.cfg.fc_timeout_s
        if timed_out and not self._motors_timed_out:
            self.stats.fc_timeouts += 1
            log.warning("no actuator message for %.1f s: motors off", self.cfg.fc_timeout_s)
        self._motors_timed_out = timed_out

    # Actuator replies ------------------------------------------------------------------
    def _actuators(self, time_usec: int, flags: int, controls: Sequence[float], mode: int,
                   t_rx: float) -> None:
        """One HIL_ACTUATOR_CONTROLS: take its commands; in lockstep, advance if fresh."""
        st = self.stats
        st.actuator_messages += 1
        cmd, nonfinite, clamped = sanitize_controls(controls, self.plant.n_rotors)
        st.nonfinite_controls += nonfinite
        st.clamped_controls += clamped
        if nonfinite and st.nonfinite_controls == 1:
            log.warning("non-finite actuator command: that motor is stopped")
        self._cmd = cmd
        self._armed = bool(mode & ARMED_FLAG)
        self._last_act = t_rx
        self._time_reply(time_usec, t_rx)
        self._motors_timed_out = False
        fc_lockstep = bool(flags & LOCKSTEP_FLAG)
        if fc_lockstep != self._fc_lockstep or st.fc_lockstep_flag is None:
            self._lockstep_flag_changed(fc_lockstep, t_rx)
        first = not self._got_actuators
        self._got_actuators = True
        if not self.lockstep_active:
            return
        if first:
            log.info("first actuator reply at sim time %.3f s: lockstep", self.plant.time_s)
        if self._is_stale(time_usec):
            st.stale_replies += 1
            return
        if self._answered:  # no sample waits (a reply before the first sample)
            st.stale_replies += 1
            return
        self._answered = True
        self._resend_at = math.inf
        st.replies += 1
        wait = t_rx - self._sent_at
        st.wait_s += wait
        self._reply_s += 0.05 * (wait - self._reply_s)  # running mean of the reply time
        self._poll.cycle(t_rx)
        self._advance(t_rx)

    def _lockstep_flag_changed(self, fc_lockstep: bool, t_rx: float) -> None:
        """The FC's lockstep flag is new or changed: say so, pace or lockstep from now."""
        st = self.stats
        if self.cfg.lockstep and not fc_lockstep:
            log.warning("the flight controller does not run lockstep (flags bit 0 "
                        "clear): pacing with the wall clock")
        elif self.cfg.lockstep and st.fc_lockstep_flag is False:
            log.info("the flight controller runs lockstep again")
        if self.cfg.lockstep and not fc_lockstep:  # paced from now on
            self._deadline = t_rx + self.period_s
        self._fc_lockstep = fc_lockstep
        st.fc_lockstep_flag = fc_lockstep

    def _time_reply(self, time_usec: int, t_rx: float) -> None:
        """Latency of the first reply to the recent sample stamped ``time_usec``."""
        j = round((time_usec - self._t0_us) / self.period_us)
        slot = j % RECENT_SAMPLES
        sent = self._sent_times[slot]
        if (sent < 0.0 or not self._k - RECENT_SAMPLES < j <= self._k
                or self._t0_us + round(j * self.period_us) != time_usec):
            self.stats.unmatched_replies += 1
            return
        self._sent_times[slot] = -1.0
        self.stats.add_latency(t_rx - sent)

    def _is_stale(self, time_usec: int) -> bool:
        """True if ``time_usec`` is the time of one of the samples before the newest."""
        if not time_usec:
            return False
        j = round((time_usec - self._t0_us) / self.period_us)
        return (max(0, self._k - RECENT_SAMPLES) <= j < self._k
                and self._t0_us + round(j * self.period_us) == time_usec)
