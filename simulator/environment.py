"""Environment of the plant: gravity, wind with Dryden turbulence, ground effect.

Pure blocks (no clocks, no I/O); each can be switched off.

Wind
    `Wind` returns the velocity of the air in NED [m/s] (where the air moves *to*):
    a constant mean wind plus Dryden turbulence of the MIL-F-8785C / MIL-HDBK-1797
    low-altitude model plus gusts injected with `Wind.add_gust`.

    Turbulence axes: as in the low-altitude model, the longitudinal gust ``u`` lies along
    the horizontal direction of the mean wind (north when the mean wind has no horizontal
    part), ``w`` is vertical (NED down, positive down) and ``v`` completes the right-handed
    triad (``v = w x u``: east when ``u`` is north).

    Airspeed in the filters: the forming filters contain L/V and need V > 0. A hovering
    vehicle sees the frozen turbulence field carried past it by the mean wind, so the
    filters use V = max(airspeed, ``min_airspeed_m_s``): the gust correlation time is
    L / V and never longer than L / ``min_airspeed_m_s``.

    Discretisation: each forming filter is a continuous state-space model driven by white
    noise and is discretised exactly for the step (matrix exponential, Van Loan's method
    for the noise covariance, its Cholesky factor). The state is kept in coordinates whose
    stationary covariance is the identity, so the output variance is sigma^2 for any dt,
    and a change of (dt, V, altitude) keeps the state statistically stationary. In those
    coordinates a filter depends on dt V / L alone, so discretisations are cached on a
    logarithmic grid of dt V / L (cells 1 % wide) shared by all `Wind` objects; one is
    reused while dt, V and altitude stay within `DRYDEN_TOLERANCE` (0.5 %) of the values
    it was made for. The correlation time is thus honoured to within 0.5 % at constant
    (dt, V, altitude) and 2 % at worst; sigma is exact at the last re-discretisation.
    Between re-discretisations a step costs a few float operations.

Ground effect
    `ground_effect_gain` is the Cheeseman-Bennett ratio T_IGE/T_OGE = 1/(1 - (R/(4z))^2)
    with a smooth cap near the ground where the formula diverges (z = R/4).
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass, field
from functools import lru_cache
from types import MappingProxyType
from typing import Literal, NamedTuple

import numpy as np
from scipy import linalg

from quadbase.units import param as _p

__all__ = [
    "DRYDEN_TOLERANCE",
    "DRYDEN_NOISE_INTENSITY",
    "FOOT_M",
    "GRAVITY_M_S2",
    "KNOT_M_S",
    "LOW_ALTITUDE_CEILING_FT",
    "LOW_ALTITUDE_FLOOR_FT",
    "TURBULENCE_W20_KT",
    "DrydenDiscrete",
    "Environment",
    "GroundEffectParams",
    "Wind",
    "WindParams",
    "dryden_discrete",
    "dryden_state_space",
    "ground_effect_gain",
    "low_altitude_scale_lengths_m",
    "low_altitude_sigmas_m_s",
    "turbulence_sigma_w_m_s",
]

GRAVITY_M_S2 = 9.80665
"""Standard gravity [m/s^2] (3rd CGPM, 1901)."""
FOOT_M = 0.3048
"""International foot [m]."""
KNOT_M_S = 1852.0 / 3600.0
"""Knot [m/s]."""

TURBULENCE_W20_KT = MappingProxyType({"none": 0.0, "light": 15.0, "moderate": 30.0, "severe": 45.0})
"""Wind speed at 20 ft [kt] per named turbulence level (MIL-HDBK-1797 low altitude)."""
LOW_ALTITUDE_FLOOR_FT = 10.0
"""Altitudes below this [ft] use it: the scale lengths vanish at the ground."""
LOW_ALTITUDE_CEILING_FT = 1000.0
"""Upper limit [ft] of the low-altitude model; higher altitudes use it."""
DRYDEN_NOISE_INTENSITY = math.pi
"""Intensity q of the white noise driving the forming filters (E[dW^2] = q dt).

The MIL spectra Phi(Omega) are one-sided (sigma^2 = integral of Phi over 0..inf), and
Phi = |H(j Omega)|^2: the filters H are driven by noise of unit one-sided spectral
density, which is a Wiener increment of intensity pi.
"""
DRYDEN_TOLERANCE = 0.005
"""Relative tolerance of the cached discretisation.

A discretisation is reused while dt, V and the altitude stay within this factor of the
values it was made for; it is looked up on a logarithmic grid of dt V / L whose cells
are 2 * DRYDEN_TOLERANCE wide.
"""

TurbulenceLevel = Literal["none", "light", "moderate", "severe", "explicit"]
GustShape = Literal["step", "1-cos"]
_NOISE_ROWS = 256  # rows of 5 normals drawn per call of the generator
_GUST_TIME_TOL_S = 1e-9
_SOFT_CAP_EXPONENT = 4.0  # sharpness of the ground-effect cap


def _finite(name: str, value) -> float:
    """``value`` as a finite float, or ValueError naming ``name``."""
    try:
        out = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(out):
        raise ValueError(f"{name} must be finite, got {out}")
    return out


def _vector3(name: str, value, minimum: float | None = None, strict: bool = False):
    """``value`` as a tuple of 3 finite floats (each >= or > ``minimum``)."""
    try:
        items = list(value)
    except TypeError:
        raise ValueError(f"{name} must be a sequence of 3 numbers, got {value!r}") from None
    if len(items) != 3:
        raise ValueError(f"{name} needs 3 values, got {len(items)}")
    out = tuple(_finite(f"{name}[{i}]", v) for i, v in enumerate(items))
    if minimum is not None and any(v < minimum or (strict and v == minimum) for v in out):
        bound = ">" if strict else ">="
        raise ValueError(f"{name} must be {bound} {minimum}, got {out}")
    return out


# --- MIL-F-8785C / MIL-HDBK-1797 low-altitude model ------------------------------------
def _altitude_ft(altitude_m: float) -> float:
    """Altitude [m] as feet, clamped to the model's range."""
    h_ft = _finite("altitude_m", altitude_m) / FOOT_M
    return min(max(h_ft, LOW_ALTITUDE_FLOOR_FT), LOW_ALTITUDE_CEILING_FT)


def turbulence_sigma_w_m_s(level: str) -> float:
    """Vertical gust intensity sigma_w = 0.1 * W20 [m/s] of a named turbulence level."""
    if level not in TURBULENCE_W20_KT:
        raise ValueError(f"level must be one of {tuple(TURBULENCE_W20_KT)}, got {level!r}")
    return 0.1 * TURBULENCE_W20_KT[level] * KNOT_M_S


def low_altitude_sigmas_m_s(altitude_m: float, sigma_w_m_s: float) -> tuple[float, float, float]:
    """Gust intensities (sigma_u, sigma_v, sigma_w) [m/s] at an altitude above ground [m].

    sigma_u = sigma_v = sigma_w / (0.177 + 0.000823 h)^0.4 with h in feet, clamped to
    [`LOW_ALTITUDE_FLOOR_FT`, `LOW_ALTITUDE_CEILING_FT`].
    """
    sigma_w = _finite("sigma_w_m_s", sigma_w_m_s)
    if sigma_w < 0.0:
        raise ValueError(f"sigma_w_m_s must be >= 0, got {sigma_w}")
    sigma_uv = sigma_w / (0.177 + 0.000823 * _altitude_ft(altitude_m)) ** 0.4
    return sigma_uv, sigma_uv, sigma_w


def low_altitude_scale_lengths_m(altitude_m: float) -> tuple[float, float, float]:
    """Scale lengths (L_u, L_v, L_w) [m] at an altitude above ground [m].

    L_w = h and L_u = L_v = h / (0.177 + 0.000823 h)^1.2 with h in feet, clamped to
    [`LOW_ALTITUDE_FLOOR_FT`, `LOW_ALTITUDE_CEILING_FT`].
    """
    h_ft = _altitude_ft(altitude_m)
    l_uv = h_ft / (0.177 + 0.000823 * h_ft) ** 1.2 * FOOT_M
    return l_uv, l_uv, h_ft * FOOT_M


# --- Dryden forming filters -----------------------------------------------------------
class DrydenDiscrete(NamedTuple):
    """Exact discretisation of a forming filter in stationary-normalised coordinates.

    ``x[k+1] = phi @ x[k] + g @ n[k]`` with ``n[k] ~ N(0, I)``, gust ``y[k] = c @ x[k]``;
    the stationary covariance of ``x`` is I, so the gust variance is ``c @ c``.
    """

    phi: np.ndarray
    g: np.ndarray
    c: np.ndarray


def dryden_state_space(
    axis: Literal["u", "v", "w"], sigma_m_s: float, length_m: float, airspeed_m_s: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Continuous model (A, B, C) of a Dryden forming filter, input unit white noise.

    H_u(s) = sigma sqrt(2L/(pi V)) / (1 + (L/V) s);
    H_v(s) = H_w(s) = sigma sqrt(L/(pi V)) (1 + sqrt(3) (L/V) s) / (1 + (L/V) s)^2,
    realised as C (sI - A)^-1 B (controllable canonical form). Driven by white noise of
    intensity `DRYDEN_NOISE_INTENSITY` the output variance is sigma^2.
    """
    if axis not in ("u", "v", "w"):
        raise ValueError(f"axis must be 'u', 'v' or 'w', got {axis!r}")
    sigma = _finite("sigma_m_s", sigma_m_s)
    length = _finite("length_m", length_m)
    speed = _finite("airspeed_m_s", airspeed_m_s)
    if sigma < 0.0 or length <= 0.0 or speed <= 0.0:
        raise ValueError(
            f"need sigma_m_s >= 0, length_m > 0, airspeed_m_s > 0; got {sigma}, {length}, {speed}"
        )
    t = length / speed
    if axis == "u":
        k = sigma * math.sqrt(2.0 * t / math.pi)
        return np.array([[-1.0 / t]]), np.array([[1.0]]), np.array([[k / t]])
    k = sigma * math.sqrt(t / math.pi)
    a = np.array([[0.0, 1.0], [-1.0 / t**2, -2.0 / t]])
    return a, np.array([[0.0], [1.0]]), np.array([[k / t**2, math.sqrt(3.0) * k / t]])


def _discretise(a: np.ndarray, b: np.ndarray, c: np.ndarray, q: float, dt: float):
    """Exact zero-order discretisation of ``dx = A x dt + B dW`` (E[dW^2] = q dt).

    Steps up to the filter's time constant use Van Loan's method on states scaled by
    powers of dt (x_i / dt^(n-1-i)), which makes every entry of the noise covariance O(dt)
    so that its Cholesky factor is accurate even for a step tiny against the time
    constant. Longer steps, where Van Loan loses digits to exp(-A dt), use the equivalent
    stationary identity Q = I - Phi Phi^T of the normalised coordinates.
    """
    n = a.shape[0]
    p = linalg.solve_continuous_lyapunov(a, -q * (b @ b.T))
    s = linalg.cholesky(0.5 * (p + p.T), lower=True)
    c_n = (c @ s).ravel()
    if dt * np.abs(np.linalg.eigvals(a)).max() > 1.0:
        phi_n = linalg.solve_triangular(s, linalg.expm(a * dt) @ s, lower=True)
        q_n = np.eye(n) - phi_n @ phi_n.T
        return DrydenDiscrete(phi_n, linalg.cholesky(0.5 * (q_n + q_n.T), lower=True), c_n)
    d = np.array([dt ** -(n - 1 - i) for i in range(n)])
    a_s = a * d[:, None] / d[None, :]
    b_s = b * d[:, None]
    m = np.zeros((2 * n, 2 * n))
    m[:n, :n] = -a_s
    m[:n, n:] = q * (b_s @ b_s.T)
    m[n:, n:] = a_s.T
    e = linalg.expm(m * dt)
    phi_s = e[n:, n:].T
    qd_s = phi_s @ e[:n, n:]
    chol_qd = linalg.cholesky(0.5 * (qd_s + qd_s.T), lower=True) / d[:, None]
    phi = phi_s / d[:, None] * d[None, :]
    phi_n = linalg.solve_triangular(s, phi @ s, lower=True)
    return DrydenDiscrete(phi_n, linalg.solve_triangular(s, chol_qd, lower=True), c_n)


def dryden_discrete(
    axis: Literal["u", "v", "w"],
    sigma_m_s: float,
    length_m: float,
    airspeed_m_s: float,
    dt_s: float,
) -> DrydenDiscrete:
    """Exact discretisation of a Dryden forming filter for a step ``dt_s`` [s]."""
    dt = _finite("dt_s", dt_s)
    if dt <= 0.0:
        raise ValueError(f"dt_s must be > 0, got {dt}")
    a, b, c = dryden_state_space(axis, sigma_m_s, length_m, airspeed_m_s)
    return _discretise(a, b, c, DRYDEN_NOISE_INTENSITY, dt)


@lru_cache(maxsize=8192)
def _unit_filter(axis: Literal["u", "v", "w"], grid_index: int) -> tuple[float, ...]:
    """Flat (phi, g, c) of a unit-sigma filter for dt V / L = (1 + 2 tol)^grid_index.

    In normalised coordinates a filter depends on dt V / L only; sigma scales c.
    """
    step_ratio = math.exp(grid_index * math.log1p(2.0 * DRYDEN_TOLERANCE))
    phi, g, c = dryden_discrete(axis, 1.0, 1.0, 1.0, step_ratio)
    return tuple(phi.ravel().tolist() + g.ravel().tolist() + c.tolist())


# --- Wind -----------------------------------------------------------------------------


@dataclass(frozen=True)
class WindParams:
    """Parameters of `Wind`.

    Attributes
    ----------
    enabled : bool
        Atmospheric wind on; off: still air (injected gusts still apply).
    mean_wind_ned_m_s : tuple of 3 float
        Mean velocity of the air NED [m/s], the direction it blows towards.
    turbulence : {'none', 'light', 'moderate', 'severe', 'explicit'}
        Named MIL-HDBK-1797 level (sigma_w = 0.1 W20, W20 = 15/30/45 kt, sigma_u,v from the
        altitude), or 'explicit' to use ``sigma_uvw_m_s``.
    sigma_uvw_m_s : tuple of 3 float or None
        Gust intensities (u, v, w) [m/s], altitude independent; only with 'explicit'.
    scale_length_uvw_m : tuple of 3 float or None
        Scale lengths (L_u, L_v, L_w) [m]; None: the low-altitude formulas of the altitude.
    min_airspeed_m_s : float
        Floor of the airspeed V [m/s] in the forming filters (V must be > 0).
    """

    enabled: bool = _p(True, "", "atmospheric wind on")
    mean_wind_ned_m_s: tuple[float, float, float] = _p(
        (0.0, 0.0, 0.0), "m/s", "mean air velocity NED (blowing towards)"
    )
    turbulence: TurbulenceLevel = _p("none", "", "turbulence level or 'explicit'")
    sigma_uvw_m_s: tuple[float, float, float] | None = _p(None, "m/s", "explicit intensities")
    scale_length_uvw_m: tuple[float, float, float] | None = _p(None, "m", "explicit L_u,v,w")
    min_airspeed_m_s: float = _p(1.0, "m/s", "floor of V in the forming filters")

    def __post_init__(self) -> None:
        setf = object.__setattr__
        setf(self, "mean_wind_ned_m_s", _vector3("mean_wind_ned_m_s", self.mean_wind_ned_m_s))
        if self.turbulence not in (*TURBULENCE_W20_KT, "explicit"):
            raise ValueError(
                f"turbulence must be one of {(*TURBULENCE_W20_KT, 'explicit')}, "
                f"got {self.turbulence!r}"
            )
        if (self.turbulence == "explicit") != (self.sigma_uvw_m_s is not None):
            raise ValueError("sigma_uvw_m_s must be given exactly when turbulence='explicit'")
        if self.sigma_uvw_m_s is not None:
            setf(self, "sigma_uvw_m_s", _vector3("sigma_uvw_m_s", self.sigma_uvw_m_s, 0.0))
        if self.scale_length_uvw_m is not None:
            lengths = _vector3("scale_length_uvw_m", self.scale_length_uvw_m, 0.0, strict=True)
            setf(self, "scale_length_uvw_m", lengths)
        v_min = _finite("min_airspeed_m_s", self.min_airspeed_m_s)
        if v_min <= 0.0:
            raise ValueError(f"min_airspeed_m_s must be > 0, got {v_min}")
        setf(self, "min_airspeed_m_s", v_min)

    @property
    def turbulent(self) -> bool:
        """True if the model produces turbulence (enabled and some sigma > 0)."""
        if not self.enabled or self.turbulence == "none":
            return False
        return self.sigma_uvw_m_s is None or max(self.sigma_uvw_m_s) > 0.0


class _Gust:
    __slots__ = ("duration_s", "elapsed_s", "shape", "velocity")

    def __init__(self, velocity, duration_s: float, shape: str) -> None:
        self.velocity = velocity
        self.duration_s = duration_s
        self.shape = shape
        self.elapsed_s = 0.0


class Wind:
    """Wind at the vehicle: mean + Dryden turbulence + injected gusts, NED [m/s].

    Parameters
    ----------
    params : WindParams
    rng : numpy.random.Generator or int or None
        Source of the turbulence noise, or a seed for one; None: fresh OS entropy.
        Normals are drawn in blocks of rows of 5, so a shared generator advances in jumps.
    """

    def __init__(self, params: WindParams, rng: np.random.Generator | int | None = None):
        if not isinstance(params, WindParams):
            raise ValueError(f"params must be a WindParams, got {type(params).__name__}")
        self.params = params
        self._rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
        mn, me, _ = params.mean_wind_ned_m_s
        horizontal = math.hypot(mn, me)
        self._un, self._ue = (mn / horizontal, me / horizontal) if horizontal > 0 else (1.0, 0.0)
        self._mean = params.mean_wind_ned_m_s if params.enabled else (0.0, 0.0, 0.0)
        self._turbulent = params.turbulent
        self._altitude_dependent = not (
            params.turbulence == "explicit" and params.scale_length_uvw_m is not None
        )
        # Empty window of reuse: the first update discretises.
        self._dt_lo = self._dt_hi = self._v_lo = self._v_hi = self._h_lo = self._h_hi = 0.0
        self._coef: tuple[float, ...] = (0.0,) * 22
        self.reset()

    def reset(self, seed: int | None = None) -> None:
        """Forget the turbulence state and injected gusts; reseed if ``seed`` is given.

        The next `update` starts the turbulence from a draw of its stationary distribution.
        Without a seed the random stream continues (a new realisation).
        """
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        self._rows: Iterator[list[float]] = iter(())
        self._x: tuple[float, ...] | list[float] | None = None
        self._gusts: list[_Gust] = []
        self._turb = (0.0, 0.0, 0.0)
        self._wind = self._mean

    @property
    def wind_ned_m_s(self) -> tuple[float, float, float]:
        """Air velocity NED [m/s] returned by the last `update` (the mean before any)."""
        return self._wind

    def add_gust(
        self, velocity_ned_m_s, duration_s: float = math.inf, shape: GustShape = "step"
    ) -> None:
        """Inject a gust (fault injection) added to the wind by the following updates.

        ``shape='step'``: ``velocity_ned_m_s`` [m/s] for ``duration_s`` [s] (inf: until
        `clear_gusts`). ``'1-cos'``: the 1 - cosine shape of the MIL-F-8785C discrete
        gust as a full wave, v (1 - cos(2 pi t / duration)) / 2, rising from 0 to ``v`` at
        half the duration and back to 0. Time t counts from the call, at the end of each
        update's step.
        """
        velocity = _vector3("velocity_ned_m_s", velocity_ned_m_s)
        duration = float(duration_s)
        if not duration > 0.0:
            raise ValueError(f"duration_s must be > 0, got {duration_s!r}")
        if shape not in ("step", "1-cos"):
            raise ValueError(f"shape must be 'step' or '1-cos', got {shape!r}")
        if shape == "1-cos" and math.isinf(duration):
            raise ValueError("duration_s must be finite for a '1-cos' gust")
        self._gusts.append(_Gust(velocity, duration, shape))

    def clear_gusts(self) -> None:
        """Remove every injected gust."""
        self._gusts = []

    def update(
        self, dt_s: float, altitude_m: float, airspeed_m_s: float
    ) -> tuple[float, float, float]:
        """Advance by ``dt_s`` [s]; the air velocity NED [m/s] at the end of the step.

        ``altitude_m`` is the height above ground [m] (clamped to the low-altitude model's
        10..1000 ft), ``airspeed_m_s`` the vehicle's speed relative to the air [m/s] (>= 0).
        """
        if not 0.0 < dt_s < math.inf:
            raise ValueError(f"dt_s must be positive and finite, got {dt_s!r}")
        if altitude_m != altitude_m:
            raise ValueError(f"altitude_m must not be NaN, got {altitude_m!r}")
        if not 0.0 <= airspeed_m_s < math.inf:
            raise ValueError(f"airspeed_m_s must be finite and >= 0, got {airspeed_m_s!r}")
        wn, we, wd = self._mean
        if self._turbulent:
            gn, ge, gd = self._step_turbulence(dt_s, altitude_m, airspeed_m_s)
            self._turb = (gn, ge, gd)
            wn += gn
            we += ge
            wd += gd
        if self._gusts:
            xn, xe, xd = self._gust_sum(dt_s)
            wn += xn
            we += xe
            wd += xd
        self._wind = (wn, we, wd)
        return self._wind

    def _next_normals(self) -> list[float]:
        row = next(self._rows, None)
        if row is None:
            self._rows = iter(self._rng.standard_normal((_NOISE_ROWS, 5)).tolist())
            row = next(self._rows)
        return row

    def _step_turbulence(self, dt: float, altitude: float, airspeed: float):
        v_min = self.params.min_airspeed_m_s
        speed = airspeed if airspeed > v_min else v_min
        if not (
            self._dt_lo <= dt < self._dt_hi
            and self._v_lo <= speed < self._v_hi
            and self._h_lo <= altitude < self._h_hi
        ):
            self._retune(dt, speed, altitude)
        if self._x is None:
            self._x = self._next_normals()
        xu, v1, v2, w1, w2 = self._x
        n0, n1, n2, n3, n4 = self._next_normals()
        (au, gu, cu, vf11, vf12, vf21, vf22, vg11, _, vg21, vg22, vc1, vc2,
         wf11, wf12, wf21, wf22, wg11, wg21, wg22, wc1, wc2) = self._coef  # fmt: skip
        xu = au * xu + gu * n0
        v1, v2 = vf11 * v1 + vf12 * v2 + vg11 * n1, vf21 * v1 + vf22 * v2 + vg21 * n1 + vg22 * n2
        w1, w2 = wf11 * w1 + wf12 * w2 + wg11 * n3, wf21 * w1 + wf22 * w2 + wg21 * n3 + wg22 * n4
        self._x = (xu, v1, v2, w1, w2)
        gu_, gv_ = cu * xu, vc1 * v1 + vc2 * v2
        un, ue = self._un, self._ue
        return un * gu_ - ue * gv_, ue * gu_ + un * gv_, wc1 * w1 + wc2 * w2

    def _retune(self, dt: float, speed: float, altitude: float) -> None:
        """Discretise the filters for (dt, speed, altitude) and set the window of reuse."""
        p = self.params
        tol = 1.0 + DRYDEN_TOLERANCE
        self._dt_lo, self._dt_hi = dt / tol, dt * tol
        self._v_lo, self._v_hi = speed / tol, speed * tol
        h = 0.0
        self._h_lo, self._h_hi = -math.inf, math.inf
        if self._altitude_dependent:
            floor_m, ceil_m = LOW_ALTITUDE_FLOOR_FT * FOOT_M, LOW_ALTITUDE_CEILING_FT * FOOT_M
            h = min(max(altitude, floor_m), ceil_m)
            if h / tol > floor_m:
                self._h_lo = h / tol
            if h * tol < ceil_m:
                self._h_hi = h * tol
        if p.sigma_uvw_m_s is not None:
            sigmas = p.sigma_uvw_m_s
        else:
            sigmas = low_altitude_sigmas_m_s(h, turbulence_sigma_w_m_s(p.turbulence))
        lengths = p.scale_length_uvw_m or low_altitude_scale_lengths_m(h)
        step = math.log1p(2.0 * DRYDEN_TOLERANCE)
        au, gu, cu = _unit_filter("u", round(math.log(dt * speed / lengths[0]) / step))
        fv = _unit_filter("v", round(math.log(dt * speed / lengths[1]) / step))
        fw = _unit_filter("v", round(math.log(dt * speed / lengths[2]) / step))
        self._coef = (
            au, gu, cu * sigmas[0],
            *fv[:8], fv[8] * sigmas[1], fv[9] * sigmas[1],
            *fw[:4], fw[4], fw[6], fw[7], fw[8] * sigmas[2], fw[9] * sigmas[2],
        )  # fmt: skip

    def _gust_sum(self, dt: float) -> tuple[float, float, float]:
        xn = xe = xd = 0.0
        alive = []
        for gust in self._gusts:
            gust.elapsed_s += dt
            if gust.elapsed_s > gust.duration_s + _GUST_TIME_TOL_S:
                continue
            alive.append(gust)
            scale = 1.0
            if gust.shape == "1-cos":
                scale = 0.5 * (1.0 - math.cos(2.0 * math.pi * gust.elapsed_s / gust.duration_s))
            xn += scale * gust.velocity[0]
            xe += scale * gust.velocity[1]
            xd += scale * gust.velocity[2]
        self._gusts = alive
        return xn, xe, xd


# --- Ground effect --------------------------------------------------------------------
def ground_effect_gain(height_m: float, rotor_radius_m: float, max_gain: float = 1.5) -> float:
    """Thrust ratio T_IGE / T_OGE of a rotor ``height_m`` [m] above the ground.

    Cheeseman-Bennett: 1 / (1 - x) with x = (R / (4 z))^2. The formula diverges at z = R/4,
    so x is capped smoothly at x_max = 1 - 1/``max_gain``:
    x_c = x_max / (1 + (x_max / x)^p)^(1/p), p = 4. The gain is then 1 far from the ground,
    within 3e-5 of the formula at z >= R (for ``max_gain`` = 1.5), smooth and decreasing
    in z, and ``max_gain`` at and below the ground (z <= 0).
    """
    if height_m != height_m:
        raise ValueError(f"height_m must not be NaN, got {height_m!r}")
    if not 0.0 < rotor_radius_m < math.inf:
        raise ValueError(f"rotor_radius_m must be positive and finite, got {rotor_radius_m!r}")
    if not 1.0 <= max_gain < math.inf:
        raise ValueError(f"max_gain must be finite and >= 1, got {max_gain!r}")
    if height_m <= 0.0:
        return float(max_gain)
    ratio = height_m / rotor_radius_m
    if ratio > 100.0 or max_gain == 1.0:  # cap negligible (< 1e-15 relative) or no effect
        x = 0.0 if max_gain == 1.0 else 1.0 / (16.0 * ratio * ratio)
        return 1.0 / (1.0 - x)
    x_max = 1.0 - 1.0 / max_gain
    y = 16.0 * x_max * ratio * ratio  # x_max / x
    x_c = x_max / (1.0 + y**_SOFT_CAP_EXPONENT) ** (1.0 / _SOFT_CAP_EXPONENT)
    return 1.0 / (1.0 - x_c)


@dataclass(frozen=True)
class GroundEffectParams:
    """Parameters of the ground effect.

    Attributes
    ----------
    enabled : bool
        Ground effect on; off: gain 1.
    max_gain : float
        Cap of T_IGE/T_OGE [-] (>= 1), reached at the ground. 1.5 is the formula's value at
        z/R = 0.43, inside the band z/R = 0.25..0.5 where Cheeseman-Bennett fails.
    """

    enabled: bool = _p(True, "", "ground effect on")
    max_gain: float = _p(1.5, "1", "cap of T_IGE/T_OGE, reached at the ground")

    def __post_init__(self) -> None:
        gain = _finite("max_gain", self.max_gain)
        if gain < 1.0:
            raise ValueError(f"max_gain must be >= 1, got {gain}")
        object.__setattr__(self, "max_gain", gain)

    def gain(self, height_m: float, rotor_radius_m: float) -> float:
        """`ground_effect_gain` with these parameters; 1 when disabled (still validates)."""
        g = ground_effect_gain(height_m, rotor_radius_m, self.max_gain)
        return g if self.enabled else 1.0


# --- Bundle ---------------------------------------------------------------------------
@dataclass(frozen=True)
class Environment:
    """The environment's configuration.

    Attributes
    ----------
    gravity_m_s2 : float
        Gravitational acceleration [m/s^2], along NED +z.
    wind : WindParams
        Wind model; its ``enabled`` is the wind switch.
    ground_effect : GroundEffectParams
        Ground-effect model; its ``enabled`` is the ground-effect switch.
    """

    gravity_m_s2: float = _p(GRAVITY_M_S2, "m/s^2", "gravitational acceleration")
    wind: WindParams = field(default_factory=WindParams, metadata={"doc": "wind model"})
    ground_effect: GroundEffectParams = field(
        default_factory=GroundEffectParams, metadata={"doc": "ground-effect model"}
    )

    def __post_init__(self) -> None:
        g = _finite("gravity_m_s2", self.gravity_m_s2)
        if g < 0.0:
            raise ValueError(f"gravity_m_s2 must be >= 0, got {g}")
        object.__setattr__(self, "gravity_m_s2", g)
        if not isinstance(self.wind, WindParams):
            raise ValueError(f"wind must be a WindParams, got {type(self.wind).__name__}")
        if not isinstance(self.ground_effect, GroundEffectParams):
            raise ValueError(
                f"ground_effect must be a GroundEffectParams, got "
                f"{type(self.ground_effect).__name__}"
            )

    @property
    def wind_enabled(self) -> bool:
        return self.wind.enabled

    @property
    def ground_effect_enabled(self) -> bool:
        return self.ground_effect.enabled

    @property
    def gravity_ned_m_s2(self) -> tuple[float, float, float]:
        """Gravity vector NED [m/s^2]."""
        return (0.0, 0.0, self.gravity_m_s2)

    def make_wind(self, rng: np.random.Generator | int | None = None) -> Wind:
        """A `Wind` block for these parameters."""
        return Wind(self.wind, rng)
