"""Speed of two git revisions side by side: the plant, closed-loop and stack benchmarks.

    python bench/compare_revisions.py BASE [HEAD] [--rounds 3] [--tolerance 0.05]
                                      [--bench plant --bench stack] [--full] [--repo .]

Checks out BASE and HEAD (default: the repository's ``HEAD``; uncommitted changes are
not measured) as temporary detached git worktrees, runs ``bench/plant.py``,
``bench/closed_loop.py`` and ``bench/stack.py`` in each, interleaved (per round and
benchmark: base, then head), each as its own ``python bench/NAME.py`` process with the
tree as working directory and ``PYTHONPATH`` set to the tree's root, and prints for every
headline figure the median over the rounds of each side, its spread (min-max), the ratio
head/base and whether head is within the tolerance. The worktrees are removed at the end,
also on an error or Ctrl-C.

Every benchmark process (and the plant and flight-controller processes the stack
benchmark starts) records, at its exit, the file of every module of the project's
packages it imported; a module loaded from outside its own tree (an editable install
of another checkout, say) is an error.

Options given to the benchmarks so that a run takes seconds, not minutes (``--full``
runs each with its own defaults instead):

- ``plant.py --steps 2000 --repeats 5``: the median of 5 batches of 2000 steps.
- ``closed_loop.py --scenario hover --repeats 1 --no-detail``: the 10 s hover instead
  of the 26 s trajectory, one run per figure, no per-stage split.
- ``stack.py --step hover --realtime-s 5 --repeat 1``: one lockstep ``hover`` (the
  step scenario is the same one, so it is flown once) and a 5 s real-time run (whose
  pacing figures are not compared: a paced run's speed is the wall clock's; with 2 s the
  run can end before a loaded machine has started the plant and FC processes).

Figures: ``us`` costs (lower is better) and ``x`` real-time factors (higher is
better), as each benchmark prints them, and, per benchmark, the CPU time (user + system)
of the run's processes [s] (the benchmark and, for the stack, its plant and FC), which
waiting for a CPU on a loaded machine does not inflate the way it does wall-clock figures
(other jobs still slow it through the shared caches). "Within" means no more than the
tolerance worse: a cost ratio head/base at most ``1 + tolerance``, a real-time factor
ratio at least ``1 - tolerance``; a figure better by more than the tolerance is reported
as ``yes (faster)``. Exit status: 0 if every figure is within, 1 if one is not, 2 on an
error (a benchmark failed, a figure was not found in its output, a module came from
another tree, a git command failed).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import resource
import shutil
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from types import FrameType

PACKAGES = ("quadbase", "simulator", "firmware_py", "gcs", "quadsitl")
"""The project's packages whose modules must come from the tree being measured."""

RECORD_ENV = "COMPARE_REVISIONS_RECORD"
"""Environment variable: the directory where each process writes its module record."""

RECORD_HOOK = f'''"""Written by bench/compare_revisions.py: at exit, note the project's modules."""
import atexit, json, os, sys

def _record_modules():
    files = {{}}
    for name, module in list(sys.modules.items()):
        if name.split(".")[0] in {PACKAGES!r}:
            where = getattr(module, "__file__", None) or next(
                iter(getattr(module, "__path__", None) or []), None)
            files[name] = where
    path = os.path.join(os.environ["{RECORD_ENV}"], "%d.json" % os.getpid())
    with open(path, "w") as fh:
        json.dump({{"script": os.path.abspath(sys.argv[0]) if sys.argv[0] else "",
                   "modules": files}}, fh)

if os.environ.get("{RECORD_ENV}"):
    atexit.register(_record_modules)
'''
"""``sitecustomize`` put on each benchmark's ``PYTHONPATH`` after the tree's root."""


class CompareError(RuntimeError):
    """A benchmark, its output or git did not give what the comparison needs."""


@dataclass(frozen=True)
class Reading:
    """One headline figure of one benchmark run.

    Attributes
    ----------
    value : float
        The figure, in ``unit``.
    unit : str
        ``"us"`` or ``"s"`` (a cost in microseconds or seconds: lower is better) or
        ``"x"`` (a real-time factor: higher is better).
    """

    value: float
    unit: str


NUMBER = r"([-+]?\d+(?:\.\d+)?)"


def _figure(pattern: str, text: str, bench: str, figure: str) -> float:
    """The number captured by ``pattern`` (its one group) in ``text``; CompareError
    naming the benchmark and the figure if it is not there."""
    match = re.search(pattern, text)
    if match is None:
        raise CompareError(f"{bench}: figure {figure!r} not found in its output "
                           f"(pattern {pattern!r})")
    return float(match.group(1))


def parse_plant(text: str) -> dict[str, Reading]:
    """Headline figures of ``bench/plant.py``: the median cost of a plant step [us],
    bare and with sensors, Dryden wind and ground effect (its real-time factor is
    1000 / the bare cost, not a figure of its own)."""
    return {
        "step, wind and ground effect off": Reading(_figure(
            r"plant step, wind and ground effect off:\s*" + NUMBER + r" us", text,
            "plant", "step, wind and ground effect off"), "us"),
        "step + sensors, wind, ground effect": Reading(_figure(
            r"plant step \+ sensors, Dryden wind, ground effect:\s*" + NUMBER + r" us",
            text, "plant", "step + sensors, wind, ground effect"), "us"),
    }


CLOSED_LOOP_RATE = re.compile(
    r"physics\s+(\d+) Hz:\s*" + NUMBER + r"x real time;.*?\(sum\s+" + NUMBER + r" us")


def parse_closed_loop(text: str) -> dict[str, Reading]:
    """Headline figures of ``bench/closed_loop.py``: per physics rate, the real-time
    factor and the cost of a control cycle (physics + sensors + controller) [us]; the
    replayed controller cycle's CPU time [us]."""
    out: dict[str, Reading] = {}
    for rate, rtf, cycle_us in CLOSED_LOOP_RATE.findall(text):
        out[f"real-time factor, physics {rate} Hz"] = Reading(float(rtf), "x")
        out[f"cycle (physics+sensors+FC), {rate} Hz"] = Reading(float(cycle_us), "us")
    if not out:
        raise CompareError("closed_loop: no 'physics N Hz: ...x real time' line in its "
                           f"output (pattern {CLOSED_LOOP_RATE.pattern!r})")
    out["controller cycle replayed"] = Reading(_figure(
        r"controller cycle replayed:\s*" + NUMBER + r" us", text, "closed_loop",
        "controller cycle replayed"), "us")
    return out


def parse_stack(text: str) -> dict[str, Reading]:
    """Headline figures of ``bench/stack.py``, per lockstep scenario: the plant's
    real-time factor, the sum of the per-cycle costs [us] and the FC's share of the
    round trip [us] (the median if a scenario was flown more than once)."""
    values: dict[str, list[Reading]] = {}
    blocks = re.split(r"^\[lockstep\] ", text, flags=re.MULTILINE)[1:]
    if not blocks:
        raise CompareError("stack: no '[lockstep] SCENARIO: ...' section in its output")
    for block in blocks:
        scenario = block.split(":", 1)[0].strip()
        figures = {
            "lockstep real-time factor": (r"real-time factor\s+" + NUMBER, "x"),
            "lockstep cycle sum": (r"\n\s+sum\s+" + NUMBER, "us"),
            "lockstep FC share of the cycle": (r"of which FC\s+" + NUMBER, "us"),
        }
        for name, (pattern, unit) in figures.items():
            key = f"{name}, {scenario}"
            value = _figure(pattern, block, "stack", key)
            values.setdefault(key, []).append(Reading(value, unit))
    return {k: Reading(statistics.median(r.value for r in v), v[0].unit)
            for k, v in values.items()}


@dataclass(frozen=True)
class Bench:
    """A benchmark script: its options for a short run and the parser of its output."""

    script: str
    short_args: tuple[str, ...]
    parse: Callable[[str], dict[str, Reading]]


BENCHES = {
    "plant": Bench("bench/plant.py", ("--steps", "2000", "--repeats", "5"), parse_plant),
    "closed_loop": Bench("bench/closed_loop.py",
                         ("--scenario", "hover", "--repeats", "1", "--no-detail"),
                         parse_closed_loop),
    "stack": Bench("bench/stack.py", ("--step", "hover", "--realtime-s", "5", "--repeat", "1"),
                   parse_stack),
}


def _git(repo: Path, *args: str) -> str:
    """Run ``git -C repo ARGS``; its stdout (CompareError with git's message on failure)."""
    proc = subprocess.run(["git", "-C", str(repo), *args], capture_output=True, text=True)
    if proc.returncode != 0:
        raise CompareError(f"git {' '.join(args)}: {proc.stderr.strip()}")
    return proc.stdout.strip()


@contextmanager
def worktrees(repo: Path, revisions: list[str]) -> Iterator[list[Path]]:
    """Detached git worktrees of ``revisions`` in a temporary directory, with the
    :data:`RECORD_HOOK` directory beside them; all removed on exit."""
    commits = [_git(repo, "rev-parse", "--verify", f"{rev}^{{commit}}") for rev in revisions]
    tmp = Path(tempfile.mkdtemp(prefix="compare-revisions-")).resolve()
    trees: list[Path] = []
    try:
        (tmp / "hook").mkdir()
        (tmp / "hook" / "sitecustomize.py").write_text(RECORD_HOOK)
        for i, commit in enumerate(commits):
            tree = tmp / f"tree{i}"
            _git(repo, "worktree", "add", "--detach", str(tree), commit)
            trees.append(tree)
        yield trees
    finally:
        for tree in trees:
            try:
                _git(repo, "worktree", "remove", "--force", str(tree))
            except CompareError as exc:
                print(f"warning: {exc}", file=sys.stderr)
        shutil.rmtree(tmp, ignore_errors=True)
        subprocess.run(["git", "-C", str(repo), "worktree", "prune"], capture_output=True)


def _run(cmd: list[str], cwd: Path, env: dict[str, str], timeout_s: float
         ) -> subprocess.CompletedProcess[str]:
    """Run ``cmd``; on a time-out, Ctrl-C or any other exception, SIGINT it (so the
    stack benchmark stops its processes), SIGKILL it 10 s later, then re-raise."""
    proc = subprocess.Popen(cmd, cwd=cwd, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        out, err = proc.communicate(timeout=timeout_s)
    except BaseException:
        proc.send_signal(signal.SIGINT)
        try:
            proc.communicate(timeout=10.0)
        except BaseException:
            proc.kill()
            proc.communicate()
        raise
    return subprocess.CompletedProcess(cmd, proc.returncode, out, err)


def check_modules(record_dir: Path, tree: Path, script: str) -> tuple[str, int]:
    """Check every process's module record (see :data:`RECORD_HOOK`) in ``record_dir``:
    all the project's modules from ``tree``. The file the benchmark's own process took
    ``simulator`` (or its first project package) from, and the number of processes."""
    records = [json.loads(p.read_text()) for p in sorted(record_dir.glob("*.json"))]
    main = [r for r in records if r["script"]
            and Path(r["script"]).resolve() == (tree / script).resolve()]
    if not main:
        raise CompareError(f"{script}: its process left no module record, so which tree's "
                           "code it ran cannot be checked")
    for record in records:
        for name, where in record["modules"].items():
            if where is None or not Path(where).resolve().is_relative_to(tree):
                raise CompareError(f"{record['script']}: module {name} came from {where}, "
                                   f"not from the tree under test {tree}")
    modules = main[0]["modules"]
    first = next((modules[p] for p in ("simulator", *PACKAGES) if p in modules), None)
    if first is None:
        raise CompareError(f"{script}: imported none of the packages {PACKAGES}")
    return first, len(records)


CPU_FIGURE = "CPU time of the run (its processes)"


def _children_cpu_s() -> float:
    """User + system CPU time [s] of this process's terminated, waited-for children
    (and theirs)."""
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def run_bench(bench: Bench, tree: Path, args: tuple[str, ...], timeout_s: float,
              label: str) -> dict[str, Reading]:
    """Run one benchmark in ``tree`` (its own code only, checked); its figures."""
    with tempfile.TemporaryDirectory(prefix="records-") as records:
        env = dict(os.environ)
        env["PYTHONPATH"] = os.pathsep.join([str(tree), str(tree.parent / "hook")])
        env[RECORD_ENV] = records
        t0, cpu0_s = time.monotonic(), _children_cpu_s()
        try:
            proc = _run([sys.executable, bench.script, *args], tree, env, timeout_s)
        except subprocess.TimeoutExpired:
            raise CompareError(f"{label}: {bench.script} took more than {timeout_s:g} s"
                               ) from None
        wall_s, cpu_s = time.monotonic() - t0, _children_cpu_s() - cpu0_s
        if proc.returncode != 0:
            tail = "\n".join((proc.stdout + proc.stderr).splitlines()[-15:])
            raise CompareError(f"{label}: {bench.script} exited with {proc.returncode}; "
                               f"its output ends:\n{tail}")
        source, n_procs = check_modules(Path(records), tree, bench.script)
    try:
        readings = bench.parse(proc.stdout)
    except CompareError as exc:
        raise CompareError(f"{label}: {exc}; its output was:\n{proc.stdout}") from None
    readings[CPU_FIGURE] = Reading(cpu_s, "s")
    print(f"  {label:20s} {wall_s:6.1f} s wall, {cpu_s:5.1f} s CPU; code from {source} "
          f"({n_procs} process{'es' if n_procs > 1 else ''} checked)", flush=True)
    return readings


Samples = dict[str, dict[str, list[Reading]]]
"""Per benchmark, per figure: the readings of the rounds."""


def measure(trees: list[Path], names: list[str], rounds: int, full: bool,
            timeout_s: float) -> list[Samples]:
    """Every benchmark in every tree, ``rounds`` times, interleaved; per tree, the
    readings (the figure set of a benchmark must be the same in every run)."""
    samples: list[Samples] = [{} for _ in trees]
    for r in range(rounds):
        print(f"round {r + 1} of {rounds}", flush=True)
        for name in names:
            bench = BENCHES[name]
            for side, (tree, out) in enumerate(zip(trees, samples)):
                label = f"{('base', 'head')[side]} {name}"
                readings = run_bench(bench, tree, () if full else bench.short_args,
                                     timeout_s, label)
                per_figure = out.setdefault(name, {})
                earlier = per_figure or (samples[0][name] if side else None)
                if earlier is not None and earlier.keys() != readings.keys():
                    raise CompareError(f"{label}: figures {sorted(readings)} differ from "
                                       f"the earlier run's {sorted(earlier)}")
                for figure, reading in readings.items():
                    per_figure.setdefault(figure, []).append(reading)
    return samples


def verdict(base: float, head: float, unit: str, tolerance: float) -> tuple[float, str, bool]:
    """Ratio head/base, its verdict and whether it passes: a cost (``us``, ``s``) may
    grow, a real-time factor (``x``) shrink, by at most ``tolerance`` (a fraction)."""
    ratio = head / base if base else float("inf")
    cost = unit != "x"
    worse = ratio > 1.0 + tolerance if cost else ratio < 1.0 - tolerance
    better = ratio < 1.0 - tolerance if cost else ratio > 1.0 + tolerance
    if worse:
        return ratio, "NO (slower)", False
    return ratio, "yes (faster)" if better else "yes", True


def report(samples: list[Samples], tolerance: float) -> bool:
    """Print the comparison table; True if every figure is within ``tolerance``."""
    base, head = samples
    pct = f"{100 * tolerance:g} %"
    header = (f"{'benchmark':12s} {'figure':40s} {'unit':4s} {'base median':>11s} "
              f"{'base min-max':>17s} {'head median':>11s} {'head min-max':>17s} "
              f"{'head/base':>9s}  within {pct}")
    print("\n" + header + "\n" + "-" * len(header))
    ok = True
    for name, figures in base.items():
        for figure, readings in figures.items():
            b = [x.value for x in readings]
            h = [x.value for x in head[name][figure]]
            unit = readings[0].unit
            ratio, text, passed = verdict(statistics.median(b), statistics.median(h),
                                          unit, tolerance)
            ok &= passed
            print(f"{name:12s} {figure:40s} {unit:4s} {statistics.median(b):11.2f} "
                  f"{min(b):8.2f}-{max(b):<8.2f} {statistics.median(h):11.2f} "
                  f"{min(h):8.2f}-{max(h):<8.2f} {ratio:9.3f}  {text}")
    print(f"\nwithin {pct}: a cost (us, s) at most {1 + tolerance:g} x base, a real-time "
          f"factor (x) at least {1 - tolerance:g} x base; medians over the rounds")
    return ok


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    p.add_argument("base", help="git revision measured as the base")
    p.add_argument("head", nargs="?", default="HEAD", help="git revision (default: HEAD)")
    p.add_argument("--rounds", type=int, default=3, help="runs of each bench per revision")
    p.add_argument("--tolerance", type=float, default=0.05,
                   help="allowed slow-down, a fraction (default 0.05)")
    p.add_argument("--bench", action="append", choices=sorted(BENCHES),
                   help="only this benchmark (repeatable; default: all three)")
    p.add_argument("--full", action="store_true",
                   help="run the benchmarks with their own default options (minutes)")
    p.add_argument("--timeout", type=float, default=900.0, help="per bench run [s wall]")
    p.add_argument("--repo", type=Path, default=Path.cwd(),
                   help="the git repository (default: the current directory's)")
    return p


def _interrupted(signum: int, frame: FrameType | None) -> None:
    raise KeyboardInterrupt(f"signal {signum}")


def main(argv: list[str] | None = None) -> int:
    p = _parser()
    a = p.parse_args(argv)
    if a.rounds < 1:
        p.error(f"--rounds: must be >= 1, got {a.rounds}")
    if not 0.0 <= a.tolerance < 1.0:
        p.error(f"--tolerance: a fraction in [0, 1), got {a.tolerance}")
    names = [n for n in BENCHES if n in (a.bench or BENCHES)]
    signal.signal(signal.SIGTERM, _interrupted)  # clean up the worktrees on a kill too
    try:
        repo = Path(_git(a.repo, "rev-parse", "--show-toplevel"))
        with worktrees(repo, [a.base, a.head]) as trees:
            for side, rev, tree in zip(("base", "head"), (a.base, a.head), trees):
                print(f"{side}: {rev} = {_git(tree, 'log', '-1', '--format=%h %s')[:90]}")
            samples = measure(trees, names, a.rounds, a.full, a.timeout)
    except CompareError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted: worktrees removed", file=sys.stderr)
        return 130
    return 0 if report(samples, a.tolerance) else 1


if __name__ == "__main__":
    sys.exit(main())
