"""The process shells' argument types: a bad value is a clear error, never a crash."""

from __future__ import annotations

import argparse

import pytest

from simulator.cli_args import count, non_negative, port, positive, triple


@pytest.mark.parametrize("fn, text, message", [
    (positive, "0", "positive"), (positive, "nan", "finite"), (positive, "x", "not a number"),
    (non_negative, "-1", ">= 0"), (count, "0", ">= 1"), (port, "70000", "0..65535"),
    (triple, "1,2", "three numbers"), (triple, "1,inf,2", "three numbers"),
])
def test_bad_values_are_refused_with_a_reason(fn, text, message):
    with pytest.raises(argparse.ArgumentTypeError, match=message):
        fn(text)


def test_good_values_pass():
    assert positive("2.5") == 2.5 and non_negative("0") == 0.0 and count("3") == 3
    assert port("4560") == 4560 and triple("47.4,8.5,488") == (47.4, 8.5, 488.0)
