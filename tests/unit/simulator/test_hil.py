"""HIL message fields: ground truth (HIL_STATE_QUATERNION) and its inverse."""

from __future__ import annotations

import math

import pytest

from simulator.geo import LocalProjection
from simulator.hil import hil_state_quaternion, state_from_hil_state_quaternion
from simulator.rigid_body import euler_to_quat
from simulator.sensors import PX4_HOME


@pytest.mark.parametrize("ned, vel", [((0.0, 0.0, 0.0), (0.0, 0.0, 0.0)),
                                      ((123.4, -56.7, -30.2), (3.21, -1.05, -0.77)),
                                      ((-2500.0, 1800.0, -120.0), (-12.0, 8.5, 2.0))])
def test_ground_truth_decodes_to_the_state_within_the_message_resolution(ned, vel):
    proj = LocalProjection(*PX4_HOME)
    q = euler_to_quat(math.radians(5), math.radians(-8), math.radians(120))
    state = (*ned, *vel, *q, 0.1, -0.2, 0.3)
    msg = hil_state_quaternion(0, state, (0.0, 0.0, -9.8), proj)
    back = state_from_hil_state_quaternion(msg, proj)
    # degE7 latitude is 1.1 cm; longitude at 47 deg 0.75 cm; altitude 1 mm; 1 cm/s.
    assert back[0] == pytest.approx(ned[0], abs=0.006)
    assert back[1] == pytest.approx(ned[1], abs=0.004)
    assert back[2] == pytest.approx(ned[2], abs=0.0005)
    assert back[3:6] == pytest.approx(vel, abs=0.005)
    assert back[6:] == pytest.approx(state[6:], abs=1e-12)


def test_pacing_lateness_percentiles_from_the_histogram():
    from simulator.hil_server import JITTER_BINS, ServerStats, _percentile_us

    stats = ServerStats()
    assert _percentile_us(stats.jitter_hist, 0.5) is None
    for late_us in [5] * 98 + [250, 12_000]:  # 98 on time, one 0.25 ms, one 12 ms
        k = int(late_us / 10)
        stats.jitter_hist[min(k, JITTER_BINS)] += 1
    assert _percentile_us(stats.jitter_hist, 0.50) == 10.0
    assert _percentile_us(stats.jitter_hist, 0.99) == 260.0
    assert _percentile_us(stats.jitter_hist, 1.00) == 10_000.0
