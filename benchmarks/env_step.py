"""Environment stepping speed: steps/s and agent-steps/s with pre-sampled random actions.

    python benchmarks/env_step.py [--steps 5000] [--repeats 5] [--scenarios paper open urban]

Prints one markdown table; each figure is the median of ``--repeats`` timed runs (episodes are reset as they end,
resets included in the time).
"""

from __future__ import annotations

import argparse
import statistics

from anchors import time_parallel

import pursuit_env


def measure(scenario: str, steps: int, evader_policy: str | None, seed: int = 0) -> tuple[float, int]:
    """(seconds for ``steps`` steps, number of agents)."""
    env = pursuit_env.parallel_env(scenario, evader_policy=evader_policy)
    rate = time_parallel(env, steps, low=-1.0, seed=seed)
    return steps / rate, len(env.possible_agents)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=5000)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--scenarios", nargs="+", default=["paper", "open", "urban"])
    args = parser.parse_args(argv)
    print("| scenario | evader | agents | steps/s | agent-steps/s | us/step |")
    print("|---|---|---|---|---|---|")
    for scenario in args.scenarios:
        for evader in (None, "hide"):
            runs = [measure(scenario, args.steps, evader, seed) for seed in range(args.repeats)]
            seconds = statistics.median(t for t, _ in runs)
            agents = runs[0][1]
            rate = args.steps / seconds
            label = "agent (random actions)" if evader is None else f"scripted `{evader}`"
            print(f"| {scenario} | {label} | {agents} | {rate:,.0f} | {rate * agents:,.0f} | {1e6 / rate:.0f} |")


if __name__ == "__main__":
    main()
