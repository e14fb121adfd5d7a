"""Hostile datagrams into every UDP port of a hovering stack leave the hover alone.

One real-time stack (plant + FC on free 127.0.0.1 ports) hovers at 2 m; each test
floods one port with a few thousand datagrams from ``quadsitl.fuzz.DatagramFuzzer``
(random bytes, truncated and bit-flipped frames, wrong checksums, unknown ids, MAVLink 1
and 2 mixed, signed frames, oversized datagrams, valid messages with NaN/inf/absurd
fields and commands for another system) and then checks what a user would see: both
processes alive, no traceback in their output, telemetry kept coming, and the vehicle
stayed within 0.3 m of its hover. ``bench/fuzz.py`` is the long version (100,000 per
port).
"""

from __future__ import annotations

import pytest

from quadsitl.fuzz import KINDS, DatagramFuzzer, flood
from quadsitl.hover_check import HoveringStack

pytestmark = pytest.mark.slow

COUNT = 3000
MAX_DEVIATION_M = 0.3
MAX_TELEMETRY_GAP_S = 1.0  # LOCAL_POSITION_NED comes at 5 Hz


@pytest.fixture(scope="module")
def hovering(tmp_path_factory):
    with HoveringStack(tmp_path_factory.mktemp("fuzz")) as hs:
        hs.hover(2.0)
        yield hs


PORTS = ("plant", "fc-hil", "fc-gcs", "fc-api")


@pytest.mark.parametrize("port", PORTS)
def test_fuzzed_port_leaves_the_hover_alone(hovering, port):
    fuzzer = DatagramFuzzer(seed=PORTS.index(port) + 1)
    before = hovering.log_text().count("Traceback")
    with hovering.watch(reference_alt_m=2.0) as w:
        sent = flood(("127.0.0.1", hovering.ports[port]),
                     (fuzzer.next()[1] for _ in range(COUNT)))
    assert sent == COUNT
    assert all(fuzzer.counts[k] > 0 for k in KINDS), fuzzer.counts
    assert hovering.stack.alive() == {"sim": True, "fc": True}
    log = hovering.log_text()
    assert log.count("Traceback") == before, log[-3000:]
    assert w.longest_gap_s < MAX_TELEMETRY_GAP_S
    assert w.max_deviation_m < MAX_DEVIATION_M, log[-2000:]
