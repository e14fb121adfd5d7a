"""``quadsitl sweep``'s bad input: one line on stderr, exit 2, nothing flown or written."""

from __future__ import annotations

import argparse

import pytest
from helpers.sweep_cases import StandInSpec

import quadsitl.sweep.engine as engine
from quadsitl.cli import main
from quadsitl.sweep.command import resume_command
from quadsitl.sweep.journal import Journal


def _spec(tmp_path, body: str, name: str = "bad") -> str:
    path = tmp_path / f"{name}.toml"
    path.write_text(f'name = "{name}"\n{body}')
    return str(path)


GRID = 'sampling = "grid"\n[fixed]\nscenario = "report-altitude-step"\n[parameters]\n'


def _sweep(capsys, *argv: str) -> tuple[int, str]:
    code = main(["sweep", *argv])
    return code, capsys.readouterr().err


@pytest.fixture
def no_flight(monkeypatch):
    """Any flight fails the test."""
    def fly(inputs):
        raise AssertionError(f"flew {inputs}")
    monkeypatch.setattr(engine, "_default_fly", lambda: fly)


def test_a_spec_error_is_one_line(tmp_path, capsys, no_flight):
    code, err = _sweep(capsys, _spec(tmp_path, GRID + "seed = { start = 1, count = 2 }\n"
                                     "wobble = [1, 2]\n"), "--out", str(tmp_path / "o"))
    assert code == 2 and len(err.splitlines()) == 1 and "wobble" in err
    assert not (tmp_path / "o").exists()


def test_an_unknown_spec_name_is_one_line(capsys, no_flight):
    code, err = _sweep(capsys, "no-such-sweep")
    assert code == 2 and len(err.splitlines()) == 1 and "no-such-sweep" in err


def test_a_long_sweep_without_a_terminal_is_refused_with_its_estimate(tmp_path, capsys,
                                                                      no_flight):
    spec = _spec(tmp_path, GRID + "seed = { start = 1, count = 5000 }\n")
    code, err = _sweep(capsys, spec, "--out", str(tmp_path / "o"), "--workers", "2")
    assert code == 2 and len(err.splitlines()) == 1
    assert "a large sweep (5000 cases to fly, about " in err and "pass --yes" in err
    assert not (tmp_path / "o").exists()


def test_a_long_sweep_on_a_terminal_asks_and_no_means_nothing_flies(tmp_path, capsys,
                                                                    monkeypatch, no_flight):
    questions: list[str] = []
    monkeypatch.setattr(engine, "_terminal_ask",
                        lambda: lambda q: questions.append(q) or False)
    spec = _spec(tmp_path, GRID + "seed = { start = 1, count = 5000 }\n")
    code, err = _sweep(capsys, spec, "--out", str(tmp_path / "o"), "--serial")
    assert code == 2 and "not started (5000 cases to fly, about" in err
    assert "on 1 worker" in questions[0] and not (tmp_path / "o").exists()


def test_ten_million_cases_are_refused_before_they_are_built(tmp_path):
    class Huge(StandInSpec):
        def count_cases(self):
            return 10_000_000

        def cases(self):
            raise AssertionError("built the cases")

    with pytest.raises(engine.SweepError, match="10000000 cases are too many .about"):
        engine.run_sweep(Huge(1), tmp_path, workers=0, yes=True)


def test_a_folder_of_another_spec_is_refused(tmp_path, capsys, no_flight):
    Journal.open(tmp_path / "o", name="other", spec_hash="0" * 64).close()
    spec = _spec(tmp_path, GRID + "seed = { start = 1, count = 2 }\n")
    code, err = _sweep(capsys, spec, "--out", str(tmp_path / "o"), "--serial")
    assert code == 2 and len(err.splitlines()) == 1
    assert "another spec ('other', hash 000000000000; this one: 'bad'" in err
    assert "--restart" in err


def test_workers_and_scheduler_do_not_go_together(capsys):
    with pytest.raises(SystemExit) as stop:
        main(["sweep", "seeds", "--scheduler", "tcp://127.0.0.1:8786", "--workers", "2"])
    assert stop.value.code == 2
    assert "not allowed with argument" in capsys.readouterr().err


@pytest.mark.parametrize(("extra", "tail"), [
    ({}, ""), ({"serial": True}, " --serial"), ({"workers": 3}, " --workers 3"),
    ({"scheduler": "tcp://10.0.0.5:8786"}, " --scheduler tcp://10.0.0.5:8786"),
    ({"yes": True}, " --yes")])
def test_the_resume_command_repeats_the_options_that_matter(tmp_path, extra, tail):
    args = argparse.Namespace(**{"spec": "my spec.toml", "scheduler": None, "serial": False,
                                 "workers": None, "yes": False, **extra})
    out = tmp_path / "o"
    assert resume_command(args, out) == f"quadsitl sweep 'my spec.toml' --out {out}{tail}"


@pytest.mark.parametrize(("address", "why"), [
    ("nonsense", "missing port number"), ("tcp://127.0.0.1:port", "invalid literal"),
    ("udp://127.0.0.1:8786", "unknown address scheme 'udp'")])
def test_what_is_not_a_scheduler_address_is_one_line(tmp_path, capsys, no_flight, address,
                                                     why):
    spec = _spec(tmp_path, GRID + "seed = { start = 1, count = 2 }\n")
    code, err = _sweep(capsys, spec, "--out", str(tmp_path / "o"), "--scheduler", address)
    assert code == 2 and len(err.splitlines()) == 1
    assert f"--scheduler {address!r} is not a scheduler address" in err and why in err
    assert not (tmp_path / "o").exists()
