"""Several vehicles on one machine: the ports, system id and seed of instance I.

This follows PX4's multi-instance SITL (``sitl_multiple_run.sh`` starts ``px4 -i I``;
its ``px4-rc.mavlink`` and simulator bridge offset the ports by the instance): instance
I has MAVLink system id I + 1, its plant on UDP 4560 + I, its flight controller's
ground-station socket on 18570 + I and API socket on 14580 + I, API telemetry to
14540 + I (one MAVSDK program per vehicle), and the ground-station telemetry of every
instance to the same 14550, so that one QGroundControl or MAVProxy sees them all.
Instance 0 is the single vehicle of every earlier release, port for port.

`instance_ports` is the arithmetic (pure); `InstanceParser` gives an argparse option a
default that depends on ``--instance`` while an explicit value still wins.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from .process_args import OneLineErrorParser

__all__ = ["MAX_INSTANCE", "BasePorts", "InstanceParser", "InstancePorts", "add_instance",
           "instance_number", "instance_ports"]

MAX_INSTANCE = 254
"""The last instance: its system id, 255, is MAVLink's largest."""


@dataclass(frozen=True)
class BasePorts:
    """The ports of instance 0 (PX4's defaults), from which the others are offset.

    Attributes
    ----------
    sim_port : int
        The plant's UDP port (4560).
    gcs_bind_port : int
        The flight controller's ground-station socket (18570).
    gcs_port : int
        Where ground-station telemetry goes (14550; the same for every instance).
    api_bind_port : int
        The flight controller's API socket (14580).
    api_port : int
        Where API (MAVSDK) telemetry goes (14540).
    sysid : int
        The system id of instance 0 (1).
    seed : int
        The sensor-noise seed of instance 0 (1).
    """

    sim_port: int = 4560
    gcs_bind_port: int = 18570
    gcs_port: int = 14550
    api_bind_port: int = 14580
    api_port: int = 14540
    sysid: int = 1
    seed: int = 1


@dataclass(frozen=True)
class InstancePorts:
    """What instance ``instance`` uses (see the module docstring); ports are UDP."""

    instance: int
    sysid: int
    seed: int
    sim_port: int
    gcs_bind_port: int
    gcs_port: int
    api_bind_port: int
    api_port: int


def instance_ports(instance: int, base: BasePorts | None = None) -> InstancePorts:
    """The system id, seed and ports of instance ``instance`` (0, 1, ...).

    Every port but ``gcs_port`` (shared) and the system id and seed are ``base``'s plus
    the instance.

    Raises
    ------
    ValueError
        ``instance`` negative or not an integer, a system id past 255 or a port past
        65535 (named).
    """
    b = base or BasePorts()
    if isinstance(instance, bool) or not isinstance(instance, int) or instance < 0:
        raise ValueError(f"instance must be an integer >= 0, got {instance!r}")
    sysid = b.sysid + instance
    if not 1 <= sysid <= 255:
        raise ValueError(f"instance {instance}: system id {sysid} is outside 1..255")
    ports = {"sim_port": b.sim_port + instance, "gcs_bind_port": b.gcs_bind_port + instance,
             "gcs_port": b.gcs_port, "api_bind_port": b.api_bind_port + instance,
             "api_port": b.api_port + instance}
    for name, port in ports.items():
        if not 1 <= port <= 65535:
            raise ValueError(f"instance {instance}: {name} {port} is outside 1..65535")
    return InstancePorts(instance=instance, sysid=sysid, seed=b.seed + instance, **ports)


def instance_number(text: str) -> int:
    """``--instance``'s type: a whole number 0..:data:`MAX_INSTANCE`."""
    try:
        value = int(text)
    except ValueError:
        value = -1
    if not 0 <= value <= MAX_INSTANCE:
        raise argparse.ArgumentTypeError(
            f"must be an integer 0..{MAX_INSTANCE}, got {text!r}")
    return value


def add_instance(p: argparse.ArgumentParser, help_text: str) -> None:
    """``--instance I`` (default 0: the single vehicle's ports)."""
    p.add_argument("--instance", type=instance_number, default=0, metavar="I",
                   help=help_text)


class InstanceParser(OneLineErrorParser):
    """`OneLineErrorParser` whose options may take their default from ``--instance``.

    An option added with :meth:`add_per_instance` has no default of its own: when the
    command line does not give it, it gets ``per_instance(args.instance)`` after the
    parse (so ``--instance 2 --port 5000`` keeps 5000).
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._per_instance: dict[str, Callable[[int], Any]] = {}

    def add_per_instance(self, *flags: str, per_instance: Callable[[int], Any],
                         **kwargs: Any) -> argparse.Action:
        """``add_argument(*flags, **kwargs)`` with the default ``per_instance(I)``."""
        action = self.add_argument(*flags, default=None, **kwargs)
        self._per_instance[action.dest] = per_instance
        return action

    def parse_known_args(self, args: Sequence[str] | None = None,  # type: ignore[override]
                         namespace: argparse.Namespace | None = None,
                         ) -> tuple[argparse.Namespace, list[str]]:
        ns, extra = super().parse_known_args(args, namespace)
        instance = getattr(ns, "instance", 0)
        for dest, default in self._per_instance.items():
            if getattr(ns, dest, None) is None:
                setattr(ns, dest, default(instance))
        return ns, extra
