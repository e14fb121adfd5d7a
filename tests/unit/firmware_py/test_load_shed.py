"""The ground-station input cap: a token bucket on processing time."""

import math

import pytest

from firmware_py.load_shed import ShareLimiter


def test_a_flood_gets_at_most_its_share_of_wall_time_in_the_long_run():
    lim = ShareLimiter(share=0.1, burst_s=0.02)
    t, busy = 0.0, 0.0
    while t < 10.0:  # a greedy worker: works 1 ms whenever allowed, else waits until told
        if lim.allowed(t):
            lim.spend(t, t + 1e-3)
            busy += 1e-3
            t += 1e-3
        else:
            t = lim.resume_at(t)
    assert busy == pytest.approx(0.1 * 10.0 + 0.02, abs=2e-3)  # the share plus one burst
    assert lim.pauses > 100
    assert lim.paused_s == pytest.approx(10.0 - busy, rel=0.05)


def test_ordinary_traffic_is_never_held_back():
    lim = ShareLimiter(share=0.1, burst_s=0.02)
    for k in range(5000):  # 50 Hz sticks at 100 us each, and a 5 ms parameter download
        t = k * 0.02
        assert lim.allowed(t)
        lim.spend(t, t + (5e-3 if k % 500 == 0 else 1e-4))
    assert lim.pauses == 0 and lim.paused_s == 0.0


def test_after_the_budget_is_spent_it_resumes_when_refilled():
    lim = ShareLimiter(share=0.5, burst_s=0.01)
    lim.spend(0.0, 0.03)  # 30 ms of work: 10 ms budget + 15 ms refill during it, 5 ms owed
    assert not lim.allowed(0.03)
    resume = lim.resume_at(0.03)
    assert resume == pytest.approx(0.03 + 0.005 / 0.5, abs=1e-6)
    assert lim.allowed(resume + 1e-6)
    assert lim.resume_at(resume + 1e-6) == resume + 1e-6


@pytest.mark.parametrize("share, burst", [(0.0, 0.02), (1.5, 0.02), (math.nan, 0.02),
                                          (0.1, 0.0), (0.1, -1.0), (0.1, math.inf)])
def test_bad_settings_are_refused_naming_them(share, burst):
    with pytest.raises(ValueError, match="share|burst_s"):
        ShareLimiter(share, burst)
