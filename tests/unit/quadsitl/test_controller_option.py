"""``--controller`` picks the flight controller's control law: ``quadsitl fly`` and
``quadsitl up`` take it, the in-process runner builds the flight controller with it, the
stack tells the FC process, and the run folder says which law flew."""

from __future__ import annotations

import json

import pytest

import quadsitl.runner as runner
from firmware_py.laws import LAW_NAMES
from quadsitl.cli import build_parser, main, run_folder_name, up_config
from quadsitl.runner import RunConfig, run_scenario
from quadsitl.stack import Stack, StackConfig


@pytest.mark.parametrize("command", [["fly", "hover"], ["up"]])
def test_every_law_is_an_option_and_pid_is_the_default(command):
    assert build_parser().parse_args(command).controller == "pid"
    for name in ("pid", "lqr", "lqg", "mpc", "smc"):
        assert build_parser().parse_args([*command, "--controller", name]).controller == name


@pytest.mark.parametrize("command", [["fly", "hover"], ["up"]])
def test_an_unknown_law_is_a_usage_error(command, capsys):
    with pytest.raises(SystemExit) as exc:
        build_parser().parse_args([*command, "--controller", "fuzzy"])
    assert exc.value.code == 2
    assert "argument --controller: invalid choice: 'fuzzy'" in capsys.readouterr().err


def test_run_config_refuses_an_unknown_law():
    with pytest.raises(ValueError, match="controller: use one of"):
        RunConfig(controller="fuzzy")


def _fc_command(cfg: StackConfig) -> list[str]:
    return Stack(cfg)._commands()["fc"]


def test_up_tells_the_flight_controller_process_its_law():
    cfg = up_config(build_parser().parse_args(["up", "--controller", "mpc"]))
    assert cfg.controller == "mpc"
    fc = _fc_command(cfg)
    assert fc[fc.index("--controller") + 1] == "mpc"


def test_the_fc_process_is_told_the_pid_too():
    fc = _fc_command(up_config(build_parser().parse_args(["up"])))
    assert fc[fc.index("--controller") + 1] == "pid"


def test_the_fc_process_takes_the_law_it_is_told():
    from firmware_py.fc_args import build_parser as fc_parser

    fc = _fc_command(StackConfig(controller="lqg"))
    assert fc_parser().parse_args(fc[3:]).controller == "lqg"  # after python -m firmware_py


def test_a_stack_run_flies_the_run_configs_law(tmp_path):
    from quadbase.scenario import load_scenario
    from quadsitl.stack_runner import stack_config_for

    cfg, _ = stack_config_for(load_scenario("hover"), RunConfig(controller="smc"), tmp_path)
    assert cfg.controller == "smc"


class _BuiltError(Exception):
    """Stops the run once the flight controller would be built."""


@pytest.mark.parametrize("law", list(LAW_NAMES))
def test_the_runner_builds_the_flight_controller_with_the_law(law, monkeypatch):
    seen = {}

    def build(vehicle, gains="default", *, mag_declination_deg=0.0, law="pid",
              law_settings=None):
        seen.update(gains=gains, law=law)
        raise _BuiltError

    monkeypatch.setattr(runner, "build_flight_controller", build)
    with pytest.raises(_BuiltError):
        run_scenario("hover", RunConfig(controller=law, gains="report"))
    assert seen == {"gains": "report", "law": law}


def test_a_law_this_build_lacks_is_refused_by_name():
    from firmware_py.laws import LawDesignError
    from firmware_py.laws.registry import LAW_FACTORIES

    missing = [name for name, kind in LAW_NAMES.items() if name != "pid"
               and kind not in LAW_FACTORIES]
    if not missing:
        pytest.skip("every law is in this build")
    with pytest.raises(LawDesignError, match="not available"):
        run_scenario("hover", RunConfig(controller=missing[0]))


def test_the_run_folder_is_named_for_the_gains_or_the_law():
    assert run_folder_name("hover", RunConfig(gains="report")) == "hover-report"
    assert run_folder_name("hover", RunConfig(gains="report", controller="lqr")) == "hover-lqr"


def test_the_run_folder_says_which_law_flew(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["fly", "report-yaw-step", "--in-process", "--out", str(out)]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert (metrics["controller"], metrics["gains"]) == ("pid", "report")
    assert "report gains, in process" in capsys.readouterr().out

