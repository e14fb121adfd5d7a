"""MAVLink 2 signing through the real stack: a flight controller started with a key
takes commands only from signed ground stations.

The stack (plant and flight controller, real time, free 127.0.0.1 ports) comes from the
``make_stack`` fixture of ``conftest.py``; ``quad-gcs`` runs as a user runs it, and
MAVProxy (the ``MavProxy`` driver of ``test_peers.py``) with and without MAVProxy's own
``signing key PASSPHRASE``.
"""

from __future__ import annotations

import json
import os
import subprocess
import time
from pathlib import Path

import pytest
from helpers.mavproxy import ARM_TIMEOUT_S, MavProxy

from quadbase.signing import KEY_ENV

pytestmark = pytest.mark.slow

PASSPHRASE = "stack-of-secrets"  # one word: MAVProxy splits its command line
ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture
def key_file(tmp_path):
    path = tmp_path / "signing.key"
    path.write_text(PASSPHRASE + "\n")
    return path


@pytest.fixture
def signed_stack(make_stack, key_file, tmp_path):
    """A stack whose flight controller requires signing (its counters written at exit)."""
    return make_stack(signing_key_file=key_file, stats_dir=tmp_path).launch()


def _arm_when_ready(gcs, *options):
    """``quad-gcs OPTIONS arm`` once a second until it arms (the estimator converges
    first) or ``ARM_TIMEOUT_S`` passes; the last run."""
    end = time.monotonic() + ARM_TIMEOUT_S
    while True:
        proc = gcs(*options, "arm")
        if proc.returncode == 0 or time.monotonic() > end:
            return proc
        assert "signing required" not in proc.stderr, proc.stderr
        time.sleep(1.0)


def test_quad_gcs_commands_only_when_it_signs(signed_stack, key_file, tmp_path):
    gcs = signed_stack.gcs
    refused = gcs("arm")
    assert refused.returncode == 1
    assert "refused: signing required" in refused.stderr
    status = gcs("status")  # unsigned peers still read the telemetry
    assert status.returncode == 0 and "disarmed" in status.stdout
    refused = gcs("param", "set", "ALT_P", "6.5")
    assert refused.returncode == 1 and "signing required" in refused.stderr
    assert gcs.ok("param", "get", "ALT_P").split() == ["ALT_P", "7"]  # unchanged, readable

    wrong = tmp_path / "wrong.key"
    wrong.write_text("not the passphrase\n")
    assert gcs("--signing-key-file", str(wrong), "arm").returncode == 4  # dropped: no answer
    armed = _arm_when_ready(gcs, "--signing-key-file", str(key_file))
    assert armed.returncode == 0 and "Armed" in armed.stdout, armed.stderr

    env = dict(os.environ, **{KEY_ENV: PASSPHRASE})  # the key from the environment
    disarm = subprocess.run(gcs.argv("disarm"), capture_output=True, text=True, env=env,
                            timeout=60.0, cwd=ROOT)
    assert disarm.returncode == 0 and "Disarmed" in disarm.stdout, disarm.stderr

    assert signed_stack.alive() == {"sim": True, "fc": True}
    signed_stack.close()
    assert "MAVLink signing on (key from file" in signed_stack.log_tail(200)
    counters = json.loads((tmp_path / "fc_stats.json").read_text())["gcs"]["gcs"]
    assert counters["unsigned_refused"] >= 2 and counters["bad_signature"] >= 1
    assert counters["signed"] > 0


def test_mavproxy_watches_without_the_key_and_arms_with_it(signed_stack, tmp_path):
    pytest.importorskip("MAVProxy.mavproxy", reason="MAVProxy is not installed (pip install "
                        "--no-deps 'mavproxy==1.8.*' pyserial defusedxml pynmeagps)")
    mp = MavProxy(signed_stack.cfg.gcs_port, tmp_path)
    try:
        mp.expect(r"Detected vehicle 1:1", 15.0)  # signed telemetry, read without the key
        mp.expect(r"Mode ALT_HOLD", 5.0)
        mp.expect(r"Received \d+ parameters", 15.0)  # parameter reads are served unsigned
        denied = mp.send("arm throttle")
        mp.expect(r"COMPONENT_ARM_DISARM: DENIED", 5.0, denied)
        time.sleep(1.5)
        hb = mp.command("status HEARTBEAT", r"HEARTBEAT \{[^}]*base_mode : (\d+)")
        assert not int(hb.group(1)) & 128  # MAV_MODE_FLAG_SAFETY_ARMED

        mp.command("module load signing", r"Loaded module signing")
        mp.command(f"signing key {PASSPHRASE}", r"Setup signing key")
        end = time.monotonic() + ARM_TIMEOUT_S
        while True:
            start = mp.send("arm throttle")
            result = mp.expect(r"COMPONENT_ARM_DISARM: (\w+)", 5.0, start).group(1)
            if result == "ACCEPTED" or time.monotonic() > end:
                break
            time.sleep(1.0)
        assert result == "ACCEPTED"
        mp.expect(r"(?<!DIS)ARMED", 5.0, start)
        start = mp.send("disarm")
        mp.expect(r"COMPONENT_ARM_DISARM: ACCEPTED", 5.0, start)
        mp.expect(r"DISARMED", 5.0, start)
    finally:
        code = mp.close()
        print(f"MAVProxy exit code {code}; output:\n{mp.tail()}")
