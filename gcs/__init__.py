"""The ground station (``quad-gcs``).

pymavlink reads two settings when it is first imported, by whichever module of this
package comes first: MAVLink 2 on the wire, and the common dialect, the one this ground
station speaks (so that one dialect module is loaded, not pymavlink's default "all"
besides it). A value already in the environment wins.
"""

import os

os.environ.setdefault("MAVLINK20", "1")
os.environ.setdefault("MAVLINK_DIALECT", "common")
