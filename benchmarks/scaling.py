"""Scaling out on Ray: distributed evaluation (episodes/s serial and with 1 and 2 Ray workers) and RLlib PPO
training against the reference (env steps/s with 0, 1 and 2 env runners).

    python benchmarks/scaling.py [--episodes 40] [--max-steps 100] [--workers 1 2] [--pursuers reference]
                                 [--evader waypoints] [--scenario paper] [--runners 0 1 2] [--iterations 3]
                                 [--train-batch-size 2000] [--rllib-max-steps 400] [--sections NAME ...] [--smoke]
                                 [--results-dir DIR]

Writes ``benchmarks/results/scaling.md`` (see ``report.py``): one markdown section per entry of ``SECTIONS``.  A
section is a function of keyword options (it gets those of the command line that it names) returning
``(markdown, numbers)``; a new one (e.g. RLlib PPO env-steps/s with 0, 1 and 2 env runners) is a function in its
own module, registered in ``SECTIONS`` with its options added in ``main``.  ``rllib``: ``rllib_scaling.py``.

``evaluation``: ``train.evaluate.evaluate`` on the same seeded episodes serially (this process) and as Ray tasks
with each ``--workers`` count, in one Ray started here with as many CPUs as the largest count.  Set-up is left out
of every timing (Ray's start; each process's imports, JIT caches and policy set-up: a 2-step episode in this process
and on every worker comes first), so the rates are those of a long run.  Each Ray report is checked against
the serial one (every field outside the ``controller_ms_*`` wall times).  The per-worker rate is the rate with one
worker; what a cluster of N cores would reach is N times that, an estimate that assumes every core runs one worker
at that rate (no shared-memory or network contention), not a measurement.
"""

from __future__ import annotations

import argparse
import functools
import inspect
import os
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from pursuit_env import checks
from train import distributed
from train.evaluate import evaluate

sys.path.insert(0, str(Path(__file__).resolve().parent))  # report.py beside this file, also when it is loaded by path
import report

TIMING = "controller_ms"  # the report fields that are wall times (everything else is the same on every run)


def _same(a: dict[str, Any], b: dict[str, Any]) -> bool:
    """Whether two ``pursuit-eval`` reports agree outside the wall-time fields."""
    drop = lambda d: {k: v for k, v in d.items() if not k.startswith(TIMING)}  # noqa: E731
    return (a["config"], drop(a["aggregate"]), [drop(e) for e in a["episodes"]], a["featured"]) == (
        b["config"],
        drop(b["aggregate"]),
        [drop(e) for e in b["episodes"]],
        b["featured"],
    )


def evaluation(
    episodes: int = 40,
    max_steps: int = 100,
    workers: tuple[int, ...] = (1, 2),
    pursuers: str = "reference",
    evader: str = "waypoints",
    scenario: str = "paper",
) -> tuple[str, dict[str, Any]]:
    """Distributed evaluation: episodes/s and env steps/s serially and with each count of Ray workers."""
    checks.integer("episodes", episodes, 1)
    for count in workers:
        checks.integer("workers", count, 1)
    args = {"pursuers": pursuers, "evader": evader, "scenario": scenario, "max_steps": max_steps}
    _warm_up(args, [0])
    start = time.perf_counter()
    serial, _ = evaluate(**args, episodes=episodes)
    rows = [("serial (this process)", 0, serial, time.perf_counter() - start)]
    with distributed.session(workers=max(workers)):
        _warm_up_workers(args, max(workers))
        for count in workers:
            start = time.perf_counter()
            spread, _ = evaluate(**args, episodes=episodes, distributed=distributed.RayOptions(workers=count))
            rows.append((f"Ray, {count} worker{'s' * (count > 1)}", count, spread, time.perf_counter() - start))
    lines = [
        f"`{pursuers}` against `{evader}` on `{scenario}`: {episodes} episodes (seeds 0..{episodes - 1}), at most "
        f"{max_steps} steps each; Ray in this process (chunks of consecutive episodes per task, "
        f"{distributed.TASKS_PER_WORKER} tasks per worker)",
        "",
        "| run | Ray workers | env steps | wall (s) | episodes/s | env steps/s | speed-up | report equals serial |",
        "|---|---|---|---|---|---|---|---|",
    ]
    numbers: dict[str, Any] = {}
    base = episodes / rows[0][3]
    for name, count, result, wall in rows:
        steps = sum(e["steps"] for e in result["episodes"])
        rate = episodes / wall
        same = _same(result, serial)
        numbers[name] = {"episodes_per_s": rate, "steps_per_s": steps / wall, "wall_s": wall, "same": same}
        lines.append(
            f"| {name} | {count or '-'} | {steps} | {wall:.1f} | {rate:.3f} | {steps / wall:.1f} | {rate / base:.2f} | "
            f"{'yes' if same else 'NO'} |"
        )
    name, fewest, _, _ = min(rows[1:], key=lambda row: row[1])
    per_worker = {key: numbers[name][key] / fewest for key in ("episodes_per_s", "steps_per_s")}
    numbers["per_worker"] = per_worker
    lines += [
        "",
        f"Per-worker rate ({name}{f', divided by {fewest}' if fewest > 1 else ''}): "
        f"{per_worker['episodes_per_s']:.3f} episodes/s, {per_worker['steps_per_s']:.1f} env steps/s. Estimate, not "
        f"a measurement: a cluster of N cores, one worker per core, would run about N x "
        f"{per_worker['episodes_per_s']:.3f} episodes/s (e.g. {64 * per_worker['episodes_per_s']:.1f} on 64 cores), "
        "as long as every chunk of episodes takes about as long and the driver keeps up.",
    ]
    return "\n".join(lines), numbers


def _warm_up(args: dict[str, Any], items: list) -> list[int]:
    """A 2-step evaluation (the imports, the JIT caches, the policy's set-up), then a second's wait; the pid."""
    evaluate(**{**args, "max_steps": 2}, episodes=1)
    time.sleep(1.0)
    return [os.getpid() for _ in items]


def _warm_up_workers(args: dict[str, Any], count: int, tries: int = 10) -> None:
    """Warm up ``count`` Ray workers: ``count`` tasks at once until as many distinct worker processes have run one."""
    seen: set[int] = set()
    for _ in range(tries):
        seen.update(distributed.map_chunks(functools.partial(_warm_up, args), range(count), workers=count, chunk=1))
        if len(seen) >= count:
            return
    raise RuntimeError(f"only {len(seen)} of {count} Ray workers started in {tries} rounds")


def rllib(
    runners: tuple[int, ...] = (0, 1, 2), iterations: int = 3, train_batch_size: int = 2000, rllib_max_steps: int = 400
) -> tuple[str, dict[str, Any]]:
    """RLlib PPO env steps/s against the reference, by number of env runners (``rllib_scaling.py``)."""
    import rllib_scaling

    text, rates = rllib_scaling.measure_scaling(tuple(runners), iterations, train_batch_size, rllib_max_steps)
    return text, {"env_steps_per_s": {str(n): rate for n, rate in rates.items()}}


#: The sections of scaling.md, in order: name -> function of keyword options returning (markdown, numbers).
SECTIONS: dict[str, Callable[..., tuple[str, dict[str, Any]]]] = {"evaluation": evaluation, "rllib": rllib}


def run(sections: tuple[str, ...] | list[str] = tuple(SECTIONS), **options: Any) -> dict[str, dict[str, Any]]:
    """Run the named sections, print each under a heading, return their numbers by section name.  Each section
    gets the ``options`` its function names."""
    results = {}
    for name in sections:
        checks.choice("sections", name, tuple(SECTIONS))
        function = SECTIONS[name]
        accepted = inspect.signature(function).parameters
        text, numbers = function(**{k: v for k, v in options.items() if k in accepted})
        doc = (function.__doc__ or name).strip().splitlines()[0].rstrip(".")
        print(f"## {name}: {doc}\n\n{text}\n")
        results[name] = numbers
    return results


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--sections", nargs="+", default=list(SECTIONS), choices=list(SECTIONS))
    parser.add_argument("--episodes", type=int, default=40, help="evaluation: episodes per run")
    parser.add_argument("--max-steps", type=int, default=100, help="evaluation: steps per episode at most")
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2], help="evaluation: Ray worker counts")
    parser.add_argument("--pursuers", default="reference", help="evaluation: pursuer policy")
    parser.add_argument("--evader", default="waypoints", help="evaluation: scripted evader")
    parser.add_argument("--scenario", default="paper", help="evaluation: scenario")
    parser.add_argument("--runners", type=int, nargs="+", default=[0, 1, 2], help="rllib: env runner counts, a row each")
    parser.add_argument("--iterations", type=int, default=3, help="rllib: timed PPO iterations per row")
    parser.add_argument("--train-batch-size", type=int, default=2000, help="rllib: env steps per iteration")
    parser.add_argument("--rllib-max-steps", type=int, default=400, help="rllib: episode length")
    # the smoke size runs each path once (2 workers and remote env runners: tests/test_distributed.py)
    smoke = {"episodes": 2, "max_steps": 5, "workers": [1], "runners": [0], "iterations": 1}
    smoke |= {"train_batch_size": 64, "rllib_max_steps": 20}
    return report.main(__file__, parser, run, argv, smoke=smoke)


if __name__ == "__main__":
    main()
