"""What the flight controller counts as healthy: the source of SYS_STATUS's health bits.

PX4's meaning of ``onboard_control_sensors_health``: a bit is set while that part works
as the vehicle needs it, and is cleared by what the flight controller itself found
wrong. :func:`vehicle_health` combines what the stages of the cycle know:

* a sensor is unhealthy while the intake marks it so (rejected samples, timeouts, see
  :mod:`firmware_py.intake`); the barometer also while the altitude filter has fallen
  back to the GPS climb rate (it is not used);
* the AHRS (the attitude estimate) until it has converged, and while the IMU is
  unhealthy (the attitude is then no longer propagated);
* the motor outputs once the failure detector named a failed motor, attitude
  stabilisation and rate control once it confirmed a loss of control (both until the
  detector is reset, i.e. the vehicle disarms: the next flight starts healthy);
* every sensor and the AHRS while the plant is lost: the intake sees only the samples
  that arrive, so the shell, which watches the stream in wall time, says so
  (:meth:`firmware_py.loop.FlightController.set_sim_lost`).

Pure: no I/O, no clock.
"""

from __future__ import annotations

from dataclasses import dataclass

from .failure_detector import DetectorStatus, FailureKind
from .messages import SensorHealth

__all__ = ["VehicleHealth", "vehicle_health"]


@dataclass(frozen=True, slots=True)
class VehicleHealth:
    """Health of each part SYS_STATUS reports (True: healthy).

    Attributes
    ----------
    gyro, accel, mag, baro, gps : bool
        The sensors.
    ahrs : bool
        The attitude estimate.
    motors : bool
        The motor outputs (no failed motor detected this flight).
    attitude_control : bool
        Attitude stabilisation and rate control (no loss of control detected this
        flight).
    sim_lost : bool
        The plant's sensor stream is lost (the reason the sensors are unhealthy).
    """

    gyro: bool
    accel: bool
    mag: bool
    baro: bool
    gps: bool
    ahrs: bool
    motors: bool
    attitude_control: bool
    sim_lost: bool = False

    @property
    def unhealthy(self) -> tuple[str, ...]:
        """Names of the unhealthy parts, in field order (``("gyro", "ahrs")``)."""
        names = ("gyro", "accel", "mag", "baro", "gps", "ahrs", "motors", "attitude_control")
        return tuple(n for n in names if not getattr(self, n))


def vehicle_health(sensors: SensorHealth, *, ahrs_converged: bool, baro_in_use: bool,
                   failures: DetectorStatus, sim_lost: bool) -> VehicleHealth:
    """The health of each part from what the cycle's stages know (see the module notes).

    Parameters
    ----------
    sensors : SensorHealth
        The intake's per-sensor health.
    ahrs_converged : bool
        The attitude filter has converged.
    baro_in_use : bool
        The altitude filter uses the barometer (False in its GPS climb-rate fallback).
    failures : DetectorStatus
        The failure detector's detections of this flight.
    sim_lost : bool
        The shell has lost the plant's sensor stream.
    """
    live = not sim_lost
    gyro, accel = live and sensors.gyro.healthy, live and sensors.accel.healthy
    motor_failed = loss_of_control = False
    for d in failures.detections:
        motor_failed |= d.kind is FailureKind.MOTOR_FAILURE
        loss_of_control |= d.kind is FailureKind.LOSS_OF_CONTROL
    return VehicleHealth(
        gyro=gyro, accel=accel, mag=live and sensors.mag.healthy,
        baro=live and sensors.baro.healthy and baro_in_use,
        gps=live and sensors.gps.healthy, ahrs=ahrs_converged and gyro and accel,
        motors=not motor_failed, attitude_control=not loss_of_control, sim_lost=sim_lost)
