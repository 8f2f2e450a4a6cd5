"""The learned adversary on ``paper_escape``: a PPO evader trained against the reference, learned waypoint-mode
pursuers, and where the reference lets the evader through.

    python benchmarks/adversary.py [--evader-steps N] [--pursuer-steps N] [--round-steps N]
        [--episodes 200] [--pursuer-episodes N] [--probe-episodes N] [--max-steps 400] [--workers 2] [--cache DIR]
        [--out runs/adversary] [--smoke] [--results-dir DIR]      (every size: see DEFAULTS and --help)

1. The evader.  A switching policy (``train.switch``): each step the network chooses between ``dash``'s run for a
   goal (of the scripted evaders the one that escapes the reference most) and hiding in the zone; its untrained
   network runs everywhere, so training starts at ``dash`` and the learned evader is measured against it on equal
   terms.  PPO with gSDE exploration (``train.curriculum``) on a 16-world
   ``EvaderVecEnv``: ``--greedy-steps`` against ``greedy`` (0 by default), ``--critic-steps`` against ``reference``
   with the policy frozen (the critic's warm-up), ``--evader-steps`` against ``reference``.  Training reward: the reach-avoid
   outcome alone (escape +10, capture -10; the scenario's distance and zone terms, which pay for holding out, off),
   potential-based shaping toward the nearest goal (``--shaping`` per metre) and ``--step-cost`` per step (time
   counts).  Every ``--probe-every`` steps the model plays ``--probe-episodes`` validation seeds against the
   reference: the learning curve; the learned evader is the best probe of the reference stage (early stopping on the
   validation seeds).
2. The test: the learned evader and every scripted evader against ``reference``, ``reference_minimax``,
   ``reference_goal`` and ``uniform_perimeter`` on ``--episodes`` test seeds, with 95 % Wilson intervals.  Seeds:
   test 10,000 on, validation 20,000 on, the pursuers' demonstrations 30,000 on; training worlds start from seeds 0-15 (and
   100-107 for the pursuers) and go on with their own streams.
3. Where: the exits the escapes took, where and when the evader last left the zone, how far the nearest pursuer was
   then; a figure of the escapes.
4. The pursuers: one shared network in waypoint mode (a target point per pursuer, flown by the reference's safe inner
   loop), cloned from the reference's targets on ``--pursuer-demo-episodes`` demonstrations against ``hide_dash``,
   then PPO with gSDE exploration (after ``--pursuer-critic-steps`` of the critic alone) for ``--pursuer-steps``
   pursuer-steps against ``hide_dash`` and a round of ``--round-steps`` against the learned evader, probed against
   ``hide_dash``; reward: the reach-avoid outcome alone, as the evader's.  The untrained network, both learned
   teams, ``greedy`` and the reference against every evader on the first ``--pursuer-episodes`` test seeds.

Episodes are ``--max-steps`` long (400, ``pursuit-eval``'s default).  Rows of named policies on both sides (the
scripted evaders against the fixed pursuers) depend on no training: with ``--cache DIR`` each chunk of their episodes
is kept there and read back by later runs, which name the commits the episodes ran at (clear it when a policy
changes).  Models go to ``--out`` (git-ignored), each side with its ``run.json``: with ``--resume`` a side
finished there with the same sizes is read back, not trained again (``adversary_training.py``).  Writes
``benchmarks/results/adversary.md`` and the figures ``adversary_evader_curve.png``, ``adversary_pursuer_curve.png``,
``adversary_escapes.png`` beside it.
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any

import numpy as np

import pursuit_env
from pursuit_env import checks
from pursuit_env.evaders import EVADER_POLICIES

sys.path.insert(0, str(Path(__file__).resolve().parent))  # report.py beside this file, also when it is loaded by path
import report
from adversary_training import (
    BASE, DEMONSTRATION_SEED, EVADER_PPO, EVADER_WORLDS, PURSUER_PPO, PURSUER_WORLDS, SCENARIO, _ppo, train_evader,
    train_pursuers,
)  # fmt: skip

TEST_SEED, VALIDATION_SEED = 10_000, 20_000
COVERAGE_VARIANTS = ("reference", "reference_minimax", "reference_goal", "uniform_perimeter")
SCRIPTED = tuple(sorted(EVADER_POLICIES))
LEARNED_EVADER = "learned evader"
CHUNK = 25  # seeds per evaluation job (and worlds stepped together in it)


# ---------------------------------------------------------------------------------------------- evaluation jobs
def _job(pursuers: str, evader: str, seeds: list[int], max_steps: int, record: bool) -> list[dict[str, Any]]:
    """Episodes of one chunk of seeds as plain data for the cache and the process pool: outcome, counts, how it left
    the zone (``_features``) and with ``record`` the paths (as lists)."""
    import torch

    from pursuit_env.geometry import ZoneMap
    from train.batch_eval import run_episodes

    torch.set_num_threads(1)  # a learned policy's small network: one thread, the other core for the other worker
    scenario = pursuit_env.load_scenario(SCENARIO)
    zones = ZoneMap(scenario.polygons, scenario.sensor_range)
    episodes = run_episodes(pursuers, evader, SCENARIO, seeds, len(seeds), len(seeds), max_steps=max_steps)
    rows = []
    for e in episodes:
        row = {k: getattr(e, k) for k in ("seed", "outcome", "steps", "time", "goal", "zone_steps", "hidden_steps")}
        row.update(_features(e, scenario, zones))
        if record:
            row["evader_path"] = e.evader_path.round(4).tolist()
            row["pursuer_paths"] = e.pursuer_paths.round(4).tolist()
        rows.append(row)
    return rows


def _cache_file(cache: Path, pursuers: str, evader: str, seeds: list[int], max_steps: int) -> Path:
    return cache / f"{pursuers}-{evader}-seed{seeds[0]}-n{len(seeds)}-steps{max_steps}.json"


def evaluate_pairs(
    pairs: list[tuple[str, str]], seeds: list[int], max_steps: int, workers: int, cache: Path | None,
    commits: set[str], record: set[tuple[str, str]] = frozenset(),
) -> dict[tuple[str, str], list[dict[str, Any]]]:  # fmt: skip
    """Each ``(pursuers, evader)`` pair's episodes on ``seeds``, in chunks of ``CHUNK`` seeds run in ``workers``
    processes.  Pairs of two names are read from and written to ``cache`` (their commits go to ``commits``); pairs
    with a saved model always run.  Pairs in ``record`` keep their paths."""
    chunks = [seeds[k : k + CHUNK] for k in range(0, len(seeds), CHUNK)]
    commit = report.git_commit(Path(__file__).resolve().parent, cache)
    jobs = [(pair, chunk) for pair in pairs for chunk in chunks]
    found: dict[int, list[dict]] = {}

    def cacheable(pair: tuple[str, str]) -> bool:
        return cache is not None and not any(str(p).endswith(".zip") for p in pair) and pair not in record

    for k, (pair, chunk) in enumerate(jobs):
        path = _cache_file(cache, *pair, chunk, max_steps) if cacheable(pair) else None
        if path is not None and path.is_file():
            data = json.loads(path.read_text())
            found[k] = data["episodes"]
            commits.add(data["commit"])
    todo = [k for k in range(len(jobs)) if k not in found]
    if todo:
        commits.add(commit)

    def keep(k: int, rows: list[dict]) -> None:
        found[k] = rows
        pair, chunk = jobs[k]
        if cacheable(pair):
            cache.mkdir(parents=True, exist_ok=True)
            _cache_file(cache, *pair, chunk, max_steps).write_text(json.dumps({"commit": commit, "episodes": rows}))

    arguments = {k: (*jobs[k][0], jobs[k][1], max_steps, jobs[k][0] in record) for k in todo}
    if workers > 1 and len(todo) > 1:
        with ProcessPoolExecutor(workers) as pool:
            futures = {pool.submit(_job, *arguments[k]): k for k in todo}
            for future in as_completed(futures):
                keep(futures[future], future.result())
    else:
        for k in todo:
            keep(k, _job(*arguments[k]))
    results: dict[tuple[str, str], list[dict]] = {pair: [] for pair in pairs}
    for k, (pair, _) in enumerate(jobs):
        results[pair].extend(found[k])
    return results


# ---------------------------------------------------------------------------------------------- statistics
def wilson(successes: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """The 95 % Wilson score interval of a rate."""
    if n == 0:
        return 0.0, 1.0
    p = successes / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return max(0.0, centre - half), min(1.0, centre + half)


def rate(episodes: list[dict], outcome: str = "escaped") -> str:
    """``0.53 [0.46, 0.60]``: the rate of ``outcome`` and its 95 % interval."""
    hits = sum(e["outcome"] == outcome for e in episodes)
    low, high = wilson(hits, len(episodes))
    return f"{hits / len(episodes):.3f} [{low:.2f}, {high:.2f}]"


def escape_rate(episodes: list[dict]) -> float:
    return sum(e["outcome"] == "escaped" for e in episodes) / len(episodes)


def paired_difference(a: list[dict], b: list[dict], z: float = 1.96) -> tuple[int, int, float, float]:
    """Two evaders' escapes on the same seeds: ``(only_a, only_b, difference, half_width)``, the episodes where only
    ``a`` (only ``b``) escaped and the difference of the escape rates with the half-width of its 95 % interval (the
    paired normal interval: the seeds' shared luck cancels)."""
    if [e["seed"] for e in a] != [e["seed"] for e in b]:
        raise ValueError("paired episodes must be on the same seeds, in the same order")
    n = len(a)
    only_a = sum(x["outcome"] == "escaped" and y["outcome"] != "escaped" for x, y in zip(a, b, strict=True))
    only_b = sum(y["outcome"] == "escaped" and x["outcome"] != "escaped" for x, y in zip(a, b, strict=True))
    difference = (only_a - only_b) / n
    half = z * math.sqrt(max(only_a + only_b - n * difference**2, 0.0)) / n
    return only_a, only_b, difference, half


# ---------------------------------------------------------------------------------------------- where it escapes
def _features(e: Any, scenario: Any, zones: Any) -> dict[str, Any]:
    """How an episode went, from its paths: where and when the evader last left a zone (None if it never hid) and the
    nearest pursuer's distance then."""
    hidden = zones.inside(e.evader_path)
    left = np.flatnonzero(hidden[:-1] & ~hidden[1:]) + 1
    if not len(left):
        return {"emerged_at": None, "emerged_time": None, "emergence_gap": None}
    k = int(left[-1])
    gap = float(np.linalg.norm(e.pursuer_paths[k] - e.evader_path[k], axis=-1).min())
    return {"emerged_at": e.evader_path[k].round(4).tolist(), "emerged_time": k * scenario.dt, "emergence_gap": gap}


def edge_label(point: list[float], scenario: Any) -> str:
    """The zone edge nearest to ``point``, named by the side it faces and its line: ``east x=0.90``."""
    from shapely.geometry import LineString, Point

    best, label = math.inf, "?"
    for poly in scenario.polygons:
        ring = np.asarray(poly.exterior.coords)
        for a, b in itertools.pairwise(ring):
            d = LineString([a, b]).distance(Point(point))
            if d < best:
                mid, direction = (a + b) / 2, b - a
                normal = np.array([direction[1], -direction[0]])
                if poly.contains(Point(mid + 1e-3 * normal / np.linalg.norm(normal))):
                    normal = -normal
                horizontal = abs(normal[0]) > abs(normal[1])
                side = ("east" if normal[0] > 0 else "west") if horizontal else ("north" if normal[1] > 0 else "south")
                best, label = d, f"{side} x={a[0]:.2f}" if horizontal else f"{side} y={a[1]:.2f}"
    return label


def where_table(results: dict[tuple[str, str], list[dict]], pairs: list[tuple[str, str]], names: dict[str, str]) -> None:
    """Per pair: escapes through each exit, the share that hid first, when it left the zone, the nearest pursuer then
    and the zone edges it left by (the three most used)."""
    scenario = pursuit_env.load_scenario(SCENARIO)
    print("| evader | pursuers | escapes | left exit | right exit | hid first | left the zone at (s) | nearest pursuer "
          "then (m) | zone edges left by (escapes) |")  # fmt: skip
    print("|---|---|---|---|---|---|---|---|---|")
    for pursuers, evader in pairs:
        escapes = [e for e in results[(pursuers, evader)] if e["outcome"] == "escaped"]
        hid = [e for e in escapes if e["emerged_at"] is not None]
        edges: dict[str, int] = {}
        for e in hid:
            label = edge_label(e["emerged_at"], scenario)
            edges[label] = edges.get(label, 0) + 1
        top = ", ".join(f"{k} ({v})" for k, v in sorted(edges.items(), key=lambda kv: -kv[1])[:3]) or "-"
        mean = lambda xs: f"{np.mean(xs):.1f}" if xs else "-"  # noqa: E731
        gaps = [e["emergence_gap"] for e in hid]
        print(
            f"| {names.get(evader, evader)} | {pursuers} | {len(escapes)} | {sum(e['goal'] == 0 for e in escapes)} | "
            f"{sum(e['goal'] == 1 for e in escapes)} | {len(hid)} | {mean([e['emerged_time'] for e in hid])} | "
            f"{'-' if not gaps else f'{np.mean(gaps):.2f}'} | {top} |"
        )


def plot_escapes(episodes: list[dict], compare: list[dict], path: Path, title: str) -> None:
    """Left: a few recorded episodes of the learned evader (escapes solid, captures dotted), the pursuers faint.
    Right: where every escaping evader left the zone, coloured by the exit it took, the compared evader's in grey."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.patches import Polygon as PolygonPatch

    scenario = pursuit_env.load_scenario(SCENARIO)
    fig = Figure(figsize=(11, 4.4), dpi=110)
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, 2)
    colours = ("tab:blue", "tab:orange")
    for ax in axes:
        for poly in scenario.polygons:
            ax.add_patch(PolygonPatch(np.asarray(poly.exterior.coords), closed=True, fc="0.8", ec="0.4"))
        for k, goal in enumerate(scenario.goal_regions):
            ax.add_patch(PolygonPatch(np.asarray(goal.exterior.coords), closed=True, fc="#b8e0b8", ec=colours[k]))
        xmin, ymin, xmax, ymax = scenario.arena
        ax.set_xlim(xmin, xmax)
        ax.set_ylim(ymin, ymax)
        ax.set_aspect("equal")
        ax.set_xlabel("x [m]")
    shown = [e for e in episodes if e["outcome"] == "escaped"][:6] + [e for e in episodes if e["outcome"] != "escaped"][:2]
    for e in shown:
        path_xy = np.asarray(e["evader_path"])
        pursuers = np.asarray(e["pursuer_paths"])
        for i in range(pursuers.shape[1]):
            axes[0].plot(pursuers[:, i, 0], pursuers[:, i, 1], color="0.5", lw=0.5, alpha=0.5)
        style = "-" if e["outcome"] == "escaped" else ":"
        colour = colours[e["goal"]] if e["goal"] is not None else "tab:red"
        axes[0].plot(path_xy[:, 0], path_xy[:, 1], style, color=colour, lw=1.4)
        axes[0].plot(*path_xy[0], "o", color=colour, ms=4)
    axes[0].set_title(f"{title}: {len(shown)} test episodes (dotted: not escaped; grey: pursuers)", fontsize=8)
    for e in compare:
        if e["outcome"] == "escaped" and e["emerged_at"] is not None:
            axes[1].plot(*e["emerged_at"], "x", color="0.45", ms=4)
    for e in episodes:
        if e["outcome"] == "escaped" and e["emerged_at"] is not None:
            axes[1].plot(*e["emerged_at"], "o", color=colours[e["goal"]], ms=4, alpha=0.7)
    axes[1].set_title("where escapes left the zone (dots: learned, by exit; x: hide_dash)", fontsize=8)
    fig.tight_layout()
    fig.savefig(path)


def plot_curve(probes: list[Any], lines: dict[str, float], stages: list[str], path: Path, ylabel: str) -> None:
    """The learning curve (validation escape rate against training steps), stage starts dotted and named, reference
    rates of other policies on the same seeds dashed."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(6.4, 3.8), dpi=110)
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    ax.plot([p.timesteps for p in probes], [p.escape_rate for p in probes], "o-", color="tab:red", ms=3, label="learned")
    start = 0  # a stage starts where the one before it ended (its last probe)
    for k, name in enumerate(stages):
        steps = [p.timesteps for p in probes if p.stage == k]
        if not steps:
            continue
        if k:
            ax.axvline(start, color="0.6", ls=":", lw=1)
        ax.text(start, 0.98, f" vs {name}", fontsize=7, va="top", rotation=90)
        start = max(steps)
    for k, (label, value) in enumerate(lines.items()):
        ax.axhline(value, ls="--", lw=1, color=f"C{k}", label=label)
    ax.set_ylim(0, 1)
    ax.set_xlabel("training steps (SB3 steps; pursuer-steps for the pursuers)")
    ax.set_ylabel(ylabel)
    ax.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    fig.savefig(path)


# ---------------------------------------------------------------------------------------------- the run
#: the budgets and sizes of the committed results (the command line's defaults); ``run`` takes each as a keyword
DEFAULTS: dict[str, int | float] = {
    "greedy_steps": 0, "critic_steps": 0, "evader_steps": 400_000, "pursuer_demo_episodes": 32,
    "pursuer_critic_steps": 20_000, "pursuer_steps": 300_000, "round_steps": 100_000, "episodes": 200,
    "pursuer_episodes": 100, "probe_episodes": 64, "probe_every": 50_000, "pursuer_probe_every": 30_000,
    "shaping": 1.0, "step_cost": 0.02, "max_steps": 400, "rollout": 256, "workers": 2,
}  # fmt: skip
SMOKE = {
    "greedy_steps": 128, "critic_steps": 64, "evader_steps": 128, "pursuer_demo_episodes": 1,
    "pursuer_critic_steps": 48, "pursuer_steps": 96, "round_steps": 48, "episodes": 4, "pursuer_episodes": 2,
    "probe_episodes": 2, "probe_every": 10_000, "pursuer_probe_every": 10_000, "max_steps": 30, "rollout": 8,
    "workers": 1, "cache": None, "out": None,
    "scripted": ["hide_dash"], "variants": ["reference"],
}  # fmt: skip
ZERO_ALLOWED = ("greedy_steps", "critic_steps", "pursuer_demo_episodes", "pursuer_critic_steps")


def run(
    cache: Path | None = None,
    out: Path | None = Path("runs/adversary"),
    scripted: tuple[str, ...] = SCRIPTED,
    variants: tuple[str, ...] = COVERAGE_VARIANTS,
    results_dir: Path | None = None,
    resume: bool = False,
    **sizes: float,
) -> dict[str, Any]:
    """Train both learned sides, evaluate, print the tables, write the figures to ``results_dir`` (if given).

    :param cache: folder of the named pairs' episodes (None: no cache).
    :param out: folder of the models (None: a temporary one).
    :param scripted: the scripted evaders evaluated (``hide_dash`` among them).
    :param variants: the coverage variants evaluated (``reference`` among them).
    :param resume: reuse a side already trained in ``out`` (its ``run.json``) with the same sizes instead of
        training it again.
    :param sizes: any of ``DEFAULTS`` (integers, >= 0 for those in ``ZERO_ALLOWED`` and >= 1 otherwise; ``shaping``
        and ``step_cost`` numbers >= 0).
    """
    unknown = set(sizes) - set(DEFAULTS)
    if unknown:
        raise ValueError(f"unknown sizes {sorted(unknown)}; allowed: {sorted(DEFAULTS)}")
    z = {**DEFAULTS, **sizes}
    for name, value in z.items():
        if name in ("shaping", "step_cost"):
            checks.number(name, value, low=0.0)
        else:
            checks.integer(name, value, low=0 if name in ZERO_ALLOWED else 1)
    checks.integer("rollout", z["rollout"], low=2)
    if z["pursuer_episodes"] > z["episodes"]:
        raise ValueError(f"pursuer_episodes must be <= episodes ({z['episodes']}), got {z['pursuer_episodes']}")
    for name, chosen, allowed, needed in (("scripted", scripted, SCRIPTED, "hide_dash"),
                                          ("variants", variants, COVERAGE_VARIANTS, "reference")):  # fmt: skip
        if needed not in chosen or not set(chosen) <= set(allowed):
            raise ValueError(f"{name} must hold {needed!r} and only names of {list(allowed)}, got {list(chosen)}")
    with tempfile.TemporaryDirectory() as folder:
        where = Path(folder) if out is None else Path(out)
        return _run(z, cache, where, tuple(scripted), tuple(variants), results_dir, resume)


def _run(
    z: dict, cache: Path | None, out: Path, scripted: tuple, variants: tuple, results_dir: Path | None, resume: bool
) -> dict:
    import torch

    torch.set_num_threads(1)  # as pursuit-train; a network's initial weights also depend on the thread count
    started = time.perf_counter()
    max_steps, workers = int(z["max_steps"]), int(z["workers"])
    test = list(range(TEST_SEED, TEST_SEED + int(z["episodes"])))
    validation = list(range(VALIDATION_SEED, VALIDATION_SEED + int(z["probe_episodes"])))
    commits: set[str] = set()
    scenario = pursuit_env.load_scenario(SCENARIO)
    print(f"`{SCENARIO}`, episodes of {max_steps} steps ({max_steps * scenario.dt:.0f} s), uncertainty "
          f"`{scenario.uncertainty}`; test seeds "
          f"{test[0]}-{test[-1]}, validation seeds {validation[0]}-{validation[-1]}, demonstration seeds "
          f"{DEMONSTRATION_SEED} on.\n")  # fmt: skip

    # 1. the evader
    evader_run = train_evader(out, z, validation, resume)
    learned = evader_run["best"][-1].path
    names = {learned: LEARNED_EVADER}
    critic = ["reference (critic only)"] if z["critic_steps"] else []
    evader_stages = (["greedy"] if z["greedy_steps"] else []) + critic + ["reference"]
    print("## The learned evader\n")
    greedy = f"{z['greedy_steps']:,} steps against `greedy`, then " if z["greedy_steps"] else ""
    if z["critic_steps"]:
        greedy += f"{z['critic_steps']:,} steps of the critic alone (the policy frozen: a warm-up on `{BASE}`'s values), then "
    ppo = _describe(_ppo(EVADER_PPO, int(z["rollout"]), EVADER_WORLDS))
    print(f"PPO ({ppo}; MlpPolicy 64x64) on a {EVADER_WORLDS}-world `EvaderVecEnv`, the network's action a switch "
          f"between `{BASE}`'s run for a goal and hiding in the zone (`train.switch`; the first row is the network "
          f"before training, which runs everywhere: `{BASE}`). "
          f"Then PPO: {greedy}{z['evader_steps']:,} steps against `reference`. Reward: escape +10, capture -10 "
          f"(the scenario's distance and zone terms off), {z['shaping']} per metre toward the nearest goal "
          f"(potential-based), -{z['step_cost']} per step; {evader_run['seconds'] / 60:.0f} min of training (probes "
          f"excluded), at commit {evader_run['commit']}. The learned evader is the probe at "
          f"{evader_run['best'][-1].timesteps:,} steps, the best of the `reference` stage on the validation "
          f"seeds.\n")  # fmt: skip
    _curve_table(evader_run["probes"], evader_stages, f"`{BASE}` (before PPO)")

    # 2. the test against the coverage variants
    evaders = [learned, *scripted]
    results = evaluate_pairs([(p, e) for e in evaders for p in variants], test, max_steps, workers, cache, commits,
                             {(p, learned) for p in variants})  # fmt: skip
    print(f"\n## Escape rate on {len(test)} test seeds (95 % Wilson interval)\n")
    print("| evader | " + " | ".join(f"vs `{p}`" for p in variants) + " | captured by `reference` | held by `reference` |")
    print("|---|" + "---|" * (len(variants) + 2))
    for e in evaders:
        ref = results[("reference", e)]
        cells = [rate(results[(p, e)]) for p in variants] + [rate(ref, "captured"), rate(ref, "held")]
        print(f"| {names.get(e, e)} | " + " | ".join(cells) + " |")
    best_scripted = max(scripted, key=lambda e: escape_rate(results[("reference", e)]))
    mine, theirs = escape_rate(results[("reference", learned)]), escape_rate(results[("reference", best_scripted)])
    only_mine, only_theirs, difference, half = paired_difference(results[("reference", learned)],
                                                                 results[("reference", best_scripted)])  # fmt: skip
    print(f"\nAgainst `reference`: the learned evader escapes {mine:.3f}, the best scripted evader (`{best_scripted}`) "
          f"{theirs:.3f}: {'higher' if mine > theirs else 'NOT higher'}. Paired on the same seeds: the learned evader "
          f"escapes in {only_mine} episodes where `{best_scripted}` does not, `{best_scripted}` in {only_theirs} where "
          f"the learned one does not; difference {difference:+.3f} ± {half:.3f} (95 %).")  # fmt: skip

    # 3. where
    print("\n## Where the reference lets it through\n")
    shown = [*((p, learned) for p in variants), *dict.fromkeys([("reference", best_scripted), ("reference", "hide_dash")])]
    where_table(results, shown, names)
    baseline = evaluate_pairs([("reference", best_scripted)], validation, max_steps, workers, cache, commits)

    # 4. the pursuers
    pursuer_run = train_pursuers(out, learned, z, validation, resume)
    teams = {
        "untrained": pursuer_run["untrained"],
        "learned vs hide_dash": pursuer_run["best"][-2].path,
        "after the round": pursuer_run["best"][-1].path,
        "greedy": "greedy",
        "reference": "reference",
    }
    print("\n## The learned pursuers\n")
    errors = pursuer_run["imitation"]
    ppo = _describe(_ppo(PURSUER_PPO, max(2, int(z["rollout"]) // 2), PURSUER_WORLDS * scenario.n_pursuers))
    print(f"PPO ({ppo}), one network for every pursuer (an SB3 "
          f"slot per pursuer of {PURSUER_WORLDS} worlds), waypoint actions flown by the reference's safe inner loop. "
          + (f"Warm start (the first row): the waypoints cloned from `reference`'s targets (the evader while seen, "
             f"the coverage points while it hides) on {z['pursuer_demo_episodes']} demonstration episodes against "
             f"`hide_dash` (action MSE {errors['actions']:.4f}). " if errors else "")
          + (f"The critic alone first, {z['pursuer_critic_steps']:,} pursuer-steps (the policy frozen). "
             if z["pursuer_critic_steps"] else "")
          + f"Then PPO: {z['pursuer_steps']:,} pursuer-steps against `hide_dash`, then {z['round_steps']:,} against "
          f"the learned evader (a round); reward: capture +10, escape -10 (the distance and zone terms off); "
          f"{pursuer_run['seconds'] / 60:.0f} min of training, at "
          f"commit {pursuer_run['commit']}. "
          f"Each team is the best probe of its stage against `hide_dash` on the validation seeds; `untrained` is the "
          f"network before cloning.\n")  # fmt: skip
    pursuer_stages = (["hide_dash (critic only)"] if z["pursuer_critic_steps"] else []) + ["hide_dash", LEARNED_EVADER]
    _curve_table(pursuer_run["probes"], pursuer_stages, "clone (before PPO)")
    seeds = test[: int(z["pursuer_episodes"])]
    team_results = evaluate_pairs([(t, e) for e in evaders for t in teams.values()], seeds, max_steps, workers, cache, commits)
    print(f"\nEscape rate (95 % interval); pursuer-steps in zones; {len(seeds)} test seeds:\n")
    print("| evader | " + " | ".join(f"`{t}`" if t in ("greedy", "reference") else t for t in teams) + " |")
    print("|---|" + "---|" * len(teams))
    for e in evaders:
        cells = [f"{rate(team_results[(t, e)])}; {sum(x['zone_steps'] for x in team_results[(t, e)])}" for t in teams.values()]
        print(f"| {names.get(e, e)} | " + " | ".join(cells) + " |")
    lines = evaluate_pairs([(t, "hide_dash") for t in ("greedy", "reference")], validation, max_steps, workers, cache, commits)
    hd = {label: escape_rate(team_results[(t, "hide_dash")]) for label, t in teams.items()}
    zone = sum(x["zone_steps"] for t in list(teams.values())[:3] for e in evaders for x in team_results[(t, e)])
    better = hd["learned vs hide_dash"] < min(hd["greedy"], hd["untrained"])
    print(f"\nAgainst `hide_dash`: learned {hd['learned vs hide_dash']:.3f} (after the round {hd['after the round']:.3f}), "
          f"untrained {hd['untrained']:.3f}, `greedy` {hd['greedy']:.3f}, `reference` {hd['reference']:.3f}: "
          f"{'fewer' if better else 'NOT fewer'} escapes than `greedy` and the untrained policy; pursuer-steps in "
          f"zones of the three waypoint-mode teams against every evader: {zone}.")  # fmt: skip

    where = f" (cached chunks read from `{report._relative(Path(cache).resolve())}`)" if cache else ""
    print(f"\nEpisodes ran at commits {', '.join(sorted(commits))}{where}; the whole run took "
          f"{(time.perf_counter() - started) / 60:.0f} min.")  # fmt: skip
    if results_dir is not None:
        results_dir.mkdir(parents=True, exist_ok=True)
        scripted_line = {f"{best_scripted} vs reference": escape_rate(baseline[("reference", best_scripted)])}
        plot_curve(evader_run["probes"], scripted_line, evader_stages, results_dir / "adversary_evader_curve.png",
                   "escape rate vs reference (validation seeds)")  # fmt: skip
        team_lines = {f"hide_dash vs {t}": escape_rate(lines[(t, "hide_dash")]) for t in ("greedy", "reference")}
        plot_curve(pursuer_run["probes"], team_lines, pursuer_stages,
                   results_dir / "adversary_pursuer_curve.png", "escape rate of hide_dash (validation seeds)")  # fmt: skip
        plot_escapes(results[("reference", learned)], results[("reference", "hide_dash")],
                     results_dir / "adversary_escapes.png", "learned evader vs reference")  # fmt: skip
        print("\n![learned evader: learning curve](adversary_evader_curve.png)\n")
        print("![where the learned evader escapes](adversary_escapes.png)\n")
        print("![learned pursuers: learning curve](adversary_pursuer_curve.png)")
    return {"evader": mine, "best_scripted": (best_scripted, theirs), "hide_dash": hd, "zone_steps": zone}


def _describe(ppo: dict[str, Any]) -> str:
    return ", ".join(f"{k}={v}" for k, v in ppo.items())


def _curve_table(probes: list[Any], stages: list[str], start: str) -> None:
    print("| steps | stage | escape rate (validation) | capture rate | training time (min) |")
    print("|---|---|---|---|---|")
    for p in probes:
        stage = start if p.stage < 0 else f"vs {stages[p.stage]}"
        print(f"| {p.timesteps:,} | {stage} | {p.escape_rate:.3f} | {p.capture_rate:.3f} | {p.seconds / 60:.1f} |")


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    for name, default in DEFAULTS.items():
        parser.add_argument(f"--{name.replace('_', '-')}", type=type(default), default=default)
    parser.add_argument("--cache", type=_optional_path, default=report.RESULTS_DIR / "adversary_cache",
                        help="keep the named pairs' episodes here and reuse them ('' for none)")  # fmt: skip
    parser.add_argument("--out", type=_optional_path, default=Path("runs/adversary"),
                        help="folder for the trained models ('': a temporary one)")  # fmt: skip
    parser.add_argument("--scripted", nargs="+", default=list(SCRIPTED), help="the scripted evaders evaluated")
    parser.add_argument("--variants", nargs="+", default=list(COVERAGE_VARIANTS), help="the coverage variants evaluated")
    parser.add_argument("--resume", action="store_true",
                        help="reuse a side trained in --out with the same sizes (run.json), not train it")  # fmt: skip
    report.main(__file__, parser, run, argv, smoke=SMOKE)


def _optional_path(text: str) -> Path | None:
    return Path(text) if text else None


if __name__ == "__main__":
    main()
