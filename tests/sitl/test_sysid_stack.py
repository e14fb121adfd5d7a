"""SYSTEMID set from the ground station over the real stack: ``quad-gcs mode SYSTEMID``
(MAV_CMD_DO_SET_MODE, ArduCopter's mode 25) is refused on the ground, flies its record
in the air (the heartbeat says SYSTEMID), and returns to ALT_HOLD with a status text.

One real-time stack for the module (``module_stack`` of ``conftest.py``); the record is
shortened to 24 s (``SID_T_REC_S``, with ``SID_T_DBL`` 0.8 s) so that the test takes its
wall time only once.
"""

from __future__ import annotations

import pytest
from helpers.tlogs import tlog_messages
from helpers.waiting import wait_until

pytestmark = pytest.mark.slow

READY_S = 30.0
EXIT_FAILED = 1


@pytest.fixture(scope="module")
def stack(module_stack):
    """The module's stack once it has a 3D GPS fix (the take-off's home)."""
    assert wait_until(lambda: "GPS 3D fix" in module_stack.gcs("status", "--wait", "0.5")
                      .stdout, READY_S, 0.5), f"no 3D GPS fix within {READY_S:g} s"
    return module_stack


def test_systemid_is_refused_on_the_ground(stack):
    proc = stack.gcs("mode", "SYSTEMID")
    assert proc.returncode == EXIT_FAILED, (proc.stdout, proc.stderr)
    assert "TEMPORARILY_REJECTED" in proc.stderr and "armed and flying" in proc.stderr


def test_systemid_from_the_gcs_records_and_returns_to_alt_hold(stack, tmp_path):
    tlog = tmp_path / "sysid.tlog"
    stack.gcs.ok("param", "set", "SID_T_DBL", "0.8")  # shorter doublets for a short record
    stack.gcs.ok("param", "set", "SID_T_REC_S", "24")
    assert "Armed" in stack.gcs.arm_when_ready(READY_S, refusals=(
        "estimator not converged", "no sensor data"))
    stack.gcs.ok("takeoff", "6")
    stack.gcs.ok("wait", "--alt", "6", "--within", "0.3", "--hold", "2", "--max", "40")
    assert "Mode SYSTEMID" in stack.gcs.ok("mode", "SYSTEMID", tlog=tlog)
    # held 1 s in ALT_HOLD: the end's text, sent in the cycle of the mode change, can
    # reach the station after the heartbeat that ends the wait
    stack.gcs.ok("wait", "--mode", "ALT_HOLD", "--hold", "1", "--max", "40", tlog=tlog)
    messages = tlog_messages(tlog)
    modes = {m.custom_mode for m in messages
             if m.get_type() == "HEARTBEAT" and m.get_srcSystem() == 1}
    texts = [m.text for m in messages if m.get_type() == "STATUSTEXT"]
    assert 25 in modes  # the heartbeat said SYSTEMID during the record
    # (its start text may come between the two commands' recordings)
    assert "SYSTEMID done (24 s recorded), ALT_HOLD" in texts
    status = stack.gcs.ok("status").splitlines()
    assert abs(float(status[1].split()[1]) - 6.0) < 1.0  # held its altitude band
    stack.gcs.ok("land")
    stack.gcs.ok("wait", "--landed", "--disarmed", "--max", "60")
