"""Control laws: what turns the commander's set-points and the estimate into U1..U4.

Every law has the interface of the PID :class:`firmware_py.control.Controller`, so the
cycle calls any of them the same way (PX4's rate controller beside its module: the law
is a small class, the flight controller reads inputs, calls it and mixes)::

    u1_n, u2_nm, u3_nm, u4_nm = law.update(
        sp, euler_rad, rates_frd_rad_s, altitude_m, climb_rate_m_s, dt_s, limits)
    law.reset()

``sp`` is a :class:`~firmware_py.control.Setpoint`; ``euler_rad`` (roll, pitch, yaw)
and ``rates_frd_rad_s`` the attitude estimate; ``altitude_m`` (up) and
``climb_rate_m_s`` the altitude estimate; ``limits`` the
:class:`~firmware_py.mixer.SaturationFlags` of the last mixer output (or None), for the
law's anti-windup. The result is the collective thrust [N, up] and the body torques
[N m, FRD] the mixer allocates; a law never returns a NaN (the selector checks anyway).

Optional members a law may have:

``observe(sample)``
    The cycle's :class:`~firmware_py.messages.IntakeResult` (raw sensors), called before
    :meth:`update` by laws with ``wants_sensors = True`` (LQG's Kalman filter).
``seed(u)``
    Take over in flight from another law whose last output was ``u`` (U1..U4): set the
    law's integrators so that its output continues from ``u`` (bumpless transfer).
``events``
    A list of ``(Severity, text)`` the law raised (a solver that missed its deadline and
    fell back, a design that failed); the selector drains it into STATUSTEXTs.

A law is built from the flight controller's own vehicle configuration
(:class:`~firmware_py.config.VehicleConfig`, never the plant's airframe) and its
parameter dataclass; a design that cannot be made for that vehicle raises
:class:`LawDesignError`, and the selector stays with (or falls back to) the PID.
"""

from __future__ import annotations

from enum import IntEnum
from typing import Protocol

__all__ = ["ControlLaw", "LawDesignError", "LawKind", "LAW_NAMES"]


class LawKind(IntEnum):
    """The control laws (``CTRL_LAW``)."""

    PID = 0
    LQR = 1
    LQG = 2
    MPC = 3
    SMC = 4


LAW_NAMES: dict[str, LawKind] = {k.name.lower(): k for k in LawKind}
"""Command-line names (``--controller pid|lqr|lqg|mpc|smc``)."""


class LawDesignError(ValueError):
    """A law cannot be designed for the configured vehicle or parameters (a Riccati
    equation without a stabilising solution, an infeasible constraint set, a NaN)."""


class ControlLaw(Protocol):
    """The interface every law has (see the module docstring)."""

    name: str

    def update(self, sp, euler_rad, rates_frd_rad_s, altitude_m: float,
               climb_rate_m_s: float, dt_s: float,
               limits=None) -> tuple[float, float, float, float]: ...

    def reset(self) -> None: ...
