"""What each deviation from the paper does: the reference with one deviation keyword set to the paper's choice.

    python benchmarks/deviations.py [--episodes 10] [--max-steps 300] [--seed 0] [--uncertainty worst]
                                    [--workers 2] [--smoke] [--results-dir DIR]

Rows: the reference as shipped (``reference``: the paper's strategy with the project's engineering choices), then
the reference with each keyword of ``baselines.reference.LITERAL`` alone at the paper's setting, then every one of
them (``reference_literal``), and the minimax coverage rule (``reference_minimax``) for comparison.  Each row runs
the same seeded episodes on ``paper`` against ``waypoints`` and ``hide`` through ``train.evaluate`` and reports the
capture rate, the mean time to capture, the mean emergence distance, the pursuer-steps in zones, the RMPC solves per
env step and the controller time per step.  Prints the table and writes it to ``benchmarks/results/deviations.md``
(see ``report.py``), with the time it takes to verify the shipped solution library; ``docs/paper-map.md`` quotes
it.
"""

from __future__ import annotations

import argparse
import inspect
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

from baselines.reference import LITERAL, ReferencePursuers, reference_minimax
from baselines.solution_library import verify
from pursuit_env import checks
from pursuit_env.scenarios import load_scenario
from pursuit_env.team import TeamSpec
from train.evaluate import evaluate
from train.metrics import aggregate

sys.path.insert(0, str(Path(__file__).resolve().parent))  # report.py beside this file, also when it is loaded by path
import report

EVADERS = ("waypoints", "hide")


def rows() -> dict[str, dict[str, Any]]:
    """Each row's label and the keywords it gives ``ReferencePursuers`` (``{"minimax": True}``: ``reference_minimax``);
    a keyword whose shipped default already is the paper's setting gets no row of its own."""
    defaults = inspect.signature(ReferencePursuers).parameters
    table: dict[str, dict[str, Any]] = {"reference (as shipped)": {}}
    for keyword, paper in LITERAL.items():
        if defaults[keyword].default != paper:  # the shipped default already is the paper's for the others
            table[f"{keyword}={paper!r}"] = {keyword: paper}
    table["reference_literal (all of them)"] = dict(LITERAL)
    table["reference_minimax (ours)"] = {"minimax": True}
    return table


def _job(job: tuple[str, dict[str, Any], str, str, int, int, int]) -> list[dict]:
    _, keywords, evader, uncertainty, seed, episodes, max_steps = job
    spec = TeamSpec.from_scenario(load_scenario("paper", uncertainty=uncertainty, max_steps=max_steps))
    controller = reference_minimax(spec) if keywords.get("minimax") else ReferencePursuers(spec, **keywords)
    report_, _ = evaluate(controller, evader, "paper", uncertainty, seed=seed, episodes=episodes, max_steps=max_steps)
    return report_["episodes"]


def run(episodes: int = 10, max_steps: int = 300, seed: int = 0, uncertainty: str = "worst", workers: int = 2) -> dict:
    """Run every row on the same episodes, print the table, return the aggregates by ``label/evader``."""
    checks.integer("episodes", episodes, low=1)
    checks.integer("max_steps", max_steps, low=1)
    checks.integer("workers", workers, low=1)
    table = rows()
    jobs = [
        (label, kw, e, uncertainty, seed + k, 1, max_steps)
        for label, kw in table.items()
        for e in EVADERS
        for k in range(episodes)
    ]
    if workers > 1:
        with ProcessPoolExecutor(workers) as pool:
            done = list(pool.map(_job, jobs))
    else:
        done = [_job(job) for job in jobs]
    results: dict[tuple[str, str], list[dict]] = {}
    for job, episodes_done in zip(jobs, done, strict=True):
        results.setdefault((job[0], job[2]), []).extend(episodes_done)
    print(
        f"`paper`, uncertainty `{uncertainty}`, seeds {seed}..{seed + episodes - 1}, at most {max_steps} steps; the "
        "same episodes in every row\n"
    )
    print(
        "| row | evader | capture rate | mean time to capture (s) | mean emergence distance (m) | "
        "pursuer-steps in zones | RMPC solves per step | controller ms per step |"
    )
    print("|---|---|---|---|---|---|---|---|")
    out = {}
    for (label, evader), episodes_done in results.items():
        a = aggregate(episodes_done)
        out[f"{label}/{evader}"] = a
        print(
            f"| {label} | {evader} | {a['capture_rate']:.2f} | {_f(a['mean_time_to_capture'], 1)} | "
            f"{_f(a['mean_emergence_distance'], 3)} | {a['zone_violations']} | {a['solves_per_step']:.3f} | "
            f"{a['controller_ms_mean']:.1f} |"
        )
    _verification_time()
    return out


def _verification_time() -> None:
    """How long checking the shipped library takes (once per process, before its first use)."""
    tracker = ReferencePursuers("paper").tracker
    library = tracker.library
    start = time.perf_counter()
    failure = verify(tracker.rmpc, library.Q, library.G, library.gamma)
    seconds = time.perf_counter() - start
    verdict = "all hold" if failure is None else failure
    print(f"\nVerifying the shipped library ({len(library)} solutions, 64 vertices each): {seconds:.2f} s ({verdict})")


def _f(value: float | None, digits: int) -> str:
    return "n/a" if value is None else f"{value:.{digits}f}"


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--episodes", type=int, default=10)
    parser.add_argument("--max-steps", type=int, default=300)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--uncertainty", default="worst")
    parser.add_argument("--workers", type=int, default=2)
    return report.main(__file__, parser, run, argv, smoke={"episodes": 1, "max_steps": 15, "workers": 1})


if __name__ == "__main__":
    main()
