"""Which control law flies: selection (``CTRL_LAW``), bumpless switching, fallback.

The PID controller (:class:`firmware_py.control.Controller`, the ``report`` and
``default`` gain sets) is always there; another law is built when it is selected, from
the flight controller's own vehicle configuration and that law's parameters. Rules:

- On the ground (not flying) any law that can be built is switched to at once.
- In flight a switch is made only if it can be bumpless: the new law must be ready
  (``ready`` True where a law has it, e.g. a filter that has converged), it takes over
  from the output in force (``seed(u)`` where the law has it), and the output is
  cross-faded from the old law's to the new law's over ``LawParams.blend_s`` while both
  run, so the motors see no step.
- A law that cannot be built (:class:`~firmware_py.laws.LawDesignError`, a bad
  parameter) is refused with its reason and the law in force stays.
- A law that raises or returns a non-finite output while flying is dropped at once for
  the PID (reset, so it starts from the hover feed-forward), with a CRITICAL message.

Messages go to ``announce(severity, text)`` (the commander's status texts). The active
law is :attr:`LawSelector.law`; on the PID it is the PID controller itself, so the PID
cycle pays nothing for the selector.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

from quadbase.units import param

from ..commander_types import Severity
from ..config import VehicleConfig
from . import LawDesignError, LawKind

__all__ = ["LawFactory", "LawParams", "LawSelector"]

_isfinite = math.isfinite

LawFactory = Callable[[VehicleConfig, Any], Any]
"""Builds a law from (vehicle, that law's params or None); raises LawDesignError."""


@dataclass(frozen=True)
class LawParams:
    """Control-law selection (``CTRL_*``).

    Attributes
    ----------
    law : LawKind
        The law that flies (0 PID, 1 LQR, 2 LQG, 3 MPC, 4 SMC).
    blend_s : float
        Cross-fade time of a switch in flight [s].
    """

    law: LawKind = param(LawKind.PID, "-", "control law that flies")
    blend_s: float = param(0.5, "s", "cross-fade time of a law switch in flight",
                           lo=0.0, hi=5.0)

    def __post_init__(self) -> None:
        if not isinstance(self.law, LawKind):
            try:
                object.__setattr__(self, "law", LawKind(self.law))
            except ValueError:
                raise ValueError(f"law: {self.law!r} is no control law "
                                 f"({', '.join(f'{k.value} {k.name}' for k in LawKind)})"
                                 ) from None
        b = self.blend_s
        if isinstance(b, bool) or not isinstance(b, (int, float)) or not 0.0 <= b <= 5.0:
            raise ValueError(f"blend_s: must be in [0, 5] s, got {b!r}")


class _Blend:
    """Two laws run side by side; the output moves from the first's to the second's."""

    __slots__ = ("old", "new", "elapsed_s", "duration_s")

    def __init__(self, old: Any, new: Any, duration_s: float) -> None:
        self.old, self.new = old, new
        self.elapsed_s = 0.0
        self.duration_s = duration_s

    def update(self, *args: Any) -> tuple[float, float, float, float]:
        a = self.old.update(*args)
        b = self.new.update(*args)
        self.elapsed_s += args[5]
        w = min(self.elapsed_s / self.duration_s, 1.0)
        return (a[0] + w * (b[0] - a[0]), a[1] + w * (b[1] - a[1]),
                a[2] + w * (b[2] - a[2]), a[3] + w * (b[3] - a[3]))

    @property
    def done(self) -> bool:
        return self.elapsed_s >= self.duration_s


class LawSelector:
    """Holds the PID controller and the law that flies.

    Parameters
    ----------
    vehicle : VehicleConfig
        The flight controller's vehicle configuration (laws are designed from it).
    pid : Controller
        The PID controller (always available; the fallback).
    factories : mapping LawKind -> LawFactory
        How to build each other law; a kind without one is "not available".
    announce : callable (Severity, str) -> None
        Where status texts go.
    params : LawParams, optional
    law_params : mapping LawKind -> params dataclass, optional
        Each law's parameters (None: the law's defaults).
    """

    def __init__(self, vehicle: VehicleConfig, pid: Any,
                 factories: Mapping[LawKind, LawFactory],
                 announce: Callable[[Severity, str], None],
                 params: LawParams | None = None,
                 law_params: Mapping[LawKind, Any] | None = None) -> None:
        self.vehicle = vehicle
        self.pid = pid
        self.factories = dict(factories)
        self._announce = announce
        self.params = params or LawParams()
        self.law_params: dict[LawKind, Any] = dict(law_params or {})
        self.kind = LawKind.PID
        self.law: Any = pid
        self._blend: _Blend | None = None
        self._last_u: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
        self.fallbacks = 0
        if self.params.law is not LawKind.PID:
            reason = self.select(self.params.law, flying=False)
            if reason:
                raise LawDesignError(reason)

    # Selection ---------------------------------------------------------------------
    def available(self) -> tuple[LawKind, ...]:
        """The laws that can be selected (PID and every kind with a factory)."""
        return (LawKind.PID, *sorted(self.factories))

    def build(self, kind: LawKind) -> Any:
        """A new instance of ``kind`` for the vehicle (the PID: the PID controller).

        Raises
        ------
        LawDesignError
            The law is not available here or cannot be designed (the reason says why).
        """
        if kind is LawKind.PID:
            return self.pid
        factory = self.factories.get(kind)
        if factory is None:
            raise LawDesignError(f"{kind.name} is not available in this build")
        try:
            return factory(self.vehicle, self.law_params.get(kind))
        except LawDesignError:
            raise
        except (ValueError, ArithmeticError, TypeError) as exc:
            raise LawDesignError(f"{kind.name} design failed: {exc}") from exc

    def select(self, kind: LawKind, *, flying: bool) -> str:
        """Switch to ``kind``; return "" when done, else the reason it was refused
        (the law in force then stays). See the module docstring for the rules."""
        kind = LawKind(kind)
        if kind is self.kind and self._blend is None:
            return ""
        try:
            new = self.build(kind)
        except LawDesignError as exc:
            return f"{kind.name} refused: {exc}"
        if not flying:
            self._install(kind, new)
            self._announce(Severity.INFO, f"Control law {kind.name}")
            return ""
        if not getattr(new, "ready", True):
            return f"{kind.name} refused in flight: not ready"
        old = self._blend.new if self._blend is not None else self.law
        if new is self.pid:
            self.pid.reset()
        seed = getattr(new, "seed", None)
        if seed is not None:
            seed(self._last_u)
        self.kind = kind
        self.params = _with_law(self.params, kind)
        if self.params.blend_s > 0.0:
            self._blend = _Blend(old, new, self.params.blend_s)
        else:
            self._blend = None
            self.law = new
        self._announce(Severity.INFO, f"Control law {kind.name} (in flight, "
                       f"{self.params.blend_s:g} s blend)")
        return ""

    def redesign(self, kind: LawKind, params: Any, *, flying: bool) -> str:
        """New parameters for ``kind``: kept, and if ``kind`` flies, the law is rebuilt
        with them (in flight through a bumpless switch). Returns "" or the reason the
        design was refused (the old parameters then stay)."""
        old = self.law_params.get(kind)
        self.law_params[kind] = params
        if kind is not self.kind or kind is LawKind.PID:
            try:
                self.build(kind)  # check that it can be designed
            except LawDesignError as exc:
                self.law_params[kind] = old
                return str(exc)
            return ""
        try:
            new = self.build(kind)
        except LawDesignError as exc:
            self.law_params[kind] = old
            return str(exc)
        if flying:
            seed = getattr(new, "seed", None)
            if seed is not None:
                seed(self._last_u)
            self._blend = _Blend(self._current(), new, max(self.params.blend_s, 1e-3))
        else:
            self._install(kind, new)
        return ""

    def _current(self) -> Any:
        return self._blend.new if self._blend is not None else self.law

    def _install(self, kind: LawKind, law: Any) -> None:
        self.kind = kind
        self.params = _with_law(self.params, kind)
        self._blend = None
        self.law = law
        law.reset()

    # The cycle -----------------------------------------------------------------------
    @property
    def guarded(self) -> bool:
        """True while the cycle must call :meth:`update` (another law than the PID, or
        a blend); False: it may call :attr:`law` (the PID controller) directly."""
        return self.law is not self.pid or self._blend is not None

    def observe(self, sample: Any) -> None:
        """Raw sensors for the laws that want them (before :meth:`update`)."""
        for law in self._running():
            if getattr(law, "wants_sensors", False):
                law.observe(sample)

    def update(self, *args: Any) -> tuple[float, float, float, float]:
        """U1..U4 from the law in force (arguments as ``Controller.update``); never
        non-finite: a law that fails hands over to the PID within the cycle."""
        blend = self._blend
        try:
            u = blend.update(*args) if blend is not None else self.law.update(*args)
            ok = _isfinite(u[0] + u[1] + u[2] + u[3])
            why = "" if ok else f"non-finite output {tuple(u)}"
        except (ArithmeticError, ValueError, TypeError, IndexError) as exc:
            ok, why = False, f"{type(exc).__name__}: {exc}"
        if not ok:
            return self._fall_back(why, args)
        if blend is not None and blend.done:
            self._blend = None
            self.law = blend.new
        self._drain_events()
        self._last_u = u
        return u

    def _fall_back(self, why: str, args: tuple) -> tuple[float, float, float, float]:
        failed = self.kind
        self.fallbacks += 1
        self._blend = None
        self._install(LawKind.PID, self.pid)
        self._announce(Severity.CRITICAL, f"Control law {failed.name} failed ({why}): "
                       "PID takes over")
        u = self.pid.update(*args)
        self._last_u = u
        return u

    def _running(self) -> tuple[Any, ...]:
        blend = self._blend
        return (blend.old, blend.new) if blend is not None else (self.law,)

    def _drain_events(self) -> None:
        for law in self._running():
            events = getattr(law, "events", None)
            if events:
                for severity, text in events:
                    self._announce(severity, text)
                events.clear()

    def reset(self) -> None:
        """Every law at rest (on the ground); an unfinished blend completes."""
        blend = self._blend
        if blend is not None:
            self._blend = None
            self.law = blend.new
        self.pid.reset()
        if self.law is not self.pid:
            self.law.reset()
        self._last_u = (0.0, 0.0, 0.0, 0.0)


def _with_law(params: LawParams, kind: LawKind) -> LawParams:
    return params if params.law is kind else LawParams(kind, params.blend_s)
