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

Rebuild it (deterministic; a few minutes) after changing the model, the weights or the limits::

    python -m baselines.solution_library
"""

from __future__ import annotations

import argparse
import hashlib
import itertools
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from .rmpc import RMPCResult, RobustMPC, scaled_result

LIBRARY_PATH = Path(__file__).with_name("data") / "rmpc_solutions.npz"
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


def _signed_permutations(n: int) -> np.ndarray:
    """Every ``n x n`` signed permutation matrix, shape (n! 2^n, n, n)."""
    perms = np.eye(n)[np.array(list(itertools.permutations(range(n))))]  # row i of each is e_{perm(i)}; identity first
    signs = np.array(list(itertools.product((1.0, -1.0), repeat=n)))
    return (signs[None, :, :, None] * perms[:, None]).reshape(-1, n, n)


def _invariant(M: np.ndarray, left: np.ndarray, right: np.ndarray) -> np.ndarray:
    """Which ``k`` have ``left[k] @ M @ right[k].T == M`` exactly (stacks of signed permutations)."""
    return np.all(left @ M @ np.swapaxes(right, 1, 2) == M, axis=(1, 2))


class Symmetry(NamedTuple):
    """Signed permutations of the state (``T``), the input (``S``) and the output (``R``, with ``C T = R C``)."""

    T: np.ndarray
    S: np.ndarray
    R: np.ndarray


def symmetries(rmpc: RobustMPC) -> tuple[Symmetry, ...]:
    """The signed permutations that map ``rmpc``'s problem onto itself.

    Required, compared exactly: ``T A T^T = A`` and ``T B S^T = B`` (the nominal model), ``|T| Delta_A |T|^T =
    Delta_A`` and ``|T| Delta_B |S|^T = Delta_B`` (the box (8) is mapped onto itself: its entries are permuted
    among entries with the same bound), ``T Q_inf T^T = Q_inf``, ``S R_inf S^T = R_inf``, ``|S| u_max = u_max`` and
    ``C T = R C`` for a signed permutation ``R`` of the output.  Then a solution ``(Q, G, gamma)`` of Theorem 1
    (with the input-limit LMI) gives another one, its *image* ``(T Q T^T, S G T^T, gamma)`` with gain ``S F T^T``:
    every model ``[A_D | B_D]`` of the box is ``[T A_D' T^T | T B_D' S^T]`` for another model ``D'`` of the box, and
    the LMIs of the image at ``D`` are those of the original at ``D'`` under the congruence by ``diag(1, T, T, T, S)``
    (``X`` becomes ``S X S^T``, whose diagonal the limits permute onto themselves).  What depends on the step is
    checked for the image as for any solution; it reduces to the original's checks on a mirrored step:

    * containment: ``x^T (T Q T^T)^-1 x = (T^T x)^T Q^-1 (T^T x)``;
    * input usage on the ellipsoid: the same (``S`` permutes the inputs and their limits);
    * Proposition 2 at the safety ellipsoid ``Q_eps``: the original's at ``R^T Q_eps R`` (``T`` maps the vertices
      of the entries that reach the output onto themselves).

    For the quadrotor of ``pursuit_env.dynamics`` with the env's boxes these are 16: the 8 symmetries of the square
    on the horizontal plane (swap ``x``/``y`` with roll/pitch, flip either axis with the matching tilt) times the
    flip of altitude with thrust.  The identity comes first (the enumeration starts with it).  Candidates are
    enumerated for ``n_x <= 6``, ``n_u <= 4`` and ``n_y <= 4`` (46,080 x 384 matrices at most); larger problems get
    the identity only.
    """
    key = fingerprint(rmpc)
    found = _SYMMETRIES.get(key)
    if found is not None:
        return found
    n_x, n_u, n_y = rmpc.n_x, rmpc.n_u, rmpc.n_y
    identity = (Symmetry(np.eye(n_x), np.eye(n_u), np.eye(n_y)),)
    if n_x > 6 or n_u > 4 or n_y > 4:
        _SYMMETRIES[key] = identity
        return identity
    dA, dB = rmpc.delta[:, :n_x], rmpc.delta[:, n_x:]
    Ts, Ss, Rs = _signed_permutations(n_x), _signed_permutations(n_u), _signed_permutations(n_y)
    Ts = Ts[_invariant(rmpc.A, Ts, Ts) & _invariant(dA, np.abs(Ts), np.abs(Ts)) & _invariant(rmpc.state_weight, Ts, Ts)]
    limits = np.full(n_u, np.inf) if rmpc.input_limits is None else rmpc.input_limits
    Ss = Ss[_invariant(rmpc.input_weight, Ss, Ss) & np.all(np.abs(Ss) @ limits == limits, axis=1)]
    found_list = []
    for T in Ts:
        outputs = [R for R in Rs if np.array_equal(rmpc.C @ T, R @ rmpc.C)]
        for S in Ss:
            if outputs and np.array_equal(T @ rmpc.B @ S.T, rmpc.B) and np.array_equal(np.abs(T) @ dB @ np.abs(S).T, dB):
                found_list.append(Symmetry(T, S, outputs[0]))
    found = tuple(found_list)
    _SYMMETRIES[key] = found
    return found


_SYMMETRIES: dict[str, tuple[Symmetry, ...]] = {}


class SolutionSet:
    """Feasible solutions of ``rmpc``, searched for one that certifies a step once rescaled.

    Both the tracker's pool of the team's recent solves (``max_size`` of them, the newest kept) and the shipped
    :class:`SolutionLibrary` are such sets.  :meth:`find` applies ``RobustMPC.rescaled``'s checks -- containment at
    the scale ``alpha = x^T Q^-1 x``, the input limits and Proposition 2's output condition, each within ``tol`` --
    to all stored solutions at once.  What does not depend on the step is computed once, when a solution is added:
    ``L^-1`` (``Q = L L^T``), the input usage on ``E(Q)`` and Proposition 2's output Gram matrices
    (``RobustMPC.output_grams``), so the output check of a stored solution costs a few multiplications.

    :param rmpc: the controller the solutions are for.
    :param max_size: keep at most this many (the newest; >= 0), or ``None`` for no limit.
    """

    #: :meth:`find` first checks the output condition of this many candidates of smallest scale (and ties).
    FIRST_CANDIDATES = 256

    def __init__(self, rmpc: RobustMPC, max_size: int | None = None) -> None:
        if max_size is not None and (isinstance(max_size, bool) or not isinstance(max_size, int) or max_size < 0):
            raise ValueError(f"max_size must be an integer >= 0 or None, got {max_size!r}")
        n_x, n_u = rmpc.n_x, rmpc.n_u
        self.rmpc = rmpc
        self.max_size = max_size
        self.results: list[RMPCResult] = []
        self._inverse_factors = np.zeros((0, n_x, n_x))  # L^-1 with L L^T = Q: ||L^-1 x||^2 = x^T Q^-1 x
        self._usage = np.zeros(0)  # RobustMPC.input_usage of each
        # Proposition 2's data of each: output Gram matrices, or [I; F] L when the box has too many vertices for them
        self._grams: np.ndarray | None = rmpc.output_grams(np.zeros((0, n_x + n_u, n_x)))
        self._H = None if self._grams is not None else np.zeros((0, n_x + n_u, n_x))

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
        Q = np.stack([r.Q for r in kept])
        H = np.concatenate([np.broadcast_to(np.eye(self.rmpc.n_x), L.shape), F], axis=1) @ L
        self.results += kept
        self._inverse_factors = np.concatenate([self._inverse_factors, np.linalg.inv(L)])
        self._usage = np.concatenate([self._usage, self.rmpc.input_usages(F, Q)])
        if self._grams is not None:
            self._grams = np.concatenate([self._grams, self.rmpc.output_grams(H)])
        else:
            self._H = np.concatenate([self._H, H])
        if self.max_size is not None and len(self.results) > self.max_size:
            drop = len(self.results) - self.max_size
            del self.results[:drop]
            self._inverse_factors, self._usage = self._inverse_factors[drop:], self._usage[drop:]
            if self._grams is not None:
                self._grams = self._grams[drop:]
            else:
                self._H = self._H[drop:]

    def _chunks(self, scale: np.ndarray) -> list[np.ndarray]:
        """Indices of the finite ``scale`` entries in two groups: the ``FIRST_CANDIDATES`` smallest (ties included),
        where a pass usually is, then the rest; each in index order."""
        if len(scale) > self.FIRST_CANDIDATES:
            threshold = np.partition(scale, self.FIRST_CANDIDATES - 1)[self.FIRST_CANDIDATES - 1]
            return [np.flatnonzero(scale <= threshold), np.flatnonzero((scale > threshold) & (scale < np.inf))]
        return [np.flatnonzero(scale < np.inf)]

    def find(
        self, x: np.ndarray, ellipsoid: np.ndarray | None, skip: RMPCResult | None = None, tol: float = 1e-7
    ) -> RMPCResult | None:
        """The candidate that certifies deviation ``x`` and ``ellipsoid`` at the smallest scale (the first of equal
        scales), rescaled to it (``RobustMPC.rescaled``'s result), or None.  The candidates are the stored solutions
        (a :class:`SolutionLibrary` adds their images).  ``skip``: a stored result not to consider (already tried)."""
        x = self.rmpc._check_state(x)
        alpha, usage = self._scales(x)
        scale = np.where(alpha * usage <= 1.0 + tol, alpha, np.inf)  # inf: does not fit
        self._exclude(scale, skip)
        gains = None if ellipsoid is None else self._gains(ellipsoid)
        for chunk in self._chunks(scale):
            if gains is not None and chunk.size:
                chunk = chunk[scale[chunk] * gains(chunk) <= 1.0 + tol]
            if chunk.size:
                k = int(chunk[np.argmin(scale[chunk])])
                return scaled_result(self._candidate(k), float(alpha[k]))
        return None

    # -- what find() asks of the candidates (SolutionLibrary overrides these to search the images too)
    def _scales(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Each candidate's scale ``alpha = x^T Q^-1 x`` (at least 1e-12) and its input usage on ``E(Q)``."""
        n = len(self.results)
        v = (self._inverse_factors.reshape(-1, self.rmpc.n_x) @ x).reshape(n, self.rmpc.n_x)  # one matrix-vector product
        return np.maximum(np.einsum("ki,ki->k", v, v), 1e-12), self._usage

    def _exclude(self, scale: np.ndarray, skip: RMPCResult | None) -> None:
        if skip is not None:
            for k, r in enumerate(self.results):
                if r is skip:
                    scale[k] = np.inf

    def _gains(self, ellipsoid: np.ndarray) -> Callable[[np.ndarray], np.ndarray]:
        """Proposition 2's output gain at ``ellipsoid`` of candidates ``index`` (the ellipsoid checked once)."""
        if self._grams is not None:
            Le = self.rmpc._ellipsoid_factor(ellipsoid)
            return lambda index: self.rmpc.factor_gains(Le, self._grams[index])
        return lambda index: self.rmpc.output_gains(ellipsoid, self._H[index])

    def _candidate(self, k: int) -> RMPCResult:
        return self.results[k]


class SolutionLibrary(SolutionSet):
    """A fixed :class:`SolutionSet` given as arrays (``Q`` (K, n_x, n_x), ``G`` (K, n_u, n_x), ``gamma`` (K,)), with
    files.

    With ``symmetric`` (the default) :meth:`find` also searches every solution's images under the problem's
    :func:`symmetries` (16 for the quadrotor), so each solve recorded covers the mirrored and rotated situations
    too.  The images are not stored: the image under ``(T, S, R)`` certifies ``(x, Q_eps)`` exactly when the
    original certifies ``(T^T x, R^T Q_eps R)``, at the same scale, so the search runs on the originals with the
    mirrored steps (one matrix product for all of them); of equal scales the first in (symmetry, stored) order
    wins.  ``len()`` counts the stored solutions.  ``find``'s ``skip`` is not supported (a library holds no earlier
    results of the caller's).

    :param rmpc: the controller the solutions are for (its checks certify every use).
    :param Q: symmetric positive definite ``Q`` of each solution.
    :param G: ``G`` of each solution.
    :param gamma: ``gamma`` of each solution (finite, >= 0).
    :param symmetric: also search the images of each solution under :func:`symmetries`.
    """

    def __init__(self, rmpc: RobustMPC, Q: np.ndarray, G: np.ndarray, gamma: np.ndarray, symmetric: bool = True) -> None:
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
        if not isinstance(symmetric, bool):
            raise ValueError(f"symmetric must be True or False, got {symmetric!r}")
        self.Q, self.G, self.gamma = Q, G, gamma
        self.symmetric = symmetric
        self.maps = symmetries(rmpc) if symmetric else (Symmetry(np.eye(n_x), np.eye(n_u), np.eye(rmpc.n_y)),)
        F = np.swapaxes(np.linalg.solve(Q, np.swapaxes(G, 1, 2)), 1, 2)  # G Q^-1 (Q symmetric)
        self.add([RMPCResult(F[k], float(gamma[k]), True, "library", 0.0, Q[k], G[k]) for k in range(len(Q))])
        self._mirrors = np.stack([m.T.transpose() for m in self.maps], axis=-1)  # (n_x, n_x, M): T^T of every map
        self._stacked_inverse_factors = np.ascontiguousarray(self._inverse_factors.reshape(-1, n_x).T)  # (n_x, K n_x)
        self._image_usage = np.tile(self._usage, len(self.maps))  # the same for every image
        self._R = np.stack([m.R for m in self.maps])  # (M, n_y, n_y)
        self._Rt = np.swapaxes(self._R, 1, 2)

    def image(self, index: int, symmetry: int) -> RMPCResult:
        """Stored solution ``index`` mapped by ``self.maps[symmetry]`` (the stored result itself for the identity)."""
        base = self.results[index]
        if symmetry == 0:
            return base
        T, S, _ = self.maps[symmetry]
        return RMPCResult(S @ base.F @ T.T, base.gamma, True, "library", 0.0, T @ base.Q @ T.T, S @ base.G @ T.T)

    # -- find() over the images: candidate k is the image of stored solution k % n under map k // n
    def _scales(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        n, n_x, m = len(self.results), self.rmpc.n_x, len(self.maps)
        mirrored = np.einsum("ijm,j->mi", self._mirrors, x)  # (M, n_x): T^T x for every map
        v = (mirrored @ self._stacked_inverse_factors).reshape(m, n, n_x)  # one matrix product: L^-1 T^T x
        return np.maximum(np.einsum("mki,mki->mk", v, v), 1e-12).ravel(), self._image_usage

    def _exclude(self, scale: np.ndarray, skip: RMPCResult | None) -> None:
        if skip is not None:
            raise ValueError("skip is not supported by a SolutionLibrary")

    def _gains(self, ellipsoid: np.ndarray) -> Callable[[np.ndarray], np.ndarray]:
        """Proposition 2 of an image under ``(T, S, R)`` is the original's at ``R^T Q_eps R``."""
        self.rmpc._ellipsoid_factor(ellipsoid)  # checks it (the error solve() would raise)
        E = np.asarray(ellipsoid, dtype=float)
        mirrored_ellipsoids = self._Rt @ (0.5 * (E + E.T)) @ self._R
        n = len(self.results)
        if self._grams is not None:
            factors = np.linalg.cholesky(mirrored_ellipsoids)  # positive definite, as E is
            return lambda chunk: self.rmpc.factor_gains(factors[chunk // n], self._grams[chunk % n])

        def gains(chunk: np.ndarray) -> np.ndarray:
            maps, index = np.divmod(chunk, n)
            out = np.empty(chunk.size)
            for k in np.unique(maps):
                sel = maps == k
                out[sel] = self.rmpc.output_gains(mirrored_ellipsoids[k], self._H[index[sel]])
            return out

        return gains

    def _candidate(self, k: int) -> RMPCResult:
        n = len(self.results)
        return self.image(k % n, k // n)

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
#: Episodes recorded by :func:`build`, in order: (scenario, evader, first seed, episodes, steps per episode).  Seeds
#: from 900000 on are used by nothing else (tests and benchmarks use small seeds and 1000-1049, 10000-10019).  The
#: short episodes at the end record the starts (pursuers at rest, the dummy evader up to ``r_max`` away), which
#: every training episode begins with.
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
)


class JitterEvader:
    """A uniformly random action every step (an untrained policy's motion), seeded by the env's reset."""

    def reset(self, scenario: Any, rng: np.random.Generator) -> None:
        self.rng = rng

    def __call__(self, observation: np.ndarray) -> np.ndarray:
        return self.rng.uniform(-1.0, 1.0, 2).astype(np.float32)


def build(episodes: tuple[tuple[str, str, int, int, int], ...] = BUILD_EPISODES) -> SolutionLibrary:
    """Run the reference (certified mode) on ``episodes`` and keep every feasible solve.

    Each group of episodes runs with the library recorded so far (with its symmetric images), so what it adds are
    the situations that library did not cover yet.
    """
    import pursuit_env

    from .reference import ReferencePursuers

    Q: list[np.ndarray] = []
    G: list[np.ndarray] = []
    gamma: list[float] = []
    library = None
    for scenario, evader, seed, count, max_steps in episodes:
        policy = JitterEvader() if evader == "jitter" else evader
        env = pursuit_env.parallel_env(scenario, evader_policy=policy, uncertainty="worst", max_steps=max_steps)
        pursuers = ReferencePursuers(env, library=library)
        rmpc = pursuers.rmpc
        solve = rmpc.solve

        def recording_solve(
            x: np.ndarray, ellipsoid: np.ndarray | None = None, solve: Any = solve, rmpc: RobustMPC = rmpc
        ) -> RMPCResult:
            result = solve(x, ellipsoid)
            if result.feasible:
                usage = rmpc.input_usage(result)
                # over the limits by the solver's accuracy: store the same gain on E(Q / usage), which keeps them
                stored = scaled_result(result, 1.0 / usage) if usage > 1.0 else result
                Q.append(stored.Q)
                G.append(stored.G)
                gamma.append(stored.gamma)
            return result

        rmpc.solve = recording_solve
        for k in range(count):
            observations, _ = env.reset(seed=seed + k)
            pursuers.reset()
            while env.agents:
                observations, *_ = env.step(pursuers({a: observations[a] for a in env.unwrapped.pursuers}))
        env.close()
        del rmpc.solve  # back to the class's method
        if Q:
            library = SolutionLibrary(rmpc, np.array(Q), np.array(G), np.array(gamma))
    if library is None:
        raise ValueError("episodes must not be empty and must record at least one solve")
    return library


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description="Rebuild the shipped RMPC solution library.")
    parser.add_argument("--out", type=Path, default=LIBRARY_PATH)
    args = parser.parse_args(argv)
    start = time.perf_counter()
    # run as ``python -m``, this file is ``__main__``, whose classes are not the package's that the tracker checks
    from baselines.solution_library import build as package_build

    library = package_build()
    path = library.save(args.out)
    print(f"{len(library)} solutions -> {path} ({path.stat().st_size / 1024:.0f} KiB) in {time.perf_counter() - start:.0f} s")


if __name__ == "__main__":
    main()

__all__ = ["LIBRARY_PATH", "SolutionLibrary", "SolutionSet", "build", "fingerprint", "symmetries"]
