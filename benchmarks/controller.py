"""Reference controller cost per env step, split by stage, and the real-time factor.

    python benchmarks/controller.py [--episodes 3] [--steps 300] [--evaders waypoints hide] [--skip-formulations]
                                    [--smoke] [--results-dir DIR]

Table 1: for each re-solve mode and evader, the controller's wall time per env step (3 pursuers) split into
coverage (reachable set, Lloyd, Hungarian, projection), planning (Algorithm 1 without its SDPs), the safety-ellipsoid
SDPs, and the RMPC; RMPC solves per step; the real-time factor dt / (time per step); pursuer-steps inside zones; and
the episodes that ended in a capture, with the mean time to it.  Episode ``k`` uses seed ``k`` in every row, so the
two re-solve modes meet the same worlds.  Table 2 (``benchmarks/rmpc.py --quick``): the fast (scalar multiplier),
paper and vertex formulations for n_delta = 2, 4, 6, 8.  Both are written to ``benchmarks/results/controller.md`` (see
``report.py``).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

import pursuit_env
from baselines import ReferencePursuers
from pursuit_env import checks

sys.path.insert(0, str(Path(__file__).resolve().parent))  # report.py beside this file, also when it is loaded by path
import report
import rmpc as rmpc_benchmark


def profile(resolve: str, evader: str, episodes: int, steps: int) -> dict[str, float]:
    env = pursuit_env.parallel_env("paper", evader_policy=evader, max_steps=steps)
    ctl = ReferencePursuers(env, resolve=resolve)
    sdp_seconds = [0.0]
    real_sdp = ctl.planner.safety_ellipsoid

    def timed_sdp(*args, **kwargs):
        t = time.perf_counter()
        try:
            return real_sdp(*args, **kwargs)
        finally:
            sdp_seconds[0] += time.perf_counter() - t

    ctl.planner.safety_ellipsoid = timed_sdp
    totals = {"coverage": 0.0, "plan": 0.0, "rmpc": 0.0, "total": 0.0}
    n_steps = solves = violations = 0
    per_step, capture_times = [], []
    for seed in range(episodes):
        obs, _ = env.reset(seed=seed)
        ctl.reset()
        while env.agents:
            t = time.perf_counter()
            actions = ctl(obs)
            elapsed = time.perf_counter() - t
            d = ctl.diagnostics
            totals["coverage"] += d["coverage_seconds"]
            totals["plan"] += float(np.sum(d["plan_seconds"]))
            totals["rmpc"] += float(np.sum(d["rmpc_seconds"]))
            totals["total"] += elapsed
            per_step.append(elapsed)
            obs, _, _, _, info = env.step(actions)
            violations += info["pursuer_0"]["pursuers_in_zones"]
            n_steps += 1
            if info["pursuer_0"]["captured"]:
                capture_times.append(env.unwrapped.ground_truth()["time"])
        solves += ctl.solves
    sdp = sdp_seconds[0]
    dt = env.unwrapped.scenario.dt
    mean = totals["total"] / n_steps
    return {
        "coverage_ms": 1e3 * totals["coverage"] / n_steps,
        "plan_ms": 1e3 * (totals["plan"] - sdp) / n_steps,
        "sdp_ms": 1e3 * sdp / n_steps,
        "rmpc_ms": 1e3 * totals["rmpc"] / n_steps,
        "total_ms": 1e3 * mean,
        "p95_ms": 1e3 * float(np.percentile(per_step, 95)),
        "solves_per_step": solves / n_steps,
        "realtime": dt / mean,
        "violations": violations,
        "steps": n_steps,
        "captures": len(capture_times),
        "episodes": episodes,
        "capture_time": f"{np.mean(capture_times):.1f}" if capture_times else "n/a",
    }


def run(
    episodes: int = 3, steps: int = 300, evaders: tuple[str, ...] = ("waypoints", "hide"), skip_formulations: bool = False
) -> None:
    """Print Table 1 (a row per re-solve mode and evader) and, unless ``skip_formulations``, Table 2."""
    checks.integer("episodes", episodes, 1)
    checks.integer("steps", steps, 1)
    print(
        f"Reference controller on `paper`, 3 pursuers, {episodes} episodes x {steps} steps per row "
        "(ms per env step, all pursuers)\n"
    )
    print(
        "| resolve | evader | coverage | planning | ellipse SDP | RMPC | total (mean) | total (p95) | RMPC solves/step |"
        " real-time factor | pursuer-steps in zones | captures | mean time to capture (s) |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for resolve in ("every_step", "certified"):
        for evader in evaders:
            r = profile(resolve, evader, episodes, steps)
            print(
                f"| {resolve} | {evader} | {r['coverage_ms']:.2f} | {r['plan_ms']:.2f} | {r['sdp_ms']:.2f} | "
                f"{r['rmpc_ms']:.2f} | {r['total_ms']:.1f} | {r['p95_ms']:.1f} | {r['solves_per_step']:.2f} | "
                f"{r['realtime']:.2f} | {r['violations']} | {r['captures']}/{r['episodes']} | {r['capture_time']} |"
            )
    if not skip_formulations:
        print()
        rmpc_benchmark.run(quick=True)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--episodes", type=int, default=3)
    parser.add_argument("--steps", type=int, default=300)
    parser.add_argument("--evaders", nargs="+", default=["waypoints", "hide"])
    parser.add_argument("--skip-formulations", action="store_true", help="only the per-stage table")
    smoke = {"episodes": 1, "steps": 20, "evaders": ["hide"], "skip_formulations": True}
    report.main(__file__, parser, run, argv, smoke=smoke)


if __name__ == "__main__":
    main()
