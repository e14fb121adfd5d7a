"""Constrained linear model-predictive control (MPC) of altitude and attitude, with OSQP.

Model
-----
The hover linearisation of the Newton-Euler model, from the flight controller's own
:class:`~firmware_py.config.VehicleConfig`: four decoupled channels (altitude, roll,
pitch, yaw), each a double integrator driven through the rotors' first-order thrust lag
(``motor_time_constant_s``)::

    s' = v,   v' = b a + c,   a' = (u - a) / tau

with ``s`` the altitude [m] or angle [rad], ``v`` the climb rate [m/s] or body rate
[rad/s], ``a`` the delivered collective thrust or torque and ``u`` its command (both
normalised by the channel's full range, :func:`input_scales`), ``b`` the acceleration of
a full-range input (full range over the mass or the inertia) and ``c`` a known or
estimated acceleration: gravity, the thrust lost to tilt (``(cos roll cos pitch - 1)``
times the delivered thrust over the mass) and an estimated disturbance. It is
discretised exactly (zero-order hold) at the MPC's step.

Constraints
-----------
- Every rotor's thrust within [idle thrust, full thrust]: the rows of the mixer's
  allocation (the pseudo-inverse of :func:`firmware_py.mixer.effectiveness_matrix`, the
  one the mixer uses) applied to U1..U4 at every step, so the four channels share the
  rotors in the QP (the climb the 30 m step asks for leaves the torque the attitude
  needs, and a yaw demand cannot take thrust the altitude needs unless it pays for it).
- Roll and pitch within ``tilt_max_rad`` and the climb rate within
  [-``descent_max_m_s``, ``climb_max_m_s``] at every predicted step, as soft constraints
  (one slack per limit, with an exact linear and a quadratic penalty) so that the QP is
  feasible from any state.
- Direct throttle (STABILIZE): U1 is fixed at the commanded collective (within what the
  rotors can give) by a bound on every step's U1.

Rates: outer MPC, inner loop
----------------------------
The QP is solved at ``rate_hz`` (default 50 Hz: every fifth 250 Hz control cycle) over
``horizon`` steps of ``1 / rate_hz`` (default 25 steps, 0.5 s). That horizon sees a
full climb-rate stop (5 m/s at the 1 g a thrust-to-weight-2 airframe can brake with,
0.5 s) and several thrust time constants; solving at the control rate over the same
horizon would need 125 steps (a QP five times the size, more than five times the time),
and a 4 ms step over 25 steps would see only 0.1 s. Between solves an inner loop at the
control rate tracks the plan: the plan's input for the current step plus an LQR gain
(the MPC step's, on the same model and weights) on the difference
between the nominal state (the plan's start propagated with the plan's input, exactly,
at the control period) and the estimate. It reacts to noise and disturbances within a
control period rather than within an MPC step, and is zero on a cycle that solves (the
nominal state is then the estimate). A cycle without a solve costs about 30 us (the
inner loop, the disturbance estimates and the mixer copy, in Python floats), one with a
solve about 0.5-0.8 ms (median; 1-3 ms at the 50-iteration cap, measured in CPU time).

Offset-free tracking and anti-windup
------------------------------------
Each channel carries a disturbance estimate (an acceleration): the rate the model
predicted one control period ago, from the estimate then and the input the mixer
delivered (the law runs its own copy of the flight controller's mixer, so it knows what
was delivered after desaturation), is compared with the rate measured now, and the
difference moves the estimate with the time constant ``dist_tc_s``. The QP's target
input cancels it, so a mass or thrust error leaves no steady-state offset. Because the
prediction uses the delivered input, saturation does not wind the estimate up; on top of
that, the collective's estimate does not move in the direction that would demand more
of a collective the flight controller's mixer flags (``limits``) as cut, and every
estimate is bounded by the channel's full range. The torque estimates are not held
while the mixer cuts: a weak rotor shows as torque disturbances the mixer's cuts would
otherwise keep the law from learning.

A weak rotor
------------
The four disturbance estimates, mapped onto the rotors through the allocation, are each
rotor's thrust deficit at its trim: a rotor whose efficiency (delivered over commanded
thrust) falls below ``weak_ratio`` of the best one's is weak. The QP's upper bound on
each rotor then becomes the command at which the model (which adds the deficit to
whatever it commands) gives what the rotor really can, and the collective is capped
where every rotor still gives the trim torques with ``yaw_keep`` of yaw to spare. The
mixer keeps the collective over yaw, so without the cap a rotor at its limit turns every
demand for more collective into lost yaw torque and the vehicle spins up; with a
bounded yaw rate the four rotors of an X quadrotor give equal thrust, so a rotor that
cannot give its hover share makes the vehicle yield altitude instead (heading kept),
unless it descends faster than ``cap_sink_m_s`` (altitude first again) or the cap falls
below ``cap_floor`` of the trim collective.

Deadline and fallback
---------------------
The solve is bounded deterministically by ``max_iter`` ADMM iterations, with OSQP's own
``time_limit`` at ``deadline_s`` as a second guard (the solver reads its clock; this
module does not). A solve that returns no usable solution (infeasible, iteration or time
limit without a small primal residual, NaN, inputs beyond the rotor limits by more than
the solver's tolerance; within it, they are projected onto the limits)
falls back to the inner loop's LQR gain about the steady-state target (the unconstrained
optimum of the same cost, the mixer desaturates it), counts it in
:attr:`MpcLaw.fallbacks` and appends one ``(Severity.WARNING, "MPC: ... falling back
...")`` to :attr:`MpcLaw.events` per episode (until a solve succeeds again). A
non-finite estimate or set-point holds the last output (never a NaN to the mixer). With
the default cap (50 iterations, about 1 ms) a solve converges in 10 to 25 iterations
in flight; the one that usually falls back is the first after a take-off from the
ground, planned from rotors at idle (the LQR flies that step, and the next solve,
warm-started, converges).

Solver
------
OSQP (ADMM on a sparse KKT system; Stellato et al., Mathematical Programming
Computation 12, 2020): the QP's matrices are built and factorised once, each solve only
updates the vectors q, l and u (each an affine function of the estimate, references and
disturbances, one matrix-vector product) and warm-starts from the last solution shifted
by one step. ``osqp`` is imported by the constructor, so importing this module (for its
parameters) does not need it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from quadbase.units import check_ranges
from quadbase.units import param as _param

from ..commander_types import Severity
from ..config import VehicleConfig
from ..control import Setpoint
from ..mixer import NO_SATURATION, Mixer, effectiveness_matrix, relative_thrust
from . import LawDesignError

__all__ = ["MpcLaw", "MpcParams", "input_scales"]

_YAW_LEAD_RAD = 0.6
"""Largest yaw error the MPC is given [rad]: a larger heading change is flown as a
sequence of these (the linear model, and the rotors' yaw authority, are for small ones)."""
_ALT_LEAD_M = 1.0
"""How far a climb-rate set-point's moving altitude target may run ahead of the vehicle
[m] (as the PID's single loop, :data:`firmware_py.control.RATE_TARGET_LEAD_M`)."""
_ROTOR_MARGIN = 2e-3
"""Relative thrust kept inside [idle, full] in the QP, for the solver's tolerance [-]."""
_SLACK_LINEAR = 1e3
_SLACK_QUAD = 1e5
"""Penalties per unit (rad or m/s) of a soft limit's violation, linear and quadratic."""
_ACCEPT_PRIM_RES = 1e-2
"""Primal residual below which an iterate stopped by max_iter or the deadline is used."""
_ACCEPT_ROTOR_TOL = 0.05
"""Relative-thrust excess over the limits a used solution may have [-]; a smaller one
(the solver's tolerance) is projected onto the limits."""
_OSQP_SETTINGS = dict(warm_starting=True, polishing=False, adaptive_rho=True,
                      adaptive_rho_interval=25, check_termination=5, eps_abs=1e-3,
                      eps_rel=1e-3)
_MIN_TRIM = 0.1
"""Smallest trim relative thrust a rotor's efficiency is estimated at [-]."""
_GROUND_M = 0.05
"""Altitude estimate [m] at or below which a predicted descent is the ground's business
(its reaction is no disturbance to learn)."""


@dataclass(frozen=True)
class MpcParams:
    """Horizon, rates, weights, limits and solver bounds of the MPC.

    The weights are cost per second of prediction (the QP's stage weights are these times
    the step), on errors in SI units and on the acceleration an input commands (so that
    the same weights give the same unconstrained response on any airframe, as the
    ``default`` PID set's acceleration outputs do).
    """

    horizon: int = _param(25, "1", "prediction steps", lo=5, hi=100)
    rate_hz: float = _param(50.0, "Hz", "rate the QP is solved at (its step)", lo=5.0, hi=1000.0)
    q_alt: float = _param(1500.0, "1/(m^2 s)", "altitude error weight", lo=0.0, hi=1e6)
    q_climb: float = _param(40.0, "s/m^2", "climb-rate error weight", lo=0.0, hi=1e6)
    q_angle: float = _param(10000.0, "1/(rad^2 s)", "roll and pitch error weight",
                            lo=0.0, hi=1e8)
    q_rate: float = _param(20.0, "s/rad^2", "roll and pitch rate error weight", lo=0.0, hi=1e6)
    q_yaw: float = _param(2500.0, "1/(rad^2 s)", "yaw error weight", lo=0.0, hi=1e8)
    q_yaw_rate: float = _param(60.0, "s/rad^2", "yaw-rate error weight", lo=0.0, hi=1e6)
    r_thrust: float = _param(0.1, "s^3/m^2", "vertical acceleration weight", lo=1e-8, hi=1e3)
    r_torque: float = _param(1.05e-4, "s^3/rad^2", "roll and pitch angular acceleration weight",
                             lo=1e-10, hi=1e3)
    r_yaw: float = _param(0.058, "s^3/rad^2", "yaw angular acceleration weight",
                          lo=1e-10, hi=1e3)
    tilt_max_rad: float = _param(math.radians(45.0), "rad", "roll and pitch limit (soft)",
                                 lo=0.05, hi=1.4)
    climb_max_m_s: float = _param(5.0, "m/s", "climb-rate limit (soft)", lo=0.1, hi=50.0)
    descent_max_m_s: float = _param(3.0, "m/s", "descent-rate limit (soft)", lo=0.1, hi=50.0)
    max_iter: int = _param(50, "1", "ADMM iterations per solve at most", lo=10, hi=4000)
    deadline_s: float = _param(0.003, "s", "solver time limit (OSQP time_limit)",
                               lo=1e-4, hi=0.1)
    dist_tc_s: float = _param(1.0, "s", "disturbance estimate time constant", lo=0.02, hi=10.0)
    weak_ratio: float = _param(0.8, "1", "a rotor whose estimated efficiency is below this "
                               "share of the best rotor's is weak (its limit learned)",
                               lo=0.0, hi=1.0)
    yaw_keep: float = _param(0.05, "1", "yaw input (share of the full range) the capped "
                             "collective leaves free around the yaw trim", lo=0.0, hi=1.0)
    cap_floor: float = _param(0.9, "1", "lowest cap on the collective, in trim collectives",
                              lo=0.0, hi=1.0)
    cap_sink_m_s: float = _param(1.5, "m/s", "descent rate beyond which the collective is "
                                 "not capped for a weak rotor (yaw yields again)",
                                 lo=0.0, hi=20.0)

    def __post_init__(self) -> None:
        check_ranges(self, whole=("horizon", "max_iter"))


def input_scales(vehicle: VehicleConfig) -> tuple[float, float, float, float]:
    """Full range of U1 [N] and of U2, U3, U4 [N m]: what normalised input 1 means.

    U1: every rotor at full thrust. A torque: the largest the rotors give about that
    axis, half of them at full thrust and half at none (the sum of the magnitudes of the
    effectiveness matrix's row, times full thrust, over two).
    """
    b = effectiveness_matrix(vehicle)
    t_max = vehicle.max_thrust_per_rotor_n
    scales = [float(np.sum(np.abs(row))) * t_max for row in b]
    scales[1:] = [0.5 * s for s in scales[1:]]
    for axis, s in zip(("collective", "roll", "pitch", "yaw"), scales):
        if not s > 0.0:
            raise LawDesignError(f"vehicle: the rotors give no {axis} authority")
    return scales[0], scales[1], scales[2], scales[3]


def _channel_model(h_s: float, tau_s: float, b: float):
    """Zero-order-hold discretisation of one channel over ``h_s``.

    Returns ``(A, B, W)``: ``x+ = A x + B u + W c`` for ``x = (s, v, a)``, nested lists.
    """
    e = math.exp(-h_s / tau_s) if tau_s > 0.0 else 0.0
    phi1 = tau_s * (1.0 - e)  # integral of exp(-t/tau) over the step
    phi2 = tau_s * (h_s - phi1)  # its double integral
    a = [[1.0, h_s, b * phi2], [0.0, 1.0, b * phi1], [0.0, 0.0, e]]
    bu = [b * (0.5 * h_s * h_s - phi2), b * (h_s - phi1), 1.0 - e]
    w = [0.5 * h_s * h_s, h_s, 0.0]
    return a, bu, w


def _lqr(h_s: float, tau_s: float, b: float, q_pos: float, q_rate: float, r: float):
    """Discrete LQR of one channel at step ``h_s`` for the cost densities given.

    Returns ``(K, P)``: the gain (3 floats, input per state) and the Riccati solution
    (3 x 3 array, the infinite-horizon cost to go, the MPC's terminal cost).
    """
    a, bu, _ = _channel_model(h_s, tau_s, b)
    a_m, b_m = np.array(a), np.array(bu).reshape(3, 1)
    q_m = np.diag([q_pos * h_s, q_rate * h_s, 0.0])
    r_m = np.array([[r * h_s]])
    try:
        import scipy.linalg  # at design time: the parameter table needs no scipy
        p = scipy.linalg.solve_discrete_are(a_m, b_m, q_m, r_m)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise LawDesignError(f"MPC: no stabilising LQR for a channel ({exc})") from exc
    k = np.linalg.solve(r_m + b_m.T @ p @ b_m, b_m.T @ p @ a_m)
    if not (np.all(np.isfinite(p)) and np.all(np.isfinite(k))):
        raise LawDesignError("MPC: the LQR design gave a non-finite gain")
    return tuple(float(v) for v in k[0]), p


_NX = 12  # per channel (altitude, roll, pitch, yaw): position, rate, delivered input
_NU = 4
_NTHETA = 32  # x0 (12), c (4), s_ref (4), ref slope (4), v_ref (4), u_ss (4)
_TH_C, _TH_S, _TH_SLOPE, _TH_V, _TH_U = 12, 16, 20, 24, 28


@dataclass(frozen=True)
class _Design:
    """What the QP is built from (per channel lists, normalised inputs)."""

    horizon: int
    step_s: float
    models: tuple  # per channel (A, B, W) from _channel_model
    weights: tuple  # per channel (q_pos, q_rate, r) cost densities
    terminal: tuple  # per channel 3 x 3 terminal cost
    rotor_rows: np.ndarray  # (n_rotors, 4): relative thrust per normalised input
    rotor_lo: float
    rotor_hi: float
    tilt_max_rad: float
    climb_max_m_s: float
    descent_max_m_s: float


def _block_diag(blocks) -> np.ndarray:
    import scipy.linalg  # at design time: the parameter table needs no scipy
    return scipy.linalg.block_diag(*blocks)


class _MpcQp:
    """The MPC's QP, built and factorised once; :meth:`solve` updates q, l, u only.

    Variables: the states x_0..x_N (12 each), the normalised inputs u_0..u_{N-1} (4 each)
    and three slacks (roll, pitch, climb rate). Constraint rows, in order: x_0 = x0; the
    dynamics; every rotor's relative thrust; the soft tilt and climb-rate limits; the
    slacks >= 0; U1 fixed (direct throttle, else free).
    """

    def __init__(self, d: _Design, max_iter: int, deadline_s: float) -> None:
        try:
            import osqp  # only the MPC needs it: importing this module must not
        except ImportError as exc:
            raise LawDesignError("MPC: the osqp package is not installed") from exc

        self._args = (d, max_iter, deadline_s)
        self.n = n = d.horizon
        self.ux = (n + 1) * _NX
        self.us = self.ux + n * _NU
        self.n_var = self.us + 3 * n
        p_mat, self._gq, self._q0 = self._cost(d)
        a_mat, self._l0, self._u0, self._ge, self.thr_rows = self._constraints(d)
        self.n_eq = (n + 1) * _NX
        self._status = osqp.SolverStatus
        import scipy.sparse as sparse  # at design time: the parameter table needs no scipy

        self._solver = osqp.OSQP()
        try:
            self._solver.setup(
                sparse.triu(p_mat, format="csc"), self._q0.copy(), sparse.csc_matrix(a_mat),
                self._l0.copy(), self._u0.copy(), verbose=False, max_iter=max_iter,
                time_limit=deadline_s, **_OSQP_SETTINGS)
        except (ValueError, osqp.OSQPException) as exc:
            raise LawDesignError(f"MPC: the solver refused the problem ({exc})") from exc
        self._accept = {osqp.SolverStatus.OSQP_SOLVED, osqp.SolverStatus.OSQP_SOLVED_INACCURATE}
        self._if_small = {osqp.SolverStatus.OSQP_MAX_ITER_REACHED,
                          osqp.SolverStatus.OSQP_TIME_LIMIT_REACHED}
        self._rotor_rows = d.rotor_rows
        self._rotor_pinv = np.linalg.pinv(d.rotor_rows)
        self._rotor_lo, self._rotor_hi = d.rotor_lo, d.rotor_hi
        self._hi: float | np.ndarray = d.rotor_hi  # the last solve's upper bounds
        self._rotor_slice = slice(self.n_eq, self.n_eq + self.n * d.rotor_rows.shape[0])
        self._last: np.ndarray | None = None
        self.iterations = 0
        self.status = "not solved"

    def __deepcopy__(self, memo: dict) -> _MpcQp:
        """A copy with a solver of its own (OSQP's workspace cannot be copied): set up
        again from the same design, warm-started from the last plan."""
        new = _MpcQp(*self._args)
        new._last = None if self._last is None else self._last.copy()
        new.iterations, new.status = self.iterations, self.status
        memo[id(self)] = new
        return new

    def _cost(self, d: _Design):
        """P (sparse), the q map (n_var x theta) and q's constant part (the slacks)."""
        n, h = d.horizon, d.step_s
        stage = _block_diag([np.diag([qp * h, qv * h, 0.0]) for qp, qv, _ in d.weights])
        terminal = _block_diag(list(d.terminal))
        r_diag = np.array([r * h for _, _, r in d.weights])
        blocks = [np.zeros((_NX, _NX))] + [stage] * (n - 1) + [terminal]
        blocks += [np.diag(r_diag)] * n + [np.eye(3 * n) * (_SLACK_QUAD * h)]
        import scipy.sparse as sparse

        p_mat = sparse.csc_matrix(_block_diag(blocks))
        gq = np.zeros((self.n_var, _NTHETA))
        for k in range(1, n + 1):
            ref = np.zeros((_NX, _NTHETA))  # x_ref_k as a map of theta
            for i in range(4):
                ref[3 * i, _TH_S + i] = 1.0
                ref[3 * i, _TH_SLOPE + i] = k * h
                ref[3 * i + 1, _TH_V + i] = 1.0
                ref[3 * i + 2, _TH_U + i] = 1.0
            q_k = terminal if k == n else stage
            gq[k * _NX:(k + 1) * _NX] = -q_k @ ref
        for k in range(n):
            for i in range(4):
                gq[self.ux + k * _NU + i, _TH_U + i] = -r_diag[i]
        return p_mat, gq, np.zeros(self.n_var)

    def _constraints(self, d: _Design):
        """A (dense, converted once), l and u's constant parts, the equality rows' map
        of theta, and the direct-throttle rows."""
        n, nr = d.horizon, d.rotor_rows.shape[0]
        n_eq = (n + 1) * _NX
        rows = n_eq + n * nr + 3 * n + n
        a = np.zeros((rows, self.n_var))
        lo, hi = np.zeros(rows), np.zeros(rows)
        ge = np.zeros((n_eq, _NTHETA))
        a[:_NX, :_NX] = np.eye(_NX)
        ge[:_NX, :_NX] = np.eye(_NX)
        a_d = _block_diag([np.array(m[0]) for m in d.models])
        b_d = _block_diag([np.array(m[1]).reshape(3, 1) for m in d.models])
        w_d = _block_diag([np.array(m[2]).reshape(3, 1) for m in d.models])
        for k in range(n):
            r0 = _NX * (k + 1)
            a[r0:r0 + _NX, (k + 1) * _NX:(k + 2) * _NX] = np.eye(_NX)
            a[r0:r0 + _NX, k * _NX:(k + 1) * _NX] = -a_d
            a[r0:r0 + _NX, self.ux + k * _NU:self.ux + (k + 1) * _NU] = -b_d
            ge[r0:r0 + _NX, _TH_C:_TH_C + 4] = w_d
        r = n_eq
        for k in range(n):  # rotor thrusts
            a[r:r + nr, self.ux + k * _NU:self.ux + (k + 1) * _NU] = d.rotor_rows
            lo[r:r + nr], hi[r:r + nr] = d.rotor_lo, d.rotor_hi
            r += nr
        limits = ((3, 0, d.tilt_max_rad, d.tilt_max_rad),  # roll angle, slack 0
                  (6, 1, d.tilt_max_rad, d.tilt_max_rad),  # pitch angle, slack 1
                  (1, 2, d.climb_max_m_s, d.descent_max_m_s))  # climb rate, slack 2
        for index, slack, upper, lower in limits:
            for k in range(1, n + 1):
                a[r, k * _NX + index] = 1.0
                a[r, self.us + 3 * (k - 1) + slack] = -1.0
                lo[r], hi[r] = -lower, upper
                r += 1
        thr_rows = np.arange(r, r + n)
        for k in range(n):
            a[r, self.ux + k * _NU] = 1.0
            lo[r], hi[r] = -np.inf, np.inf
            r += 1
        return a, lo, hi, ge, thr_rows

    def reset(self) -> None:
        """Forget the last solution (the next solve is not warm-started from it)."""
        self._last = None

    def solve(self, theta: np.ndarray, u1_fixed: float | None,
              rotor_hi: np.ndarray | None = None, u1_max: float | None = None):
        """Solve for ``theta`` (see the module's layout); U1 fixed if given, else at
        most ``u1_max``; every rotor's relative thrust at most ``rotor_hi`` (per rotor;
        None: the design's full thrust).

        Returns
        -------
        (states, inputs) or None
            States (N+1, 12) and normalised inputs (N, 4), or None when the solver gave
            no usable solution (:attr:`status` says why).
        """
        q = self._gq @ theta
        q += self._q0
        eq = self._ge @ theta
        lo, hi = self._l0.copy(), self._u0.copy()
        lo[:self.n_eq] = eq
        hi[:self.n_eq] = eq
        if u1_fixed is not None:
            lo[self.thr_rows] = u1_fixed
            hi[self.thr_rows] = u1_fixed
        elif u1_max is not None:
            hi[self.thr_rows] = u1_max
        self._hi = self._rotor_hi if rotor_hi is None else rotor_hi
        if rotor_hi is not None:
            hi[self._rotor_slice] = np.tile(rotor_hi, self.n)
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(eq))):
            self.status = "non-finite problem data"
            self.iterations = 0
            return None
        self._solver.update(q=q, l=lo, u=hi)
        if self._last is not None:
            self._solver.warm_start(x=self._shifted(self._last))
        res = self._solver.solve(raise_error=False)
        return self._check(res)

    def _shifted(self, z: np.ndarray) -> np.ndarray:
        """The last solution one step on: states and inputs shifted, the last repeated."""
        s = z.copy()
        ux, us = self.ux, self.us
        s[:ux - _NX] = z[_NX:ux]
        s[ux:us - _NU] = z[ux + _NU:us]
        s[us:-3] = z[us + 3:]
        return s

    def _check(self, res):
        info = res.info
        self.iterations = int(info.iter)
        status = info.status_val
        self.status = str(info.status)
        ok = status in self._accept or (
            status in self._if_small and info.prim_res <= _ACCEPT_PRIM_RES)
        z = res.x
        if not ok or z is None or not np.all(np.isfinite(z)):
            self._last = None
            if ok:
                self.status = "non-finite solution"
            return None
        u = z[self.ux:self.us].reshape(self.n, _NU)
        rel = u @ self._rotor_rows.T  # (N, rotors) relative thrusts
        lo, hi = self._rotor_lo, self._hi
        if rel.min() < lo - _ACCEPT_ROTOR_TOL or np.any(rel > hi + _ACCEPT_ROTOR_TOL):
            self._last = None
            self.status = "solution outside the rotor limits"
            return None
        if rel.min() < lo or np.any(rel > hi):  # within the solver's tolerance: project
            u = np.clip(rel, lo, hi) @ self._rotor_pinv.T
        self._last = z
        return z[:self.ux].reshape(self.n + 1, _NX), u


def _clamp(v: float, lo: float, hi: float) -> float:
    return lo if v < lo else (hi if v > hi else v)


def _wrap_pi(a: float) -> float:
    return math.remainder(a, 2.0 * math.pi)


_NOMINAL_DT_S = 1.0 / 250.0
"""Control period the one-period model is built for at construction [s]; another period
seen in :meth:`MpcLaw.update` rebuilds it (a few closed-form terms)."""


class MpcLaw:
    """Constrained linear MPC of altitude and attitude (see the module docstring).

    Parameters
    ----------
    vehicle : VehicleConfig
        The flight controller's vehicle configuration (the model and the rotor limits).
    params : MpcParams, optional
        Defaults: :class:`MpcParams`.

    Raises
    ------
    LawDesignError
        If the vehicle cannot be controlled by this design (no authority on an axis, a
        geometry the mixer refuses, a Riccati equation without a stabilising solution).

    Attributes
    ----------
    events : list of (Severity, str)
        What the law raised (a solve that fell back); the caller drains it.
    fallbacks : int
        Solves that gave no usable solution (the LQR fallback flew that step).
    solves : int
        Solves attempted.
    iterations : int
        ADMM iterations of the last solve.
    """

    name = "mpc"

    def __init__(self, vehicle: VehicleConfig, params: MpcParams | None = None) -> None:
        p = params if params is not None else MpcParams()
        self.vehicle, self.params = vehicle, p
        try:
            self._mixer = Mixer(vehicle)
        except ValueError as exc:
            raise LawDesignError(f"MPC: {exc}") from exc
        inertia = vehicle.inertia_diag_kg_m2
        assert inertia is not None, "VehicleConfig.__post_init__ fills it in"
        self._scale = input_scales(vehicle)
        sc = self._scale
        self._b = (sc[0] / vehicle.mass_kg, sc[1] / inertia[0], sc[2] / inertia[1],
                   sc[3] / inertia[2])
        self._tau = vehicle.motor_time_constant_s
        self._g = vehicle.gravity_m_s2
        b2 = [b * b for b in self._b]  # weights on accelerations -> on normalised inputs
        self._weights = ((p.q_alt, p.q_climb, p.r_thrust * b2[0]),
                         (p.q_angle, p.q_rate, p.r_torque * b2[1]),
                         (p.q_angle, p.q_rate, p.r_torque * b2[2]),
                         (p.q_yaw, p.q_yaw_rate, p.r_yaw * b2[3]))
        self._step_s = 1.0 / p.rate_hz
        f = vehicle.thrust_model_factor
        self._rotor_lo = relative_thrust(vehicle.idle_command, f)
        lo, hi = self._rotor_lo + _ROTOR_MARGIN, 1.0 - _ROTOR_MARGIN
        if lo >= hi:
            raise LawDesignError("MPC: idle thrust leaves the rotors no range")
        b_eff = effectiveness_matrix(vehicle)
        rows = np.linalg.pinv(b_eff) / vehicle.max_thrust_per_rotor_n * np.array(sc)
        self._u1_range = (lo, hi)  # the mean relative thrust is the normalised U1
        self._rows = tuple(tuple(float(v) for v in row) for row in rows)
        terminal = tuple(self._lqr_channel(i, self._step_s)[1] for i in range(4))
        models = tuple(_channel_model(self._step_s, self._tau, b) for b in self._b)
        self._qp = _MpcQp(_Design(
            p.horizon, self._step_s, models, self._weights, terminal, rows, lo, hi,
            p.tilt_max_rad, p.climb_max_m_s, p.descent_max_m_s), p.max_iter, p.deadline_s)
        # The inner loop's gain: the LQR of the MPC's own step (the gain of the control
        # period is two to three times higher on the attitude, and rings on the rotors'
        # unmodelled reaction torque of the faster airframes).
        self._k_inner = tuple(self._lqr_channel(i, self._step_s)[0] for i in range(4))
        self._set_period(_NOMINAL_DT_S)
        self.events: list[tuple[Severity, str]] = []
        self.fallbacks = 0
        self.solves = 0
        self.iterations = 0
        self.predicted_states: np.ndarray | None = None
        """Last plan's states (N+1, 12): per channel position, rate, delivered input."""
        self.predicted_inputs: np.ndarray | None = None
        """Last plan's inputs (N, 4): U1 [N], U2, U3, U4 [N m]."""
        self._in_fallback = False
        self._holding = False
        self.reset()

    def _lqr_channel(self, i: int, h_s: float):
        q_pos, q_rate, r = self._weights[i]
        return _lqr(h_s, self._tau, self._b[i], q_pos, q_rate, r)

    def _set_period(self, dt_s: float) -> None:
        """The exact one-control-period model (nominal state, delivered input, observer)."""
        self._period_dt_s = dt_s
        self._period_model = tuple(_channel_model(dt_s, self._tau, b) for b in self._b)

    def reset(self) -> None:
        """Back to rest on the ground: rotors at idle, no disturbance, no plan."""
        self._lag = [self._rotor_lo, 0.0, 0.0, 0.0]
        self._dist = [0.0, 0.0, 0.0, 0.0]
        self._prev: tuple | None = None  # (rates, lag, applied input, c) of the last cycle
        self._plan_u: np.ndarray | None = None
        self._nominal = [0.0] * _NX
        self._plan_c = (0.0, 0.0, 0.0, 0.0)
        self._since_solve_s = math.inf  # solve on the next update
        self._alt_target: float | None = None
        self._yaw_target: float | None = None
        self._last_out = (self.vehicle.hover_thrust_n, 0.0, 0.0, 0.0)
        self._u1_cap: float | None = None
        self._qp.reset()

    def seed(self, u) -> None:
        """Take over from a law whose last output was ``u`` (U1 [N], U2..U4 [N m]): the
        delivered inputs are taken to be ``u`` and the disturbance estimates are set so
        that ``u`` is the input the model holds still with."""
        un = [float(u[i]) / self._scale[i] for i in range(4)]
        if not all(math.isfinite(v) for v in un):
            return
        self.reset()
        self._lag = un
        known = (-self._g, 0.0, 0.0, 0.0)
        self._dist = [self._bound(i, -self._b[i] * un[i] - known[i]) for i in range(4)]
        self._last_out = (float(u[0]), float(u[1]), float(u[2]), float(u[3]))

    def _bound(self, i: int, d: float) -> float:
        """A disturbance estimate within the channel's full range of acceleration."""
        b = self._b[i]
        return _clamp(d, -b, b)

    def update(self, sp: Setpoint, euler_rad, rates_frd_rad_s, altitude_m: float,
               climb_rate_m_s: float, dt_s: float,
               limits=None) -> tuple[float, float, float, float]:
        """U1 [N, up] and U2, U3, U4 [N m, body FRD] for one control period.

        Solves the QP when an MPC step has passed since the last solve, else tracks the
        plan with the inner loop. ``limits`` is the mixer's
        :class:`~firmware_py.mixer.SaturationFlags` of the last cycle (or None).
        """
        roll, pitch, yaw = euler_rad
        pos = (altitude_m, roll, pitch, yaw)
        rate = (climb_rate_m_s, rates_frd_rad_s[0], rates_frd_rad_s[1], rates_frd_rad_s[2])
        refs = None
        if math.isfinite(dt_s) and dt_s > 0.0 and all(map(math.isfinite, pos + rate)):
            refs = self._references(sp, pos, dt_s)
        if refs is None:
            return self._hold()
        self._holding = False
        if dt_s != self._period_dt_s:
            self._set_period(dt_s)
        self._observe(altitude_m, rate, dt_s, limits)
        c = self._accels(roll, pitch)
        b, lag = self._b, self._lag
        u_ss = [-c[0] / b[0], -c[1] / b[1], -c[2] / b[2], -c[3] / b[3]]
        thr = None if sp.throttle is None else _clamp(sp.throttle, 0.0, 1.0)
        state = [pos[0], rate[0], lag[0], pos[1], rate[1], lag[1],
                 pos[2], rate[2], lag[2], pos[3], rate[3], lag[3]]
        k_prev = self._plan_index()
        self._since_solve_s += dt_s
        if self._since_solve_s >= self._step_s - 0.5 * dt_s:
            u1_fixed = None if thr is None else _clamp(thr, *self._u1_range)
            rotor_hi = self._weak_rotor_limits(u_ss, rate[0]) if thr is None else None
            self._solve(state, c, refs, u_ss, u1_fixed, rotor_hi)
        elif self._plan_u is not None:
            self._advance_nominal(self._plan_u[k_prev])
        un = self._inner(state, refs, u_ss)
        if self._u1_cap is not None and thr is None and un[0] > self._u1_cap:
            un[0] = self._u1_cap
        sc = self._scale
        out = (sc[0] * (un[0] if thr is None else thr), sc[1] * un[1], sc[2] * un[2],
               sc[3] * un[3])
        if not all(map(math.isfinite, out)):
            return self._hold()
        alloc = self._mixer.update(*out).allocated
        applied = (alloc[0] / sc[0], alloc[1] / sc[1], alloc[2] / sc[2], alloc[3] / sc[3])
        self._prev = (rate, tuple(lag), applied, c)
        self._last_out = out
        return out

    def _hold(self) -> tuple[float, float, float, float]:
        """The last output, for a cycle whose estimate, set-point or period is not finite."""
        if not self._holding:
            self._holding = True
            self.events.append((Severity.WARNING,
                                "MPC: non-finite estimate or set-point, holding the last output"))
        return self._last_out

    def _references(self, sp: Setpoint, pos, dt_s: float):
        """Per channel (position reference now, its slope, rate reference), or None if
        the set-point is not finite. Climb-rate and yaw-rate set-points move targets of
        their own, kept within a lead of the vehicle, as the PID's single loop does."""
        altitude_m, roll, pitch, yaw = pos
        vz, yaw_rate = sp.climb_rate_m_s, sp.yaw_rate_rad_s
        values = [vz, sp.roll_rad, sp.pitch_rad, sp.yaw_rad]
        for v in (sp.altitude_m, yaw_rate, sp.throttle):
            if v is not None:
                values.append(v)
        if not all(map(math.isfinite, values)):
            return None
        if sp.altitude_m is None:
            t = altitude_m if self._alt_target is None else self._alt_target
            t = _clamp(t + vz * dt_s, altitude_m - _ALT_LEAD_M, altitude_m + _ALT_LEAD_M)
            self._alt_target = s_alt = t
        else:
            self._alt_target = None
            s_alt = sp.altitude_m
        if yaw_rate is None:
            self._yaw_target = None
            s_yaw = yaw + _clamp(_wrap_pi(sp.yaw_rad - yaw), -_YAW_LEAD_RAD, _YAW_LEAD_RAD)
            yaw_rate = 0.0
        else:
            t = yaw if self._yaw_target is None else self._yaw_target
            t = yaw + _clamp(_wrap_pi(t + yaw_rate * dt_s - yaw), -_YAW_LEAD_RAD,
                             _YAW_LEAD_RAD)
            self._yaw_target = s_yaw = t
        lim = self.params.tilt_max_rad
        s_ref = [s_alt, _clamp(sp.roll_rad, -lim, lim), _clamp(sp.pitch_rad, -lim, lim), s_yaw]
        slope = [vz, 0.0, 0.0, yaw_rate]
        return s_ref, slope, slope

    def _observe(self, altitude_m: float, rate, dt_s: float, limits) -> None:
        """Advance the delivered-input estimates over the last period and update the
        disturbance estimates from the rates measured now (module docstring)."""
        prev = self._prev
        if prev is None:
            return
        rates_p, lag_p, u_p, c_p = prev
        gain = 1.0 / self.params.dist_tc_s if dt_s <= self._step_s else 0.0
        flags = _channel_flags(limits)
        for i in range(4):
            a, bu, w = self._period_model[i]
            self._lag[i] = a[2][2] * lag_p[i] + bu[2] * u_p[i]
            v_pred = rates_p[i] + a[1][2] * lag_p[i] + bu[1] * u_p[i] + w[1] * c_p[i]
            res = rate[i] - v_pred
            if i == 0 and altitude_m <= _GROUND_M and res > 0.0:
                res = 0.0  # resting on the ground: its reaction is no disturbance
            d_old = self._dist[i]
            d = self._bound(i, d_old + gain * res)
            if flags is not None and i == 0:
                upper, lower = flags[i]
                if (upper and d < d_old) or (lower and d > d_old):
                    d = d_old  # that would demand more of what the mixer cut
            self._dist[i] = d

    def _accels(self, roll: float, pitch: float) -> tuple[float, float, float, float]:
        """Known plus estimated acceleration per channel (the model's ``c``)."""
        d = self._dist
        tilt_loss = (math.cos(roll) * math.cos(pitch) - 1.0) * self._b[0] * self._lag[0]
        return (d[0] - self._g + tilt_loss, d[1], d[2], d[3])

    def _plan_index(self) -> int:
        """The plan step the time since the last solve lies in."""
        if self._plan_u is None or not math.isfinite(self._since_solve_s):
            return 0
        return min(int(self._since_solve_s / self._step_s + 1e-9), self.params.horizon - 1)

    def _weak_rotor_limits(self, u_ss, climb_rate_m_s: float) -> np.ndarray | None:
        """Every rotor's upper bound in the QP [relative thrust] when one is weak (None:
        none is), and :attr:`_u1_cap`, the collective the weak rotor leaves yaw at.

        The disturbance estimates, mapped onto the rotors, are each rotor's thrust
        deficit ``delta`` at the input it was given, ``r``: its efficiency is
        ``e = 1 + delta / r``. The model adds ``delta`` to whatever it commands, so a
        rotor that can give ``e`` at full command is, in the model, at its limit at
        ``e - delta``. The mixer keeps the collective over yaw: a collective beyond what
        the weak rotor carries is paid for in yaw and spins the vehicle up, so U1 is
        capped where every rotor still gives the torques the trim needs with
        ``yaw_keep`` of yaw around it (heading kept, altitude yielded), unless the
        vehicle descends faster than ``cap_sink_m_s`` (then altitude comes first).
        """
        self._u1_cap = None
        if self._prev is None:
            return None
        lo, full = self._rotor_lo, 1.0 - _ROTOR_MARGIN
        dn = [self._dist[i] / self._b[i] for i in range(4)]
        his, effs = [], []
        for row in self._rows:
            r_op = max(sum(row[j] * u_ss[j] for j in range(4)), _MIN_TRIM)
            delta = min(sum(row[j] * dn[j] for j in range(4)), 0.0)
            effs.append(1.0 + delta / r_op)
            his.append(_clamp(full + delta * (1.0 - r_op) / r_op, lo + 0.1, full))
        p = self.params
        if min(effs) >= p.weak_ratio * max(effs):
            return None
        if climb_rate_m_s > -p.cap_sink_m_s:
            cap = math.inf
            for row, hi in zip(self._rows, his):
                fit = (hi - row[1] * u_ss[1] - row[2] * u_ss[2] - row[3] * u_ss[3]
                       - abs(row[3]) * p.yaw_keep) / row[0]
                cap = min(cap, fit)
            self._u1_cap = max(cap, p.cap_floor * u_ss[0])
        return np.array(his)

    def _solve(self, state, c, refs, u_ss, u1_fixed, rotor_hi=None) -> None:
        """One QP; on success the plan starts at ``state``, else the LQR fallback flies."""
        s_ref, slope, v_ref = refs
        theta = np.array(state + list(c) + s_ref + slope + v_ref + u_ss)
        self.solves += 1
        self._since_solve_s = 0.0
        out = self._qp.solve(theta, u1_fixed, rotor_hi, self._u1_cap)
        self.iterations = self._qp.iterations
        if out is None:
            self.fallbacks += 1
            self._plan_u = None
            if not self._in_fallback:
                self._in_fallback = True
                self.events.append((Severity.WARNING, f"MPC: solver {self._qp.status}, "
                                    "falling back to its LQR gain"))
            return
        self._in_fallback = False
        xs, us = out
        self._plan_u = us
        self._nominal = list(state)
        self._plan_c = c
        self.predicted_states = xs
        self.predicted_inputs = us * np.array(self._scale)

    def _advance_nominal(self, u_plan) -> None:
        """The nominal state one control period on, under the plan's input."""
        x, c = self._nominal, self._plan_c
        for i in range(4):
            a, bu, w = self._period_model[i]
            j = 3 * i
            s, v, lag = x[j], x[j + 1], x[j + 2]
            u = float(u_plan[i])
            x[j] = s + a[0][1] * v + a[0][2] * lag + bu[0] * u + w[0] * c[i]
            x[j + 1] = v + a[1][2] * lag + bu[1] * u + w[1] * c[i]
            x[j + 2] = a[2][2] * lag + bu[2] * u

    def _inner(self, state, refs, u_ss) -> list[float]:
        """Normalised inputs: the plan's (or, without a plan, the steady-state target's)
        input plus the inner LQR gain on the nominal (target) state minus the estimate."""
        if self._plan_u is None:
            s_ref, _, v_ref = refs
            nominal = [s_ref[0], v_ref[0], u_ss[0], s_ref[1], v_ref[1], u_ss[1],
                       s_ref[2], v_ref[2], u_ss[2], s_ref[3], v_ref[3], u_ss[3]]
            u_plan = u_ss
        else:
            nominal = self._nominal
            u_plan = self._plan_u[self._plan_index()]
        un = []
        for i in range(4):
            k, j = self._k_inner[i], 3 * i
            un.append(float(u_plan[i]) + k[0] * (nominal[j] - state[j])
                      + k[1] * (nominal[j + 1] - state[j + 1])
                      + k[2] * (nominal[j + 2] - state[j + 2]))
        return un


def _channel_flags(limits):
    """(upper, lower) per channel from the mixer's flags, or None when none is set."""
    if limits is None or limits is NO_SATURATION:
        return None
    return ((limits.thrust_upper, limits.thrust_lower), (limits.roll_upper, limits.roll_lower),
            (limits.pitch_upper, limits.pitch_lower), (limits.yaw_upper, limits.yaw_lower))
