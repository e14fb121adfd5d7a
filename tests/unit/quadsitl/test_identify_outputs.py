"""The identification's files: the airframe TOML reads back to the same airframe; the
report grades only what was identified."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from quadsitl.identify.outputs import airframe_toml
from quadsitl.identify.report import _rows
from simulator.airframe import PRESETS, load_airframe


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_airframe_file_reads_back_to_the_same_airframe(tmp_path, name):
    path = tmp_path / "a.toml"
    path.write_text(airframe_toml(PRESETS[name], ["a header line", ""]))
    assert load_airframe(path) == PRESETS[name]
    assert path.read_text().startswith("# a header line\n#\n")


def test_airframe_file_takes_numpy_scalars_a_fit_computes(tmp_path):
    a = replace(PRESETS["iris"], mass_kg=np.float64(1.62), thrust_linear_esc=np.bool_(True))
    path = tmp_path / "a.toml"
    path.write_text(airframe_toml(a))
    back = load_airframe(path)
    assert back.mass_kg == 1.62 and back.thrust_linear_esc is True


class _Ident:
    def table(self):
        return [("mass_kg", 0.66, 0.002, "kg"), ("gyro_bias_x_rad_s", 0.0, math.nan, "rad/s")]


def test_report_grades_estimates_not_the_base_airframes_placeholders():
    rows = _rows(_Ident(), {"mass_kg": 0.65, "gyro_bias_x_rad_s": 0.006})
    assert rows[0]["error_pct"] == pytest.approx(100 * 0.01 / 0.65)
    assert rows[1]["truth"] == 0.006 and rows[1]["error_pct"] is None
