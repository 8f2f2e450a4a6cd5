"""The reference (the paper's strategy) against its variants, on the same seeded episodes.

    python benchmarks/coverage_comparison.py [--episodes 50] [--seed 0] [--max-steps 400] [--uncertainty worst]
                                             [--scenarios NAME ...] [--workers 2] [--chunk 5] [--json PATH]
                                             [--ray [--address ADDR]]
                                             [--policies NAME ...] [--evaders NAME ...] [--smoke] [--results-dir DIR]

For each scenario (default `paper`), each evader (`waypoints`, `hide`) and each pursuer policy (default: `reference`,
`reference_minimax`, `reference_lloyd`, `reference_literal`, `entry_hover`, `uniform_perimeter`), runs ``--episodes``
episodes with seeds ``--seed``.. through ``train.evaluate``, prints one markdown table of the aggregates and one of
the paired differences (the reference minus each other policy, per episode), and writes them to
``benchmarks/results/coverage_comparison.md`` (see ``report.py``).  Episodes run in ``--workers`` processes,
``--chunk`` episodes per job, or with ``--ray`` one job per Ray task (``train.distributed``: in this process's Ray,
or on the cluster at ``--address``, ``--workers`` tasks at once, default every CPU); the results depend on none of
these.

The full campaign (hours on two cores; run it in pieces, each run adds what the cache lacks)::

    python benchmarks/coverage_comparison.py --scenarios paper:200 two_zones:100 --max-steps 400 --uncertainty worst \
        --cache benchmarks/results/coverage_campaign
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

import numpy as np

from pursuit_env import checks
from train import distributed
from train.evaluate import evaluate
from train.metrics import aggregate

sys.path.insert(0, str(Path(__file__).resolve().parent))  # report.py beside this file, also when it is loaded by path
import report

POLICIES = ("reference", "reference_minimax", "reference_lloyd", "reference_literal", "entry_hover", "uniform_perimeter")
EVADERS = ("waypoints", "hide")


Row = tuple[str, str, str]  # (scenario, evader, policy)


def _chunk(job: tuple[str, str, str, str, int, int, int]) -> list[dict]:
    scenario, evader, pursuers, uncertainty, seed, episodes, max_steps = job
    evaluation, _ = evaluate(
        pursuers, evader, scenario, uncertainty=uncertainty, seed=seed, episodes=episodes, max_steps=max_steps
    )
    return evaluation["episodes"]


def _chunks(jobs: list[tuple]) -> list[list[dict]]:
    """A Ray task: its jobs' episodes."""
    return [_chunk(job) for job in jobs]


def _paired(results: dict[Row, list[dict]], policies: tuple[str, ...]) -> dict:
    """Print and return the reference's paired differences in mean emergence distance against every other policy."""
    paired_table: dict[str, dict] = {}
    print(
        "\nPaired by episode (seeds where both had an emergence): reference minus the other policy, mean emergence "
        "distance per episode (m), mean +- standard error\n"
    )
    print("| scenario | evader | other | episodes | difference (m) | standard error (m) |")
    print("|---|---|---|---|---|---|")
    for scenario, evader in dict.fromkeys((row[0], row[1]) for row in results):
        mine = _by_seed(results.get((scenario, evader, "reference"), []))
        for other in policies:
            if other == "reference" or (scenario, evader, other) not in results:
                continue
            theirs = _by_seed(results[(scenario, evader, other)])
            diff = np.array([mine[s] - theirs[s] for s in sorted(set(mine) & set(theirs))])
            if diff.size > 1:
                se = diff.std(ddof=1) / np.sqrt(diff.size)
                paired = {"episodes": int(diff.size), "difference": float(diff.mean()), "se": float(se)}
                paired_table[f"{scenario}/{evader}/reference-{other}"] = paired
                print(f"| {scenario} | {evader} | {other} | {diff.size} | {diff.mean():+.3f} | {se:.3f} |")
    return paired_table


def _scenario_count(text: str, episodes: int) -> tuple[str, int]:
    """``("paper", 200)`` from ``"paper:200"``; a bare name gets ``episodes``."""
    name, _, count = text.partition(":") if not text.startswith("random:") else (text, "", "")
    return name, checks.integer(f"episodes of {name}", int(count), low=1) if count else episodes


def _job_file(cache: Path, job: tuple) -> Path:
    scenario, evader, pursuers, uncertainty, seed, episodes, max_steps = job
    return cache / f"{scenario}-{evader}-{pursuers}-{uncertainty}-seed{seed}-n{episodes}-steps{max_steps}.json"


def _cached(jobs: list[tuple], cache: Path, commits: set[str]) -> dict[int, list[dict]]:
    """The episodes of the jobs (by index) whose files are in ``cache``; the commits that ran them go to ``commits``."""
    cache.mkdir(parents=True, exist_ok=True)
    found = {}
    for k, job in enumerate(jobs):
        path = _job_file(cache, job)
        if path.is_file():
            data = json.loads(path.read_text())
            found[k] = data["episodes"]
            commits.add(data["commit"])
    return found


def _run_jobs(
    jobs: list[tuple], workers: int | None, cache: Path | None, commits: set[str], on_ray: distributed.RayOptions | None
) -> list[list[dict]]:
    """Each job's episodes, in order: read from ``cache`` where a job's file is there, else run (in ``workers``
    processes, or one Ray task per job with ``on_ray``) and, with ``cache``, written there as soon as it finishes.
    ``commits`` collects the commits of the jobs read and run (a cache is meant for one behaviour of the policies:
    clear it when one changes)."""
    commit = report.git_commit(Path(__file__).resolve().parent, cache)
    done = _cached(jobs, cache, commits) if cache is not None else {}
    if len(done) < len(jobs):
        commits.add(commit)

    def keep(k: int, episodes: list[dict]) -> None:
        done[k] = episodes
        if cache is not None:
            _job_file(cache, jobs[k]).write_text(json.dumps({"commit": commit, "episodes": episodes}))

    todo = [k for k in range(len(jobs)) if k not in done]
    if on_ray is not None:
        on_ray.map(_chunks, [jobs[k] for k in todo], on_result=lambda i, episodes: keep(todo[i], episodes))
    elif workers > 1 and len(todo) > 1:
        with ProcessPoolExecutor(workers) as pool:
            futures = {pool.submit(_chunk, jobs[k]): k for k in todo}
            for future in as_completed(futures):
                keep(futures[future], future.result())
    else:
        for k in todo:
            keep(k, _chunk(jobs[k]))
    return [done[k] for k in range(len(jobs))]


def run(
    episodes: int = 50,
    max_steps: int = 400,
    uncertainty: str = "worst",
    seed: int = 0,
    workers: int | None = None,
    chunk: int = 5,
    json_path: Path | None = None,
    policies: tuple[str, ...] = POLICIES,
    evaders: tuple[str, ...] = EVADERS,
    scenarios: tuple[str, ...] = ("paper",),
    cache: Path | None = None,
    ray: bool = False,
    address: str | None = None,
) -> dict:
    """Run every (scenario, evader, policy) row, print both tables, return the aggregates by
    ``scenario/evader/policy`` (and the paired differences by ``scenario/evader/reference-other``); ``json_path``
    also writes that dict to a file.

    A scenario may be given as ``NAME:EPISODES`` to run another number of episodes on it.  With ``cache`` every job's
    episodes are kept in that folder (one JSON file per job, named by its arguments, holding the commit that ran it)
    and a job whose file exists is read instead of run, so a long campaign can be run in pieces.  Jobs run in
    ``workers`` processes (default 2), or with ``ray`` as Ray tasks, ``workers`` at once (default every CPU of Ray;
    ``address`` joins a cluster)."""
    checks.integer("episodes", episodes, 1)
    checks.integer("max_steps", max_steps, 1)
    on_ray = distributed.options(ray, address, workers, chunk=1)  # a job is already --chunk episodes
    if workers is None and on_ray is None:
        workers = 2
    if workers is not None:
        checks.integer("workers", workers, 1)
    checks.integer("chunk", chunk, 1)
    for evader in evaders:
        checks.choice("evaders", evader, EVADERS)
    counts = dict(_scenario_count(name, episodes) for name in scenarios)
    jobs = [
        (scenario, e, p, uncertainty, seed + s, min(chunk, n - s), max_steps)
        for scenario, n in counts.items()
        for e in evaders
        for p in policies
        for s in range(0, n, chunk)
    ]
    start = time.perf_counter()
    commits: set[str] = set()
    chunks = _run_jobs(jobs, workers, cache, commits, on_ray)
    results: dict[Row, list[dict]] = {}
    for job, done in zip(jobs, chunks, strict=True):
        results.setdefault(job[:3], []).extend(done)
    runs = ", ".join(f"`{name}` {n} episodes (seeds {seed}..{seed + n - 1})" for name, n in counts.items())
    print(
        f"{runs}, uncertainty `{uncertainty}`, at most {max_steps} steps per episode; "
        f"wall time {time.perf_counter() - start:.0f} s with "
        + (f"{workers} workers" if on_ray is None else on_ray.describe())
        + (f" (jobs found in `{cache}` were read, not run)" if cache is not None else "")
        + f"; episodes run at commit {', '.join(sorted(commits))}"
        + "\n"
    )
    print(
        "| scenario | evader | pursuers | capture rate | mean time to capture (s) | pursuer-steps in zones |"
        " min clearance (m) | mean hidden distance (m) | hidden / v_max(t-tau) | mean emergence distance (m) |"
        " emergences | cost of capture | fallbacks |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    table = {}
    for (scenario, evader, pursuers), done in results.items():
        a = aggregate(done)
        table[f"{scenario}/{evader}/{pursuers}"] = a
        emergences = sum(e["emergences"] for e in done)
        print(
            f"| {scenario} | {evader} | {pursuers} | {a['capture_rate']:.2f} | {_f(a['mean_time_to_capture'], 1)} | "
            f"{a['zone_violations']} | {_f(a['min_clearance'], 3)} | {_f(a['mean_hidden_distance'], 3)} | "
            f"{_f(a['hidden_distance_ratio'], 3)} | {_f(a['mean_emergence_distance'], 3)} | {emergences} | "
            f"{_f(a['cost_of_capture'], 3)} | {a['fallbacks']} |"
        )
    table.update(_paired(results, policies))
    if json_path is not None:
        Path(json_path).write_text(json.dumps(table, indent=2))
    return table


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--episodes", type=int, default=50)
    parser.add_argument("--max-steps", type=int, default=400)
    parser.add_argument("--uncertainty", default="worst")
    parser.add_argument("--seed", type=int, default=0, help="first seed (episodes use seed, seed + 1, ...)")
    parser.add_argument("--workers", type=int, default=None, help="processes (default 2), or with --ray tasks at once")
    parser.add_argument("--chunk", type=int, default=5, help="episodes per job")
    parser.add_argument(
        "--json", dest="json_path", type=Path, default=None, help="also write the aggregates to this JSON file"
    )
    parser.add_argument("--policies", nargs="+", default=list(POLICIES), help="pursuer policies to compare")
    parser.add_argument("--evaders", nargs="+", default=list(EVADERS), choices=EVADERS, help="scripted evaders to run")
    parser.add_argument(
        "--scenarios", nargs="+", default=["paper"], help="scenarios (the same seeds on each); NAME:EPISODES for another count"
    )
    parser.add_argument("--cache", type=Path, default=None, help="keep each job's episodes here and reuse them")
    distributed.add_arguments(parser, workers=None)
    smoke = {"episodes": 1, "max_steps": 20, "workers": 1, "chunk": 1, "policies": ["reference", "uniform_perimeter"]}
    return report.main(__file__, parser, run, argv, smoke=smoke)


def _by_seed(episodes: list[dict]) -> dict[int, float]:
    """Each episode's mean emergence distance by seed (episodes without an emergence left out)."""
    return {e["seed"]: e["mean_emergence_distance"] for e in episodes if e["emergences"]}


def _f(value: float | None, digits: int) -> str:
    return "n/a" if value is None else f"{value:.{digits}f}"


if __name__ == "__main__":
    main()
