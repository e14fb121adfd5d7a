"""The MAVLink parameter table, generated from the flight controller's parameter dataclasses.

Nothing is declared twice: every parameter is a field of one of the frozen dataclasses
below, and its unit and description come from the field's ``metadata`` (or, where a
field has none, from the unit suffix of its name and the class's numpydoc docstring).

=========== ======================================== ===========================
block       dataclass (where it lives in the FC)     names
=========== ======================================== ===========================
gains       ``GainSet`` (``fc.controller.gains``)    ``ALT_*``, ``ROLL_*``, ``PITCH_*``,
                                                     ``YAW_*``, ``CTL_*``
commander   ``CommanderParams`` (``fc.commander``)   ``COM_*`` (+ aliases below)
loop        ``LoopParams`` (``fc.params``)           ``MPC_*``
attitude    ``AttitudeFilterParams`` (estimator)     ``ATT_*``
detector    ``FailureDetectorParams`` (``fc.detector``) ``FD_*`` (aliases below)
link        :class:`LinkParams` (the GCS link)       aliases below
navigator   ``NavigatorParams`` (``fc.navigator``)   ``NAV_*``, PX4's ``RTL_*``,
                                                     ``NAV_ACC_RAD``
position    ``PositionControlParams``                PX4's ``MPC_*`` (metadata "px4")
            (``fc.position_flight``)
loiter      ``LoiterParams``                         ``MPC_VEL_MANUAL``, ``MPC_HOLD_*``...
            (``fc.position_flight.loiter_params``)
geofence    ``GeofenceParams`` (``fc.geofence``)     ArduCopter's ``FENCE_*``
law         ``LawParams`` (``fc.laws.params``)       ``CTRL_LAW``, ``CTRL_BLEND``
motor_out   ``MotorOutParams`` (``fc.motor_out_params``) ``MOUT_*``
autotune    ``AutotuneParams`` (``fc.autotune.params``) ArduCopter's ``AUTOTUNE_AXES``,
                                                     ``AUTOTUNE_AGGR``, ``AUTOTUNE_*``
sysid       ``SysIdParams`` (``fc.sysid.params``)    ``SID_*`` (ArduCopter's SYSTEMID)
online      ``OnlineEstimationParams``               ArduCopter's ``MOT_HOVER_LEARN``,
            (``fc.online.params``)                   ``MOT_THST_HOVER``, PX4's ``HTE_*``,
                                                     ``MPC_USE_HTE``; ``EST_RLS_*``
lqr, ...    each law's params (``fc.laws.law_params``) ``LQR_*``, ``LQG_*``, ``LMPC_*``,
                                                     ``SMC_*`` (:data:`~firmware_py.laws.
                                                     registry.LAW_PARAMS`)
=========== ======================================== ===========================

Where a block's running value lives is :data:`PART_PATHS`; a part the flight controller
does not have (yet) leaves the value in the table. ``PositionControlParams``'
``land_speed_m_s`` is no parameter of its own: the commander's ``MPC_LAND_SPEED``
(``LAND_SPEED``) is the descent rate LAND flies.

Naming (at most 16 characters, the MAVLink limit):

- A scalar field becomes ``PREFIX_WORDS``: the unit suffix (``_rad_s``, ``_m_s``, ``_s``,
  ...) is dropped, ``climb_rate``/``descent_rate``/``yaw_rate`` become ``CLIMB``/``DESC``/
  ``YAWRATE``, words are shortened by :data:`WORD_ABBREVIATIONS` and upper-cased:
  ``CommanderParams.takeoff_tolerance_m`` -> ``COM_TKO_TOL``,
  ``LoopParams.max_yaw_rate_rad_s`` -> ``MPC_MAX_YAWRATE``. ``GainSet`` scalars take the
  prefix ``CTL`` (``altitude_p_1_s`` -> ``CTL_ALT_P``).
- A ``PidParams`` field is a group named after the field (``altitude`` -> ``ALT``,
  ``roll`` -> ``ROLL``) with its members by :data:`PID_MEMBERS` (ArduPilot-like):
  ``ALT_P``, ``ROLL_I``, ``PITCH_D``, ``YAW_IMAX``, ``ROLL_D_LPF``, ``ROLL_OUT_MAX``...
  In the ``default`` (cascade) gain set ``ROLL_*`` is the body-rate PID and
  ``ROLL_ANG_P`` the angle loop; in the ``report`` set ``ROLL_*`` acts on the angle.
  The names do not change with the structure, so a tool's cached list stays valid.
- A 3-tuple (roll, pitch, yaw) field gives one parameter per axis:
  ``angle_p_1_s`` -> ``ROLL_ANG_P``, ``PITCH_ANG_P``, ``YAW_ANG_P``.
- :data:`ALIASES` gives the names people expect from PX4/ArduPilot, used only where
  the unit and meaning are the same (``MIS_TAKEOFF_ALT`` m, ``MPC_LAND_SPEED`` m/s,
  ``COM_DISARM_LAND`` s, ``COM_RC_LOSS_T`` s, ``SYSID_THISMAV``), and short names where
  the rule gives more than 16 characters. A field's ``metadata["px4"]`` names it too.
- ArduCopter aliases: a second name of the same value where ArduCopter has a
  parameter of the same meaning, in ArduCopter's unit or codes (:data:`ARDUPILOT_ALIASES`,
  or a field's ``metadata["ardupilot"]`` with the unit from :data:`ARDUPILOT_UNITS`):
  ``RTL_ALT`` [cm] = ``RTL_RETURN_ALT`` [m] * 100, ``ANGLE_MAX`` [cdeg],
  ``RTL_LOIT_TIME`` [ms], ``LAND_SPEED`` [cm/s]; ``FS_THR_ENABLE`` 0/1/3 =
  ``NAV_RCL_ACT`` 0/2/3 (ArduCopter's actions that we lack are refused with their
  meaning; a value ArduCopter has no code for reads :data:`NO_EQUIVALENT`, -1);
  ``DISARM_DELAY`` 0 = never. The alias is listed and indexed like any parameter,
  setting either name changes the one value (:meth:`ParamTable.linked` names all of
  them, so a link can announce each), and the alias's range is its target's, scaled.
  Files hold one line per value (the aliases are not saved, but are read).

Types: float fields are REAL32; int, bool, enum (FlightMode, LinkLossAction, ``angle_unit``,
``altitude_output``) and mode-set fields are INT32 (a mode set is a bit mask with bit
``n`` for the mode numbered ``n``). Infinite values (``inf`` = no limit / never) are
allowed where the dataclass allows them; the ground-station link sends them as the
largest finite float32 and reads that back as infinity (`firmware_py.gcs_services`).

Values are SI in the dataclass's unit (radians, not degrees). Bounds come from
``metadata["min"/"max"]`` where given, else from :data:`BOUNDS` and the unit; every
change is also validated by the dataclass itself (``__post_init__``), so cross-field
rules (``OUT_MIN < OUT_MAX``, default takeoff altitude within its range) hold.

Pure module: no pymavlink, no I/O except :meth:`ParamTable.save`/:meth:`ParamTable.load`.
"""

from __future__ import annotations

import dataclasses
import inspect
import math
import numbers
import re
import typing
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from enum import IntEnum
from pathlib import Path
from typing import Any

from quadbase.units import param as _param

from .autotune import AutotuneParams
from .commander import CommanderParams, FlightMode
from .control import Controller, GainSet
from .estimation import AttitudeFilter, AttitudeFilterParams
from .failure_detector import FailureDetectorParams
from .geofence import GeofenceParams
from .laws import LawKind
from .laws.motor_out import MotorOutParams
from .laws.registry import LAW_PARAMS
from .laws.selector import LawParams
from .loop import LoopParams
from .navigator import NavigatorParams
from .online_estimation import OnlineEstimationParams
from .pid import PidParams
from .position_control import PositionControlParams, position_params_for
from .sysid import SysIdParams
from .trajectory import LoiterParams

__all__ = [
    "ALIASES",
    "ARDUPILOT_ALIASES",
    "ARDUPILOT_NOT_ALIASED",
    "ARDUPILOT_UNITS",
    "BOUNDS",
    "GENERATION_NOTES",
    "PID_MEMBERS",
    "WORD_ABBREVIATIONS",
    "NO_EQUIVALENT",
    "PART_PATHS",
    "UNIT_SCALES",
    "ArduAlias",
    "LinkParams",
    "ParamSpec",
    "ParamTable",
    "ParamType",
    "UnknownParameterError",
    "specs",
]

NAME_MAX_LEN = 16


class ParamType(IntEnum):
    """MAVLink ``MAV_PARAM_TYPE`` values."""

    UINT8 = 1
    INT8 = 2
    UINT16 = 3
    INT16 = 4
    UINT32 = 5
    INT32 = 6
    UINT64 = 7
    INT64 = 8
    REAL32 = 9
    REAL64 = 10


class UnknownParameterError(KeyError, ValueError):
    """A parameter name or index that is not in the table."""

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0]) if self.args else "unknown parameter"


@dataclass(frozen=True)
class LinkParams:
    """Parameters of the ground-station link (wall-time timeouts, identity).

    Parameters
    ----------
    sysid_thismav : int
        MAVLink system id of the vehicle, 1..255; takes effect at the next start.
    rc_timeout_s : float
        Stick input (MANUAL_CONTROL, RC_CHANNELS_OVERRIDE) counts as lost after this
        long without a message, wall time [s], > 0.
    gcs_timeout_s : float
        A ground station counts as lost after this long without its heartbeat, wall
        time [s], > 0.
    guided_timeout_s : float
        A tilt set by SET_ATTITUDE_TARGET is levelled (roll and pitch 0, heading and
        altitude kept) after this long without a new attitude target, wall time [s],
        > 0 (ArduCopter's GUID_TIMEOUT).
    failure_injection_enabled : bool
        MAV_CMD_INJECT_FAILURE from a ground station is carried out (PX4's
        SYS_FAILURE_EN; default off: refused with DENIED).
    """

    sysid_thismav: int = _param(1, "-", "MAVLink system id (takes effect at next start)")
    rc_timeout_s: float = _param(0.5, "s", "stick input lost after this long, wall time")
    gcs_timeout_s: float = _param(5.0, "s", "GCS heartbeat lost after this long, wall time")
    guided_timeout_s: float = _param(3.0, "s",
                                     "attitude target levelled after this long, wall time")
    failure_injection_enabled: bool = _param(False, "-",
                                             "MAV_CMD_INJECT_FAILURE allowed (PX4 SYS_FAILURE_EN)")

    def __post_init__(self) -> None:
        s = self.sysid_thismav
        if isinstance(s, bool) or not isinstance(s, numbers.Integral) or not 1 <= s <= 255:
            raise ValueError(f"sysid_thismav: must be an int in 1..255, got {s!r}")
        for name in ("rc_timeout_s", "gcs_timeout_s", "guided_timeout_s"):
            v = getattr(self, name)
            if not (isinstance(v, numbers.Real) and math.isfinite(v) and v > 0):
                raise ValueError(f"{name}: must be finite and > 0, got {v!r}")


# --------------------------------------------------------------------------- naming
WORD_ABBREVIATIONS: dict[str, str] = {
    "altitude": "ALT", "takeoff": "TKO", "throttle": "THR", "thrust": "THR",
    "arming": "ARM", "landed": "LND", "lands": "LAND", "descent": "DESC",
    "tolerance": "TOL", "default": "DEF", "height": "HGT", "battery": "BAT",
    "ratio": "RAT", "time": "T", "innovation": "INN", "converge": "CNV",
    "correction": "COR", "learn": "LRN", "delay": "DLY", "gravity": "GRAV",
    "accel": "ACC", "gyro": "GYR", "angle": "ANG", "output": "OUT",
    "declination": "DECL", "reset": "RST", "velocity": "VEL", "buffer": "BUF",
    "commander": "CMDR", "every": "EVERY",
}
"""Word -> abbreviation used when deriving names from field names."""

_PHRASES = {("climb", "rate"): "CLIMB", ("descent", "rate"): "DESC", ("yaw", "rate"): "YAWRATE",
            ("specific", "force"): "SF"}
_UNIT_SUFFIXES = ("_rad_s", "_m_s2", "_1_s2", "_m_s", "_1_s", "_rad", "_norm", "_hz", "_m", "_s",
                  "_g")
_SUFFIX_UNITS = {"_rad_s": "rad/s", "_m_s2": "m/s^2", "_1_s2": "1/s^2", "_m_s": "m/s",
                 "_1_s": "1/s",
                 "_rad": "rad", "_norm": "0..1", "_hz": "Hz", "_m": "m", "_s": "s", "_g": "g"}

PID_MEMBERS: dict[str, str] = {
    "kp": "P", "ki": "I", "kd": "D", "d_cutoff_hz": "D_LPF", "integral_limit": "IMAX",
    "output_min": "OUT_MIN", "output_max": "OUT_MAX", "ff_gain": "FF", "wrap_angle": "WRAP",
}
"""``PidParams`` field -> name suffix of the group's parameter."""

ALIASES: dict[str, dict[str, str]] = {
    "commander": {
        "takeoff_altitude_default_m": "MIS_TAKEOFF_ALT",  # PX4, m above home
        "land_descent_rate_m_s": "MPC_LAND_SPEED",  # PX4, m/s
        "land_disarm_delay_s": "COM_DISARM_LAND",  # PX4, s
        "ground_idle_disarm_delay_s": "COM_DISARM_PRFLT",  # PX4, s
        "landed_climb_rate_max_m_s": "COM_LND_VZ_MAX",  # rule gives 17 chars
        "rc_loss_exempt_modes": "COM_RCL_EXEMPT",  # not PX4's COM_RCL_EXCEPT: other bits
        "rc_loss_action": "NAV_RCL_ACT",  # PX4: 0 warn, 1 hold, 2 return, 3 land
        "gcs_loss_action": "NAV_DLL_ACT",  # PX4: 0 warn, 1 hold, 2 return, 3 land
        "failsafe_hold_s": "COM_FAIL_ACT_T",  # PX4, s: hold before the failsafe lands
        "failure_action": "FD_FAIL_ACT",  # 0 off, 1 warn, 2 descend, 3 terminate
        "failure_descent_rate_m_s": "FD_DESC_SPEED",  # m/s
        "impact_disarms": "FD_IMP_DISARM",
    },
    "detector": {
        # PX4 has FD_FAIL_R and FD_FAIL_P in degrees; the detector has one limit for
        # roll and pitch, in radians, and one time (PX4's FD_FAIL_R_TTRI/P_TTRI)
        "max_tilt_rad": "FD_FAIL_RP",
        "tilt_time_s": "FD_FAIL_RP_TTRI",
        "max_attitude_error_rad": "FD_ATT_ERR",
        "attitude_error_time_s": "FD_ATT_ERR_T",
        "max_yaw_rate_rad_s": "FD_YAWRATE",
        "yaw_rate_time_s": "FD_YAWRATE_T",
        "motor_saturated_command": "FD_MOT_SAT",
        "motor_sag_rad": "FD_MOT_SAG",
        "motor_time_s": "FD_MOT_T",
        "impact_accel_m_s2": "FD_IMP_ACC",
        "near_ground_m": "FD_IMP_HGT",
        "impact_descent_rate_m_s": "FD_IMP_DESC",
        "impact_thrust_margin_m_s2": "FD_IMP_MARGIN",
    },
    "attitude": {
        "mag_declination_rad": "ATT_DECL_RAD",  # not PX4's ATT_MAG_DECL, which is in deg
        "init_gain_scale": "ATT_INIT_SCALE",  # rule gives 19 chars
        "gps_tilt_gain_1_s2": "ATT_GPS_TILT_K",  # rule gives 17 chars
    },
    "navigator": {
        "rtl_altitude_m": "RTL_RETURN_ALT",  # PX4, m above home
        "rtl_loiter_time_s": "RTL_LAND_DELAY",  # PX4, s above home before landing
        "wp_radius_m": "NAV_ACC_RAD",  # PX4, m: default acceptance radius
        "wp_vertical_tolerance_m": "NAV_MC_ALT_RAD",  # PX4, m: altitude acceptance
    },
    "position": {
        "xy_vel_d_cutoff_hz": "MPC_VELD_LP",  # PX4, Hz: low-pass of the velocity derivative
        "xy_vel_i_limit_m_s2": "MPC_XY_VEL_IMAX",  # rule gives 19 chars
        "tilt_feedback": "MPC_TILT_FB",  # rule gives 17 chars
    },
    "loiter": {
        "accel_max_m_s2": "MPC_ACC_MANUAL",  # PX4's MPC_ACC_HOR_MAX is the position block's
        "deadzone": "MPC_HOLD_DZ",  # PX4, 0..1: stick deflection read as centred
        "hold_speed_m_s": "MPC_HOLD_MAX_XY",  # PX4, m/s: below it the position is held
    },
    "sysid": {  # ArduCopter's SID_* names, with the unit kept (SID_T_REC is an alias)
        "f_start_hz": "SID_F_START_HZ",
        "f_stop_hz": "SID_F_STOP_HZ",
        "t_rec_s": "SID_T_REC_S",
        "doublet_angle_rad": "SID_DBL_ANG",
        "t_doublet_s": "SID_T_DBL",
        "max_angle_rad": "SID_MAX_ANG",
        "alt_band_m": "SID_ALT_BAND",
    },
    "online": {
        "hover_learn": "MOT_HOVER_LEARN",  # ArduCopter: 0 off, 1 learn, 2 learn and save
        "hover_thrust_norm": "MOT_THST_HOVER",  # ArduCopter, 0..1 in [0.125, 0.6875]
        "use_hover_estimate": "MPC_USE_HTE",  # PX4 (default 1 there, 0 here)
        "ht_noise_1_s": "HTE_HT_NOISE",  # PX4, normalized thrust/s
        "acc_gate": "HTE_ACC_GATE",  # PX4, standard deviations
        "ht_err_init": "HTE_HT_ERR_INIT",  # PX4, normalized thrust
        "vxy_thr_m_s": "HTE_VXY_THR",  # PX4, m/s
        "vz_thr_m_s": "HTE_VZ_THR",  # PX4, m/s
    },
    "link": {
        "sysid_thismav": "SYSID_THISMAV",  # ArduPilot
        "rc_timeout_s": "COM_RC_LOSS_T",  # PX4, s
        "gcs_timeout_s": "COM_DL_LOSS_T",  # PX4, s
        "guided_timeout_s": "GUID_TIMEOUT",  # ArduCopter, s
        "failure_injection_enabled": "SYS_FAILURE_EN",  # PX4: MAV_CMD_INJECT_FAILURE
    },
}
"""Per block: field name -> parameter name, overriding the rule."""

@dataclass(frozen=True)
class ArduAlias:
    """An ArduCopter name for a field's value (see :data:`ARDUPILOT_ALIASES`).

    Attributes
    ----------
    name : str
        ArduCopter's parameter name.
    unit : str
        ArduCopter's unit ("cm", "cm/s", "cdeg", "ms", "s", "" for a code); the scale
        from the field's unit comes from :data:`UNIT_SCALES`.
    codes : tuple of (float, float)
        (ArduCopter value, our wire value) pairs taken as they are (enum codes, or a
        special value such as 0 = never).
    refused : tuple of (int, str)
        ArduCopter codes that have no equivalent here, with their meaning there: a set
        is refused with a text that says so.
    min : float, optional
        Lowest value accepted, in ArduCopter's unit, where it is tighter than ours
        (e.g. ``PILOT_SPEED_DN`` 0 means "as PILOT_SPEED_UP" in ArduCopter, which is
        not our meaning of 0).
    """

    name: str
    unit: str
    codes: tuple[tuple[float, float], ...] = ()
    refused: tuple[tuple[int, str], ...] = ()
    min: float | None = None


_ARDU_REFUSED_LINK_LOSS = ((2, "continue the mission in AUTO"), (4, "SmartRTL or RTL"),
                           (5, "SmartRTL or LAND"), (6, "DO_LAND_START or RTL"),
                           (7, "brake or LAND"))
ARDUPILOT_ALIASES: dict[str, dict[str, ArduAlias]] = {
    "commander": {
        "land_descent_rate_m_s": ArduAlias("LAND_SPEED", "cm/s"),
        # landed with idle thrust (any mode) for this long: disarm; 0 = never
        "ground_idle_disarm_delay_s": ArduAlias("DISARM_DELAY", "s", codes=((0, math.inf),),
                                                min=0.01),
        # RC loss: 0 disabled, 1 RTL, 3 LAND (LinkLossAction WARN 0, RTL 2, LAND 3)
        "rc_loss_action": ArduAlias("FS_THR_ENABLE", "", codes=((0, 0), (1, 2), (3, 3)),
                                    refused=_ARDU_REFUSED_LINK_LOSS),
        # GCS loss: 0 disabled, 1 RTL, 5 LAND
        "gcs_loss_action": ArduAlias(
            "FS_GCS_ENABLE", "", codes=((0, 0), (1, 2), (5, 3)),
            refused=((2, "continue the mission in AUTO"), (3, "SmartRTL or RTL"),
                     (4, "SmartRTL or LAND"), (6, "DO_LAND_START or RTL"),
                     (7, "brake or LAND"))),
        # low battery: 0 warning only, 1 LAND
        "battery_low_lands": ArduAlias(
            "BATT_FS_LOW_ACT", "", codes=((0, 0), (1, 1)),
            refused=((2, "RTL"), (3, "SmartRTL or RTL"), (4, "SmartRTL or LAND"),
                     (5, "terminate"), (6, "DO_LAND_START or RTL"), (7, "brake or LAND"))),
    },
    "loop": {
        # (ANGLE_MAX, "in all flight modes", is the position block's MPC_TILTMAX_AIR)
        "max_yaw_rate_rad_s": ArduAlias("PILOT_Y_RATE", "deg/s"),
        "max_climb_rate_m_s": ArduAlias("PILOT_SPEED_UP", "cm/s"),
        "max_descent_rate_m_s": ArduAlias("PILOT_SPEED_DN", "cm/s", min=1.0),
    },
    "link": {
        "rc_timeout_s": ArduAlias("RC_FS_TIMEOUT", "s"),
        "gcs_timeout_s": ArduAlias("FS_GCS_TIMEOUT", "s"),
    },
}
"""Per block: field name -> its ArduCopter name, where ArduCopter has a parameter of the
same meaning (units may differ: the alias shows the value in ArduCopter's unit). A
field whose metadata has ``"ardupilot": NAME`` gets the alias NAME with the unit in
:data:`ARDUPILOT_UNITS`; an entry here overrides it."""

ARDUPILOT_NOT_ALIASED: dict[str, dict[str, str]] = {
    "position": {
        "z_vel_max_up_m_s": "PILOT_SPEED_UP is the full-stick climb rate, MPC_MAX_CLIMB",
        "z_vel_max_dn_m_s": "PILOT_SPEED_DN is the full-stick descent rate, MPC_MAX_DESC",
        "acc_up_max_m_s2": "WPNAV_ACCEL_Z limits both directions; this is the upward limit",
    },
}
"""Per block: fields whose ``metadata["ardupilot"]`` is not made an alias, and why (the
name belongs to another field's value, or its meaning or unit is not ArduCopter's)."""

ARDUPILOT_UNITS: dict[str, str] = {
    "RTL_ALT": "cm", "RTL_SPEED": "cm/s", "RTL_LOIT_TIME": "ms", "RTL_ALT_FINAL": "cm",
    "RTL_CLIMB_MIN": "cm", "WPNAV_SPEED": "cm/s", "WPNAV_RADIUS": "cm",
    "WPNAV_ACCEL": "cm/s/s", "WPNAV_ACCEL_Z": "cm/s/s", "WPNAV_SPEED_UP": "cm/s",
    "WPNAV_SPEED_DN": "cm/s", "WPNAV_JERK": "m/s/s/s", "LOIT_SPEED": "cm/s",
    "LOIT_ACC_MAX": "cm/s/s", "LOIT_BRK_ACCEL": "cm/s/s", "LOIT_BRK_JERK": "cm/s/s/s",
    "LOIT_BRK_DELAY": "s", "LOIT_ANG_MAX": "deg", "ANGLE_MAX": "cdeg",
    "PILOT_SPEED_UP": "cm/s", "PILOT_SPEED_DN": "cm/s", "PILOT_ACCEL_Z": "cm/s/s",
    "PILOT_Y_RATE": "deg/s", "LAND_SPEED": "cm/s", "LAND_SPEED_HIGH": "cm/s",
    "FENCE_ALT_MAX": "m", "FENCE_ALT_MIN": "m", "FENCE_RADIUS": "m", "FENCE_MARGIN": "m",
    "GUID_TIMEOUT": "s", "DISARM_DELAY": "s", "FS_GCS_TIMEOUT": "s", "RC_FS_TIMEOUT": "s",
    "PSC_POSXY_P": "", "PSC_POSZ_P": "", "PSC_VELXY_P": "", "PSC_VELXY_I": "",
    "PSC_VELXY_D": "", "PSC_VELZ_P": "", "PSC_VELZ_I": "",
    "SID_T_REC": "s",
}
"""ArduCopter's unit of the parameters that dataclass metadata may name (from its
parameter documentation); "" = dimensionless or a code, taken as it is."""

UNIT_SCALES: dict[tuple[str, str], float] = {
    ("m", "cm"): 100.0, ("m/s", "cm/s"): 100.0, ("m/s^2", "cm/s/s"): 100.0,
    ("m/s2", "cm/s/s"): 100.0, ("m/s^3", "cm/s/s/s"): 100.0, ("m/s^3", "m/s/s/s"): 1.0,
    ("s", "ms"): 1000.0, ("rad", "cdeg"): 18000.0 / math.pi, ("rad", "deg"): 180.0 / math.pi,
    ("rad/s", "deg/s"): 180.0 / math.pi, ("rad/s", "cdeg/s"): 18000.0 / math.pi,
    ("m/s^2", "m/s/s"): 1.0, ("m/s2", "m/s/s"): 1.0, ("deg", "cdeg"): 100.0,
    ("deg/s", "cdeg/s"): 100.0, ("m/s^2", "cm/s^2"): 100.0, ("m/s^3", "cm/s^3"): 100.0,
}
"""(our unit, ArduCopter's unit) -> factor; the same unit on both sides is 1."""

NO_EQUIVALENT = -1
"""What an ArduCopter alias reads while the value has no ArduCopter code (e.g.
``FS_THR_ENABLE`` while ``NAV_RCL_ACT`` is 1, hold, which ArduCopter does not have)."""


_STR_CHOICES = {"angle_unit": ("rad", "deg"), "altitude_output": ("accel", "force")}
_SKIPPED = {"name",  # GainSet.name: a label, not a tunable
            # PositionControlParams' landing speed: the commander's MPC_LAND_SPEED
            # (LAND_SPEED) is the descent rate LAND flies
            "land_speed_m_s",
            # the vehicle a gain set's forces and torques were tuned for: part of the set
            "reference_mass_kg", "reference_inertia_kg_m2"}
_DISARMED_ONLY = {"gains": {"cascade", "angle_unit", "altitude_output"}, "attitude": None}
"""Fields that change structure or filter state: only while disarmed (None: all)."""

_INF = math.inf
BOUNDS: dict[str, tuple[float, float]] = {
    # PidParams members
    "kp": (0.0, 1000.0), "ki": (0.0, 1000.0), "kd": (0.0, 1000.0), "ff_gain": (-1000.0, 1000.0),
    "d_cutoff_hz": (0.0, 1000.0), "integral_limit": (0.0, _INF),
    "output_min": (-_INF, _INF), "output_max": (-_INF, _INF),
    # GainSet
    "altitude_p_1_s": (0.0, 100.0), "angle_p_1_s": (0.0, 100.0), "max_rate_rad_s": (0.0, 30.0),
    # CommanderParams
    "max_arming_tilt_rad": (0.0, math.pi / 2), "arm_throttle_max_norm": (0.0, 1.0),
    "hover_thrust_norm": (0.0, 1.0), "landed_thrust_ratio": (0.0, 2.0),
    "landed_max_height_m": (0.0, _INF), "land_disarm_delay_s": (0.0, _INF),
    "ground_idle_disarm_delay_s": (0.0, _INF), "takeoff_altitude_max_m": (0.0, 10000.0),
    "takeoff_altitude_min_m": (0.0, 10000.0), "takeoff_altitude_default_m": (0.0, 10000.0),
    "failsafe_hold_s": (0.0, 600.0), "imu_fail_time_s": (0.01, 60.0),
    "failure_descent_rate_m_s": (0.1, 10.0),
    "baro_fail_time_s": (0.01, 600.0), "mag_fail_time_s": (0.01, 600.0),
    # LoopParams (no __post_init__: the bounds are its only guard)
    "max_tilt_rad": (0.01, math.radians(80.0)), "max_yaw_rate_rad_s": (0.0, 20.0),
    "throttle_deadband": (0.0, 0.45), "takeoff_speed_m_s": (0.05, 20.0),
    # AttitudeFilterParams
    "mag_declination_rad": (-math.pi, math.pi), "init_gain_scale": (1.0, 100.0),
    "gravity_m_s2": (9.0, 10.5), "accel_gate_min_g": (0.0, 10.0),
    "accel_gate_max_g": (0.0, 10.0), "velocity_buffer_len": (2, 100_000),
    # LinkParams
    "sysid_thismav": (1, 255), "rc_timeout_s": (0.05, 60.0), "gcs_timeout_s": (0.5, 600.0),
    "guided_timeout_s": (0.1, 600.0),
    # PositionControlParams
    "tilt_max_air_deg": (1.0, 89.0),
}
"""Field name -> (min, max) where neither metadata nor the unit gives a sensible range."""

_UNIT_BOUNDS = {
    "rad": (0.0, math.pi), "rad/s": (0.0, 100.0), "m/s": (0.0, 50.0), "m/s^2": (0.0, 100.0),
    "m": (0.0, 1000.0), "s": (0.0, 3600.0), "Hz": (0.0, 1000.0), "1/s": (0.0, 1000.0),
    "g": (0.0, 10.0), "0..1": (0.0, 1.0), "1/s^2": (0.0, 1000.0), "deg": (0.0, 360.0),
    "m/s^3": (0.0, 1000.0),
}
_AXES = ("ROLL", "PITCH", "YAW")


def _strip_unit(field_name: str) -> tuple[str, str]:
    for suffix in _UNIT_SUFFIXES:
        if field_name.endswith(suffix) and len(field_name) > len(suffix):
            return field_name[: -len(suffix)], _SUFFIX_UNITS[suffix]
    return field_name, ""


def _derive(field_name: str) -> str:
    """Upper-case abbreviated name of a field, without prefix (see module docstring)."""
    words = _strip_unit(field_name)[0].split("_")
    out: list[str] = []
    i = 0
    while i < len(words):
        pair = tuple(words[i:i + 2])
        if pair in _PHRASES:
            out.append(_PHRASES[pair])
            i += 2
            continue
        out.append(WORD_ABBREVIATIONS.get(words[i], words[i].upper()))
        i += 1
    return "_".join(out)


# --------------------------------------------------------------------------- specs
@dataclass(frozen=True)
class ParamSpec:
    """What one parameter is (independent of its current value).

    Attributes
    ----------
    name : str
        MAVLink name, <= 16 characters.
    block : str
        Which parameter block it belongs to ("gains", "commander", ...).
    path : tuple
        Field names (and a tuple index) from the block's dataclass to the value.
    ptype : ParamType
        REAL32 or INT32.
    kind : str
        "float", "int", "bool", "enum" or "modes" (a FlightMode bit mask).
    unit, doc : str
        Unit and description.
    min, max : float
        Accepted range (inclusive), in wire units.
    choices : tuple of (int, object)
        For "enum": wire code and field value.
    disarmed_only : bool
        May only change while disarmed.
    alias_of : str
        For an ArduCopter alias (:data:`ARDUPILOT_ALIASES`): the name of the parameter
        whose value it shows, in its own unit; "" for a parameter of its own.
    scale : float
        Alias only: alias wire value = ``scale`` * the target's wire value (100 for
        m -> cm, 1000 for s -> ms, 18000/pi for rad -> cdeg).
    codes : tuple of (float, float)
        Alias only: (alias value, target wire value) pairs read and set as such before
        any scaling (ArduCopter's enum codes; ``DISARM_DELAY`` 0 = never).
    refused : tuple of (int, str)
        Alias only: ArduCopter codes with no equivalent here, and what they mean there.
    """

    name: str
    block: str
    path: tuple[str | int, ...]
    ptype: ParamType
    kind: str
    unit: str
    doc: str
    min: float
    max: float
    choices: tuple[tuple[int, Any], ...] = ()
    disarmed_only: bool = False
    alias_of: str = ""
    scale: float = 1.0
    codes: tuple[tuple[float, float], ...] = ()
    refused: tuple[tuple[int, str], ...] = ()

    def encode(self, value: Any) -> float | int:
        """Field value -> wire number (float for REAL32, int for INT32)."""
        if self.kind == "float":
            return float(value)
        if self.kind == "enum":
            for code, choice in self.choices:
                if choice == value:
                    return code
            raise ValueError(f"{self.name}: value {value!r} has no code")
        if self.kind == "modes":
            return sum(1 << int(m) for m in set(value))
        return int(value)

    def decode(self, number: float | int) -> Any:
        """Wire number (already range-checked) -> field value."""
        if self.kind == "float":
            return float(number)
        n = int(number)
        if self.kind == "bool":
            return bool(n)
        if self.kind == "enum":
            return dict(self.choices)[n]
        if self.kind == "modes":
            return tuple(m for m in FlightMode if n >> int(m) & 1)
        return n


@dataclass(frozen=True)
class _Block:
    key: str
    cls: type
    prefix: str
    ardupilot_primary: bool = False
    """The fields' ``metadata["ardupilot"]`` names are their own names (the block is
    ArduCopter's, in its units and codes: the geofence's FENCE_*)."""


_BLOCKS = (
    _Block("gains", GainSet, "CTL"),
    _Block("commander", CommanderParams, "COM"),
    _Block("loop", LoopParams, "MPC"),
    _Block("attitude", AttitudeFilterParams, "ATT"),
    _Block("detector", FailureDetectorParams, "FD"),
    _Block("link", LinkParams, ""),
    _Block("navigator", NavigatorParams, "NAV"),
    _Block("position", PositionControlParams, "MPC"),
    _Block("loiter", LoiterParams, "MPC"),
    _Block("geofence", GeofenceParams, "FENCE", ardupilot_primary=True),
    _Block("law", LawParams, "CTRL"),
    _Block("motor_out", MotorOutParams, "MOUT"),
    _Block("autotune", AutotuneParams, "AUTOTUNE"),
    _Block("sysid", SysIdParams, "SID"),
    _Block("online", OnlineEstimationParams, "EST"),
    *(_Block(key, cls, prefix) for key, cls, prefix in LAW_PARAMS.values()),
)
_BLOCK_BY_KEY = {b.key: b for b in _BLOCKS}


def _docstring_fields(cls: type) -> dict[str, str]:
    """Per-field descriptions from a numpydoc Parameters/Attributes section."""
    lines = inspect.cleandoc((cls.__doc__ or "").replace("``", "")).splitlines()
    docs: dict[str, str] = {}
    current: list[str] = []
    names: list[str] = []
    entry = re.compile(r"^([A-Za-z_]\w*(?:\s*,\s*[A-Za-z_]\w*)*)\s*:\s*\S")
    for line in lines:
        m = entry.match(line)
        if m:
            names = [n.strip() for n in m.group(1).split(",")]
            current = []
            for n in names:
                docs[n] = ""
        elif line.startswith((" ", "\t")) and names:
            current.append(line.strip())
            for n in names:
                docs[n] = " ".join(current)
        else:
            names = []
    return docs


def _field_info(cls: type, f: dataclasses.Field) -> tuple[str, str]:
    """(unit, doc) of a field: metadata first, then name suffix and docstring."""
    unit = f.metadata.get("unit") or _strip_unit(f.name)[1]
    doc = f.metadata.get("doc") or _docstring_fields(cls).get(f.name, "")
    return unit, doc


def _bounds(f: dataclasses.Field, unit: str, kind: str) -> tuple[float, float]:
    if "min" in f.metadata or "max" in f.metadata:
        return f.metadata.get("min", -_INF), f.metadata.get("max", _INF)
    if f.name in BOUNDS:
        return BOUNDS[f.name]
    if kind == "bool":
        return 0, 1
    if kind == "int":
        return _UNIT_BOUNDS.get(unit, (0, 1_000_000))
    return _UNIT_BOUNDS.get(unit, (0.0, 1000.0))


def _kind_of(hint: Any, f: dataclasses.Field) -> tuple[str, tuple[tuple[int, Any], ...]] | None:
    if hint is bool:
        return "bool", ()
    if hint is int:
        return "int", ()
    if hint is float:
        return "float", ()
    if isinstance(hint, type) and issubclass(hint, IntEnum):  # FlightMode, LinkLossAction
        return "enum", tuple((int(m), m) for m in hint)
    if hint is str and f.name in _STR_CHOICES:
        return "enum", tuple(enumerate(_STR_CHOICES[f.name]))
    if typing.get_origin(hint) is tuple and typing.get_args(hint) == (FlightMode, ...):
        return "modes", ()
    return None


def _scalar_spec(block: _Block, name: str, path: tuple, f: dataclasses.Field,
                 kind: str, choices: tuple, unit: str, doc: str) -> ParamSpec:
    if kind == "enum":
        lo, hi = min(c for c, _ in choices), max(c for c, _ in choices)
        labels = ", ".join(f"{c} {getattr(v, 'name', v)}" for c, v in choices)
        doc = f"{doc} ({labels})" if doc else labels
    elif kind == "modes":
        lo, hi = 0, sum(1 << int(m) for m in FlightMode)
        doc = f"{doc} (bit n set = mode number n)"
    else:
        lo, hi = _bounds(f, unit, kind)
    only = _DISARMED_ONLY.get(block.key, set())
    ptype = ParamType.REAL32 if kind == "float" else ParamType.INT32
    return ParamSpec(name, block.key, path, ptype, kind, unit, doc, lo, hi, choices,
                     disarmed_only=only is None or f.name in only)


def _block_specs(block: _Block, notes: list[str]) -> list[ParamSpec]:
    hints = typing.get_type_hints(block.cls)
    aliases = ALIASES.get(block.key, {})
    out: list[ParamSpec] = []
    for f in dataclasses.fields(block.cls):
        if f.name in _SKIPPED:
            continue
        hint = hints[f.name]
        unit, doc = _field_info(block.cls, f)
        if hint is PidParams:
            out.extend(_pid_specs(block, f, doc))
        elif typing.get_args(hint) == (float, float, float) and block.key == "gains":
            lo, hi = _bounds(f, unit, "float")
            for axis, label in enumerate(_AXES):
                out.append(ParamSpec(f"{label}_{_derive(f.name)}", block.key, (f.name, axis),
                                     ParamType.REAL32, "float", unit,
                                     f"{label.lower()}: {doc}", lo, hi))
        else:
            kind = _kind_of(hint, f)
            if kind is None:  # a field type with no MAVLink form: leave it out, say so
                notes.append(f"{block.cls.__name__}.{f.name}: type {hint} left out")
                continue
            default_name = "_".join(p for p in (block.prefix, _derive(f.name)) if p)
            ardupilot = f.metadata.get("ardupilot") if block.ardupilot_primary else None
            name = aliases.get(f.name) or f.metadata.get("px4") or ardupilot or default_name
            spec = _scalar_spec(block, name, (f.name,), f, kind[0], kind[1], unit, doc)
            out.append(spec)
            alias = _ardu_alias_spec(block, f, spec, notes)
            if alias is not None:
                out.append(alias)
    return out


def _ardu_alias_spec(block: _Block, f: dataclasses.Field, target: ParamSpec,
                     notes: list[str]) -> ParamSpec | None:
    """The ArduCopter alias of a field (:data:`ARDUPILOT_ALIASES` or metadata), or None."""
    alias = ARDUPILOT_ALIASES.get(block.key, {}).get(f.name)
    where = f"{block.cls.__name__}.{f.name}"
    if alias is None:
        name = f.metadata.get("ardupilot") or ""
        if name in ("", "-", target.name) or f.name in ARDUPILOT_NOT_ALIASED.get(block.key, {}):
            return None
        if name not in ARDUPILOT_UNITS:
            notes.append(f"{where}: ArduCopter name {name} has no unit in ARDUPILOT_UNITS")
            return None
        if target.kind in ("enum", "bool", "modes"):
            notes.append(f"{where}: ArduCopter name {name} needs its codes in "
                         "ARDUPILOT_ALIASES")
            return None
        alias = ArduAlias(name, ARDUPILOT_UNITS[name])
    coded = target.kind in ("enum", "bool", "modes")
    if coded or not alias.unit or alias.unit == target.unit:
        scale = 1.0
    elif (target.unit, alias.unit) in UNIT_SCALES:
        scale = UNIT_SCALES[(target.unit, alias.unit)]
    else:
        notes.append(f"{where}: no scale from {target.unit!r} to {alias.name}'s "
                     f"{alias.unit!r} in UNIT_SCALES")
        return None
    if coded:
        values = [c for c, _ in alias.codes] + [c for c, _ in alias.refused]
        lo, hi = min(values), max(values)
        kind, ptype = "enum", ParamType.INT32
    else:
        lo, hi = target.min * scale, target.max * scale
        if alias.min is not None:
            lo = max(lo, alias.min)
        kind, ptype = target.kind, target.ptype
    spec = dataclasses.replace(
        target, name=alias.name, ptype=ptype, kind=kind, unit=alias.unit, min=lo, max=hi,
        choices=(), alias_of=target.name, scale=scale, codes=alias.codes,
        refused=alias.refused)
    doc = f"ArduCopter's name of {target.name} [{alias.unit or '-'}]: {target.doc}"
    if alias.codes:
        doc += (f"; ArduCopter codes {_code_labels(spec, target)}, {NO_EQUIVALENT}: none "
                "for the value")
    return dataclasses.replace(spec, doc=doc)


def _pid_specs(block: _Block, f: dataclasses.Field, group_doc: str) -> list[ParamSpec]:
    group = _derive(f.name)
    hints = typing.get_type_hints(PidParams)
    out = []
    for member in dataclasses.fields(PidParams):
        kind, _ = _kind_of(hints[member.name], member) or ("float", ())
        unit, doc = _field_info(PidParams, member)
        lo, hi = _bounds(member, unit, kind)
        ptype = ParamType.REAL32 if kind == "float" else ParamType.INT32
        suffix = PID_MEMBERS.get(member.name) or _derive(member.name)
        out.append(ParamSpec(f"{group}_{suffix}", block.key,
                             (f.name, member.name), ptype, kind, unit,
                             f"{f.name} PID: {doc}; {group_doc}".strip("; "), lo, hi))
    return out


def _fit(name: str) -> str:
    """Shorten a too-long derived name: drop inner vowels, then letters, from the right.

    Only a safety net for fields added later without an alias (the current fields all
    fit, see :data:`GENERATION_NOTES`); the result is deterministic.
    """
    parts = name.split("_")
    i = len(parts) - 1
    while len("_".join(parts)) > NAME_MAX_LEN and i > 0:
        word = parts[i]
        inner = [k for k in range(1, len(word)) if word[k] in "AEIOU"]
        if inner:
            parts[i] = word[:inner[-1]] + word[inner[-1] + 1:]
        elif len(word) > 1:
            parts[i] = word[:-1]
        else:
            i -= 1
    return "_".join(parts)[:NAME_MAX_LEN]


def _build_specs() -> tuple[tuple[ParamSpec, ...], tuple[str, ...]]:
    """All specs, sorted by name, and notes on anything the rules could not handle.

    Never raises for a field added later: a too-long name is shortened by :func:`_fit`,
    a clash gets a numeric suffix and an unsupported type is left out; each is noted
    in :data:`GENERATION_NOTES` (which the tests require to be empty).
    """
    notes: list[str] = []
    raw = [s for b in _BLOCKS for s in _block_specs(b, notes)]
    seen: set[str] = set()
    renamed: dict[str, str] = {}
    out = []
    for s in raw:
        name, where = s.name, f"{s.block}.{'.'.join(map(str, s.path))}"
        if len(name) > NAME_MAX_LEN:
            name = _fit(name)
            notes.append(f"{where}: name too long, shortened to {name}")
        if name in seen:
            base, k = name[:NAME_MAX_LEN - 3], 2
            while f"{base}_{k}" in seen:
                k += 1
            name = f"{base}_{k}"
            notes.append(f"{where}: name clash, renamed {name}")
        seen.add(name)
        if name != s.name and not s.alias_of:
            renamed[s.name] = name
        out.append(dataclasses.replace(s, name=name) if name != s.name else s)
    out = [dataclasses.replace(s, alias_of=renamed[s.alias_of]) if s.alias_of in renamed
           else s for s in out]
    return tuple(sorted(out, key=lambda s: s.name)), tuple(notes)




# --------------------------------------------------------------------------- table
def _fmt(v: float | int) -> str:
    """Short human form of a number: 1e9, 1000, 0.006, inf."""
    if isinstance(v, int):
        return str(v)
    if math.isinf(v):
        return "inf" if v > 0 else "-inf"
    text = f"{v:.6g}"
    if "e" in text:
        mant, exp = text.split("e")
        text = f"{mant}e{int(exp)}"
    return text


def _get_path(obj: Any, path: tuple) -> Any:
    for key in path:
        obj = obj[key] if isinstance(key, int) else getattr(obj, key)
    return obj


def _replace_path(obj: Any, path: tuple, value: Any) -> Any:
    """A copy of ``obj`` with the value at ``path`` replaced (dataclasses.replace)."""
    if not path:
        return value
    key = path[0]
    if isinstance(key, int):
        items = list(obj)
        items[key] = _replace_path(items[key], path[1:], value)
        return tuple(items)
    return dataclasses.replace(obj, **{key: _replace_path(getattr(obj, key), path[1:], value)})


class ParamTable:
    """Current parameter values over the parameter blocks of one flight controller.

    Parameters
    ----------
    blocks : mapping of str to dataclass instance
        Some of "gains" (GainSet), "commander" (CommanderParams), "loop" (LoopParams),
        "attitude" (AttitudeFilterParams), "link" (LinkParams). Only the parameters of
        the blocks given are in the table. Their values at construction are the
        defaults.

    Notes
    -----
    Names are sorted; a parameter's index is its position (stable for one table).
    :meth:`set` validates and stores; :meth:`apply_to` pushes the changed blocks into a
    flight controller.
    """

    def __init__(self, blocks: Mapping[str, Any]) -> None:
        for key, value in blocks.items():
            if key not in _BLOCK_BY_KEY:
                raise ValueError(f"blocks: unknown block {key!r}, use {sorted(_BLOCK_BY_KEY)}")
            if not isinstance(value, _BLOCK_BY_KEY[key].cls):
                raise ValueError(f"blocks[{key!r}]: expected {_BLOCK_BY_KEY[key].cls.__name__}, "
                                 f"got {type(value).__name__}")
        self._blocks: dict[str, Any] = dict(blocks)
        self._specs = tuple(s for s in _SPECS if s.block in self._blocks)
        self._by_name = {s.name: i for i, s in enumerate(self._specs)}
        self._defaults = {s.name: self.get(s.name) for s in self._specs}
        self._dirty: set[str] = set()
        self.refused: list[str] = []
        """Why the flight controller refused changes in the last :meth:`apply_to`
        (a control law that cannot be designed or switched to now): those blocks
        were put back to the values in force."""

    @classmethod
    def from_flight_controller(cls, fc: Any, link: LinkParams | None = None) -> ParamTable:
        """The table of a :class:`~firmware_py.loop.FlightController` (plus the link's)."""
        return cls({**_live_blocks(fc), "link": link if link is not None else LinkParams()})

    def refresh(self, fc: Any) -> None:
        """Take the flight controller's running values of every block not waiting for
        :meth:`apply_to`: what changed without a parameter set (a scenario's fence, a
        gain set switched in code) is what the table then reads. Defaults stay."""
        for key, value in _live_blocks(fc).items():
            if key in self._blocks and key not in self._dirty:
                self._blocks[key] = value

    def copy(self) -> ParamTable:
        other = ParamTable(self._blocks)
        other._defaults = dict(self._defaults)
        other._dirty = set(self._dirty)
        return other

    # Lookup ------------------------------------------------------------------------
    def __len__(self) -> int:
        return len(self._specs)

    def __contains__(self, name: object) -> bool:
        return name in self._by_name

    def __iter__(self) -> Iterator[str]:
        return iter(self.names())

    def names(self) -> tuple[str, ...]:
        """All names, in index order."""
        return tuple(s.name for s in self._specs)

    def index(self, name: str) -> int:
        """Index of ``name`` (0-based, as in PARAM_VALUE.param_index)."""
        try:
            return self._by_name[name]
        except (KeyError, TypeError):
            raise UnknownParameterError(f"unknown parameter {name!r}") from None

    def name_at(self, index: int) -> str:
        """Name of the parameter at ``index``."""
        if isinstance(index, bool) or not isinstance(index, int) or not (
                0 <= index < len(self._specs)):
            raise UnknownParameterError(f"no parameter at index {index!r} "
                                        f"(count {len(self._specs)})")
        return self._specs[index].name

    def spec(self, name: str) -> ParamSpec:
        return self._specs[self.index(name)]

    def get(self, name: str) -> float | int:
        """Current value (float for REAL32, int for INT32); an ArduCopter alias shows
        its target's value in ArduCopter's unit or code (:data:`NO_EQUIVALENT` where
        there is none)."""
        s = self.spec(name)
        if s.alias_of:
            return _alias_read(s, self.get(s.alias_of))
        return s.encode(_get_path(self._blocks[s.block], s.path))

    def linked(self, name: str) -> tuple[str, ...]:
        """Every name of the value ``name`` shows (itself first, then its target and
        the target's other aliases): what a change of ``name`` changes."""
        s = self.spec(name)
        target = s.alias_of or s.name
        others = [n.name for n in self._specs if n.alias_of == target or n.name == target]
        return (name, *[n for n in others if n != name])

    def is_alias(self, name: str) -> bool:
        """``name`` is an ArduCopter alias of another parameter of the table."""
        return bool(self.spec(name).alias_of)

    def default(self, name: str) -> float | int:
        """Value at construction."""
        self.index(name)
        return self._defaults[name]

    def block(self, key: str) -> Any:
        """Current dataclass instance of a block."""
        if key not in self._blocks:
            raise ValueError(f"key: no block {key!r} in this table")
        return self._blocks[key]

    def items(self) -> Iterator[tuple[str, float | int]]:
        for s in self._specs:
            yield s.name, self.get(s.name)

    # Change ------------------------------------------------------------------------
    def check(self, name: str, value: Any, *, armed: bool = False) -> tuple[str, Any]:
        """Validate a change: return ("", new block) or (reason, None); nothing stored."""
        if name not in self._by_name:
            return f"{name}: unknown parameter", None
        s = self.spec(name)
        if isinstance(value, str) or not isinstance(value, numbers.Real):
            return f"{name}: {value!r} is not a number", None
        v = float(value)
        if math.isnan(v):
            return f"{name}: NaN refused", None
        if s.alias_of:
            reason, target_value = _alias_write(s, v, self.spec(s.alias_of))
            if reason:
                return reason, None
            reason, new = self.check(s.alias_of, target_value, armed=armed)
            return (f"{name} ({reason})" if reason else ""), new
        if s.ptype is ParamType.INT32:
            if not v.is_integer():
                return f"{name}: {_fmt(v)} is not an integer", None
            v = int(v)
        if not s.min <= v <= s.max:
            return f"{name}: {_fmt(v)} out of range [{_fmt(s.min)}, {_fmt(s.max)}]", None
        reason = self._kind_reason(s, v)
        if reason:
            return reason, None
        if armed and s.disarmed_only and v != self.get(name):
            return f"{name}: can only be changed while disarmed", None
        try:
            new = _replace_path(self._blocks[s.block], s.path, s.decode(v))
        except (ValueError, TypeError) as exc:
            return f"{name}: {exc}", None
        return "", new

    @staticmethod
    def _kind_reason(s: ParamSpec, v: float | int) -> str:
        if s.kind == "enum" and v not in dict(s.choices):
            allowed = ", ".join(f"{c} ({getattr(x, 'name', x)})" for c, x in s.choices)
            return f"{s.name}: {v} is not one of {allowed}"
        if s.kind == "modes" and int(v) & ~sum(1 << int(m) for m in FlightMode):
            return f"{s.name}: {v} has bits of no flight mode"
        return ""

    def set(self, name: str, value: Any, *, armed: bool = False) -> tuple[bool, str]:
        """Validate and store a new value.

        Parameters
        ----------
        name : str
        value : real number
            Wire units (an integer for INT32 parameters; booleans 0/1; enum codes).
        armed : bool
            The vehicle is armed: parameters marked ``disarmed_only`` are refused.

        Returns
        -------
        (bool, str)
            (True, "") when stored, else (False, reason) such as
            "ALT_P: 1e9 out of range [0, 1000]"; the table is then unchanged.
        """
        reason, new = self.check(name, value, armed=armed)
        if reason:
            return False, reason
        s = self.spec(name)
        self._blocks[s.block] = new
        self._dirty.add(s.block)
        return True, ""

    # Flight controller -------------------------------------------------------------
    def apply_to(self, fc: Any) -> tuple[str, ...]:
        """Push the changed blocks into a flight controller; return their keys.

        Gains are replaced in the running controllers (integrators kept); a change of
        structure (``CTL_CASCADE``, ``CTL_ANG_UNIT``, ``CTL_ALT_OUT``) rebuilds the
        controller. The attitude filter is rebuilt from its current attitude and bias
        (it re-converges). The "link" block has no counterpart in the controller.
        """
        applied = []
        self.refused = []
        for key in sorted(self._dirty):
            pusher = _PUSHERS.get(key)
            if pusher is not None:
                try:
                    pusher(fc, self._blocks[key])
                except ValueError as exc:  # the part refused it: it keeps its value
                    self.refused.append(str(exc))
                    self._blocks[key] = _live_blocks(fc)[key]
                    continue
            applied.append(key)
        self._dirty.clear()
        return tuple(applied)

    # Files -------------------------------------------------------------------------
    def save(self, path: str | Path, sysid: int | None = None, compid: int = 1) -> None:
        """Write QGroundControl's .params text format (tab separated).

        Each line: ``sysid compid name value type`` with the MAV_PARAM_TYPE number;
        REAL32 values are written so that they read back exactly.
        """
        if sysid is None:
            sysid = int(self.get("SYSID_THISMAV")) if "SYSID_THISMAV" in self else 1
        lines = [f"# Onboard parameters for Vehicle {sysid}", "#",
                 "# Stack: quadsitl firmware_py", "#",
                 "# Vehicle-Id Component-Id Name Value Type"]
        for s in self._specs:
            if s.alias_of:  # one line per value: the alias is read back from its target
                continue
            value = self.get(s.name)
            text = repr(float(value)) if s.ptype is ParamType.REAL32 else str(int(value))
            lines.append(f"{sysid}\t{compid}\t{s.name}\t{text}\t{int(s.ptype)}")
        Path(path).write_text("\n".join(lines) + "\n", encoding="utf-8")

    def load(self, path: str | Path, *, ignore_unknown: bool = False,
             armed: bool = False) -> int:
        """Read a .params file (see :meth:`save`); all or nothing.

        Returns
        -------
        int
            Number of parameters set.

        Raises
        ------
        ValueError
            Naming the file and line: malformed line, unknown name (unless
            ``ignore_unknown``), or a value the parameter refuses. Nothing is changed.
        """
        trial = self.copy()
        count = 0
        text = Path(path).read_text(encoding="utf-8")
        for lineno, raw in enumerate(text.splitlines(), start=1):
            line = raw.strip()
            if not line or line.startswith("#"):
                continue
            where = f"{path}, line {lineno}"
            name, value = _parse_params_line(line, where)
            if name not in trial:
                if ignore_unknown:
                    continue
                raise ValueError(f"{where}: unknown parameter {name!r}")
            ok, reason = trial.set(name, value, armed=armed)
            if not ok:
                raise ValueError(f"{where}: {reason}")
            count += 1
        self._blocks = trial._blocks
        self._dirty |= trial._dirty
        return count


def _alias_read(s: ParamSpec, target_value: float | int) -> float | int:
    """An alias's wire value from its target's wire value."""
    for code, ours in s.codes:
        if target_value == ours:
            return int(code) if s.ptype is ParamType.INT32 else float(code)
    if s.kind == "enum":
        return NO_EQUIVALENT
    value = target_value * s.scale
    if s.codes and not s.min <= value <= s.max:  # e.g. DISARM_DELAY for our 0 s
        return NO_EQUIVALENT if s.ptype is ParamType.INT32 else float(NO_EQUIVALENT)
    return int(round(value)) if s.ptype is ParamType.INT32 else float(value)


def _code_labels(s: ParamSpec, target: ParamSpec) -> str:
    """"0 (WARN), 1 (RTL) or 3 (LAND)": an alias's accepted codes and what they mean."""
    names = dict(target.choices)
    labels = []
    for code, ours in s.codes:
        meaning = "never" if ours == _INF else getattr(names.get(int(ours)), "name", "")
        if target.kind == "bool":
            meaning = "on" if ours else "off"
        labels.append(f"{_fmt(code)} ({meaning})" if meaning else _fmt(code))
    return ", ".join(labels[:-1]) + f" or {labels[-1]}" if len(labels) > 1 else "".join(labels)


def _alias_write(s: ParamSpec, v: float, target: ParamSpec) -> tuple[str, float | int]:
    """(reason, target wire value) for an alias's value ``v``: its code, or ``v`` unscaled
    (a value the range admits is kept inside the target's range despite rounding)."""
    for code, ours in s.codes:
        if v == code:
            return "", ours
    accepted = _code_labels(s, target)
    for code, meaning in s.refused:
        if v == code:
            return (f"{s.name}: {code} ({meaning}) has no equivalent here; use "
                    f"{accepted}"), 0
    if s.kind == "enum":
        return f"{s.name}: {_fmt(v)} is not one of {accepted}", 0
    if s.ptype is ParamType.INT32 and not v.is_integer():
        return f"{s.name}: {_fmt(v)} is not an integer", 0
    if not s.min <= v <= s.max:
        extra = f" (or {accepted})" if s.codes else ""
        return (f"{s.name}: {_fmt(v)} out of range [{_fmt(s.min)}, {_fmt(s.max)}] "
                f"{s.unit}{extra}").rstrip(), 0
    value = min(max(v / s.scale, target.min), target.max)
    return "", int(round(value)) if target.ptype is ParamType.INT32 else value


def _parse_params_line(line: str, where: str) -> tuple[str, float]:
    parts = line.split()
    if len(parts) != 5:
        raise ValueError(f"{where}: expected 5 fields 'sysid compid name value type', "
                         f"got {len(parts)}")
    sysid, compid, name, value, ptype = parts
    try:
        int(sysid), int(compid)
        type_number = int(ptype)
    except ValueError:
        raise ValueError(f"{where}: sysid, compid and type must be integers") from None
    if type_number not in ParamType._value2member_map_:
        raise ValueError(f"{where}: unknown MAV_PARAM_TYPE {type_number}")
    try:
        number = float(value)
    except ValueError:
        raise ValueError(f"{where}: value {value!r} is not a number") from None
    return name, number


# --------------------------------------------------------------------------- pushing
def _live_blocks(fc: Any) -> dict[str, Any]:
    """Every block's running value in a flight controller (all but "link")."""
    return {
        "gains": fc.controller.gains,
        "commander": fc.commander.params,
        "loop": fc.params,
        "attitude": fc.estimator.params.attitude,
        "detector": fc.detector.params,
        "law": fc.laws.params,
        **{key: fc.laws.law_params.get(kind) or cls()
           for kind, (key, cls, _) in LAW_PARAMS.items()},
        **{key: _attr_params(fc, path, _BLOCK_BY_KEY[key].cls)
           for key, path in PART_PATHS.items() if key in _BLOCK_BY_KEY},
    }


def _attr_params(fc: Any, path: str, cls: type) -> Any:
    """The parameters at ``fc.<path>`` (dotted, e.g. "navigator.params") where the flight
    controller has that part, else the defaults of ``cls`` (the position block's: those
    of the flight controller's gain set; the table then holds them until the part
    exists)."""
    obj = fc
    for name in path.split("."):
        obj = getattr(obj, name, None)
    if isinstance(obj, cls):
        return obj
    if cls is PositionControlParams:
        return position_params_for(getattr(getattr(fc, "controller", None), "gains", ""))
    return cls()


def _push_to(path: str) -> Callable[[Any, Any], None]:
    """A pusher that sets ``fc.<path>`` (dotted; nothing while the part is absent)."""
    *parts, last = path.split(".")

    def push(fc: Any, new: Any) -> None:
        obj = fc
        for name in parts:
            obj = getattr(obj, name, None)
        if obj is not None:
            setattr(obj, last, new)
    return push


PART_PATHS: dict[str, str] = {
    "navigator": "navigator.params",  # Navigator.params: read at every step
    "position": "position_flight.params",  # to the position controller and go-to generator
    "loiter": "position_flight.loiter_params",  # to the stick shaper of LOITER/POSHOLD
    "geofence": "geofence.params",  # Geofence.params: read at every check
    "motor_out": "motor_out_params",  # read when a rotor is named dead
    "autotune": "autotune.params",  # the AUTOTUNE mode's (read every cycle)
    "sysid": "sysid.params",  # read when SYSTEMID is entered
    "online": "online.params",  # OnlineEstimator.params: read every cycle
}
"""Block -> where in the flight controller its running value lives (dotted attribute
path): read by :meth:`ParamTable.from_flight_controller`, set by
:meth:`ParamTable.apply_to` (a missing part: the table keeps the value)."""


def _push_gains(fc: Any, new: GainSet) -> None:
    """New gains into the running controllers, keeping their state."""
    ctl = fc.controller
    old = ctl.gains
    structural = (old.cascade, old.angle_unit, old.altitude_output) != (
        new.cascade, new.angle_unit, new.altitude_output)
    if structural:
        fc.controller = Controller(new, fc.vehicle)
        return
    ctl.retune(new)


def _push_commander(fc: Any, new: CommanderParams) -> None:
    # Commander has no params setter yet; its state must survive (it may be flying).
    fc.commander.params = new


def _push_loop(fc: Any, new: LoopParams) -> None:
    fc.params = new


def _push_attitude(fc: Any, new: AttitudeFilterParams) -> None:
    """Rebuild the attitude filter with the new tuning, seeded with the old state."""
    est = fc.estimator
    old = est.attitude_filter
    fresh = AttitudeFilter(new)
    if old.initialised:
        fresh.reset(old.q_wxyz, old.gyro_bias_frd_rad_s)
    est.attitude_filter = fresh
    est.params = dataclasses.replace(est.params, attitude=new)


def _push_detector(fc: Any, new: FailureDetectorParams) -> None:
    fc.detector.params = new  # read every cycle; its timers and detections are kept


def _flying(fc: Any) -> bool:
    """The controllers ran in the last cycle (in the air, or taking off)."""
    return getattr(fc, "setpoint", None) is not None


def _push_law(fc: Any, new: LawParams) -> None:
    """Select the law (refused: ValueError with the reason; the law in force stays)."""
    laws = fc.laws
    laws.params = LawParams(laws.kind, new.blend_s)
    reason = laws.select(new.law, flying=_flying(fc))
    if reason:
        raise ValueError(reason)


def _law_pusher(kind: LawKind) -> Callable[[Any, Any], None]:
    """New parameters of one law: redesigned (refused: ValueError, old ones stay)."""
    def push(fc: Any, new: Any) -> None:
        reason = fc.laws.redesign(kind, new, flying=_flying(fc))
        if reason:
            raise ValueError(reason)
    return push


# block key -> how its new value goes into a flight controller (fc, the block's dataclass)
_PUSHERS: dict[str, Callable[[Any, Any], None]] = {
    "gains": _push_gains, "commander": _push_commander, "loop": _push_loop,
    "attitude": _push_attitude, "detector": _push_detector, "law": _push_law,
    **{key: _law_pusher(kind) for kind, (key, _, _) in LAW_PARAMS.items()},
    **{key: _push_to(path) for key, path in PART_PATHS.items()},
}

_SPECS, GENERATION_NOTES = _build_specs()  # last: the naming rules above are all defined


def specs() -> tuple[ParamSpec, ...]:
    """Every parameter this module can generate, sorted by name."""
    return _SPECS
