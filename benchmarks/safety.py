"""Safety campaign: the reference on random maps nobody tuned for, under the harshest model draws or a plant outside
its model.

    python benchmarks/safety.py [--episodes 500] [--max-steps 200] [--workers 2] [--ray [--address ADDR]] [--smoke]
                                [--results-dir DIR]
    python benchmarks/safety.py --dynamics nonlinear --wind-mean 1 0.5 0 --wind-gust 0.5 [--settings FILE ...]

Episode ``k`` runs on ``random_scenario(k, n_zones=1 + k % 3)`` with the ``hide`` (k % 4 < 2) or ``flee`` evader,
episode seed ``k``; on the linear plant (default) with uncertainty ``worst`` (k even) or ``time_varying`` (k odd),
on the nonlinear one (``--dynamics nonlinear`` and the other plant options, ``pursuit_env.quadrotor``) with the
plant as given.  Prints one markdown table per (uncertainty or plant, evader) and overall: pursuer-steps inside zones,
minimum clearance, fallbacks by kind, capture rate, and writes them to ``benchmarks/results/safety.md``
(``safety_nonlinear.md`` for the nonlinear plant; see ``report.py``).

``--settings FILE`` (identified settings, ``baselines.settings``; repeatable): each adds a run of the same episodes
with the file's box and controller keywords after the run with the scenario's default box.  The plant is the file's
(plant options on the command line must agree with it).  ``run`` and ``main`` return the totals of the last run
(a test runs a small slice).  Episodes run in ``--workers`` processes, or with ``--ray`` as Ray tasks
(``train.distributed``: in this process's Ray, or on the cluster at ``--address``, ``--workers`` tasks at once,
default every CPU); the tables do not depend on how.
"""

from __future__ import annotations

import argparse
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

import pursuit_env
from baselines import ReferencePursuers
from baselines.settings import Settings, add_plant_arguments, plant_overrides
from pursuit_env import checks
from pursuit_env.geometry import ZoneMap
from pursuit_env.scenarios import random_scenario
from train import distributed

sys.path.insert(0, str(Path(__file__).resolve().parent))  # report.py beside this file, also when it is loaded by path
import report

FALLBACKS = ("planner", "previous_gain", "backoff", "hover")


def episode(k: int, max_steps: int, fields: dict[str, Any] | None = None, controller: dict[str, Any] | None = None) -> dict:
    """Episode ``k`` with the scenario ``fields`` (plant and box) and the ``ReferencePursuers`` keywords ``controller``."""
    fields = dict(fields or {})
    nonlinear = fields.get("dynamics") == "nonlinear"
    uncertainty = "nonlinear" if nonlinear else ("worst" if k % 2 == 0 else "time_varying")
    if not nonlinear:
        fields["uncertainty"] = uncertainty
    evader = "hide" if k % 4 < 2 else "flee"
    env = pursuit_env.parallel_env(random_scenario(k, n_zones=1 + k % 3), evader_policy=evader, max_steps=max_steps, **fields)
    pursuers = ReferencePursuers(env, **(controller or {}))
    obs, _ = env.reset(seed=k)
    pursuers.reset()
    inside, clearance, captured, steps = 0, np.inf, False, 0
    scenario = env.unwrapped.scenario
    zones = ZoneMap(scenario.polygons, scenario.sensor_range)
    while env.agents:
        obs, _, _, _, info = env.step(pursuers(obs))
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
        "fallbacks": dict(pursuers.fallbacks),
    }


def _job(args: tuple) -> dict:
    return episode(*args)


def _jobs(jobs: list[tuple]) -> list[dict]:
    """A Ray task's chunk of episodes."""
    return [episode(*job) for job in jobs]


def configurations(plant: dict[str, Any], settings: list[Path] | None) -> list[tuple[str, dict, dict]]:
    """``(title, scenario fields, controller keywords)`` of each run: the default box, then each settings file's."""
    files = [(path, Settings.load(path)) for path in settings or []]
    for path, found in files:
        clash = {k: v for k, v in plant.items() if k in found.plant and found.plant[k] != v}
        if clash:
            raise ValueError(f"--settings {path} was identified on another plant: {found.plant}, not {clash}")
    base = {**(files[0][1].plant if files else {}), **plant}
    runs = [("default box", base, {})]
    for path, found in files:
        title = f"identified: {path.name} (zone_margin {found.controller.get('zone_margin', 0.0):.3f} m)"
        runs.append((title, {**base, **found.scenario}, dict(found.controller)))
    return runs


def _table(results: list[dict]) -> dict:
    """Print the table of ``results`` and return the overall totals."""
    print(
        "| uncertainty | evader | episodes | pursuer-steps in zones | min clearance (m) | capture rate |"
        " fallbacks (planner / previous gain / back-off / hover) |"
    )
    print("|---|---|---|---|---|---|---|")
    groups: dict[tuple[str, str], list[dict]] = {}
    for r in results:
        groups.setdefault((r["uncertainty"], r["evader"]), []).append(r)
    groups[("all", "all")] = results
    summary: dict = {}
    for (uncertainty, evader), rows in groups.items():
        kinds = {k: sum(r["fallbacks"][k] for r in rows) for k in FALLBACKS}
        summary = {
            "episodes": len(rows),
            "inside": sum(r["inside"] for r in rows),
            "min_clearance": min(r["clearance"] for r in rows),
            "capture_rate": float(np.mean([r["captured"] for r in rows])),
            "fallbacks": kinds,
        }
        print(
            f"| {uncertainty} | {evader} | {summary['episodes']} | {summary['inside']} | {summary['min_clearance']:.3f} | "
            f"{summary['capture_rate']:.2f} | {' / '.join(str(kinds[k]) for k in FALLBACKS)} |"
        )
    return summary  # the last group is ("all", "all")


def run(
    episodes: int = 500,
    max_steps: int = 200,
    workers: int | None = None,
    ray: bool = False,
    address: str | None = None,
    settings: list[Path] | None = None,
    **plant: Any,
) -> dict:
    """Run episodes ``0 .. episodes - 1`` per configuration (:func:`configurations`) in ``workers`` processes (default
    2), or with ``ray`` as Ray tasks, ``workers`` at once (default: every CPU of Ray; ``address`` joins a cluster);
    print the tables, return the overall totals of the last configuration.  ``plant``: the plant options (scenario
    fields, ``None`` for the scenario's)."""
    checks.integer("episodes", episodes, 1)
    checks.integer("max_steps", max_steps, 1)
    on_ray = distributed.options(ray, address, workers)
    if workers is None and on_ray is None:
        workers = 2
    if workers is not None:
        checks.integer("workers", workers, 1)
    runs = configurations(plant_overrides(plant), settings)
    totals: dict = {}
    for title, fields, controller in runs:
        start = time.perf_counter()
        jobs = [(k, max_steps, fields, controller) for k in range(episodes)]
        if on_ray is not None:
            results = on_ray.map(_jobs, jobs)
        elif workers > 1:
            with ProcessPoolExecutor(workers) as pool:
                results = list(pool.map(_job, jobs, chunksize=4))
        else:
            results = [_job(j) for j in jobs]
        wall = time.perf_counter() - start
        if len(runs) > 1 or fields:
            plant_text = ", ".join(f"{k} = {v}" for k, v in fields.items() if k != "uncertainty_delta") or "linear"
            print(f"### {title}\n\nplant: {plant_text}\n")
        where = f"{workers} workers" if on_ray is None else on_ray.describe()
        print(
            f"Reference (certified re-solve) on {episodes} random maps, at most {max_steps} steps each; "
            f"{sum(r['steps'] for r in results):,} env steps in {wall:.0f} s with {where}\n"
        )
        totals = _table(results)
        print()
    return totals


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--episodes", type=int, default=500)
    parser.add_argument("--max-steps", type=int, default=200)
    parser.add_argument("--workers", type=int, default=None, help="processes (default 2), or with --ray tasks at once")
    distributed.add_arguments(parser, workers=None)
    parser.add_argument("--settings", type=Path, nargs="+", default=None, help="identified settings files (TOML)")
    add_plant_arguments(parser)
    return report.main(__file__, parser, run, argv, smoke={"episodes": 2, "max_steps": 20, "workers": 1}, stem=_stem)


def _stem(args: dict[str, Any]) -> str:
    """The results file's name: ``safety`` for the linear plant, ``safety_nonlinear`` otherwise."""
    plant = plant_overrides(args)
    files = [Settings.load(path).plant for path in args.get("settings") or []]
    nonlinear = plant.get("dynamics", files[0].get("dynamics") if files else None) == "nonlinear"
    return "safety_nonlinear" if nonlinear else "safety"


if __name__ == "__main__":
    main()
