"""The plant process's own argument types (`simulator.cli_args`): a bad value is a clear
error, never a crash."""

from __future__ import annotations

import argparse

import pytest

from quadbase.faults import MotorFault
from simulator.cli_args import drop_rate, fault_spec


@pytest.mark.parametrize("fn, text, message", [
    (drop_rate, "1", r"\[0, 1\)"), (drop_rate, "-0.1", ">= 0"), (drop_rate, "x", "not a number"),
    (fault_spec, '{"kind": "motor"}', "expected T=JSON"),
    (fault_spec, "5={kind", "fault at 5 s: not JSON"),
    (fault_spec, '-1={"kind": "motor", "index": 0}', ">= 0"),
    (fault_spec, '2={"kind": "warp"}', "fault at 2 s:"),
])
def test_bad_values_are_refused_with_a_reason(fn, text, message):
    with pytest.raises(argparse.ArgumentTypeError, match=message):
        fn(text)


def test_good_values_pass():
    assert drop_rate("0") == 0.0 and drop_rate("0.2") == 0.2
    at_s, fault = fault_spec('1.5={"kind": "motor", "index": 2, "efficiency": 0.5}')
    assert at_s == 1.5 and isinstance(fault, MotorFault)
    assert fault.index == 2 and fault.efficiency == 0.5
