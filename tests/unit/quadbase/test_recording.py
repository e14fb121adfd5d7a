"""quadbase.recording: records reach the file within the flush interval, whole; the
readers of a log cut in the middle of a record (a killed writer, a full disk) stop
cleanly before it."""

from __future__ import annotations

import subprocess
import sys

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink

from gcs.plot import read_tlog
from quadbase.recording import FLUSH_INTERVAL_S, RecordFile


class Clock:
    """A monotonic clock the test moves by hand [s]."""

    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def _heartbeat_record(k: int, stamp_s: float) -> bytes:
    """One tlog record: 8-byte big-endian time stamp [us], then a MAVLink 2 HEARTBEAT."""
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    mav.seq = k % 256
    msg = mav.heartbeat_encode(mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA,
                               0, k, mavlink.MAV_STATE_ACTIVE)
    return int(stamp_s * 1e6).to_bytes(8, "big") + msg.pack(mav)


def _read(path) -> list:
    log = mavutil.mavlink_connection(str(path), dialect="common")
    out = []
    while (m := log.recv_match()) is not None:
        out.append(m)
    return out


def test_what_a_killed_writer_leaves_is_every_record_up_to_one_interval_before(tmp_path):
    path, clock = tmp_path / "a.tlog", Clock()
    f = RecordFile(path, clock=clock)
    written: list[float] = []
    worst_s = 0.0
    for k in range(400):  # 50 records a second for 8 s
        clock.t += 0.02
        f.write(_heartbeat_record(k, 1_700_000_000.0 + clock.t))
        written.append(clock.t)
        # the file as it is now is what SIGKILL would leave: read it while f is open
        if k % 10 == 9:
            on_disk = _read(path)
            last = written[len(on_disk) - 1] if on_disk else 100.0  # the start
            worst_s = max(worst_s, clock.t - last)
            assert [m.custom_mode for m in on_disk] == list(range(len(on_disk)))
    assert FLUSH_INTERVAL_S - 0.05 < worst_s <= FLUSH_INTERVAL_S + 1e-9
    assert f.flushes == pytest.approx(8.0 / FLUSH_INTERVAL_S, abs=1)  # not one per record
    f.close()
    assert len(_read(path)) == 400


def test_close_flushes_the_rest_and_later_writes_are_ignored(tmp_path):
    path, clock = tmp_path / "a.bin", Clock()
    f = RecordFile(path, clock=clock)
    f.write(b"one\n")
    assert path.read_bytes() == b"" and f.pending_bytes == 4
    f.close()
    f.close()
    f.write(b"two\n")
    assert f.closed and path.read_bytes() == b"one\n"


def test_a_full_buffer_is_flushed_before_the_interval(tmp_path):
    path, clock = tmp_path / "a.bin", Clock()
    with RecordFile(path, clock=clock, max_bytes=100) as f:
        for _ in range(9):
            f.write(b"x" * 10)
        assert path.stat().st_size == 0
        f.write(b"y" * 10)
        assert path.stat().st_size == 100


def test_a_paused_writer_is_flushed_when_asked_after_the_interval(tmp_path):
    path, clock = tmp_path / "a.bin", Clock()
    f = RecordFile(path, clock=clock)
    clock.t += 0.1
    f.write(b"r\n")
    f.flush_if_due()
    assert path.read_bytes() == b""
    clock.t += FLUSH_INTERVAL_S
    f.flush_if_due()
    assert path.read_bytes() == b"r\n"
    f.close()


def test_it_appends_unless_told_to_truncate(tmp_path):
    path = tmp_path / "a.bin"
    path.write_bytes(b"old\n")
    with RecordFile(path) as f:
        f.write(b"new\n")
    assert path.read_bytes() == b"old\nnew\n"
    with RecordFile(path, truncate=True) as f:
        f.write(b"only\n")
    assert path.read_bytes() == b"only\n"


@pytest.mark.parametrize(("kwargs", "words"), [
    ({"interval_s": 0.0}, "interval_s: must be a finite number > 0"),
    ({"interval_s": float("nan")}, "interval_s"),
    ({"interval_s": True}, "interval_s"),
    ({"max_bytes": 0}, "max_bytes: must be an integer >= 1"),
    ({"max_bytes": 1.5}, "max_bytes"),
])
def test_bad_settings_are_refused_by_name(tmp_path, kwargs, words):
    with pytest.raises(ValueError, match=words):
        RecordFile(tmp_path / "a.bin", **kwargs)
    assert not (tmp_path / "a.bin").exists()


def test_a_missing_folder_is_an_os_error(tmp_path):
    with pytest.raises(FileNotFoundError):
        RecordFile(tmp_path / "no" / "a.bin")


@pytest.fixture
def torn_tlog(tmp_path):
    """A tlog of 50 HEARTBEATs whose last record is cut in its MAVLink frame, and one
    cut in the time stamp of a 51st record."""
    records = [_heartbeat_record(k, 1_700_000_000.0 + k * 0.02) for k in range(51)]
    data = b"".join(records[:50])
    in_frame = tmp_path / "in_frame.tlog"
    in_frame.write_bytes(data[:-7])
    in_stamp = tmp_path / "in_stamp.tlog"
    in_stamp.write_bytes(data + records[50][:5])
    return in_frame, in_stamp


def test_pymavlink_reads_a_torn_tlog_up_to_the_torn_record(torn_tlog):
    in_frame, in_stamp = torn_tlog
    assert [m.custom_mode for m in _read(in_frame)] == list(range(49))
    msgs = _read(in_stamp)
    assert [m.custom_mode for m in msgs] == list(range(50))
    assert msgs[-1]._timestamp == pytest.approx(1_700_000_000.0 + 49 * 0.02)


def test_mavlogdump_reads_a_torn_tlog_without_error(torn_tlog):
    for path in torn_tlog:
        out = subprocess.run([sys.executable, "-m", "pymavlink.tools.mavlogdump", str(path)],
                             capture_output=True, text=True, timeout=60)
        assert out.returncode == 0, out.stderr
        assert "Traceback" not in out.stderr
        assert out.stdout.count("HEARTBEAT {") in (49, 50)


def test_the_ground_stations_plot_reader_reads_a_torn_tlog(torn_tlog):
    in_frame, in_stamp = torn_tlog
    assert [r.msg.custom_mode for r in read_tlog(in_frame)] == list(range(49))
    assert len(read_tlog(in_stamp)) == 50
