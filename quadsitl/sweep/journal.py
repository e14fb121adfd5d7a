"""A sweep's output folder: the journal of finished cases and the tables made from it.

The journal, :data:`JOURNAL_FILE` (``rows.jsonl``), holds one row per line, JSON, in the
order the cases finished. It is what makes a sweep resumable: a restart of the same spec
into the same folder reads it and flies only the cases it does not hold. A row is written
once it is complete (``write`` + ``flush`` at once, so a killed process loses nothing the
journal was told; ``fsync`` in small batches, so a power cut loses at most the last
second or so). A process killed in the middle of a write leaves a torn last line: it is
dropped on reading (and cut off the file), and that case is flown again. Rows are keyed by
``case_id``: a case already in the journal is never written twice.

:data:`MANIFEST_FILE` (``sweep.json``) names the spec the journal belongs to (its name and
hash); a different spec into the same folder is refused (:class:`FolderError`) unless the
caller starts over. The journal is locked while a sweep writes it (``flock``, where the
platform has it), so that two sweeps cannot interleave their rows in one folder.

At the end, :func:`write_tables` writes :data:`PARQUET_FILE` and :data:`CSV_FILE` in case
order from the rows.
"""

from __future__ import annotations

import contextlib
import csv
import json
import math
import os
import time
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any, BinaryIO

__all__ = ["CSV_FILE", "JOURNAL_FILE", "MANIFEST_FILE", "OUTPUT_FILES", "PARQUET_FILE",
           "FolderError", "Journal", "check_folder", "column_order", "read_journal",
           "write_tables"]

JOURNAL_FILE = "rows.jsonl"
MANIFEST_FILE = "sweep.json"
PARQUET_FILE = "results.parquet"
CSV_FILE = "results.csv"
OUTPUT_FILES = (JOURNAL_FILE, MANIFEST_FILE, PARQUET_FILE, CSV_FILE, "summary.md",
                "summary.json")
"""The files a sweep writes in its folder (removed when it starts over), besides
``spec.toml`` (rewritten) and ``plots/``."""

SYNC_ROWS = 32
"""Rows written between two ``fsync`` calls at most."""
SYNC_INTERVAL_S = 1.0
"""Wall time between two ``fsync`` calls at most [s] (checked when a row is written)."""

LEADING_COLUMNS = ("index", "case_id")
"""The columns the tables start with; the rest follow in the order the rows name them."""


class FolderError(RuntimeError):
    """The output folder cannot take this sweep (another spec's journal, a corrupt
    journal, another sweep writing it); the message is one line and says what to do."""


def read_journal(path: Path, *, repair: bool = True) -> list[dict[str, Any]]:
    """The rows of the journal at ``path`` (none when it does not exist), first row of
    each ``case_id`` only.

    A last line without its newline, or that is not a JSON object, is a write that was
    cut short: it is dropped and (``repair``) cut off the file, so that the next row
    starts a line of its own (its case is flown again).

    Raises
    ------
    FolderError
        A line other than the last is not a JSON object with a ``case_id`` (the file
        was edited, or something else writes it).
    """
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        return []
    *lines, tail = data.split(b"\n")  # tail: the bytes after the last newline
    keep = len(data) - len(tail)
    rows: list[dict[str, Any]] = []
    seen: set[str] = set()
    for number, line in enumerate(lines, start=1):
        row = _parse_row(line)
        if row is None:
            if number == len(lines) and not tail:  # the last line, broken
                keep -= len(line) + 1
                break
            raise FolderError(f"{path}: line {number} is not a sweep row; delete that "
                              "line (its case is flown again) or start over")
        if row["case_id"] not in seen:
            seen.add(row["case_id"])
            rows.append(row)
    if repair and keep < len(data):
        with path.open("r+b") as f:
            f.truncate(keep)
    return rows


def _parse_row(line: bytes) -> dict[str, Any] | None:
    try:
        row = json.loads(line)
    except ValueError:
        return None
    if not isinstance(row, dict) or not isinstance(row.get("case_id"), str):
        return None
    return row


class Journal:
    """The journal of one sweep in its folder, open for appending.

    Use :meth:`open`; ``done`` maps the case_id of every row in the journal to its row.
    """

    def __init__(self, path: Path, handle: BinaryIO, rows: list[dict[str, Any]]) -> None:
        self.path = path
        self._handle = handle
        self.done: dict[str, dict[str, Any]] = {r["case_id"]: r for r in rows}
        self._unsynced = 0
        self._synced_at_s = time.monotonic()

    @classmethod
    def open(cls, folder: Path, *, name: str, spec_hash: str,
             restart: bool = False) -> Journal:
        """Open (or create) the journal of spec ``name``/``spec_hash`` in ``folder``.

        Parameters
        ----------
        folder : Path
            The sweep's output folder (created if missing).
        name, spec_hash : str
            The spec's name and hash (:attr:`SweepSpec.spec_hash`), kept in the manifest.
        restart : bool
            Start over: an earlier sweep's journal, tables and summary in ``folder`` are
            removed first, whatever spec they came from.

        Raises
        ------
        FolderError
            ``folder`` holds another spec's journal (and ``restart`` is false), or a
            corrupt journal, or another sweep is writing it.
        """
        folder.mkdir(parents=True, exist_ok=True)
        path = folder / JOURNAL_FILE
        handle = path.open("ab")
        try:
            _lock(handle, folder)
            if restart:
                _remove_outputs(folder)
            else:
                check_folder(folder, name, spec_hash)
            rows = read_journal(path)
            (folder / MANIFEST_FILE).write_text(json.dumps(
                {"name": name, "spec_hash": spec_hash}, indent=1) + "\n", encoding="utf-8")
        except BaseException:
            handle.close()
            raise
        return cls(path, handle, rows)

    def append(self, row: dict[str, Any]) -> bool:
        """Write ``row`` (it has a ``case_id``) unless the journal holds its case already;
        True when it was written."""
        case_id = row["case_id"]
        if case_id in self.done:
            return False
        line = json.dumps(row, allow_nan=True, default=_scalar)
        self._handle.write(line.encode("utf-8") + b"\n")
        self._handle.flush()
        self.done[case_id] = row
        self._unsynced += 1
        if (self._unsynced >= SYNC_ROWS
                or time.monotonic() - self._synced_at_s >= SYNC_INTERVAL_S):
            self.sync()
        return True

    def sync(self) -> None:
        """``fsync`` what was written (a power cut loses none of it)."""
        if self._unsynced:
            os.fsync(self._handle.fileno())
        self._unsynced = 0
        self._synced_at_s = time.monotonic()

    def close(self) -> None:
        """Sync and close (the lock goes with the file)."""
        if not self._handle.closed:
            self.sync()
            self._handle.close()

    def __enter__(self) -> Journal:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _scalar(value: Any) -> Any:
    """A JSON value for what ``json`` cannot write: a NumPy scalar's Python value, else
    its text (a row is never lost to its type)."""
    item = getattr(value, "item", None)
    return item() if callable(item) else str(value)


def _lock(handle: BinaryIO, folder: Path) -> None:
    try:
        import fcntl
    except ImportError:  # no flock on this platform: no guard against a second writer
        return
    try:
        fcntl.flock(handle.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        raise FolderError(f"another sweep is writing {folder}: wait for it to end or use "
                          "another --out folder") from None


def check_folder(folder: Path, name: str, spec_hash: str) -> None:
    """Refuse a folder whose journal belongs to another spec (or to none); reads only.

    Raises
    ------
    FolderError
        The manifest names another spec hash, is not JSON, or is missing beside a
        journal that holds rows.
    """
    manifest = folder / MANIFEST_FILE
    try:
        earlier = json.loads(manifest.read_text(encoding="utf-8"))
    except FileNotFoundError:
        journal = folder / JOURNAL_FILE
        if journal.is_file() and journal.stat().st_size:
            raise FolderError(f"{folder} holds a journal ({JOURNAL_FILE}) without its "
                              f"{MANIFEST_FILE}: use another --out folder, or --restart "
                              "to discard it") from None
        return
    except ValueError:
        raise FolderError(f"{manifest} is not JSON: use another --out folder, or --restart "
                          "to discard the sweep in it") from None
    if not isinstance(earlier, dict) or earlier.get("spec_hash") != spec_hash:
        earlier = earlier if isinstance(earlier, dict) else {}
        raise FolderError(
            f"{folder} holds the results of another spec ({earlier.get('name')!r}, hash "
            f"{str(earlier.get('spec_hash'))[:12]}; this one: {name!r}, {spec_hash[:12]}): "
            "use another --out folder, or --restart to discard them")


def _remove_outputs(folder: Path) -> None:
    for name in OUTPUT_FILES:
        target = folder / name
        if name == JOURNAL_FILE:
            with contextlib.suppress(FileNotFoundError), target.open("r+b") as f:
                f.truncate(0)  # the open handle holds the lock: empty it, keep it
        else:
            target.unlink(missing_ok=True)
    plots = folder / "plots"
    if plots.is_dir():
        for png in plots.glob("*.png"):
            png.unlink()


def column_order(rows: Iterable[dict[str, Any]]) -> list[str]:
    """The tables' columns: :data:`LEADING_COLUMNS`, then every other key in the order
    the rows first name it."""
    seen = dict.fromkeys(LEADING_COLUMNS)
    for row in rows:
        seen.update(dict.fromkeys(row))
    return list(seen)


def write_tables(rows: list[dict[str, Any]], folder: Path) -> tuple[Path, Path]:
    """Write ``rows`` (in case order) as :data:`PARQUET_FILE` and :data:`CSV_FILE`.

    A key a row lacks is a null (Parquet) or an empty field (CSV); NaN stays NaN. A
    column whose values mix text with numbers is written as text. Returns both paths.
    """
    import pyarrow as pa
    import pyarrow.parquet as pq

    columns = column_order(rows)
    arrays = {}
    for col in columns:
        values = [r.get(col) for r in rows]
        try:
            arrays[col] = pa.array(values)
        except (pa.ArrowInvalid, pa.ArrowTypeError):
            arrays[col] = pa.array([None if v is None else str(v) for v in values])
    parquet_path, csv_path = folder / PARQUET_FILE, folder / CSV_FILE
    pq.write_table(pa.table(arrays), parquet_path)
    with csv_path.open("w", newline="", encoding="utf-8") as f:
        writer = csv.writer(f)
        writer.writerow(columns)
        for row in _csv_rows(rows, columns):
            writer.writerow(row)
    return parquet_path, csv_path


def _csv_rows(rows: list[dict[str, Any]], columns: list[str]) -> Iterator[list[str]]:
    for row in rows:
        yield [_csv_field(row.get(col)) for col in columns]


def _csv_field(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return "nan" if math.isnan(value) else repr(value)
    return str(value)
