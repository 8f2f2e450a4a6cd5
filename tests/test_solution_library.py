"""The shipped RMPC solution library: every stored solution is certified, it is used only where it fits, a
damaged file is refused, and what it returns keeps the guarantees of a solve."""

from __future__ import annotations

import itertools
import warnings

import numpy as np
import pytest

import pursuit_env
from baselines import library_build
from baselines.certificate import scaled_result
from baselines.rmpc import RMPCResult, RobustMPC, default_weights
from baselines import solution_library
from baselines.solution_library import (
    LIBRARY_PATH,
    SolutionLibrary,
    SolutionSet,
    fingerprint,
    symmetries,
    theorem1_margins,
)
from baselines.tracking import SafeTracker


def _tracker(scenario: str = "paper", **kwargs) -> SafeTracker:
    env = pursuit_env.parallel_env(scenario)
    return SafeTracker(env.unwrapped.scenario, env.unwrapped.pursuer_uncertainty, **kwargs)


@pytest.fixture(scope="module")
def shipped() -> SolutionLibrary:
    library = _tracker().library
    assert library is not None, f"{LIBRARY_PATH} is missing or was built for another controller: rebuild it"
    return library


@pytest.mark.parametrize("scenario", ["paper", "open", "urban"])
def test_the_shipped_library_fits_every_built_in_scenario(scenario):
    tracker = _tracker(scenario)
    assert tracker.library is not None and len(tracker.library) >= 500
    assert _tracker(scenario, library=None).library is None


def _theorem1_worst(rmpc: RobustMPC, Q: np.ndarray, G: np.ndarray, gamma: np.ndarray) -> float:
    """Smallest eigenvalue (relative to the matrix size) of Theorem 1's LMI over every vertex of the box and every
    solution ``(Q[k], G[k], gamma[k])``."""
    return float(theorem1_margins(rmpc, Q, G, gamma).min())


def test_every_stored_solution_satisfies_theorem_1_at_every_vertex_and_the_input_limits(shipped):
    assert _theorem1_worst(shipped.rmpc, shipped.Q, shipped.G, shipped.gamma) >= -1e-7  # Clarabel's tolerances: 1e-8
    usage = np.array([shipped.rmpc.input_usage(r) for r in shipped.results])
    assert usage.max() <= 1.0 + 1e-12  # build() stores solutions over the limits by solver accuracy scaled to them


def test_the_quadrotor_problem_has_the_16_symmetries_of_the_square_times_the_altitude_flip(shipped):
    rmpc = shipped.rmpc
    maps = symmetries(rmpc)
    assert len(maps) == 16
    assert np.array_equal(maps[0].T, np.eye(6)) and np.array_equal(maps[0].S, np.eye(3))
    for T, S, R in maps:
        assert np.array_equal(T @ rmpc.A @ T.T, rmpc.A) and np.array_equal(T @ rmpc.B @ S.T, rmpc.B)
        assert np.array_equal(np.abs(T) @ rmpc.delta @ np.abs(np.block([[T, 0 * rmpc.B], [0 * rmpc.B.T, S]])).T, rmpc.delta)
        assert np.array_equal(rmpc.C @ T, R @ rmpc.C)
    # a box that bounds roll's effect more loosely than pitch's breaks the x/y swap: the 4 axis flips x altitude flip
    delta = rmpc.delta.copy()
    delta[4, 6 + 1] *= 2.0
    lopsided = RobustMPC(rmpc.A, rmpc.B, delta, *default_weights(), rmpc.input_limits)
    assert len(symmetries(lopsided)) == 8


def test_images_of_stored_solutions_satisfy_theorem_1_and_the_limits(shipped):
    rmpc = shipped.rmpc
    pick = np.arange(0, len(shipped), 25)
    images = [shipped.image(int(k), s) for s in range(len(shipped.maps)) for k in pick]
    Q, G, gamma = (np.array([getattr(r, name) for r in images]) for name in ("Q", "G", "gamma"))
    assert _theorem1_worst(rmpc, Q, G, gamma) >= -1e-7
    assert max(rmpc.input_usage(r) for r in images) <= 1.0 + 1e-12


def test_searching_mirrored_steps_equals_searching_stored_images(shipped):
    """``SolutionLibrary.find`` runs the originals on mirrored steps; a plain set holding every image explicitly
    (in the same symmetry-major order) must choose the same solution at the same scale."""
    rmpc = shipped.rmpc
    originals = SolutionLibrary(rmpc, *(a[:60] for a in _arrays(shipped)))
    explicit = SolutionSet(rmpc)
    explicit.add([originals.image(k, s) for s in range(len(originals.maps)) for k in range(len(originals))])
    plain = SolutionLibrary(rmpc, *(a[:60] for a in _arrays(shipped)), symmetric=False)
    rng = np.random.default_rng(11)
    found = images_chosen = 0
    for _ in range(60):
        x, ellipse = _random_step(rng, reach=0.6, speed=0.4, smallest_axis=0.3)
        got, want, base = originals.find(x, ellipse), explicit.find(x, ellipse), plain.find(x, ellipse)
        assert (got is None) == (want is None)
        if got is None:
            assert base is None
            continue
        found += 1
        images_chosen += base is None or not np.array_equal(got.F, base.F)  # an image at a smaller scale
        np.testing.assert_allclose(got.Q, want.Q, rtol=1e-9, atol=1e-15)
        np.testing.assert_allclose(got.F, want.F, rtol=1e-9, atol=1e-15)
        assert rmpc.rescaled(x, ellipse, got, tol=1e-6) is not None
    # the comparison ran on a quarter of the draws at least, and the images decided some of them (covered a step the
    # originals do not, or covered it at a smaller scale)
    assert found >= 15 and images_chosen >= 1


def test_found_solutions_keep_the_state_in_E_and_the_safety_ellipse_under_vertex_models(shipped):
    rmpc = shipped.rmpc
    rng = np.random.default_rng(7)
    found = 0
    for _ in range(60):
        x, ellipse = _random_step(rng, reach=0.4, speed=0.3, smallest_axis=0.35)
        result = shipped.find(x, ellipse)
        if result is None:
            continue
        found += 1
        assert rmpc.certificate_holds(x, ellipse, result, tol=1e-6)
        Qinv = np.linalg.inv(result.Q)
        state = x.copy()
        for _ in range(60):
            D = np.hstack([rmpc.A, rmpc.B])
            for i, j in rmpc.entries:
                D[i, j] += rng.choice((-1.0, 1.0)) * rmpc.delta[i, j]
            u = result.F @ state
            assert np.all(np.abs(u) <= rmpc.input_limits * (1 + 1e-6))
            state = D @ np.concatenate([state, u])
            assert state @ Qinv @ state <= 1.0 + 1e-6
            y = state[:2]
            assert y @ ellipse @ y <= 1.0 + 1e-6
    assert found >= 20


def test_find_takes_the_smallest_scale_that_rescaled_certifies(shipped):
    """``find`` is ``RobustMPC.rescaled`` over the whole set at once: its answer is the stored solution of smallest
    scale that ``rescaled`` accepts, rescaled the same way (checked against a plain loop over 200 solutions)."""
    rmpc = shipped.rmpc
    subset = SolutionSet(rmpc)
    subset.add(shipped.results[:200])
    rng = np.random.default_rng(3)
    found = 0
    for _ in range(40):
        x = np.concatenate([rng.uniform(-0.5, 0.5, 2), rng.uniform(-0.05, 0.05, 1), rng.uniform(-0.3, 0.3, 3)])
        ellipse = np.diag(1 / rng.uniform(0.3, 1.0, 2) ** 2)
        stored = enumerate(subset.results)
        accepted = [(float(x @ np.linalg.solve(s.Q, x)), k) for k, s in stored if rmpc.rescaled(x, ellipse, s)]
        got = subset.find(x, ellipse)
        if not accepted:
            assert got is None
            continue
        found += 1
        alpha, k = min(accepted)
        assert got.F is subset.results[k].F
        np.testing.assert_allclose(got.Q, alpha * subset.results[k].Q, rtol=1e-9)
    assert found >= 10


def test_a_bounded_set_keeps_the_newest_and_skips_what_it_is_told(shipped):
    pool = SolutionSet(shipped.rmpc, max_size=3)
    pool.add(shipped.results[:2])
    pool.add(shipped.results[2:5])
    assert pool.results == shipped.results[2:5]
    x = 0.01 * np.ones(6)
    first = pool.find(x, None)
    assert first is not None
    second = pool.find(x, None, skip=next(r for r in pool.results if r.F is first.F))
    assert second is not None and second.F is not first.F
    empty = SolutionSet(shipped.rmpc, max_size=0)
    empty.add(shipped.results[:3])
    assert len(empty) == 0 and empty.find(x, None) is None


def test_find_returns_none_when_nothing_fits(shipped):
    far = np.array([50.0, 0.0, 0.0, 0.0, 0.0, 0.0])  # 50 m off: no ellipsoid within the input limits holds it
    assert shipped.find(far, np.eye(2)) is None


def test_the_library_is_used_only_for_the_controller_it_was_built_for(shipped, tmp_path):
    state_weight, input_weight = default_weights()
    rmpc = shipped.rmpc
    other = RobustMPC(rmpc.A, rmpc.B, rmpc.delta * 2, state_weight, input_weight, rmpc.input_limits)
    assert fingerprint(other) != fingerprint(shipped.rmpc)
    with pytest.warns(UserWarning, match="built for another controller"):
        assert SolutionLibrary.load(other) is None
    assert SolutionLibrary.load(shipped.rmpc, tmp_path / "missing.npz") is None
    with pytest.raises(ValueError, match="different controller"):
        _tracker(library=SolutionLibrary(other, *_arrays(shipped)))


def test_a_damaged_file_is_refused(shipped, tmp_path):
    path = shipped.save(tmp_path / "library.npz")
    assert len(SolutionLibrary.load(shipped.rmpc, path)) == len(shipped)
    with np.load(path) as data:
        arrays = {k: data[k] for k in data.files}
    arrays["G"] = arrays["G"].copy()
    arrays["G"][3, 0, 0] *= 1.5  # a changed gain would no longer be certified
    np.savez(path, **arrays)
    with pytest.raises(ValueError, match="checksum"):
        SolutionLibrary.load(shipped.rmpc, path)


def test_the_builder_keeps_a_pushed_solve_of_every_feasible_solve(monkeypatch, tmp_path):
    """``library_build.build`` on one short episode keeps, for every feasible solve of the run and in order, the solve
    of the same step with the state pushed out by ``RECORDING_MARGIN`` (which certifies the recorded step with that
    room to spare), or the solve itself where the pushed one failed; nothing of the failed solves.  The ones over the
    input limits by solver accuracy are scaled onto them.  The result saves and loads."""
    calls: list[tuple[np.ndarray, np.ndarray | None, RMPCResult]] = []

    class Observed(library_build.ReferencePursuers):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            real, inner, count = self.rmpc.solve, self.rmpc._solve_problem, itertools.count()
            # every fourth solve fails, so the run has failed solves and failed pushes
            self.rmpc._solve_problem = lambda problem: "infeasible" if next(count) % 4 == 0 else inner(problem)

            def solve(x, ellipsoid=None):
                result = real(x, ellipsoid)
                calls.append((np.array(x, dtype=float), ellipsoid, result))
                return result

            self.rmpc.solve = solve  # the builder's recorder wraps this

    monkeypatch.setattr(library_build, "ReferencePursuers", Observed)
    library = library_build.build((("paper", "jitter", 900000, 1, 3),))
    margin = library_build.RECORDING_MARGIN
    expected, pushed, k = [], 0, 0
    while k < len(calls):
        x, E, result = calls[k]
        k += 1
        if not result.feasible:
            continue
        wide_x, wide_E, wide = calls[k]  # the push follows every feasible solve
        k += 1
        np.testing.assert_array_equal(wide_x, margin * x)
        assert wide_E is E
        stored = wide if wide.feasible else result
        pushed += wide.feasible
        usage = library.rmpc.input_usage(stored)
        if usage > 1.0:  # over the limits by the solver's accuracy: the same gain on E(Q / usage)
            assert usage <= 1.0 + 1e-6
            stored = scaled_result(stored, 1.0 / usage)
        if wide.feasible:  # room to spare at the recorded step: alpha * max(usage, gain) <= 1 / margin^2
            rescaled = library.rmpc.rescaled(x * margin, E, stored)
            assert rescaled is not None
        expected.append(stored)
    assert 1 <= pushed < len(expected) and len(library) == len(expected)
    for r, stored in zip(expected, library.results, strict=True):
        np.testing.assert_array_equal(stored.Q, r.Q)
        np.testing.assert_array_equal(stored.G, r.G)
        assert stored.gamma == r.gamma
    assert "solve" not in vars(library.rmpc)  # the builder's recorder is gone
    loaded = SolutionLibrary.load(library.rmpc, library.save(tmp_path / "built.npz"))
    assert loaded is not None
    for a, b in zip(_arrays(loaded), _arrays(library), strict=True):
        np.testing.assert_array_equal(a, b)
    with pytest.raises(ValueError, match="at least one solve"):
        library_build.build(())


def test_bad_arguments_name_themselves(shipped):
    Q, G, gamma = _arrays(shipped)
    with pytest.raises(ValueError, match="Q must have shape"):
        SolutionLibrary(shipped.rmpc, Q[:, :3], G, gamma)
    with pytest.raises(ValueError, match="G must have shape"):
        SolutionLibrary(shipped.rmpc, Q, G[:, :2], gamma)
    with pytest.raises(ValueError, match="gamma must have shape"):
        SolutionLibrary(shipped.rmpc, Q, G, gamma[:-1])
    with pytest.raises(ValueError, match="positive definite"):
        SolutionLibrary(shipped.rmpc, -Q, G, gamma)
    with pytest.raises(ValueError, match="finite"):
        SolutionLibrary(shipped.rmpc, Q, G, np.full_like(gamma, np.nan))
    with pytest.raises(ValueError, match="max_size"):
        SolutionSet(shipped.rmpc, max_size=-1)
    with pytest.raises(ValueError, match="library must be"):
        _tracker(library="shipped")


def _random_step(rng: np.random.Generator, reach: float, speed: float, smallest_axis: float) -> tuple[np.ndarray, np.ndarray]:
    """A deviation (horizontal offset within ``reach`` m, altitude within 5 cm, velocity within ``speed`` m/s) and a
    safety ellipse of random orientation with semi-axes between ``smallest_axis`` and 1 m."""
    x = np.concatenate([rng.uniform(-reach, reach, 2), rng.uniform(-0.05, 0.05, 1), rng.uniform(-speed, speed, 3)])
    a, b = rng.uniform(smallest_axis, 1.0, 2)
    angle = rng.uniform(0, np.pi)
    R = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
    return x, R @ np.diag([1 / a**2, 1 / b**2]) @ R.T


def _arrays(library: SolutionLibrary) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    return library.Q.copy(), library.G.copy(), library.gamma.copy()


def _perturbed_copy(shipped: SolutionLibrary, path, k: int = 7) -> None:
    """The shipped solutions with solution ``k``'s gain tripled, saved with a checksum that matches them."""
    G = shipped.G.copy()
    G[k] *= 3.0
    SolutionLibrary(shipped.rmpc, shipped.Q, G, shipped.gamma).save(path)


def test_a_consistent_file_with_a_wrong_solution_is_refused_by_name(shipped, tmp_path):
    path = tmp_path / "perturbed.npz"
    _perturbed_copy(shipped, path)
    assert str(np.load(path)["checksum"]) == solution_library._checksum(shipped.Q, np.load(path)["G"], shipped.gamma)
    with pytest.raises(ValueError, match=r"solution 7 fails Theorem 1.*refused"):
        SolutionLibrary.load(shipped.rmpc, path)


def test_a_library_built_in_memory_is_verified_before_first_use(shipped):
    G = shipped.G.copy()
    G[7] *= 3.0
    with pytest.raises(ValueError, match=r"solution 7 fails Theorem 1"):
        _tracker(library=SolutionLibrary(shipped.rmpc, shipped.Q, G, shipped.gamma))
    with pytest.raises(ValueError, match=r"tried only with resolve='certified'"):
        _tracker(resolve="every_step", library=shipped)
    assert _tracker(resolve="every_step").library is None  # the every-step mode solves: no library to load


def test_verify_command_exits_nonzero_naming_the_solution_and_zero_on_the_shipped_file(shipped, tmp_path, capsys):
    path = tmp_path / "perturbed.npz"
    _perturbed_copy(shipped, path)
    assert solution_library.main(["--verify", str(path)]) == 1
    assert "solution 7 fails" in capsys.readouterr().err
    assert solution_library.main(["--verify"]) == 0
    assert f"all {len(shipped)} solutions satisfy Theorem 1" in capsys.readouterr().out
    missing = tmp_path / "missing.npz"
    assert solution_library.main(["--verify", str(missing)]) == 1


def test_a_library_for_another_controller_warns_once(shipped):
    other = RobustMPC(shipped.rmpc.A, shipped.rmpc.B, 2.5 * shipped.rmpc.delta, *default_weights(), shipped.rmpc.input_limits)
    with pytest.warns(UserWarning, match="built for another controller"):
        assert SolutionLibrary.load(other) is None
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert SolutionLibrary.load(other) is None  # the second time: no warning


def test_compiled_search_chooses_the_numpy_formulations_candidate(shipped):
    """The compiled loop (``baselines.certified_search``) and the numpy formulation are two spellings of one rule:
    the same candidate at the same scale, up to the rounding of ``x^T Q^-1 x`` (the two sum it in different orders,
    so of two candidates whose scales differ by an ulp either may come first: then their scales agree to 1e-12)."""
    rmpc = shipped.rmpc
    pool = SolutionSet(rmpc)
    pool.add(shipped.results[:40])
    rng = np.random.default_rng(5)
    agreed = 0
    for _ in range(150):
        x, ellipse = _random_step(rng, reach=0.6, speed=0.4, smallest_axis=0.3)
        for store in (shipped, pool):
            for E in (ellipse, None):
                a, b = store._search_compiled(x, E, None, 1e-7), store._search_numpy(x, E, None, 1e-7)
                assert (a is None) == (b is None)
                if a is not None:
                    assert a[1] == pytest.approx(b[1], rel=1e-12)
                    agreed += np.array_equal(a[0].F, b[0].F)
    assert agreed >= 100


def test_the_kept_solution_is_rescaled_from_its_own_scale_as_from_the_last_steps(shipped):
    """The tracker searches its solution in use unscaled (a set of one); that is ``RobustMPC.rescaled`` of the
    solution rescaled at the step before: the same verdict and the same ellipsoid ``alpha Q``."""
    rmpc = shipped.rmpc
    rng = np.random.default_rng(9)
    checked = 0
    for _ in range(80):
        x0, ellipse = _random_step(rng, reach=0.4, speed=0.3, smallest_axis=0.35)
        base = shipped.find(x0, ellipse)
        if base is None:
            continue
        kept = SolutionSet(rmpc, max_size=1)
        kept.add([base])
        x1 = x0 + rng.normal(scale=0.05, size=x0.shape)
        earlier = rmpc.rescaled(x0, ellipse, base)  # the solution as the tracker held it after the step before
        if earlier is None:
            continue
        later, again = rmpc.rescaled(x1, ellipse, earlier), kept.find(x1, ellipse)
        assert (later is None) == (again is None)
        if later is not None:
            checked += 1
            np.testing.assert_allclose(again.Q, later.Q, rtol=1e-10)
            np.testing.assert_array_equal(again.F, later.F)
    assert checked >= 10


def test_the_vectorised_library_search_gives_the_same_candidate(shipped):
    """``smallest_certified_many`` (the tracker's library search: the first rows of every candidate's scale summed
    at once) returns exactly what ``smallest_certified`` visiting every candidate returns."""
    from baselines import certified_search as cs
    from baselines.solution_store import library_arrays

    lib, _ = library_arrays(shipped, shipped.rmpc)
    s = lib.solutions
    rng = np.random.default_rng(12)
    found = 0
    for _ in range(120):
        x, ellipse = _random_step(rng, reach=0.6, speed=0.4, smallest_axis=0.3)
        states = np.ascontiguousarray(lib.mirrors @ x)
        factors = np.empty((len(lib.output_maps), 2, 2))
        assert cs.ellipse_factors(ellipse, lib.output_maps, factors)
        want = cs.smallest_certified(s.inverse_factors, s.usage, s.gram, states, factors, True, 1e-7, -1)
        got = cs.smallest_certified_many(s.inverse_factors, lib.lead_rows, s.usage, s.gram, states, factors, True, 1e-7)
        assert got == want
        found += got[0] >= 0
    assert found >= 30
