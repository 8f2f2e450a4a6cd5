"""Behaviour cloning of a scripted evader: demonstrations hold what it saw and did, cloning fits the actions and the
critic's returns, and bad arguments raise."""

import numpy as np
import pytest
import torch
from stable_baselines3 import PPO

import pursuit_env
from pursuit_env.evaders import make_evader_policy
from pursuit_env.observations import evader_layout
from train.batch_eval import run_episodes
from train.imitation import demonstrations, fit, imitate, returns, teach_pursuers
from train.views import EvaderVecEnv, SharedPursuersVecEnv
from train.waypoints import WaypointActions


@pytest.fixture(scope="module")
def demos():
    return demonstrations("dash", "greedy", "paper_escape", range(30_000, 30_006), max_steps=60)


def _model():
    venv = EvaderVecEnv("paper_escape", n_envs=1, opponent="greedy", max_steps=60)
    return PPO("MlpPolicy", venv, n_steps=16, batch_size=16, gamma=0.99, seed=0, device="cpu")


def test_demonstrations_hold_what_the_scripted_evader_saw_and_did(demos):
    assert all(e.evader_observations.shape == (e.steps, 38) and e.evader_actions.shape == (e.steps, 2) for e in demos)
    replay = run_episodes("greedy", "dash", "paper_escape", [demos[0].seed], max_steps=60)[0]
    assert (replay.outcome, replay.steps) == (demos[0].outcome, demos[0].steps)
    goals = evader_layout(pursuit_env.load_scenario("paper_escape")).slices["goal_distances"]
    first = demos[0].evader_observations[0]
    env = pursuit_env.parallel_env("paper_escape", max_steps=60)
    observations, _ = env.reset(seed=demos[0].seed)
    assert observations[pursuit_env.EVADER].tobytes() == first.tobytes() and first[goals].min() > 0


def test_returns_are_the_discounted_shaped_outcome():
    goals = slice(2, 4)
    observations = np.zeros((3, 4), np.float32)
    observations[:, 2:] = [[3.0, 2.0], [1.5, 4.0], [1.0, 5.0]]  # nearest goal 2.0, 1.5, 1.0 m
    from train.batch_eval import Episode

    episode = Episode(0, "escaped", 3, 0.3, 1, 0, 0, evader_observations=observations, evader_actions=np.zeros((3, 2)))
    g, w = 0.9, 2.0
    phi = np.array([-2.0, -1.5, -1.0, 0.0])
    rewards = w * (g * phi[1:] - phi[:-1]) + [0, 0, 10]
    expected = [rewards[0] + g * rewards[1] + g * g * rewards[2], rewards[1] + g * rewards[2], rewards[2]]
    np.testing.assert_allclose(returns(episode, g, w, goals, 10, 10), expected)
    episode.outcome = "captured"
    assert returns(episode, g, 0.0, goals, 10, 10)[-1] == -10
    episode.outcome = "held"
    assert returns(episode, g, 0.0, goals, 10, 10).tolist() == [0, 0, 0]


def test_cloning_fits_the_actions_and_sets_the_exploration_noise(demos):
    model = _model()
    observations = torch.as_tensor(np.concatenate([e.evader_observations for e in demos]))
    actions = np.concatenate([e.evader_actions for e in demos])
    before = float(((model.policy.predict(observations.numpy(), deterministic=True)[0] - actions) ** 2).mean())
    errors = imitate(model, demos, "paper_escape", shaping=1.0, epochs=15, log_std=-1.5)
    after = float(((model.policy.predict(observations.numpy(), deterministic=True)[0] - actions) ** 2).mean())
    assert errors["actions"] < 0.5 * before and after < 0.5 * before
    assert torch.allclose(model.policy.log_std, torch.full((2,), -1.5))
    again = _model()
    imitate(again, demos, "paper_escape", shaping=1.0, epochs=15, log_std=-1.5)
    for a, b in zip(model.policy.parameters(), again.policy.parameters(), strict=True):
        assert torch.equal(a, b)  # same seed, same clone


def test_noisy_demonstrations_perturb_the_run_but_record_the_evaders_own_actions():
    clean = demonstrations("dash", "greedy", "paper_escape", [30_001], max_steps=60)[0]
    noisy = demonstrations("dash", "greedy", "paper_escape", [30_001], action_noise=0.5, max_steps=60)[0]
    again = demonstrations("dash", "greedy", "paper_escape", [30_001], action_noise=0.5, max_steps=60)[0]
    assert noisy.evader_observations.tobytes() == again.evader_observations.tobytes()  # seeded noise
    assert not np.array_equal(noisy.evader_path[:5], clean.evader_path[:5])
    dash = make_evader_policy("dash")  # memoryless with goals: its action is a function of the observation
    dash.reset(pursuit_env.load_scenario("paper_escape", max_steps=60), np.random.default_rng(0))
    own = np.stack([dash(o) for o in noisy.evader_observations])
    np.testing.assert_allclose(noisy.evader_actions, own, atol=1e-6)  # recorded: dash's own, not the perturbed ones
    with pytest.raises(ValueError, match="action_noise is for scripted evaders"):
        run_episodes("greedy", _model(), "paper_escape", [1], action_noise=0.1, max_steps=5)


def test_pursuers_learn_the_teachers_targets_as_waypoints():
    venv = SharedPursuersVecEnv("paper_escape", n_envs=1, evader="hide_dash", action_mode="waypoint", max_steps=25)
    model = PPO("MlpPolicy", venv, n_steps=8, batch_size=24, gamma=0.9, seed=0, device="cpu", use_sde=True)
    observations, actions, values = teach_pursuers(model, "reference", "hide_dash", "paper_escape", [3], max_steps=25)
    rows = 3 * run_episodes("reference", "hide_dash", "paper_escape", [3], max_steps=25)[0].steps  # the same episode
    assert observations.shape == (rows, venv.observation_space.shape[0]) and actions.shape == (rows, 2)
    assert len(values) == rows
    assert np.abs(actions).max() <= 1.0
    spec = pursuit_env.TeamSpec.from_scenario("paper_escape")
    targets = WaypointActions(spec).targets(actions[:3])
    first = spec.layout.split(observations[0])
    evader = first["evader_relative"] + first["own_state"][:2]  # seen at the start: every pursuer's target is the evader
    np.testing.assert_allclose(targets, np.tile(evader, (3, 1)), atol=1e-5)
    np.testing.assert_array_equal(values[0::3], values[2::3])  # one return per step, shared by the team
    before = fit(model, observations, actions, values, epochs=1, log_std=-0.5)
    after = fit(model, observations, actions, values, epochs=20, log_std=-0.5)
    assert after["actions"] < before["actions"]
    with pytest.raises(ValueError, match="one row per sample"):
        fit(model, observations, actions[:5], values)


def test_bad_arguments_raise_value_errors_naming_them(demos):
    model = _model()
    with pytest.raises(ValueError, match="epochs must be an integer >= 1"):
        imitate(model, demos, "paper_escape", epochs=0)
    with pytest.raises(ValueError, match="episodes must be at least one"):
        imitate(model, [], "paper_escape")
    unrecorded = run_episodes("greedy", "dash", "paper_escape", [1], max_steps=20)
    with pytest.raises(ValueError, match="episodes must be at least one, each recorded"):
        imitate(model, unrecorded, "paper_escape")
    with pytest.raises(ValueError, match="shaping needs a scenario with goals"):
        imitate(model, demos, "paper", shaping=1.0)
