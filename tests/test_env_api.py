"""PettingZoo API conformance, rendering, determinism and episode bookkeeping."""

import pickle
import warnings

import numpy as np
import pytest
from pettingzoo.test import api_test, parallel_api_test, render_test

import pursuit_env

CONFIGS = [
    {"scenario": "paper"},
    {"scenario": "paper", "evader_policy": "hide"},
    {"scenario": "two_zones", "visibility": "line_of_sight", "uncertainty": "time_varying", "observation_noise": 0.05},
    {"scenario": "urban", "evader_policy": "flee", "terminate_on_violation": True},
    {"scenario": "open", "n_pursuers": 1, "n_rays": 0},
]


# The one departure of the plain env from PettingZoo's recommendations: a quadrotor and a ground robot have different
# spaces (as MPE's simple_tag's agents do).  ``uniform_spaces=True`` removes it (test_compliance.py, strict).
KNOWN_API_WARNINGS = (
    "Agents have different action space sizes",
    "Agents have different observation space sizes",
    "Observations are different shapes",
)


@pytest.mark.parametrize("config", CONFIGS, ids=lambda c: "-".join(f"{v}" for v in c.values()))
def test_parallel_api(config):
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # PettingZoo reports bookkeeping problems as warnings
        parallel_api_test(pursuit_env.parallel_env(max_steps=150, **config), num_cycles=200)


@pytest.mark.parametrize("config", CONFIGS[:3], ids=lambda c: "-".join(f"{v}" for v in c.values()))
def test_aec_api(config):
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # api_test reports most of its checks as warnings
        for known in KNOWN_API_WARNINGS:
            warnings.filterwarnings("ignore", message=known)
        api_test(pursuit_env.env(max_steps=100, **config), num_cycles=150)


def test_render_test_passes_for_every_mode():
    render_test(lambda render_mode: pursuit_env.env(render_mode=render_mode, max_steps=50))


def test_rgb_frame_and_overlay_hook():
    env = pursuit_env.parallel_env("paper", render_mode="rgb_array", evader_policy="hide")
    env.reset(seed=2)
    calls = []
    env.unwrapped.set_overlay(lambda ax: calls.append(ax.plot([0, 1], [0, 1], "k:")))
    for _ in range(5):
        env.step({a: env.action_space(a).sample() for a in env.agents})
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    assert len(calls) == 1
    # the overlay's artist is removed before the next frame is drawn
    env.render()
    assert len(calls) == 2 and calls[0][0].axes is None
    env.close()
    env.close()  # idempotent


def test_render_survives_agents_far_outside_the_view():
    env = pursuit_env.parallel_env("paper", render_mode="rgb_array", evader_policy="random")
    env.reset(seed=0)
    env.unwrapped.sim.pursuer_state[0, 0, :2] = (1e4, -1e4)
    env.unwrapped.sim.pursuer_state[0, 1, :2] = (np.nan, 0.0)
    frame = env.render()
    assert frame.shape[2] == 3


def test_save_video_writes_a_gif(tmp_path):
    from pursuit_env.rendering import save_video

    env = pursuit_env.parallel_env("paper", render_mode="rgb_array", evader_policy="waypoints")
    env.reset(seed=0)
    frames = []
    for _ in range(4):
        env.step({a: env.action_space(a).sample() for a in env.agents})
        frames.append(env.render())
    path = save_video(frames, tmp_path / "episode.gif", fps=10)
    assert path.stat().st_size > 1000
    with pytest.raises(ValueError, match="gif or .mp4"):
        save_video(frames, tmp_path / "episode.avi")


def _rollout(seed, config, steps=300, action_seed=123):
    env = pursuit_env.parallel_env(**config)
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(action_seed)
    trace = [np.concatenate([obs[a] for a in sorted(obs)])]
    rewards = []
    for _ in range(steps):
        if not env.agents:
            break
        actions = {a: rng.uniform(-1, 1, size=env.action_space(a).shape) for a in env.agents}
        obs, rew, term, trunc, info = env.step(actions)
        trace.append(np.concatenate([obs[a] for a in sorted(obs)]))
        rewards.append([rew[a] for a in sorted(rew)])
        trace.append(env.state())
    return trace, rewards


@pytest.mark.parametrize(
    "config",
    [
        {"scenario": "paper", "uncertainty": "time_varying", "disturbance": 0.01, "observation_noise": 0.02},
        {"scenario": "two_zones", "evader_policy": "hide", "uncertainty": "worst"},
        {"scenario": "urban", "evader_policy": "random", "visibility": "line_of_sight"},
        {"scenario": "paper", "evader_policy": "waypoints"},
        {"scenario": "paper", "evader_policy": "flee"},
    ],
    ids=["noise", "hide", "urban-los", "waypoints", "flee"],
)
def test_same_seed_same_episode_to_the_bit(config):
    a_trace, a_rew = _rollout(11, config)
    b_trace, b_rew = _rollout(11, config)
    assert len(a_trace) == len(b_trace) and len(a_trace) > 100
    for a, b in zip(a_trace, b_trace, strict=True):
        assert a.tobytes() == b.tobytes()
    assert a_rew == b_rew
    c_trace, _ = _rollout(12, config)
    assert any(a.tobytes() != c.tobytes() for a, c in zip(a_trace, c_trace, strict=False))


def test_reset_without_seed_continues_the_stream_and_reseeding_repeats_it():
    env = pursuit_env.parallel_env("paper")
    first, _ = env.reset(seed=5)
    second, _ = env.reset()
    again, _ = env.reset(seed=5)
    assert not np.array_equal(first["pursuer_0"], second["pursuer_0"])
    np.testing.assert_array_equal(first["pursuer_0"], again["pursuer_0"])


def test_observations_always_lie_in_their_spaces():
    for scenario, policy in [("paper", None), ("urban", "hide"), ("two_zones", "flee")]:
        env = pursuit_env.parallel_env(scenario, evader_policy=policy, max_steps=200)
        for seed in range(5):
            obs, _ = env.reset(seed=seed)
            while True:
                for agent, o in obs.items():
                    assert env.observation_space(agent).contains(o), (agent, o)
                assert env.state_space.contains(env.state())
                if not env.agents:
                    break
                obs, *_ = env.step({a: env.action_space(a).sample() for a in env.agents})


def test_evader_never_exceeds_its_speed_and_stays_in_the_arena():
    for policy in [None, "waypoints", "random", "flee", "hide"]:
        env = pursuit_env.parallel_env("two_zones", evader_policy=policy, max_steps=300)
        s = env.unwrapped.scenario
        for seed in range(3):
            env.reset(seed=seed)
            previous = env.unwrapped.ground_truth()["evader_position"]
            while env.agents:
                actions = {a: 3 * env.action_space(a).sample() for a in env.agents}  # out-of-range actions too
                env.step(actions)
                now = env.unwrapped.ground_truth()["evader_position"]
                assert np.linalg.norm(now - previous) <= s.evader_speed * s.dt * (1 + 1e-12)
                assert s.arena[0] <= now[0] <= s.arena[2] and s.arena[1] <= now[1] <= s.arena[3]
                previous = now


def test_capture_terminates_everyone_with_the_bonus():
    env = pursuit_env.parallel_env(
        "open", pursuer_spawns=[[0.0, 0.0], [1.5, 1.5], [-1.5, 1.5]], evader_spawn=[0.12, 0.0], min_spawn_distance=0.0
    )
    env.reset(seed=0)
    _, rew, term, trunc, info = env.step(
        {**{p: np.zeros(3) for p in env.unwrapped.pursuers}, "evader_0": np.array([-1.0, 0.0])}
    )
    assert all(term.values()) and not any(trunc.values())
    assert info["pursuer_0"]["captured"] and env.agents == []
    s = env.unwrapped.scenario
    expected = s.capture_reward - s.distance_weight * s.dt * 0.095
    assert rew["pursuer_0"] == pytest.approx(expected) and rew["evader_0"] == pytest.approx(-expected)


def test_zone_cost_penalty_and_optional_termination():
    zone = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]
    spawns = [[-0.3, 0.5], [-2.0, -1.5], [2.0, 1.5]]
    for terminate in (False, True):
        env = pursuit_env.parallel_env(
            pursuit_env.Scenario(zones=[zone], pursuer_spawns=spawns, evader_spawn=[2.0, -1.5]),
            terminate_on_violation=terminate,
            evader_policy="random",
        )
        env.reset(seed=0)
        env.unwrapped.sim.pursuer_state[0, 0, 3] = 0.6  # flying into the zone at 0.6 m/s
        costs = []
        while env.agents and len(costs) < 20:
            _, rew, term, _, info = env.step({a: np.zeros(3) for a in env.agents})
            costs.append(info["pursuer_0"]["cost"])
            if info["pursuer_0"]["violation"]:
                assert info["pursuer_1"]["cost"] == 0.0 and info["pursuer_0"]["pursuers_in_zones"] == 1
                assert rew["pursuer_0"] < -env.unwrapped.scenario.zone_penalty + 1e-9
                assert term["pursuer_0"] == terminate
        assert 1.0 in costs and set(costs) <= {0.0, 1.0}


def test_truncation_at_max_steps():
    env = pursuit_env.parallel_env("paper", max_steps=7, evader_policy="hide")
    env.reset(seed=0)
    for _ in range(7):
        _, _, term, trunc, _ = env.step({a: np.zeros(3) for a in env.agents})
    assert all(trunc.values()) and not any(term.values()) and env.agents == []


def test_env_pickles_and_the_copy_steps_the_same():
    env = pursuit_env.parallel_env("paper", evader_policy="hide")
    env.reset(seed=4)
    env.step({a: np.full(3, 0.3) for a in env.agents})
    clone = pickle.loads(pickle.dumps(env))
    for _ in range(20):
        o1, *_ = env.step({a: np.full(3, 0.3) for a in env.agents})
        o2, *_ = clone.step({a: np.full(3, 0.3) for a in clone.agents})
        for a in o1:
            np.testing.assert_array_equal(o1[a], o2[a])


def test_observation_layout_splits_into_named_fields():
    env = pursuit_env.parallel_env("paper")
    obs, _ = env.reset(seed=0)
    layout = env.unwrapped.observation_layout("pursuer_1")
    fields = layout.split(obs["pursuer_1"])
    truth = env.unwrapped.ground_truth()
    np.testing.assert_allclose(fields["own_state"], truth["pursuer_states"][1], atol=1e-6)
    np.testing.assert_allclose(fields["evader_relative"], truth["evader_position"] - truth["pursuer_states"][1, :2], atol=1e-6)
    assert fields["others"].shape == (12,) and fields["ranges"].shape == (8,)
    np.testing.assert_allclose(
        fields["others"][:3], truth["pursuer_states"][0, :3] - truth["pursuer_states"][1, :3], atol=1e-6
    )
    ev = env.unwrapped.observation_layout("evader_0").split(obs["evader_0"])
    np.testing.assert_allclose(ev["own_position"], truth["evader_position"], atol=1e-6)
    assert "| 0-5 | `own_state`" in layout.table()


def test_docstring_examples_run():
    import doctest

    import pursuit_env.environment as env_module

    failures, tried = doctest.testmod(env_module)
    assert tried >= 4 and failures == 0


def test_envs_are_freed_after_use():
    """Nothing global (such as a method cache) keeps an env alive: many envs in a sweep do not pile up."""
    import gc
    import weakref

    env = pursuit_env.parallel_env("paper")
    env.reset(seed=0)
    env.observation_space("pursuer_0"), env.action_space("evader_0")
    ref = weakref.ref(env)
    del env
    gc.collect()
    assert ref() is None
