"""HIL message fields: ground truth (HIL_STATE_QUATERNION) and its inverse."""

from __future__ import annotations

import math

import pytest

from quadbase.geo import PX4_HOME, LocalProjection
from quadbase.hil_messages import state_from_hil_state_quaternion
from quadbase.rotations import euler_to_quat
from simulator.hil_fields import hil_state_quaternion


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
    from simulator.hil_config import JITTER_BINS, ServerStats, _percentile_us

    stats = ServerStats()
    assert _percentile_us(stats.jitter_hist, 0.5) is None
    for late_us in [5] * 98 + [250, 12_000]:  # 98 on time, one 0.25 ms, one 12 ms
        k = int(late_us / 10)
        stats.jitter_hist[min(k, JITTER_BINS)] += 1
    assert _percentile_us(stats.jitter_hist, 0.50) == 10.0
    assert _percentile_us(stats.jitter_hist, 0.99) == 260.0
    assert _percentile_us(stats.jitter_hist, 1.00) == 10_000.0


def _run_chooser(chooser, cycle_s, epochs: int, t0: float = 0.0) -> float:
    """Drive ``chooser`` for ``epochs`` epochs, each cycle lasting ``cycle_s[spin]``."""
    t = t0
    for _ in range(epochs * chooser.epoch_cycles):
        t += cycle_s[chooser.spin]
        chooser.cycle(t)
    return t


def test_poll_chooser_settles_on_the_faster_mode_and_keeps_checking_the_other():
    from quadbase.poll_chooser import PollChooser

    chooser = PollChooser(epoch_cycles=50, explore_every=10)
    chooser.cycle(0.0)
    _run_chooser(chooser, {True: 100e-6, False: 250e-6}, 100)
    blocking, spinning = chooser.epochs
    assert spinning >= 85 and 5 <= blocking <= 12  # one epoch in ten tries blocking
    assert chooser.mean_cycle_s[1] == pytest.approx(100e-6)


def test_poll_chooser_follows_a_change_of_load():
    from quadbase.poll_chooser import PollChooser

    chooser = PollChooser(epoch_cycles=50, explore_every=10)
    chooser.cycle(0.0)
    t = _run_chooser(chooser, {True: 100e-6, False: 250e-6}, 40)
    before = list(chooser.epochs)
    _run_chooser(chooser, {True: 400e-6, False: 150e-6}, 40, t0=t)  # a busy machine
    blocking = chooser.epochs[0] - before[0]
    assert blocking >= 30  # it notices within a few epochs, then checks spinning 1 in 10


def test_poll_chooser_refuses_bad_settings():
    from quadbase.poll_chooser import PollChooser

    with pytest.raises(ValueError, match="epoch_cycles"):
        PollChooser(epoch_cycles=0)
    with pytest.raises(ValueError, match="explore_every"):
        PollChooser(explore_every=1)
