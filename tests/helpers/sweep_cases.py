"""Cheap case functions and a small spec for the sweep engine's tests.

The case functions stand for :func:`quadsitl.sweep.case.fly_case` where a test is about
the engine (journal, resume, errors, worker deaths) rather than about flights: each
returns a row computed from its inputs, so a test knows every row it must get. They live
in a module (not in a test file) so that Dask's worker processes can import them.
"""

from __future__ import annotations

import hashlib
import json
import os
import time
from dataclasses import dataclass, field
from typing import Any


@dataclass(frozen=True)
class StandInCase:
    """A case as :class:`quadsitl.sweep.spec.Case` has it."""

    index: int
    case_id: str
    inputs: dict[str, Any]


def case_id_of(inputs: dict[str, Any]) -> str:
    """16 hex digits of sha256 of the canonical JSON of ``inputs``."""
    text = json.dumps(inputs, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


@dataclass(frozen=True)
class StandInSpec:
    """``count`` cases with inputs ``seed`` = 1..count (and ``extra``), the attributes of
    :class:`quadsitl.sweep.spec.SweepSpec` the engine reads."""

    count: int
    name: str = "stand-in"
    estimated_case_s: float = 0.01
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def swept(self) -> tuple[str, ...]:
        return ("seed",)

    @property
    def spec_hash(self) -> str:
        return case_id_of({"name": self.name, "count": self.count, **self.extra})

    @property
    def source(self) -> str:
        return f"{self.name}.toml"

    @property
    def text(self) -> str:
        return f'name = "{self.name}"\ncount = {self.count}\n'

    def cases(self) -> list[StandInCase]:
        out = []
        for i in range(self.count):
            inputs = {"scenario": "hover", "seed": i + 1, **self.extra}
            out.append(StandInCase(i, case_id_of(inputs), inputs))
        return out


def square_fly(inputs: dict[str, Any]) -> dict[str, Any]:
    """A row whose metric is the seed squared (after ``sleep_s`` of wall time)."""
    time.sleep(float(inputs.get("sleep_s", 0.0)))
    seed = int(inputs["seed"])
    return {**inputs, "status": "ok", "error": "", "passed": seed % 2 == 0,
            "metric.test.square": float(seed * seed), "sim_time_s": 1.0}


def raising_fly(inputs: dict[str, Any]) -> dict[str, Any]:
    """:func:`square_fly`, but seeds divisible by 3 raise."""
    if int(inputs["seed"]) % 3 == 0:
        raise ArithmeticError(f"seed {inputs['seed']} is a multiple of 3\nsecond line")
    return square_fly(inputs)


def dying_fly(inputs: dict[str, Any]) -> dict[str, Any]:
    """:func:`square_fly`, but seed 2 kills the process running it."""
    if int(inputs["seed"]) == 2:
        os._exit(17)
    return square_fly(inputs)


def interrupting_fly(inputs: dict[str, Any]) -> dict[str, Any]:
    """:func:`square_fly`, but seed 4 is stopped by Ctrl-C (serial sweeps only)."""
    if int(inputs["seed"]) == 4:
        raise KeyboardInterrupt
    return square_fly(inputs)


def paced_fly(inputs: dict[str, Any]) -> dict[str, Any]:
    """:func:`square_fly` after 0.03 s of wall time (a sweep long enough to stop in the
    middle, at almost no CPU)."""
    time.sleep(0.03)
    return square_fly(inputs)
