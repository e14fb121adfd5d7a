"""bench/compare_revisions.py reads the benchmarks' figures, judges them against the
tolerance and measures each revision's own code.

The sample outputs are real runs of ``bench/plant.py --steps 5000 --repeats 5``,
``bench/closed_loop.py --scenario hover --repeats 1 --no-detail`` and
``bench/stack.py --step hover --realtime-s 5 --repeat 1`` (on a loaded machine).
"""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[3] / "bench" / "compare_revisions.py"
_spec = importlib.util.spec_from_file_location("compare_revisions", SCRIPT)
assert _spec is not None and _spec.loader is not None
cr = importlib.util.module_from_spec(_spec)
sys.modules["compare_revisions"] = cr  # (dataclasses look their module up there)
_spec.loader.exec_module(cr)

PLANT = """\
airframe: report (x frame), physics 1 kHz, RK4
plant step, wind and ground effect off:            132.63 us (best batch 127.02)
plant step + sensors, Dryden wind, ground effect:  331.48 us (best batch 204.50)
real-time factor of the bare plant at 1 kHz:          7.5 x
RotorPy not installed (pip install '.[bench]'): no comparison
"""

CLOSED_LOOP = """\
scenario hover, gains default, control 250 Hz, best of 1
physics    250 Hz:   7.1x real time; per 4 ms cycle physics 199.5 us, sensors  83.6 us, \
controller 266.7 us (sum 549.8 us;    7x if nothing else ran)
physics   1000 Hz:   4.3x real time; per 4 ms cycle physics 458.5 us, sensors  74.1 us, \
controller 189.4 us (sum 722.0 us;    6x if nothing else ran)
controller cycle replayed: 45.2 us thread CPU time per cycle (best of 5)
"""

STACK = """\
Stack benchmark: plant (python -m simulator) + FC (python -m firmware_py), UDP on \
127.0.0.1, 250 Hz control; figures from the processes' --stats JSON

[lockstep] hover: sim 26.00 s in wall 10.68 s -> real-time factor 2.43 (plant, from its \
first sample, warm-up included; 11.46 s with the FC's start); scenario part (FC): 2.22
  samples sent/handled/answered: 6500/6500/6500; plant replies 6496, resends 0, late 0, \
stale 4; FC malformed 0, bad_sensor 0
  cost per control cycle [us] (plant's perf_counter sums / count):
    physics                47.0
    sensors                30.9
    encode + decode        43.5   (encode 31.7, decode 11.8)
    sendto                 62.9
    UDP round trip+FC    1441.3   (send of HIL_SENSOR -> its HIL_ACTUATOR_CONTROLS received)
      of which FC         151.6   (FC: sample received -> reply sent; its whole sample \
239.2 with the GCS and scenario hooks)
      UDP + wake-ups     1289.8
    sum                  1625.6   -> 615 cycles/s, 2.46x real time at 250 Hz; rest of the \
wall time: loop overhead, heartbeats, GPS

[real time] 5 s wall, mode realtime, exit codes {'sim': 0, 'fc': 0}
  sim 1.77 s in wall 1.78 s (from the first sample) -> factor 0.997
  samples sent 444, FC handled 428, FC answered 428, plant got 428 actuator messages; \
overruns (resync) 0, motor time-outs 0
  control-period wake-up lateness (now - deadline when the paced loop steps, period \
4000 us) over 443 periods:
    mean 978.2 us, max 9749.4 us (244% of the period)
    p50 160.0 us, p99 5930.0 us (10 us histogram bins; the issue's floor: p99 < 1 ms)
  sensor-to-actuator latency (send of HIL_SENSOR -> receipt of the HIL_ACTUATOR_CONTROLS \
with its time_usec) over 428 replies (0 unmatched):
    mean 1834.3 us, max 15138.2 us
    p50 960.0 us, p99 9550.0 us
"""


def _values(readings):
    return {name: (r.value, r.unit) for name, r in readings.items()}


def test_plant_figures_are_the_two_step_costs():
    assert _values(cr.parse_plant(PLANT)) == {
        "step, wind and ground effect off": (132.63, "us"),
        "step + sensors, wind, ground effect": (331.48, "us"),
    }


def test_closed_loop_figures_per_physics_rate_and_the_replay():
    assert _values(cr.parse_closed_loop(CLOSED_LOOP)) == {
        "real-time factor, physics 250 Hz": (7.1, "x"),
        "cycle (physics+sensors+FC), 250 Hz": (549.8, "us"),
        "real-time factor, physics 1000 Hz": (4.3, "x"),
        "cycle (physics+sensors+FC), 1000 Hz": (722.0, "us"),
        "controller cycle replayed": (45.2, "us"),
    }


def test_stack_figures_are_the_lockstep_ones_not_the_paced_run():
    assert _values(cr.parse_stack(STACK)) == {
        "lockstep real-time factor, hover": (2.43, "x"),
        "lockstep cycle sum, hover": (1625.6, "us"),
        "lockstep FC share of the cycle, hover": (151.6, "us"),
    }


def test_a_scenario_flown_three_times_gives_the_median():
    lockstep = STACK.split("\n[real time]")[0].split("\n\n", 1)[1]
    runs = [lockstep.replace("real-time factor 2.43", f"real-time factor {f}")
            for f in ("2.10", "3.50", "2.43")]
    assert cr.parse_stack("\n".join(runs))["lockstep real-time factor, hover"].value == 2.43


@pytest.mark.parametrize("parse, text, line, figure", [
    (cr.parse_plant, PLANT, "plant step + sensors", "step + sensors, wind, ground effect"),
    (cr.parse_closed_loop, CLOSED_LOOP, "controller cycle replayed",
     "controller cycle replayed"),
    (cr.parse_stack, STACK, "of which FC", "lockstep FC share of the cycle, hover"),
])
def test_a_missing_figure_is_an_error_naming_it(parse, text, line, figure):
    cut = "\n".join(x for x in text.splitlines() if line not in x)
    with pytest.raises(cr.CompareError, match=r"figure .*" + figure.replace("+", r"\+")):
        parse(cut)


@pytest.mark.parametrize("parse", [cr.parse_closed_loop, cr.parse_stack])
def test_output_without_any_figure_is_an_error(parse):
    with pytest.raises(cr.CompareError):
        parse("Traceback (most recent call last):\n")


@pytest.mark.parametrize("base, head, unit, verdict, passed", [
    (100.0, 104.9, "us", "yes", True),
    (100.0, 105.1, "us", "NO (slower)", False),
    (100.0, 90.0, "us", "yes (faster)", True),
    (10.0, 9.51, "x", "yes", True),
    (10.0, 9.49, "x", "NO (slower)", False),
    (10.0, 11.0, "x", "yes (faster)", True),
])
def test_only_a_slow_down_beyond_the_tolerance_fails(base, head, unit, verdict, passed):
    ratio, text, ok = cr.verdict(base, head, unit, 0.05)
    assert (round(ratio, 4), text, ok) == (round(head / base, 4), verdict, passed)


def _samples(base_us, head_us, rtf=(2.0, 2.0)):
    def side(us, x):
        return {"b": {"cost": [cr.Reading(v, "us") for v in us],
                      "rate": [cr.Reading(x, "x")] * len(us)}}
    return [side(base_us, rtf[0]), side(head_us, rtf[1])]


def test_the_medians_of_the_rounds_are_compared(capsys):
    # one slow head round of three (a noisy machine) leaves the median alone
    assert cr.report(_samples([100.0, 101.0, 99.0], [100.5, 180.0, 99.5]), 0.05)
    row = next(x for x in capsys.readouterr().out.splitlines() if x.startswith("b "))
    assert "99.00-101.00" in row and "99.50-180.00" in row and "1.005  yes" in row
    assert not cr.report(_samples([100.0] * 3, [100.0] * 3, rtf=(2.0, 1.8)), 0.05)


FAKE_PLANT = '''\
import sys
from pathlib import Path
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
{extra}
import simulator
print(Path(__file__).with_name("plant_output.txt").read_text())
'''


def _git(repo: Path, *args: str) -> None:
    subprocess.run(["git", "-C", str(repo), "-c", "user.name=t", "-c", "user.email=t@t",
                    *args], check=True, capture_output=True)


def _commit(repo: Path, step_us: float, extra: str = "") -> None:
    (repo / "simulator").mkdir(exist_ok=True)
    (repo / "simulator" / "__init__.py").write_text("")
    (repo / "bench").mkdir(exist_ok=True)
    (repo / "bench" / "plant.py").write_text(FAKE_PLANT.format(extra=extra))
    (repo / "bench" / "plant_output.txt").write_text(
        PLANT.replace("132.63 us", f"{step_us:.2f} us"))
    _git(repo, "add", "-A")
    _git(repo, "commit", "-q", "--allow-empty", "-m", f"step {step_us}")


def _compare(repo: Path, *args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, str(SCRIPT), "HEAD~1", "HEAD", "--bench", "plant", "--rounds", "1",
         "--repo", str(repo), *args], capture_output=True, text=True, timeout=120)


@pytest.fixture
def repo(tmp_path):
    repo = tmp_path / "repo"
    repo.mkdir()
    _git(repo, "init", "-q")
    return repo


def test_each_revision_runs_its_own_code_and_a_slow_down_exits_1(repo):
    _commit(repo, 100.0)
    _commit(repo, 120.0)  # head: the bare step 20 % slower
    run = _compare(repo)
    assert run.returncode == 1, run.stderr
    row = next(x for x in run.stdout.splitlines() if "step, wind and ground effect off" in x)
    assert "100.00" in row and "120.00" in row and "1.200" in row and "NO (slower)" in row
    assert "1.000  yes" in next(x for x in run.stdout.splitlines() if "+ sensors" in x)
    assert "tree0/simulator/__init__.py" in run.stdout
    assert "tree1/simulator/__init__.py" in run.stdout


def test_the_worktrees_are_removed_at_the_end(repo):
    _commit(repo, 100.0)
    _commit(repo, 100.0)
    run = _compare(repo)
    assert run.returncode in (0, 1), run.stderr  # (the CPU times of two runs may differ)
    listed = subprocess.run(["git", "-C", str(repo), "worktree", "list"],
                            capture_output=True, text=True, check=True).stdout
    assert len(listed.splitlines()) == 1  # the repository's own working tree only


def test_code_from_outside_the_revisions_tree_is_an_error(repo, tmp_path):
    elsewhere = tmp_path / "elsewhere"
    (elsewhere / "simulator").mkdir(parents=True)
    (elsewhere / "simulator" / "__init__.py").write_text("")
    _commit(repo, 100.0)
    _commit(repo, 100.0, extra=f"sys.path.insert(0, {str(elsewhere)!r})")
    run = _compare(repo)
    assert run.returncode == 2
    assert "module simulator came from" in run.stderr and str(elsewhere) in run.stderr
