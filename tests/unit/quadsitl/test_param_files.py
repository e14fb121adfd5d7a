"""Parameter files a flight is flown with: ``quadsitl fly --params`` and
``RunConfig.params_file`` / ``params`` (in process and through the stack)."""

from __future__ import annotations

import pytest

from firmware_py.build import build_flight_controller
from firmware_py.params import ParamTable
from quadbase.scenario import load_scenario
from quadsitl.cli import main
from quadsitl.param_files import apply_params, read_param_file, write_param_file
from quadsitl.runner import RunConfig
from quadsitl.stack_runner import FC_PARAMS, stack_config_for
from quadsitl.vehicles import vehicle_config_for
from simulator.airframe import get_airframe


def _fc():
    return build_flight_controller(vehicle_config_for(get_airframe("report")), "default")


def test_both_layouts_are_read(tmp_path):
    mavproxy = tmp_path / "a.params"
    write_param_file(mavproxy, [("ROLL_P", 30.5), ("CTL_ALT_P", 2.25)], comments=("tuned",))
    qgc = tmp_path / "b.params"
    qgc.write_text("# QGroundControl\n1\t1\tROLL_P\t30.5\t9\n1\t1\tCTL_ALT_P\t2.25\t9\n")
    assert read_param_file(mavproxy) == read_param_file(qgc) == [("ROLL_P", 30.5),
                                                                 ("CTL_ALT_P", 2.25)]


def test_the_values_are_set_in_the_flight_controller():
    fc = _fc()
    apply_params(fc, [("ROLL_P", 30.5), ("CTL_ALT_P", 2.25)])
    assert fc.controller.gains.roll.kp == 30.5
    assert fc.controller.attitude.pids[0].params.kp == 30.5
    assert fc.controller.gains.altitude_p_1_s == 2.25


@pytest.mark.parametrize("line, reason", [("ROLL_PX 3", "unknown parameter 'ROLL_PX'"),
                                          ("ROLL_P 1e9", "out of range")])
def test_a_bad_file_is_refused_before_anything_flies(tmp_path, capsys, line, reason):
    path = tmp_path / "bad.params"
    path.write_text(line + "\n")
    assert main(["fly", "hover", "--in-process", "--params", str(path),
                 "--out", str(tmp_path / "run")]) == 2
    assert reason in capsys.readouterr().err
    assert not (tmp_path / "run").exists()


def test_through_the_stack_the_flight_controller_loads_them_at_start(tmp_path):
    path = tmp_path / "tuned.params"
    write_param_file(path, [("ROLL_P", 30.5), ("CTL_CASCADE", 1.0)])
    cfg = RunConfig(params_file=str(path), params=(("YAW_P", 9.5),))
    stack_cfg, _ = stack_config_for(load_scenario("hover"), cfg, tmp_path)
    args = stack_cfg.fc_args
    assert args[args.index("--params") + 1] == str(tmp_path / FC_PARAMS)
    table = ParamTable.from_flight_controller(_fc())
    assert table.load(tmp_path / FC_PARAMS) == 3  # what quad-fc --params reads
    assert (table.get("ROLL_P"), table.get("CTL_CASCADE"), table.get("YAW_P")) == (
        30.5, 1, 9.5)
