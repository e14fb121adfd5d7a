"""The flight controller's own vehicle files describe the plant presets of the same
names, and the flight-controller process never loads the plant's code."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest

from firmware_py.config import VehicleConfig
from firmware_py.vehicle_presets import load_vehicle, vehicle_presets
from quadbase.process_args import DEFAULT_AIRFRAME
from quadsitl.stack import free_udp_port
from quadsitl.vehicles import derived_vehicle_config
from simulator.airframe import PRESETS


def test_there_is_a_vehicle_file_for_every_plant_preset_and_no_other():
    assert vehicle_presets() == sorted(PRESETS)
    assert DEFAULT_AIRFRAME in vehicle_presets()


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_vehicle_file_matches_the_plant_preset_it_describes(name):
    assert load_vehicle(name) == derived_vehicle_config(PRESETS[name])


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_vehicle_file_hovers_at_the_presets_thrust_to_weight(name):
    """Hover thrust over full thrust is 1 / (thrust-to-weight) of the plant's rotors."""
    v, af = load_vehicle(name), PRESETS[name]
    full_n = len(af.rotors) * af.thrust_coeff_n_s2 * af.rotor_speed_max_rad_s ** 2
    hover_fraction = v.hover_thrust_n / (len(v.rotors) * v.max_thrust_per_rotor_n)
    assert hover_fraction == pytest.approx(af.mass_kg * 9.80665 / full_n, rel=1e-12)


def test_vehicle_toml_round_trips_exactly():
    v = load_vehicle("iris")
    assert VehicleConfig.from_toml(v.to_toml()) == v


def test_an_unknown_preset_names_the_presets_and_the_way_out():
    with pytest.raises(ValueError, match=r"presets are .*quad250.*--vehicle FILE"):
        load_vehicle("x500")
    with pytest.raises(ValueError):
        load_vehicle("../vehicles/report")


def test_the_flight_controller_process_imports_no_plant_code(tmp_path):
    """``python -m firmware_py`` started up and running (links bound, waiting for its
    plant) has loaded no module of ``simulator``; -X importtime lists every import."""
    ports = [free_udp_port() for _ in range(5)]
    cmd = [sys.executable, "-X", "importtime", "-m", "firmware_py",
           "--sim", f"127.0.0.1:{ports[0]}", "--gcs-bind", f"127.0.0.1:{ports[1]}",
           "--gcs", f"127.0.0.1:{ports[2]}", "--api-bind", f"127.0.0.1:{ports[3]}",
           "--api", f"127.0.0.1:{ports[4]}", "--airframe", "quad250",
           "--parent-pid", str(os.getpid())]
    err = tmp_path / "stderr.txt"
    with err.open("wb") as fh:
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=fh)
        try:
            deadline = time.monotonic() + 30.0
            while b"link bound" not in err.read_bytes() and time.monotonic() < deadline:
                assert proc.poll() is None, err.read_text()
                time.sleep(0.05)
            time.sleep(0.5)  # a little of its running loop
        finally:
            proc.send_signal(signal.SIGTERM)
            proc.wait(timeout=10)
    text = err.read_text()
    assert "link bound" in text, text[-2000:]
    imported = [line.rsplit("|", 1)[-1].strip() for line in text.splitlines()
                if line.startswith("import time:")]
    assert "firmware_py.loop" in imported
    assert not [m for m in imported if m.split(".")[0] in ("simulator", "quadsitl", "gcs")]
