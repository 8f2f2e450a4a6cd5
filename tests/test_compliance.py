"""What the MARL and RL clients check: PettingZoo's strict API tests, finite bounds, max_cycles, render(mode),
agent names, Gymnasium's vector entry points, the views' human render and RecordVideo."""

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from pettingzoo.test import api_test, max_cycles_test, parallel_api_test

import pursuit_env
from pursuit_env.observations import Bounds

STRICT = [{"scenario": "paper"}, {"scenario": "paper_escape"}, {"scenario": "two_zones", "evader_policy": "hide"}]


@pytest.mark.parametrize("config", STRICT, ids=lambda c: "-".join(c.values()))
def test_uniform_spaces_pass_pettingzoo_api_tests_with_warnings_as_errors(config):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        api_test(pursuit_env.env(uniform_spaces=True, max_steps=100, **config), num_cycles=150)
        parallel_api_test(pursuit_env.parallel_env(uniform_spaces=True, max_steps=100, **config), num_cycles=150)


def test_uniform_spaces_carry_each_agents_observation_and_play_the_same_game():
    plain, uniform = pursuit_env.parallel_env("paper_escape"), pursuit_env.parallel_env("paper_escape", uniform_spaces=True)
    p_obs, _ = plain.reset(seed=3)
    u_obs, _ = uniform.reset(seed=3)
    P = plain.observation_space("pursuer_0").shape[0]
    assert len({id(uniform.observation_space(a)) for a in uniform.agents}) == 1
    rng = np.random.default_rng(0)
    for _ in range(40):
        for agent in plain.agents:
            row = u_obs[agent]
            if agent == pursuit_env.EVADER:
                assert row[0] == 1 and not row[1 : 1 + P].any() and np.array_equal(row[1 + P :], p_obs[agent])
            else:
                assert row[0] == 0 and not row[1 + P :].any() and np.array_equal(row[1 : 1 + P], p_obs[agent])
        actions = {a: rng.uniform(-1, 1, 3).astype(np.float32) for a in plain.agents}
        p_obs, p_rew, *_ = plain.step({**actions, pursuit_env.EVADER: actions[pursuit_env.EVADER][:2]})
        u_obs, u_rew, *_ = uniform.step(actions)
        assert p_rew == u_rew
    with pytest.raises(ValueError, match="evader_0.*shape \\(3,\\)"):
        uniform.step({**actions, pursuit_env.EVADER: np.zeros(2)})
    with pytest.raises(ValueError, match="uniform_spaces must be True or False"):
        pursuit_env.parallel_env(uniform_spaces="yes")


def test_max_cycles_is_max_steps():
    max_cycles_test(pursuit_env)
    assert pursuit_env.parallel_env(max_cycles=7).scenario.max_steps == 7
    assert pursuit_env.parallel_env(max_cycles=7, max_steps=7).scenario.max_steps == 7
    with pytest.raises(ValueError, match="max_cycles=7 and max_steps=8 disagree"):
        pursuit_env.parallel_env(max_cycles=7, max_steps=8)


def test_agent_names_follow_pettingzoo_and_render_takes_a_mode():
    env = pursuit_env.parallel_env("paper", render_mode="rgb_array")
    assert env.possible_agents == ["pursuer_0", "pursuer_1", "pursuer_2", "evader_0"]
    env.reset(seed=0)
    frame = env.render("rgb_array")
    assert frame.ndim == 3 and np.array_equal(frame, env.render(None))
    assert pursuit_env.parallel_env("paper").render("rgb_array") is None  # the mode is fixed at construction
    with pytest.raises(ValueError, match="render mode must be None or one of"):
        env.render("ascii")


@pytest.mark.parametrize("scenario", ["paper", "paper_escape", "open", "urban"])
def test_bounds_are_finite_and_hold_under_random_flight(scenario):
    env = pursuit_env.parallel_env(scenario, max_steps=300)
    obs, _ = env.reset(seed=1)
    spaces_ = {a: env.observation_space(a) for a in env.agents}
    assert all(np.isfinite(s.low).all() and np.isfinite(s.high).all() and (s.low < s.high).all() for s in spaces_.values())
    assert np.isfinite(env.state_space.low).all() and np.isfinite(env.state_space.high).all()
    rng = np.random.default_rng(2)
    while env.agents:
        assert all(spaces_[a].contains(o) for a, o in obs.items()) and env.state_space.contains(env.state())
        obs, *_ = env.step({a: np.sign(rng.uniform(-1, 1, env.action_space(a).shape)) for a in env.agents})


def test_a_pursuer_beyond_the_bounds_is_clipped_in_what_is_observed_only():
    env = pursuit_env.parallel_env("paper", evader_policy="hide")
    env.reset(seed=0)
    b = Bounds.of(env.scenario)
    state = env.unwrapped.sim.pursuer_state
    state[0, 0, :] = (1e3, -1e3, 50.0, 40.0, -40.0, 0.0)
    env.unwrapped.sim._observation_cache = None  # the state was written behind the simulation's back
    obs = env.unwrapped._observations()
    own = env.unwrapped.observation_layout("pursuer_0").split(obs["pursuer_0"])["own_state"]
    expected = [b.position_high[0], b.position_low[1], b.position_high[2], b.speed, -b.speed, 0.0]
    assert np.allclose(own, np.float32(expected))
    assert env.observation_space("pursuer_1").contains(obs["pursuer_1"])
    assert env.unwrapped.ground_truth()["pursuer_states"][0, 0] == 1e3  # the truth is never clipped
    assert b.speed == pytest.approx(np.sqrt(2 * env.scenario.arena_diagonal * 9.81 * 0.3 * 1.1))


@pytest.mark.parametrize(("env_id", "kwargs"), [("PursuitEvader-v0", {"opponent": "greedy"}), ("PursuitPursuers-v0", {})])
def test_make_vec_builds_the_batched_form_of_the_same_env(env_id, kwargs):
    vector = gym.make_vec(env_id, num_envs=3, **kwargs)
    single = gym.make(f"pursuit_env:{env_id}", **kwargs)
    assert type(vector.unwrapped).__name__ == "GymnasiumVectorEnv"
    assert vector.single_observation_space == single.observation_space
    assert vector.single_action_space == single.action_space
    batch, _ = vector.reset(seed=5)
    obs, _ = single.reset(seed=6)
    rng = np.random.default_rng(0)
    for _ in range(25):
        assert np.array_equal(batch[1], obs)
        actions = rng.uniform(-1, 1, (3, *single.action_space.shape)).astype(np.float32)
        batch, rewards, terms, truncs, infos = vector.step(actions)
        obs, reward, term, trunc, info = single.step(actions[1])
        assert rewards[1] == np.float32(reward) and infos["cost"][1] == info["cost"] and terms[1] == term
    with pytest.raises(ValueError, match="render_mode must be None for the batched vector envs"):
        gym.make_vec(env_id, num_envs=2, vectorization_mode="vector_entry_point", render_mode="rgb_array", **kwargs)
    vector.close()


def test_views_render_human_and_pass_gymnasiums_checker():
    pytest.importorskip("pygame")
    for env_id, kwargs in (("PursuitEvader-v0", {"opponent": "greedy"}), ("PursuitPursuers-v0", {})):
        env = gym.make(env_id, render_mode="human", max_steps=5, **kwargs)
        env.reset(seed=0)
        assert env.unwrapped.game._window is not None or env.render() is None
        env.step(env.action_space.sample())
        assert env.unwrapped.game._window is not None  # drawn during step, as Gymnasium's human mode asks
        env.close()
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            check_env(gym.make(env_id, max_steps=50, **kwargs).unwrapped, skip_render_check=True)


def test_record_video_writes_an_mp4(tmp_path):
    pytest.importorskip("moviepy")
    env = gym.wrappers.RecordVideo(
        gym.make("PursuitEvader-v0", opponent="greedy", render_mode="rgb_array", max_steps=12),
        str(tmp_path),
        episode_trigger=lambda episode: True,
        disable_logger=True,
    )
    env.reset(seed=0)
    done = False
    while not done:
        _, _, term, trunc, _ = env.step(env.action_space.sample())
        done = term or trunc
    env.close()
    videos = list(tmp_path.glob("*.mp4"))
    assert len(videos) == 1 and videos[0].stat().st_size > 1000
