"""The plant's outgoing side: one physics period, then the sample of it on the wire.

:class:`SamplerMixin` is part of :class:`simulator.hil_server.HilServer`.

Out (system 1, component 200 = MAV_COMP_ID_IMU, the ids PX4's Gazebo plugin uses)
    HIL_SENSOR every sensor period (PX4 units, ``fields_updated`` as `quadbase.hil_messages`),
    HIL_GPS at the GPS rate, HIL_STATE_QUATERNION (ground truth) only after the FC asks
    for message 115 (`simulator.hil_commands`), HEARTBEAT at 1 Hz of wall time
    (MAV_TYPE_GENERIC, MAV_AUTOPILOT_INVALID, as the Gazebo plugin's). BATTERY_STATUS
    (an extra that PX4's Gazebo plugin does not send: cell voltages, current, charge
    used, energy, remaining charge; `quadbase.hil_messages`) at `ServerConfig.battery_rate_hz`
    of simulated time (5 Hz) when the plant models a battery. The messages of one sample
    go out as one datagram of MAVLink frames (PX4 parses a datagram frame after frame),
    HIL_GPS, HIL_STATE_QUATERNION and BATTERY_STATUS before HIL_SENSOR, so an FC that
    runs its cycle on HIL_SENSOR already has them; a resend repeats HIL_SENSOR alone.

``time_usec`` is simulation time in microseconds from 0 (or from the Unix time of the
first sample with ``epoch_time``), exactly ``k`` sensor periods at sample ``k``.

Each phase's cost goes into `ServerStats` (physics, sensors, encode, send): the
messages are hand-framed (`simulator.hil_codec`) unless `ServerConfig.fast_codec` is
off.
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING, Any

from pymavlink.dialects.v20 import common as mavlink

from quadbase.geo import LocalProjection
from quadbase.mavlink_frame import frame_v2

from .hil_codec import (
    BATTERY,
    COMPONENT_ID,
    GPS,
    GROUND_TRUTH,
    GT_PACK,
    HS_CRC_EXTRA,
    HS_ID,
    HS_PACK,
    SYSTEM_ID,
    pack_battery_status,
    pack_hil_gps,
)
from .hil_config import ServerConfig, ServerStats
from .hil_fields import battery_status, hil_gps, hil_sensor_fields, hil_state_quaternion_fields
from .hil_schedulers import RECENT_SAMPLES

if TYPE_CHECKING:
    from quadbase.faults import Fault

    from .battery import Battery
    from .plant import Plant
    from .sensors import BaroReading, GpsReading, MagReading

__all__ = ["SamplerMixin"]


class SamplerMixin:
    """Advance the plant one sensor period and send what its sensors read."""

    # Set by HilServer.__init__.
    plant: Plant
    cfg: ServerConfig
    stats: ServerStats
    mav: Any  # pymavlink MAVLink object: sequence numbers, pymavlink's encoders
    projection: LocalProjection  # home, for the ground truth's latitude and longitude
    period_s: float
    period_us: float
    n_sub: int  # physics steps per sensor period
    h_s: float  # physics step [s]
    _k: int
    _t0_us: int
    _cmd: tuple[float, ...]
    _armed: bool
    _motors_timed_out: bool
    _done: bool
    _serve0: float | None
    _next_hb: float
    _scheduled: list[tuple[float, Fault]]
    _progress_every: int  # samples between progress records; 0: none
    _battery: Battery | None
    _battery_every: int
    _gt_interval_us: float | None  # ground-truth period [us of sim time]; None: off
    _gt_next_us: float
    _last_mag: MagReading | None
    _last_baro: BaroReading | None
    _last_sample: bytes
    _sent_at: float
    _sent_times: list[float]
    _answered: bool
    _late_counted: bool
    _resend_at: float

    if TYPE_CHECKING:  # provided by HilServer and CommandsMixin
        def _sendto(self, buf: bytes) -> None: ...
        def _send_sensor(self, buf: bytes) -> None: ...
        def _due_faults(self) -> None: ...

    def _sample_time_us(self) -> int:
        return self._t0_us + round(self._k * self.period_us)

    def _advance(self, now: float) -> None:
        """Physics for one sensor period with the held commands, then the next sample."""
        t0 = time.perf_counter()
        plant = self.plant
        plant.motors_enabled = self._armed and not self._motors_timed_out
        h = self.h_s
        plant.step(h, esc_commands=self._cmd)
        for _ in range(self.n_sub - 1):
            plant.step(h)
        self._k += 1
        if self._scheduled:
            self._due_faults()
        t1 = time.perf_counter()
        self.stats.physics_s += t1 - t0
        if self._progress_every and self._k % self._progress_every == 0:
            st = self.stats
            serve0 = t1 if self._serve0 is None else self._serve0  # set before any step
            st.progress.append([plant.time_s, t1 - serve0,
                                st.physics_s + st.sensors_s + st.encode_s + st.decode_s])
        if self.cfg.duration_s is not None and \
                self._k * self.period_s >= self.cfg.duration_s - 1e-9:
            self._done = True
            return
        if t1 >= self._next_hb:
            self._heartbeat(t1)
        self._send_sample(t1)

    def _send_sample(self, t_start: float) -> None:
        """Read the sensors at the current state and send what is due in one datagram:
        HIL_GPS, HIL_STATE_QUATERNION and BATTERY_STATUS when due, HIL_SENSOR last."""
        st = self.stats
        plant = self.plant
        t_us = self._sample_time_us()
        readings = plant.read_sensors(self.period_s)
        t1 = time.perf_counter()
        frames: list[bytes] = []
        if readings.gps is not None:
            frames.append(self._gps_frame(t_us, readings.gps))
            st.gps_sent += 1
        if self._gt_interval_us is not None and t_us >= self._gt_next_us:
            frames.append(self._ground_truth_frame(t_us))
            while self._gt_next_us <= t_us:
                self._gt_next_us += self._gt_interval_us
        battery = self._battery
        if battery is not None and self._k % self._battery_every == 0:
            frames.append(self._battery_frame(battery))
        if readings.mag is not None:
            self._last_mag = readings.mag
        if readings.baro is not None:
            self._last_baro = readings.baro
        fields = hil_sensor_fields(t_us, readings, self._last_mag, self._last_baro)
        if self.cfg.fast_codec:
            buf = self._frame(HS_ID, HS_CRC_EXTRA, HS_PACK(*fields))
        else:
            buf = self._pack(self.mav.hil_sensor_encode(*fields))
        datagram = b"".join(frames) + buf if frames else buf
        t2 = time.perf_counter()
        self._send_sensor(datagram)
        t3 = time.perf_counter()
        st.samples_sent += 1
        st.sensors_s += t1 - t_start
        st.encode_s += t2 - t1
        st.send_s += t3 - t2
        self._last_sample = buf  # a resend repeats HIL_SENSOR alone
        self._sent_at = t3
        self._sent_times[self._k % RECENT_SAMPLES] = t3
        self._answered = False
        self._late_counted = False
        self._resend_at = t3 + self.cfg.reply_timeout_s

    def _frame(self, msg_id: int, crc_extra: int, payload: bytes) -> bytes:
        """A hand-framed message with the next sequence number."""
        mav = self.mav
        buf = frame_v2(msg_id, crc_extra, payload, mav.seq, SYSTEM_ID, COMPONENT_ID)
        mav.seq = (mav.seq + 1) & 0xFF
        return buf

    def _pack(self, msg: Any) -> bytes:
        """A pymavlink-packed message with the next sequence number."""
        buf = msg.pack(self.mav)
        self.mav.seq = (self.mav.seq + 1) & 0xFF
        return buf

    def _gps_frame(self, t_us: int, gps: GpsReading) -> bytes:
        g = hil_gps(t_us, gps)
        if self.cfg.fast_codec:
            return self._frame(GPS.id, GPS.crc_extra, pack_hil_gps(g))
        return self._pack(self.mav.hil_gps_encode(
            g.time_usec, g.fix_type, g.lat, g.lon, g.alt, g.eph, g.epv, g.vel, g.vn, g.ve,
            g.vd, g.cog, g.satellites_visible, g.id, g.yaw))

    def _ground_truth_frame(self, t_us: int) -> bytes:
        plant = self.plant
        f = hil_state_quaternion_fields(t_us, plant.state, plant.specific_force_frd_m_s2(),
                                        self.projection, plant.wind_ned_m_s)
        self.stats.ground_truth_sent += 1
        if self.cfg.fast_codec:
            return self._frame(GROUND_TRUTH.id, GROUND_TRUTH.crc_extra, GT_PACK(*f))
        return self._pack(self.mav.hil_state_quaternion_encode(f[0], f[1:5], *f[5:]))

    def _battery_frame(self, battery: Battery) -> bytes:
        b = battery_status(battery.reading(), battery.spec)
        self.stats.battery_sent += 1
        if self.cfg.fast_codec:
            return self._frame(BATTERY.id, BATTERY.crc_extra, pack_battery_status(b))
        return self._pack(self.mav.battery_status_encode(*b))

    def _resend(self, now: float, next_in_s: float) -> None:
        self.stats.resends += 1
        self._send_sensor(self._last_sample)
        self._resend_at = now + next_in_s

    def _send_ground_truth(self, t_us: int) -> None:
        self._sendto(self._ground_truth_frame(t_us))

    def _heartbeat(self, now: float) -> None:
        self.mav.send(self.mav.heartbeat_encode(
            mavlink.MAV_TYPE_GENERIC, mavlink.MAV_AUTOPILOT_INVALID, 0, 0,
            mavlink.MAV_STATE_ACTIVE))
        self.stats.heartbeats_sent += 1
        self._next_hb = now + self.cfg.heartbeat_period_s
