"""The pure cores import no sockets, clocks, threads, pymavlink or logging, and print
nothing; only the named shells (processes, links) touch the network or a clock."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
FORBIDDEN = {"socket", "time", "threading", "pymavlink", "select", "subprocess", "logging",
             "asyncio", "signal"}
SHELLS = {
    "simulator/__main__.py", "simulator/hil_server.py", "simulator/hil_codec.py",
    "simulator/hil_commands.py", "simulator/hil_peer.py", "simulator/hil_sampler.py",
    "simulator/hil_schedulers.py", "simulator/hil_stats.py",
    "firmware_py/__main__.py", "firmware_py/fc_args.py", "firmware_py/fc_setup.py",
    "firmware_py/fc_process.py", "firmware_py/fc_sim_link.py", "firmware_py/gcs_link.py",
    "firmware_py/hil_link.py",
    "firmware_py/gcs_wire.py", "firmware_py/gcs_telemetry.py", "firmware_py/gcs_commands.py",
    "firmware_py/gcs_services.py", "firmware_py/gcs_inputs.py", "firmware_py/tlog_recorder.py",
    "firmware_py/onboard.py", "gcs/__main__.py",
    "gcs/cli.py", "gcs/cli_run.py", "gcs/link.py", "gcs/link_commands.py", "gcs/link_params.py",
    "gcs/sticks_cmd.py", "gcs/fly.py", "gcs/plot.py",
}
CORE = sorted(
    str(p.relative_to(ROOT))
    for pkg in ("simulator", "firmware_py", "gcs")
    for p in (ROOT / pkg).glob("*.py")
    if str(p.relative_to(ROOT)) not in SHELLS
)


@pytest.mark.parametrize("path", CORE)
def test_core_module_has_no_io_or_clock(path):
    tree = ast.parse((ROOT / path).read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names = [a.name.split(".")[0] for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names = [node.module.split(".")[0]]
        else:
            names = []
        assert not FORBIDDEN.intersection(names), f"{path} imports {names}"
        if isinstance(node, ast.Call) and getattr(node.func, "id", None) == "print":
            raise AssertionError(f"{path} prints (line {node.lineno})")


def test_the_core_list_is_not_empty():
    assert len(CORE) >= 20
