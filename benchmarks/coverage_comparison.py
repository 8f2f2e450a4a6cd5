"""The reference's coverage rule against the other rules, on the same seeded episodes.

    python benchmarks/coverage_comparison.py [--episodes 50] [--seed 0] [--max-steps 400] [--uncertainty worst]
                                             [--workers 2] [--policies NAME ...] [--evaders NAME ...]

For each evader (`waypoints`, `hide`) and each pursuer policy (`reference`, `reference_lloyd`, `reference_paper`,
`entry_hover`, `uniform_perimeter`, which share the planner and the RMPC and differ only while the evader hides), runs
``--episodes`` episodes with seeds ``--seed``.. through ``train.evaluate`` and prints one markdown table of the
aggregates.  Episodes run in ``--workers`` processes (the results do not depend on it).
"""

from __future__ import annotations

import argparse
import json
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from train.evaluate import evaluate

POLICIES = ("reference", "reference_lloyd", "reference_paper", "entry_hover", "uniform_perimeter")
EVADERS = ("waypoints", "hide")


def _chunk(job: tuple[str, str, str, int, int, int]) -> list[dict]:
    pursuers, evader, uncertainty, seed, episodes, max_steps = job
    report, _ = evaluate(pursuers, evader, "paper", uncertainty=uncertainty, seed=seed, episodes=episodes, max_steps=max_steps)
    return report["episodes"]


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--episodes", type=int, default=50)
    parser.add_argument("--max-steps", type=int, default=400)
    parser.add_argument("--uncertainty", default="worst")
    parser.add_argument("--seed", type=int, default=0, help="first seed (episodes use seed, seed + 1, ...)")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--chunk", type=int, default=5, help="episodes per job")
    parser.add_argument("--json", type=Path, default=None)
    parser.add_argument("--policies", nargs="+", default=list(POLICIES), help="pursuer policies to compare")
    parser.add_argument("--evaders", nargs="+", default=list(EVADERS), choices=EVADERS, help="scripted evaders to run")
    args = parser.parse_args(argv)
    from train.metrics import aggregate

    jobs = [
        (p, e, args.uncertainty, args.seed + s, min(args.chunk, args.episodes - s), args.max_steps)
        for e in args.evaders
        for p in args.policies
        for s in range(0, args.episodes, args.chunk)
    ]
    start = time.perf_counter()
    if args.workers > 1:
        with ProcessPoolExecutor(args.workers) as pool:
            chunks = list(pool.map(_chunk, jobs))
    else:
        chunks = [_chunk(job) for job in jobs]
    results: dict[tuple[str, str], list[dict]] = {}
    for job, episodes in zip(jobs, chunks, strict=True):
        results.setdefault((job[1], job[0]), []).extend(episodes)
    print(
        f"`paper`, uncertainty `{args.uncertainty}`, {args.episodes} episodes "
        f"(seeds {args.seed}..{args.seed + args.episodes - 1}) of at most {args.max_steps} steps per row; "
        f"wall time {time.perf_counter() - start:.0f} s with {args.workers} workers\n"
    )
    print(
        "| evader | pursuers | capture rate | mean time to capture (s) | pursuer-steps in zones | min clearance (m) |"
        " mean hidden distance (m) | hidden / v_max(t-tau) | mean emergence distance (m) | emergences |"
        " cost of capture | fallbacks |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    table = {}
    for (evader, pursuers), episodes in results.items():
        a = aggregate(episodes)
        table[f"{evader}/{pursuers}"] = a
        emergences = sum(e["emergences"] for e in episodes)
        print(
            f"| {evader} | {pursuers} | {a['capture_rate']:.2f} | {_f(a['mean_time_to_capture'], 1)} | "
            f"{a['zone_violations']} | {_f(a['min_clearance'], 3)} | {_f(a['mean_hidden_distance'], 3)} | "
            f"{_f(a['hidden_distance_ratio'], 3)} | {_f(a['mean_emergence_distance'], 3)} | {emergences} | "
            f"{_f(a['cost_of_capture'], 3)} | {a['fallbacks']} |"
        )
    print(
        "\nPaired by episode (seeds where both had an emergence): reference minus the other rule, mean emergence "
        "distance per episode (m), mean +- standard error\n"
    )
    print("| evader | other | episodes | difference (m) | standard error (m) |")
    print("|---|---|---|---|---|")
    for evader in args.evaders:
        mine = _by_seed(results.get((evader, "reference"), []))
        for other in args.policies:
            if other == "reference" or (evader, other) not in results:
                continue
            theirs = _by_seed(results[(evader, other)])
            diff = np.array([mine[s] - theirs[s] for s in sorted(set(mine) & set(theirs))])
            if diff.size > 1:
                se = diff.std(ddof=1) / np.sqrt(diff.size)
                paired = {"episodes": int(diff.size), "difference": float(diff.mean()), "se": float(se)}
                table[f"{evader}/reference-{other}"] = paired
                print(f"| {evader} | {other} | {diff.size} | {diff.mean():+.3f} | {se:.3f} |")
    if args.json is not None:
        args.json.write_text(json.dumps(table, indent=2))
    return table


def _by_seed(episodes: list[dict]) -> dict[int, float]:
    """Each episode's mean emergence distance by seed (episodes without an emergence left out)."""
    return {e["seed"]: e["mean_emergence_distance"] for e in episodes if e["emergences"]}


def _f(value: float | None, digits: int) -> str:
    return "n/a" if value is None else f"{value:.{digits}f}"


if __name__ == "__main__":
    main()
