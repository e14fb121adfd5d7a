"""Motors and ESCs: command -> rotor-speed set-point -> first-order lag, saturated.

An ESC command ``c`` in [0, 1] maps to a rotor-speed set-point

* linear in speed (default): ``w_set = w_min + c (w_max_eff - w_min)``;
* linear in thrust (``Airframe.thrust_linear_esc``):
  ``w_set = sqrt(w_min^2 + c (w_max_eff^2 - w_min^2))``;

where ``w_max_eff`` is the maximum speed the battery voltage allows. A command of
exactly 0 (or motors off) stops the rotor. The rotor follows its set-point with a first
order lag, solved exactly for a set-point held over a step:
``w(t) = w_set + (w0 - w_set) exp(-t / tau)``, so the speed is known in closed form at
any time inside the step (the integrator uses that at its stage times). Rotors spin one
way only: set-points are saturated to [w_min, w_max_eff] (0 when stopped).

What the rotor speeds produce (thrust ``b w^2``, torques) is :mod:`simulator.rotors`.
"""

from __future__ import annotations

import math

__all__ = ["MotorBank"]


class MotorBank:
    """The rotors' speed dynamics for one airframe.

    Parameters
    ----------
    n : int
        Number of rotors.
    time_constant_s : float
        First-order lag time constant [s].
    speed_min_rad_s, speed_max_rad_s : float
        Spinning range [rad/s] (``speed_max_rad_s`` at full battery voltage).
    thrust_linear : bool
        ESC mapping, see the module docstring.
    """

    def __init__(
        self,
        n: int,
        time_constant_s: float,
        speed_min_rad_s: float,
        speed_max_rad_s: float,
        thrust_linear: bool = False,
    ) -> None:
        self.n = n
        self.tau_s = float(time_constant_s)
        self.w_min = float(speed_min_rad_s)
        self.w_max = float(speed_max_rad_s)
        self.thrust_linear = bool(thrust_linear)
        self._decay_cache: tuple[float, float, float] = (-1.0, 0.0, 0.0)

    def check_esc(self, commands) -> tuple[float, ...]:
        """Validated ESC commands, saturated to [0, 1]; NaN raises ValueError.

        A NaN command is refused, never turned into a speed.
        """
        if len(commands) != self.n:
            raise ValueError(f"esc commands need {self.n} values, got {len(commands)}")
        out = []
        for c in commands:
            c = float(c)
            if c != c:
                raise ValueError("esc command is NaN")
            out.append(0.0 if c <= 0.0 else (1.0 if c > 1.0 else c))
        return tuple(out)

    def setpoints_from_esc(self, commands, voltage_ratio: float = 1.0) -> list[float]:
        """Rotor speed set-points [rad/s] for checked ESC commands (see :meth:`check_esc`).

        ``voltage_ratio`` is battery voltage over full-charge voltage; it scales the
        reachable maximum speed. A command of 0 stops the rotor.
        """
        w_min = self.w_min
        w_top = max(w_min, self.w_max * voltage_ratio)
        if self.thrust_linear:
            lo, span = w_min * w_min, w_top * w_top - w_min * w_min
            return [math.sqrt(lo + c * span) if c > 0.0 else 0.0 for c in commands]
        span = w_top - w_min
        return [w_min + c * span if c > 0.0 else 0.0 for c in commands]

    def saturate_speeds(self, speeds, voltage_ratio: float = 1.0) -> list[float]:
        """Direct rotor-speed commands [rad/s], saturated to [w_min, w_max_eff].

        A speed of 0 stops the rotor; negative speeds are refused because the rotors
        spin one way only (see the module docstring).
        """
        if len(speeds) != self.n:
            raise ValueError(f"rotor speed commands need {self.n} values, got {len(speeds)}")
        w_top = max(self.w_min, self.w_max * voltage_ratio)
        out = []
        for w in speeds:
            w = float(w)
            if not math.isfinite(w):
                raise ValueError(f"rotor speed command must be finite, got {w}")
            if w < 0.0:
                raise ValueError(f"rotor speed command must not be negative, got {w}")
            out.append(0.0 if w == 0.0 else min(max(w, self.w_min), w_top))
        return out

    def decay(self, dt_s: float) -> tuple[float, float]:
        """``(exp(-dt/2/tau), exp(-dt/tau))``, cached for a repeated dt."""
        cached_dt, half, full = self._decay_cache
        if cached_dt != dt_s:
            half = math.exp(-0.5 * dt_s / self.tau_s)
            full = half * half
            self._decay_cache = (dt_s, half, full)
        return half, full
