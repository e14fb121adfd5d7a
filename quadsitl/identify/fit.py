"""The equation-error fit of :func:`quadsitl.identify.estimate.identify` (the method is
the module docstring of :mod:`.estimate`).

Parameters of the nonlinear fit, in this order (:data:`PARAMETERS`): the motor time
constant ``tau`` [s] (fitted as its logarithm), the thrust-model factor ``f``, the
thrust-to-mass ratio ``T_max/m`` [m/s^2], the three thrust-to-inertia ratios
``T_max/I`` [1/(m s^2)... N/(kg m^2)], and the vertical drag over the mass ``D_z`` [1/s].
The horizontal drags and the accelerometer's x and y biases enter linearly in their own
equations and are solved alone (:func:`fit_horizontal`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares
from scipy.signal import butter, filtfilt, lfilter
from scipy.stats import f as f_dist

from simulator.airframe import Airframe
from simulator.battery import Battery
from simulator.plant import AIR_DENSITY_KG_M3

from .prepare import Prepared, rotation_ned_from_body

__all__ = ["FILTER_CUTOFF_HZ", "PARAMETERS", "FitResult", "Geometry", "HorizontalFit",
           "battery_voltage_ratio", "fit_horizontal", "fit_rigid_body", "interval_commands",
           "integrated_autocorrelation", "motor_speed_fractions"]

PARAMETERS = ("log_tau", "f", "thrust_over_mass", "thrust_over_ixx", "thrust_over_iyy",
              "thrust_over_izz", "drag_z", "command_lead")
EQUATIONS = ("p_dot_rad_s2", "q_dot_rad_s2", "r_dot_rad_s2", "accel_z_m_s2")
FILTER_CUTOFF_HZ = 5.0
"""Cut-off of the zero-phase low-pass both sides of every equation go through [Hz].

Low on purpose: the flight controller feeds the gyro's noise back into the motor
commands (its rate loop's derivative most of all), so above a few hertz the regressors
are correlated with the equation's noise, which biases an equation-error fit (on the
quad250's log, 20 Hz gave the motor lag +2 % and the inertia -0.5 %, 5 Hz +0.3 % and
-0.05 %); doublets carry the parameters' information well below 5 Hz."""
_FILTER_ORDER = 4
_EDGE_S = 1.0  # the filter's start and end transients, left out of the residuals


@dataclass(frozen=True)
class Geometry:
    """What the fit takes as known: rotor positions and spins (the vehicle file's, ESC
    order), d/b [m], rotor inertia [kg m^2] and top speed [rad/s] (the base
    airframe's), and the rotor thrust at full command [N] when it is the reference (else
    the mass [kg])."""

    x_m: np.ndarray
    y_m: np.ndarray
    spin: np.ndarray
    yaw_per_thrust_m: float
    rotor_inertia_kg_m2: float
    speed_max_rad_s: float
    thrust_max_n: float | None
    mass_kg: float | None

    def thrust_max(self, thrust_over_mass: float) -> float:
        """Rotor thrust at full command [N] for a thrust-to-mass ratio [m/s^2]."""
        if self.thrust_max_n is not None:
            return self.thrust_max_n
        assert self.mass_kg is not None
        return self.mass_kg * thrust_over_mass


@dataclass(frozen=True)
class FitResult:
    """The nonlinear fit's optimum, covariance and residuals."""

    theta: np.ndarray
    covariance: np.ndarray
    residual_rms: dict[str, float]
    inflation: dict[str, float]
    condition_number: float
    fit_rows: slice


@dataclass(frozen=True)
class HorizontalFit:
    """``a = -D (v - w) - h S v + b`` per horizontal body axis: ``(D, b)`` per axis with their
    covariance, and the hub-force term ``h`` [1/s per unit summed speed fraction] with
    its standard error (NaN: not fitted), and the steady wind (north, east) [m/s]."""

    drag_1_s: tuple[float, float]
    bias_m_s2: tuple[float, float]
    covariance: tuple[np.ndarray, np.ndarray]
    residual_rms: dict[str, float]
    hub_1_s: float
    hub_std_1_s: float
    wind_ne_m_s: tuple[float, float]


def interval_commands(commands: np.ndarray, lead: float) -> np.ndarray:
    """The command in force over each sample interval: ``(1 - lead) c[k] + lead c[k+1]``.

    A log of every control cycle holds each command over its own interval (``lead =
    0``); a log sampled more slowly holds snapshots, and the commands between two
    snapshots are better told by both (about ``lead = 1/2`` for a snapshot at the
    middle of what it stands for). The fit finds ``lead`` in [0, 1].
    """
    if lead == 0.0:
        return commands
    nxt = np.vstack([commands[1:], commands[-1:]])
    return (1.0 - lead) * commands + lead * nxt


def motor_speed_fractions(commands: np.ndarray, voltage_ratio: np.ndarray, dt_s: float,
                          tau_s: float, f: float) -> tuple[np.ndarray, np.ndarray]:
    """Rotor speed over its top speed, at the samples, and the speed set-points.

    The set-point fraction is ``sqrt(f c^2 + (1 - f) c)`` times the voltage ratio; the
    speed follows it with the first-order lag, the command held between samples
    (exact), starting at the set-point.
    """
    rel = np.clip(f * commands * commands + (1.0 - f) * commands, 0.0, None)
    u = np.sqrt(rel) * voltage_ratio[:, None]
    e = math.exp(-dt_s / tau_s)
    y, _ = lfilter([1.0 - e], [1.0, -e], u, axis=0, zi=e * u[:1])
    sigma = np.vstack([u[:1], y[:-1]])
    return sigma, u


def battery_voltage_ratio(commands: np.ndarray, dt_s: float, tau_s: float, f: float,
                          airframe: Airframe, thrust_coeff_n_s2: float) -> np.ndarray:
    """The pack's voltage over its full-charge voltage during each sample interval, for
    a log without the voltage: ``airframe``'s battery (full at the log's first row)
    discharged by the shaft power of the modelled rotor speeds, as the plant couples
    them (momentum-theory power with the airframe's figure of merit and rotor radius,
    thrust coefficient ``b``; the voltage at each interval's middle sets the reachable
    speed, the speed sets the draw).

    ``airframe.battery`` must not be None.
    """
    assert airframe.battery is not None
    battery = Battery(airframe.battery)
    area = math.pi * airframe.rotor_radius_m**2
    w_max = airframe.rotor_speed_max_rad_s
    coeff = thrust_coeff_n_s2**1.5 / (airframe.rotor_figure_of_merit
                                      * math.sqrt(2.0 * AIR_DENSITY_KG_M3 * area)) * w_max**3
    rel = np.clip(f * commands * commands + (1.0 - f) * commands, 0.0, None)
    targets = np.sqrt(rel).tolist()
    e_full = math.exp(-dt_s / tau_s)
    e_half = math.exp(-0.5 * dt_s / tau_s)
    sigma = [t * battery.voltage_ratio for t in targets[0]]
    out = np.empty(len(targets))
    for k, target in enumerate(targets):
        ratio = battery.voltage_ratio
        mid = [t * ratio + (s - t * ratio) * e_half for s, t in zip(sigma, target)]
        power = coeff * sum(m * m * m for m in mid)
        ratio = battery.terminal_voltage_v(power) / battery.full_v
        out[k] = ratio
        sigma = [t * ratio + (s - t * ratio) * e_full for s, t in zip(sigma, target)]
        battery.update(dt_s, power)
    return out


def _interval_mean_sq(sigma: np.ndarray, u: np.ndarray, dt_s: float,
                      tau_s: float) -> np.ndarray:
    """Mean of sigma(t)^2 over each interval [t_k, t_k+1] (rows 0..N-2), exactly."""
    e = math.exp(-dt_s / tau_s)
    uk, d = u[:-1], sigma[:-1] - u[:-1]
    return uk * uk + (2.0 * uk * d * tau_s * (1.0 - e)
                      + d * d * 0.5 * tau_s * (1.0 - e * e)) / dt_s


class _Model:
    """The equations' two sides for the fit rows, filtered, cached per (tau, f)."""

    def __init__(self, prep: Prepared, geo: Geometry, rows: slice) -> None:
        self.prep, self.geo, self.rows = prep, geo, rows
        nyq = 0.5 / prep.dt_s
        self.ba = butter(_FILTER_ORDER, min(FILTER_CUTOFF_HZ, 0.4 * nyq) / nyq)
        edge = int(round(_EDGE_S / prep.dt_s))
        n = rows.stop - rows.start
        # the filtered equations hold nothing above a few cut-offs: rows at 8x the
        # cut-off carry their information (the Jacobian's size sets the fit's cost)
        stride = max(1, int(1.0 / (8.0 * FILTER_CUTOFF_HZ * prep.dt_s)))
        self.keep = slice(edge, n - 1 - edge, stride)
        w = prep.gyro[rows]
        self.y = self._f(np.diff(w, axis=0) / prep.dt_s)
        mid = 0.5 * (w[1:] + w[:-1])
        p, q, r = mid[:, 0], mid[:, 1], mid[:, 2]
        self.qr, self.pr, self.pq = self._f(q * r), self._f(p * r), self._f(p * q)
        self.p_mid, self.q_mid = p, q
        self.az = self._f(prep.accel[rows, 2] - prep.accel_bias_z[0])[:-1]
        vb = prep.velocity_body
        self.vz = None if vb is None else self._f(vb[rows, 2])[:-1]
        self._cache: dict[tuple[float, float, float], tuple] = {}

    def _f(self, x: np.ndarray) -> np.ndarray:
        return filtfilt(*self.ba, x, axis=0)

    def columns(self, tau: float, f: float, lead: float) -> tuple:
        key = (tau, f, lead)
        if key not in self._cache:
            if len(self._cache) > 64:
                self._cache.clear()
            self._cache[key] = self._columns(tau, f, lead)
        return self._cache[key]

    def _columns(self, tau: float, f: float, lead: float) -> tuple:
        prep, g, rows = self.prep, self.geo, self.rows
        commands = interval_commands(prep.commands[rows], lead)
        sigma, u = motor_speed_fractions(commands, prep.voltage_ratio[rows], prep.dt_s, tau, f)
        msq = _interval_mean_sq(sigma, u, prep.dt_s, tau)
        omega = g.speed_max_rad_s * (sigma @ g.spin)
        om_mid = 0.5 * (omega[1:] + omega[:-1])
        dsig = np.diff(sigma, axis=0) / prep.dt_s
        roll = self._f(-(msq @ g.y_m))
        pitch = self._f(msq @ g.x_m)
        yaw = self._f(g.yaw_per_thrust_m * (msq @ g.spin))
        yaw_j = self._f(g.rotor_inertia_kg_m2 * g.speed_max_rad_s * (dsig @ g.spin))
        q_om, p_om = self._f(self.q_mid * om_mid), self._f(self.p_mid * om_mid)
        thrust = self._f((sigma * sigma).sum(axis=1))[:-1]
        return roll, pitch, yaw, yaw_j, q_om, p_om, thrust

    def residuals(self, theta: np.ndarray) -> list[np.ndarray]:
        """Measured minus modelled, per equation (EQUATIONS), on the kept rows."""
        tau, f, a, ax, ay, az, dz, lead = math.exp(theta[0]), *theta[1:]
        roll, pitch, yaw, yaw_j, q_om, p_om, thrust = self.columns(tau, f, lead)
        t_max = self.geo.thrust_max(a)
        ixx, iyy, izz = t_max / ax, t_max / ay, t_max / az
        jr = self.geo.rotor_inertia_kg_m2
        y = self.y
        rp = y[:, 0] - (ax * roll + (iyy - izz) / ixx * self.qr + jr / ixx * q_om)
        rq = y[:, 1] - (ay * pitch + (izz - ixx) / iyy * self.pr - jr / iyy * p_om)
        rr = y[:, 2] - (az * yaw + yaw_j / izz + (ixx - iyy) / izz * self.pq)
        ra = self.az + a * thrust + (dz * self.vz if self.vz is not None else 0.0)
        k = self.keep
        return [rp[k], rq[k], rr[k], ra[k]]


def integrated_autocorrelation(r: np.ndarray, max_lag: int) -> float:
    """``1 + 2 sum rho_k`` over the lags before the autocorrelation first turns
    negative (at least 1): how many rows one independent sample is worth."""
    r = r - r.mean()
    n = len(r)
    spec = np.fft.rfft(r, 2 * n)
    acf = np.fft.irfft(spec * np.conj(spec))[: min(max_lag, n - 1) + 1]
    if acf[0] <= 0.0:
        return 1.0
    rho = acf / acf[0]
    neg = np.flatnonzero(rho[1:] <= 0.0)
    stop = int(neg[0]) + 1 if len(neg) else len(rho)
    return max(1.0, 1.0 + 2.0 * float(rho[1:stop].sum()))


def fit_rigid_body(prep: Prepared, geo: Geometry, theta0: np.ndarray) -> FitResult:
    """Least squares over :data:`PARAMETERS` on the fit rows, each equation weighted by
    its residual scale (two passes), with the Jacobian's covariance inflated per
    equation for correlated residuals."""
    rows = slice(0, prep.split)
    model = _Model(prep, geo, rows)
    use_vz = model.vz is not None
    free = np.ones(len(PARAMETERS), bool)
    free[6] = use_vz
    theta = np.array(theta0, float)
    lower = np.array([math.log(2e-3), -0.5, 0.0, 0.0, 0.0, 0.0, -5.0, 0.0])
    upper = np.array([math.log(1.0), 1.5, np.inf, np.inf, np.inf, np.inf, 5.0, 1.0])
    scales = np.array([np.std(r) for r in model.residuals(theta)])
    for _ in range(2):
        def weighted(x, scales=scales):
            full = theta.copy()
            full[free] = x
            return np.concatenate([r / s for r, s in zip(model.residuals(full), scales)])
        sol = least_squares(weighted, theta[free], bounds=(lower[free], upper[free]),
                            x_scale="jac", method="trf")
        theta[free] = sol.x
        res = model.residuals(theta)
        scales = np.array([math.sqrt(np.mean(r * r)) for r in res])
    max_lag = int(round(2.0 / prep.dt_s))
    infl = [integrated_autocorrelation(r, max_lag) for r in res]
    lengths = [len(r) for r in res]
    w = np.concatenate([np.full(n, 1.0 / math.sqrt(i)) for n, i in zip(lengths, infl)])
    jac = sol.jac * w[:, None]
    cov_free, cond = _covariance(jac)
    cov = np.full((len(theta), len(theta)), 0.0)
    cov[np.ix_(free, free)] = cov_free
    if not use_vz:
        cov[6, 6] = math.nan
    return FitResult(theta, cov, dict(zip(EQUATIONS, scales)), dict(zip(EQUATIONS, infl)),
                     cond, model.keep)


def _covariance(jac: np.ndarray) -> tuple[np.ndarray, float]:
    """``(J^T J)^-1`` (unit-weighted residuals) and the condition number of the
    column-scaled ``J`` (its parameters' correlation)."""
    norms = np.linalg.norm(jac, axis=0)
    norms[norms == 0.0] = 1.0
    js = jac / norms
    s = np.linalg.svd(js, compute_uv=False)
    cond = float(s[0] / s[-1]) if s[-1] > 0 else math.inf
    info = js.T @ js
    try:
        inv = np.linalg.inv(info)
    except np.linalg.LinAlgError:
        inv = np.full(info.shape, np.inf)
    return inv / np.outer(norms, norms), cond


def fit_horizontal(prep: Prepared, speed_sum: np.ndarray) -> HorizontalFit | None:
    """``a_x = -D_x (v_x - w_x) - h S v_x + b_x`` and the same for y on the fit rows,
    filtered alike (None without a velocity and attitude estimate).

    ``w`` is a steady horizontal wind (north, east; the body components through the
    attitude estimate), fitted as the products ``D w`` so that the fit stays linear.
    ``S = sum sigma_i`` is the rotors' summed speed fraction (``speed_sum``, fit rows)
    and ``h`` the hub force per unit of it over the mass, shared by both axes; it is
    kept only where the log tells it from the linear drag (``|h|`` over 3 standard
    errors), else the fit is redone without it (``h = 0``, standard error NaN).
    """
    vb, att = prep.velocity_body, prep.attitude
    if vb is None or att is None:
        return None
    n = prep.split
    nyq = 0.5 / prep.dt_s
    ba = butter(_FILTER_ORDER, min(FILTER_CUTOFF_HZ, 0.4 * nyq) / nyq)
    edge = int(round(_EDGE_S / prep.dt_s))
    keep = slice(edge, n - edge)
    rot = rotation_ned_from_body(att[:n])

    def lp(x: np.ndarray) -> np.ndarray:
        return filtfilt(*ba, x)[keep]

    a = [lp(prep.accel[:n, k]) for k in (0, 1)]
    v = [lp(vb[:n, k]) for k in (0, 1)]
    sv = [lp(speed_sum[:n] * vb[:n, k]) for k in (0, 1)]
    wind = [(lp(rot[:, 0, k]), lp(rot[:, 1, k])) for k in (0, 1)]
    zero, one = np.zeros_like(a[0]), np.ones_like(a[0])
    x = np.vstack([
        np.column_stack([-v[0], one, zero, zero, *wind[0], zero, zero, -sv[0]]),
        np.column_stack([zero, zero, -v[1], one, zero, zero, *wind[1], -sv[1]])])
    y = np.concatenate(a)
    # columns kept: drags and biases always; the wind where it explains the data (an
    # F-test on the effective sample count), the hub force where it is significant
    cols = [0, 1, 2, 3, 4, 5, 6, 7, 8]
    coef, cov, rms = _linear_fit(x, y, len(a[0]), prep.dt_s, cols)
    still = [0, 1, 2, 3, 8]
    if not _improves(x, y, len(a[0]), prep.dt_s, still, cols):
        cols = still
        coef, cov, rms = _linear_fit(x, y, len(a[0]), prep.dt_s, cols)
    if not abs(coef[8]) > 3.0 * math.sqrt(cov[8, 8]):
        cols = [c for c in cols if c != 8]
        coef, cov, rms = _linear_fit(x, y, len(a[0]), prep.dt_s, cols)
    dx, dy = float(coef[0]), float(coef[2])
    norm = dx * dx + dy * dy  # w from the products D w, both axes weighted by their D
    wind_ne = tuple(float((coef[4 + j] * dx + coef[6 + j] * dy) / norm) if norm > 0.0
                    else 0.0 for j in (0, 1))
    return HorizontalFit((dx, dy), (float(coef[1]), float(coef[3])),
                         (cov[np.ix_([0, 1], [0, 1])], cov[np.ix_([2, 3], [2, 3])]),
                         {"accel_x_m_s2": rms[0], "accel_y_m_s2": rms[1]},
                         float(coef[8]), math.sqrt(cov[8, 8]), (wind_ne[0], wind_ne[1]))


def _linear_fit(x: np.ndarray, y: np.ndarray, n_axis: int, dt_s: float,
                cols: list[int]) -> tuple[np.ndarray, np.ndarray, tuple[float, float]]:
    """Least squares of the stacked x/y rows on the columns ``cols``: coefficients and
    covariance over all columns (0 and NaN variance for those left out; residual
    variance, inflated for correlated residuals), residual RMS per axis."""
    xs = x[:, cols]
    sub, *_ = np.linalg.lstsq(xs, y, rcond=None)
    r = y - xs @ sub
    s2 = float(r @ r) / max(1, len(r) - len(cols))
    lag = int(round(2.0 / dt_s))
    infl = max(integrated_autocorrelation(r[:n_axis], lag),
               integrated_autocorrelation(r[n_axis:], lag))
    try:
        sub_cov = np.linalg.inv(xs.T @ xs) * s2 * infl
    except np.linalg.LinAlgError:  # no horizontal motion at all
        sub_cov = np.full((len(cols), len(cols)), np.inf)
    m = x.shape[1]
    coef, cov = np.zeros(m), np.zeros((m, m))
    coef[cols] = sub
    cov[np.ix_(cols, cols)] = sub_cov
    for k in set(range(m)) - set(cols):
        cov[k, k] = math.nan
    rms = (math.sqrt(float(np.mean(r[:n_axis] ** 2))), math.sqrt(float(np.mean(r[n_axis:] ** 2))))
    return coef, cov, rms


def _improves(x: np.ndarray, y: np.ndarray, n_axis: int, dt_s: float, small: list[int],
              large: list[int]) -> bool:
    """Whether the columns ``large`` fit ``y`` significantly better than ``small`` (an
    F-test at the 0.1 % level on the effective number of independent residuals)."""
    def rss(cols: list[int]) -> tuple[float, np.ndarray]:
        sub, *_ = np.linalg.lstsq(x[:, cols], y, rcond=None)
        r = y - x[:, cols] @ sub
        return float(r @ r), r
    rss0, _ = rss(small)
    rss1, r1 = rss(large)
    lag = int(round(2.0 / dt_s))
    infl = max(integrated_autocorrelation(r1[:n_axis], lag),
               integrated_autocorrelation(r1[n_axis:], lag))
    extra = len(large) - len(small)
    dof = max(1.0, len(y) / infl - len(large))
    if rss1 <= 0.0:
        return rss0 > 0.0
    stat = (rss0 - rss1) / extra / (rss1 / dof)
    return bool(stat > f_dist.ppf(0.999, extra, dof))
