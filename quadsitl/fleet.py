"""Several vehicles at once: ``quadsitl up --vehicles N``.

Each vehicle is one `quadsitl.stack.Stack` (a plant and a flight-controller process)
configured as PX4's multi-instance SITL configures instance I (`quadbase.instances`):
system id, seed and every port but the shared ground-station one offset by I from the
base values the options give. Each stands at its own spawn point, north and east of the
site's home (the plant's ``--home`` moved by that offset with `quadbase.geo`), on a grid
(`spawn_grid`) or from a file (`load_spawn_file`).

`Fleet` starts them one after the other (each plant, then its flight controller, says
"ready" before the next starts), watches them all, and stops them all at once with the
bounded waits of `Stack.stop`: a stop signal, or one process that exits on its own,
ends every vehicle.
"""

from __future__ import annotations

import csv
import io
import math
import sys
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path

from quadbase.geo import PX4_HOME, LocalProjection
from quadbase.instances import BasePorts, instance_ports

from .stack import Redirect, Stack, StackConfig

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

__all__ = ["MAX_SPAWN_OFFSET_M", "Fleet", "Spawn", "SpawnError", "fleet_configs",
           "load_spawn_file", "spawn_grid", "spawn_home"]

MAX_SPAWN_OFFSET_M = 10_000.0
"""The farthest a spawn point may lie from home [m] (north or east): the flat local
frame of a vehicle is only good for a few km."""


class SpawnError(ValueError):
    """A spawn file that cannot be read or holds a bad position (one line, naming it)."""


@dataclass(frozen=True)
class Spawn:
    """Where one vehicle starts, from the site's home point.

    Attributes
    ----------
    north_m, east_m : float
        Offset north and east of home [m].
    """

    north_m: float = 0.0
    east_m: float = 0.0


def spawn_grid(n: int, spacing_m: float) -> list[Spawn]:
    """``n`` spawn points on a square grid ``spacing_m`` apart, row by row.

    The grid has ``ceil(sqrt(n))`` columns running east; rows step north. Vehicle 0 is at
    home.

    Raises
    ------
    ValueError
        ``n`` < 1, or ``spacing_m`` not a finite number > 0.
    """
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ValueError(f"vehicles: must be an integer >= 1, got {n!r}")
    if not (math.isfinite(spacing_m) and spacing_m > 0.0):
        raise ValueError(f"spacing: must be a finite number of metres > 0, got {spacing_m!r}")
    columns = math.isqrt(n - 1) + 1
    return [Spawn(north_m=(i // columns) * spacing_m, east_m=(i % columns) * spacing_m)
            for i in range(n)]


def spawn_home(spawn: Spawn, home: Sequence[float] = PX4_HOME) -> tuple[float, float, float]:
    """The plant's home (latitude, longitude [deg], altitude AMSL [m]) for ``spawn``:
    ``home`` moved north and east by its offset, on the ground."""
    return LocalProjection(*home).to_geodetic(spawn.north_m, spawn.east_m, 0.0)


def load_spawn_file(path: str | Path) -> list[Spawn]:
    """The spawn points of a file, one per vehicle, in order.

    TOML (``.toml``)::

        [[vehicle]]
        north_m = 0.0
        east_m = 0.0

        [[vehicle]]
        north_m = 5.0
        east_m = -2.5

    CSV (any other name): one ``north_m,east_m`` row per vehicle, an optional header
    row ``north_m,east_m``, ``#`` comments and blank lines ignored.

    Raises
    ------
    SpawnError
        The file cannot be read, is empty, or a position is missing, not a number, not
        finite or farther than :data:`MAX_SPAWN_OFFSET_M` (the message names the file and
        the vehicle or line).
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise SpawnError(f"spawn file {p}: cannot read it: {exc}") from None
    rows = _toml_rows(text, p) if p.suffix.lower() == ".toml" else _csv_rows(text, p)
    if not rows:
        raise SpawnError(f"spawn file {p}: no positions (one north_m, east_m per vehicle)")
    return [_spawn(p, where, north, east) for where, north, east in rows]


def _toml_rows(text: str, p: Path) -> list[tuple[str, object, object]]:
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SpawnError(f"spawn file {p}: not TOML: {exc}") from None
    extra = set(data) - {"vehicle"}
    if extra:
        raise SpawnError(f"spawn file {p}: unknown key {sorted(extra)[0]!r} (expected "
                         "[[vehicle]] tables of north_m, east_m)")
    vehicles = data.get("vehicle", [])
    if not isinstance(vehicles, list) or not all(isinstance(t, dict) for t in vehicles):
        raise SpawnError(f"spawn file {p}: 'vehicle' must be an array of tables ([[vehicle]])")
    rows: list[tuple[str, object, object]] = []
    for k, table in enumerate(vehicles):
        where = f"vehicle {k + 1}"
        unknown = set(table) - {"north_m", "east_m"}
        if unknown:
            raise SpawnError(f"spawn file {p}: {where}: unknown key {sorted(unknown)[0]!r} "
                             "(north_m, east_m)")
        for key in ("north_m", "east_m"):
            if key not in table:
                raise SpawnError(f"spawn file {p}: {where}: {key} missing")
        rows.append((where, table["north_m"], table["east_m"]))
    return rows


def _csv_rows(text: str, p: Path) -> list[tuple[str, object, object]]:
    rows: list[tuple[str, object, object]] = []
    for number, cells in enumerate(csv.reader(io.StringIO(text)), start=1):
        cells = [c.strip() for c in cells]
        if not cells or not any(cells) or cells[0].startswith("#"):
            continue
        if not rows and [c.lower() for c in cells] == ["north_m", "east_m"]:
            continue  # the header
        if len(cells) != 2:
            raise SpawnError(f"spawn file {p}: line {number}: expected north_m,east_m, got "
                             f"{len(cells)} values")
        rows.append((f"line {number}", cells[0], cells[1]))
    return rows


def _spawn(p: Path, where: str, north: object, east: object) -> Spawn:
    values = []
    for name, raw in (("north_m", north), ("east_m", east)):
        try:
            if isinstance(raw, bool):
                raise TypeError
            value = float(raw)  # type: ignore[arg-type]
        except (TypeError, ValueError):
            raise SpawnError(f"spawn file {p}: {where}: {name} is not a number: "
                             f"{raw!r}") from None
        if not math.isfinite(value) or abs(value) > MAX_SPAWN_OFFSET_M:
            raise SpawnError(f"spawn file {p}: {where}: {name} {raw!r} must be finite and "
                             f"within {MAX_SPAWN_OFFSET_M:g} m of home")
        values.append(value)
    return Spawn(*values)


def _tlog_for(path: Path | None, sysid: int, many: bool) -> Path | None:
    """Vehicle ``sysid``'s tlog: ``path`` itself for one vehicle, else ``NAME-SYSID.tlog``."""
    if path is None or not many:
        return path
    return path.with_name(f"{path.stem}-{sysid}{path.suffix}")


def fleet_configs(base: StackConfig, spawns: Sequence[Spawn],
                  home: Sequence[float] = PX4_HOME) -> list[StackConfig]:
    """One `StackConfig` per spawn point: instance I is ``base`` with its system id, seed
    and ports (the ground-station one excepted) offset by I, and the plant's home moved
    to its spawn point (``home`` when the point is home itself).

    Raises
    ------
    ValueError
        A system id past 255 or a port past 65535 (named), or no spawn point.
    """
    if not spawns:
        raise ValueError("vehicles: at least one")
    b = BasePorts(sim_port=base.sim_port, gcs_bind_port=base.gcs_bind_port,
                  gcs_port=base.gcs_port, api_bind_port=base.api_bind_port,
                  api_port=base.api_port, sysid=base.sysid, seed=base.seed)
    out = []
    for i, spawn in enumerate(spawns):
        q = instance_ports(i, b)
        at_home = (spawn.north_m, spawn.east_m) == (0.0, 0.0) and tuple(home) == PX4_HOME
        out.append(replace(
            base, sysid=q.sysid, seed=q.seed, sim_port=q.sim_port,
            gcs_bind_port=q.gcs_bind_port, gcs_port=q.gcs_port,
            api_bind_port=q.api_bind_port, api_port=q.api_port,
            home=None if at_home else spawn_home(spawn, home),
            tlog=_tlog_for(base.tlog, q.sysid, len(spawns) > 1)))
    _check_distinct(out)
    return out


def _check_distinct(configs: Sequence[StackConfig]) -> None:
    """Refuse two sockets of the fleet on one port (base ports too close together)."""
    seen: dict[int, str] = {}
    for c in configs:
        for name in ("sim_port", "gcs_bind_port", "api_bind_port"):
            port = getattr(c, name)
            what = f"vehicle {c.sysid}'s {name.replace('_', ' ')}"
            if port in seen:
                raise ValueError(f"UDP port {port} would be both {seen[port]} and {what}: "
                                 "space the base ports at least the number of vehicles "
                                 "apart")
            seen[port] = what


class Fleet:
    """The stacks of several vehicles, started, watched and stopped together.

    Parameters
    ----------
    configs : sequence of StackConfig
        One per vehicle (`fleet_configs`).
    """

    def __init__(self, configs: Sequence[StackConfig]) -> None:
        self.stacks = [Stack(c) for c in configs]

    def start(self, stdout: Redirect = None, stderr: Redirect = None,
              cancel: Callable[[], bool] | None = None) -> bool:
        """Start every vehicle in turn (`Stack.start`); True when all serve, False when
        ``cancel()`` said True meanwhile. `quadsitl.stack.StartError` (its ``sysid``
        attribute set) if a process does not come up."""
        for stack in self.stacks:
            try:
                if not stack.start(stdout, stderr, cancel):
                    return False
            except Exception as exc:
                exc.sysid = stack.cfg.sysid  # type: ignore[attr-defined]
                raise
        return True

    def wait_any(self, timeout_s: float) -> tuple[Stack, str] | None:
        """The first (vehicle, child name) found exited within ``timeout_s``, or None."""
        end = time.monotonic() + timeout_s
        while True:
            for stack in self.stacks:
                for name, p in stack.procs.items():
                    if p.poll() is not None:
                        return stack, name
            if time.monotonic() >= end:
                return None
            time.sleep(min(0.1, max(0.0, end - time.monotonic())))

    def stop(self) -> list[dict[str, int]]:
        """Stop every vehicle at once (each `Stack.stop`, bounded, in a thread of its
        own); the exit codes, vehicle by vehicle."""
        codes: list[dict[str, int]] = [{} for _ in self.stacks]

        def stop_one(k: int) -> None:
            codes[k] = self.stacks[k].stop()

        threads = [threading.Thread(target=stop_one, args=(k,), name=f"stop vehicle {k}")
                   for k in range(len(self.stacks))]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        return codes
