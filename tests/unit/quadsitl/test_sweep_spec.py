"""Sweep specifications: the shipped ones, the three samplings, the case identities and
seeds, every kind of bad input (one line naming the file and the key, before any
flight), and fly_case's contract with a runner that raises."""

from __future__ import annotations

import hashlib
import json
import math
from collections import Counter

import numpy as np
import pytest

import quadsitl.sweep.case as case_module
from quadsitl.runner import RunConfig, wind_from_speed
from quadsitl.sweep.case import fly_case, reproduce_command
from quadsitl.sweep.spec import (
    PARAMETERS,
    SpecError,
    case_id,
    derived_seed,
    load_spec,
    parse_spec,
    shipped_specs,
)
from simulator.sensor_suite import SensorConfig


def spec(text: str, source: str = "s.toml"):
    return parse_spec(text, source=source)


LHS = """
sampling = "latin-hypercube"
count = 50
seed = 7
[fixed]
scenario = "hover"
[parameters]
mass_scale = { min = 0.8, max = 1.3 }
noise_scale = { min = 1.0, max = 3.0 }
gains = ["report", "default"]
turbulence = ["none", "light", "moderate"]
"""


def test_shipped_specs_load_by_name():
    assert {"seeds", "robustness"} <= set(shipped_specs())
    seeds = load_spec("seeds")
    cases = seeds.cases()
    assert seeds.name == "seeds" and seeds.swept == ("seed",)
    assert [c.inputs["seed"] for c in cases] == list(range(1, 201))
    assert {c.inputs["scenario"] for c in cases} == {"report-altitude-step"}
    robustness = load_spec("robustness")
    assert robustness.sampling == "latin-hypercube" and len(robustness.cases()) == 500
    assert {"mass_scale", "inertia_scale", "wind_speed_m_s", "noise_scale",
            "gains"} <= set(robustness.swept)
    assert {c.inputs["gains"] for c in robustness.cases()} == {"report", "default"}
    assert robustness.estimated_case_s > seeds.estimated_case_s > 0.5


def test_a_spec_loads_by_path_with_paths_relative_to_it(tmp_path):
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "my-hover.toml").write_text(_hover_scenario_text())
    path = tmp_path / "mine.toml"
    path.write_text('[fixed]\nscenario = "sub/my-hover.toml"\n[parameters]\n'
                    'gains = ["report", "default"]\n')
    loaded = load_spec(str(path))
    assert loaded.name == "mine" and loaded.source == str(path)
    scenario = loaded.cases()[0].inputs["scenario"]
    assert scenario == str((tmp_path / "sub" / "my-hover.toml").resolve())


def _hover_scenario_text() -> str:
    return ('name = "my-hover"\nduration_s = 2.0\nstart = "hover"\n'
            'initial_altitude_m = 1.0\ninput = "setpoint"\n'
            '[channels.altitude]\npoints = [[0.0, 1.0]]\n')


def test_every_case_has_every_input_and_its_id_is_the_hash_of_them():
    cases = spec(LHS).cases()
    for c in cases:
        assert list(c.inputs) == list(PARAMETERS)
        text = json.dumps(c.inputs, sort_keys=True, separators=(",", ":"))
        assert c.case_id == hashlib.sha256(text.encode()).hexdigest()[:16] == case_id(c.inputs)
    assert len({c.case_id for c in cases}) == len(cases)
    assert [c.index for c in cases] == list(range(50))


def test_the_same_spec_gives_the_same_cases_and_another_seed_others():
    a, b = spec(LHS).cases(), spec(LHS).cases()
    assert [c.inputs for c in a] == [c.inputs for c in b]
    other = spec(LHS.replace("seed = 7", "seed = 8")).cases()
    assert [c.inputs["mass_scale"] for c in other] != [c.inputs["mass_scale"] for c in a]


def test_latin_hypercube_uses_each_stratum_once_and_lists_evenly():
    n = 50
    cases = spec(LHS).cases()
    for name, low, high in (("mass_scale", 0.8, 1.3), ("noise_scale", 1.0, 3.0)):
        values = np.array([c.inputs[name] for c in cases])
        assert np.all((values >= low) & (values <= high))
        strata = np.floor((values - low) / (high - low) * n).astype(int)
        assert sorted(strata) == list(range(n))
    for name, k in (("gains", 2), ("turbulence", 3)):
        counts = Counter(c.inputs[name] for c in cases).values()
        assert len(counts) == k and max(counts) - min(counts) <= 1


def test_adding_a_parameter_leaves_the_other_columns_as_they_were():
    before = spec(LHS).cases()
    after = spec(LHS + "inertia_scale = { min = 0.8, max = 1.3 }\n").cases()
    assert [c.inputs["mass_scale"] for c in after] == [c.inputs["mass_scale"] for c in before]
    assert len({c.inputs["inertia_scale"] for c in after}) == 50


def test_random_sampling_draws_inside_the_ranges_from_the_lists():
    text = LHS.replace("latin-hypercube", "random").replace("count = 50", "count = 400")
    cases = spec(text).cases()
    mass = np.array([c.inputs["mass_scale"] for c in cases])
    assert mass.min() >= 0.8 and mass.max() <= 1.3
    assert abs(mass.mean() - 1.05) < 0.03  # uniform: mean 1.05, std of the mean 0.007
    assert {c.inputs["turbulence"] for c in cases} == {"none", "light", "moderate"}


def test_grid_is_the_product_with_the_last_parameter_fastest():
    g = spec('[fixed]\nscenario = "hover"\n[parameters]\ngains = ["report", "default"]\n'
             'mass_scale = { min = 0.8, max = 1.2, num = 3 }\n')
    rows = [(c.inputs["gains"], c.inputs["mass_scale"]) for c in g.cases()]
    assert rows == [(gn, m) for gn in ("report", "default")
                    for m in np.linspace(0.8, 1.2, 3).tolist()]
    assert g.count_cases() == 6 and g.swept == ("gains", "mass_scale")


def test_count_cases_does_not_build_a_million():
    big = spec(LHS.replace("count = 50", "count = 1000000"))
    assert big.count_cases() == 1_000_000
    grid = spec('[fixed]\nscenario = "hover"\n[parameters]\nseed = { start = 0, count = 1000 }\n'
                'mass_scale = { min = 0.8, max = 1.2, num = 1000 }\n')
    assert grid.count_cases() == 1_000_000


def test_case_seeds_are_derived_unless_fixed_or_swept():
    derived = spec(LHS).cases()
    assert [c.inputs["seed"] for c in derived] == [derived_seed(7, i) for i in range(50)]
    assert len({c.inputs["seed"] for c in derived}) == 50
    fixed = spec(LHS.replace('scenario = "hover"', 'scenario = "hover"\nseed = 3')).cases()
    assert {c.inputs["seed"] for c in fixed} == {3}
    assert "seed" not in spec(LHS).swept


def test_defaults_follow_the_scenario_and_quadsitl_fly():
    c = spec('[fixed]\nscenario = "report-altitude-step"\n[parameters]\n'
             'mass_scale = [1.0, 1.1]\n').cases()[0]
    assert c.inputs["gains"] == "report"  # the scenario's suggestion, as fly takes it
    assert c.inputs["airframe"] == "report" and c.inputs["controller"] == "pid"
    assert c.inputs["wind_speed_m_s"] == 0.0 and c.inputs["turbulence"] == "none"


def test_wind_components_become_speed_and_direction():
    cases = spec('[fixed]\nscenario = "hover"\nwind_east_m_s = 0.0\n[parameters]\n'
                 'wind_north_m_s = [-3.0, 4.0]\n').cases()
    south_going, north_going = (c.inputs for c in cases)
    assert south_going["wind_speed_m_s"] == 3.0 and south_going["wind_dir_deg"] == 0.0
    assert north_going["wind_speed_m_s"] == 4.0 and north_going["wind_dir_deg"] == 180.0
    # and the runner's wind blows where the components say
    wind = wind_from_speed(4.0, 180.0)
    assert wind is not None
    assert np.allclose(wind.mean_wind_ned_m_s, (4.0, 0.0, 0.0), atol=1e-12)


def test_wind_from_speed_comes_from_its_direction():
    east_wind = wind_from_speed(5.0, 90.0, "light")
    assert east_wind is not None and east_wind.turbulence == "light"
    assert np.allclose(east_wind.mean_wind_ned_m_s, (0.0, -5.0, 0.0), atol=1e-12)
    assert wind_from_speed(0.0, 123.0) is None  # still air: the scenario's own


def test_noise_scale_multiplies_every_noise_and_one_is_the_same_config():
    base = SensorConfig()
    assert base.noise_scaled(1.0) is base
    k3 = base.noise_scaled(3.0)
    assert k3.imu.gyro_noise_density_rad_s_sqrt_hz == 3 * base.imu.gyro_noise_density_rad_s_sqrt_hz
    assert k3.imu.accel_noise_density_m_s2_sqrt_hz == 3 * base.imu.accel_noise_density_m_s2_sqrt_hz
    assert k3.mag.noise_std_gauss == 3 * base.mag.noise_std_gauss
    assert k3.baro.noise_std_hpa == 3 * base.baro.noise_std_hpa
    assert k3.gps.horizontal_noise_std_m == 3 * base.gps.horizontal_noise_std_m
    assert k3.imu.gyro_turn_on_bias_std_rad_s == base.imu.gyro_turn_on_bias_std_rad_s


@pytest.mark.parametrize("text, key", [
    ("name = 'x'\nbogus = 1\n[fixed]\nscenario = 'hover'\n", "bogus"),
    ("[fixed]\nscenario = 'hover'\nmass = 1.2\n", "fixed.mass"),
    ("[fixed]\nscenario = 'hover'\n[parameters]\nmass_scale = [1.0, 5.0]\n",
     "parameters.mass_scale[1]"),
    ("[fixed]\nscenario = 'hover'\nnoise_scale = -1\n", "fixed.noise_scale"),
    ("[fixed]\nscenario = 'hover'\nmotor_efficiency = 1.5\n", "fixed.motor_efficiency"),
    ("[fixed]\nscenario = 'hover'\nwind_dir_deg = 400\n", "fixed.wind_dir_deg"),
    ("[fixed]\nscenario = 'no-such-scenario'\n", "fixed.scenario"),
    ("[fixed]\nscenario = 'hover'\nairframe = 'no-such-airframe'\n", "fixed.airframe"),
    ("[fixed]\nscenario = 'hover'\ngains = 'aggressive'\n", "fixed.gains"),
    ("[fixed]\nscenario = 'hover'\ncontroller = 'fuzzy'\n", "fixed.controller"),
    ("[fixed]\nscenario = 'hover'\nturbulence = 'extreme'\n", "fixed.turbulence"),
    ("[fixed]\nscenario = 'hover'\nmass_scale = 'heavy'\n", "fixed.mass_scale"),
    ("[fixed]\nscenario = 'hover'\nseed = -1\n", "fixed.seed"),
    ("[fixed]\nscenario = 'hover'\nseed = 1.5\n", "fixed.seed"),
    ("sampling = 'sobol'\n[fixed]\nscenario = 'hover'\n", "sampling"),
    ("sampling = 'random'\ncount = 0\n[fixed]\nscenario = 'hover'\n", "count"),
    ("sampling = 'random'\n[fixed]\nscenario = 'hover'\n", "count"),
    ("count = 10\n[fixed]\nscenario = 'hover'\n", "count"),
    ("[fixed]\nscenario = 'hover'\n[parameters]\ngains = []\n", "parameters.gains"),
    ("[fixed]\nscenario = 'hover'\n[parameters]\nmass_scale = { min = 0.8, max = 1.2 }\n",
     "parameters.mass_scale.num"),
    ("sampling = 'random'\ncount = 5\n[fixed]\nscenario = 'hover'\n[parameters]\n"
     "mass_scale = { min = 0.8, max = 1.2, num = 3 }\n", "parameters.mass_scale.num"),
    ("[fixed]\nscenario = 'hover'\n[parameters]\nmass_scale = { min = 1.2, max = 0.8, "
     "num = 2 }\n", "parameters.mass_scale"),
    ("[fixed]\nscenario = 'hover'\n[parameters]\ngains = { min = 0, max = 1, num = 2 }\n",
     "parameters.gains"),
    ("[fixed]\nscenario = 'hover'\nmass_scale = 1.1\n[parameters]\nmass_scale = [1.0, 1.2]\n",
     "parameters.mass_scale"),
    ("[fixed]\nscenario = 'hover'\n[parameters]\nseed = { start = 1 }\n", "parameters.seed"),
    ("[fixed]\nscenario = 'hover'\n[parameters]\ngains = ['report', 'report']\n",
     "parameters.gains[1]"),
    ("[parameters]\ngains = ['report', 'default']\n", "scenario"),
    ("[fixed]\nscenario = 'hover'\nwind_north_m_s = 1.0\n", "wind_east_m_s"),
    ("[fixed]\nscenario = 'hover'\nwind_north_m_s = 1.0\nwind_east_m_s = 1.0\n"
     "wind_speed_m_s = 2.0\n", "wind_speed_m_s"),
    ("sampling = 'latin-hypercube'\ncount = 5\n[fixed]\nscenario = 'hover'\nseed = 1\n"
     "[parameters]\ngains = ['report', 'default']\n", "count"),
    ("[fixed\nscenario = 'hover'\n", "invalid TOML"),
])
def test_bad_input_is_one_line_naming_the_file_and_the_key(text, key):
    with pytest.raises(SpecError) as info:
        spec(text, source="my-sweep.toml")
    message = str(info.value)
    assert "\n" not in message
    assert message.startswith("my-sweep.toml: ")
    assert key in message


def test_repeated_cases_are_refused():
    text = ("sampling = 'random'\ncount = 4\n[fixed]\nscenario = 'hover'\nseed = 1\n"
            "[parameters]\ngains = ['report', 'default']\nturbulence = ['none', 'light']\n")
    with pytest.raises(SpecError, match="same inputs"):
        spec(text)  # 4 random draws of 4 combinations: a repeat (with this seed)


def test_an_unknown_spec_name_says_what_is_shipped():
    with pytest.raises(SpecError, match="seeds"):
        load_spec("no-such-spec")


def test_fly_case_turns_a_raising_flight_into_a_failed_row(monkeypatch):
    def broken(scenario, cfg):
        raise ZeroDivisionError("a bad\nflight")

    monkeypatch.setattr(case_module, "run_scenario", broken)
    inputs = spec('[fixed]\nscenario = "hover"\n').cases()[0].inputs
    row = fly_case(dict(inputs))
    assert row["status"] == "failed" and row["passed"] is False
    assert row["error"] == "ZeroDivisionError: a bad flight"
    assert all(row[k] == v for k, v in inputs.items())
    assert math.isnan(row["sim_time_s"]) and row["wall_time_s"] >= 0.0
    bad = fly_case({"scenario": "no-such-scenario"})
    assert bad["status"] == "failed" and "no-such-scenario" in bad["error"]
    assert fly_case({"scenario": "hover", "bogus": 1})["status"] == "failed"


def test_fly_case_lets_an_interrupt_through(monkeypatch):
    def interrupted(scenario, cfg):
        raise KeyboardInterrupt

    monkeypatch.setattr(case_module, "run_scenario", interrupted)
    with pytest.raises(KeyboardInterrupt):
        fly_case({"scenario": "hover"})


def test_reproduce_command_names_every_perturbation_exactly():
    inputs = {"scenario": "hover", "gains": "default", "mass_scale": 1.2345678901234567,
              "wind_speed_m_s": 3.0, "wind_dir_deg": 45.0, "turbulence": "light", "seed": 9}
    command = reproduce_command(inputs)
    assert command.startswith("quadsitl fly hover --in-process --gains default ")
    assert "--mass-scale 1.2345678901234567" in command and "--seed 9" in command
    assert "--turbulence light" in command and "--thrust-scale" not in command
    assert "--out runs/case-" in command


def test_run_config_refuses_perturbations_out_of_their_range():
    for bad in ({"motor_efficiency": 0.0}, {"thrust_scale": -1.0}, {"noise_scale": math.nan},
                {"plant_mass_scale": 0.0}):
        with pytest.raises(ValueError, match=next(iter(bad))):
            RunConfig(**bad)


def test_wind_goes_through_the_stack_and_the_other_perturbations_are_refused(tmp_path):
    from quadbase.scenario import load_scenario
    from quadsitl.stack_runner import stack_config_for

    scenario = load_scenario("hover")
    cfg = RunConfig(wind=wind_from_speed(3.0, 90.0, "light"))
    stack_cfg, _ = stack_config_for(scenario, cfg, tmp_path)
    args = list(stack_cfg.sim_args)
    north, east, down = (float(v) for v in args[args.index("--wind") + 1].split(","))
    assert (north, east, down) == pytest.approx((0.0, -3.0, 0.0), abs=1e-12)
    assert args[args.index("--turbulence") + 1] == "light"
    for knob in ("motor_efficiency", "thrust_scale", "noise_scale", "plant_mass_scale"):
        with pytest.raises(ValueError, match="not supported through the stack"):
            stack_config_for(scenario, RunConfig(**{knob: 0.9}), tmp_path)


def test_fly_refuses_a_perturbation_out_of_range_in_one_line(capsys, tmp_path):
    from quadsitl.cli import main

    out = str(tmp_path / "run")
    with pytest.raises(SystemExit) as info:
        main(["fly", "hover", "--in-process", "--motor-efficiency", "0", "--out", out])
    assert info.value.code == 2
    assert "--motor-efficiency: must be in (0, 1]" in capsys.readouterr().err
    # through the stack: the plant process has no such option; nothing starts
    assert main(["fly", "hover", "--mass-scale", "1.2", "--noise-scale", "2",
                 "--out", out]) == 2
    err = capsys.readouterr().err
    assert "--mass-scale, --noise-scale: in process only" in err and err.count("\n") == 1
    assert not (tmp_path / "run").exists()


def test_a_spec_keeps_its_text_and_its_hash_follows_the_content():
    text = LHS
    assert spec(text).text == text
    assert spec(text).spec_hash == spec("# a comment\n" + text).spec_hash
    assert spec(text).spec_hash != spec(text.replace("count = 50", "count = 51")).spec_hash
    assert load_spec("seeds").text.startswith("#")
