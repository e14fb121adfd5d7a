"""The progress bar of ``quad-gcs fly`` on a pseudo-terminal and on a pipe."""

from __future__ import annotations

import io
import os
import pty
import re
import select
import time
from types import SimpleNamespace

import pytest

from gcs.fly import Progress

# What a terminal may receive: printable text, CR, LF and the erase-line sequence.
_CONTROL = re.compile(r"\x1b\[K|[\r\n]")


def _state(alt=2.0, armed=True, mode="GUIDED"):
    return SimpleNamespace(altitude_m=alt, armed=armed, mode_text=mode)


def _fly(progress: Progress, duration_s: float = 1.0) -> None:
    progress.update(0.0, None, _state(0.0, False, "ALT_HOLD"), "take-off to the start")
    progress.event(-1.0, "arm: ACCEPTED")
    steps = 12
    for k in range(steps + 1):
        t = duration_s * k / steps
        progress.update(t, duration_s, _state(2.0 + t), "")
        if k == steps // 2:
            progress.event(t, "land: ACCEPTED")
        time.sleep(0.03)
    progress.close()


def _screen(raw: str) -> list[str]:
    """The lines a terminal shows for ``raw`` (CR returns, ESC [ K erases the rest)."""
    lines, line, col = [], [], 0
    for token in re.split(r"(\x1b\[K|\r|\n)", raw):
        if token == "\r":
            col = 0
        elif token == "\n":
            lines.append("".join(line))
            line, col = [], 0
        elif token == "\x1b[K":
            del line[col:]
        else:
            for ch in token:
                if col < len(line):
                    line[col] = ch
                else:
                    line.append(ch)
                col += 1
    if line:
        lines.append("".join(line))
    return lines


def _read_all(fd: int) -> bytes:
    out = b""
    while select.select([fd], [], [], 0.2)[0]:
        chunk = os.read(fd, 65536)
        if not chunk:
            break
        out += chunk
    return out


def test_on_a_terminal_the_bar_ends_on_its_own_line_without_garbage():
    master, slave = pty.openpty()
    try:
        with os.fdopen(os.dup(slave), "w", encoding="utf-8") as stream:
            progress = Progress(stream)
            assert progress.tty
            _fly(progress)
        raw = _read_all(master).decode("utf-8")
    finally:
        os.close(master)
        os.close(slave)
    raw = raw.replace("\r\n", "\n")  # the terminal's output processing (onlcr)
    assert raw.endswith("\n") and not raw.endswith("\n\n")
    leftover = _CONTROL.sub("", raw)
    assert leftover.isprintable(), repr(leftover)
    screen = _screen(raw)
    assert screen[0] == "t= -1.00 s  arm: ACCEPTED"
    assert screen[1] == "t=  0.50 s  land: ACCEPTED"
    assert screen[2].startswith(f"[{'#' * Progress.WIDTH}]   1.0/1.0 s  GUIDED ARMED alt")
    assert len(screen) == 3  # one bar, redrawn in place, never a line per redraw


def test_on_a_pipe_only_event_lines_are_written():
    stream = io.StringIO()
    _fly(Progress(stream))
    assert stream.getvalue() == "t= -1.00 s  arm: ACCEPTED\nt=  0.50 s  land: ACCEPTED\n"


@pytest.mark.parametrize("t, shown", [(-0.5, "[" + "-" * 30 + "]   0.0/4.0 s"),
                                      (2.0, "[" + "#" * 15 + "-" * 15 + "]   2.0/4.0 s"),
                                      (9.0, "[" + "#" * 30 + "]   4.0/4.0 s")])
def test_the_bar_is_clamped_to_the_scenario_time(t, shown):
    assert Progress.bar(t, 4.0, _state(None, False, None), "").startswith(shown)
    assert Progress.bar(t, 4.0, _state(None, False, None), "").endswith("- disarmed alt -")
