"""Resident memory over a long run: 10^5 env steps (random actions, auto-reset) and a stretch of the reference.

    python benchmarks/memory.py [--steps 100000] [--reference-steps 3000] [--smoke] [--results-dir DIR]

Prints the resident set size at intervals, and writes the table to ``benchmarks/results/memory.md`` (see
``report.py``); a flat column means no leak per step or per episode.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import numpy as np

import pursuit_env
from pursuit_env import checks

sys.path.insert(0, str(Path(__file__).resolve().parent))  # report.py beside this file, also when it is loaded by path
import report


def rss_mib() -> float:
    with open(f"/proc/{os.getpid()}/statm") as handle:
        return int(handle.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


def run(steps: int = 100_000, reference_steps: int = 3000) -> None:
    """Print the RSS every tenth of ``steps`` env steps, then every sixth of ``reference_steps`` reference steps."""
    checks.integer("steps", steps, 1)
    checks.integer("reference_steps", reference_steps, 1)
    print("| run | steps | episodes | RSS (MiB) |")
    print("|---|---|---|---|")
    env = pursuit_env.parallel_env("paper", evader_policy="hide", uncertainty="time_varying", max_steps=300)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    episodes = 0
    every = max(1, steps // 10)
    for k in range(1, steps + 1):
        if not env.agents:
            env.reset()
            episodes += 1
        env.step({a: rng.uniform(-1, 1, 3) for a in env.agents})
        if k % every == 0:
            print(f"| env, random actions | {k:,} | {episodes} | {rss_mib():.1f} |")
    from baselines import ReferencePursuers  # only now, so that the env rows do not count the controller's libraries

    controller = ReferencePursuers(env)
    obs, _ = env.reset(seed=1)
    controller.reset()
    episodes = 0
    every = max(1, reference_steps // 6)
    for k in range(1, reference_steps + 1):
        if not env.agents:
            obs, _ = env.reset()
            controller.reset()
            episodes += 1
        obs, *_ = env.step(controller(obs))
        if k % every == 0:
            print(f"| reference controller | {k:,} | {episodes} | {rss_mib():.1f} |")


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=100_000)
    parser.add_argument("--reference-steps", type=int, default=3000)
    report.main(__file__, parser, run, argv, smoke={"steps": 20, "reference_steps": 6})


if __name__ == "__main__":
    main()
