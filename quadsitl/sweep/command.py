"""``quadsitl sweep SPEC``: fly every case of a sweep spec on Dask and write its tables.

Exit codes: 0 every case has its row (failed and crashed cases included: they are
results), 1 the sweep could not go on (the scheduler was lost; the journal keeps what
finished) or its summary failed (the tables are written), 2 bad input (a spec error, no
cases, too many, a scheduler that does not answer, a folder holding another spec's
sweep), 130 stopped by SIGINT or SIGTERM (the
journal keeps every finished case; the same command resumes).
"""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path
from typing import Any

__all__ = ["EXIT_INTERRUPTED", "EXIT_LOST", "EXIT_OK", "EXIT_USAGE", "add_parser",
           "default_out_dir", "resume_command", "run"]

EXIT_OK, EXIT_LOST, EXIT_USAGE, EXIT_INTERRUPTED = 0, 1, 2, 130


def default_out_dir(name: str) -> Path:
    """``runs/sweep-NAME``."""
    return Path("runs") / f"sweep-{name}"


def _workers(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a whole number: {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be 0 (serial) or more, got {value}")
    return value


def add_parser(sub: Any) -> argparse.ArgumentParser:
    """Add ``sweep`` to ``quadsitl``'s subcommands."""
    p = sub.add_parser(
        "sweep", help="fly every case of a sweep spec (Monte Carlo, grid) on Dask and "
        "write a table of inputs and metrics, a summary and plots",
        description="Fly every case of a sweep spec in process (as quadsitl fly "
        "--in-process does), on an embedded Dask cluster of one worker process per core, "
        "on an existing Dask cluster (--scheduler), or serially. Each finished case is "
        "appended to OUT/rows.jsonl at once: the same command after a stop resumes where "
        "it stopped. At the end: OUT/results.parquet and results.csv (one row per case, "
        "in case order), the summary and the plots.",
        epilog=f"exit status: {EXIT_OK} every case has its row (failed ones included), "
        f"{EXIT_LOST} the cluster was lost or the summary failed, {EXIT_USAGE} bad input "
        f"(nothing flown), {EXIT_INTERRUPTED} stopped by SIGINT/SIGTERM (resumable)")
    p.add_argument("spec", metavar="SPEC", help="a shipped sweep (e.g. seeds, robustness) "
                   "or a sweep spec TOML file")
    p.add_argument("--out", default=None, metavar="DIR",
                   help="output folder (default: runs/sweep-NAME)")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--scheduler", default=None, metavar="ADDR",
                       help="address of a running Dask scheduler, e.g. tcp://HOST:8786 "
                            "(default: an embedded cluster on this machine)")
    where.add_argument("--workers", type=_workers, default=None, metavar="N",
                       help="worker processes of the embedded cluster (default: one per "
                            "core; 0: serially in this process)")
    where.add_argument("--serial", action="store_true",
                       help="fly the cases one after the other in this process (as "
                            "--workers 0)")
    p.add_argument("--yes", action="store_true",
                   help="run a large sweep (over 100000 cases or an estimated hour) "
                        "without asking")
    p.add_argument("--restart", action="store_true",
                   help="discard the results already in the output folder and start over")
    p.add_argument("--no-progress", action="store_true", help="no progress line on stderr")
    p.set_defaults(func=run)
    return p


def resume_command(args: argparse.Namespace, out: Path) -> str:
    """The command line that resumes the sweep of ``args`` into ``out``."""
    words = ["quadsitl", "sweep", args.spec, "--out", str(out)]
    if args.scheduler:
        words += ["--scheduler", args.scheduler]
    elif args.serial or args.workers == 0:
        words.append("--serial")
    elif args.workers is not None:
        words += ["--workers", str(args.workers)]
    if args.yes:
        words.append("--yes")
    return shlex.join(words)


def run(args: argparse.Namespace) -> int:
    """``quadsitl sweep``: see the module's docstring for the exit codes."""
    from quadsitl.signals import stop_signals

    from . import engine as e
    from .spec import load_spec  # type: ignore[import-not-found, unused-ignore]

    spec = load_spec(args.spec)  # SpecError is a ValueError: quadsitl's main says it
    out = Path(args.out) if args.out else default_out_dir(spec.name)
    workers = 0 if args.serial else args.workers
    with stop_signals():
        try:
            result = e.run_sweep(spec, out, scheduler=args.scheduler, workers=workers,
                                 progress=not args.no_progress, yes=args.yes,
                                 restart=args.restart)
        except e.SweepCancelledError as exc:
            print(f"quadsitl: {exc}", file=sys.stderr)
            return EXIT_USAGE
        except e.SweepInterrupted as exc:
            r = exc.result
            print(f"quadsitl: interrupted ({exc.signal_name}): {len(r.rows)} of {r.total} "
                  f"cases done, kept in {out / 'rows.jsonl'}; resume with:\n  "
                  f"{resume_command(args, out)}", file=sys.stderr)
            return EXIT_INTERRUPTED
        except e.ClusterLostError as exc:
            print(f"quadsitl: error: {exc}", file=sys.stderr)
            return EXIT_LOST
        except (e.ClusterError, e.FolderError, e.SweepError) as exc:
            print(f"quadsitl: error: {exc}", file=sys.stderr)
            return EXIT_USAGE
    _print_result(result)
    if result.summary_error:
        print(f"quadsitl: error: the summary failed ({result.summary_error}); the tables "
              "are complete", file=sys.stderr)
        return EXIT_LOST
    return EXIT_OK


def _print_result(result: Any) -> None:
    skipped = result.total - result.flown
    print(f"sweep: {result.total} cases ({result.count('ok')} ok, "
          f"{result.count('failed')} failed, {result.count('crashed')} crashed); "
          f"{result.flown} flown {result.where} in {result.wall_time_s:.1f} s"
          + (f", {skipped} already in the journal" if skipped else ""))
    print(f"results: {result.tables[0]} and {result.tables[1].name}"
          + (", summary.md, plots/" if result.summary is not None else ""))
