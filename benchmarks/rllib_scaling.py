"""RLlib PPO training speed against the reference, by number of env runners (env steps per second): the ``rllib``
section of ``benchmarks/scaling.py`` (a module, not a script of its own).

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

import os
import time
from collections.abc import Sequence

from pursuit_env import checks
from train import rllib_train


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
) -> tuple[str, dict[int, float]]:
    """The markdown table (a row per number of env runners: env steps/s, per runner, speed-up over the first row,
    and the estimate for a cluster) and the rates by runner count."""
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
    remote = [n for n in rates if n > 0]
    if remote:
        most = max(remote)
        per = rates[most] / most
        lines += [
            "",
            f"Per-runner rate (with {most} runner{'s' if most > 1 else ''}): {per:.0f} env steps/s. Estimate, not a "
            f"measurement: with N cores sampling (one runner each) a cluster would sample about N x {per:.0f} env "
            f"steps/s (e.g. {64 * per:,.0f} on 64 cores) while sampling dominates the iteration; the learner's update "
            "in the driver does not shrink with N.",
        ]
    return "\n".join(lines), rates
