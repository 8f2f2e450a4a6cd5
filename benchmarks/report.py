"""What every script in ``benchmarks/`` shares: its command line, and its results file ``results/NAME.md``.

A script prints its tables (markdown) to stdout and ends in ``report.main(__file__, parser, run, argv, smoke=...)``,
which

* adds ``--results-dir DIR`` and ``--smoke`` to the script's parser and parses the command line;
* calls ``run(**vars(args))`` (the script's logic, importable and callable without a command line) while a copy of
  stdout is kept; a ``run`` with a ``results_dir`` parameter also gets the folder the file goes to (None when no file
  is written), to write its figures there as ``NAME_*.png``;
* writes ``DIR/NAME.md`` (``NAME`` is the script's file name, or what its ``stem`` makes of the options): a stamp
  (date in UTC, git commit, cores, Python and numpy versions, platform, a check of the cores' speed, the command
  line, wall time) followed by everything the run printed, replacing the previous file.  The file is written only
  when the run returns, so a failed or interrupted run leaves the last results in place.

``--smoke`` sets the sizes given as ``smoke`` (explicit options still override them): a few seconds of work, to check
that the script runs, not to measure anything.  Where the file goes: ``--results-dir DIR`` when given; otherwise
``benchmarks/results/`` for a run from the command line, and nowhere for a ``--smoke`` run or for a call
``main(argv)`` from Python with an explicit ``argv`` (tests run slices of the campaigns that way and must not overwrite
the committed results).

The commit is ``git rev-parse --short HEAD`` plus ``+dirty`` when a tracked file differs from it (changes to the
results files themselves do not count, so re-running every script in turn stamps each with the clean commit), and
``unknown`` outside a git checkout.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import datetime
import inspect
import io
import os
import platform
import shlex
import subprocess
import sys
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

#: The committed results, rewritten by every run from the command line except ``--smoke`` runs.
RESULTS_DIR = Path(__file__).resolve().parent / "results"

T = TypeVar("T")


def main(
    script: str,
    parser: argparse.ArgumentParser,
    run: Callable[..., T],
    argv: list[str] | None,
    *,
    smoke: Mapping[str, Any],
    stem: Callable[[dict[str, Any]], str] | None = None,
) -> T:
    """Parse ``argv`` (``None``: ``sys.argv[1:]``) with ``parser``, call ``run(**vars(args))``, write the results file.

    :param script: the calling script's ``__file__``; its stem names the results file.
    :param parser: the script's own options (the sizes of the run among them); ``--results-dir`` and ``--smoke`` are
        added here.
    :param run: the script's logic, called with the parsed options as keyword arguments.
    :param argv: the options; ``None`` reads the process's command line.
    :param smoke: option values (by ``dest``) that make a run of a few seconds, applied by ``--smoke``.
    :param stem: the results file's name (without ``.md``) from the parsed options (default: the script's name), for
        a script whose options choose between campaigns.
    :return: what ``run`` returned.
    """
    path = Path(script).resolve()
    unknown = set(smoke) - set(vars(parser.parse_args([])))
    if unknown:
        raise ValueError(f"smoke names options that the parser does not have: {sorted(unknown)}")
    parser.add_argument(
        "--results-dir",
        type=Path,
        default=None,
        help=f"folder for {path.stem}.md (default: benchmarks/results/, except for --smoke runs)",
    )
    parser.add_argument("--smoke", action="store_true", help=f"tiny sizes, to check that it runs: {_options(smoke)}")
    given = sys.argv[1:] if argv is None else list(argv)
    if parser.parse_args(given).smoke:
        parser.set_defaults(**smoke)
    args = vars(parser.parse_args(given))
    results_dir, is_smoke = args.pop("results_dir"), args.pop("smoke")
    name = path.stem if stem is None else stem(args)
    if results_dir is None and argv is None and not is_smoke:
        results_dir = RESULTS_DIR
    command = shlex.join([Path(sys.executable).name, sys.argv[0] if argv is None else _relative(path), *given])
    stamp = Stamp.now(path.parent, command, results_dir)
    buffer = io.StringIO()
    start = time.perf_counter()
    if "results_dir" in inspect.signature(run).parameters:
        args["results_dir"] = None if results_dir is None else Path(results_dir)
    with contextlib.redirect_stdout(_Tee(sys.stdout, buffer)):
        result = run(**args)
    if results_dir is not None:
        written = write(Path(results_dir) / f"{name}.md", path, stamp, time.perf_counter() - start, buffer.getvalue(), name)
        print(f"\nwrote {written}")
    elif argv is None:
        print("\n(no results file: a --smoke run writes one only with --results-dir)")
    return result


@dataclasses.dataclass(frozen=True)
class Stamp:
    """Where and how a results file was made."""

    date: str  # UTC, to the minute
    commit: str  # short hash, "+dirty" or "unknown" (see the module docstring)
    cores: str  # os.cpu_count() and the usable ones
    versions: str  # Python and numpy
    machine: str  # platform.platform()
    command: str  # the command line that made the file
    cpu: str = ""  # cpu_check(): how fast the cores run, alone and all at once

    @classmethod
    def now(cls, where: Path, command: str, results_dir: Path | None = None) -> Stamp:
        """The stamp of a run starting now from the checkout that holds ``where``."""
        date = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M")
        return cls(date, git_commit(where, results_dir), cores(), versions(), platform.platform(), command, cpu_check())

    def lines(self, wall_seconds: float) -> list[str]:
        """The stamp and the run's wall time as a markdown list."""
        return [
            f"- date (UTC): {self.date}",
            f"- commit: {self.commit}",
            f"- cores: {self.cores}",
            f"- versions: {self.versions}",
            f"- platform: {self.machine}",
            f"- cpu check: {self.cpu}",
            f"- command: `{self.command}`",
            f"- wall time: {wall_seconds:.0f} s",
        ]


def write(target: Path, script: Path, stamp: Stamp, wall_seconds: float, body: str, title: str | None = None) -> Path:
    """Write ``target``: a title (default: the script's name), ``stamp`` and ``body`` (what the run printed); replaces
    the file in one step."""
    target.parent.mkdir(parents=True, exist_ok=True)
    text = "\n".join(
        [
            f"# {title or script.stem}",
            "",
            f"Written by `{_relative(script)}`; running it again rewrites this file.",
            "",
            *stamp.lines(wall_seconds),
            "",
            body.strip("\n"),
            "",
        ]
    )
    partial = target.with_name(f".{target.name}.partial")
    partial.write_text(text)
    partial.replace(target)
    return target


def git_commit(where: Path, results_dir: Path | None = None) -> str:
    """Short hash of HEAD of the checkout holding ``where``, ``+dirty`` if a tracked file (outside the results
    folders) differs from it; ``unknown`` outside git."""
    try:
        top = Path(_git(where, "rev-parse", "--show-toplevel"))
        commit = _git(where, "rev-parse", "--short", "HEAD")
        excluded = {RESULTS_DIR} | ({Path(results_dir).resolve()} if results_dir is not None else set())
        pathspecs = [f":(top,exclude){p.relative_to(top).as_posix()}" for p in excluded if p.is_relative_to(top)]
        changes = _git(where, "status", "--porcelain", "--untracked-files=no", "--", ":/", *pathspecs)
    except (OSError, subprocess.CalledProcessError, subprocess.TimeoutExpired):
        return "unknown"
    return commit + ("+dirty" if changes else "")


def cores() -> str:
    """``os.cpu_count()`` and, where the platform has it, the cores this process may run on."""
    text = f"{os.cpu_count()} (os.cpu_count())"
    if hasattr(os, "sched_getaffinity"):
        text += f", {len(os.sched_getaffinity(0))} usable (os.sched_getaffinity)"
    return text


#: the fixed work of :func:`cpu_check`: a pure-Python loop (no library, so it measures the cores, not a build)
_LOOP = """import time
t = time.perf_counter()
s = 0
for i in range(1_000_000):
    s += i * i
print(time.perf_counter() - t)"""


def cpu_check() -> str:
    """The seconds a fixed loop takes in one process, and the throughput of one such process per usable core run at
    once, in units of the lone one: what "N cores" delivered when the file was written (a virtual machine's cores
    may share physical ones, or a background job may hold some), so that figures from two machines can be compared."""
    n = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1
    alone = _loop_seconds(1)[0]
    together = sum(alone / seconds for seconds in _loop_seconds(n))
    return f"{alone:.2f} s for a fixed loop in one process; {n} at once: {together:.1f}x one process's throughput"


def _loop_seconds(processes: int) -> list[float]:
    """The loop's seconds in each of ``processes`` interpreters started together."""
    runs = [subprocess.Popen([sys.executable, "-c", _LOOP], stdout=subprocess.PIPE, text=True) for _ in range(processes)]
    return [float(run.communicate(timeout=120)[0]) for run in runs]


def versions() -> str:
    return f"Python {platform.python_version()}, numpy {np.__version__}"


def _git(where: Path, *args: str) -> str:
    done = subprocess.run(["git", *args], cwd=where, capture_output=True, text=True, check=True, timeout=30)
    return done.stdout.strip()


def _relative(path: Path) -> str:
    """``path`` relative to the repository root (the folder above ``benchmarks/``), else as it is."""
    root = Path(__file__).resolve().parent.parent
    return path.relative_to(root).as_posix() if path.is_relative_to(root) else str(path)


def _options(values: Mapping[str, Any]) -> str:
    def show(name: str, value: Any) -> str:
        option = "--" + name.replace("_", "-")
        if isinstance(value, bool):
            return option if value else ""
        return f"{option} {' '.join(map(str, value)) if isinstance(value, (list, tuple)) else value}"

    return " ".join(filter(None, (show(name, value) for name, value in values.items()))) or "(none)"


class _Tee(io.TextIOBase):
    """A text stream that writes to two others: the terminal and the buffer the results file is made from."""

    def __init__(self, first: io.TextIOBase, second: io.TextIOBase) -> None:
        self._streams = (first, second)

    def write(self, text: str) -> int:
        for stream in self._streams:
            stream.write(text)
        return len(text)

    def flush(self) -> None:
        for stream in self._streams:
            stream.flush()
