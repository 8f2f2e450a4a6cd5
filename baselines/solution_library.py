"""A fixed library of robust-MPC solutions that the certified mode tries before it solves.

Why it is safe.  A feasible solution ``(Q, G, gamma)`` of Theorem 1 has two kinds of guarantees.  The robust
invariance and cost decrease (LMI (13) over the whole box (8)) and the input limits do not depend on the state or
the safety ellipse, and they survive scaling: ``(alpha Q, alpha G, alpha gamma)`` satisfies them too, with the
same gain ``F = G Q^-1``.  What depends on the step -- that ``E(alpha Q)`` holds the current deviation, that the
inputs stay in their limits on it, and Proposition 2's output condition for the current safety ellipse -- is checked
for the step with ``RobustMPC.rescaled``'s checks (:meth:`SolutionSet.find`), as for the tracker's pool of its own
earlier solutions.  So a solution computed once, for any state, certifies any later state whose checks pass.  This
library is a set of such solutions, recorded from solves on episodes that no test or benchmark uses
(``baselines.library_build``), and shipped with the package.

Why it does not break reproducibility.  The library is data that never changes during a run, so an episode
depends on its seed only (unlike a pool kept across episodes).

When it is used.  Only by a controller whose model, box, weights, input limits and output matrix are the ones it
was built for (a SHA-256 :func:`fingerprint` of them is stored and compared); otherwise :meth:`SolutionLibrary.load`
warns (once per file and controller) and returns None, and the tracker solves as before.

Verified, not trusted.  A checksum only says the file is the one that was written.  So before a file's solutions are
used in a process, :func:`verify` checks every one against Theorem 1's LMI at every vertex of the box and against
the input-limit LMI, with plain linear algebra; a file with a failing solution is refused with a ``ValueError``
naming it, whatever its checksum says.  The symmetric images the search also uses are exact transforms that map the
box onto itself (:func:`symmetries`), so they hold when the stored solutions hold.  From the command line::

    python -m baselines.solution_library --verify [PATH]

prints a one-line verdict and exits non-zero, naming the first failing solution, when one fails.

Rebuild it (deterministic) after changing the model, the weights or the limits::

    python -m baselines.library_build
"""

from __future__ import annotations

import argparse
import hashlib
import itertools
import sys
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import NamedTuple

import numpy as np

from pursuit_env.checks import flag, integer, matrix
from pursuit_env.scenarios import load_scenario, scenario_names
from pursuit_env.team import input_limits, model_set

from .certificate import RMPCResult, scaled_result
from .certified_search import ellipse_factors, smallest_certified
from .library_verify import theorem1_margins, verify
from .rmpc import RobustMPC, default_weights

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


def _solutions(Q: object, G: object, gamma: object, n_x: int, n_u: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(Q, G, gamma)`` as float arrays of K >= 1 solutions, each ``Q`` symmetric positive definite, ``gamma``
    finite and >= 0 (``ValueError`` naming the array otherwise)."""
    Q = np.asarray(Q, dtype=float)
    if Q.ndim != 3 or Q.shape[1:] != (n_x, n_x) or len(Q) == 0:
        raise ValueError(f"Q must have shape (K >= 1, {n_x}, {n_x}), got {Q.shape}")
    Q = matrix("Q", Q, Q.shape)
    G = matrix("G", G, (len(Q), n_u, n_x))
    gamma = matrix("gamma", gamma, (len(Q),))
    if not (gamma >= 0).all():
        raise ValueError("gamma must be >= 0")
    if float(np.abs(Q - np.swapaxes(Q, 1, 2)).max()) > 1e-12 * max(1.0, float(np.abs(Q).max())):
        raise ValueError("every Q must be symmetric")
    try:
        np.linalg.cholesky(Q)
    except np.linalg.LinAlgError:
        raise ValueError("every Q must be positive definite") from None
    return Q, G, gamma


class SolutionSet:
    """Feasible solutions of ``rmpc``, searched for one that certifies a step once rescaled.

    Both the tracker's pool of the team's recent solves (``max_size`` of them, the newest kept) and the shipped
    :class:`SolutionLibrary` are such sets.  :meth:`find` applies ``RobustMPC.rescaled``'s checks -- containment at
    the scale ``alpha = x^T Q^-1 x``, the input limits and Proposition 2's output condition, each within ``tol`` --
    to all stored solutions at once.  What does not depend on the step is computed once, when a solution is added:
    ``L^-1`` (``Q = L L^T``), the input usage on ``E(Q)`` (``RobustMPC.input_usages``) and Proposition 2's data
    (``RobustMPC.output_data``), so the output check of a stored solution (``RobustMPC.output_gains``) costs a few
    multiplications.

    :param rmpc: the controller the solutions are for.
    :param max_size: keep at most this many (the newest; >= 0), or ``None`` for no limit.
    """

    #: :meth:`find` first checks the output condition of this many candidates of smallest scale (and ties).
    FIRST_CANDIDATES = 256

    def __init__(self, rmpc: RobustMPC, max_size: int | None = None) -> None:
        n_x, n_u = rmpc.n_x, rmpc.n_u
        self.rmpc = rmpc
        self.max_size = None if max_size is None else integer("max_size", max_size, low=0)
        self.results: list[RMPCResult] = []
        self._inverse_factors = np.zeros((0, n_x, n_x))  # L^-1 with L L^T = Q: ||L^-1 x||^2 = x^T Q^-1 x
        self._usage = np.zeros(0)  # RobustMPC.input_usage of each
        self._output = rmpc.output_data(np.zeros((0, n_u, n_x)), np.zeros((0, n_x, n_x)))  # Proposition 2's data of each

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
        self.results += kept
        self._inverse_factors = np.concatenate([self._inverse_factors, np.linalg.inv(L)])
        self._usage = np.concatenate([self._usage, self.rmpc.input_usages(F, Q)])
        self._output = np.concatenate([self._output, self.rmpc.output_data(F, L)])
        if self.max_size is not None and len(self.results) > self.max_size:
            drop = len(self.results) - self.max_size
            del self.results[:drop]
            self._inverse_factors = self._inverse_factors[drop:]
            self._usage = self._usage[drop:]
            self._output = self._output[drop:]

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
        found = self.search(x, ellipsoid, skip, tol)
        return None if found is None else scaled_result(*found)

    def search(
        self, x: np.ndarray, ellipsoid: np.ndarray | None, skip: RMPCResult | None = None, tol: float = 1e-7
    ) -> tuple[RMPCResult, float] | None:
        """:meth:`find`'s candidate unscaled, with its scale: ``(candidate, alpha)``, or None.

        With a two-dimensional output and the exact vertex check (the quadrotor's case) the search is one compiled
        loop (``baselines.certified_search.smallest_certified``); otherwise the numpy formulation below, which
        gives the same candidate."""
        x = self.rmpc.check_state(x)
        if self._output.ndim == 4 and self.rmpc.n_y == 2:
            return self._search_compiled(x, ellipsoid, skip, tol)
        return self._search_numpy(x, ellipsoid, skip, tol)

    def _search_compiled(
        self, x: np.ndarray, ellipsoid: np.ndarray | None, skip: RMPCResult | None, tol: float
    ) -> tuple[RMPCResult, float] | None:
        factors = _NO_FACTORS if ellipsoid is None else self._ellipse_factors(ellipsoid)
        index, alpha = smallest_certified(
            self._inverse_factors, self._usage, self._output, self._states(x), factors, ellipsoid is not None,
            tol, self._skip_index(skip),
        )  # fmt: skip
        return None if index < 0 else (self._candidate(index), float(alpha))

    def _search_numpy(
        self, x: np.ndarray, ellipsoid: np.ndarray | None, skip: RMPCResult | None, tol: float
    ) -> tuple[RMPCResult, float] | None:
        alpha, usage = self._scales(x)
        scale = np.where(alpha * usage <= 1.0 + tol, alpha, np.inf)  # inf: does not fit
        self._exclude(scale, skip)
        gains = None if ellipsoid is None else self._gains(ellipsoid)
        for chunk in self._chunks(scale):
            if gains is not None and chunk.size:
                chunk = chunk[scale[chunk] * gains(chunk) <= 1.0 + tol]
            if chunk.size:
                k = int(chunk[np.argmin(scale[chunk])])
                return self._candidate(k), float(alpha[k])
        return None

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """What the search reads of the stored solutions: ``L^-1`` (K, n_x, n_x), the input usages (K,) and
        Proposition 2's data (``RobustModel.output_data``)."""
        return self._inverse_factors, self._usage, self._output

    def clear(self) -> None:
        """Forget every stored solution."""
        del self.results[:]
        self._inverse_factors = self._inverse_factors[:0]
        self._usage = self._usage[:0]
        self._output = self._output[:0]

    # -- what the compiled search asks of the candidates (SolutionLibrary overrides these for the images)
    def _states(self, x: np.ndarray) -> np.ndarray:
        """The deviation each image sees, shape (M, n_x): here the one identity image."""
        return x[None]

    def _ellipse_factors(self, ellipsoid: np.ndarray) -> np.ndarray:
        """Lower Cholesky factors of the ellipse each image sees, (M, 2, 2) (``ValueError`` for an invalid one)."""
        return _checked_factors(self.rmpc, ellipsoid, _IDENTITY2)

    def _skip_index(self, skip: RMPCResult | None) -> int:
        if skip is not None:
            for k, r in enumerate(self.results):
                if r is skip:
                    return k
        return -1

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
        Le = self.rmpc.ellipsoid_factor(ellipsoid)
        return lambda index: self.rmpc.output_gains(Le, self._output[index])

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
        self.Q, self.G, self.gamma = Q, G, gamma = _solutions(Q, G, gamma, n_x, n_u)
        self.symmetric = symmetric = flag("symmetric", symmetric)
        self.maps = symmetries(rmpc) if symmetric else (Symmetry(np.eye(n_x), np.eye(n_u), np.eye(rmpc.n_y)),)
        F = np.swapaxes(np.linalg.solve(Q, np.swapaxes(G, 1, 2)), 1, 2)  # G Q^-1 (Q symmetric)
        self.add([RMPCResult(F[k], float(gamma[k]), True, "library", 0.0, Q[k], G[k]) for k in range(len(Q))])
        self._mirrors = np.stack([m.T.transpose() for m in self.maps], axis=-1)  # (n_x, n_x, M): T^T of every map
        self._stacked_inverse_factors = np.ascontiguousarray(self._inverse_factors.reshape(-1, n_x).T)  # (n_x, K n_x)
        self._image_usage = np.tile(self._usage, len(self.maps))  # the same for every image
        self._R = np.stack([m.R for m in self.maps])  # (M, n_y, n_y)
        self._Rt = np.swapaxes(self._R, 1, 2)
        self.verified = False  # set by check(); load() checks the file before it builds a library

    def check(self) -> SolutionLibrary:
        """Verify every stored solution (:func:`verify`) once; ``ValueError`` naming the first that fails."""
        if not self.verified:
            failure = verify(self.rmpc, self.Q, self.G, self.gamma)
            if failure is not None:
                raise ValueError(f"library: {failure}; the library is refused")
            self.verified = True
        return self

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

    def _states(self, x: np.ndarray) -> np.ndarray:
        return np.einsum("ijm,j->mi", self._mirrors, x)  # T^T x for every map (exact: signed permutations)

    def _ellipse_factors(self, ellipsoid: np.ndarray) -> np.ndarray:
        return _checked_factors(self.rmpc, ellipsoid, self._R)

    def _skip_index(self, skip: RMPCResult | None) -> int:
        self._exclude(np.zeros(0), skip)
        return -1

    def _gains(self, ellipsoid: np.ndarray) -> Callable[[np.ndarray], np.ndarray]:
        """Proposition 2 of an image under ``(T, S, R)`` is the original's at ``R^T Q_eps R``."""
        self.rmpc.ellipsoid_factor(ellipsoid)  # checks it (the error solve() would raise)
        E = np.asarray(ellipsoid, dtype=float)
        factors = np.linalg.cholesky(self._Rt @ (0.5 * (E + E.T)) @ self._R)  # positive definite, as E is
        n = len(self.results)
        return lambda chunk: self.rmpc.output_gains(factors[chunk // n], self._output[chunk % n])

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
        """The library at ``path`` if it was built for ``rmpc`` (same :func:`fingerprint`) and every solution in it
        passes :func:`verify`; None when the file does not exist, or (with a warning, once per file and controller)
        when it was built for another controller.  A damaged file (its arrays do not match their checksum) or one
        with a failing solution raises ``ValueError``.  A file is read and verified once per process."""
        path = Path(path)
        if not path.is_file():
            return None
        key = (str(path.resolve()), path.stat().st_mtime_ns, fingerprint(rmpc))
        arrays = _LOADED.get(key)
        if arrays is None:
            arrays = _read(path, key[2])
            if arrays is None:
                if key not in _WARNED:
                    _WARNED.add(key)
                    warnings.warn(
                        f"{path} was built for another controller (model, box, weights or input limits); "
                        "it is not used, and the certified mode solves without it",
                        stacklevel=3,
                    )
                return None
            try:
                arrays = _solutions(*arrays, rmpc.n_x, rmpc.n_u)  # shapes first: verify() names solutions by index
            except ValueError as exc:
                raise ValueError(f"{path}: {exc}; the library is refused") from None
            failure = verify(rmpc, *arrays)
            if failure is not None:
                raise ValueError(f"{path}: {failure}; the library is refused")
            _LOADED[key] = arrays
        library = cls(rmpc, *arrays)
        library.verified = True  # the file's solutions passed verify() above
        return library


def _read(path: Path, expected_fingerprint: str) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """The stored ``(Q, G, gamma)`` of a library file built for the controller with ``expected_fingerprint`` (None
    for another controller); ``ValueError`` for another format or a checksum that does not match."""
    with np.load(path, allow_pickle=False) as data:
        if str(data["format"]) != _FORMAT:
            raise ValueError(f"{path}: not a solution library of format {_FORMAT!r}")
        if str(data["fingerprint"]) != expected_fingerprint:
            return None
        arrays = (data["Q"], data["G"], data["gamma"])
        if str(data["checksum"]) != _checksum(*arrays):
            raise ValueError(f"{path}: the stored solutions do not match their checksum (damaged file)")
    return arrays


_IDENTITY2 = np.eye(2)[None]
_NO_FACTORS = np.zeros((1, 2, 2))


def _checked_factors(rmpc: RobustMPC, ellipsoid: object, rotations: np.ndarray) -> np.ndarray:
    """``ellipse_factors`` of a safety ellipse, ``ValueError`` (that of ``RobustModel.check_ellipsoid``) when it is
    not a finite symmetric positive definite 2 x 2 matrix."""
    E = matrix("ellipsoid", ellipsoid, (2, 2))
    out = np.empty((len(rotations), 2, 2))
    e00, e01, e10, e11 = E.ravel().tolist()
    scale = max(1.0, abs(e00), abs(e01), abs(e10), abs(e11))
    if abs(e01 - e10) > 1e-8 * scale or not ellipse_factors(E, rotations, out):
        E = rmpc.check_ellipsoid(E)  # raises, unless only the factorisation above lost to rounding
        out[:] = np.linalg.cholesky(np.swapaxes(rotations, 1, 2) @ E @ rotations)
    return out


_LOADED: dict[tuple[str, int, str], tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
_WARNED: set[tuple[str, int, str]] = set()


def _builtin_controllers() -> list[RobustMPC]:
    """The reference's RMPC for every built-in scenario (what a library file may have been built for)."""
    controllers = []
    for name in scenario_names():
        s = load_scenario(name)
        controllers.append(RobustMPC.from_uncertainty(model_set(s), *default_weights(), input_limits=input_limits(s)))
    return controllers


def verify_file(path: str | Path = LIBRARY_PATH) -> str:
    """The verdict on a library file, as one line; ``ValueError`` naming what fails (a damaged file, a failing
    solution, or no built-in controller it fits)."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{path}: no such file")
    for rmpc in _builtin_controllers():
        arrays = _read(path, fingerprint(rmpc))
        if arrays is not None:
            failure = verify(rmpc, *_solutions(*arrays, rmpc.n_x, rmpc.n_u))
            if failure is not None:
                raise ValueError(f"{path}: {failure}")
            return f"{path}: all {len(arrays[0])} solutions satisfy Theorem 1 at every vertex of the box and the input limits"
    raise ValueError(f"{path}: built for none of the built-in scenarios' controllers ({', '.join(scenario_names())})")


def main(argv: list[str] | None = None) -> int:
    """``python -m baselines.solution_library --verify [PATH]``: the one-line verdict; exit status 1 on a failure."""
    parser = argparse.ArgumentParser(prog="python -m baselines.solution_library", description=verify_file.__doc__)
    parser.add_argument("--verify", nargs="?", const=str(LIBRARY_PATH), metavar="PATH", required=True)
    args = parser.parse_args(argv)
    try:
        print(verify_file(args.verify))
    except ValueError as exc:
        print(f"refused: {exc}", file=sys.stderr)
        return 1
    return 0


__all__ = [
    "LIBRARY_PATH",
    "SolutionLibrary",
    "SolutionSet",
    "Symmetry",
    "fingerprint",
    "symmetries",
    "theorem1_margins",
    "verify",
    "verify_file",
]


if __name__ == "__main__":
    sys.exit(main())
