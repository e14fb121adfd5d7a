"""The online estimates reach a ground station: NAMED_VALUE_FLOAT over the real stack.

The plant and the flight controller run in real time on free 127.0.0.1 ports (the
``stack`` fixture of ``conftest.py``); ``quad-gcs`` sets MOT_HOVER_LEARN 1, takes off
and records a tlog while the vehicle hovers. The flight controller's vehicle is the
report preset (0.65 kg, 3.187 N per rotor at full command, hover thrust 0.5 at full
battery).
"""

from __future__ import annotations

import pytest
from pymavlink import mavutil

READY_S = 40.0


def _named_values(path) -> dict[str, list[float]]:
    conn = mavutil.mavlink_connection(str(path))
    values: dict[str, list[float]] = {}
    while (msg := conn.recv_match(type="NAMED_VALUE_FLOAT")) is not None:
        values.setdefault(msg.name, []).append(msg.value)
    conn.close()
    return values


@pytest.mark.slow
def test_a_ground_station_sees_the_learnt_hover_thrust_and_mass(stack, tmp_path):
    gcs = stack.gcs
    assert gcs("param", "set", "MOT_HOVER_LEARN", "1").returncode == 0
    gcs.arm_when_ready(READY_S)
    assert gcs("takeoff", "4").returncode == 0
    tlog = tmp_path / "hover.tlog"
    waited = gcs("wait", "--alt", "4", "--within", "0.5", "--hold", "4", "--max", "40",
                 tlog=tlog)
    assert waited.returncode == 0, waited.stdout + waited.stderr
    values = _named_values(tlog)
    assert set(values) >= {"HOVER_THR", "MASS_EST", "THR_EST"}, values.keys()
    hover, mass, thrust = values["HOVER_THR"][-1], values["MASS_EST"][-1], values["THR_EST"][-1]
    print(f"HOVER_THR {hover:.4f}, MASS_EST {mass:.4f} kg, THR_EST {thrust:.4f} N; "
          f"{len(values['HOVER_THR'])} HOVER_THR messages")
    assert 0.5 < hover < 0.55  # full battery under load: a little above 0.5
    assert 0.65 < mass < 0.7  # the held thrust is the full-battery one: the sag reads as mass
    assert thrust == pytest.approx(3.1871612, rel=1e-6)  # held (EST_RLS_HOLD 0)
    assert len(values["HOVER_THR"]) >= 8  # ~3.3 Hz over the hold of 4 s at least
