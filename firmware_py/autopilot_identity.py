"""Who the flight controller says it is on the ground-station link, and what follows.

One :class:`AutopilotIdentity` per link: the HEARTBEAT's ``autopilot`` number, how flight
modes are numbered on the wire (in HEARTBEAT.custom_mode, DO_SET_MODE and SET_MODE), how
integer parameters travel in PARAM_VALUE's float field, and the mission list's
convention. Pure (no pymavlink): MAVLink's numbers are written out with their names.

============== ================= ===================== ============ ================
personality    HEARTBEAT         modes on the wire     INT32 params mission item 0
============== ================= ===================== ============ ================
``ardupilot``  ARDUPILOTMEGA (3) ArduCopter's numbers  C-cast       home
``px4``        PX4 (12)          PX4 main/sub modes    byte-packed  the first item
``generic``    GENERIC (0)       ArduCopter's (and PX4 byte-packed  the first item
                                 where unambiguous)
============== ================= ===================== ============ ================

PX4's encoding (PX4's ``px4_custom_mode.h``): custom_mode = main_mode << 16 |
sub_mode << 24; main modes MANUAL 1, ALTCTL 2, POSCTL 3, AUTO 4, ACRO 5, OFFBOARD 6,
STABILIZED 7; AUTO's sub-modes READY 1, TAKEOFF 2, LOITER 3, MISSION 4, RTL 5, LAND 6.
DO_SET_MODE carries the main mode in param2 and the sub-mode in param3. Our modes:

============ ===================== ==========================================
ours         PX4 (reported)        PX4 accepted
============ ===================== ==========================================
STABILIZE    STABILIZED            STABILIZED, MANUAL
ALT_HOLD     ALTCTL                ALTCTL
LOITER       POSCTL                POSCTL (sticks -> velocity, as PX4's)
POSHOLD      POSCTL                (POSCTL selects LOITER, which flies alike)
GUIDED       AUTO.LOITER (Hold),   AUTO.LOITER (hold here, DO_REPOSITION goes),
             or OFFBOARD when it   OFFBOARD (set-points from a companion or
             was asked for so      MAVSDK's Offboard plugin)
AUTO         AUTO.MISSION          AUTO.MISSION
RTL          AUTO.RTL              AUTO.RTL
LAND         AUTO.LAND             AUTO.LAND
TAKEOFF      AUTO.TAKEOFF          AUTO.TAKEOFF (to MIS_TAKEOFF_ALT)
============ ===================== ==========================================

ACRO, AUTO.READY and PX4's other sub-modes (FOLLOW_TARGET, PRECLAND, ...) have no
equivalent and are refused as unknown modes.
"""

from __future__ import annotations

from dataclasses import dataclass

from quadbase.px4_modes import px4_custom_mode, split_px4_custom_mode

from .commander import FlightMode

__all__ = [
    "ARDUCOPTER_WIRE_MODES",
    "MAV_AUTOPILOT_ARDUPILOTMEGA",
    "MAV_AUTOPILOT_GENERIC",
    "MAV_AUTOPILOT_PX4",
    "PERSONALITIES",
    "PX4_MODE_OF",
    "AutopilotIdentity",
    "px4_custom_mode",
]

MAV_AUTOPILOT_GENERIC = 0
MAV_AUTOPILOT_ARDUPILOTMEGA = 3
MAV_AUTOPILOT_PX4 = 12
PERSONALITIES = {"ardupilot": MAV_AUTOPILOT_ARDUPILOTMEGA, "px4": MAV_AUTOPILOT_PX4,
                 "generic": MAV_AUTOPILOT_GENERIC}
"""``--autopilot`` choice -> HEARTBEAT.autopilot."""

_MANUAL, _ALTCTL, _POSCTL, _AUTO, _OFFBOARD, _STABILIZED = 1, 2, 3, 4, 6, 7
_TAKEOFF, _LOITER, _MISSION, _RTL, _LAND = 2, 3, 4, 5, 6  # AUTO's sub-modes

PX4_MODE_OF: dict[FlightMode, tuple[int, int]] = {
    FlightMode.STABILIZE: (_STABILIZED, 0), FlightMode.ALT_HOLD: (_ALTCTL, 0),
    FlightMode.LOITER: (_POSCTL, 0), FlightMode.POSHOLD: (_POSCTL, 0),
    FlightMode.GUIDED: (_AUTO, _LOITER), FlightMode.AUTO: (_AUTO, _MISSION),
    FlightMode.RTL: (_AUTO, _RTL), FlightMode.LAND: (_AUTO, _LAND),
    FlightMode.TAKEOFF: (_AUTO, _TAKEOFF),
    FlightMode.AUTOTUNE: (_ALTCTL, 0),  # PX4 tunes inside altitude control
    FlightMode.SYSTEMID: (_ALTCTL, 0),
}
"""Our mode -> PX4's (main mode, sub-mode) as the heartbeat reports it (GUIDED: Hold,
unless OFFBOARD was asked for; SYSTEMID, which PX4 lacks, as the ALTCTL it holds)."""

_FROM_PX4: dict[tuple[int, int], FlightMode] = {
    (_MANUAL, 0): FlightMode.STABILIZE, (_STABILIZED, 0): FlightMode.STABILIZE,
    (_ALTCTL, 0): FlightMode.ALT_HOLD, (_POSCTL, 0): FlightMode.LOITER,
    (_OFFBOARD, 0): FlightMode.GUIDED, (_AUTO, _LOITER): FlightMode.GUIDED,
    (_AUTO, _MISSION): FlightMode.AUTO, (_AUTO, _RTL): FlightMode.RTL,
    (_AUTO, _LAND): FlightMode.LAND, (_AUTO, _TAKEOFF): FlightMode.TAKEOFF,
}
_GENERIC_PX4_MAIN = {_MANUAL: FlightMode.STABILIZE, _ALTCTL: FlightMode.ALT_HOLD,
                     _POSCTL: FlightMode.LOITER, _OFFBOARD: FlightMode.GUIDED,
                     _STABILIZED: FlightMode.STABILIZE}
"""GENERIC: PX4 main modes accepted besides ArduCopter's numbers (MAVSDK speaks PX4's
encoding to any autopilot that is not ArduPilot), as before there was a PX4 personality."""
ARDUCOPTER_WIRE_MODES: dict[int, FlightMode] = {
    m.custom_mode: m for m in FlightMode if m is not FlightMode.TAKEOFF}
"""ArduCopter's mode number -> our mode: what DO_SET_MODE takes with the ArduPilot
personality (TAKEOFF has no number of its own; the take-off is GUIDED's)."""


@dataclass
class AutopilotIdentity:
    """The personality of one ground-station link (see the module docstring).

    Parameters
    ----------
    autopilot : int
        HEARTBEAT.autopilot: :data:`MAV_AUTOPILOT_ARDUPILOTMEGA`, :data:`MAV_AUTOPILOT_PX4`
        or :data:`MAV_AUTOPILOT_GENERIC`.
    param_encoding : {"cast", "bytewise"}, optional
        How INT32 parameters travel in the float field; default: "cast" for ArduPilot,
        "bytewise" (what PX4 and the MAVLink standard do) otherwise.

    Attributes
    ----------
    offboard : bool
        PX4 only: GUIDED was last asked for as OFFBOARD, so it is reported as such (not
        as AUTO.LOITER) until the vehicle is seen in another mode.
    """

    autopilot: int = MAV_AUTOPILOT_ARDUPILOTMEGA
    param_encoding: str | None = None
    offboard: bool = False

    def __post_init__(self) -> None:
        if self.autopilot not in PERSONALITIES.values():
            raise ValueError(f"autopilot: one of {sorted(PERSONALITIES.values())} "
                             f"(ARDUPILOTMEGA, PX4, GENERIC), got {self.autopilot!r}")
        if self.param_encoding is None:
            self.param_encoding = "cast" if self.is_ardupilot else "bytewise"
        if self.param_encoding not in ("cast", "bytewise"):
            raise ValueError(f"param_encoding: 'cast' or 'bytewise', got "
                             f"{self.param_encoding!r}")

    @classmethod
    def named(cls, personality: str, param_encoding: str | None = None) -> AutopilotIdentity:
        """The identity of an ``--autopilot`` choice ("ardupilot", "px4", "generic")."""
        if personality not in PERSONALITIES:
            raise ValueError(f"personality: one of {sorted(PERSONALITIES)}, got "
                             f"{personality!r}")
        return cls(PERSONALITIES[personality], param_encoding)

    @property
    def is_ardupilot(self) -> bool:
        return self.autopilot == MAV_AUTOPILOT_ARDUPILOTMEGA

    @property
    def is_px4(self) -> bool:
        return self.autopilot == MAV_AUTOPILOT_PX4

    @property
    def mission_home_is_item_0(self) -> bool:
        """ArduPilot's convention: a mission list's item 0 is home and the mission
        starts at item 1; PX4 (and MAVSDK with any other autopilot) start at item 0."""
        return self.is_ardupilot

    def custom_mode(self, mode: FlightMode) -> int:
        """HEARTBEAT.custom_mode of ``mode`` in this personality's numbering."""
        if not self.is_px4:
            return mode.custom_mode
        if mode is FlightMode.GUIDED and self.offboard:
            return px4_custom_mode(_OFFBOARD)
        if mode is not FlightMode.TAKEOFF:
            self.offboard = False  # left GUIDED (a failsafe, a mode change): Hold next time
        return px4_custom_mode(*PX4_MODE_OF[mode])

    def split_custom_mode(self, custom_mode: int) -> tuple[int, int]:
        """SET_MODE's 32-bit custom_mode -> (mode number, sub-mode) as DO_SET_MODE
        carries them: PX4's main and sub-mode bytes, else (the number, 0)."""
        if self.is_px4:
            return split_px4_custom_mode(custom_mode)
        return custom_mode, 0

    def decode_mode(self, custom: int, sub: int) -> FlightMode | None:
        """The mode DO_SET_MODE's param2 (``custom``) and param3 (``sub``) ask for, or
        None (no such mode here). PX4: a main mode and AUTO's sub-mode; ArduPilot:
        ArduCopter's number; GENERIC: a PX4 number first where unambiguous (AUTO with
        a known sub-mode, MANUAL, ALTCTL, POSCTL, OFFBOARD, STABILIZED), then ArduCopter's.
        """
        if self.is_px4:
            return _FROM_PX4.get((custom, sub if custom == _AUTO else 0))
        if self.autopilot == MAV_AUTOPILOT_GENERIC:
            if custom == _AUTO and (_AUTO, sub) in _FROM_PX4:
                return _FROM_PX4[(_AUTO, sub)]
            if custom in _GENERIC_PX4_MAIN:
                return _GENERIC_PX4_MAIN[custom]
        return ARDUCOPTER_WIRE_MODES.get(custom)

    def mode_requested(self, custom: int, sub: int) -> None:
        """A mode change to (``custom``, ``sub``) was accepted: remember whether GUIDED
        was asked for as OFFBOARD (PX4), so the heartbeat names it as asked."""
        self.offboard = self.is_px4 and custom == _OFFBOARD
