"""The AUTOTUNE mode in the flight controller: its core (`firmware_py.autotune`) fed
from the control cycle, its gains pushed into the running controller.

:class:`~firmware_py.loop.FlightController` calls :meth:`AutotuneFlight.watch` each
cycle in AUTOTUNE or while a tune is open, :meth:`AutotuneFlight.setpoint` for the
mode's set-point in the air and :meth:`AutotuneFlight.observe` with the controller's
output. A tune starts when AUTOTUNE is first flown in the air; it ends on disarm
(finished gains kept in AUTOTUNE, else the start's back) or when the mode is left (the
start's gains back).
"""

from __future__ import annotations

import math
from typing import Any

from .autotune import AutotuneCore, AutotuneParams
from .commander_types import FlightMode
from .control import GainSet, Setpoint

__all__ = ["AutotuneFlight"]

_AUTOTUNE = FlightMode.AUTOTUNE


class AutotuneFlight:
    """See the module docstring.

    Parameters
    ----------
    fc : firmware_py.loop.FlightController
        The owner (not imported: the loop imports this module).
    """

    def __init__(self, fc: Any) -> None:
        self.fc = fc
        self.core = AutotuneCore()
        self.session = False
        """A tune was started and has not ended (the mode still flown, or armed)."""
        self._command = (0.0, 0.0, 0.0, 0.0)

    @property
    def params(self) -> AutotuneParams:
        """AUTOTUNE_* (read every cycle)."""
        return self.core.params

    @params.setter
    def params(self, new: AutotuneParams) -> None:
        self.core.params = new

    def reset(self) -> None:
        self.core = AutotuneCore(self.core.params)
        self.session = False

    def watch(self, status: Any) -> None:
        """End an open tune on disarm or when the mode is left."""
        if not self.session:
            return
        if not status.armed or status.mode is not _AUTOTUNE:
            gains, events = self.core.finish(keep=not status.armed
                                             and status.mode is _AUTOTUNE)
            self.session = False
            self._push(gains)
            self._say(events)

    def setpoint(self, status: Any, att: Any, alt: Any, dt_s: float) -> Setpoint:
        """AUTOTUNE's set-point this cycle (starting the tune on its first)."""
        fc = self.fc
        if not self.session:
            self.session = True
            self._command = (0.0, 0.0, 0.0, 0.0)
            self._say(self.core.start(fc.controller.gains, alt.altitude_m, att.yaw_rad,
                                      fc.intake.params.dt_nominal_s))
        step = self.core.update(dt_s, (att.roll_rad, att.pitch_rad, att.yaw_rad),
                                att.rates_frd_rad_s, alt.altitude_m, alt.climb_rate_m_s,
                                self._command)
        self._push(step.gains)
        self._say(step.events)
        if step.aborted:
            fc.commander.request_mode(FlightMode.ALT_HOLD)
            fc._commander_due = True
        return step.setpoint

    def observe(self, u: tuple[float, float, float, float], att: Any) -> None:
        """The controller's output (U1 [N], U2..U4 [N m]) as commanded accelerations."""
        v = self.fc.vehicle
        ixx, iyy, izz = v.inertia_diag_kg_m2
        tilt = math.cos(att.roll_rad) * math.cos(att.pitch_rad)
        self._command = (u[1] / ixx, u[2] / iyy, u[3] / izz,
                         u[0] * tilt / v.mass_kg - v.gravity_m_s2)

    def _push(self, gains: GainSet | None) -> None:
        if gains is not None and gains is not self.fc.controller.gains:
            self.fc.controller.retune(gains)

    def _say(self, events: tuple) -> None:
        for severity, text in events:
            self.fc.commander.announce(severity, text)
        if events:
            self.fc._commander_due = True

