"""Command numbers that more than one process uses (pure: no pymavlink needed).

Values from MAVLink's common.xml; :mod:`tests.unit.quadbase.test_mav_commands` checks
them against pymavlink's dialect.
"""

from __future__ import annotations

__all__ = ["FAULT_EXTENSION_CMD", "MAV_CMD_INJECT_FAILURE"]

MAV_CMD_INJECT_FAILURE = 420
"""common.xml's failure injection command (PX4's ``failure`` command)."""
FAULT_EXTENSION_CMD = 31010
"""MAV_CMD_USER_1 (31010), the first of common.xml's general user commands (31010-31014;
31000-31009, MAV_CMD_WAYPOINT_USER_* and MAV_CMD_SPATIAL_USER_*, are user commands of
the waypoint and spatial kinds, which ground stations treat as mission items): this
project's fault command for what MAV_CMD_INJECT_FAILURE cannot say. pymavlink names it
``MAV_CMD_USER_1``, so MAVProxy sends it as ``long USER_1 1 8 270 4`` (an 8 m/s gust
from the west, 4 s). param1 is the kind:

===  ==========  ==========================================================================
p1   fault       param2 .. param7
===  ==========  ==========================================================================
1    wind gust   amplitude_m_s, from_direction_deg, duration_s, down_m_s, shape (0 1-cos,
                 1 step), 0
2    clear       target (index in ``faults.CLEAR_TARGETS``: 0 all, ... 8 gust), motor index
                 + 1 (0: every motor, or not a motor), 0, 0, 0, 0
===  ==========  ==========================================================================

Values cross as float32, like every COMMAND_LONG parameter."""
