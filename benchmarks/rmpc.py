"""Robust MPC formulations compared: time per solve and gamma, fast (scalar multipliers) vs paper (Z_l) vs vertex.

    python benchmarks/rmpc.py [--quick] [--repeats N] [--no-limits] [--no-ellipse] [--solver CLARABEL]
                              [--n-delta 2 4 6 8] [--speedup-n-delta 6] [--paper-solves N] [--fast-solves N]
                              [--smoke] [--results-dir DIR]

The problem is the reference agent's: the quadrotor of eq. (6) at T_s = 0.1 s, ``default_weights()``, the
scenario's input limits (|dU|, roll, pitch <= 0.3) and a safety ellipse with semi-axes 1.0 m and 0.5 m rotated by
30 deg (Proposition 2 on).  States start inside the ellipse (30-70 % of the way to its boundary) moving at
0.2-1.0 m/s, so the output constraint is active in most of them.

Uncertain entries of ``[A | B]`` for each n_delta (bounds as in the env: 5 % on A's T_s entries, 10 % on B):

* 2: the horizontal input gains ``B[3, 2] = -g T_s`` (pitch -> vx) and ``B[4, 1] = g T_s`` (roll -> vy);
* 4: + the horizontal position/velocity couplings ``A[0, 3]``, ``A[1, 4]`` (these reach y = C x, so
  Proposition 2 gets multipliers too);
* 6: + ``A[2, 5]`` and the thrust gain ``B[5, 0]``: the env's default set ``UncertaintySet.relative(A, B, 0.05, 0.1)``;
* 8: + cross-couplings ``B[3, 1]`` (roll -> vx) and ``B[4, 2]`` (pitch -> vy), nominally 0, bound ``0.05 g T_s``
  (a yaw misalignment of about 3 deg).

Both tables are written to ``benchmarks/results/rmpc.md`` (see ``report.py``).  Table 1 (the agent's problem;
``--no-limits`` / ``--no-ellipse`` drop parts of it) gives, per n_delta (``--n-delta``) and
formulation, the PSD cones, the median time per solve (the controller's ``solve_time``: parameter update, cvxpy and
the solver, on the compiled problem) over the states and its ratio to the paper form, the first solve (which
includes cvxpy's compilation), the solver's iterations on the last solve, gamma for the first state, and the largest
relative gamma difference to the paper form over the states.  Table 2: the speed-up of fast vs paper on the default
n_delta = 6 set (``--speedup-n-delta``; median of 7 paper and 40 fast solves, 3 and 10 with ``--quick``, or
``--paper-solves`` and ``--fast-solves``), for Theorem 1 alone and for the
agent's problem, with both formulations on our fast-form Clarabel settings (``FAST_CLARABEL_SETTINGS``) and both
on Clarabel's own defaults (Table 1 runs each formulation on its default: ours for fast, Clarabel's for the others),
and the
time of the nominal problem (delta = 0, no uncertainty at all), which bounds what any exact reformulation of the
uncertain terms could gain.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import cvxpy as cp
import numpy as np

from baselines.rmpc import FAST_CLARABEL_SETTINGS, RobustMPC, default_weights
from pursuit_env import checks
from pursuit_env.dynamics import UncertaintySet, quadrotor_model

sys.path.insert(0, str(Path(__file__).resolve().parent))  # report.py beside this file, also when it is loaded by path
import report

DT = 0.1
G = 9.81
LIMITS = np.array([0.3, 0.3, 0.3])
ANGLE = np.pi / 6
SEMI_AXES = (1.0, 0.5)
#: Uncertain entries (row, column of [A | B]) added for each n_delta, with their bounds.
ENTRY_SETS: dict[int, list[tuple[int, int]]] = {
    2: [(3, 6 + 2), (4, 6 + 1)],
    4: [(3, 6 + 2), (4, 6 + 1), (0, 3), (1, 4)],
    6: [(3, 6 + 2), (4, 6 + 1), (0, 3), (1, 4), (2, 5), (5, 6 + 0)],
    8: [(3, 6 + 2), (4, 6 + 1), (0, 3), (1, 4), (2, 5), (5, 6 + 0), (3, 6 + 1), (4, 6 + 2)],
}


def delta_matrix(n_delta: int) -> np.ndarray:
    """Delta of eq. (8) for the chosen n_delta (see the module docstring)."""
    A, B = quadrotor_model(DT, G)
    relative = UncertaintySet.relative(A, B, 0.05, 0.10).delta
    delta = np.zeros_like(relative)
    for i, j in ENTRY_SETS.get(n_delta, []):
        delta[i, j] = relative[i, j] if relative[i, j] > 0 else 0.05 * G * DT
    assert np.count_nonzero(delta) == n_delta
    return delta


def ellipse() -> np.ndarray:
    R = np.array([[np.cos(ANGLE), -np.sin(ANGLE)], [np.sin(ANGLE), np.cos(ANGLE)]])
    return R @ np.diag([1 / SEMI_AXES[0] ** 2, 1 / SEMI_AXES[1] ** 2]) @ R.T


def states(n: int, seed: int = 0) -> np.ndarray:
    """``n`` hover-deviation states inside the ellipse, moving."""
    rng = np.random.default_rng(seed)
    E = ellipse()
    out = []
    for _ in range(n):
        d = rng.normal(size=2)
        d /= np.sqrt(d @ E @ d)
        v = rng.normal(size=2)
        v *= rng.uniform(0.2, 1.0) / np.linalg.norm(v)
        out.append(np.r_[rng.uniform(0.3, 0.7) * d, rng.uniform(-0.2, 0.2), v, rng.uniform(-0.2, 0.2)])
    return np.array(out)


def controller(n_delta: int, formulation: str, args: argparse.Namespace, solver_options: dict | None = None) -> RobustMPC:
    A, B = quadrotor_model(DT, G)
    Qw, Rw = default_weights()
    return RobustMPC(
        A,
        B,
        delta_matrix(n_delta),
        Qw,
        Rw,
        input_limits=None if args.no_limits else LIMITS,
        formulation=formulation,
        solver=args.solver,
        solver_options=solver_options,
    )


def psd_sizes(ctl: RobustMPC, with_output: bool) -> str:
    constraints = ctl.problem(with_output).constraints
    sizes = sorted((c.shape[0] for c in constraints if isinstance(c, cp.constraints.PSD)), reverse=True)
    counts: dict[int, int] = {}
    for s in sizes:
        counts[s] = counts.get(s, 0) + 1
    return " + ".join(f"{k}x{s}" if k > 1 else f"{s}" for s, k in counts.items())


def run_cell(ctl: RobustMPC, xs: np.ndarray, E: np.ndarray | None) -> dict[str, object]:
    t = time.perf_counter()
    first = ctl.solve(xs[0], E)
    first_seconds = time.perf_counter() - t
    results = [first] + [ctl.solve(x, E) for x in xs[1:]]
    timed = results[1:] if len(results) > 1 else results
    problem = ctl.problem(E is not None)
    return {
        "first": first_seconds,
        "median": statistics.median(r.solve_time for r in timed),
        "gammas": [r.gamma for r in results],
        "statuses": {r.status for r in results},
        "iters": problem.solver_stats.num_iters if problem.solver_stats else 0,
        "cones": psd_sizes(ctl, E is not None),
        "n_vars": sum(v.size for v in problem.variables()),
    }


def table_formulations(args: argparse.Namespace, E: np.ndarray | None) -> None:
    repeats = {"fast": args.repeats + 2, "paper": args.repeats, "vertex": max(1, args.repeats - 1)}
    print(
        "| n_delta | formulation | PSD cones (sizes) | scalar variables | first solve (s) | time per solve (ms) | "
        "paper / this time | solver iterations (last) | gamma (state 0) | max rel. gamma diff vs paper | statuses |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for n_delta in args.n_deltas:
        cells = {}
        for formulation in ("paper", "fast", "vertex"):
            n = repeats[formulation]
            if formulation == "vertex" and n_delta == 8:
                n = 1 if args.quick else 2  # 256 + 4 LMIs: ~15 s to compile, ~9 s per solve
            cells[formulation] = run_cell(controller(n_delta, formulation, args), states(n + 1, seed=n_delta), E)
        ref = cells["paper"]["gammas"]
        for formulation in ("fast", "paper", "vertex"):
            c = cells[formulation]
            k = min(len(ref), len(c["gammas"]))
            pairs = [(g, r) for g, r in zip(c["gammas"][:k], ref[:k], strict=True) if np.isfinite(g) and np.isfinite(r)]
            diff = max((abs(g / r - 1) for g, r in pairs), default=float("nan"))
            ratio = cells["paper"]["median"] / c["median"]
            statuses = ", ".join(sorted(c["statuses"]))
            print(
                f"| {n_delta} | {formulation} | {c['cones']} | {c['n_vars']} | {c['first']:.2f} | {1e3 * c['median']:.1f} | "
                f"{ratio:.1f}x | {c['iters']} | {c['gammas'][0]:.6f} | {diff:.1e} | {statuses} |",
                flush=True,
            )


def _median_times(ctl: RobustMPC, xs: np.ndarray, E: np.ndarray | None) -> tuple[float, float, list[float]]:
    """(median wall time per solve, median solver-only time, gammas) over ``xs[1:]`` (``xs[0]`` compiles)."""
    ctl.solve(xs[0], E)
    results = [ctl.solve(x, E) for x in xs[1:]]
    wall = statistics.median(r.solve_time for r in results)
    solver = statistics.median(r.solver_time for r in results)
    return wall, solver, [r.gamma for r in results]


def table_speedup(args: argparse.Namespace) -> None:
    n_paper, n_fast, n_delta = args.paper_solves, args.fast_solves, args.speedup_n_delta
    xs = states(max(n_paper, n_fast) + 1, seed=100)
    settings: dict[str, dict[str, object] | None] = {"ours": dict(FAST_CLARABEL_SETTINGS)}
    if args.solver.upper() == "CLARABEL":
        settings["Clarabel defaults"] = _clarabel_defaults()
    problems = [("Theorem 1 only", False, None), ("Theorem 1 + Prop. 2 + input limits (the agent's)", True, ellipse())]
    print(
        "| problem | settings | paper: ms per solve (solver only) | fast: ms per solve (solver only) | "
        "speed-up (solver only) | max rel. gamma diff |"
    )
    print("|---|---|---|---|---|---|")
    for label, limits, E in problems:
        walls = {}
        for name, options in settings.items():
            args_p = argparse.Namespace(**{**vars(args), "no_limits": not limits})
            wp, sp, gp = _median_times(controller(n_delta, "paper", args_p, options), xs[: n_paper + 1], E)
            wf, sf, gf = _median_times(controller(n_delta, "fast", args_p, options), xs[: n_fast + 1], E)
            walls[name] = (wp, wf)
            finite = [(a, b) for a, b in zip(gf[:n_paper], gp, strict=True) if np.isfinite(a) and np.isfinite(b)]
            diff = max((abs(a / b - 1) for a, b in finite), default=float("nan"))
            print(
                f"| {label} | {name} | {1e3 * wp:.0f} ({1e3 * sp:.0f}) | {1e3 * wf:.1f} ({1e3 * sf:.1f}) | "
                f"**{wp / wf:.0f}x** ({sp / sf:.0f}x) | {diff:.1e} |",
                flush=True,
            )
        if len(walls) == 2:
            print(
                f"| {label} | fast with ours vs paper with Clarabel defaults | | | "
                f"**{walls['Clarabel defaults'][0] / walls['ours'][1]:.0f}x** | |",
                flush=True,
            )
        args_0 = argparse.Namespace(**{**vars(args), "no_limits": not limits})
        w0, s0, _ = _median_times(controller(0, "fast", args_0), xs[: n_fast + 1], E)
        bound = " / ".join(f"{walls[name][0] / w0:.0f}x" for name in settings)
        print(
            f"| {label} | floor: the nominal problem (delta = 0), ours | | {1e3 * w0:.1f} ({1e3 * s0:.1f}) | "
            f"at most {bound} (vs paper with {' / '.join(settings)}) | |",
            flush=True,
        )


def _clarabel_defaults() -> dict[str, object]:
    """Clarabel's own values of the settings in :data:`FAST_CLARABEL_SETTINGS`."""
    import clarabel

    d = clarabel.DefaultSettings()
    return {k: getattr(d, k) for k in FAST_CLARABEL_SETTINGS}


def run(
    quick: bool = False,
    repeats: int | None = None,
    no_limits: bool = False,
    no_ellipse: bool = False,
    solver: str = "CLARABEL",
    n_deltas: tuple[int, ...] = (2, 4, 6, 8),
    speedup_n_delta: int = 6,
    paper_solves: int | None = None,
    fast_solves: int | None = None,
) -> None:
    """Print Table 1 (``n_deltas``) and Table 2 (``speedup_n_delta``); ``None`` sizes follow ``quick``."""
    repeats = checks.integer("repeats", (1 if quick else 3) if repeats is None else repeats, 1)
    paper_solves = checks.integer("paper_solves", (3 if quick else 7) if paper_solves is None else paper_solves, 1)
    fast_solves = checks.integer("fast_solves", (10 if quick else 40) if fast_solves is None else fast_solves, 1)
    for n in n_deltas:
        checks.choice("n_deltas", n, sorted(ENTRY_SETS))
    checks.choice("speedup_n_delta", speedup_n_delta, sorted(ENTRY_SETS))
    args = argparse.Namespace(
        quick=quick,
        repeats=repeats,
        no_limits=no_limits,
        solver=solver,
        n_deltas=tuple(n_deltas),
        speedup_n_delta=speedup_n_delta,
        paper_solves=paper_solves,
        fast_solves=fast_solves,
    )
    E = None if no_ellipse else ellipse()
    t0 = time.perf_counter()
    print(
        f"RMPC formulations, solver {solver}, input limits {'off' if no_limits else 'on'}, "
        f"output constraint {'off' if no_ellipse else 'on'}\n"
    )
    table_formulations(args, E)
    print(
        f"\nSpeed-up of fast vs paper on the n_delta = {speedup_n_delta} problem (median time per solve, wall and solver "
        "only)\n"
    )
    table_speedup(args)
    print(f"\n(total {time.perf_counter() - t0:.0f} s)")


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="fewer states per cell (about 1 minute instead of 3)")
    parser.add_argument("--repeats", type=int, default=None, help="timed solves per cell (default 3, quick 1)")
    parser.add_argument("--no-limits", action="store_true", help="without the input-limit LMI")
    parser.add_argument("--no-ellipse", action="store_true", help="without Proposition 2's output constraint")
    parser.add_argument("--solver", default="CLARABEL")
    parser.add_argument("--n-delta", dest="n_deltas", type=int, nargs="+", default=[2, 4, 6, 8], help="rows of Table 1")
    parser.add_argument("--speedup-n-delta", type=int, default=6, help="the uncertainty set of Table 2")
    parser.add_argument("--paper-solves", type=int, default=None, help="timed paper-form solves in Table 2 (7, quick 3)")
    parser.add_argument("--fast-solves", type=int, default=None, help="timed fast-form solves in Table 2 (40, quick 10)")
    smoke = {"repeats": 1, "n_deltas": [2], "speedup_n_delta": 2, "paper_solves": 1, "fast_solves": 1}
    report.main(__file__, parser, run, argv, smoke=smoke)


if __name__ == "__main__":
    main()
