"""The plant's outgoing side: one physics period, then the sample of it on the wire.

Two parts of :class:`simulator.hil_server.HilServer`: :class:`PlantSampler` (the plant's
physics periods, its samples, heartbeats and ground truth) and :class:`MavOutbox` (one
MAVLink sequence over everything the plant sends, through an injectable send function).

Out (system 1, component 200 = MAV_COMP_ID_IMU, the ids PX4's Gazebo plugin uses)
    HIL_SENSOR every sensor period (PX4 units, ``fields_updated`` as
    `quadbase.hil_messages`), HIL_GPS at the GPS rate, HIL_STATE_QUATERNION (ground
    truth) only after the FC asks for it (below), HEARTBEAT at 1 Hz of wall time
    (MAV_TYPE_GENERIC, MAV_AUTOPILOT_INVALID, as the Gazebo plugin's). BATTERY_STATUS
    (an extra that PX4's Gazebo plugin does not send: cell voltages, current, charge
    used, energy, remaining charge; `quadbase.hil_messages`) at
    `ServerConfig.battery_rate_hz` of simulated time (5 Hz) when the plant models a
    battery. The messages of one sample go out as one datagram of MAVLink frames (PX4
    parses a datagram frame after frame), HIL_GPS, HIL_STATE_QUATERNION and
    BATTERY_STATUS before HIL_SENSOR, so an FC that runs its cycle on HIL_SENSOR already
    has them; a resend repeats HIL_SENSOR alone.

Ground truth
    HIL_STATE_QUATERNION goes out only after the FC asks for message 115 with
    MAV_CMD_SET_MESSAGE_INTERVAL (PX4 asks for 5000 us; 0: every sample, -1: off) or
    once with MAV_CMD_REQUEST_MESSAGE (the server answers the COMMAND_LONG).

``time_usec`` is simulation time in microseconds from 0 (or from the Unix time of the
first sample with ``epoch_time``), exactly ``k`` sensor periods at sample ``k``
(`simulator.hil_schedulers.SampleClock`).

Each phase's cost goes into `ServerStats` (sensors, encode, send; the server times the
physics): the messages are hand-framed (`simulator.hil_codec`) unless
`ServerConfig.fast_codec` is off.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Sequence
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

if TYPE_CHECKING:
    from .battery import Battery
    from .hil_peer import PacketLoss
    from .hil_schedulers import SampleClock
    from .plant import Plant
    from .sensors import BaroReading, GpsReading, MagReading

__all__ = ["MavOutbox", "PlantSampler", "Send"]

Send = Callable[[bytes], None]
"""Sends one datagram to the flight controller."""

log = logging.getLogger("quad-sim")


class MavOutbox:
    """Everything the plant sends, framed with one running sequence number.

    Parameters
    ----------
    send : callable(bytes) -> None
        Sends one datagram to the flight controller (the server's socket; a test's
        ``list.append`` to capture them).
    """

    def __init__(self, send: Send) -> None:
        self.send = send
        self._mav = mavlink.MAVLink(self, srcSystem=SYSTEM_ID, srcComponent=COMPONENT_ID)

    def write(self, buf: bytes) -> None:
        """pymavlink's file interface: each packed message goes out as one datagram."""
        self.send(buf)

    def send_message(self, msg: Any) -> None:
        """Pack a pymavlink message with the next sequence number and send it alone."""
        self._mav.send(msg)

    def frame(self, msg_id: int, crc_extra: int, payload: bytes) -> bytes:
        """A hand-framed message with the next sequence number."""
        mav = self._mav
        buf = frame_v2(msg_id, crc_extra, payload, mav.seq, SYSTEM_ID, COMPONENT_ID)
        mav.seq = (mav.seq + 1) & 0xFF
        return buf

    def pack(self, msg: Any) -> bytes:
        """A pymavlink-packed message with the next sequence number."""
        mav = self._mav
        buf = msg.pack(mav)
        mav.seq = (mav.seq + 1) & 0xFF
        return buf


class PlantSampler:
    """Advance the plant one sensor period and send what its sensors read.

    It owns the physics sub-steps, the last magnetometer and barometer samples (repeated
    while they have nothing new), the ground-truth and battery schedules, the newest
    HIL_SENSOR (for resends) and the heartbeat schedule.

    Parameters
    ----------
    plant : Plant
        With ``sensors`` set; its physics rate a whole multiple of the sensor rate.
    config : ServerConfig
    counters : ServerStats
    clock : SampleClock
        Ticked once per period; stamps the samples.
    outbox : MavOutbox
    loss : PacketLoss
        Loses sensor datagrams (the ``drop_rate`` test aid).
    now_s : float
        Wall time [s, ``time.perf_counter``] at construction: the first heartbeat's.
    """

    def __init__(self, plant: Plant, config: ServerConfig, counters: ServerStats,
                 clock: SampleClock, outbox: MavOutbox, loss: PacketLoss,
                 now_s: float) -> None:
        if plant.sensors is None:
            raise ValueError("plant needs a sensor suite")
        period_s = clock.period_s
        n_sub = round(period_s / plant.dt_s)
        if n_sub < 1 or abs(n_sub * plant.dt_s - period_s) > 1e-9 * period_s:
            raise ValueError(
                f"physics rate {plant.config.physics_rate_hz:g} Hz must be a whole multiple "
                f"of the sensor rate {config.sensor_rate_hz:g} Hz")
        self._plant = plant
        self._cfg = config
        self._fast = config.fast_codec
        self._stats = counters
        self._clock = clock
        self._out = outbox
        self._loss = loss
        self._n_sub = n_sub  # physics steps per sensor period
        self._h_s = period_s / n_sub  # physics step [s]
        gps = plant.sensors.config.gps
        self._projection = LocalProjection(gps.home_lat_deg, gps.home_lon_deg,
                                           gps.home_alt_amsl_m)
        self._battery: Battery | None = plant.battery if config.battery_rate_hz > 0.0 else None
        self._battery_every = max(1, round(config.sensor_rate_hz / config.battery_rate_hz)) \
            if config.battery_rate_hz > 0.0 else 0
        self._last_mag: MagReading | None = None
        self._last_baro: BaroReading | None = None
        self._gt_interval_us: float | None = None  # ground-truth period [us]; None: off
        self._gt_next_us = 0.0
        self._last_sample = b""  # the newest HIL_SENSOR frame: a resend repeats it
        self._next_hb = now_s

    @property
    def next_heartbeat_s(self) -> float:
        """When the next HEARTBEAT is due [s, perf_counter]."""
        return self._next_hb

    def start(self, now: float) -> None:
        """Serving starts at ``now``: the first heartbeat is due."""
        self._next_hb = now

    def step(self, commands: Sequence[float], motors_on: bool) -> None:
        """Physics for one sensor period with ``commands`` (ESC, [0, 1]); the clock ticks."""
        plant = self._plant
        plant.motors_enabled = motors_on
        h = self._h_s
        plant.step(h, esc_commands=commands)
        for _ in range(self._n_sub - 1):
            plant.step(h)
        self._clock.tick()

    def send_sample(self, t_start: float) -> float:
        """Read the sensors at the current state and send what is due in one datagram:
        HIL_GPS, HIL_STATE_QUATERNION and BATTERY_STATUS when due, HIL_SENSOR last.
        ``t_start`` [s, perf_counter]: when this sample's work began; returns the time
        it was sent."""
        st = self._stats
        clock = self._clock
        t_us = clock.time_us()
        readings = self._plant.read_sensors(clock.period_s)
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
        if battery is not None and clock.k % self._battery_every == 0:
            frames.append(self._battery_frame(battery))
        if readings.mag is not None:
            self._last_mag = readings.mag
        if readings.baro is not None:
            self._last_baro = readings.baro
        fields = hil_sensor_fields(t_us, readings, self._last_mag, self._last_baro)
        if self._fast:
            buf = self._out.frame(HS_ID, HS_CRC_EXTRA, HS_PACK(*fields))
        else:
            buf = self._out.pack(mavlink.MAVLink_hil_sensor_message(*fields))
        datagram = b"".join(frames) + buf if frames else buf
        t2 = time.perf_counter()
        self._send_sensor(datagram)
        t3 = time.perf_counter()
        st.samples_sent += 1
        st.sensors_s += t1 - t_start
        st.encode_s += t2 - t1
        st.send_s += t3 - t2
        self._last_sample = buf  # a resend repeats HIL_SENSOR alone
        return t3

    def resend(self) -> None:
        """Send the newest HIL_SENSOR again."""
        self._stats.resends += 1
        self._send_sensor(self._last_sample)

    def heartbeat(self, now: float) -> None:
        """Send a HEARTBEAT; the next is due a period after ``now``."""
        self._out.send_message(mavlink.MAVLink_heartbeat_message(
            mavlink.MAV_TYPE_GENERIC, mavlink.MAV_AUTOPILOT_INVALID, 0, 0,
            mavlink.MAV_STATE_ACTIVE, 3))
        self._stats.heartbeats_sent += 1
        self._next_hb = now + self._cfg.heartbeat_period_s

    def set_ground_truth_interval(self, interval_us: float) -> None:
        """HIL_STATE_QUATERNION every ``interval_us`` of simulated time [us], from the
        newest sample on; 0: every sample; negative: off."""
        if interval_us < 0:
            self._gt_interval_us = None
            log.info("ground truth (HIL_STATE_QUATERNION) off")
        else:
            self._gt_interval_us = interval_us if interval_us > 0 else self._clock.period_us
            self._gt_next_us = self._clock.time_us()
            log.info("ground truth (HIL_STATE_QUATERNION) every %.0f us of sim time",
                     self._gt_interval_us)

    def send_ground_truth(self) -> None:
        """One HIL_STATE_QUATERNION now, stamped with the newest sample's time."""
        self._out.send(self._ground_truth_frame(self._clock.time_us()))

    def _send_sensor(self, buf: bytes) -> None:
        """Send a sensor datagram (or lose it, with the ``drop_rate`` test aid)."""
        if not self._loss.lose_sent():
            self._out.send(buf)

    def _gps_frame(self, t_us: int, gps: GpsReading) -> bytes:
        g = hil_gps(t_us, gps)
        if self._fast:
            return self._out.frame(GPS.id, GPS.crc_extra, pack_hil_gps(g))
        return self._out.pack(mavlink.MAVLink_hil_gps_message(
            g.time_usec, g.fix_type, g.lat, g.lon, g.alt, g.eph, g.epv, g.vel, g.vn, g.ve,
            g.vd, g.cog, g.satellites_visible, g.id, g.yaw))

    def _ground_truth_frame(self, t_us: int) -> bytes:
        plant = self._plant
        f = hil_state_quaternion_fields(t_us, plant.state, plant.specific_force_frd_m_s2(),
                                        self._projection, plant.wind_ned_m_s)
        self._stats.ground_truth_sent += 1
        if self._fast:
            return self._out.frame(GROUND_TRUTH.id, GROUND_TRUTH.crc_extra, GT_PACK(*f))
        return self._out.pack(mavlink.MAVLink_hil_state_quaternion_message(
            f[0], f[1:5], *f[5:]))

    def _battery_frame(self, battery: Battery) -> bytes:
        b = battery_status(battery.reading(), battery.spec)
        self._stats.battery_sent += 1
        if self._fast:
            return self._out.frame(BATTERY.id, BATTERY.crc_extra, pack_battery_status(b))
        return self._out.pack(mavlink.MAVLink_battery_status_message(*b))
