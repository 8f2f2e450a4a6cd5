"""Build the shipped RMPC solution library (``baselines/data/rmpc_solutions.npz``) by recording solves.

The reference (certified mode) runs on episodes that no test or benchmark uses (:data:`BUILD_EPISODES`), and every
feasible solve of its robust MPC is kept (as the solve for a slightly larger state: :class:`SolveRecorder`).  The
recording controller's coverage rule is fixed (:data:`RECORDING_RULE`, the rule the shipped file was recorded with),
so a rebuild gives the same file whatever the reference's default rule is; a solution certifies any step whatever
rule led there.
Deterministic; run it after changing the model, the weights or the limits::

    python -m baselines.library_build [--out PATH]
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path
from typing import Any

import numpy as np

import pursuit_env

from .certificate import RMPCResult, scaled_result
from .reference import ReferencePursuers
from .rmpc import RobustMPC
from .solution_library import LIBRARY_PATH, SolutionLibrary

#: The coverage keywords of the recording controller.
RECORDING_RULE: dict[str, Any] = {"coverage": "minimax", "lead": 2.0}

#: A recorded solve is stored as the solve for its state times this factor (see :class:`SolveRecorder`).  Algorithm 1
#: leaves the pursuer at ``x^T Q_eps x = 1 - eps`` = 0.95 of the safety ellipse at most steps it plans anew, so
#: ``sqrt(1.03)`` keeps the pushed state inside it (0.98) and leaves 3 % of room.
RECORDING_MARGIN = math.sqrt(1.03)

#: Episodes recorded by :func:`build`, in order: (scenario, evader, first seed, episodes, steps per episode).  Seeds
#: from 900000 on are used by nothing else (tests and benchmarks use small seeds and 1000-1049, 10000-10019).  The
#: short episodes after the long ones record the starts (pursuers at rest, the dummy evader up to ``r_max`` away)
#: and the first steps, which every training episode begins with and where an untrained evader's jitter makes most
#: of the solves.
BUILD_EPISODES: tuple[tuple[str, str, int, int, int], ...] = (
    ("paper", "jitter", 900000, 40, 400),
    ("paper", "random", 900100, 6, 400),
    ("paper", "waypoints", 900200, 6, 400),
    ("paper", "hide", 900300, 6, 400),
    ("paper", "flee", 900400, 6, 400),
    ("urban", "jitter", 900500, 10, 400),
    ("urban", "hide", 900600, 3, 400),
    ("open", "jitter", 900700, 10, 400),
    ("paper", "jitter", 902000, 1000, 3),
    ("urban", "jitter", 901000, 60, 3),
    ("open", "jitter", 901100, 60, 3),
    # the first 20 steps of many more episodes (where most of training's solves were), in groups so that each adds
    # only what the groups before it left uncovered, then longer early phases and the other maps' starts
    *(("paper", "jitter", 903000 + 1000 * g, 400, 20) for g in range(12)),
    *(("paper", "jitter", 920000 + 1000 * g, 50, 100) for g in range(4)),
    *(
        (name, "jitter", 930000 + 10000 * j + 1000 * g, 200, 20)
        for j, name in enumerate(("urban", "two_zones", "open"))
        for g in range(2)
    ),
)


class JitterEvader:
    """A uniformly random action every step (an untrained policy's motion), seeded by the env's reset."""

    def reset(self, scenario: Any, rng: np.random.Generator) -> None:
        self.rng = rng

    def __call__(self, observation: np.ndarray) -> np.ndarray:
        return self.rng.uniform(-1.0, 1.0, 2).astype(np.float32)


class SolveRecorder:
    """Wraps ``rmpc.solve`` of the recording controller and appends a solution of every feasible solve to
    ``solutions``: the solve of the same step with the state pushed out to ``margin * x`` when that is feasible,
    else the solve itself.

    Why the push: an optimal solution is tight at its own step (the state on the boundary of its ellipsoid, and
    Proposition 2's output condition or an input limit active), so it certifies a slightly different step only by
    luck: most of the starts the library missed were over the bound by under 1 %.  The solution for ``margin * x``
    certifies the recorded step at ``alpha * max(usage, gain) <= 1 / margin**2`` (every condition is homogeneous in
    the scale), which leaves that room for the neighbouring steps.  A stored solution is still a solution of
    Theorem 1 + Proposition 2 for the model; the margin only chooses which.

    A solution over the input limits by the solver's accuracy (``input_usage > 1``) is kept as the same gain on
    ``E(Q / usage)``, which keeps them, so every stored solution satisfies the limits exactly.
    """

    def __init__(self, rmpc: RobustMPC, solutions: list[RMPCResult], margin: float = RECORDING_MARGIN) -> None:
        self.rmpc = rmpc
        self.solutions = solutions
        self.margin = margin
        self._solve = rmpc.solve

    def __call__(self, x: np.ndarray, ellipsoid: np.ndarray | None = None) -> RMPCResult:
        result = self._solve(x, ellipsoid)
        if result.feasible:
            stored = result
            if self.margin != 1.0:
                pushed = self._solve(self.margin * np.asarray(x, dtype=float), ellipsoid)
                stored = pushed if pushed.feasible else result
            usage = self.rmpc.input_usage(stored)
            self.solutions.append(scaled_result(stored, 1.0 / usage) if usage > 1.0 else stored)
        return result


def _run(env: Any, pursuers: ReferencePursuers, seed: int, count: int) -> None:
    """``count`` episodes of ``pursuers`` in ``env``, seeds ``seed``, ``seed + 1``, ..."""
    for k in range(count):
        observations, _ = env.reset(seed=seed + k)
        pursuers.reset()
        while env.agents:
            observations, *_ = env.step(pursuers({a: observations[a] for a in env.unwrapped.pursuers}))


def build(episodes: tuple[tuple[str, str, int, int, int], ...] = BUILD_EPISODES) -> SolutionLibrary:
    """Run the reference (certified mode, worst-case models) on ``episodes`` and keep every feasible solve.

    Each group of episodes runs with the library recorded so far (with its symmetric images), so what it adds are
    the situations that library did not cover yet.
    """
    solutions: list[RMPCResult] = []
    library = None
    for scenario, evader, seed, count, max_steps in episodes:
        policy = JitterEvader() if evader == "jitter" else evader
        env = pursuit_env.parallel_env(scenario, evader_policy=policy, uncertainty="worst", max_steps=max_steps)
        pursuers = ReferencePursuers(env, library=library, **RECORDING_RULE)
        pursuers.rmpc.solve = SolveRecorder(pursuers.rmpc, solutions)  # the tracker's solves go through it
        _run(env, pursuers, seed, count)
        del pursuers.rmpc.solve
        env.close()
        if solutions:
            Q, G, gamma = (np.array([getattr(r, name) for r in solutions]) for name in ("Q", "G", "gamma"))
            library = SolutionLibrary(pursuers.rmpc, Q, G, gamma)
    if library is None:
        raise ValueError("episodes must not be empty and must record at least one solve")
    return library


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description="Rebuild the shipped RMPC solution library.")
    parser.add_argument("--out", type=Path, default=LIBRARY_PATH)
    args = parser.parse_args(argv)
    start = time.perf_counter()
    library = build()
    path = library.save(args.out)
    print(f"{len(library)} solutions -> {path} ({path.stat().st_size / 1024:.0f} KiB) in {time.perf_counter() - start:.0f} s")


if __name__ == "__main__":
    main()
