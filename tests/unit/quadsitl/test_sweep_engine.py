"""The sweep engine in serial mode with stand-in cases: rows, failures, resume, sizes."""

from __future__ import annotations

import io
import json

import pytest
from helpers.sweep_cases import (
    StandInSpec,
    interrupting_fly,
    raising_fly,
    square_fly,
)

from quadsitl.sweep.engine import (
    FolderError,
    SizeLimits,
    SweepCancelledError,
    SweepError,
    SweepInterrupted,
    check_size,
    run_sweep,
)
from quadsitl.sweep.journal import JOURNAL_FILE, read_journal
from quadsitl.sweep.progress import Progress, format_duration


def _serial(spec, out, fly=square_fly, **kw):
    return run_sweep(spec, out, workers=0, fly=fly, progress=False, **kw)


def _flying(fly, log: list):
    def counted(inputs):
        log.append(inputs["seed"])
        return fly(inputs)
    return counted


def test_each_case_gives_its_row_with_id_and_index_in_case_order(tmp_path):
    spec = StandInSpec(6)
    result = _serial(spec, tmp_path)
    assert result.complete and result.flown == 6
    for case, row in zip(spec.cases(), result.rows):
        assert (row["index"], row["case_id"]) == (case.index, case.case_id)
        assert row["metric.test.square"] == case.inputs["seed"] ** 2
        assert row["status"] == "ok" and row["worker"] == "serial"
    assert (tmp_path / "results.parquet").is_file() and (tmp_path / "results.csv").is_file()
    assert (tmp_path / "spec.toml").read_text() == spec.text


def test_a_case_that_raises_is_a_failed_row_and_the_sweep_goes_on(tmp_path):
    result = _serial(StandInSpec(7), tmp_path, fly=raising_fly)
    failed = [r for r in result.rows if r["status"] == "failed"]
    assert [r["seed"] for r in failed] == [3, 6]
    assert failed[0]["error"] == "ArithmeticError: seed 3 is a multiple of 3"
    assert failed[0]["passed"] is None and failed[0]["scenario"] == "hover"
    assert result.count("ok") == 5


def test_a_stopped_sweep_resumes_with_only_the_cases_it_had_not_flown(tmp_path):
    spec = StandInSpec(10)
    with pytest.raises(SweepInterrupted) as stopped:
        _serial(spec, tmp_path, fly=interrupting_fly)
    assert len(stopped.value.result.rows) == 3 and not stopped.value.result.tables
    assert not (tmp_path / "results.parquet").exists()
    flown: list[int] = []
    result = _serial(spec, tmp_path, fly=_flying(square_fly, flown))
    assert flown == [4, 5, 6, 7, 8, 9, 10]
    assert [r["seed"] for r in result.rows] == list(range(1, 11))
    assert len(read_journal(tmp_path / JOURNAL_FILE)) == 10


def test_a_case_whose_row_was_torn_is_flown_again_once(tmp_path):
    spec = StandInSpec(4)
    _serial(spec, tmp_path)
    path = tmp_path / JOURNAL_FILE
    lines = path.read_bytes().splitlines(keepends=True)
    path.write_bytes(b"".join(lines[:2]) + lines[2][:15])  # killed while writing row 3
    flown: list[int] = []
    result = _serial(spec, tmp_path, fly=_flying(square_fly, flown))
    assert flown == [3, 4]
    assert sorted(r["case_id"] for r in result.rows) == sorted(c.case_id for c in spec.cases())
    assert len(path.read_text().splitlines()) == 4


def test_a_finished_sweep_run_again_flies_nothing(tmp_path):
    spec = StandInSpec(3)
    _serial(spec, tmp_path)
    flown: list[int] = []
    result = _serial(spec, tmp_path, fly=_flying(square_fly, flown))
    assert flown == [] and result.complete and result.flown == 0


def test_another_spec_in_the_folder_is_refused_before_any_flight(tmp_path):
    _serial(StandInSpec(3), tmp_path)
    flown: list[int] = []
    other = StandInSpec(3, extra={"mass_scale": 1.2})
    with pytest.raises(FolderError, match="another spec"):
        _serial(other, tmp_path, fly=_flying(square_fly, flown))
    assert flown == []
    result = _serial(other, tmp_path, fly=_flying(square_fly, flown), restart=True)
    assert flown == [1, 2, 3] and all(r["mass_scale"] == 1.2 for r in result.rows)
    rows = [json.loads(line) for line in (tmp_path / JOURNAL_FILE).read_text().splitlines()]
    assert len(rows) == 3


def test_a_large_sweep_without_a_terminal_is_refused_before_any_flight(tmp_path):
    flown: list[int] = []
    big = StandInSpec(50, estimated_case_s=7200.0)  # 100 h serially
    with pytest.raises(SweepError, match="pass --yes"):
        _serial(big, tmp_path / "out", fly=_flying(square_fly, flown), ask=None)
    assert flown == [] and not (tmp_path / "out").exists()


def test_workers_with_a_scheduler_is_refused():
    with pytest.raises(SweepError, match="--workers"):
        run_sweep(StandInSpec(1), "unused", scheduler="tcp://127.0.0.1:1", workers=2,
                  fly=square_fly)


def test_a_spec_with_two_cases_of_the_same_inputs_is_refused(tmp_path):
    class Twice(StandInSpec):
        def cases(self):
            first = super().cases()[0]
            return [first, type(first)(1, first.case_id, first.inputs)]

    with pytest.raises(SweepError, match="cases 0 and 1 have the same inputs"):
        _serial(Twice(2), tmp_path)


@pytest.mark.parametrize(("cases", "case_s", "workers", "match"), [
    (0, 1.0, 2, "no cases"),
    (10_000_000, 2.0, 2, r"10000000 cases are too many \(about 115.7 days on 2 workers\)"),
    (200_000, 0.001, 2, r"a large sweep \(200000 cases to fly, about 1 min 40 s.*pass --yes"),
    (5000, 2.0, 2, r"about 1 h 23 min on 2 workers.*pass --yes"),
])
def test_size_checks_refuse_with_the_estimated_time(cases, case_s, workers, match):
    with pytest.raises(SweepError, match=match):
        check_size(cases, cases, case_s, workers, ask=None)


def test_ten_million_cases_are_refused_even_with_yes():
    with pytest.raises(SweepError, match="too many"):
        check_size(10_000_000, 10, 1.0, 2, yes=True)


def test_a_large_sweep_runs_with_yes_or_when_the_user_says_so():
    check_size(200_000, 200_000, 1.0, 2, yes=True)
    questions: list[str] = []
    check_size(5000, 5000, 2.0, 2, ask=lambda q: questions.append(q) or True)
    assert "Run it? [y/N]" in questions[0]
    with pytest.raises(SweepCancelledError):
        check_size(5000, 5000, 2.0, 2, ask=lambda q: False)


def test_only_the_cases_left_count_towards_the_size():
    check_size(200_000, 10, 1.0, 2, ask=None)  # a resumed sweep with 10 left: no question
    check_size(50, 50, 1.0, 1, ask=None, limits=SizeLimits(confirm_time_s=100.0))
    with pytest.raises(SweepError):
        check_size(50, 50, 3.0, 1, ask=None, limits=SizeLimits(confirm_time_s=100.0))


def test_progress_line_counts_rate_and_eta():
    stream = io.StringIO()
    progress = Progress(10, done=4, failed=1, stream=stream)
    progress._start_s -= 2.0  # two seconds ago
    progress.add("ok")
    progress.add("failed")
    line = progress.line(progress._start_s + 2.0)
    assert line == "6/10 cases, 2 failed, 1.00 cases/s, ETA 4 s"
    progress.close()
    assert stream.getvalue().splitlines()[-1].startswith("sweep: 6/10 cases, 2 failed")


@pytest.mark.parametrize(("seconds", "text"), [
    (42.4, "42 s"), (200, "3 min 20 s"), (5 * 3600 + 7 * 60, "5 h 07 min"),
    (3.2 * 86400, "3.2 days"), (float("nan"), "?")])
def test_durations_read_as_people_say_them(seconds, text):
    assert format_duration(seconds) == text



def test_a_failing_summary_leaves_the_tables_and_says_why(tmp_path, monkeypatch):
    import quadsitl.sweep.summary as summary

    def broken(rows, spec, out_dir):
        raise KeyError("metric.x")

    monkeypatch.setattr(summary, "summarize", broken)
    result = _serial(StandInSpec(3), tmp_path)
    assert result.complete and result.summary is None
    assert result.summary_error == "KeyError: 'metric.x'"
    assert (tmp_path / "results.parquet").is_file()
