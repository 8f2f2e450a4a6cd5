"""The reference alone over many worlds: world-steps per second of ``EvaderVecEnv`` against ``reference`` and
``greedy``, with random evader actions, and how often the reference solves.

    python benchmarks/batched_reference.py [--worlds 64] [--steps 300] [--warmup 20] [--seed 0] [--smoke]
                                           [--results-dir DIR]

Both rows step the same ``EvaderVecEnv("paper", n_envs=worlds)`` with the same uniformly random evader actions (no
learner), so the difference is the pursuer controller: ``greedy`` (a few array operations) or the reference, whose
teams are stepped together (``ReferencePursuers(n_worlds=...)``).  Episodes end and restart as in training (the
starts included).  The reference row also gives the RMPC solves per pursuer-step over the timed steps.  Written to
``benchmarks/results/batched_reference.md`` (see ``report.py``).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from pursuit_env import checks
from train.views import EvaderVecEnv

sys.path.insert(0, str(Path(__file__).resolve().parent))  # report.py beside this file, also when it is loaded by path
import report


def measure(opponent: str, worlds: int, steps: int, warmup: int, seed: int) -> tuple[float, float | None]:
    """``(world-steps per second, RMPC solves per pursuer-step or None)`` of ``steps`` timed steps."""
    venv = EvaderVecEnv("paper", n_envs=worlds, opponent=opponent)
    venv.seed(seed)
    venv.reset()
    rng = np.random.default_rng(seed)
    actions = rng.uniform(-1.0, 1.0, (warmup + steps, worlds, 2)).astype(np.float32)
    for k in range(warmup):
        venv.step(actions[k])
    tracker = venv.opponent.tracker if venv.batched else None
    solves = tracker.total_solves if tracker is not None else 0
    start = time.perf_counter()
    for k in range(warmup, warmup + steps):
        venv.step(actions[k])
    elapsed = time.perf_counter() - start
    per_pursuer = None
    if tracker is not None:
        per_pursuer = (tracker.total_solves - solves) / (steps * worlds * len(venv.names))
    return steps * worlds / elapsed, per_pursuer


def run(worlds: int = 64, steps: int = 300, warmup: int = 20, seed: int = 0) -> None:
    """Print the table: one row per opponent, and the reference's cost relative to greedy's."""
    checks.integer("worlds", worlds, 1)
    checks.integer("steps", steps, 1)
    checks.integer("warmup", warmup, 0)
    print(f"`EvaderVecEnv('paper', n_envs={worlds})`, random evader actions, {steps} timed steps after {warmup}\n")
    print("| opponent | world-steps/s | RMPC solves per pursuer-step |")
    print("|---|---|---|")
    rates = {}
    for opponent in ("greedy", "reference"):
        rates[opponent], per_pursuer = measure(opponent, worlds, steps, warmup, seed)
        solves = "" if per_pursuer is None else f"{per_pursuer:.4f}"
        print(f"| {opponent} | {rates[opponent]:,.0f} | {solves} |")
    print(f"\nThe reference costs {rates['greedy'] / rates['reference']:.1f}x greedy's world-step time.")


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--worlds", type=int, default=64)
    parser.add_argument("--steps", type=int, default=300)
    parser.add_argument("--warmup", type=int, default=20)
    parser.add_argument("--seed", type=int, default=0)
    report.main(__file__, parser, run, argv, smoke={"worlds": 2, "steps": 3, "warmup": 1})


if __name__ == "__main__":
    main()
