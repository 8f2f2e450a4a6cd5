"""Per-call times of the reference strategy's geometry: Lloyd's CVT, the safety-ellipsoid SDP and Algorithm 1.

    python benchmarks/planner.py [--calls 40] [--seed 0] [--max-pursuers 8] [--smoke] [--results-dir DIR]

Prints one markdown table of per-call wall times (median and 90th percentile over ``--calls`` calls, in ms), written
to ``benchmarks/results/planner.md`` (see ``report.py``), on the
test geometry: an asymmetric U and an L in the paper's 5 m x 4 m arena, the paper's r_min = 0.15 m, r_max = 1 m,
eps = 0.05, evader speed 0.25 m/s and dt = 0.1 s.

* ``centroidal_voronoi`` for n = 3 .. ``--max-pursuers`` points, cold: from the pursuers' positions (outside the
  zone) to tol = 1e-4 m, on the reachable set 6 s after entry (it covers most of the U); warm: from the previous
  step's result after the set grew for one dt, which is how a controller calls it every step.
* ``safety_ellipsoid`` built once: the cached problem re-solved with new data (the dedicated solver first, Clarabel
  and SCS when it fails); rebuilt: a new ``SafetyEllipsoidSDP`` (cvxpy problem construction and compilation) for
  every call.  On the same placements, those that reach a solver, split by Clarabel's verdict:
  ``SafetyEllipsoidSDP.solve`` with the dedicated solver first and with Clarabel first (the solvers' whole cost,
  verification included; on an infeasible placement the dedicated solver runs to its iteration cap before Clarabel
  certifies), and each solver alone: the compiled ``solve_ellipse`` on the relative samples and the direct Clarabel
  call on the padded rows (``_solve_clarabel``).
* ``plan``: ``Planner.plan`` on random pursuer positions (free space) and random targets in the arena ("chase") or
  targets inside the U ("coverage"), detour and literal variants; ``Planner(...)`` is the one-off construction.
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path

import cvxpy as cp
import numpy as np
import shapely
from shapely.geometry import Polygon

from baselines.area_coverage import centroidal_voronoi, lloyd_steps, reachable_set
from baselines.ellipse_solver import INFEASIBLE, SOLVED, solve_ellipse
from baselines.ellipsoid_sdp import SafetyEllipsoidSDP, safety_ellipsoid
from baselines.planner import Planner
from baselines.zone_queries import sample_boundary
from pursuit_env import checks

sys.path.insert(0, str(Path(__file__).resolve().parent))  # report.py beside this file, also when it is loaded by path
import report

# The geometry of tests/geometry_shapes.py: an asymmetric U opening upwards and an L, in a 5 m x 4 m arena.
ARENA_LO, ARENA_HI = np.array([-2.5, -2.0]), np.array([2.5, 2.0])
U_ZONE = Polygon(
    [(-1.9, -0.2), (-0.5, -0.2), (-0.5, 0.8), (-0.85, 0.8), (-0.85, 0.15), (-1.6, 0.15), (-1.6, 0.6), (-1.9, 0.6)]
)
L_ZONE = Polygon([(0.6, -1.3), (1.7, -1.3), (1.7, -0.85), (1.05, -0.85), (1.05, 0.9), (0.6, 0.9)])
ZONES = [U_ZONE, L_ZONE]
UNION = shapely.union_all(ZONES)
R_MIN, R_MAX, EPS = 0.15, 1.0, 0.05
SPEED, DT = 0.25, 0.1
ENTRY = np.array([-0.675, 0.8])  # top of the U's right arm


def free_points(n: int, rng: np.random.Generator) -> np.ndarray:
    """``n`` arena points outside every closed zone, shape (n, 2)."""
    out = np.zeros((0, 2))
    while len(out) < n:
        cand = rng.uniform(ARENA_LO, ARENA_HI, size=(4 * n, 2))
        out = np.vstack([out, cand[~shapely.intersects_xy(UNION, cand[:, 0], cand[:, 1])]])
    return out[:n]


def points_in(region: shapely.Geometry, n: int, rng: np.random.Generator) -> np.ndarray:
    """``n`` points inside ``region``, shape (n, 2)."""
    x0, y0, x1, y1 = region.bounds
    out = np.zeros((0, 2))
    while len(out) < n:
        cand = rng.uniform([x0, y0], [x1, y1], size=(4 * n, 2))
        out = np.vstack([out, cand[shapely.contains_xy(region, cand[:, 0], cand[:, 1])]])
    return out[:n]


def timed(calls: list[Callable[[], object]]) -> list[float]:
    """Wall time of each call, in ms."""
    return timed_results(calls)[0]


def timed_results(calls: list[Callable[[], object]]) -> tuple[list[float], list[object]]:
    """Wall time of each call, in ms, and what each returned."""
    times, results = [], []
    for call in calls:
        start = time.perf_counter()
        results.append(call())
        times.append(1e3 * (time.perf_counter() - start))
    return times, results


def row(name: str, case: str, times: list[float], note: str = "") -> None:
    p90 = float(np.percentile(times, 90))
    print(f"| `{name}` | {case} | {statistics.median(times):.2f} | {p90:.2f} | {len(times)} | {note} |")


def steps_to_converge(region: shapely.Geometry, start: np.ndarray, tol: float = 1e-4) -> int:
    """Lloyd steps :func:`centroidal_voronoi` takes from ``start`` (its stopping rule, cap 500)."""
    for k, step in enumerate(lloyd_steps(region, start, max_iter=500), start=1):
        if step.shift < tol and step.relocated is None:
            return k
    return 500


def bench_voronoi(calls: int, rng: np.random.Generator, max_pursuers: int = 8) -> None:
    region = reachable_set(U_ZONE, ENTRY, SPEED, 6.0)
    grown = reachable_set(U_ZONE, ENTRY, SPEED, 6.0 + DT)
    for n in range(3, max_pursuers + 1):
        starts = [free_points(n, rng) for _ in range(max(1, calls // 4))]
        iters = [steps_to_converge(region, s) for s in starts]
        cold = timed([lambda s=s: centroidal_voronoi(region, s, max_iter=500, tol=1e-4) for s in starts])
        per_step = statistics.median(t / k for t, k in zip(cold, iters, strict=True))
        row(
            "centroidal_voronoi", f"n = {n}, cold", cold, f"{statistics.median(iters):.0f} Lloyd steps, {per_step:.2f} ms/step"
        )
        previous = [centroidal_voronoi(region, points_in(region, n, rng), max_iter=500)[0] for _ in range(5)]
        warm = timed([lambda g=g: centroidal_voronoi(grown, g, max_iter=500, tol=1e-4) for g in previous] * max(1, calls // 5))
        iters = [steps_to_converge(grown, g) for g in previous]
        row("centroidal_voronoi", f"n = {n}, warm (one dt later)", warm, f"{statistics.median(iters):.0f} Lloyd steps")


def bench_sdp(calls: int, rng: np.random.Generator) -> None:
    radius = R_MAX * math.sqrt(1 + EPS)
    planner = Planner(ZONES, R_MIN, R_MAX, EPS)
    cases = []
    while len(cases) < calls:  # evaders with clearance, pursuers within reach, samples around
        e = free_points(1, rng)[0]
        if planner.space.distance(e) < planner.clearance or planner.space.distance(e) > 0.6:
            continue
        angle, dist = rng.uniform(0, 2 * np.pi), rng.uniform(0.05, 0.9)
        cases.append((e, e + dist * np.array([np.cos(angle), np.sin(angle)]), sample_boundary(ZONES, e, radius)))
    n_samples = [len(v) for _, _, v in cases]
    feasible = sum(safety_ellipsoid(e, p, v) is not None for e, p, v in cases)
    note = f"{min(n_samples)}-{max(n_samples)} samples, {feasible}/{len(cases)} feasible"
    once = timed([lambda c=c: safety_ellipsoid(c[0], c[1], c[2], R_MIN, R_MAX, EPS) for c in cases])
    row("safety_ellipsoid", "built once (DPP re-solve)", once, note)
    rebuilt = timed([lambda c=c: SafetyEllipsoidSDP(128, R_MIN, R_MAX, EPS).solve(*c) for c in cases[: max(1, calls // 2)]])
    row("safety_ellipsoid", "rebuilt every call", rebuilt, "new problem + compile + solve")
    bench_sdp_solvers(cases)
    e = np.array([0.0, 1.6])
    free = timed([lambda: safety_ellipsoid(e, e + np.array([0.3, -0.2]), np.zeros((0, 2)))] * calls)
    row("safety_ellipsoid", "open space (no samples)", free)


NOTES = {
    ("dedicated solver first", "feasible"): "verified answer",
    ("dedicated solver first", "infeasible"): "the dedicated solver runs to its iteration cap, then Clarabel certifies",
    ("Clarabel first", "feasible"): "verified answer",
    ("Clarabel first", "infeasible"): "Clarabel certifies",
}


def bench_sdp_solvers(cases: list[tuple[np.ndarray, np.ndarray, np.ndarray]]) -> None:
    """``SafetyEllipsoidSDP.solve`` with either solver first, and each solver alone, on the placements that reach a
    solver (not ruled out by the exact distance tests), split by Clarabel's verdict."""
    dedicated, clarabel = SafetyEllipsoidSDP(128, R_MIN, R_MAX, EPS), SafetyEllipsoidSDP(128, R_MIN, R_MAX, EPS)
    clarabel.SOLVERS = (cp.CLARABEL, cp.SCS)
    groups: dict[str, list] = {"feasible": [], "infeasible": []}
    for e, p, v in cases:
        d = v - e
        relative = (np.ascontiguousarray(d[np.einsum("ij,ij->i", d, d) <= R_MAX**2 * (1 + EPS)]), p - e)
        if solve_ellipse(*relative, R_MIN, R_MAX, EPS)[0] == INFEASIBLE:
            continue  # ruled out before any solver runs
        clarabel.solve(e, p, v)  # sets the data of the direct Clarabel call
        status = clarabel._solve_clarabel()[0]
        groups["feasible" if status == cp.OPTIMAL else "infeasible"].append(((e, p, v), relative))
    for verdict, group in groups.items():
        if not group:
            continue
        for sdp, first in ((dedicated, "dedicated solver first"), (clarabel, "Clarabel first")):
            times = timed([lambda c=c, s=sdp: s.solve(*c) for c, _ in group])
            row("SafetyEllipsoidSDP.solve", f"{first}, {verdict}", times, NOTES[first, verdict])
    feasible = groups["feasible"]
    if feasible:
        times, results = timed_results([lambda r=r: solve_ellipse(*r, R_MIN, R_MAX, EPS) for _, r in feasible])
        solved = sum(status == SOLVED for status, _ in results)
        row("ellipse_solver.solve_ellipse", "compiled, alone, feasible", times, f"{solved}/{len(feasible)} solved")
        times = []
        for c, _ in feasible:
            clarabel.solve(*c)
            times += timed([clarabel._solve_clarabel])
        row("SafetyEllipsoidSDP._solve_clarabel", "Clarabel alone, feasible", times, "rows padded to 128")


def bench_plan(calls: int, rng: np.random.Generator) -> None:
    build = timed([lambda: Planner(ZONES, R_MIN, R_MAX, EPS) for _ in range(3)])
    row("Planner(...)", "2 zones: E_Z, rings, samples", build, "once per zone set")
    pursuers = free_points(4 * calls, rng)
    chase = rng.uniform(ARENA_LO, ARENA_HI, size=(4 * calls, 2))
    hidden = points_in(U_ZONE, 4 * calls, rng)
    for detour in (True, False):
        planner = Planner(ZONES, R_MIN, R_MAX, EPS, detour=detour)
        label = "detour" if detour else "literal"
        for case, targets in (("chase", chase), ("coverage", hidden)):
            pairs = zip(pursuers, targets, strict=True)
            times, results = timed_results([lambda p=p, t=t, pl=planner: pl.plan(p, t) for p, t in pairs])
            fallbacks = sum(r.fallback is not None for r in results)
            row("plan", f"{label}, {case}", times, f"{fallbacks}/{len(results)} fallbacks")


def run(calls: int = 40, seed: int = 0, max_pursuers: int = 8) -> None:
    """Print the table: Lloyd's CVT for 3 .. ``max_pursuers`` points, the SDP, then ``Planner`` and ``plan``."""
    checks.integer("calls", calls, 1)
    checks.integer("max_pursuers", max_pursuers, 3)
    rng = np.random.default_rng(seed)
    safety_ellipsoid(np.zeros(2), np.zeros(2), np.zeros((0, 2)))  # warm the cvxpy import and the first compile
    print(f"shapely {shapely.__version__}, GEOS {'.'.join(map(str, shapely.geos_version))}; times in ms")
    print()
    print("| function | case | median ms | p90 ms | calls | note |")
    print("|---|---|---|---|---|---|")
    bench_voronoi(calls, rng, max_pursuers)
    bench_sdp(calls, rng)
    bench_plan(calls, rng)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--calls", type=int, default=40, help="calls per row (about; some rows use fewer)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--max-pursuers", type=int, default=8, help="the largest point count of the CVT rows (from 3)")
    report.main(__file__, parser, run, argv, smoke={"calls": 2, "max_pursuers": 3})


if __name__ == "__main__":
    main()
