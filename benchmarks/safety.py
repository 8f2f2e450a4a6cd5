"""Safety campaign: the reference on random maps nobody tuned for, under the harshest model draws.

    python benchmarks/safety.py [--episodes 500] [--max-steps 200] [--workers 2] [--ray [--address ADDR]] [--smoke]
                                [--results-dir DIR]

Episode ``k`` runs on ``random_scenario(k, n_zones=1 + k % 3)`` with uncertainty ``worst`` (k even) or
``time_varying`` (k odd) and the ``hide`` (k % 4 < 2) or ``flee`` evader, episode seed ``k``.  Prints one markdown
table per (uncertainty, evader) and overall: pursuer-steps inside zones (must be 0), minimum clearance, fallbacks by
kind, capture rate, and writes them to ``benchmarks/results/safety.md`` (see ``report.py``).  ``run`` and ``main``
return the totals (a test runs a small slice).  Episodes run in ``--workers`` processes, or with ``--ray`` as Ray
tasks (``train.distributed``: in this process's Ray, or on the cluster at ``--address``, ``--workers`` tasks at once,
default every CPU); the tables do not depend on how.
"""

from __future__ import annotations

import argparse
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

import pursuit_env
from baselines import ReferencePursuers
from pursuit_env import checks
from pursuit_env.geometry import ZoneMap
from pursuit_env.scenarios import random_scenario
from train import distributed

sys.path.insert(0, str(Path(__file__).resolve().parent))  # report.py beside this file, also when it is loaded by path
import report


def episode(k: int, max_steps: int) -> dict:
    uncertainty = "worst" if k % 2 == 0 else "time_varying"
    evader = "hide" if k % 4 < 2 else "flee"
    env = pursuit_env.parallel_env(
        random_scenario(k, n_zones=1 + k % 3), evader_policy=evader, uncertainty=uncertainty, max_steps=max_steps
    )
    controller = ReferencePursuers(env)
    obs, _ = env.reset(seed=k)
    controller.reset()
    inside, clearance, captured, steps = 0, np.inf, False, 0
    scenario = env.unwrapped.scenario
    zones = ZoneMap(scenario.polygons, scenario.sensor_range)
    while env.agents:
        obs, _, _, _, info = env.step(controller(obs))
        positions = env.unwrapped.ground_truth()["pursuer_states"][:, :2]
        inside += int(zones.inside(positions).sum())
        clearance = min(clearance, float(zones.nearest_boundary(positions)[1].min()))
        captured |= info["pursuer_0"]["captured"]
        steps += 1
    return {
        "k": k,
        "uncertainty": uncertainty,
        "evader": evader,
        "inside": inside,
        "clearance": clearance,
        "captured": captured,
        "steps": steps,
        "fallbacks": dict(controller.fallbacks),
    }


def _job(args: tuple[int, int]) -> dict:
    return episode(*args)


def _jobs(jobs: list[tuple[int, int]]) -> list[dict]:
    """A Ray task's chunk of episodes."""
    return [episode(*job) for job in jobs]


def run(
    episodes: int = 500, max_steps: int = 200, workers: int | None = None, ray: bool = False, address: str | None = None
) -> dict:
    """Run episodes ``0 .. episodes - 1`` in ``workers`` processes (default 2), or with ``ray`` as Ray tasks,
    ``workers`` at once (default: every CPU of Ray; ``address`` joins a cluster); print the tables, return the
    overall totals."""
    checks.integer("episodes", episodes, 1)
    checks.integer("max_steps", max_steps, 1)
    on_ray = distributed.options(ray, address, workers)
    if workers is None and on_ray is None:
        workers = 2
    if workers is not None:
        checks.integer("workers", workers, 1)
    start = time.perf_counter()
    jobs = [(k, max_steps) for k in range(episodes)]
    if on_ray is not None:
        results = on_ray.map(_jobs, jobs)
    elif workers > 1:
        with ProcessPoolExecutor(workers) as pool:
            results = list(pool.map(_job, jobs, chunksize=4))
    else:
        results = [_job(j) for j in jobs]
    wall = time.perf_counter() - start
    where = f"{workers} workers" if on_ray is None else on_ray.describe()
    print(
        f"Reference (certified re-solve) on {episodes} random maps, at most {max_steps} steps each; "
        f"{sum(r['steps'] for r in results):,} env steps in {wall:.0f} s with {where}\n"
    )
    print(
        "| uncertainty | evader | episodes | pursuer-steps in zones | min clearance (m) | capture rate |"
        " fallbacks (planner / previous gain / back-off / hover) |"
    )
    print("|---|---|---|---|---|---|---|")
    groups: dict[tuple[str, str], list[dict]] = {}
    for r in results:
        groups.setdefault((r["uncertainty"], r["evader"]), []).append(r)
    groups[("all", "all")] = results
    totals = {}
    for (uncertainty, evader), rows in groups.items():
        kinds = {k: sum(r["fallbacks"][k] for r in rows) for k in ("planner", "previous_gain", "backoff", "hover")}
        summary = {
            "episodes": len(rows),
            "inside": sum(r["inside"] for r in rows),
            "min_clearance": min(r["clearance"] for r in rows),
            "capture_rate": float(np.mean([r["captured"] for r in rows])),
            "fallbacks": kinds,
        }
        totals[f"{uncertainty}/{evader}"] = summary
        print(
            f"| {uncertainty} | {evader} | {summary['episodes']} | {summary['inside']} | {summary['min_clearance']:.3f} | "
            f"{summary['capture_rate']:.2f} | {kinds['planner']} / {kinds['previous_gain']} / {kinds['backoff']} / "
            f"{kinds['hover']} |"
        )
    return totals["all/all"]


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--episodes", type=int, default=500)
    parser.add_argument("--max-steps", type=int, default=200)
    parser.add_argument("--workers", type=int, default=None, help="processes (default 2), or with --ray tasks at once")
    distributed.add_arguments(parser, workers=None)
    return report.main(__file__, parser, run, argv, smoke={"episodes": 2, "max_steps": 20, "workers": 1})


if __name__ == "__main__":
    main()
