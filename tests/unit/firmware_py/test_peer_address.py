"""A ground-station address whose name does not resolve yet: the flight controller runs
on, looks it up again every few seconds off its control thread, and says each once."""

from __future__ import annotations

import logging
import socket

import pytest

from firmware_py.fc_setup import RESOLVE_RETRY_S, PeerAddress

ADDR = ("gcs", 14550)
FOUND = ("172.18.0.4", 14550)


class Resolver:
    """A name service that does not know the name for the first ``misses`` lookups."""

    def __init__(self, misses: int) -> None:
        self.misses = misses
        self.calls = 0

    def __call__(self, host: str, port: int) -> tuple[str, int]:
        self.calls += 1
        if self.calls <= self.misses:
            raise socket.gaierror(socket.EAI_NONAME, "Name or service not known")
        return FOUND[0], port


def at_once(work):
    work()


def test_a_name_that_resolves_at_start_is_used_from_the_start():
    lookup = Resolver(misses=0)
    peer = PeerAddress("--gcs", ADDR, lookup=lookup, start=at_once)
    assert peer.address == FOUND
    assert peer.poll(100.0) is None and lookup.calls == 1  # nothing more to look up


def test_an_unresolved_name_is_looked_up_again_every_retry_until_it_resolves():
    lookup = Resolver(misses=2)
    peer = PeerAddress("--gcs", ADDR, lookup=lookup, start=at_once, now=0.0)
    assert peer.address is None and lookup.calls == 1
    assert peer.poll(RESOLVE_RETRY_S - 0.1) is None and lookup.calls == 1  # not due yet
    assert peer.poll(RESOLVE_RETRY_S) is None and lookup.calls == 2  # still unknown
    assert peer.poll(2 * RESOLVE_RETRY_S) == FOUND and lookup.calls == 3
    assert peer.address == FOUND
    assert peer.poll(10 * RESOLVE_RETRY_S) is None and lookup.calls == 3  # given once


def test_not_resolving_and_resolving_are_each_logged_once(caplog):
    caplog.set_level(logging.INFO, logger="quad-fc")
    peer = PeerAddress("--gcs", ADDR, lookup=Resolver(misses=3), start=at_once, now=0.0)
    for k in range(1, 8):
        peer.poll(k * RESOLVE_RETRY_S)
    texts = [r.getMessage() for r in caplog.records]
    assert sum("cannot resolve --gcs address gcs:14550" in t for t in texts) == 1
    assert sum("resolved to 172.18.0.4:14550" in t for t in texts) == 1
    assert "running on" in texts[0]


def test_a_lookup_that_does_not_answer_never_blocks_poll_nor_piles_up():
    started = []
    peer = PeerAddress("--gcs", ADDR, lookup=Resolver(misses=1), start=started.append,
                       now=0.0)
    for k in range(1, 6):
        assert peer.poll(k * RESOLVE_RETRY_S) is None
    assert len(started) == 1  # one lookup in flight, no second one meanwhile
    started[0]()  # the name service answers at last
    assert peer.poll(6 * RESOLVE_RETRY_S) == FOUND


@pytest.mark.parametrize("host", ["localhost", "127.0.0.1"])
def test_the_real_lookup_gives_a_numeric_address(host):
    assert PeerAddress("--api", (host, 14540)).address == ("127.0.0.1", 14540)
