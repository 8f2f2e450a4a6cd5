"""A fixed library of robust-MPC solutions that the certified mode tries before it solves.

Why it is safe.  A feasible solution ``(Q, G, gamma)`` of Theorem 1 has two kinds of guarantees.  The robust
invariance and cost decrease (LMI (13) over the whole box (8)) and the input limits do not depend on the state or
the safety ellipse, and they survive scaling: ``(alpha Q, alpha G, alpha gamma)`` satisfies them too, with the
same gain ``F = G Q^-1``.  What depends on the step -- that ``E(alpha Q)`` holds the current deviation, that the
inputs stay in their limits on it, and Proposition 2's output condition for the current safety ellipse -- is checked
for the step with ``RobustMPC.rescaled``'s checks (:meth:`SolutionSet.find`), as for the tracker's pool of its own
earlier solutions.  So a solution computed
once, for any state, certifies any later state whose checks pass.  This library is a set of such solutions,
recorded from solves on episodes that no test or benchmark uses (:func:`build`), and shipped with the package.

Why it does not break reproducibility.  The library is data that never changes during a run, so an episode
depends on its seed only (unlike a pool kept across episodes).

When it is used.  Only by a controller whose model, box, weights, input limits and output matrix are the ones it
was built for (a SHA-256 :func:`fingerprint` of them is stored and compared); otherwise :meth:`SolutionLibrary.load`
returns None and the tracker solves as before.  The file also stores a SHA-256 of its arrays, checked on load, so
a damaged file is refused (``ValueError``) rather than used.  ``tests/test_solution_library.py`` checks every
stored solution against Theorem 1's LMI at every vertex of the box and against the input-limit LMI.

Rebuild it (deterministic; about 3 minutes) after changing the model, the weights or the limits::

    python -m baselines.solution_library
"""

from __future__ import annotations

import argparse
import hashlib
import time
from pathlib import Path
from typing import Any

import numpy as np

from .rmpc import RMPCResult, RobustMPC, scaled_result

LIBRARY_PATH = Path(__file__).with_name("data") / "rmpc_solutions.npz"
#: Solutions whose output condition is checked together.
_BATCH = 128
_FORMAT = "pursuit-env rmpc solutions v1"


def fingerprint(rmpc: RobustMPC) -> str:
    """SHA-256 of what a solution's certificate depends on: ``A``, ``B``, ``delta``, ``C``, the weights and the
    input limits of ``rmpc`` (its formulation and solver do not matter: every formulation certifies the box)."""
    h = hashlib.sha256(_FORMAT.encode())
    limits = np.full(rmpc.n_u, np.inf) if rmpc.input_limits is None else rmpc.input_limits
    for array in (rmpc.A, rmpc.B, rmpc.delta, rmpc.C, rmpc.state_weight, rmpc.input_weight, limits):
        a = np.ascontiguousarray(array, dtype=float)
        h.update(str(a.shape).encode())
        h.update(a.tobytes())
    return h.hexdigest()


def _checksum(Q: np.ndarray, G: np.ndarray, gamma: np.ndarray) -> str:
    h = hashlib.sha256()
    for a in (Q, G, gamma):
        h.update(np.ascontiguousarray(a, dtype=float).tobytes())
    return h.hexdigest()


class SolutionSet:
    """Feasible solutions of ``rmpc``, searched for one that certifies a step once rescaled.

    Both the tracker's pool of the team's recent solves (``max_size`` of them, the newest kept) and the shipped
    :class:`SolutionLibrary` are such sets.  :meth:`find` applies ``RobustMPC.rescaled``'s checks -- containment at
    the scale ``alpha = x^T Q^-1 x``, the input limits and Proposition 2's output condition, each within ``tol`` --
    to all stored solutions at once (the output condition in batches, smallest scale first).

    :param rmpc: the controller the solutions are for.
    :param max_size: keep at most this many (the newest; >= 0), or ``None`` for no limit.
    """

    def __init__(self, rmpc: RobustMPC, max_size: int | None = None) -> None:
        if max_size is not None and (isinstance(max_size, bool) or not isinstance(max_size, int) or max_size < 0):
            raise ValueError(f"max_size must be an integer >= 0 or None, got {max_size!r}")
        n_x, n_u = rmpc.n_x, rmpc.n_u
        self.rmpc = rmpc
        self.max_size = max_size
        self.results: list[RMPCResult] = []
        self._inverse_factors = np.zeros((0, n_x, n_x))  # L^-1 with L L^T = Q: ||L^-1 x||^2 = x^T Q^-1 x
        self._usage = np.zeros(0)  # RobustMPC.input_usage of each
        self._H = np.zeros((0, n_x + n_u, n_x))  # [I; F] L of each (RobustMPC.output_gains)

    def __len__(self) -> int:
        return len(self.results)

    def add(self, results: list[RMPCResult]) -> None:
        """Store feasible ``results`` (those whose ``Q`` is not positive definite could never be certified: skipped)."""
        kept, factors = [], []
        for r in results:
            try:
                factors.append(np.linalg.cholesky(r.Q))
            except (np.linalg.LinAlgError, TypeError, ValueError):  # no Q, or not positive definite
                continue
            kept.append(r)
        if not kept or self.max_size == 0:
            return
        L = np.stack(factors)
        F = np.stack([r.F for r in kept])
        eye = np.broadcast_to(np.eye(self.rmpc.n_x), L.shape)
        self.results += kept
        self._inverse_factors = np.concatenate([self._inverse_factors, np.linalg.inv(L)])
        self._usage = np.concatenate([self._usage, [self.rmpc.input_usage(r) for r in kept]])
        self._H = np.concatenate([self._H, np.concatenate([eye, F], axis=1) @ L])
        if self.max_size is not None and len(self.results) > self.max_size:
            drop = len(self.results) - self.max_size
            del self.results[:drop]
            self._inverse_factors, self._usage, self._H = self._inverse_factors[drop:], self._usage[drop:], self._H[drop:]

    def find(
        self, x: np.ndarray, ellipsoid: np.ndarray | None, skip: RMPCResult | None = None, tol: float = 1e-7
    ) -> RMPCResult | None:
        """The stored solution that certifies deviation ``x`` and ``ellipsoid`` at the smallest scale, rescaled to it
        (``RobustMPC.rescaled``'s result), or None.  ``skip``: a stored result not to consider (already tried)."""
        x = self.rmpc._check_state(x)
        v = self._inverse_factors @ x
        alpha = np.maximum(np.einsum("ki,ki->k", v, v), 1e-12)
        fits = np.flatnonzero(alpha * self._usage <= 1.0 + tol)
        if skip is not None:
            fits = np.array([k for k in fits if self.results[k] is not skip], dtype=int)
        fits = fits[np.argsort(alpha[fits], kind="stable")]
        for start in range(0, fits.size, _BATCH):  # in order of scale: the first batch usually has a pass
            batch = fits[start : start + _BATCH]
            if ellipsoid is not None:
                batch = batch[alpha[batch] * self.rmpc.output_gains(ellipsoid, self._H[batch]) <= 1.0 + tol]
            if batch.size:
                return scaled_result(self.results[batch[0]], float(alpha[batch[0]]))
        return None


class SolutionLibrary(SolutionSet):
    """A fixed :class:`SolutionSet` given as arrays (``Q`` (K, n_x, n_x), ``G`` (K, n_u, n_x), ``gamma`` (K,)), with
    files.

    :param rmpc: the controller the solutions are for (its checks certify every use).
    :param Q: symmetric positive definite ``Q`` of each solution.
    :param G: ``G`` of each solution.
    :param gamma: ``gamma`` of each solution (finite, >= 0).
    """

    def __init__(self, rmpc: RobustMPC, Q: np.ndarray, G: np.ndarray, gamma: np.ndarray) -> None:
        super().__init__(rmpc)
        n_x, n_u = rmpc.n_x, rmpc.n_u
        Q, G, gamma = (np.asarray(a, dtype=float) for a in (Q, G, gamma))
        if Q.ndim != 3 or Q.shape[1:] != (n_x, n_x) or len(Q) == 0:
            raise ValueError(f"Q must have shape (K >= 1, {n_x}, {n_x}), got {Q.shape}")
        if G.shape != (len(Q), n_u, n_x):
            raise ValueError(f"G must have shape ({len(Q)}, {n_u}, {n_x}), got {G.shape}")
        if gamma.shape != (len(Q),):
            raise ValueError(f"gamma must have shape ({len(Q)},), got {gamma.shape}")
        if not (np.isfinite(Q).all() and np.isfinite(G).all() and np.isfinite(gamma).all() and (gamma >= 0).all()):
            raise ValueError("Q, G and gamma must be finite, gamma >= 0")
        if float(np.abs(Q - np.swapaxes(Q, 1, 2)).max()) > 1e-12 * max(1.0, float(np.abs(Q).max())):
            raise ValueError("every Q must be symmetric")
        try:
            np.linalg.cholesky(Q)
        except np.linalg.LinAlgError:
            raise ValueError("every Q must be positive definite") from None
        F = np.swapaxes(np.linalg.solve(Q, np.swapaxes(G, 1, 2)), 1, 2)  # G Q^-1 (Q symmetric)
        self.Q, self.G, self.gamma = Q, G, gamma
        self.add([RMPCResult(F[k], float(gamma[k]), True, "library", 0.0, Q[k], G[k]) for k in range(len(Q))])

    # ------------------------------------------------------------------ files
    def save(self, path: str | Path = LIBRARY_PATH) -> Path:
        """Write the solutions with the controller's fingerprint and a checksum (``.npz``)."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        np.savez_compressed(
            path,
            Q=self.Q,
            G=self.G,
            gamma=self.gamma,
            fingerprint=np.array(fingerprint(self.rmpc)),
            checksum=np.array(_checksum(self.Q, self.G, self.gamma)),
            format=np.array(_FORMAT),
        )
        return path

    @classmethod
    def load(cls, rmpc: RobustMPC, path: str | Path = LIBRARY_PATH) -> SolutionLibrary | None:
        """The library at ``path`` if it was built for ``rmpc`` (same :func:`fingerprint`), else None (also when
        the file does not exist).  A file whose arrays do not match their checksum raises ``ValueError``."""
        path = Path(path)
        if not path.is_file():
            return None
        key = (str(path.resolve()), path.stat().st_mtime_ns, fingerprint(rmpc))
        arrays = _LOADED.get(key)
        if arrays is None:
            with np.load(path, allow_pickle=False) as data:
                if str(data["format"]) != _FORMAT:
                    raise ValueError(f"{path}: not a solution library of format {_FORMAT!r}")
                if str(data["fingerprint"]) != key[2]:
                    return None
                arrays = (data["Q"], data["G"], data["gamma"])
                if str(data["checksum"]) != _checksum(*arrays):
                    raise ValueError(f"{path}: the stored solutions do not match their checksum (damaged file)")
            _LOADED[key] = arrays
        return cls(rmpc, *arrays)


_LOADED: dict[tuple[str, int, str], tuple[np.ndarray, np.ndarray, np.ndarray]] = {}


# ---------------------------------------------------------------------------------------------- building
#: Episodes recorded by :func:`build`: (scenario, evader, first seed, episodes).  Seeds from 900000 on are used by
#: nothing else (tests and benchmarks use small seeds and 1000-1049, 10000-10019).
BUILD_EPISODES: tuple[tuple[str, str, int, int], ...] = (
    ("paper", "jitter", 900000, 40),
    ("paper", "random", 900100, 6),
    ("paper", "waypoints", 900200, 6),
    ("paper", "hide", 900300, 6),
    ("paper", "flee", 900400, 6),
    ("urban", "jitter", 900500, 10),
    ("urban", "hide", 900600, 3),
    ("open", "jitter", 900700, 10),
)


class JitterEvader:
    """A uniformly random action every step (an untrained policy's motion), seeded by the env's reset."""

    def reset(self, scenario: Any, rng: np.random.Generator) -> None:
        self.rng = rng

    def __call__(self, observation: np.ndarray) -> np.ndarray:
        return self.rng.uniform(-1.0, 1.0, 2).astype(np.float32)


def build(episodes: tuple[tuple[str, str, int, int], ...] = BUILD_EPISODES, max_steps: int = 400) -> SolutionLibrary:
    """Run the reference (certified mode, no library) on ``episodes`` and keep every feasible solve."""
    import pursuit_env

    from .reference import ReferencePursuers

    Q, G, gamma = [], [], []
    rmpc = None
    for scenario, evader, seed, count in episodes:
        policy = JitterEvader() if evader == "jitter" else evader
        env = pursuit_env.parallel_env(scenario, evader_policy=policy, uncertainty="worst", max_steps=max_steps)
        pursuers = ReferencePursuers(env, library=None)
        rmpc = pursuers.rmpc
        solve = rmpc.solve

        def recording_solve(x: np.ndarray, ellipsoid: np.ndarray | None = None, solve: Any = solve) -> RMPCResult:
            result = solve(x, ellipsoid)
            if result.feasible:
                Q.append(result.Q)
                G.append(result.G)
                gamma.append(result.gamma)
            return result

        rmpc.solve = recording_solve
        for k in range(count):
            observations, _ = env.reset(seed=seed + k)
            pursuers.reset()
            while env.agents:
                observations, *_ = env.step(pursuers({a: observations[a] for a in env.unwrapped.pursuers}))
        env.close()
        del rmpc.solve  # back to the class's method
    if rmpc is None:
        raise ValueError("episodes must not be empty")
    return SolutionLibrary(rmpc, np.array(Q), np.array(G), np.array(gamma))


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

__all__ = ["LIBRARY_PATH", "SolutionLibrary", "SolutionSet", "build", "fingerprint"]
