"""The base package below the plant, the flight controller and the ground station.

It imports nothing of the project: process options and parent watch, recording, the
MAVLink frame and command numbers, the HIL message records, geodesy, fault
specifications and their wire form, scenario files, metrics and plots, quaternion maths
and the dataclass unit-field helper. ``simulator``, ``firmware_py`` and ``gcs`` import
only this package and themselves; ``quadsitl`` (orchestration) may import anything.
"""
