"""Env stepping speed side by side with MPE2 and VMAS, in one process run (needs the ``bench`` extra).

    pip install -e ".[bench]" -c constraints.txt
    python benchmarks/anchors.py [--repeats 5] [--steps 3000] [--batched-steps 200] [--worlds 1024] [--smoke]
                                 [--results-dir DIR]

Rows (pre-sampled random actions, auto-reset included, median of ``--repeats`` timed runs), written to
``benchmarks/results/anchors.md`` (see ``report.py``):

- MPE2 ``simple_tag_v4`` parallel env: 1 good agent, 3 adversaries, 2 obstacles, continuous actions (``--steps``);
- VMAS ``simple_tag`` on the CPU: 1 world (a tenth of ``--steps``) and ``--worlds`` worlds batched
  (``--batched-steps``);
- pursuit-env ``paper``: the ParallelEnv (3 pursuers + evader, ``--steps``), and the simulation core with ``--worlds``
  worlds batched (``--batched-steps``; ``Simulation.step`` + ``observe``, the code under ``SharedPursuersVecEnv`` /
  ``EvaderVecEnv``).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

import pursuit_env
from pursuit_env import checks
from pursuit_env.simulator import Simulation

sys.path.insert(0, str(Path(__file__).resolve().parent))  # report.py beside this file, also when it is loaded by path
import report


def time_parallel(env, steps: int, low: float, seed: int = 0) -> float:
    """Steps/s of a PettingZoo ParallelEnv with pre-sampled uniform actions in [low, 1] (resets included)."""
    env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    pre = {a: rng.uniform(low, 1, (steps, *env.action_space(a).shape)).astype(np.float32) for a in env.possible_agents}
    start = time.perf_counter()
    for k in range(steps):
        if not env.agents:
            env.reset()
        env.step({a: pre[a][k] for a in env.agents})
    return steps / (time.perf_counter() - start)


def mpe2_parallel(steps: int) -> float:
    from mpe2 import simple_tag_v4

    env = simple_tag_v4.parallel_env(num_good=1, num_adversaries=3, num_obstacles=2, continuous_actions=True, max_cycles=200)
    return time_parallel(env, steps, low=0.0)  # MPE's continuous actions live in [0, 1]


def vmas_batched(steps: int, n_worlds: int) -> float:
    import torch
    import vmas

    env = vmas.make_env("simple_tag", num_envs=n_worlds, device="cpu", continuous_actions=True, seed=0, max_steps=200)
    env.reset()
    shapes = [env.get_agent_action_size(agent) for agent in env.agents]
    pre = [[torch.rand(n_worlds, size) * 2 - 1 for size in shapes] for _ in range(16)]
    start = time.perf_counter()
    for k in range(steps):
        _, _, dones, _ = env.step(pre[k % 16])
        if dones.any():
            for i in torch.nonzero(dones).flatten().tolist():
                env.reset_at(i)
    return steps * n_worlds / (time.perf_counter() - start)


def ours_parallel(steps: int) -> float:
    return time_parallel(pursuit_env.parallel_env("paper"), steps, low=-1.0)


def ours_batched(steps: int, n_worlds: int) -> float:
    scenario = pursuit_env.load_scenario("paper")
    sim = Simulation(scenario, n_worlds=n_worlds)
    sim.reset(seeds=list(range(n_worlds)))
    rng = np.random.default_rng(0)
    pursuers = rng.uniform(-1, 1, (16, n_worlds, scenario.n_pursuers, 3))
    evaders = rng.uniform(-1, 1, (16, n_worlds, 2))
    start = time.perf_counter()
    for k in range(steps):
        outcome = sim.step(pursuers[k % 16], evaders[k % 16])
        sim.observe()
        done = np.flatnonzero(outcome.terminated | outcome.truncated)
        if len(done):
            sim.reset(worlds=done)
    return steps * n_worlds / (time.perf_counter() - start)


def run(repeats: int = 5, steps: int = 3000, batched_steps: int = 200, worlds: int = 1024) -> None:
    """Print the table: each row's median rate over ``repeats`` runs, and its ratio to MPE2 and to batched VMAS."""
    checks.integer("repeats", repeats, 1)
    checks.integer("steps", steps, 1)
    checks.integer("batched_steps", batched_steps, 1)
    checks.integer("worlds", worlds, 1)
    rows = [
        ("MPE2 simple_tag_v4, parallel, 4 agents", 4, lambda: mpe2_parallel(steps)),
        ("VMAS simple_tag, CPU, 1 world", 4, lambda: vmas_batched(max(1, steps // 10), 1)),
        (f"VMAS simple_tag, CPU, {worlds:,} worlds", 4, lambda: vmas_batched(batched_steps, worlds)),
        ("pursuit-env paper, ParallelEnv, 4 agents", 4, lambda: ours_parallel(steps)),
        (f"pursuit-env paper, core, {worlds:,} worlds", 4, lambda: ours_batched(batched_steps, worlds)),
    ]
    results = {}
    for name, agents, measure in rows:
        results[name] = (statistics.median(measure() for _ in range(repeats)), agents)
    mpe = results[rows[0][0]][0]
    vmas_batch = results[rows[2][0]][0]
    print(f"Median of {repeats} runs, pre-sampled random actions, one process\n")
    print(f"| env | world-steps/s | agent-steps/s | vs MPE2 | vs VMAS {worlds:,} |")
    print("|---|---|---|---|---|")
    for name, (rate, agents) in results.items():
        print(f"| {name} | {rate:,.0f} | {rate * agents:,.0f} | {rate / mpe:.2f}x | {rate / vmas_batch:.2f}x |")


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--steps", type=int, default=3000, help="steps of the single envs (VMAS on 1 world: a tenth)")
    parser.add_argument("--batched-steps", type=int, default=200, help="steps of the batched runs")
    parser.add_argument("--worlds", type=int, default=1024, help="worlds of the batched runs")
    report.main(__file__, parser, run, argv, smoke={"repeats": 1, "steps": 20, "batched_steps": 5, "worlds": 8})


if __name__ == "__main__":
    main()
