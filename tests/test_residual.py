"""Residual evaders (``train.residual``): the action rule, the base's restriction to memoryless evaders, a zero
correction playing the base to the bit (in training and in play), and a saved residual model loading with its base."""

import json

import numpy as np
import pytest
import torch
from stable_baselines3 import PPO

from train.batch_eval import run_episodes
from train.curriculum import Stage, learn_stages
from train.policies import load_model
from train.residual import BaseActions, ResidualActions, ResidualPolicy, residual_action
from train.views import EvaderVecEnv

SCENARIO = "paper_escape"


def _zero(model):
    """``model`` with a correction of exactly zero (its mean action's last layer zeroed)."""
    with torch.no_grad():
        model.policy.action_net.weight.zero_()
        model.policy.action_net.bias.zero_()
    return model


def test_the_action_is_the_sum_clipped_to_the_box():
    base = np.array([[0.625, -0.75], [1.0, 0.0]])
    correction = np.array([[0.5, 0.25], [-0.25, -2.0]])
    assert np.array_equal(residual_action(base, correction), [[1.0, -0.5], [0.75, -1.0]])


def test_only_a_memoryless_base_is_accepted():
    with pytest.raises(ValueError, match=r"residual base must be one of \['dash'\], got 'hide_dash'"):
        BaseActions("hide_dash", SCENARIO)
    with pytest.raises(ValueError, match="residual must be one of"):
        learn_stages("evader", [Stage("greedy", 8)], "unused", SCENARIO, "greedy", residual="flee")
    with pytest.raises(ValueError, match="residual is for the evader's side"):
        learn_stages("pursuers", [Stage("dash", 8)], "unused", SCENARIO, "dash", residual="dash")


def test_a_zero_correction_trains_on_the_base_and_plays_it_to_the_bit():
    venv = EvaderVecEnv(SCENARIO, n_envs=3, opponent="greedy", max_steps=40)
    wrapped = ResidualActions(EvaderVecEnv(SCENARIO, n_envs=3, opponent="greedy", max_steps=40), "dash", SCENARIO)
    base = BaseActions("dash", SCENARIO)
    venv.seed(5)
    wrapped.seed(5)
    plain_obs, residual_obs = venv.reset(), wrapped.reset()
    for _ in range(60):  # past the first episode's end: the base acts on the next episode's first observation
        plain_obs, plain_rewards, plain_dones, _ = venv.step(base(plain_obs).astype(np.float32))
        residual_obs, rewards, dones, _ = wrapped.step(np.zeros((3, 2), np.float32))
        assert np.array_equal(plain_obs, residual_obs) and np.array_equal(plain_rewards, rewards)
        assert np.array_equal(plain_dones, dones)
    model = _zero(PPO("MlpPolicy", wrapped, seed=0, device="cpu", n_steps=8, batch_size=24))
    played = run_episodes("greedy", ResidualPolicy(model, "dash", SCENARIO), SCENARIO, [7, 8], record=2, max_steps=60)
    scripted = run_episodes("greedy", "dash", SCENARIO, [7, 8], record=2, max_steps=60)
    for a, b in zip(played, scripted, strict=True):
        assert a.outcome == b.outcome and np.array_equal(a.evader_path, b.evader_path)
        assert np.array_equal(a.evader_actions, b.evader_actions)


def test_a_saved_residual_plays_with_its_base(tmp_path):
    result = learn_stages(
        "evader", [Stage("greedy", 64)], tmp_path, SCENARIO, "greedy", [20_000], every=64, n_envs=2,
        overrides={"max_steps": 20}, ppo={"n_steps": 16, "batch_size": 32, "n_epochs": 1}, residual="dash",
    )  # fmt: skip
    config = json.loads((tmp_path / "best_0.json").read_text())
    assert config["residual"] == "dash" and config["scenario"] == SCENARIO
    loaded = load_model(result["best"][0].path)
    assert isinstance(loaded, ResidualPolicy)
    observations = EvaderVecEnv(SCENARIO, n_envs=2, opponent="greedy").reset()
    correction = loaded.model.predict(observations, deterministic=True)[0]
    expected = residual_action(BaseActions("dash", SCENARIO)(observations), correction)
    assert np.array_equal(loaded.predict(observations, deterministic=True)[0], expected.astype(np.float32))
    single = loaded.predict(observations[0], deterministic=True)[0]  # one observation: one action, as SB3's
    one = residual_action(
        BaseActions("dash", SCENARIO)(observations[0])[0], loaded.model.predict(observations[0], deterministic=True)[0]
    )
    assert single.shape == (2,) and np.array_equal(single, one.astype(np.float32))


def test_a_residual_sidecar_without_its_scenario_is_refused(tmp_path):
    model = PPO(
        "MlpPolicy", EvaderVecEnv(SCENARIO, n_envs=1, opponent="greedy"), seed=0, device="cpu", n_steps=8, batch_size=8
    )
    model.save(tmp_path / "model.zip")
    (tmp_path / "model.json").write_text(json.dumps({"side": "evader", "algo": "ppo", "residual": "dash"}))
    with pytest.raises(ValueError, match="must name its scenario"):
        load_model(tmp_path / "model.zip")
