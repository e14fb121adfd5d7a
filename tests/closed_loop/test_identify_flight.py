"""From a flight to a flown model: ``quadsitl fly`` writes the run folder of an
excitation flight, ``quadsitl identify`` turns it into an airframe file, and ``quadsitl
fly hover --airframe FILE`` flies that file.

The flights: the shipped ``sysid`` scenario (the flight controller's SYSTEMID mode) and
a set-point flight of doublets and sustained tilts (the estimator's test flight), each
where the tree has it, logging its sensors.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from helpers.identify_logs import sensor_scenario

from quadbase.scenario import shipped_scenarios
from quadsitl.cli import main
from simulator.airframe import get_airframe, load_airframe

pytest.importorskip("quadsitl.identify.estimate", reason="the estimator is not in this tree")

DOUBLETS = Path(__file__).parents[1] / "helpers" / "scenarios" / "sysid-doublets.toml"
FLIGHTS = (["sysid"] if "sysid" in shipped_scenarios() else []) + (
    [DOUBLETS] if DOUBLETS.is_file() else [])
if not FLIGHTS:
    pytest.skip("no excitation flight in this tree", allow_module_level=True)


@pytest.fixture(scope="module", params=FLIGHTS, ids=lambda f: Path(str(f)).stem)
def identified(request, tmp_path_factory):
    """The flight of the report airframe and its identification (the weighed mass as
    the scale); the folder and the exit status."""
    root = tmp_path_factory.mktemp("identify")
    scenario = sensor_scenario(root, request.param)
    assert main(["fly", str(scenario), "--in-process", "--airframe", "report",
                 "--out", str(root / "run")]) == 0
    code = main(["identify", str(root / "run"), "--mass-kg", "0.65",
                 "--out", str(root / "ident")])
    return root, code


def test_identify_validates_the_model_of_a_simulated_flight(identified):
    root, code = identified
    assert code == 0
    report = json.loads((root / "ident" / "identification.json").read_text())
    assert report["validation"]["passed"]
    # the run folder records its airframe: the report puts the truth beside each value
    by_name = {row["parameter"]: row for row in report["estimates"]}
    assert by_name["max_thrust_per_rotor_n"]["truth"] is not None


def test_identified_thrust_inertia_and_motor_lag_are_the_airframes(identified):
    root, code = identified
    assert code == 0
    true, ident = get_airframe("report"), load_airframe(root / "ident" / "airframe.toml")
    # the floors: thrust within 3 %, inertia within 10 %, motor lag within 15 %
    t_true = true.thrust_coeff_n_s2 * true.rotor_speed_max_rad_s**2
    t_ident = ident.thrust_coeff_n_s2 * ident.rotor_speed_max_rad_s**2
    assert t_ident == pytest.approx(t_true, rel=0.03)
    for k in range(3):
        assert ident.inertia_kg_m2[k][k] == pytest.approx(true.inertia_kg_m2[k][k], rel=0.10)
    assert ident.motor_time_constant_s == pytest.approx(true.motor_time_constant_s, rel=0.15)


def test_identified_airframe_file_flies_a_hover(identified):
    root, code = identified
    assert code == 0
    assert main(["fly", "hover", "--in-process", "--airframe",
                 str(root / "ident" / "airframe.toml"), "--out", str(root / "hover")]) == 0
    metrics = json.loads((root / "hover" / "metrics.json").read_text())
    assert abs(metrics["channels"]["altitude"]["steady_state_error"]) < 0.1
