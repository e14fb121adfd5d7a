"""Tests of simulator.environment: Dryden wind, the MIL low-altitude model, ground effect.

Statistical tests use fixed seeds and runs long enough that the tolerance is several
standard deviations of the estimate (see the comment on each run).
"""

import math

import numpy as np
import pytest
from scipy import linalg

from simulator.environment import (
    FOOT_M,
    GRAVITY_M_S2,
    KNOT_M_S,
    Environment,
    GroundEffectParams,
    Wind,
    WindParams,
    dryden_discrete,
    dryden_state_space,
    ground_effect_gain,
    low_altitude_scale_lengths_m,
    low_altitude_sigmas_m_s,
    turbulence_sigma_w_m_s,
)

# Hand-computed MIL-HDBK-1797 low-altitude values: a = 0.177 + 0.000823 h [ft],
# sigma_u/sigma_w = a^-0.4, L_u = h a^-1.2 [ft].
#   h = 20 ft:   a = 0.19346 -> ratio 1.92914, L_u = 143.589 ft
#   h = 100 ft:  a = 0.2593  -> ratio 1.71585, L_u = 505.169 ft
#   h = 1000 ft: a = 1.0     -> ratio 1,       L_u = 1000 ft
HAND_VALUES = [(20.0, 1.92914, 143.589), (100.0, 1.71585, 505.169), (1000.0, 1.0, 1000.0)]

SIGMA_W_MODERATE_M_S = 3.0 * 1852.0 / 3600.0  # 0.1 * 30 kt
SIGMA_UV_100FT_M_S = SIGMA_W_MODERATE_M_S * 1.71585
L_UV_100FT_M = 505.169 * 0.3048
L_W_100FT_M = 100.0 * 0.3048


def dryden_correlation(axis: str, x: float) -> float:
    """Normalised autocorrelation of a Dryden gust at separation x = V tau / L."""
    return math.exp(-x) if axis == "u" else (1.0 - 0.5 * x) * math.exp(-x)


def run_wind(wind: Wind, n: int, dt_s: float, altitude_m: float, airspeed_m_s: float):
    return np.array([wind.update(dt_s, altitude_m, airspeed_m_s) for _ in range(n)])


# --- MIL low-altitude model -----------------------------------------------------------
@pytest.mark.parametrize(("h_ft", "ratio", "_l_u_ft"), HAND_VALUES)
def test_low_altitude_sigmas_match_hand_values(h_ft, ratio, _l_u_ft):
    su, sv, sw = low_altitude_sigmas_m_s(h_ft * FOOT_M, 2.0)
    assert sw == 2.0
    assert su == pytest.approx(2.0 * ratio, rel=2e-5)
    assert sv == su


@pytest.mark.parametrize(("h_ft", "_ratio", "l_u_ft"), HAND_VALUES)
def test_low_altitude_scale_lengths_match_hand_values(h_ft, _ratio, l_u_ft):
    lu, lv, lw = low_altitude_scale_lengths_m(h_ft * FOOT_M)
    assert lu == pytest.approx(l_u_ft * 0.3048, rel=2e-5)
    assert lv == lu
    assert lw == pytest.approx(h_ft * 0.3048, rel=1e-12)


@pytest.mark.parametrize(
    ("level", "w20_kt"), [("none", 0), ("light", 15), ("moderate", 30), ("severe", 45)]
)
def test_named_level_sigma_w_is_a_tenth_of_w20(level, w20_kt):
    assert turbulence_sigma_w_m_s(level) == pytest.approx(0.1 * w20_kt * 0.514444, rel=1e-5)


@pytest.mark.parametrize(
    ("altitude_m", "clamped_ft"), [(-5.0, 10.0), (0.0, 10.0), (1.0, 10.0), (600.0, 1000.0)]
)
def test_altitude_is_clamped_to_the_low_altitude_range(altitude_m, clamped_ft):
    assert low_altitude_scale_lengths_m(altitude_m) == low_altitude_scale_lengths_m(
        clamped_ft * FOOT_M
    )
    assert low_altitude_sigmas_m_s(altitude_m, 1.0) == low_altitude_sigmas_m_s(
        clamped_ft * FOOT_M, 1.0
    )


# --- Forming filters ------------------------------------------------------------------
@pytest.mark.parametrize("axis", ["u", "v", "w"])
def test_state_space_realises_the_dryden_transfer_function(axis):
    sigma, length, speed = 1.7, 40.0, 8.0
    t = length / speed
    a, b, c = dryden_state_space(axis, sigma, length, speed)
    for omega in (0.0, 0.01, 0.2, 1.0, 30.0):
        s = 1j * omega
        h = (c @ np.linalg.solve(s * np.eye(a.shape[0]) - a, b))[0, 0]
        if axis == "u":
            expected = sigma * math.sqrt(2.0 * t / math.pi) / (1.0 + t * s)
        else:
            expected = sigma * math.sqrt(t / math.pi) * (1.0 + math.sqrt(3.0) * t * s)
            expected /= (1.0 + t * s) ** 2
        assert h == pytest.approx(expected, rel=1e-12, abs=1e-15)


@pytest.mark.parametrize("dt_s", [0.001, 0.004, 0.5, 20.0])
@pytest.mark.parametrize("axis", ["u", "v", "w"])
def test_discrete_autocovariance_equals_continuous_at_sample_lags(axis, dt_s):
    sigma, length, speed = 2.0, 50.0, 10.0
    phi, _, c = dryden_discrete(axis, sigma, length, speed, dt_s)
    for k in (0, 1, 7, 100):
        cov = c @ np.linalg.matrix_power(phi, k) @ c
        expected = sigma**2 * dryden_correlation(axis, k * dt_s * speed / length)
        assert cov == pytest.approx(expected, rel=1e-9, abs=1e-12)


@pytest.mark.parametrize("dt_s", [0.001, 0.004])
@pytest.mark.parametrize("axis", ["u", "v", "w"])
def test_discrete_stationary_variance_is_sigma_squared_for_any_dt(axis, dt_s):
    sigma = 2.0
    phi, g, c = dryden_discrete(axis, sigma, 5.0, 10.0, dt_s)
    p = linalg.solve_discrete_lyapunov(phi, g @ g.T)
    assert c @ p @ c == pytest.approx(sigma**2, rel=1e-6)


# --- Wind: statistics -------------------------------------------------------------------
# Moderate turbulence at 100 ft, V = 15 m/s, mean wind towards bearing atan2(8, 6).
# tau_u = L_u / V = 10.3 s; 10 000 tau_u at dt = tau_u / 16 is 160 000 steps. The relative
# std of a variance estimate is sqrt(2 tau / T) = 1.4 % for u (less for v and w), so the
# 10 % tolerance is 7 std; the std of a correlation estimate at lag tau is about 0.008.
AIRSPEED = 15.0
MEAN = (6.0, 8.0, 0.0)
DT_LONG = L_UV_100FT_M / AIRSPEED / 16.0


@pytest.fixture(scope="module")
def long_run():
    wind = Wind(WindParams(mean_wind_ned_m_s=MEAN, turbulence="moderate"), rng=20240601)
    gust = run_wind(wind, 160_000, DT_LONG, L_W_100FT_M, AIRSPEED) - np.array(MEAN)
    u_hat, v_hat = np.array([0.6, 0.8, 0.0]), np.array([-0.8, 0.6, 0.0])
    return {"u": gust @ u_hat, "v": gust @ v_hat, "w": gust[:, 2]}


AXES = [("u", SIGMA_UV_100FT_M_S, L_UV_100FT_M), ("v", SIGMA_UV_100FT_M_S, L_UV_100FT_M),
        ("w", SIGMA_W_MODERATE_M_S, L_W_100FT_M)]  # fmt: skip


@pytest.mark.parametrize(("axis", "sigma", "_length"), AXES)
def test_gust_variance_matches_sigma_squared(long_run, axis, sigma, _length):
    assert np.mean(long_run[axis] ** 2) == pytest.approx(sigma**2, rel=0.10)


@pytest.mark.parametrize(("axis", "sigma", "_length"), AXES)
def test_gust_mean_is_zero(long_run, axis, sigma, _length):
    assert abs(np.mean(long_run[axis])) < 0.1 * sigma


@pytest.mark.parametrize(("axis", "_sigma", "length"), AXES)
def test_gust_autocorrelation_matches_dryden(long_run, axis, _sigma, length):
    x = long_run[axis]
    for lag_in_scale_lengths in (0.5, 1.0, 2.0):
        k = max(1, round(lag_in_scale_lengths * length / (AIRSPEED * DT_LONG)))
        rho = np.mean(x[:-k] * x[k:]) / np.mean(x * x)
        assert rho == pytest.approx(
            dryden_correlation(axis, k * DT_LONG * AIRSPEED / length), abs=0.04
        )


# Explicit sigmas, L = 0.5 m, V = 10 m/s: tau = 0.05 s, 6000 tau per run (1.8 % std).
@pytest.mark.parametrize("dt_s", [0.001, 0.004])
def test_gust_variance_is_the_same_for_1ms_and_4ms_steps(dt_s):
    sigmas = (1.0, 0.5, 2.0)
    params = WindParams(
        turbulence="explicit", sigma_uvw_m_s=sigmas, scale_length_uvw_m=(0.5, 0.5, 0.5)
    )
    gust = run_wind(Wind(params, rng=7), round(300.0 / dt_s), dt_s, 10.0, 10.0)
    assert np.mean(gust**2, axis=0) == pytest.approx(np.square(sigmas), rel=0.10)


def test_turbulence_starts_stationary():
    # 4000 independent first samples: variance estimate std 2.2 %, tolerance 10 %.
    params = WindParams(turbulence="explicit", sigma_uvw_m_s=(1.0, 1.0, 1.0))
    first = np.array([Wind(params, rng=s).update(0.001, 20.0, 5.0) for s in range(4000)])
    assert np.mean(first**2, axis=0) == pytest.approx([1.0, 1.0, 1.0], rel=0.10)


# --- Wind: frames, switches, determinism ----------------------------------------------
@pytest.mark.parametrize(
    ("sigmas", "direction"),
    [((1.0, 0.0, 0.0), (0.6, 0.8, 0.0)), ((0.0, 1.0, 0.0), (-0.8, 0.6, 0.0)),
     ((0.0, 0.0, 1.0), (0.0, 0.0, 1.0))],
)  # fmt: skip
def test_gust_axes_follow_the_mean_wind(sigmas, direction):
    params = WindParams(mean_wind_ned_m_s=(3.0, 4.0, 0.5), turbulence="explicit",
                        sigma_uvw_m_s=sigmas, scale_length_uvw_m=(1.0, 1.0, 1.0))  # fmt: skip
    gust = run_wind(Wind(params, rng=3), 200, 0.01, 20.0, 5.0) - np.array([3.0, 4.0, 0.5])
    along = gust @ np.array(direction)
    assert np.allclose(gust, np.outer(along, direction), atol=1e-12)
    assert np.std(along) > 0.1


def test_u_gust_is_north_when_the_mean_wind_is_calm():
    params = WindParams(turbulence="explicit", sigma_uvw_m_s=(1.0, 0.0, 0.0),
                        scale_length_uvw_m=(1.0, 1.0, 1.0))  # fmt: skip
    gust = run_wind(Wind(params, rng=3), 100, 0.05, 20.0, 0.0)
    assert np.all(gust[:, 1:] == 0.0) and np.std(gust[:, 0]) > 0.1


def test_turbulence_none_gives_exactly_the_mean_wind():
    wind = Wind(WindParams(mean_wind_ned_m_s=(1.5, -2.0, 0.25)), rng=1)
    rng = np.random.default_rng(0)
    for dt, alt, speed in zip(rng.uniform(1e-4, 0.1, 50), rng.uniform(-1, 400, 50),
                              rng.uniform(0, 30, 50), strict=True):  # fmt: skip
        assert wind.update(dt, alt, speed) == (1.5, -2.0, 0.25)


def test_disabled_wind_is_still_air():
    params = WindParams(enabled=False, mean_wind_ned_m_s=(5.0, 0.0, 0.0), turbulence="severe")
    assert Wind(params, rng=1).update(0.001, 10.0, 3.0) == (0.0, 0.0, 0.0)


def test_same_seed_gives_the_same_sequence():
    params = WindParams(turbulence="light")
    a = run_wind(Wind(params, rng=42), 500, 0.001, 5.0, 2.0)
    b = run_wind(Wind(params, rng=np.random.default_rng(42)), 500, 0.001, 5.0, 2.0)
    c = run_wind(Wind(params, rng=43), 500, 0.001, 5.0, 2.0)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)


def test_reset_with_seed_replays_the_sequence():
    wind = Wind(WindParams(turbulence="light"), rng=5)
    first = run_wind(wind, 300, 0.002, 5.0, 2.0)
    wind.reset(seed=5)
    assert np.array_equal(run_wind(wind, 300, 0.002, 5.0, 2.0), first)


def test_airspeed_below_the_minimum_uses_the_minimum():
    params = WindParams(turbulence="moderate", min_airspeed_m_s=2.0)
    slow = run_wind(Wind(params, rng=9), 300, 0.01, 15.0, 0.0)
    at_min = run_wind(Wind(params, rng=9), 300, 0.01, 15.0, 2.0)
    assert np.array_equal(slow, at_min)


# --- Wind: injected gusts -------------------------------------------------------------
def test_step_gust_adds_its_velocity_for_its_duration():
    wind = Wind(WindParams(mean_wind_ned_m_s=(1.0, 0.0, 0.0)), rng=1)
    wind.add_gust((0.0, 3.0, -1.0), duration_s=0.01)
    out = run_wind(wind, 15, 0.001, 10.0, 0.0)
    assert np.array_equal(out[:10], np.tile([1.0, 3.0, -1.0], (10, 1)))
    assert np.array_equal(out[10:], np.tile([1.0, 0.0, 0.0], (5, 1)))


def test_one_minus_cosine_gust_peaks_at_half_its_duration():
    wind = Wind(WindParams(), rng=1)
    wind.add_gust((0.0, 0.0, 4.0), duration_s=1.0, shape="1-cos")
    down = run_wind(wind, 120, 0.01, 10.0, 0.0)[:, 2]
    assert down[49] == pytest.approx(4.0)  # t = 0.5 s
    assert down[24] == pytest.approx(2.0)  # t = 0.25 s
    assert down[99] == pytest.approx(0.0, abs=1e-12)
    assert np.all(down[100:] == 0.0)


def test_clear_gusts_removes_injected_gusts():
    wind = Wind(WindParams(), rng=1)
    wind.add_gust((1.0, 1.0, 1.0))
    wind.clear_gusts()
    assert wind.update(0.001, 1.0, 0.0) == (0.0, 0.0, 0.0)


# --- Ground effect --------------------------------------------------------------------
@pytest.mark.parametrize(("z_over_r", "expected"), [(1.0, 1.0 / (1.0 - 1.0 / 16.0)),
                                                    (2.0, 1.0 / (1.0 - 1.0 / 64.0))])  # fmt: skip
def test_ground_effect_matches_cheeseman_bennett(z_over_r, expected):
    assert ground_effect_gain(z_over_r * 0.12, 0.12) == pytest.approx(expected, rel=5e-5)


@pytest.mark.parametrize("height_m", [50.0, 1e3, 1e9, math.inf])
def test_ground_effect_vanishes_far_from_the_ground(height_m):
    assert ground_effect_gain(height_m, 0.1) == pytest.approx(1.0, abs=1e-5)


@pytest.mark.parametrize("height_m", [0.0, -0.01, -10.0, -math.inf, 1e-300])
def test_ground_effect_is_capped_at_and_below_the_ground(height_m):
    assert ground_effect_gain(height_m, 0.1, max_gain=1.4) == pytest.approx(1.4)


def test_ground_effect_is_smooth_decreasing_and_between_one_and_the_cap():
    z = np.linspace(0.0, 3.0, 3001)
    g = np.array([ground_effect_gain(h, 0.5, max_gain=1.5) for h in z])
    assert np.all(np.isfinite(g)) and np.all(g >= 1.0) and np.all(g <= 1.5)
    assert np.all(np.diff(g) <= 0.0)
    # A kink (slope jump s) would give a second difference of s * 1 mm; curvature gives
    # g'' * (1 mm)^2, about 4e-5 at the cap's knee.
    assert np.max(np.abs(np.diff(g, 2))) < 2e-4


def test_disabled_ground_effect_has_unit_gain():
    assert GroundEffectParams(enabled=False).gain(0.05, 0.1) == 1.0
    assert GroundEffectParams().gain(0.1, 0.1) == pytest.approx(16.0 / 15.0, rel=5e-5)


# --- Bundle ---------------------------------------------------------------------------
def test_environment_defaults_and_switches():
    env = Environment()
    assert env.gravity_m_s2 == GRAVITY_M_S2 == 9.80665
    assert env.gravity_ned_m_s2 == (0.0, 0.0, 9.80665)
    assert env.wind_enabled and env.ground_effect_enabled
    off = Environment(wind=WindParams(enabled=False), ground_effect=GroundEffectParams(False))
    assert not off.wind_enabled and not off.ground_effect_enabled
    assert isinstance(env.make_wind(rng=1), Wind)
    assert pytest.approx(0.514444, rel=1e-6) == KNOT_M_S


# --- Bad arguments --------------------------------------------------------------------
@pytest.mark.parametrize(
    ("args", "name"),
    [((math.nan, 10.0, 1.0), "dt_s"), ((-0.001, 10.0, 1.0), "dt_s"), ((0.0, 10.0, 1.0), "dt_s"),
     ((math.inf, 10.0, 1.0), "dt_s"), ((0.001, math.nan, 1.0), "altitude_m"),
     ((0.001, 10.0, math.nan), "airspeed_m_s"), ((0.001, 10.0, -1.0), "airspeed_m_s")],
)  # fmt: skip
@pytest.mark.parametrize("turbulence", ["none", "light"])
def test_wind_update_rejects_bad_arguments(args, name, turbulence):
    with pytest.raises(ValueError, match=name):
        Wind(WindParams(turbulence=turbulence), rng=1).update(*args)


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [({"mean_wind_ned_m_s": (1.0, 2.0)}, "mean_wind_ned_m_s"),
     ({"mean_wind_ned_m_s": (1.0, math.nan, 0.0)}, "mean_wind_ned_m_s"),
     ({"turbulence": "gale"}, "turbulence"), ({"turbulence": "explicit"}, "sigma_uvw_m_s"),
     ({"turbulence": "explicit", "sigma_uvw_m_s": (1.0, -1.0, 1.0)}, "sigma_uvw_m_s"),
     ({"scale_length_uvw_m": (1.0, 0.0, 1.0)}, "scale_length_uvw_m"),
     ({"min_airspeed_m_s": 0.0}, "min_airspeed_m_s"),
     ({"min_airspeed_m_s": math.nan}, "min_airspeed_m_s")],
)  # fmt: skip
def test_wind_params_reject_bad_values(kwargs, name):
    with pytest.raises(ValueError, match=name):
        WindParams(**kwargs)


@pytest.mark.parametrize(
    ("args", "name"),
    [((math.nan, 0.1), "height_m"), ((1.0, 0.0), "rotor_radius_m"),
     ((1.0, math.nan), "rotor_radius_m"), ((1.0, 0.1, 0.9), "max_gain"),
     ((1.0, 0.1, math.nan), "max_gain")],
)  # fmt: skip
def test_ground_effect_rejects_bad_arguments(args, name):
    with pytest.raises(ValueError, match=name):
        ground_effect_gain(*args)


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [({"velocity_ned_m_s": (1.0, 2.0)}, "velocity_ned_m_s"),
     ({"velocity_ned_m_s": (1.0, 2.0, 3.0), "duration_s": -1.0}, "duration_s"),
     ({"velocity_ned_m_s": (1.0, 2.0, 3.0), "duration_s": math.nan}, "duration_s"),
     ({"velocity_ned_m_s": (1.0, 2.0, 3.0), "shape": "1-cos"}, "duration_s"),
     ({"velocity_ned_m_s": (1.0, 2.0, 3.0), "shape": "square"}, "shape")],
)  # fmt: skip
def test_add_gust_rejects_bad_arguments(kwargs, name):
    with pytest.raises(ValueError, match=name):
        Wind(WindParams()).add_gust(**kwargs)


@pytest.mark.parametrize(
    ("call", "name"),
    [(lambda: dryden_discrete("u", 1.0, 1.0, 1.0, -0.1), "dt_s"),
     (lambda: dryden_state_space("x", 1.0, 1.0, 1.0), "axis"),
     (lambda: dryden_state_space("u", 1.0, 1.0, 0.0), "airspeed_m_s"),
     (lambda: GroundEffectParams(max_gain=0.5), "max_gain"),
     (lambda: Environment(gravity_m_s2=math.nan), "gravity_m_s2"),
     (lambda: turbulence_sigma_w_m_s("storm"), "level")],
)  # fmt: skip
def test_other_constructors_reject_bad_arguments(call, name):
    with pytest.raises(ValueError, match=name):
        call()
