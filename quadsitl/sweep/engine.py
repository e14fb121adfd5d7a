"""Run a sweep's cases on Dask (or serially), journal their rows, write the tables.

:func:`run_sweep` is the whole of ``quadsitl sweep`` but its command line: it checks the
size, opens the output folder's journal (:mod:`quadsitl.sweep.journal`: a restart skips
the cases already there), flies the other cases on an embedded ``LocalCluster`` (one
single-threaded worker process per core), on an existing Dask scheduler, or serially in
this process, writes each row to the journal as its case finishes, and at the end writes
``results.parquet`` and ``results.csv`` in case order and the summary.

What a case can do to the sweep: nothing. A case whose function raises becomes a row of
status "failed" with the error (``fly_case`` catches the flight's own errors; the engine
catches the rest); a case that kills the worker process running it is re-run elsewhere by
Dask, and after ``distributed.scheduler.allowed-failures`` deaths it becomes a row of
status "crashed". A stop signal (SIGINT, SIGTERM, raised as ``KeyboardInterrupt`` by the
caller's handler) stops the submissions, cancels what is queued, closes the cluster with
bounded waits and raises :class:`SweepInterrupted`; the journal keeps every finished case.
"""

from __future__ import annotations

import math
import sys
import time
import uuid
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .cluster import Cluster, ClusterError, connect, default_workers, start_local
from .journal import JOURNAL_FILE, FolderError, Journal, check_folder, read_journal, write_tables
from .progress import Progress, format_duration

__all__ = ["LIMITS", "ClusterError", "ClusterLostError", "FolderError", "SizeLimits",
           "SweepCancelledError", "SweepError", "SweepInterrupted", "SweepResult",
           "check_size", "error_row", "run_case", "run_sweep"]

Row = dict[str, Any]
Fly = Callable[[dict[str, Any]], Row]
STATUSES = ("ok", "failed", "crashed")
CRASHED_ERROR = ("the worker process died each time it flew this case (Dask's KilledWorker, "
                 "after distributed.scheduler.allowed-failures retries)")


class SweepError(RuntimeError):
    """The sweep cannot run as asked (too large, an option that does not apply, the
    cluster lost); one line, raised before any flight where it can be known then."""


class ClusterLostError(SweepError):
    """The scheduler was lost in the middle of the sweep (the journal keeps what
    finished)."""


class SweepCancelledError(SweepError):
    """The user answered no to the size question."""


class SweepInterrupted(KeyboardInterrupt):
    """A stop signal ended the sweep early; ``result`` holds what was finished (every
    finished case is in the journal) and ``signal_name`` the signal."""

    def __init__(self, result: SweepResult, signal_name: str) -> None:
        super().__init__(signal_name)
        self.result = result
        self.signal_name = signal_name


@dataclass(frozen=True)
class SizeLimits:
    """When a sweep asks before it starts, and when it refuses.

    Attributes
    ----------
    confirm_cases : int
        More cases to fly than this: ask (or refuse without a terminal unless ``yes``).
    confirm_time_s : float
        An estimated wall time above this [s]: ask likewise.
    refuse_cases : int
        A sweep of this many cases or more is refused outright.
    """

    confirm_cases: int = 100_000
    confirm_time_s: float = 3600.0
    refuse_cases: int = 10_000_000


LIMITS = SizeLimits()


@dataclass
class SweepResult:
    """What :func:`run_sweep` did.

    Attributes
    ----------
    out_dir : Path
    total : int
        The spec's cases.
    rows : list of dict
        The rows in the journal at the end, in case order (all ``total`` of them for a
        finished sweep).
    flown : int
        Cases flown by this run (the others were in the journal already).
    workers : int
        Worker threads the cases ran on (1 serially).
    where : str
        How they ran: ``"serially"``, ``"on 2 local workers"``, ``"on 8 workers of
        tcp://10.0.0.5:8786"``.
    wall_time_s : float
        Wall time of this run [s].
    startup_s : float
        Of which before the first case: reaching or starting the cluster (the workers
        spawned and the project imported in them), building the cases, reading the
        journal [s].
    flying_s : float
        Of which flying the cases: from the first case given to a worker (or flown
        serially) to the last row written [s].
    tables : tuple of Path
        ``results.parquet`` and ``results.csv`` (empty when interrupted).
    summary : dict or None
        What :func:`quadsitl.sweep.summary.summarize` returned (None when interrupted,
        or when it failed).
    summary_error : str
        Why the summary failed ("" when it did not).
    interrupted : str or None
        The signal that stopped the sweep.
    """

    out_dir: Path
    total: int
    rows: list[Row] = field(default_factory=list)
    flown: int = 0
    workers: int = 1
    where: str = "serially"
    wall_time_s: float = 0.0
    startup_s: float = 0.0
    flying_s: float = 0.0
    tables: tuple[Path, ...] = ()
    summary: dict[str, Any] | None = None
    summary_error: str = ""
    interrupted: str | None = None

    def count(self, status: str) -> int:
        """Rows of ``status`` ("ok", "failed", "crashed")."""
        return sum(r.get("status") == status for r in self.rows)

    @property
    def complete(self) -> bool:
        """Every case has its row."""
        return len(self.rows) == self.total


def check_size(cases: int, pending: int, case_s: float, workers: int, *,
               yes: bool = False, ask: Callable[[str], bool] | None = None,
               limits: SizeLimits = LIMITS) -> None:
    """Refuse a sweep of no cases or of too many, ask before a large one.

    Parameters
    ----------
    cases, pending : int
        The spec's cases, and those left to fly (not in the journal).
    case_s : float
        Estimated wall time of one case on one core [s].
    workers : int
        Worker threads the cases will share.
    yes : bool
        Run a large sweep without asking.
    ask : callable or None
        ``ask(question) -> bool`` for a large sweep; None (no terminal) refuses it
        unless ``yes``.

    Raises
    ------
    SweepError
        No cases; ``refuse_cases`` or more; large without ``yes`` nor ``ask``.
    SweepCancelledError
        ``ask`` said no.
    """
    if cases == 0:
        raise SweepError("the spec has no cases (a grid axis or a count is empty)")
    estimate_s = pending * case_s / max(1, workers)
    on = (f"about {format_duration(estimate_s)} on {workers} "
          f"worker{'s' if workers != 1 else ''}")
    if cases >= limits.refuse_cases:
        raise SweepError(f"{cases} cases are too many ({on}): split the sweep into specs "
                         f"of at most {limits.refuse_cases - 1} cases")
    if yes or (pending <= limits.confirm_cases and estimate_s <= limits.confirm_time_s):
        return
    what = f"{pending} cases to fly, {on}"
    if ask is None:
        raise SweepError(f"a large sweep ({what}): pass --yes to run it")
    if not ask(f"a large sweep: {what}. Run it? [y/N] "):
        raise SweepCancelledError(f"not started ({what})")


def run_case(inputs: dict[str, Any], fly: Fly) -> Row:
    """``fly(inputs)`` as a row that always comes back: an exception of ``fly`` (other
    than KeyboardInterrupt/SystemExit) becomes a "failed" row with the inputs and the
    error. Adds ``worker`` (the Dask worker's address, or "serial") and, when ``fly``
    does not give it, ``wall_time_s``."""
    start_s = time.perf_counter()
    try:
        row = dict(fly(inputs))
    except Exception as exc:
        row = error_row(inputs, "failed", exc)
    row.setdefault("wall_time_s", time.perf_counter() - start_s)
    row["worker"] = _worker_name()
    return row


def error_row(inputs: dict[str, Any], status: str, exc: BaseException | str) -> Row:
    """The row of a case that produced none: its inputs, ``status``, the error in one
    line, ``passed`` None."""
    text = exc if isinstance(exc, str) else _one_line(exc)
    return {**inputs, "status": status, "error": text, "passed": None,
            "sim_time_s": math.nan}


def _one_line(exc: BaseException, limit: int = 300) -> str:
    lines = str(exc).strip().splitlines()
    text = f"{type(exc).__name__}: {lines[0]}" if lines else type(exc).__name__
    return text if len(text) <= limit else text[:limit - 3] + "..."


def _worker_name() -> str:
    distributed = sys.modules.get("distributed")
    if distributed is not None:
        try:
            return str(distributed.get_worker().address)
        except ValueError:  # not on a worker
            pass
    return "serial"


def run_sweep(spec: Any, out_dir: str | Path, *, scheduler: str | None = None,
              workers: int | None = None, fly: Fly | None = None, progress: bool = True,
              yes: bool = False, restart: bool = False,
              ask: Callable[[str], bool] | None = None) -> SweepResult:
    """Fly every case of ``spec`` not yet in ``out_dir``'s journal and write the tables.

    Parameters
    ----------
    spec : SweepSpec
        What to fly (:func:`quadsitl.sweep.spec.load_spec`).
    out_dir : str or Path
        The sweep's folder (created): ``spec.toml``, ``rows.jsonl``, ``results.parquet``,
        ``results.csv``, the summary.
    scheduler : str or None
        Address of an existing Dask scheduler (``tcp://HOST:8786``); None starts an
        embedded cluster.
    workers : int or None
        Worker processes of the embedded cluster (default: one per core); 0 flies the
        cases serially in this process.
    fly : callable or None
        ``fly(inputs) -> row`` (default :func:`quadsitl.sweep.case.fly_case`); it must be
        importable by the workers.
    progress : bool
        Show the progress line on stderr.
    yes : bool
        Run a large sweep without asking (:func:`check_size`).
    restart : bool
        Discard the results an earlier sweep left in ``out_dir`` (whatever its spec).
    ask : callable or None
        How to ask before a large sweep (default: a question on the terminal when stdin
        is one, else refuse unless ``yes``).

    Returns
    -------
    SweepResult

    Raises
    ------
    SweepError, ClusterError, FolderError
        Before any flight: no cases, too many, the scheduler does not answer, the folder
        holds another spec's sweep; later: the scheduler was lost (the journal keeps
        what finished).
    SweepInterrupted
        A KeyboardInterrupt (SIGINT, or SIGTERM raised as one) stopped it.
    """
    fly_fn = fly if fly is not None else _default_fly()
    out = Path(out_dir)
    if scheduler is not None and workers is not None:
        raise SweepError("--workers sizes the embedded cluster; with --scheduler the "
                         "cluster's own workers run the cases")
    if workers is not None and workers < 0:
        raise SweepError(f"--workers must be 0 (serial) or more, got {workers}")
    started_s = time.monotonic()
    cluster = connect(scheduler, fly_fn) if scheduler is not None else None
    try:
        threads = (1 if workers == 0 else cluster.threads() if cluster is not None
                   else workers or default_workers())
        if threads == 0 and progress:
            sys.stderr.write(f"sweep: the scheduler at {scheduler} has no workers yet: the "
                             "cases wait for them\n")
        n = _count_cases(spec)  # no cases, or too many: refused before building them
        check_size(n, n, float(spec.estimated_case_s), max(1, threads), yes=True)
        cases = spec.cases()
        _check_unique(cases)
        if not restart:
            check_folder(out, spec.name, spec.spec_hash)
        done = set() if restart else {
            r["case_id"] for r in read_journal(out / JOURNAL_FILE, repair=False)}
        check_size(len(cases), sum(c.case_id not in done for c in cases),
                   float(spec.estimated_case_s), max(1, threads), yes=yes,
                   ask=ask if ask is not None else _terminal_ask())
        result = SweepResult(out, len(cases), workers=threads,
                             where=_where(scheduler, workers, threads))
        with Journal.open(out, name=spec.name, spec_hash=spec.spec_hash,
                          restart=restart) as journal:
            _write_spec_copy(spec, out)
            pending = [c for c in cases if c.case_id not in journal.done]
            if pending and workers != 0 and cluster is None:
                cluster = _interruptible(result, lambda: start_local(threads, fly_fn))
            result.startup_s = time.monotonic() - started_s
            if result.interrupted is None:
                _interruptible(result, lambda: _fly_all(
                    pending, journal, cluster, fly_fn, _progress(cases, journal, progress),
                    result))
            result.rows = sorted(journal.done.values(), key=lambda r: r["index"])
    finally:
        if cluster is not None:
            cluster.close()
    result.wall_time_s = time.monotonic() - started_s
    if result.interrupted is not None:
        raise SweepInterrupted(result, result.interrupted)
    result.tables = write_tables(result.rows, out)
    _summarize(result.rows, spec, out, result)
    return result


def _where(scheduler: str | None, workers: int | None, threads: int) -> str:
    plural = "s" if threads != 1 else ""
    if scheduler is not None:
        return f"on {threads} worker{plural} of {scheduler}"
    return "serially" if workers == 0 else f"on {threads} local worker{plural}"


def _default_fly() -> Fly:
    from .case import fly_case  # type: ignore[import-not-found, unused-ignore]

    return fly_case  # type: ignore[no-any-return, unused-ignore]


def _interruptible(result: SweepResult, call: Callable[[], Any]) -> Any:
    """``call()``, or None with ``result.interrupted`` set when a KeyboardInterrupt
    stops it."""
    try:
        return call()
    except KeyboardInterrupt as exc:
        result.interrupted = getattr(exc, "signal_name", "SIGINT")
        return None


def _progress(cases: Sequence[Any], journal: Journal, enabled: bool) -> Progress:
    return Progress(len(cases), len(journal.done),
                    sum(r.get("status") != "ok" for r in journal.done.values()),
                    enabled=enabled)


def _count_cases(spec: Any) -> int:
    count = getattr(spec, "count_cases", None)
    return int(count()) if count is not None else len(spec.cases())


def _check_unique(cases: Sequence[Any]) -> None:
    seen: dict[str, int] = {}
    for case in cases:
        if case.case_id in seen:
            raise SweepError(f"cases {seen[case.case_id]} and {case.index} have the same "
                             "inputs: a sweep flies each set of inputs once")
        seen[case.case_id] = case.index


def _terminal_ask() -> Callable[[str], bool] | None:
    if not (sys.stdin.isatty() and sys.stderr.isatty()):
        return None

    def ask(question: str) -> bool:
        sys.stderr.write(question)
        sys.stderr.flush()
        try:
            return input().strip().lower() in ("y", "yes")
        except EOFError:
            return False

    return ask


def _write_spec_copy(spec: Any, out: Path) -> None:
    """``out/spec.toml``: the spec's TOML text as it was read."""
    (out / "spec.toml").write_text(spec.text, encoding="utf-8")


def _finish_row(case: Any, row: Row) -> Row:
    """The journal's row of ``case``: ``index`` and ``case_id`` first, every input."""
    full = {"index": case.index, "case_id": case.case_id}
    full.update((k, v) for k, v in case.inputs.items() if k not in row)
    full.update(row)
    full["index"], full["case_id"] = case.index, case.case_id
    if full.get("status") not in STATUSES:
        full["error"] = f"the case function returned status {full.get('status')!r}"
        full["status"] = "failed"
    full.setdefault("error", "")
    return full


def _fly_all(pending: list[Any], journal: Journal, cluster: Cluster | None, fly: Fly,
             progress: Progress, result: SweepResult) -> None:
    """Fly ``pending`` (serially when ``cluster`` is None), journaling each row."""
    def record(case: Any, row: Row) -> None:
        full = _finish_row(case, row)
        if journal.append(full):
            result.flown += 1
            progress.add(full["status"])

    start_s = time.monotonic()
    try:
        if cluster is None:
            for case in pending:
                record(case, run_case(case.inputs, fly))
        else:
            _fly_on_dask(pending, cluster, fly, record)
    finally:
        result.flying_s = time.monotonic() - start_s
        journal.sync()
        progress.close()


def _fly_on_dask(pending: list[Any], cluster: Cluster,
                 fly: Fly, record: Callable[[Any, Row], None]) -> None:
    """Submit every case (Dask queues them on its scheduler, in order) and record each as
    it finishes; cancel what is left when interrupted."""
    from distributed import as_completed

    token = uuid.uuid4().hex[:8]
    keys = [f"case-{c.case_id}-{token}" for c in pending]
    by_key = dict(zip(keys, pending))
    futures = cluster.client.map(run_case, [c.inputs for c in pending], fly=fly, key=keys,
                                 pure=False)
    finished = as_completed(futures, loop=cluster.client.loop)
    try:
        for future in finished:
            if future.status in ("pending", "lost"):  # its result died with a worker
                finished.add(future)  # Dask computes it again: wait for that
                continue
            record(by_key[future.key], _future_row(future, by_key[future.key], cluster))
            future.release()
    except BaseException:
        cluster.client.cancel(futures)
        raise


def _future_row(future: Any, case: Any, cluster: Cluster) -> Row:
    """The row of a done future: its result, or the row of its error."""
    from distributed.scheduler import KilledWorker

    if future.status == "finished":
        return future.result()
    if future.status == "cancelled":
        raise ClusterLostError(f"the Dask scheduler at {cluster.address} cancelled the "
                               "sweep's cases (was it lost or restarted?): finished cases "
                               "are in the journal; run the same command to resume")
    exc = future.exception()
    if isinstance(exc, KilledWorker):
        return error_row(case.inputs, "crashed", CRASHED_ERROR)
    return error_row(case.inputs, "failed", exc)


def _summarize(rows: list[Row], spec: Any, out: Path, result: SweepResult) -> None:
    """``summary.md``, ``summary.json`` and the plots; an error there is kept in
    ``result.summary_error`` (the tables are written already: the sweep is not lost)."""
    from .summary import summarize

    try:
        result.summary = summarize(rows, spec, out)
    except Exception as exc:
        result.summary_error = _one_line(exc)
