"""Sweep specifications: which flights a sweep flies, read from TOML.

A sweep is a set of cases; each case is one in-process flight defined by its
``inputs`` (every value that defines the flight, its seed included: the flight is a
pure function of them) and named by ``case_id``, the first 16 hex digits of the SHA-256
of the inputs' canonical JSON. A specification::

    name = "robustness"                 # default: the file's stem
    description = "what the sweep asks" # optional
    sampling = "latin-hypercube"        # "grid" (default) | "latin-hypercube" | "random"
    count = 500                         # cases (latin-hypercube and random only)
    seed = 15                           # the sweep seed (default 0)

    [fixed]                             # values every case takes
    controller = "pid"

    [parameters]                        # the swept parameters
    scenario = ["report-altitude-step", "report-roll-step"]
    gains = ["report", "default"]
    mass_scale = { min = 0.8, max = 1.3 }
    wind_speed_m_s = { min = 0.0, max = 6.0 }
    turbulence = ["none", "light", "moderate"]

A swept parameter is a list of values, a range ``{ min = A, max = B }`` (a continuous
parameter; with ``sampling = "grid"`` it needs ``num = N``, N values from A to B), or
for ``seed`` ``{ start = S, count = N }`` (the seeds S .. S + N - 1). A parameter is
fixed or swept, not both; one not given takes its default.

Sampling. ``grid``: every combination of the swept lists, the last parameter varying
fastest (ranges need ``num``); ``count`` is not given. ``random``: ``count`` cases, each
parameter drawn independently (a range uniformly, a list one of its values with equal
chances). ``latin-hypercube``: ``count`` cases; each parameter's unit interval is cut
into ``count`` strata, each stratum used by exactly one case (in an order drawn per
parameter), so every range is covered evenly and each value of a list is used by
``count / len(list)`` cases, give or take one. The draws come from the sweep seed and
the parameter's name (adding a parameter leaves the others' columns as they were).

Parameters (:data:`PARAMETERS`; every value is checked against its range at load):

=================  =================================================  ============
name               meaning                                             default
=================  =================================================  ============
scenario           shipped scenario name or TOML path (required)       --
airframe           airframe preset or TOML path                        scenario's
                                                                       or report
gains              PID gain set: ``report`` or ``default``             scenario's
                                                                       or default
controller         control law (`firmware_py.laws.LAW_NAMES`)          pid
seed               sensor-noise and turbulence seed, 0 .. 2^32 - 1     derived
mass_scale         true mass over the configured one, 0.25 .. 4        1
inertia_scale      true inertia over the configured one, 0.25 .. 4     1
motor_efficiency   motor 0's thrust factor from the start, 0.01 .. 1   1
thrust_scale       true rotor thrust coefficient over the configured   1
                   one, 0.25 .. 4
wind_speed_m_s     mean wind [m/s], 0 .. 30                            0
wind_dir_deg       where the wind comes from [deg from north], 0..360  0
wind_north_m_s,    the mean wind as north and east components [m/s],   --
wind_east_m_s      -30 .. 30 (instead of speed and direction; the
                   case's inputs carry its speed and direction)
turbulence         Dryden level: none, light, moderate, severe         none
noise_scale        every sensor's noise std times this, 0 .. 20        1
=================  =================================================  ============

The flight controller always believes the nominal airframe: the scales perturb the
plant only (robustness). A wind of 0 m/s without turbulence is the scenario's own air.
Paths (scenario, airframe) are relative to the specification's folder. A case's seed,
unless the specification fixes or sweeps ``seed``, is derived from the sweep seed and
the case's index (:func:`derived_seed`): every case flies its own noise; fix ``seed``
to fly every case on the same noise.

Bad input (a TOML error, an unknown key, a value of the wrong type or out of its
range, an unknown scenario or airframe, zero cases, two cases with the same inputs)
raises :class:`SpecError`, one line naming the file and the key, before any flight.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import sys
import zlib
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

__all__ = ["PARAMETERS", "SAMPLINGS", "Case", "Parameter", "SpecError", "SweepSpec",
           "case_id", "derived_seed", "load_spec", "parse_spec", "shipped_specs"]

SAMPLINGS = ("grid", "latin-hypercube", "random")
GAIN_SETS = ("report", "default")
TURBULENCE_LEVELS = ("none", "light", "moderate", "severe")
SEED_MAX = 2**32 - 1
DERIVED_SEED_MODULUS = 2**32
"""Derived case seeds lie in 0 .. 2^32 - 1 (as a given seed)."""
IN_PROCESS_REALTIME_FACTOR = 15.0
"""Simulated seconds per wall second of an in-process flight on one core, still air
(measured about 20 on a loaded two-core machine; rounded down): for
:attr:`SweepSpec.estimated_case_s`."""
TURBULENCE_COST_FACTOR = 8.0
"""A turbulent flight's wall time over a still-air one's (the Dryden filters are
discretised again as the altitude changes; measured 8 to 11 on the 5 m step)."""
_TOP_KEYS = {"name", "description", "sampling", "count", "seed", "fixed", "parameters"}


class SpecError(ValueError):
    """A specification that cannot be flown; the message is one line naming the file
    and the key."""


@dataclass(frozen=True)
class Parameter:
    """One input of a case.

    Attributes
    ----------
    name : str
    kind : str
        ``"scenario"``, ``"airframe"``, ``"choice"``, ``"float"`` or ``"int"``.
    default : str, float, int or None
        None: resolved per case (scenario: required; airframe, gains: the scenario's
        suggestion; seed: derived).
    low, high : float
        Allowed range of a number (inclusive).
    choices : tuple of str
        Allowed values of a choice.
    unit : str
    doc : str
    """

    name: str
    kind: str
    default: str | float | int | None
    low: float = -math.inf
    high: float = math.inf
    choices: tuple[str, ...] = ()
    unit: str = ""
    doc: str = ""


def _law_names() -> tuple[str, ...]:
    from firmware_py.laws import LAW_NAMES

    return tuple(LAW_NAMES)


PARAMETERS: dict[str, Parameter] = {p.name: p for p in (
    Parameter("scenario", "scenario", None, doc="shipped scenario name or TOML path"),
    Parameter("airframe", "airframe", None, doc="airframe preset or TOML path"),
    Parameter("gains", "choice", None, choices=GAIN_SETS, doc="PID gain set"),
    Parameter("controller", "choice", "pid", choices=_law_names(), doc="control law"),
    Parameter("seed", "int", None, 0, SEED_MAX, doc="sensor-noise and turbulence seed"),
    Parameter("mass_scale", "float", 1.0, 0.25, 4.0, unit="1",
              doc="true mass over the configured one"),
    Parameter("inertia_scale", "float", 1.0, 0.25, 4.0, unit="1",
              doc="true inertia over the configured one"),
    Parameter("motor_efficiency", "float", 1.0, 0.01, 1.0, unit="1",
              doc="motor 0's thrust and torque factor from the start"),
    Parameter("thrust_scale", "float", 1.0, 0.25, 4.0, unit="1",
              doc="true rotor thrust coefficient over the configured one"),
    Parameter("wind_speed_m_s", "float", 0.0, 0.0, 30.0, unit="m/s", doc="mean wind speed"),
    Parameter("wind_dir_deg", "float", 0.0, 0.0, 360.0, unit="deg",
              doc="where the wind comes from, clockwise from north"),
    Parameter("turbulence", "choice", "none", choices=TURBULENCE_LEVELS,
              doc="Dryden turbulence level"),
    Parameter("noise_scale", "float", 1.0, 0.0, 20.0, unit="1",
              doc="every sensor's noise std times this"),
)}
"""The inputs of a case, in the order of :attr:`Case.inputs`."""

WIND_COMPONENTS = {
    "wind_north_m_s": Parameter("wind_north_m_s", "float", None, -30.0, 30.0, unit="m/s",
                                doc="mean wind towards north"),
    "wind_east_m_s": Parameter("wind_east_m_s", "float", None, -30.0, 30.0, unit="m/s",
                               doc="mean wind towards east"),
}
"""Specification-only parameters: the mean wind as the components of where the air
moves; a case's inputs carry its speed and direction."""


@dataclass(frozen=True)
class Case:
    """One flight of a sweep.

    Attributes
    ----------
    index : int
        Position in :meth:`SweepSpec.cases` (0-based).
    case_id : str
        16 hex digits of the SHA-256 of the canonical JSON of ``inputs`` (:func:`case_id`).
    inputs : dict
        Every input that defines the flight (:data:`PARAMETERS`, in that order).
    """

    index: int
    case_id: str
    inputs: dict[str, str | int | float | bool]


@dataclass(frozen=True)
class _Axis:
    """A swept parameter: a list of values, or a continuous range."""

    name: str
    values: tuple[Any, ...] | None = None
    low: float | None = None
    high: float | None = None


@dataclass(frozen=True)
class _ScenarioInfo:
    """What a case needs to know of its scenario before flying it."""

    airframe: str
    gains: str
    simulated_s: float  # the scenario plus its warm-up and hover settling [s]


@dataclass(frozen=True)
class SweepSpec:
    """A loaded, validated sweep specification (see the module docstring).

    Attributes
    ----------
    name, description : str
    sampling : str
        ``"grid"``, ``"latin-hypercube"`` or ``"random"``.
    count : int or None
        Cases of a latin-hypercube or random sweep (None for a grid).
    seed : int
        The sweep seed.
    fixed : dict
        Values every case takes (as given, paths resolved).
    axes : tuple
        The swept parameters, in the specification's order.
    source : str
        Where the specification came from (for messages).
    spec_hash : str
        16 hex digits of the SHA-256 of the specification's canonical content.
    text : str
        The specification's TOML text, as read (for a copy beside the results).
    """

    name: str
    description: str
    sampling: str
    count: int | None
    seed: int
    fixed: dict[str, Any]
    axes: tuple[_Axis, ...]
    source: str
    spec_hash: str
    scenarios: dict[str, _ScenarioInfo] = field(repr=False)
    text: str = field(default="", repr=False)

    @property
    def swept(self) -> tuple[str, ...]:
        """Names of the parameters the specification varies (as a case's inputs name
        them: the wind components vary ``wind_speed_m_s`` and ``wind_dir_deg``)."""
        names: list[str] = []
        for axis in self.axes:
            if axis.values is not None and len(set(axis.values)) < 2:
                continue
            if axis.name in WIND_COMPONENTS:
                names += [n for n in ("wind_speed_m_s", "wind_dir_deg") if n not in names]
            else:
                names.append(axis.name)
        return tuple(names)

    @property
    def estimated_case_s(self) -> float:
        """A rough wall time of one case on one core [s]: the scenarios' mean simulated
        time (warm-up included) at :data:`IN_PROCESS_REALTIME_FACTOR`, times
        :data:`TURBULENCE_COST_FACTOR` when turbulence can be on."""
        mean_s = float(np.mean([s.simulated_s for s in self.scenarios.values()]))
        wall_s = mean_s / IN_PROCESS_REALTIME_FACTOR
        turbulence = self._levels("turbulence")
        turbulent = sum(level != "none" for level in turbulence) / len(turbulence)
        return wall_s * (1.0 + turbulent * (TURBULENCE_COST_FACTOR - 1.0))

    def _levels(self, name: str) -> tuple[Any, ...]:
        for axis in self.axes:
            if axis.name == name and axis.values is not None:
                return axis.values
        return (self.fixed.get(name, PARAMETERS[name].default),)

    def count_cases(self) -> int:
        """The number of cases, without building them."""
        if self.sampling != "grid":
            assert self.count is not None
            return self.count
        return math.prod(len(a.values or ()) for a in self.axes)

    def cases(self) -> list[Case]:
        """Every case, in order (deterministic: the same specification gives the same
        cases on every machine; a few tens of microseconds a case: see
        :meth:`count_cases` for the number alone)."""
        columns = self._columns()
        n = self.count_cases()
        template: dict[str, Any] = {name: self.fixed.get(name, p.default)
                                    for name, p in PARAMETERS.items()}
        per_scenario = [name for name in ("airframe", "gains")
                        if template[name] is None and name not in columns]
        derive = template["seed"] is None and "seed" not in columns
        varying = {*columns, *per_scenario, *(["seed"] if derive else [])}
        encode = _Encoder()
        order = sorted(PARAMETERS)  # canonical JSON: the keys sorted
        parts = ["" if k in varying else encode(k, template[k]) for k in order]
        slots = [(pos, k) for pos, k in enumerate(order) if k in varying]
        cases = []
        for index in range(n):
            inputs = dict(template)
            for name, column in columns.items():
                inputs[name] = column[index]
            if per_scenario:
                info = self.scenarios[inputs["scenario"]]
                for name in per_scenario:
                    inputs[name] = getattr(info, name)
            if derive:
                inputs["seed"] = derived_seed(self.seed, index)
            for pos, k in slots:
                parts[pos] = encode(k, inputs[k])
            text = "{" + ",".join(parts) + "}"
            digest = hashlib.sha256(text.encode("utf-8")).hexdigest()[:16]
            cases.append(Case(index, digest, inputs))
        return cases

    def _columns(self) -> dict[str, list[Any]]:
        """Per swept parameter (as the inputs name them), its value in each case."""
        if self.sampling == "grid":
            rows = list(itertools.product(*(a.values or () for a in self.axes)))
            columns = {a.name: [r[k] for r in rows] for k, a in enumerate(self.axes)}
        else:
            assert self.count is not None
            columns = {a.name: _sample_axis(a, self.count, self.seed, self.sampling)
                       for a in self.axes}
        north = columns.pop("wind_north_m_s", None)
        east = columns.pop("wind_east_m_s", None)
        if north is not None or east is not None or "wind_north_m_s" in self.fixed:
            n = self.count_cases()
            north = north or [self.fixed["wind_north_m_s"]] * n
            east = east or [self.fixed["wind_east_m_s"]] * n
            columns["wind_speed_m_s"] = [math.hypot(v, u) for v, u in zip(north, east)]
            # where the air comes from: opposite to where it goes
            columns["wind_dir_deg"] = [math.degrees(math.atan2(-u, -v)) % 360.0
                                       for v, u in zip(north, east)]
        return columns


class _Encoder:
    """``"key":value`` of canonical JSON (as :func:`case_id` writes it), strings
    remembered."""

    def __init__(self) -> None:
        self._text: dict[tuple[str, Any], str] = {}
        self._key = {k: json.dumps(k) + ":" for k in PARAMETERS}

    def __call__(self, key: str, value: Any) -> str:
        kind = type(value)
        if kind is float:
            if not math.isfinite(value):
                raise ValueError(f"{key}: not a finite number: {value!r}")
            return self._key[key] + repr(value)
        if kind is int:
            return self._key[key] + str(value)
        cached = self._text.get((key, value))
        if cached is None:
            cached = self._text[(key, value)] = self._key[key] + json.dumps(value)
        return cached


def case_id(inputs: Mapping[str, Any]) -> str:
    """16 hex digits of the SHA-256 of ``inputs``' canonical JSON (sorted keys, no
    spaces, floats as Python's shortest round-trip repr)."""
    text = json.dumps(dict(inputs), sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()[:16]


def derived_seed(sweep_seed: int, index: int) -> int:
    """The seed of case ``index`` of a sweep that neither fixes nor sweeps ``seed``:
    from the SHA-256 of both, in 0 .. 2^32 - 1."""
    digest = hashlib.sha256(f"{sweep_seed}:{index}".encode("ascii")).digest()
    return int.from_bytes(digest[:8], "big") % DERIVED_SEED_MODULUS


def _sample_axis(axis: _Axis, n: int, sweep_seed: int, sampling: str) -> list[Any]:
    """``n`` values of one swept parameter, drawn from the sweep seed and its name."""
    rng = np.random.default_rng([sweep_seed, zlib.crc32(axis.name.encode("ascii"))])
    if sampling == "latin-hypercube":
        # one case per stratum of width 1 / n, in a random order; a list's value is its
        # stratum's, so each value has n / k cases, give or take one
        strata = rng.permutation(n)
        u = (strata + rng.random(n)) / n
        if axis.values is not None:
            k = len(axis.values)
            return [axis.values[i] for i in (strata * k) // n]
    else:
        u = rng.random(n)
    if axis.values is not None:
        k = len(axis.values)
        return [axis.values[i] for i in np.minimum((u * k).astype(np.int64), k - 1)]
    assert axis.low is not None and axis.high is not None
    return [float(v) for v in axis.low + u * (axis.high - axis.low)]


# Loading ------------------------------------------------------------------------------

def shipped_specs() -> list[str]:
    """Names of the specifications shipped with the project (``quadsitl/sweep/specs/``)."""
    folder = resources.files("quadsitl.sweep") / "specs"
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".toml"))


def load_spec(name_or_path: str) -> SweepSpec:
    """A shipped specification by name (``"seeds"``, ``"robustness"``) or one read from a
    TOML file.

    Raises
    ------
    SpecError
        Unknown name, unreadable file, bad TOML or bad content (one line naming the file
        and the key).
    """
    key = str(name_or_path)
    packaged = resources.files("quadsitl.sweep") / "specs" / f"{key}.toml"
    if "/" not in key and "\\" not in key and packaged.is_file():
        text = packaged.read_text(encoding="utf-8")
        return parse_spec(text, source=f"{key}.toml", folder=None, default_name=key)
    path = Path(key)
    if not path.is_file():
        raise SpecError(f"{key}: no such sweep specification: use one of "
                        f"{shipped_specs()} or a TOML file")
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise SpecError(f"{key}: cannot read: {exc}") from None
    return parse_spec(text, source=str(path), folder=path.parent, default_name=path.stem)


def parse_spec(text: str, *, source: str = "<spec>", folder: Path | None = None,
               default_name: str = "sweep") -> SweepSpec:
    """A specification from its TOML text (see the module docstring).

    Parameters
    ----------
    source : str
        Named in error messages and kept as :attr:`SweepSpec.source`.
    folder : Path or None
        Relative scenario and airframe paths are relative to it (None: the working
        directory).
    default_name : str
        The name when the text gives none.
    """
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SpecError(f"{source}: invalid TOML: {exc}") from None
    return replace(_Parser(source, folder).spec(data, default_name), text=text)


class _Parser:
    """Checks one specification's content; every error names ``source`` and the key."""

    def __init__(self, source: str, folder: Path | None) -> None:
        self.source, self.folder = source, folder
        self.scenarios: dict[str, _ScenarioInfo] = {}

    def error(self, key: str, message: str) -> SpecError:
        return SpecError(f"{self.source}: {key}: {message}")

    def spec(self, data: dict, default_name: str) -> SweepSpec:
        unknown = sorted(set(data) - _TOP_KEYS)
        if unknown:
            raise self.error(unknown[0], f"unknown key (use {sorted(_TOP_KEYS)})")
        name = self.text(data, "name", default_name)
        description = self.text(data, "description", "")
        sampling = self.text(data, "sampling", "grid")
        if sampling not in SAMPLINGS:
            raise self.error("sampling", f"use one of {list(SAMPLINGS)}, got {sampling!r}")
        seed = self.integer("seed", data.get("seed", 0), 0, SEED_MAX)
        count = self.count(data, sampling)
        fixed = self.fixed(data.get("fixed", {}))
        axes = self.axes(data.get("parameters", {}), sampling, fixed)
        self.check_wind(fixed, axes)
        if "scenario" not in fixed and all(a.name != "scenario" for a in axes):
            raise self.error("scenario", "missing: fix it ([fixed]) or sweep it "
                             "([parameters])")
        canonical = {"name": name, "description": description, "sampling": sampling,
                     "count": count, "seed": seed, "fixed": fixed,
                     "parameters": [[a.name, a.values, a.low, a.high] for a in axes]}
        digest = hashlib.sha256(json.dumps(canonical, sort_keys=True).encode()).hexdigest()
        spec = SweepSpec(name, description, sampling, count, seed, fixed, axes,
                         self.source, digest[:16], dict(self.scenarios))
        self.check_cases(spec)
        return spec

    def text(self, data: dict, key: str, default: str) -> str:
        value = data.get(key, default)
        if not isinstance(value, str):
            raise self.error(key, f"must be a string, got {value!r}")
        return value

    def integer(self, key: str, value: Any, low: int, high: int) -> int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.error(key, f"must be a whole number, got {value!r}")
        if not low <= value <= high:
            raise self.error(key, f"must be in {low} .. {high}, got {value}")
        return value

    def count(self, data: dict, sampling: str) -> int | None:
        if sampling == "grid":
            if "count" in data:
                raise self.error("count", "only for latin-hypercube or random sampling (a "
                                 "grid has one case per combination)")
            return None
        if "count" not in data:
            raise self.error("count", f"missing: {sampling} sampling needs the number of "
                             "cases")
        count = data["count"]
        if isinstance(count, int) and not isinstance(count, bool) and count < 1:
            raise self.error("count", f"a sweep of {count} cases: give at least 1")
        return self.integer("count", count, 1, 2**62)

    def parameter(self, key: str, name: str) -> Parameter:
        p = PARAMETERS.get(name) or WIND_COMPONENTS.get(name)
        if p is None:
            known = [*PARAMETERS, *WIND_COMPONENTS]
            raise self.error(key, f"unknown parameter (use one of {known})")
        return p

    def fixed(self, table: Any) -> dict[str, Any]:
        if not isinstance(table, dict):
            raise self.error("fixed", "must be a table of parameter = value")
        out = {}
        for name, value in table.items():
            key = f"fixed.{name}"
            out[name] = self.value(key, self.parameter(key, name), value)
        return out

    def axes(self, table: Any, sampling: str, fixed: dict) -> tuple[_Axis, ...]:
        if not isinstance(table, dict):
            raise self.error("parameters", "must be a table of parameter = values")
        axes = []
        for name, spec in table.items():
            key = f"parameters.{name}"
            p = self.parameter(key, name)
            if name in fixed:
                raise self.error(key, "both fixed and swept: give it in one table")
            axes.append(self.axis(key, p, spec, sampling))
        return tuple(axes)

    def axis(self, key: str, p: Parameter, spec: Any, sampling: str) -> _Axis:
        if isinstance(spec, list):
            if not spec:
                raise self.error(key, "an empty list: a sweep of zero cases")
            values = tuple(self.value(f"{key}[{k}]", p, v) for k, v in enumerate(spec))
            for k, v in enumerate(values):
                if v in values[:k]:
                    raise self.error(f"{key}[{k}]", f"{spec[k]!r} repeats an earlier value")
            return _Axis(p.name, values)
        if not isinstance(spec, dict):
            raise self.error(key, "a list of values or a range { min = A, max = B }")
        if p.name == "seed":
            return self.seed_range(key, p, spec)
        return self.range_axis(key, p, spec, sampling)

    def seed_range(self, key: str, p: Parameter, spec: dict) -> _Axis:
        if set(spec) != {"start", "count"}:
            raise self.error(key, "a seed range is { start = S, count = N }")
        start = self.integer(f"{key}.start", spec["start"], 0, SEED_MAX)
        count = self.integer(f"{key}.count", spec["count"], 1, SEED_MAX - start + 1)
        return _Axis(p.name, tuple(range(start, start + count)))

    def range_axis(self, key: str, p: Parameter, spec: dict, sampling: str) -> _Axis:
        if p.kind != "float":
            raise self.error(key, "a range is for a continuous parameter: give a list")
        allowed = {"min", "max", "num"} if sampling == "grid" else {"min", "max"}
        unknown = sorted(set(spec) - allowed)
        if unknown:
            extra = " (num only with sampling = \"grid\")" if unknown == ["num"] else ""
            raise self.error(f"{key}.{unknown[0]}", f"unknown key{extra}; a range is "
                             "{ min = A, max = B }" + (", num = N" if sampling == "grid"
                                                       else ""))
        for bound in ("min", "max"):
            if bound not in spec:
                raise self.error(f"{key}.{bound}", "missing")
        low = self.value(f"{key}.min", p, spec["min"])
        high = self.value(f"{key}.max", p, spec["max"])
        if not low < high:
            raise self.error(key, f"min ({low}) must be below max ({high}); a single "
                             "value belongs in [fixed]")
        if sampling != "grid":
            return _Axis(p.name, low=low, high=high)
        if "num" not in spec:
            raise self.error(f"{key}.num", "missing: a grid needs the number of values "
                             "of a range (or give a list)")
        num = self.integer(f"{key}.num", spec["num"], 2, 10**6)
        return _Axis(p.name, tuple(float(v) for v in np.linspace(low, high, num)))

    def value(self, key: str, p: Parameter, value: Any) -> Any:
        """One value of ``p``, checked (paths resolved)."""
        if p.kind in ("float", "int"):
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise self.error(key, f"must be a number, got {value!r}")
            if p.kind == "int":
                return self.integer(key, value, int(p.low), int(p.high))
            if not (math.isfinite(value) and p.low <= value <= p.high):
                raise self.error(key, f"{value!r} is out of range: {p.doc} must be in "
                                 f"{p.low:g} .. {p.high:g}" + (f" {p.unit}" if p.unit not in
                                                                ("", "1") else ""))
            return float(value)
        if not isinstance(value, str):
            raise self.error(key, f"must be a string, got {value!r}")
        if p.kind == "choice":
            if value not in p.choices:
                raise self.error(key, f"use one of {list(p.choices)}, got {value!r}")
            return value
        if p.kind == "scenario":
            return self.scenario(key, value)
        return self.airframe(key, value)

    def resolve(self, value: str) -> str:
        """A path relative to the specification's folder, made absolute (a name: as is)."""
        is_path = value.endswith(".toml") or "/" in value or "\\" in value
        if not is_path or self.folder is None or Path(value).is_absolute():
            return str(Path(value).resolve()) if is_path else value
        return str((self.folder / value).resolve())

    def scenario(self, key: str, value: str) -> str:
        from firmware_py.scenario_driver import ProcedureParams
        from quadbase.scenario import load_scenario

        resolved = self.resolve(value)
        if resolved in self.scenarios:
            return resolved
        try:
            s = load_scenario(resolved)
        except (ValueError, OSError) as exc:
            raise self.error(key, f"scenario {value!r}: {_first_line(exc)}") from None
        procedure = ProcedureParams()
        settle_s = procedure.hover_settle_s if s.start == "hover" else 0.0
        self.scenarios[resolved] = _ScenarioInfo(
            airframe=s.airframe or "report", gains=s.gains or "default",
            simulated_s=procedure.warmup_s + settle_s + s.duration_s)
        return resolved

    def airframe(self, key: str, value: str) -> str:
        from simulator.airframe import get_airframe

        resolved = self.resolve(value)
        try:
            get_airframe(resolved)
        except (ValueError, OSError) as exc:
            raise self.error(key, f"airframe {value!r}: {_first_line(exc)}") from None
        return resolved

    def check_wind(self, fixed: dict, axes: tuple[_Axis, ...]) -> None:
        """Speed and direction, or north and east: one pair, complete."""
        given = set(fixed) | {a.name for a in axes}
        components = given & set(WIND_COMPONENTS)
        if not components:
            return
        if components != set(WIND_COMPONENTS):
            missing = sorted(set(WIND_COMPONENTS) - components)[0]
            raise self.error(missing, "missing: give the wind's north and east components "
                             "together")
        polar = sorted(given & {"wind_speed_m_s", "wind_dir_deg"})
        if polar:
            raise self.error(polar[0], "give the wind as speed and direction or as north "
                             "and east components, not both")

    def check_cases(self, spec: SweepSpec) -> None:
        """Zero cases, or cases that repeat another's inputs, are refused.

        Repeats are possible only in a latin-hypercube or random sweep of lists alone
        with a seed that is not derived (a grid of distinct values has none; a derived
        seed differs from case to case, a continuous range almost surely)."""
        n = spec.count_cases()
        if n == 0:
            raise self.error("parameters", "a sweep of zero cases")
        seed_given = "seed" in spec.fixed or any(a.name == "seed" for a in spec.axes)
        if (spec.sampling == "grid" or not seed_given
                or any(a.values is None for a in spec.axes)):
            return
        combinations = math.prod(len(a.values or ()) for a in spec.axes)
        if n > combinations:
            raise self.error("count", f"{n} cases of {combinations} combinations of the "
                             "listed values: some would repeat (fly each once: lower count, "
                             "list more values or sample a range)")
        seen: dict[str, int] = {}
        for case in spec.cases():
            first = seen.setdefault(case.case_id, case.index)
            if first != case.index:
                raise self.error("parameters", f"cases {first} and {case.index} have the "
                                 "same inputs (fly each once: sweep more parameters or "
                                 "let the seed vary)")


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__
