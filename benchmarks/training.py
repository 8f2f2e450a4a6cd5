"""PPO training speed against each opponent (env steps per second of ``model.learn``, rollouts and updates).

    python benchmarks/training.py [--steps 8192] [--quick] [--repeats 3] [--opponents NAME ...] [--smoke]
                                  [--results-dir DIR]

Rows: the evader learning against each pursuer policy: on one batched ``EvaderVecEnv`` of 16 worlds (the reference
steps all 16 teams in one call), or on ``EvaderEnv`` copies in ``SubprocVecEnv`` workers or in one process (against
the reference also four workers on the two cores, which smooths the lock-step stalls); and the
pursuers learning with parameter sharing (``SharedPursuersVecEnv``; a step there is one pursuer-step, so a world
step counts n).  Torch runs one thread per process.  Each row first learns for one rollout
(not timed: worker start-up, the first compilation of the cvxpy problems), then times ``model.learn`` over the
steps that follow (rollouts and updates, as in a long run: 8192 steps are four rollouts and updates of the 16-world
rows; a row of one rollout is as much timing noise as signal).  Each row is measured ``--repeats`` times (a fresh
model and fresh workers each time) and the median is printed, with the range.  The table is written to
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


def measure(
    side: str, opponent: str, n_envs: int, steps: int, action_mode: str = "direct", subprocess: bool = True,
    batched: bool = False,
) -> float:  # fmt: skip
    import stable_baselines3 as sb3
    import torch

    torch.set_num_threads(1)
    with tempfile.TemporaryDirectory() as tmp:
        venv = build_env(side, "paper", opponent, n_envs, 0, Path(tmp), action_mode, {}, subprocess, batched)
        try:
            n_steps = max(16, min(256, steps // venv.num_envs))
            model = sb3.PPO("MlpPolicy", venv, n_steps=n_steps, batch_size=64, seed=0, device="cpu", verbose=0)
            model.learn(n_steps * venv.num_envs)  # warm-up, not timed
            warm = model.num_timesteps
            start = time.perf_counter()
            tracker = _batched_tracker(venv)
            solves = tracker.total_solves if tracker is not None else 0
            model.learn(steps, reset_num_timesteps=False)
            elapsed = time.perf_counter() - start
            done = model.num_timesteps - warm
            if tracker is not None:
                pursuer_steps = done * len(tracker.altitudes)
                SOLVES[(opponent, n_envs)] = (tracker.total_solves - solves) / pursuer_steps
            return done / elapsed
        finally:
            venv.close()


#: RMPC solves per pursuer-step of the last timed run of each batched reference row, by (opponent, worlds)
SOLVES: dict[tuple[str, int], float] = {}


def _batched_tracker(venv):
    """The reference's tracker inside a batched ``EvaderVecEnv`` (under SB3's monitor), or None."""
    inner = getattr(venv, "venv", venv)
    opponent = getattr(inner, "opponent", None) if getattr(inner, "batched", False) else None
    return getattr(opponent, "tracker", None)


def run(steps: int = 8192, quick: bool = False, repeats: int = 3, opponents: tuple[str, ...] | None = None) -> None:
    """Print the table: a row per (learner, opponent, worlds, processes, action mode); ``opponents`` picks rows."""
    checks.integer("steps", steps, 1)
    checks.integer("repeats", repeats, 1)
    steps = steps // 4 if quick else steps
    rows = [  # (learner, opponent, worlds, action mode, worker processes, one batched EvaderVecEnv)
        ("evader", "greedy", 16, "direct", False, True),
        ("evader", "reference", 16, "direct", False, True),
        ("evader", "greedy", 2, "direct", True, False),
        ("evader", "greedy", 1, "direct", False, False),
        ("evader", "nominal_mpc", 2, "direct", True, False),
        ("evader", "reference", 2, "direct", True, False),
        ("evader", "reference", 4, "direct", True, False),
        ("evader", "reference", 1, "direct", False, False),
        ("pursuers", "flee", 8, "direct", False, False),
        ("pursuers", "hide", 2, "waypoint", False, False),
    ]
    print(f"PPO (MlpPolicy, n_steps <= 256, batch 64), `paper`, about {steps} steps per row\n")
    print("| learner | opponent | worlds | env | action mode | env steps/s | range (runs) | RMPC solves per pursuer-step |")
    print("|---|---|---|---|---|---|---|---|")
    for side, opponent, n_envs, mode, subprocess, batched in rows:
        if opponents is not None and opponent not in opponents:
            continue
        budget = steps if opponent != "nominal_mpc" and mode == "direct" else max(min(256, steps), steps // 4)
        rates = [measure(side, opponent, n_envs, budget, mode, subprocess, batched) for _ in range(repeats)]
        env = _env_name(side, n_envs, subprocess, batched)
        spread = f"{min(rates):,.0f}-{max(rates):,.0f} ({len(rates)})"
        solves = f"{SOLVES[(opponent, n_envs)]:.4f}" if batched and (opponent, n_envs) in SOLVES else ""
        print(f"| {side} | {opponent} | {n_envs} | {env} | {mode} | {statistics.median(rates):,.0f} | {spread} | {solves} |")


def _env_name(side: str, n_envs: int, subprocess: bool, batched: bool) -> str:
    """How the row's worlds are stepped: one batched VecEnv, worker processes, or copies in one process."""
    if side == "pursuers":
        return "SharedPursuersVecEnv"
    if batched:
        return "EvaderVecEnv"
    return f"{n_envs} SubprocVecEnv workers" if subprocess and n_envs > 1 else f"{n_envs} DummyVecEnv copies"


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=8192)
    parser.add_argument("--quick", action="store_true", help="a quarter of the steps")
    parser.add_argument("--repeats", type=int, default=3, help="measurements per row (the median is printed)")
    parser.add_argument("--opponents", nargs="+", default=None, help="only the rows against these opponents")
    report.main(__file__, parser, run, argv, smoke={"steps": 32, "repeats": 1, "opponents": ["greedy", "hide"]})


if __name__ == "__main__":
    main()
