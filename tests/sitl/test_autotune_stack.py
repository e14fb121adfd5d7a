"""AUTOTUNE over the stack: the mode set from the ground station, the new gains read
back with PARAM_REQUEST_READ (quad-gcs param get)."""

from __future__ import annotations

import time

import pytest

pytestmark = pytest.mark.slow

READY_S = 30.0


def _value(stack, name: str) -> float:
    proc = stack.gcs("param", "get", name)
    assert proc.returncode == 0, proc.stderr
    return float(proc.stdout.split()[-1])


def test_autotune_from_the_gcs_retunes_and_the_new_gains_read_back(module_stack):
    stack = module_stack
    before = _value(stack, "ROLL_P")
    for name, value in (("AUTOTUNE_AXES", "1"), ("AUTOTUNE_ROUNDS", "1")):
        assert stack.gcs("param", "set", name, value).returncode == 0
    stack.gcs.arm_when_ready(READY_S)
    assert stack.gcs("takeoff", "3").returncode == 0
    time.sleep(8.0)  # climb and settle
    assert stack.gcs("mode", "AUTOTUNE").returncode == 0
    end = time.monotonic() + 40.0
    after = before
    while time.monotonic() < end and after == before:
        time.sleep(2.0)
        after = _value(stack, "ROLL_P")
    assert after != pytest.approx(before, rel=1e-3)
    assert stack.gcs("mode", "ALT_HOLD").returncode == 0  # leaving it restores them
    time.sleep(1.0)
    assert _value(stack, "ROLL_P") == pytest.approx(before, rel=1e-6)
