"""``quad-gcs`` argument parsing, exit codes and one-line errors (no vehicle needed)."""

from __future__ import annotations

import argparse
import os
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
    assert (args.source_system, args.compid, args.sysid, args.timeout) == (255, 190, None, 10.0)
    assert args.all is False


@pytest.mark.parametrize("option", ["--sysid", "--target"])
def test_sysid_names_the_vehicle_and_target_is_the_same_option(option):
    assert _parse(option, "3", "status").sysid == 3


def test_the_compose_command_line_parses():
    args = _parse("--url", "udpin:0.0.0.0:14550", "watch")
    assert args.url == "udpin:0.0.0.0:14550" and args.command == "watch"
    assert args.count is None and args.duration is None and not args.csv


@pytest.mark.parametrize("argv", [
    ["takeoff", "5", "--extra"], ["takeoff", "nan"], ["takeoff", "five"],
    ["--sysid", "0", "status"], ["--sysid", "256", "status"], ["--timeout", "-1", "status"],
    ["--source-system", "0", "status"],
    ["watch", "--count", "0"], ["watch", "--rate", "0"], ["wait", "--within", "0"],
    ["wait", "--armed", "--disarmed"], ["param"], ["param", "set", "ALT_P"], [],
    ["takeoff", "0"], ["takeoff", "-2"], ["wait", "--hold", "-1"], ["fly", "hover", "--rate", "0"],
    ["fly", "hover", "--ready-timeout", "nan"],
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
                                   f"udpin:127.0.0.1:{port} within 0.5 s; start one with "
                                   "'quadsitl up'")
    assert proc.stdout == "" and time.monotonic() - start < 20


def test_no_vehicle_on_another_host_gets_no_hint_to_start_one_here(capsys):
    port = free_udp_port("0.0.0.0")
    assert main(["--url", f"udpin:0.0.0.0:{port}", "--timeout", "0.3", "status"]) == (
        EXIT_NO_VEHICLE)
    last = capsys.readouterr().err.splitlines()[-1]
    assert last.startswith("quad-gcs: no vehicle: no heartbeat") and "quadsitl" not in last


@pytest.mark.parametrize("argv", [["--help"], ["status", "--help"]])
def test_the_command_line_loads_no_plotting_to_parse(argv):
    code = ("import sys\nimport gcs.cli\nassert 'matplotlib' not in sys.modules\n"
            f"try:\n    gcs.cli.build_parser().parse_args({argv!r})\n"
            "except SystemExit:\n    pass\n"
            "print(sorted(m for m in sys.modules if m.split('.')[0] == 'matplotlib' "
            "or m == 'pymavlink.dialects.v20.all'), file=sys.stderr)")
    env = {k: v for k, v in os.environ.items()  # a user's shell: pymavlink unset
           if k not in ("MAVLINK_DIALECT", "MAVLINK20")}  # (mavutil sets them when loaded)
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=60, env=env)
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr.strip().splitlines()[-1] == "[]"


def test_unopenable_url_is_a_one_line_error(capsys):
    assert main(["--url", "udpin:999.1.1.1:1", "--timeout", "0.5", "status"]) == EXIT_NO_VEHICLE
    err = capsys.readouterr().err.strip()
    assert err.startswith("quad-gcs: no vehicle: cannot open 'udpin:999.1.1.1:1'")
    assert "\n" not in err


def _commands(parser=None, path=()):
    """Every (sub)command path and its parser: ``("param", "set")`` ..."""
    parser = parser or build_parser()
    out = [(path, parser)]
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                out += _commands(sub, (*path, name))
    return out


def _options(parser):
    return [a for a in parser._actions
            if a.option_strings and not isinstance(a, argparse._HelpAction)]


COMMANDS = _commands()


def test_every_command_is_there():
    names = {" ".join(path) for path, _ in COMMANDS}
    assert {"status", "watch", "arm", "disarm", "takeoff", "land", "mode", "wait", "param list",
            "param get", "param set", "param save", "param load", "stick", "fly",
            "plot"} <= names


@pytest.mark.parametrize("path, parser", COMMANDS, ids=[" ".join(p) or "quad-gcs"
                                                         for p, _ in COMMANDS])
def test_every_help_exits_0_and_explains_every_option(path, parser, capsys):
    with pytest.raises(SystemExit) as exc:
        main([*path, "--help"])
    assert exc.value.code == 0
    text = " ".join(capsys.readouterr().out.split())
    assert text.startswith(f"usage: quad-gcs {' '.join(path)}".rstrip())
    assert parser.description, f"{path}: no description"
    for action in _options(parser) + [a for a in parser._actions if not a.option_strings
                                      and not isinstance(a, argparse._SubParsersAction)]:
        name = action.option_strings[0] if action.option_strings else action.metavar
        assert action.help, f"{path}: {name} has no help"
        assert name in text
        default = action.default
        if action.option_strings and isinstance(default, (int, float)) and not isinstance(
                default, bool):
            assert f"default {default:g}" in text or f"default: {default:g}" in text, (
                f"{path}: {name} does not say its default {default:g}")


def test_the_main_help_lists_the_exit_codes(capsys):
    with pytest.raises(SystemExit):
        main(["--help"])
    out = capsys.readouterr().out
    for code, words in ((0, "done"), (1, "refused"), (2, "bad usage"), (3, "no vehicle"),
                        (4, "stopped answering"), (130, "interrupted")):
        assert f"{code} " in out and words in out


@pytest.mark.parametrize("argv, words", [
    (["mode", "takeoff"], "a take-off is no flight mode; use 'quad-gcs takeoff ALT'"),
    (["fly", "hover", "--rate", "0.5"], "fly: --rate: must be at least 1 Hz"),
    (["--tlog", "x.tlog", "fly", "hover"], "records RUN_DIR/flight.tlog itself"),
])
def test_values_that_cannot_work_fail_before_connecting(argv, words, capsys):
    start = time.monotonic()
    assert main(["--timeout", "30", *argv]) == EXIT_USAGE
    assert time.monotonic() - start < 5
    err = capsys.readouterr().err.strip()
    assert err.startswith("quad-gcs: ") and words in err and "\n" not in err


@pytest.mark.parametrize(("url", "exposed"), [
    ("udpin:127.0.0.1:14550", None),
    ("udpin:localhost:14550", None),
    ("udpout:10.0.0.5:14550", None),
    ("tcp:10.0.0.5:5760", None),
    ("udpin:0.0.0.0:14550", "0.0.0.0:14550"),
    ("udp:192.168.1.2:14550", "192.168.1.2:14550"),
    ("tcpin:0.0.0.0:5760", "0.0.0.0:5760"),
])
def test_a_listening_url_off_loopback_is_named(url, exposed):
    from gcs.link import network_listen_address

    assert network_listen_address(url) == exposed


def test_the_cli_says_when_it_listens_off_loopback(capsys):
    from gcs.cli import main

    port = free_udp_port()
    code = main(["--url", f"udpin:0.0.0.0:{port}", "--timeout", "0.5", "status"])
    err = capsys.readouterr().err
    assert code == 3
    assert err.splitlines()[0] == (f"quad-gcs: note: listening on 0.0.0.0:{port}: "
                                   "reachable from the network")
