"""The sweep journal: rows survive a kill, a torn last line is dropped, no case twice."""

from __future__ import annotations

import csv
import json
import math

import pyarrow.parquet as pq
import pytest

from quadsitl.sweep.journal import (
    JOURNAL_FILE,
    FolderError,
    Journal,
    read_journal,
    write_tables,
)


def _row(i: int, **extra: object) -> dict:
    return {"index": i, "case_id": f"{i:016x}", "seed": i, "status": "ok", **extra}


def test_rows_are_in_the_file_as_soon_as_appended(tmp_path):
    with Journal.open(tmp_path, name="s", spec_hash="h") as journal:
        journal.append(_row(0))
        journal.append(_row(1))
        # what a process killed now would leave: read without closing the journal
        assert [r["index"] for r in read_journal(tmp_path / JOURNAL_FILE)] == [0, 1]


def test_a_torn_last_line_is_dropped_and_the_next_row_starts_its_own_line(tmp_path):
    with Journal.open(tmp_path, name="s", spec_hash="h") as journal:
        journal.append(_row(0))
    path = tmp_path / JOURNAL_FILE
    with path.open("ab") as f:
        f.write(json.dumps(_row(1)).encode()[:20])  # killed in the middle of a write
    with Journal.open(tmp_path, name="s", spec_hash="h") as journal:
        assert list(journal.done) == [_row(0)["case_id"]]
        journal.append(_row(1))
    assert [r["index"] for r in read_journal(path)] == [0, 1]
    assert len(path.read_text().splitlines()) == 2


def test_a_broken_complete_last_line_is_dropped(tmp_path):
    path = tmp_path / JOURNAL_FILE
    path.write_text(json.dumps(_row(0)) + "\n" + "\0\0\0\0\n")
    assert [r["index"] for r in read_journal(path)] == [0]
    assert path.read_text() == json.dumps(_row(0)) + "\n"


def test_reading_without_repair_leaves_the_file_alone(tmp_path):
    path = tmp_path / JOURNAL_FILE
    text = json.dumps(_row(0)) + "\n" + '{"case_id": "00'
    path.write_text(text)
    assert len(read_journal(path, repair=False)) == 1
    assert path.read_text() == text


def test_a_broken_line_before_the_last_is_an_error_naming_it(tmp_path):
    path = tmp_path / JOURNAL_FILE
    path.write_text(json.dumps(_row(0)) + "\nnot json\n" + json.dumps(_row(1)) + "\n")
    with pytest.raises(FolderError, match="line 2 is not a sweep row"):
        read_journal(path)


def test_a_case_is_never_written_twice(tmp_path):
    path = tmp_path / JOURNAL_FILE
    with Journal.open(tmp_path, name="s", spec_hash="h") as journal:
        assert journal.append(_row(0, metric=1.0))
        assert not journal.append(_row(0, metric=2.0))
    assert len(path.read_text().splitlines()) == 1
    path.write_text(path.read_text() * 2)  # a duplicate however it got there
    rows = read_journal(path)
    assert len(rows) == 1 and rows[0]["metric"] == 1.0


def test_numpy_scalars_are_written_as_their_values(tmp_path):
    import numpy as np

    with Journal.open(tmp_path, name="s", spec_hash="h") as journal:
        journal.append(_row(0, passed=np.bool_(True), x=np.float32(0.5), n=np.int64(3)))
    row = read_journal(tmp_path / JOURNAL_FILE)[0]
    assert (row["passed"], row["x"], row["n"]) == (True, 0.5, 3)


def test_another_specs_folder_is_refused_unless_restarted(tmp_path):
    with Journal.open(tmp_path, name="one", spec_hash="aaaa") as journal:
        journal.append(_row(0))
    with pytest.raises(FolderError, match="another spec .'one'.*--restart"):
        Journal.open(tmp_path, name="two", spec_hash="bbbb")
    with Journal.open(tmp_path, name="two", spec_hash="bbbb", restart=True) as journal:
        assert journal.done == {}
    assert read_journal(tmp_path / JOURNAL_FILE) == []


def test_a_journal_without_its_manifest_is_refused(tmp_path):
    (tmp_path / JOURNAL_FILE).write_text(json.dumps(_row(0)) + "\n")
    with pytest.raises(FolderError, match="without its sweep.json"):
        Journal.open(tmp_path, name="s", spec_hash="h")


def test_two_sweeps_cannot_write_one_folder(tmp_path):
    pytest.importorskip("fcntl")
    with Journal.open(tmp_path, name="s", spec_hash="h"), \
            pytest.raises(FolderError, match="another sweep is writing"):
        Journal.open(tmp_path, name="s", spec_hash="h")


def test_the_tables_hold_every_row_and_column_in_case_order(tmp_path):
    rows = [_row(0, **{"metric.a.x": 1.5, "passed": True}),
            _row(1, **{"metric.a.x": math.nan, "passed": None, "error": "boom"}),
            _row(2, **{"metric.b.y": 3.0, "passed": False})]
    parquet, csv_path = write_tables(rows, tmp_path)
    table = pq.read_table(parquet).to_pylist()
    assert [r["index"] for r in table] == [0, 1, 2]
    assert list(table[0])[:2] == ["index", "case_id"]
    assert table[0]["metric.b.y"] is None and table[2]["metric.b.y"] == 3.0
    assert math.isnan(table[1]["metric.a.x"])
    assert [r["passed"] for r in table] == [True, None, False]
    with csv_path.open(newline="") as f:
        text_rows = list(csv.DictReader(f))
    assert [r["case_id"] for r in text_rows] == [r["case_id"] for r in rows]
    assert text_rows[1]["metric.a.x"] == "nan" and text_rows[0]["metric.b.y"] == ""
    assert float(text_rows[0]["metric.a.x"]) == 1.5


def test_a_column_mixing_text_and_numbers_is_written_as_text(tmp_path):
    rows = [_row(0, gains="default"), _row(1, gains=3)]
    parquet, _ = write_tables(rows, tmp_path)
    assert pq.read_table(parquet).column("gains").to_pylist() == ["default", "3"]
