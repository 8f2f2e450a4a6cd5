"""PPO training speed against each opponent (env steps per second of ``model.learn``, rollouts and updates).

    python benchmarks/training.py [--steps 2048] [--quick] [--repeats 1] [--opponents NAME ...] [--smoke]
                                  [--results-dir DIR]

Rows: the evader learning against each pursuer policy (``EvaderEnv`` copies in ``SubprocVecEnv`` workers, or one
process; against the reference also four workers on the two cores, which smooths the lock-step stalls), and the
pursuers learning with parameter sharing (``SharedPursuersVecEnv``; a step there is one pursuer-step, so a world
step counts n).  Torch runs one thread per process.  Each row first learns for one rollout
(not timed: worker start-up, the first compilation of the cvxpy problems), then times ``model.learn`` over the
steps that follow (rollouts and updates, as in a long run).  With ``--repeats N`` each row is measured N times (a
fresh model and fresh workers each time) and the median is printed, with the range.  The table is written to
``benchmarks/results/training.md`` (see ``report.py``).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

from pursuit_env import checks
from train.cli import build_env

sys.path.insert(0, str(Path(__file__).resolve().parent))  # report.py beside this file, also when it is loaded by path
import report


def measure(side: str, opponent: str, n_envs: int, steps: int, action_mode: str = "direct", subprocess: bool = True) -> float:
    import stable_baselines3 as sb3
    import torch

    torch.set_num_threads(1)
    with tempfile.TemporaryDirectory() as tmp:
        venv = build_env(side, "paper", opponent, n_envs, 0, Path(tmp), action_mode, {}, subprocess=subprocess)
        try:
            n_steps = max(16, min(256, steps // venv.num_envs))
            model = sb3.PPO("MlpPolicy", venv, n_steps=n_steps, batch_size=64, seed=0, device="cpu", verbose=0)
            model.learn(n_steps * venv.num_envs)  # warm-up, not timed
            warm = model.num_timesteps
            start = time.perf_counter()
            model.learn(steps, reset_num_timesteps=False)
            elapsed = time.perf_counter() - start
            return (model.num_timesteps - warm) / elapsed
        finally:
            venv.close()


def run(steps: int = 2048, quick: bool = False, repeats: int = 1, opponents: tuple[str, ...] | None = None) -> None:
    """Print the table: a row per (learner, opponent, worlds, processes, action mode); ``opponents`` picks rows."""
    checks.integer("steps", steps, 1)
    checks.integer("repeats", repeats, 1)
    steps = steps // 4 if quick else steps
    rows = [
        ("evader", "greedy", 2, "direct", True),
        ("evader", "greedy", 1, "direct", False),
        ("evader", "nominal_mpc", 2, "direct", True),
        ("evader", "reference", 2, "direct", True),
        ("evader", "reference", 4, "direct", True),
        ("evader", "reference", 1, "direct", False),
        ("pursuers", "flee", 8, "direct", False),
        ("pursuers", "hide", 2, "waypoint", False),
    ]
    print(f"PPO (MlpPolicy, n_steps <= 256, batch 64), `paper`, about {steps} steps per row\n")
    print("| learner | opponent | worlds | processes | action mode | env steps/s | range (runs) |")
    print("|---|---|---|---|---|---|---|")
    for side, opponent, n_envs, mode, subprocess in rows:
        if opponents is not None and opponent not in opponents:
            continue
        budget = steps if opponent != "nominal_mpc" and mode == "direct" else max(min(256, steps), steps // 4)
        rates = [measure(side, opponent, n_envs, budget, mode, subprocess) for _ in range(repeats)]
        processes = n_envs if subprocess and side == "evader" and n_envs > 1 else 1
        spread = f"{min(rates):,.0f}-{max(rates):,.0f} ({len(rates)})"
        print(f"| {side} | {opponent} | {n_envs} | {processes} | {mode} | {statistics.median(rates):,.0f} | {spread} |")


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=2048)
    parser.add_argument("--quick", action="store_true", help="a quarter of the steps")
    parser.add_argument("--repeats", type=int, default=1, help="measurements per row (the median is printed)")
    parser.add_argument("--opponents", nargs="+", default=None, help="only the rows against these opponents")
    report.main(__file__, parser, run, argv, smoke={"steps": 32, "opponents": ["greedy", "hide"]})


if __name__ == "__main__":
    main()
