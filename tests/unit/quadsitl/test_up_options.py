"""``quadsitl up`` takes every port of the stack (so that two stacks, or a test's, can
run beside each other), and refuses a port the other process could not be told."""

from __future__ import annotations

import pytest

from quadsitl.cli import build_parser


def test_every_port_of_the_stack_can_be_chosen():
    args = build_parser().parse_args(
        ["up", "--sim-port", "1", "--gcs-port", "2", "--gcs-bind-port", "3", "--api-port",
         "4", "--api-bind-port", "65535"])
    assert (args.sim_port, args.gcs_port, args.gcs_bind_port, args.api_port,
            args.api_bind_port) == (1, 2, 3, 4, 65535)


def test_the_defaults_are_px4s_ports():
    args = build_parser().parse_args(["up"])
    assert (args.sim_port, args.gcs_port, args.gcs_bind_port, args.api_port,
            args.api_bind_port) == (4560, 14550, 18570, 14540, 14580)


@pytest.mark.parametrize("option, value, message", [
    ("--sim-port", "0", "port must be in 1..65535, got 0"),
    ("--gcs-bind-port", "70000", "port must be in 1..65535, got 70000"),
    ("--api-port", "fast", "not a port number: 'fast'"),
])
def test_a_bad_port_is_a_usage_error(option, value, message, capsys):
    with pytest.raises(SystemExit) as exc:
        build_parser().parse_args(["up", option, value])
    assert exc.value.code == 2
    assert f"argument {option}: {message}" in capsys.readouterr().err
