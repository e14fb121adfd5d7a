"""From a flight to a flown model: ``quadsitl fly sysid`` writes a run folder,
``quadsitl identify`` turns it into an airframe file, and ``quadsitl fly hover
--airframe FILE`` flies that file."""

from __future__ import annotations

import json

import pytest

from quadbase.scenario import shipped_scenarios
from quadsitl.cli import main
from simulator.airframe import get_airframe, load_airframe

pytest.importorskip("quadsitl.identify.estimate", reason="the estimator is not in this tree")
if "sysid" not in shipped_scenarios():
    pytest.skip("no sysid scenario in this tree", allow_module_level=True)


@pytest.fixture(scope="module")
def identified(tmp_path_factory):
    """The sysid flight of the report airframe and its identification (the mass as the
    scale reference)."""
    root = tmp_path_factory.mktemp("identify")
    assert main(["fly", "sysid", "--in-process", "--airframe", "report",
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


def test_identified_thrust_and_inertia_are_the_airframes(identified):
    root, _ = identified
    true, ident = get_airframe("report"), load_airframe(root / "ident" / "airframe.toml")
    # the floors: thrust coefficient within 3 %, inertia diagonal within 10 %
    t_true = true.thrust_coeff_n_s2 * true.rotor_speed_max_rad_s**2
    t_ident = ident.thrust_coeff_n_s2 * ident.rotor_speed_max_rad_s**2
    assert t_ident == pytest.approx(t_true, rel=0.03)
    for k in range(3):
        assert ident.inertia_kg_m2[k][k] == pytest.approx(true.inertia_kg_m2[k][k], rel=0.10)


def test_identified_airframe_file_flies_a_hover(identified):
    root, _ = identified
    assert main(["fly", "hover", "--in-process", "--airframe",
                 str(root / "ident" / "airframe.toml"), "--out", str(root / "hover")]) == 0
    metrics = json.loads((root / "hover" / "metrics.json").read_text())
    assert abs(metrics["channels"]["altitude"]["steady_state_error"]) < 0.1
