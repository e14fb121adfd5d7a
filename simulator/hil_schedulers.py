"""The plant's two schedulers: lockstep on the flight controller's replies, or real time.

:class:`PlantScheduler` is part of :class:`simulator.hil_server.HilServer`; it decides
when the physics advances (`simulator.hil_sampler` advances it and sends the next
sample) and holds the commands it advances with. :class:`SampleClock` numbers the
samples and stamps their times.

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
from collections.abc import Sequence

from quadbase.poll_chooser import PollChooser

from .hil_codec import ARMED_FLAG, LOCKSTEP_FLAG, sanitize_controls
from .hil_config import ServerConfig, ServerStats

__all__ = ["RECENT_SAMPLES", "PlantScheduler", "SampleClock"]

RECENT_SAMPLES = 256  # how far back a reply's time_usec is recognised (latency, stale)

log = logging.getLogger("quad-sim")


class SampleClock:
    """The samples' numbers and times: sample ``k`` is stamped ``t0_us + k`` periods.

    Parameters
    ----------
    sensor_rate_hz : float
        Samples per second of simulated time [Hz].
    """

    def __init__(self, sensor_rate_hz: float) -> None:
        self.period_s = 1.0 / sensor_rate_hz  # [s of simulated time]
        self.period_us = 1e6 * self.period_s
        self._k = 0  # index of the newest sample
        self._t0_us = 0

    @property
    def k(self) -> int:
        """Index of the newest sample (0 for the first)."""
        return self._k

    @property
    def t0_us(self) -> int:
        """``time_usec`` of sample 0 [us]."""
        return self._t0_us

    def start(self, t0_us: int) -> None:
        """Stamp sample 0 with ``t0_us`` [us] (0, or the Unix time with ``epoch_time``)."""
        self._t0_us = t0_us

    def tick(self) -> None:
        """The next sample is the newest."""
        self._k += 1

    def time_us(self) -> int:
        """``time_usec`` of the newest sample [us]."""
        return self._t0_us + round(self._k * self.period_us)

    def elapsed_s(self) -> float:
        """Simulated time from sample 0 to the newest [s]."""
        return self._k * self.period_s


class PlantScheduler:
    """When the plant advances: on each fresh lockstep reply, or on the wall clock.

    It owns what the replies say (the held ESC commands, armed, the FC's lockstep flag),
    the sample that waits for its reply (its send time, the resend deadline, the recent
    samples' send times for the latency), the pacing deadline and the busy-poll choice.
    It never touches the plant or a socket: its methods say what is due, the server acts.

    Parameters
    ----------
    config : ServerConfig
    counters : ServerStats
    clock : SampleClock
        Read only: the newest sample's number and the times of the recent ones.
    n_rotors : int
        ESC channels taken from each HIL_ACTUATOR_CONTROLS (at most 16).
    now_s : float
        Wall time [s, ``time.perf_counter``] at construction.
    """

    def __init__(self, config: ServerConfig, counters: ServerStats, clock: SampleClock,
                 n_rotors: int, now_s: float) -> None:
        if n_rotors > 16:
            raise ValueError(f"HIL_ACTUATOR_CONTROLS has 16 channels, the airframe "
                             f"{n_rotors} rotors")
        self._cfg = config
        self._stats = counters
        self._clock = clock
        self._n_rotors = n_rotors
        self._poll = PollChooser()
        self._cmd = (0.0,) * n_rotors  # the held ESC commands
        self._armed = False
        self._got_actuators = False
        self._fc_lockstep = True  # the latest reply had flags bit 0
        self._last_act = -math.inf  # the latest actuator message [s, perf_counter]
        self._motors_timed_out = False
        self._deadline = now_s  # the paced loop's next step [s, perf_counter]
        self._sent_at = now_s  # the newest sample's latest send [s, perf_counter]
        self._answered = True  # the newest sample has had its reply (or none was sent)
        self._late_counted = False
        self._resend_at = math.inf
        self._reply_s = 0.0  # running mean of the time from a sample to its reply [s]
        # first send of sample k at k % RECENT_SAMPLES; -1: answered
        self._sent_times = [-1.0] * RECENT_SAMPLES

    # What the other parts read ---------------------------------------------------------
    @property
    def lockstep_active(self) -> bool:
        """True while samples wait for actuator replies (else paced by the wall clock)."""
        return self._cfg.lockstep and self._got_actuators and self._fc_lockstep

    @property
    def commands(self) -> tuple[float, ...]:
        """The held ESC commands in [0, 1], one per rotor."""
        return self._cmd

    @property
    def motors_on(self) -> bool:
        """The motors may spin: armed, and (real time) not timed out."""
        return self._armed and not self._motors_timed_out

    @property
    def got_actuators(self) -> bool:
        """An actuator message has arrived."""
        return self._got_actuators

    @property
    def awaiting_reply(self) -> bool:
        """The newest sample has had no reply yet."""
        return not self._answered

    @property
    def resend_at_s(self) -> float:
        """When the waiting sample is due for a resend [s, perf_counter]; inf: none."""
        return self._resend_at

    @property
    def deadline_s(self) -> float:
        """Real time: when the next period starts [s, perf_counter]."""
        return self._deadline

    @property
    def poll_epochs(self) -> dict[str, int]:
        """Epochs the lockstep wait has run blocking and spinning."""
        blocking, spinning = self._poll.epochs
        return {"blocking": blocking, "spinning": spinning}

    # Samples ---------------------------------------------------------------------------
    def start(self, now: float) -> None:
        """The first sample goes out at ``now``: real-time periods start from it."""
        self._deadline = now + self._clock.period_s

    def sample_sent(self, t_sent: float) -> None:
        """The newest sample went out at ``t_sent`` [s, perf_counter]: it waits for its
        reply until ``reply_timeout_s``."""
        self._sent_at = t_sent
        self._sent_times[self._clock.k % RECENT_SAMPLES] = t_sent
        self._answered = False
        self._late_counted = False
        self._resend_at = t_sent + self._cfg.reply_timeout_s

    def resent(self, now: float, next_in_s: float) -> None:
        """The waiting sample went out again at ``now``; the next resend in ``next_in_s``."""
        self._resend_at = now + next_in_s

    # Lockstep --------------------------------------------------------------------------
    def overdue(self, now: float, sim_time_s: float) -> bool:
        """True if the waiting sample is due for a resend (its first time-out is counted
        late and logged with the simulated time ``sim_time_s`` [s])."""
        if now < self._resend_at:
            return False
        if not self._late_counted:
            self._late_counted = True
            st = self._stats
            st.late_samples += 1
            level = logging.WARNING if st.late_samples == 1 else logging.DEBUG
            log.log(level, "no reply to the sample at sim time %.3f s within %.1f s: "
                    "resending", sim_time_s, self._cfg.reply_timeout_s)
        return True

    def spin_until(self) -> float | None:
        """Until when to busy-poll for the reply [s, perf_counter]; None: block at once
        (polling is off, has lately been the slower mode, or the FC replies too slowly)."""
        cfg = self._cfg
        if self._poll.spin and self._reply_s <= cfg.busy_poll_s and cfg.busy_poll_s > 0.0:
            return self._sent_at + min(cfg.busy_poll_s, 1.5 * self._reply_s + 30e-6)
        return None

    # Real time -------------------------------------------------------------------------
    def pace(self, now: float) -> bool:
        """True if a real-time period is due at ``now`` (its lateness is measured; far
        behind, the pacing resynchronises); the motors' time-out is updated with it."""
        if now < self._deadline:
            return False
        late = now - self._deadline
        st = self._stats
        st.add_jitter(late)
        if late > max(0.1, 5 * self._clock.period_s):
            st.overruns += 1
            log.debug("%.1f ms behind the wall clock: resynchronising", late * 1e3)
            self._deadline = now
        self._deadline += self._clock.period_s
        self._update_motor_timeout(now)
        return True

    def _update_motor_timeout(self, now: float) -> None:
        timed_out = self._got_actuators and now - self._last_act > self._cfg.fc_timeout_s
        if timed_out and not self._motors_timed_out:
            self._stats.fc_timeouts += 1
            log.warning("no actuator message for %.1f s: motors off", self._cfg.fc_timeout_s)
        self._motors_timed_out = timed_out

    # Actuator replies ------------------------------------------------------------------
    def actuators(self, time_usec: int, flags: int, controls: Sequence[float], mode: int,
                  t_rx: float, sim_time_s: float) -> bool:
        """One HIL_ACTUATOR_CONTROLS received at ``t_rx``: take its commands. True if the
        plant must advance now (in lockstep, a fresh reply to the waiting sample);
        ``sim_time_s`` [s] is for the log."""
        st = self._stats
        st.actuator_messages += 1
        cmd, nonfinite, clamped = sanitize_controls(controls, self._n_rotors)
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
            return False
        if first:
            log.info("first actuator reply at sim time %.3f s: lockstep", sim_time_s)
        if self._is_stale(time_usec):
            st.stale_replies += 1
            return False
        if self._answered:  # no sample waits (a reply before the first sample)
            st.stale_replies += 1
            return False
        self._answered = True
        self._resend_at = math.inf
        st.replies += 1
        wait = t_rx - self._sent_at
        st.wait_s += wait
        self._reply_s += 0.05 * (wait - self._reply_s)  # running mean of the reply time
        self._poll.cycle(t_rx)
        return True

    def _lockstep_flag_changed(self, fc_lockstep: bool, t_rx: float) -> None:
        """The FC's lockstep flag is new or changed: say so, pace or lockstep from now."""
        st = self._stats
        lockstep = self._cfg.lockstep
        if lockstep and not fc_lockstep:
            log.warning("the flight controller does not run lockstep (flags bit 0 "
                        "clear): pacing with the wall clock")
        elif lockstep and st.fc_lockstep_flag is False:
            log.info("the flight controller runs lockstep again")
        if lockstep and not fc_lockstep:  # paced from now on
            self._deadline = t_rx + self._clock.period_s
        self._fc_lockstep = fc_lockstep
        st.fc_lockstep_flag = fc_lockstep

    def _time_reply(self, time_usec: int, t_rx: float) -> None:
        """Latency of the first reply to the recent sample stamped ``time_usec``."""
        clock = self._clock
        t0_us, period_us, k = clock.t0_us, clock.period_us, clock.k
        j = round((time_usec - t0_us) / period_us)
        slot = j % RECENT_SAMPLES
        sent = self._sent_times[slot]
        if (sent < 0.0 or not k - RECENT_SAMPLES < j <= k
                or t0_us + round(j * period_us) != time_usec):
            self._stats.unmatched_replies += 1
            return
        self._sent_times[slot] = -1.0
        self._stats.add_latency(t_rx - sent)

    def _is_stale(self, time_usec: int) -> bool:
        """True if ``time_usec`` is the time of one of the samples before the newest."""
        if not time_usec:
            return False
        clock = self._clock
        t0_us, period_us, k = clock.t0_us, clock.period_us, clock.k
        j = round((time_usec - t0_us) / period_us)
        return (max(0, k - RECENT_SAMPLES) <= j < k
                and t0_us + round(j * period_us) == time_usec)
