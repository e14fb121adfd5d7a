"""``quad-gcs`` argument parsing, exit codes and one-line errors (no vehicle needed)."""

from __future__ import annotations

import subprocess
import sys
import time

import pytest

from gcs.__main__ import build_parser, main
from gcs.cli import EXIT_NO_VEHICLE, EXIT_USAGE
from quadsitl.stack import free_udp_port


def _parse(*argv):
    return build_parser().parse_args(list(argv))


def test_common_options_have_the_qgroundcontrol_defaults():
    args = _parse("status")
    assert args.url == "udpin:127.0.0.1:14550"
    assert (args.sysid, args.compid, args.target, args.timeout) == (255, 190, None, 10.0)


def test_the_compose_command_line_parses():
    args = _parse("--url", "udpin:0.0.0.0:14550", "watch")
    assert args.url == "udpin:0.0.0.0:14550" and args.command == "watch"
    assert args.count is None and args.duration is None and not args.csv


@pytest.mark.parametrize("argv", [
    ["takeoff", "5", "--extra"], ["takeoff", "nan"], ["takeoff", "five"],
    ["--sysid", "0", "status"], ["--sysid", "256", "status"], ["--timeout", "-1", "status"],
    ["watch", "--count", "0"], ["watch", "--rate", "0"], ["wait", "--within", "0"],
    ["wait", "--armed", "--disarmed"], ["param"], ["param", "set", "ALT_P"], [],
])
def test_bad_usage_exits_2_with_a_message(argv, capsys):
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == EXIT_USAGE
    assert "quad-gcs" in capsys.readouterr().err


def test_subcommands_parse_their_arguments():
    assert _parse("takeoff", "5").alt == 5.0
    assert _parse("arm", "--force").force is True
    assert _parse("mode", "alt_hold").name == "alt_hold"
    w = _parse("wait", "--alt", "5", "--within", "0.2", "--max", "30")
    assert (w.alt, w.within, w.max_s, w.landed, w.armed) == (5.0, 0.2, 30.0, False, None)
    assert _parse("wait", "--disarmed").armed is False
    p = _parse("param", "set", "ALT_P", "4.3")
    assert (p.param_command, p.name, p.value) == ("set", "ALT_P", "4.3")
    assert _parse("watch", "--csv", "--for", "3").duration == 3.0


def test_wait_with_nothing_to_wait_for_fails_before_connecting(capsys):
    assert main(["--timeout", "30", "wait"]) == EXIT_USAGE
    err = capsys.readouterr().err.strip()
    assert err.startswith("quad-gcs: nothing to wait for") and "\n" not in err


@pytest.mark.parametrize("argv, match", [(["param", "set", "ALT_P", "abc"], "not a number"),
                                         (["param", "get", "ALT-P"], "parameter name")])
def test_bad_parameter_input_fails_before_connecting(argv, match, capsys):
    start = time.monotonic()
    assert main(["--timeout", "30", *argv]) == EXIT_USAGE
    assert time.monotonic() - start < 5  # it did not wait for a vehicle
    assert match in capsys.readouterr().err


def test_no_vehicle_exits_3_with_one_line_after_the_timeout():
    port = free_udp_port()
    start = time.monotonic()
    proc = subprocess.run([sys.executable, "-m", "gcs", "--url", f"udpin:127.0.0.1:{port}",
                           "--timeout", "0.5", "status"], capture_output=True, text=True,
                          timeout=30)
    assert proc.returncode == EXIT_NO_VEHICLE
    assert proc.stderr.strip() == (f"quad-gcs: no vehicle: no heartbeat from a vehicle on "
                                   f"udpin:127.0.0.1:{port} within 0.5 s")
    assert proc.stdout == "" and time.monotonic() - start < 20


def test_unopenable_url_is_a_one_line_error(capsys):
    assert main(["--url", "udpin:999.1.1.1:1", "--timeout", "0.5", "status"]) == EXIT_NO_VEHICLE
    err = capsys.readouterr().err.strip()
    assert err.startswith("quad-gcs: no vehicle: cannot open 'udpin:999.1.1.1:1'")
    assert "\n" not in err
