"""The flight-controller process's address handling."""

from __future__ import annotations

import pytest

import firmware_py.__main__ as fc_main
from firmware_py.__main__ import build_parser, resolve_address


def test_host_names_are_resolved_once_to_numeric_addresses():
    assert resolve_address("--gcs", ("localhost", 14550)) == ("127.0.0.1", 14550)
    assert resolve_address("--sim", ("127.0.0.1", 4560)) == ("127.0.0.1", 4560)


def test_an_unresolvable_host_is_a_one_line_error():
    with pytest.raises(SystemExit, match="cannot resolve --sim address"):
        resolve_address("--sim", ("no-such-host.invalid", 4560))


def test_the_help_starts_with_the_first_line_of_the_process_docstring():
    assert build_parser().description == fc_main.__doc__.splitlines()[0]
