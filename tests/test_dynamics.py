"""The paper's model (eq. 6) and uncertainty set (eq. 8), and how the env draws true models from it."""

import numpy as np
import pytest

import pursuit_env
from pursuit_env.dynamics import UncertaintySet, quadrotor_model


@pytest.mark.parametrize(("dt", "g", "hover"), [(0.1, 9.81, 1.0), (0.05, 9.7, 2.5)])
def test_quadrotor_model_matches_equation_6_entry_by_entry(dt, g, hover):
    A, B = quadrotor_model(dt, g=g, hover_thrust=hover)
    expected_A = np.array(
        [
            [1, 0, 0, dt, 0, 0],
            [0, 1, 0, 0, dt, 0],
            [0, 0, 1, 0, 0, dt],
            [0, 0, 0, 1, 0, 0],
            [0, 0, 0, 0, 1, 0],
            [0, 0, 0, 0, 0, 1],
        ]
    )
    expected_B = dt * np.array(
        [
            [0, 0, 0],
            [0, 0, 0],
            [0, 0, 0],
            [0, 0, -g],
            [0, g, 0],
            [-g / hover, 0, 0],
        ]
    )
    assert A.shape == (6, 6) and B.shape == (6, 3)
    np.testing.assert_array_equal(A, expected_A)
    np.testing.assert_allclose(B, expected_B, rtol=0, atol=1e-15)


@pytest.mark.parametrize("bad", [{"dt": 0.0}, {"dt": -1.0}, {"dt": float("nan")}, {"g": 0.0}, {"hover_thrust": -1}])
def test_quadrotor_model_rejects_bad_arguments(bad):
    kwargs = {"dt": 0.1, **bad}
    name = next(iter(bad))
    with pytest.raises(ValueError, match=name):
        quadrotor_model(**kwargs)


def test_relative_uncertainty_set_has_the_documented_entries():
    A, B = quadrotor_model(0.1)
    u = UncertaintySet.relative(A, B, 0.05, 0.10)
    assert u.n_delta == 6
    assert set(u.entries) == {(0, 3), (1, 4), (2, 5), (3, 8), (4, 7), (5, 6)}
    assert u.delta[0, 3] == pytest.approx(0.05 * 0.1)
    assert u.delta[3, 8] == pytest.approx(0.10 * 9.81 * 0.1)
    for l, (i, j) in enumerate(u.entries):  # noqa: E741
        dA, dB = u.direction(l)
        U = np.hstack([dA, dB])
        assert U[i, j] == u.delta[i, j] and np.count_nonzero(U) == 1


def test_vertices_are_the_corners_of_the_box():
    A, B = quadrotor_model(0.1)
    u = UncertaintySet.relative(A, B, 0.05, 0.10)
    vertices = list(u.vertices())
    assert len(vertices) == 2**u.n_delta
    for Av, Bv in vertices:
        D = np.hstack([Av, Bv])
        assert u.contains(Av, Bv)
        np.testing.assert_allclose(np.abs(D - u.nominal), u.delta, atol=1e-15)


@pytest.mark.parametrize("mode", ["nominal", "episode", "time_varying", "worst"])
def test_env_true_models_lie_in_the_interval_set(mode):
    env = pursuit_env.parallel_env("paper", uncertainty=mode, evader_policy="random")
    uset = env.unwrapped.pursuer_uncertainty
    seen = []
    for seed in range(20):
        env.reset(seed=seed)
        for _ in range(3):
            env.step({a: env.action_space(a).sample() for a in env.agents})
            A, B = env.unwrapped.ground_truth()["pursuer_models"]
            for i in range(A.shape[0]):
                assert uset.contains(A[i], B[i])
                dev = np.abs(np.hstack([A[i], B[i]]) - uset.nominal)
                if mode == "nominal":
                    np.testing.assert_array_equal(dev, 0.0)
                if mode == "worst":  # a vertex: every uncertain entry at its bound
                    np.testing.assert_allclose(dev, uset.delta, atol=1e-15)
                seen.append(np.hstack([A[i], B[i]]).copy())
    seen = np.array(seen)
    if mode in ("episode", "time_varying"):
        # inside the box, not only on its corners, and actually varying
        dev = np.abs(seen - uset.nominal)[:, uset.delta > 0] / uset.delta[uset.delta > 0]
        assert dev.min() < 0.9 and dev.max() > 0.1
    if mode == "time_varying":
        env.reset(seed=0)
        env.step({a: np.zeros(3) for a in env.agents})
        first = env.unwrapped.ground_truth()["pursuer_models"][0].copy()
        env.step({a: np.zeros(3) for a in env.agents})
        assert not np.array_equal(first, env.unwrapped.ground_truth()["pursuer_models"][0])


def test_env_step_applies_the_true_model_and_the_documented_action_scaling():
    env = pursuit_env.parallel_env("open", uncertainty="episode", evader_policy="random")
    env.reset(seed=3)
    sim = env.unwrapped.sim
    x0 = sim.pursuer_state[0].copy()
    A, B = sim.A[0].copy(), sim.B[0].copy()
    actions = {f"pursuer_{i}": np.array([0.5, -1.0, 0.25], dtype=np.float32) for i in range(3)}
    env.step(actions)
    s = env.unwrapped.scenario
    u = np.array([0.5 * s.max_thrust_deviation, -1.0 * s.max_tilt, 0.25 * s.max_tilt])
    for i in range(3):
        np.testing.assert_allclose(sim.pursuer_state[0, i], A[i] @ x0[i] + B[i] @ u, rtol=0, atol=1e-12)


def test_disturbance_is_bounded():
    env = pursuit_env.parallel_env("open", uncertainty="nominal", disturbance=0.02, evader_policy="random")
    env.reset(seed=0)
    sim = env.unwrapped.sim
    A, B = quadrotor_model(0.1)
    for _ in range(50):
        x0 = sim.pursuer_state[0].copy()
        env.step({a: np.zeros(3) for a in env.agents})
        w = sim.pursuer_state[0] - x0 @ A.T
        assert np.all(np.abs(w[:, 3:]) <= 0.02) and np.all(np.abs(w[:, :3]) < 1e-12)
