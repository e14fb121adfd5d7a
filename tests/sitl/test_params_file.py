"""quad-fc --params FILE: loaded at start (the vehicle serves the file's values) and
saved at a clean exit (a value set over MAVLink is in the file afterwards)."""

from __future__ import annotations

import time

import pytest
from pymavlink import mavutil

from firmware_py.params import ParamTable

pytestmark = pytest.mark.slow


def _read(conn, name: str, timeout_s: float = 5.0) -> float:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        conn.mav.param_request_read_send(conn.target_system, 1, name.encode(), -1)
        msg = conn.recv_match(type="PARAM_VALUE", blocking=True, timeout=0.5)
        if msg is not None and msg.param_id == name:
            return msg.param_value
    raise AssertionError(f"no PARAM_VALUE for {name}")


def test_a_params_file_is_loaded_at_start_and_saved_at_exit(make_stack, tmp_path):
    from firmware_py.loop import FlightController
    from quadsitl.vehicles import vehicle_config_for
    from simulator.airframe import get_airframe

    table = ParamTable.from_flight_controller(
        FlightController(vehicle_config_for(get_airframe("report")), "default"))
    table.set("ALT_P", 6.5)
    path = tmp_path / "vehicle.params"
    table.save(path)

    stack = make_stack(fc_args=["--params", str(path)]).launch()
    conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{stack.cfg.gcs_port}",
                                      source_system=255)
    try:
        assert conn.wait_heartbeat(timeout=15) is not None
        assert _read(conn, "ALT_P") == pytest.approx(6.5)
        conn.mav.param_set_send(conn.target_system, 1, b"ALT_P", 5.25,
                                mavutil.mavlink.MAV_PARAM_TYPE_REAL32)
        assert _read(conn, "ALT_P") == pytest.approx(5.25)
    finally:
        conn.close()
        codes = stack.close()  # a clean exit: the FC saves the file
    assert codes["fc"] == 0, stack.log_tail()
    saved = {line.split("\t")[2]: float(line.split("\t")[3])
             for line in path.read_text().splitlines() if not line.startswith("#")}
    assert saved["ALT_P"] == pytest.approx(5.25)
