"""Environment stepping speed: steps/s and agent-steps/s with pre-sampled random actions.

    python benchmarks/env_step.py [--steps 5000] [--repeats 5] [--scenarios paper open urban] [--smoke] [--results-dir DIR]

Prints one markdown table and writes it to ``benchmarks/results/env_step.md`` (see ``report.py``); each figure is the
median of ``--repeats`` timed runs (episodes are reset as they end, resets included in the time).
"""

from __future__ import annotations

import argparse
import statistics
import sys
from pathlib import Path

import pursuit_env
from pursuit_env import checks

sys.path.insert(0, str(Path(__file__).resolve().parent))  # report.py beside this file, also when it is loaded by path
import report
from anchors import time_parallel


def measure(scenario: str, steps: int, evader_policy: str | None, seed: int = 0) -> tuple[float, int]:
    """(seconds for ``steps`` steps, number of agents)."""
    env = pursuit_env.parallel_env(scenario, evader_policy=evader_policy)
    rate = time_parallel(env, steps, low=-1.0, seed=seed)
    return steps / rate, len(env.possible_agents)


def run(steps: int = 5000, repeats: int = 5, scenarios: tuple[str, ...] = ("paper", "open", "urban")) -> None:
    """Print the table: each scenario with random actions for every agent, and with the scripted ``hide`` evader."""
    checks.integer("steps", steps, 1)
    checks.integer("repeats", repeats, 1)
    print("| scenario | evader | agents | steps/s | agent-steps/s | us/step |")
    print("|---|---|---|---|---|---|")
    for scenario in scenarios:
        for evader in (None, "hide"):
            runs = [measure(scenario, steps, evader, seed) for seed in range(repeats)]
            seconds = statistics.median(t for t, _ in runs)
            agents = runs[0][1]
            rate = steps / seconds
            label = "agent (random actions)" if evader is None else f"scripted `{evader}`"
            print(f"| {scenario} | {label} | {agents} | {rate:,.0f} | {rate * agents:,.0f} | {1e6 / rate:.0f} |")


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=5000)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--scenarios", nargs="+", default=["paper", "open", "urban"])
    report.main(__file__, parser, run, argv, smoke={"steps": 20, "repeats": 1, "scenarios": ["paper"]})


if __name__ == "__main__":
    main()
