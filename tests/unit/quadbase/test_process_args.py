"""The option types and shapes both process shells share (`quadbase.process_args`): a bad
value is a clear one-line error, never a crash, and each process parses its options
without loading the other's code."""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

import pytest

from firmware_py.fc_args import build_parser as fc_parser
from quadbase.process_args import count, host_port, non_negative, port, positive, triple
from simulator.__main__ import build_parser as sim_parser

ROOT = Path(__file__).resolve().parents[3]


@pytest.mark.parametrize("fn, text, message", [
    (positive, "0", "positive"), (positive, "nan", "finite"), (positive, "x", "not a number"),
    (non_negative, "-1", ">= 0"), (count, "0", ">= 1"), (port, "70000", "0..65535"),
    (triple, "1,2", "three numbers"), (triple, "1,inf,2", "three numbers"),
    (host_port, "localhost", "HOST:PORT"), (host_port, "h:70000", "out of range"),
])
def test_bad_values_are_refused_with_a_reason(fn, text, message):
    with pytest.raises(argparse.ArgumentTypeError, match=message):
        fn(text)


def test_good_values_pass():
    assert positive("2.5") == 2.5 and non_negative("0") == 0.0 and count("3") == 3
    assert port("4560") == 4560 and triple("47.4,8.5,488") == (47.4, 8.5, 488.0)
    assert host_port("10.0.0.2:14550") == ("10.0.0.2", 14550)
    assert host_port(":18570") == ("127.0.0.1", 18570)  # no host: loopback


@pytest.mark.parametrize("parser, prog, argv, needle", [
    (sim_parser, "quad-sim", ["--busy-poll-us", "-1"], "argument --busy-poll-us"),
    (fc_parser, "quad-fc", ["--busy-poll-us", "-1"], "argument --busy-poll-us"),
    (sim_parser, "quad-sim", ["--home", "1,2"], "argument --home"),
    (fc_parser, "quad-fc", ["--home", "1,2"], "argument --home"),
    (fc_parser, "quad-fc", ["--sim", "nowhere"], "argument --sim: expected HOST:PORT"),
    (fc_parser, "quad-fc", ["--sim-cut", "0"], "argument --sim-cut: must be a positive"),
    (fc_parser, "quad-fc", ["--no-such-option"], "unrecognized arguments"),
])
def test_both_processes_refuse_a_bad_option_in_one_line_with_status_2(parser, prog, argv,
                                                                       needle, capsys):
    with pytest.raises(SystemExit) as exc:
        parser().parse_args(argv)
    err = capsys.readouterr().err
    assert exc.value.code == 2
    assert err.count("\n") == 1 and err.startswith(f"{prog}: error: ") and needle in err


@pytest.mark.parametrize("parser", [sim_parser, fc_parser])
def test_the_shared_options_have_the_same_defaults_in_both_processes(parser):
    args = parser().parse_args([])
    assert args.airframe == "report" and args.home is None and args.stats is None
    assert args.busy_poll_us == 300.0 and args.verbose is False
    args = parser().parse_args(["--stats", "out.json", "--home", "47.4,8.5,488", "-v"])
    assert args.stats == Path("out.json") and args.home == (47.4, 8.5, 488.0) and args.verbose


@pytest.mark.parametrize("module, other", [("firmware_py.fc_args", "simulator"),
                                           ("simulator.__main__", "firmware_py")])
def test_a_process_parses_its_options_without_loading_the_other_process(module, other):
    code = (f"import sys; from {module} import build_parser; "
            "build_parser().parse_args(['--home', '47.4,8.5,488']); "
            f"print(sorted(m for m in sys.modules if m.split('.')[0] == {other!r}))")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True,
                         text=True, timeout=60, check=True).stdout
    assert out.strip() == "[]"


@pytest.mark.parametrize("host, local", [("127.0.0.1", True), ("127.5.0.1", True),
                                         ("::1", True), ("localhost", True),
                                         ("0.0.0.0", False), ("192.168.1.5", False)])
def test_both_processes_and_the_gcs_share_one_loopback_rule(host, local):
    from quadbase.process_args import is_loopback, reach_note
    assert is_loopback(host) is local
    assert reach_note(host) == ("loopback only" if local else "reachable from the network")


def test_a_port_in_use_is_named_with_what_probably_holds_it():
    import socket

    from quadbase.process_args import bind_error
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as taken:
        taken.bind(("127.0.0.1", 0))
        port = taken.getsockname()[1]
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as second, \
                pytest.raises(OSError) as exc:
            second.bind(("127.0.0.1", port))
    assert bind_error("127.0.0.1", port, exc.value) == (
        f"UDP port {port} on 127.0.0.1 is in use (another stack running?)")


@pytest.mark.parametrize("option", ["--seed", "--drop-seed"])
def test_a_negative_seed_of_the_plant_names_its_option(option, capsys):
    with pytest.raises(SystemExit) as exc:
        sim_parser().parse_args([option, "-1"])
    assert exc.value.code == 2
    assert capsys.readouterr().err == (
        f"quad-sim: error: argument {option}: expected a non-negative integer, got '-1'\n")
