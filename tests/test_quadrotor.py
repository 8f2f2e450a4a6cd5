"""The nonlinear quadrotor plant (``dynamics="nonlinear"``): its limit is eq. (6), each effect does what the model
says, it is deterministic to the bit, and bad fields raise ``ValueError``."""

import math

import numpy as np
import pytest

import pursuit_env
from pursuit_env.dynamics import quadrotor_model
from pursuit_env.observations import Bounds
from pursuit_env.quadrotor import QuadrotorPlant, speed_bound
from pursuit_env.scenario import Scenario
from pursuit_env.simulator import Simulation

WINDY = {"dynamics": "nonlinear", "wind_mean": (0.8, -0.3, 0.1), "wind_gust": 0.4, "wind_gust_time": 1.5}
LIMIT = {"dynamics": "nonlinear", "attitude_lag": 0.0, "drag": 0.0}


def _step(scenario, state, u, attitude=None, wind=None):
    """One plant step of one pursuer from ``state`` (6,) under the input ``u = [dU, roll, pitch]`` (3,)."""
    plant = QuadrotorPlant(scenario, 1)
    n = scenario.n_pursuers
    if attitude is not None:
        plant.attitude[0, :] = attitude
    if wind is not None:
        plant.wind_mean = np.asarray(wind, dtype=float)
    limits = np.array([scenario.max_thrust_deviation, scenario.max_tilt, scenario.max_tilt])
    x = np.broadcast_to(state, (1, n, 6)).copy()
    actions = np.broadcast_to(np.asarray(u) / limits, (1, n, 3)).copy()
    return plant.step(x, actions, limits, [np.random.default_rng(0)])[0, 0], plant


@pytest.mark.parametrize("eps", [1e-2, 1e-3])
def test_without_lag_drag_wind_and_for_small_angles_the_plant_is_equation_6_to_first_order(eps):
    """The difference to eq. (6) is of second order in the inputs: at most ``2 g T_s eps^2`` for inputs of size
    ``eps`` (rad, and U* units); at hover (no input) it is exact.  The state's size does not matter (no drag)."""
    s = Scenario(**LIMIT)
    A, B = quadrotor_model(s.dt, s.g, s.hover_thrust)
    rng = np.random.default_rng(1)
    for _ in range(20):
        x = rng.uniform(-2, 2, 6)
        u = eps * rng.uniform(-1, 1, 3)
        nonlinear, _ = _step(s, x, u)
        assert np.max(np.abs(nonlinear - (A @ x + B @ u))) <= 2 * s.g * s.dt * eps**2
        np.testing.assert_allclose(_step(s, x, np.zeros(3))[0], A @ x, rtol=0, atol=1e-15)


def test_the_jacobian_at_hover_is_equation_6():
    s = Scenario(**LIMIT)
    A, B = quadrotor_model(s.dt, s.g, s.hover_thrust)
    h = 1e-7
    jacobian = np.column_stack([(_step(s, np.zeros(6), h * e)[0] - _step(s, np.zeros(6), -h * e)[0]) / (2 * h)
                                for e in np.eye(3)])  # fmt: skip
    np.testing.assert_allclose(jacobian, B, rtol=0, atol=1e-7)


def test_the_sign_conventions_are_those_of_equation_6():
    s = Scenario(**LIMIT)
    roll, pitch, thrust = (_step(s, np.zeros(6), u)[0][3:] for u in ([0, 0.2, 0], [0, 0, 0.2], [0.2, 0, 0]))
    assert roll[1] > 0 and pitch[0] < 0 and thrust[2] < 0  # +roll along +y, +pitch along -x, +dU along -z


def test_full_rotation_attitude_lag_thrust_limit_drag_and_wind_follow_the_model():
    s = Scenario(dynamics="nonlinear", attitude_lag=0.2, drag=0.3, thrust_to_weight=1.1)
    T, g = s.dt, s.g
    # lag: from level, the step's mean roll is roll_d (1 - weight), the end roll roll_d (1 - exp(-T / tau))
    decay = math.exp(-T / 0.2)
    weight = 0.2 / T * (1 - decay)
    x, plant = _step(s, np.zeros(6), [0.0, 0.3, 0.0])
    mean = 0.3 * (1 - weight)
    assert plant.attitude[0, 0, 0] == pytest.approx(0.3 * (1 - decay), abs=1e-15)
    assert x[4] == pytest.approx(T * g * math.sin(mean), abs=1e-15)  # full rotation: sin, not the angle
    assert x[5] == pytest.approx(T * (g - g * math.cos(mean)), abs=1e-15)  # tilting loses lift
    # thrust limit: U* + dU = 1.3 U* is clipped to 1.1 U*
    x, _ = _step(s, np.zeros(6), [0.3, 0.0, 0.0], attitude=0.0)
    assert x[5] == pytest.approx(T * (g - 1.1 * g), abs=1e-15)
    # drag on the velocity relative to the air
    v, wind = np.array([0.5, -0.2, 0.1]), np.array([1.0, 0.5, 0.0])
    x, _ = _step(s, np.r_[0.0, 0.0, 1.0, v], np.zeros(3), wind=wind)
    np.testing.assert_allclose(x[3:], v - T * 0.3 * (v - wind), rtol=0, atol=1e-15)
    np.testing.assert_allclose(x[:3], np.r_[0.0, 0.0, 1.0] + T * v, rtol=0, atol=1e-15)


def _episode(env, seed, steps=40):
    rng = np.random.default_rng(seed)
    obs, _ = env.reset(seed=seed)
    trace = [obs["pursuer_0"].tobytes()]
    for _ in range(steps):
        obs, *_ = env.step({a: rng.uniform(-1, 1, 3).astype(np.float32) for a in env.agents})
        trace.append(b"".join(obs[a].tobytes() for a in sorted(obs)))
        trace.append(env.unwrapped.ground_truth()["wind"].tobytes())
    return trace


def test_same_seed_same_episode_to_the_bit_whatever_ran_before():
    env = pursuit_env.parallel_env("paper", evader_policy="random", **WINDY)
    first = _episode(env, 5)
    _episode(env, 9)  # another episode in between
    assert _episode(env, 5) == first
    fresh = pursuit_env.parallel_env("paper", evader_policy="random", **WINDY)
    assert _episode(fresh, 5) == first
    assert _episode(fresh, 6) != first


def test_a_world_is_the_same_stepped_alone_or_beside_others():
    s = pursuit_env.load_scenario("two_zones", **WINDY)
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (30, 3, s.n_pursuers, 3))
    moves = rng.uniform(-1, 1, (30, 3, 2))
    many = Simulation(s, n_worlds=3)
    many.reset(seeds=[4, 5, 6])
    alone = Simulation(s, n_worlds=1)
    alone.reset(seeds=[5])
    for k in range(30):
        many.step(actions[k], moves[k])
        alone.step(actions[k, 1:2], moves[k, 1:2])
        assert many.pursuer_state[1].tobytes() == alone.pursuer_state[0].tobytes()
        assert many.plant.gust[1].tobytes() == alone.plant.gust[0].tobytes()


def test_the_gust_is_the_documented_ornstein_uhlenbeck_process():
    s = pursuit_env.load_scenario("open", **WINDY)
    sim = Simulation(s, n_worlds=1)
    sim.reset(seeds=[3])
    rng = np.random.default_rng(3)
    rng.uniform(size=(64, 2))  # the evader's spawn batch, then the pursuers' (each found in the first batch)
    for _ in range(s.n_pursuers):
        rng.uniform(size=(64, 2))
    gust = s.wind_gust * rng.standard_normal((s.n_pursuers, 3))
    np.testing.assert_array_equal(sim.plant.gust[0], gust)
    c = math.exp(-s.dt / s.wind_gust_time)
    sim.step(np.zeros((1, s.n_pursuers, 3)), np.zeros((1, 2)))
    innovation = s.wind_gust * math.sqrt(1 - c * c) * rng.standard_normal((3, 3))
    np.testing.assert_array_equal(sim.plant.gust[0], c * gust + innovation)
    np.testing.assert_array_equal(sim.plant.wind(0), np.array(s.wind_mean) + sim.plant.gust[0])


def test_many_gust_draws_have_the_stationary_spread():
    s = pursuit_env.load_scenario("open", **WINDY)
    sim = Simulation(s, n_worlds=64)
    sim.reset(seeds=list(range(64)))
    samples = []
    for _ in range(100):
        sim.step(np.zeros((64, s.n_pursuers, 3)), np.zeros((64, 2)))
        samples.append(sim.plant.gust.copy())
    std = np.std(np.array(samples))
    assert abs(std - s.wind_gust) < 0.1 * s.wind_gust


def test_the_observation_layout_is_that_of_the_linear_plant_and_the_attitude_stays_inside():
    linear = pursuit_env.parallel_env("paper")
    nonlinear = pursuit_env.parallel_env("paper", **WINDY)
    speed = Bounds.of(nonlinear.unwrapped.scenario).speed
    for agent in linear.possible_agents:
        layouts = [env.unwrapped.observation_layout(agent) for env in (linear, nonlinear)]
        assert layouts[0].slices == layouts[1].slices
        assert [f.name for f in layouts[0].fields] == [f.name for f in layouts[1].fields]
        # the bounds differ only where a velocity is: there the nonlinear plant's own speed bound
        differ = layouts[0].high != layouts[1].high
        assert np.any(differ) and np.all(layouts[1].high[differ] == np.float32(speed))
        np.testing.assert_array_equal(layouts[0].low != layouts[1].low, differ)
        assert np.all(layouts[1].low[differ] == -np.float32(speed))
    nonlinear.reset(seed=0)
    truth = nonlinear.unwrapped.ground_truth()
    assert truth["pursuer_models"] is None and truth["attitudes"].shape == (3, 2) and truth["wind"].shape == (3, 3)


def test_the_velocity_bound_is_the_top_speed_in_the_strongest_wind():
    s = pursuit_env.parallel_env("paper", **WINDY).unwrapped.scenario
    accel = 1.3 * s.g * math.sin(0.3)  # full tilt at the largest thrust: the largest acceleration component
    assert speed_bound(s) == pytest.approx(0.8 + 6 * 0.4 + accel / 0.2, rel=1e-12)
    with_disturbance = s.replace(disturbance=0.01)
    assert speed_bound(with_disturbance) == pytest.approx(speed_bound(s) + 0.01 / 0.1 / 0.2, rel=1e-12)
    no_drag = s.replace(drag=0.0)  # no top speed: the linear plant's kind of bound, full acceleration across D
    assert speed_bound(no_drag) == pytest.approx(math.sqrt(2 * s.arena_diagonal * accel), rel=1e-12)


def test_a_pursuer_at_full_tilt_in_a_tailwind_passes_the_linear_figure_and_is_never_clipped():
    """Held at full pitch for 60 s the pursuers near their top speed, far beyond the linear plant's velocity bound;
    what everyone observes is their true velocity at every step (no clipping)."""
    env = pursuit_env.parallel_env("paper", evader_policy="random", max_steps=600, **WINDY)
    linear_figure = Bounds.of(Scenario()).speed
    bound = Bounds.of(env.unwrapped.scenario).speed
    observations, _ = env.reset(seed=3)
    fastest = 0.0
    while env.agents:
        observations, *_ = env.step({a: np.array([0.0, 0.0, -1.0], np.float32) for a in env.unwrapped.pursuers})
        truth = env.unwrapped.ground_truth()["pursuer_states"]
        for i, agent in enumerate(env.unwrapped.pursuers):
            np.testing.assert_array_equal(observations[agent][3:6], truth[i, 3:].astype(np.float32))
        fastest = max(fastest, float(np.abs(truth[:, 3:]).max()))
    assert 2 * linear_figure < fastest < bound


@pytest.mark.parametrize(
    ("fields", "message"),
    [
        ({"dynamics": "rigid_body"}, "dynamics must be one of"),
        ({"dynamics": "nonlinear", "attitude_lag": -0.1}, "attitude_lag must be >= 0"),
        ({"dynamics": "nonlinear", "drag": -1.0}, "drag must be >= 0"),
        ({"dynamics": "nonlinear", "thrust_to_weight": 1.0}, "thrust_to_weight must be > 1"),
        ({"dynamics": "nonlinear", "drag": 20.0}, "drag \\* dt must be <= 1"),
        ({"dynamics": "nonlinear", "wind_gust": -0.2}, "wind_gust must be >= 0"),
        ({"dynamics": "nonlinear", "wind_gust_time": 0.0}, "wind_gust_time must be > 0"),
        ({"dynamics": "nonlinear", "wind_mean": (1.0, 0.0)}, "wind_mean must be"),
        ({"dynamics": "nonlinear", "wind_mean": (1.0, float("nan"), 0.0)}, "wind_mean\\[1\\] must be finite"),
        ({"dynamics": "nonlinear", "uncertainty": "worst"}, "the nonlinear plant has none to draw"),
        ({"wind_mean": (1.0, 0.0, 0.0)}, "nonlinear plant only"),
        ({"wind_gust": 0.5}, "nonlinear plant only"),
        ({"uncertainty_delta": np.zeros((6, 6))}, "uncertainty_delta must have shape \\(6, 9\\)"),
        ({"uncertainty_delta": -np.ones((6, 9))}, "uncertainty_delta entries must be >= 0"),
        ({"uncertainty_delta": [["a"] * 9] * 6}, "uncertainty_delta must be a numeric array"),
        ({"uncertainty_delta": np.zeros((6, 9)), "uncertainty_a": 0.2}, "uncertainty_delta replaces"),
    ],
)
def test_bad_plant_fields_raise_value_error_naming_them(fields, message):
    with pytest.raises(ValueError, match=message):
        Scenario(**fields)


def test_a_general_box_is_the_models_interval_set():
    delta = np.zeros((6, 9))
    delta[3, 3], delta[4, 7], delta[0, 3] = 0.02, 0.3, 0.01
    env = pursuit_env.parallel_env("paper", uncertainty="worst", uncertainty_delta=delta.tolist())
    box = env.unwrapped.pursuer_uncertainty
    np.testing.assert_array_equal(box.delta, delta)
    assert set(box.entries) == {(0, 3), (3, 3), (4, 7)}
    env.reset(seed=1)
    A, B = env.unwrapped.ground_truth()["pursuer_models"]
    assert all(box.contains(A[i], B[i]) for i in range(3))
    assert env.unwrapped.team_spec.uncertainty.delta.tolist() == delta.tolist()


def test_a_pickled_env_goes_on_as_the_original_attitude_and_gusts_included():
    import pickle

    env = pursuit_env.parallel_env("paper", evader_policy="random", **WINDY)
    rng = np.random.default_rng(2)
    env.reset(seed=2)
    for _ in range(10):
        env.step({a: rng.uniform(-1, 1, 3).astype(np.float32) for a in env.agents})
    copy = pickle.loads(pickle.dumps(env))
    for _ in range(10):
        actions = {a: rng.uniform(-1, 1, 3).astype(np.float32) for a in env.agents}
        first, second = env.step(actions)[0], copy.step(actions)[0]
        assert all(first[a].tobytes() == second[a].tobytes() for a in first)
