"""``--aero`` turns the plant's rotor aerodynamics on: ``quad-sim`` takes it, ``quadsitl
fly`` and ``quadsitl up`` take it and pass it to the plant process, the in-process runner
builds its plant with it; off by default everywhere."""

from __future__ import annotations

from pathlib import Path

import pytest

from quadbase.scenario import load_scenario
from quadsitl.cli import build_parser as quadsitl_parser
from quadsitl.cli import up_config
from quadsitl.runner import RunConfig, run_scenario
from quadsitl.stack import Stack, StackConfig
from quadsitl.stack_runner import stack_config_for
from simulator.__main__ import _plant_for
from simulator.__main__ import build_parser as plant_parser


def test_the_plant_process_builds_its_plant_with_the_option():
    assert _plant_for(plant_parser().parse_args(["--aero"])).config.aerodynamics
    assert not _plant_for(plant_parser().parse_args([])).config.aerodynamics


def test_quadsitl_fly_and_up_pass_it_to_the_plant_process(tmp_path: Path):
    assert quadsitl_parser().parse_args(["fly", "hover", "--aero"]).aero
    assert not quadsitl_parser().parse_args(["fly", "hover"]).aero
    assert up_config(quadsitl_parser().parse_args(["up", "--aero"])).aerodynamics
    assert "--aero" in Stack(StackConfig(aerodynamics=True))._commands()["sim"]
    assert "--aero" not in Stack(StackConfig())._commands()["sim"]
    hover = load_scenario("hover")
    cfg, _ = stack_config_for(hover, RunConfig(aerodynamics=True), tmp_path)
    assert "--aero" in cfg.sim_args
    cfg, _ = stack_config_for(hover, RunConfig(), tmp_path)
    assert "--aero" not in cfg.sim_args


class _BuiltError(Exception):
    """Stops the run once the plant is built."""


@pytest.mark.parametrize("aero", [False, True])
def test_the_in_process_runner_builds_its_plant_with_the_option(aero):
    seen = []

    def built(plant, fc):
        seen.append(plant.config.aerodynamics)
        raise _BuiltError

    with pytest.raises(_BuiltError):
        run_scenario("hover", RunConfig(aerodynamics=aero), built=built)
    assert seen == [aero]
    assert RunConfig().aerodynamics is False
