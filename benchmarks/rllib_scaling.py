"""RLlib PPO training speed against the reference, by number of env runners (env steps per second).

    python benchmarks/rllib_scaling.py [--runners 0 1 2] [--iterations 3] [--train-batch-size 2000] [--smoke]
                                       [--results-dir DIR]

The evader learns on ``EvaderEnv`` with the reference flying the pursuers inside the env (``pursuit-train rllib
--mode evader``), PPO on RLlib's new API stack with the CLI's defaults (10 epochs of 128-step minibatches, 64x64
networks) except the batch size.  Each row builds a fresh Algorithm on one Ray started here, trains one iteration
untimed (runner start-up, the first compilation of the reference's problems), then times ``--iterations``
iterations (sampling and updates, as in a long run): env steps sampled over wall seconds.  With 0 runners the driver
samples and learns in turn; with N runners N processes sample in parallel while the learner (in the driver) waits,
so the per-runner rate is what each added core contributes while sampling dominates.  ``measure_scaling`` returns
the table (markdown) for other scripts to include.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from pursuit_env import checks
from train import rllib_train

sys.path.insert(0, str(Path(__file__).resolve().parent))  # report.py beside this file, also when it is loaded by path
import report


def measure(num_env_runners: int, iterations: int, train_batch_size: int, max_steps: int, opponent: str) -> float:
    """Env steps per second of ``iterations`` PPO iterations after an untimed one (Ray must be running)."""
    run = rllib_train.run_config(
        "evader", "paper", opponent, 0, "direct", train_batch_size, min(128, train_batch_size), 10, 3e-4, (64, 64),
        {"max_steps": max_steps},
    )  # fmt: skip
    algo = rllib_train.ppo_config(run, num_env_runners).build_algo()
    try:
        algo.train()  # warm-up, not timed
        steps = 0
        start = time.perf_counter()
        for _ in range(iterations):
            steps += int(algo.train()["env_runners"]["num_env_steps_sampled"])
        return steps / (time.perf_counter() - start)
    finally:
        algo.stop()


def measure_scaling(
    runners: Sequence[int] = (0, 1, 2),
    iterations: int = 3,
    train_batch_size: int = 2000,
    max_steps: int = 400,
    opponent: str = "reference",
) -> str:
    """The markdown table: a row per number of env runners (env steps/s, per runner, speed-up over the first row)."""
    checks.integer("iterations", iterations, 1)
    checks.integer("train_batch_size", train_batch_size, 2)
    checks.integer("max_steps", max_steps, 1)
    for n in runners:
        checks.integer("runners", n, 0)
    import torch

    torch.set_num_threads(1)
    rates = {}
    with rllib_train.ray_session(num_cpus=max(os.cpu_count() or 1, *runners)):
        for n in runners:
            rates[n] = measure(n, iterations, train_batch_size, max_steps, opponent)
    first = rates[runners[0]]
    lines = [
        f"RLlib PPO, evader against `{opponent}` inside the env, `paper`, batch {train_batch_size} env steps, "
        f"{iterations} timed iterations per row, {os.cpu_count()} cores",
        "",
        "| env runners | env steps/s | per runner | speed-up |",
        "|---|---|---|---|",
    ]
    for n, rate in rates.items():
        per_runner = f"{rate / n:.0f}" if n else "n/a (the driver samples)"
        lines.append(f"| {n} | {rate:.0f} | {per_runner} | {rate / first:.2f}x |")
    return "\n".join(lines)


def run(runners: list[int], iterations: int, train_batch_size: int, max_steps: int, opponent: str) -> str:
    table = measure_scaling(tuple(runners), iterations, train_batch_size, max_steps, opponent)
    print(table)
    return table


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--runners", type=int, nargs="+", default=[0, 1, 2], help="env runner counts, one row each")
    parser.add_argument("--iterations", type=int, default=3, help="timed iterations per row")
    parser.add_argument("--train-batch-size", type=int, default=2000, help="env steps per iteration")
    parser.add_argument("--max-steps", type=int, default=400, help="episode length")
    parser.add_argument("--opponent", default="reference", help="the pursuer policy inside the env")
    return parser


def main(argv: list[str] | None = None) -> str:
    smoke = {"runners": [0, 1], "iterations": 1, "train_batch_size": 128, "max_steps": 30}
    return report.main(__file__, build_parser(), run, argv, smoke=smoke)


if __name__ == "__main__":
    main()
