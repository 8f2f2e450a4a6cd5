"""Single-side views for SB3: the checker, gymnasium.make, the batched VecEnvs against the ParallelEnv bit for bit, and
the Gymnasium vector env over them."""

import gymnasium
import numpy as np
import pytest
from stable_baselines3.common.env_checker import check_env

import pursuit_env
from train.views import EvaderEnv, EvaderVecEnv, GymnasiumVectorEnv, PursuersEnv, SharedPursuersVecEnv


@pytest.mark.parametrize("opponent", ["greedy", "reference"])
def test_evader_view_passes_check_env(opponent):
    check_env(gymnasium.make("PursuitEvader-v0", opponent=opponent, max_steps=40).unwrapped)


@pytest.mark.parametrize("mode", ["direct", "waypoint"])
def test_pursuers_view_passes_check_env(mode):
    env = gymnasium.make("PursuitPursuers-v0", evader="hide", action_mode=mode, max_steps=40)
    check_env(env.unwrapped)
    assert env.action_space.shape == ((9,) if mode == "direct" else (6,))


def test_make_passes_scenario_overrides_and_rejects_bad_options():
    env = gymnasium.make("PursuitEvader-v0", scenario="two_zones", opponent="greedy", uncertainty="worst", n_pursuers=2)
    assert env.unwrapped.game.scenario.uncertainty == "worst" and len(env.unwrapped.game.pursuers) == 2
    with pytest.raises(ValueError, match="action_mode"):
        PursuersEnv(action_mode="teleport")
    with pytest.raises(ValueError, match="pursuer policy must be one of"):
        EvaderEnv(opponent="nobody")
    with pytest.raises(ValueError, match="unknown scenario field"):
        EvaderEnv(opponent="greedy", speed=3)


def test_waypoint_mode_keeps_pursuers_out_of_zones_under_adversarial_targets():
    env = PursuersEnv("paper", evader="hide", action_mode="waypoint", uncertainty="worst", max_steps=120)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    zone_centre = np.array(env.game.scenario.polygons[0].centroid.coords[0])
    low, size = (
        np.array(env.game.scenario.arena[:2]),
        np.array(env.game.scenario.arena[2:]) - np.array(env.game.scenario.arena[:2]),
    )
    aim_inside = np.tile((zone_centre - low) / size * 2 - 1, 3)  # every pursuer asked to fly into the zone
    for k in range(120):
        action = aim_inside if k % 2 == 0 else rng.uniform(-1, 1, 6)
        _, _, term, trunc, info = env.step(action.astype(np.float32))
        assert info["pursuers_in_zones"] == 0
        if term or trunc:
            break


def _parallel_trace(seed_schedule, actions, config, evader=None):
    env = pursuit_env.parallel_env(**config, evader_policy=evader)
    obs, _ = env.reset(seed=seed_schedule.pop(0))
    trace = []
    for a in actions:
        acts = {f"pursuer_{i}": a[i] for i in range(3)}
        obs, rew, term, trunc, _ = env.step(acts)
        trace.append(
            (np.stack([obs[f"pursuer_{i}"] for i in range(3)]), rew["pursuer_0"], term["pursuer_0"] or trunc["pursuer_0"])
        )
        if not env.agents:
            obs, _ = env.reset(seed=seed_schedule.pop(0) if seed_schedule else None)
            trace[-1] = (*trace[-1], np.stack([obs[f"pursuer_{i}"] for i in range(3)]))
    return trace


def test_shared_vec_env_worlds_match_the_parallel_env_bit_for_bit():
    config = {"scenario": "paper", "max_steps": 25, "uncertainty": "time_varying", "observation_noise": 0.02}
    n_envs, steps = 3, 70  # two auto-resets per world
    rng = np.random.default_rng(5)
    actions = rng.uniform(-1, 1, size=(steps, n_envs, 3, 3)).astype(np.float32)
    vec = SharedPursuersVecEnv(n_envs=n_envs, evader="hide", **config)
    vec.seed(100)
    first = vec.reset()
    batched = []
    for k in range(steps):
        obs, rew, done, infos = vec.step(actions[k].reshape(n_envs * 3, 3))
        batched.append((obs, rew, done, infos))
    for w in range(n_envs):
        solo = _parallel_trace([100 + w], actions[:, w], config, evader="hide")
        reset_obs = pursuit_env.parallel_env(**config, evader_policy="hide").reset(seed=100 + w)[0]
        assert first[w * 3 : (w + 1) * 3].tobytes() == np.stack([reset_obs[f"pursuer_{i}"] for i in range(3)]).tobytes()
        for k, step in enumerate(solo):
            obs, rew, done, infos = batched[k]
            assert rew[w * 3] == np.float32(step[1]) and done[w * 3] == step[2]
            if step[2]:
                terminal = np.stack([infos[w * 3 + i]["terminal_observation"] for i in range(3)])
                assert terminal.tobytes() == step[0].tobytes()
                assert obs[w * 3 : (w + 1) * 3].tobytes() == step[3].tobytes()  # the auto-reset observation
            else:
                assert obs[w * 3 : (w + 1) * 3].tobytes() == step[0].tobytes()
    assert sum(b[2].sum() for b in batched) >= 2 * n_envs * 3  # every world auto-reset at least twice


def test_evader_vec_env_matches_the_evader_view():
    vec = EvaderVecEnv("paper", n_envs=2, opponent="greedy", max_steps=30)
    vec.seed(7)
    obs = vec.reset()
    solo = [EvaderEnv("paper", opponent="greedy", max_steps=30) for _ in range(2)]
    solo_obs = [env.reset(seed=7 + w)[0] for w, env in enumerate(solo)]
    rng = np.random.default_rng(1)
    for _ in range(45):
        np.testing.assert_array_equal(obs, np.stack(solo_obs))
        action = rng.uniform(-1, 1, (2, 2)).astype(np.float32)
        obs, rew, done, infos = vec.step(action)
        for w, env in enumerate(solo):
            o, r, term, trunc, _ = env.step(action[w])
            assert rew[w] == np.float32(r) and done[w] == (term or trunc)
            solo_obs[w] = env.reset()[0] if (term or trunc) else o
            if done[w]:
                np.testing.assert_array_equal(infos[w]["terminal_observation"], o)


def test_vec_env_rejects_bad_actions():
    vec = SharedPursuersVecEnv(n_envs=2, evader="flee")
    vec.reset()
    with pytest.raises(ValueError, match="actions must have shape \\(6, 3\\)"):
        vec.step(np.zeros((2, 3)))
    bad = np.zeros((6, 3))
    bad[4, 1] = np.nan
    with pytest.raises(ValueError, match="entry \\(4, 1\\)"):
        vec.step(bad)
    with pytest.raises(ValueError, match="n_envs"):
        SharedPursuersVecEnv(n_envs=0)


def test_views_pickle_mid_episode_and_continue_identically():
    import pickle

    env = EvaderEnv("paper", opponent="reference", max_steps=80)
    env.reset(seed=3)
    for _ in range(5):
        env.step(np.full(2, 0.5, np.float32))
    clone = pickle.loads(pickle.dumps(env))
    for _ in range(15):
        a, b = env.step(np.full(2, -0.3, np.float32)), clone.step(np.full(2, -0.3, np.float32))
        assert a[0].tobytes() == b[0].tobytes() and a[1] == b[1]
    vec = SharedPursuersVecEnv(n_envs=2, evader="hide", action_mode="waypoint", max_steps=20)
    vec.reset()
    vec.step(np.zeros((6, 2)))
    copy = pickle.loads(pickle.dumps(vec))
    np.testing.assert_array_equal(vec.step(np.full((6, 2), 0.2))[0], copy.step(np.full((6, 2), 0.2))[0])


def test_gymnasium_vector_env_gives_the_vec_envs_numbers_in_gymnasiums_api():
    sb3 = SharedPursuersVecEnv("paper", n_envs=3, evader="flee", max_steps=25)
    gym_vec = GymnasiumVectorEnv(SharedPursuersVecEnv("paper", n_envs=3, evader="flee", max_steps=25))
    assert gym_vec.metadata["autoreset_mode"] == gymnasium.vector.AutoresetMode.SAME_STEP
    assert gym_vec.num_envs == 9 and gym_vec.observation_space.shape == (9, *sb3.observation_space.shape)
    assert gym_vec.action_space.shape == (9, 3)
    sb3.seed(11)
    expected = sb3.reset()
    observations, infos = gym_vec.reset(seed=11)
    assert observations.tobytes() == expected.tobytes() and infos == {}
    rng = np.random.default_rng(0)
    ended_steps = 0
    for _ in range(80):
        actions = rng.uniform(-1, 1, (9, 3)).astype(np.float32)
        expected, rewards, dones, slot_infos = sb3.step(actions)
        observations, gym_rewards, terminations, truncations, infos = gym_vec.step(actions)
        assert observations.tobytes() == expected.tobytes() and gym_rewards.tobytes() == rewards.tobytes()
        np.testing.assert_array_equal(terminations | truncations, dones)
        assert not (terminations & truncations).any()
        np.testing.assert_array_equal(infos["captured"], [i["captured"] for i in slot_infos])
        if dones.any():
            ended_steps += 1
            np.testing.assert_array_equal(infos["_final_obs"], dones)
            np.testing.assert_array_equal(truncations, [i.get("TimeLimit.truncated", False) for i in slot_infos])
            for k in np.flatnonzero(dones):
                assert infos["final_obs"][k].tobytes() == slot_infos[k]["terminal_observation"].tobytes()
                assert infos["final_info"]["episode"]["l"][k] == slot_infos[k]["episode"]["l"]
        else:
            assert "final_obs" not in infos
    assert ended_steps >= 3  # 80 steps of 25-step episodes: every world was cut at least three times


def test_gymnasium_vector_env_reports_captures_as_terminations():
    gym_vec = GymnasiumVectorEnv(EvaderVecEnv("paper", n_envs=2, opponent="greedy", max_steps=300))
    gym_vec.reset(seed=3)
    captured = 0
    for _ in range(300):
        _, _, terminations, truncations, infos = gym_vec.step(np.zeros((2, 2), dtype=np.float32))  # a standing evader
        if terminations.any():
            assert infos["final_info"]["captured"][terminations].all() and not truncations[terminations].any()
            captured += int(terminations.sum())
    assert captured >= 2


def test_gymnasium_vector_env_rejects_bad_arguments():
    with pytest.raises(TypeError, match="venv must be"):
        GymnasiumVectorEnv(object())
    gym_vec = GymnasiumVectorEnv(EvaderVecEnv("paper", n_envs=1, opponent="greedy"))
    with pytest.raises(ValueError, match="seed must be an int"):
        gym_vec.reset(seed=[1, 2])
    with pytest.raises(ValueError, match="options are not supported"):
        gym_vec.reset(options={"anything": 1})
    gym_vec.reset(seed=0)
    with pytest.raises(ValueError, match="actions must have shape"):
        gym_vec.step(np.zeros((1, 3)))
