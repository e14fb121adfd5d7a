"""bench/controllers.py, the control-law study, on a tiny subset: its table has every
column and a row per law and case, each case gets its overlay figure, and a flight that
ends on the ground is not called stable."""

from __future__ import annotations

import csv
import importlib.util
import sys
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parents[3] / "bench"
sys.path.insert(0, str(BENCH))  # as when run: the study imports bench/scenarios.py
_spec = importlib.util.spec_from_file_location("controllers", BENCH / "controllers.py")
assert _spec is not None and _spec.loader is not None
study = importlib.util.module_from_spec(_spec)
sys.modules["controllers"] = study  # (dataclasses look their module up there)
_spec.loader.exec_module(study)


def test_one_case_gives_a_row_with_every_column_and_its_figure(tmp_path, capsys):
    assert study.main(["--laws", "pid", "--cases", "report-roll-step", "--jobs", "1",
                       "--out", str(tmp_path)]) == 0
    with (tmp_path / "controllers.csv").open() as fh:
        reader = csv.DictReader(fh)
        rows = list(reader)
    assert tuple(reader.fieldnames or ()) == study.COLUMNS
    assert [(r["case"], r["law"], r["channel"]) for r in rows] == [
        ("report-roll-step", "pid", "roll")]
    row = rows[0]
    assert row["stable"] == "yes"
    # the default PID's 12 deg roll step (README: rise 0.145 s, settling 0.51 s)
    assert 0.1 < float(row["rise_s"]) < 0.2
    assert 0.3 < float(row["settling_s"]) < 0.7
    assert 0.0 < float(row["cycle_med_us"]) <= float(row["cycle_max_us"])
    assert 0.0 <= float(row["saturated_pct"]) <= 100.0
    md = (tmp_path / "controllers.md").read_text().splitlines()
    assert md[0] == "| " + " | ".join(study.COLUMNS) + " |"
    assert md[2].startswith("| report-roll-step | pid | roll | ")
    figure = tmp_path / "report-roll-step.png"
    assert figure.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "table and figures in" in capsys.readouterr().out


def test_a_vehicle_that_falls_out_of_the_sky_is_not_stable(monkeypatch):
    import firmware_py.loop
    from firmware_py.laws.motor_out import MotorOutParams

    # without the motor-out law (MOUT_ENABLED 0) the vehicle falls once motor 1 is dead
    monkeypatch.setattr(firmware_py.loop, "MotorOutParams",
                        lambda: MotorOutParams(enabled=False))
    case = study.Case("motor-out", "motor-failure", "altitude")  # motor 1 dead at 6 s
    row = study.fly((case, "pid", 1))["row"]
    assert row["stable"] == "no"
    assert "impact" in row["why"]


@pytest.mark.parametrize("option, value", [("--laws", "pid,fuzzy"), ("--cases", "loop")])
def test_an_unknown_law_or_case_is_a_usage_error(option, value, capsys):
    with pytest.raises(SystemExit) as exc:
        study.main([option, value])
    assert exc.value.code == 2
    assert "unknown" in capsys.readouterr().err


class _FailingLaw:
    """The PID for ``good_cycles`` cycles, then a NaN torque (a law that breaks)."""

    name = "lqr"

    def __init__(self, vehicle, params=None, good_cycles=750):
        from firmware_py.control import Controller

        self.pid, self.left = Controller("default", vehicle), good_cycles

    def update(self, *args):
        self.left -= 1
        u = self.pid.update(*args)
        return u if self.left > 0 else (u[0], float("nan"), u[2], u[3])

    def reset(self):
        self.pid.reset()


def test_a_law_that_fails_in_flight_is_not_stable_and_is_drawn(tmp_path, monkeypatch):
    from firmware_py.laws import LawKind
    from firmware_py.laws.registry import LAW_FACTORIES

    monkeypatch.setitem(LAW_FACTORIES, LawKind.LQR, _FailingLaw)
    rows, notes = study.study(["pid", "lqr"], ["report-roll-step"], tmp_path, n_jobs=1)
    assert notes == []
    by_law = {row["law"]: row for row in rows}
    assert by_law["pid"]["stable"] == "yes"
    assert by_law["lqr"]["stable"] == "no"
    assert "the PID took over (1 time(s))" in by_law["lqr"]["why"]
    assert (tmp_path / "report-roll-step.png").is_file()
