"""Suite-wide settings: how the suite spreads over pytest-xdist workers.

``pytest`` runs the suite on ``-n auto`` workers, one test file per worker at a time
(``--dist loadfile``: a file's module-scoped stack and its matrix of flights stay in one
process), as ``pyproject.toml``'s ``addopts`` say. Two things keep the wall time short:

* ``auto`` is one worker more than the cores: most end-to-end tests wait on a real-time
  stack (a small part of a core each), so a third worker overlaps their waiting with
  the CPU-bound in-process flights.
* Files start longest first, alternating a CPU-bound file (in-process flights, lockstep
  stack runs: :data:`_COMPUTING`) with a file that mostly waits on the wall clock
  (real-time stacks: :data:`_WAITING`), so that the cores are busy from the start and
  the CPU-bound files do not all run together at the end, and no long file is left to
  run alone at the end. The files in neither list follow (the other stack tests, the
  other closed-loop flights), then the unit tests. ``--no-loadscope-reorder`` (in
  ``addopts``) keeps xdist from putting the files with the most tests first instead.

``pytest -n 0`` runs everything in one process, in the same order.
"""

from __future__ import annotations

import os

import pytest

_COMPUTING = (
    "tests/closed_loop/test_navigation_matrix.py", "tests/closed_loop/test_every_preset.py",
    "tests/closed_loop/test_identification_sysid.py",
    "tests/closed_loop/test_identification_flights.py",
    "tests/sitl/test_every_preset_stack.py", "tests/sitl/test_navigation_stack.py",
    "tests/closed_loop/test_autotune_offline.py", "tests/sitl/test_fly_stack.py",
    "tests/closed_loop/test_position_control_flight.py",
    "tests/closed_loop/test_identify_flight.py", "tests/closed_loop/test_closed_loop.py",
    "tests/closed_loop/test_aero_flights.py", "tests/closed_loop/test_lqr_flights.py",
    "tests/closed_loop/test_mpc_flights.py", "tests/closed_loop/test_smc_flights.py",
    "tests/closed_loop/test_fault_flights.py", "tests/closed_loop/test_autotune_mode.py",
    "tests/closed_loop/test_online_estimation_flights.py",
)
"""CPU-bound files, the longest first (measured: 0.3-4 minutes of a core each)."""
_WAITING = (
    "tests/sitl/test_nothing_lost.py", "tests/sitl/test_gcs_sticks_fly.py",
    "tests/sitl/test_nav_peers.py", "tests/sitl/test_peers.py",
    "tests/sitl/test_gcs_fly_nav.py", "tests/sitl/test_nav_stack.py",
    "tests/sitl/test_gcs_commands.py", "tests/sitl/test_fleet_stack.py",
    "tests/sitl/test_identify_mavproxy_sysid.py", "tests/sitl/test_sysid_stack.py",
    "tests/sitl/test_mission_stack.py", "tests/sitl/test_faults_stack.py",
    "tests/sitl/test_up_signals.py", "tests/sitl/test_orphans.py",
    "tests/sitl/test_motor_out_stack.py", "tests/sitl/test_gcs_px4_stack.py",
    "tests/sitl/test_fleet_signals.py", "tests/sitl/test_autotune_stack.py",
)
"""Files that mostly wait on real-time stacks, the longest first (measured: 0.3-3 minutes
each on a 2-core machine)."""
_LONGEST = tuple(name for pair in zip(_COMPUTING, _WAITING) for name in pair) + (
    _COMPUTING[len(_WAITING):] + _WAITING[len(_COMPUTING):])
"""The order the listed files start in: one of each list in turn."""
_FIRST = ("tests/sitl/", "tests/closed_loop/")
"""Then the other files of these folders, in this order."""


def pytest_xdist_auto_num_workers(config: pytest.Config) -> int:
    return (os.cpu_count() or 1) + 1


def _rank(item: pytest.Item) -> int:
    path = item.nodeid.split("::", 1)[0]
    if path in _LONGEST:
        return _LONGEST.index(path)
    for rank, folder in enumerate(_FIRST):
        if path.startswith(folder):
            return len(_LONGEST) + rank
    return len(_LONGEST) + len(_FIRST)


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    items.sort(key=_rank)  # stable: the order inside a folder and a file is kept
