"""Switching evaders (``train.switch``): the switch rule, the checks on its arguments, a switch that always runs
training on and playing ``dash`` to the bit, the hide skill ending still inside the zone, and a saved switching model
loading with its skills."""

import json

import numpy as np
import pytest
import shapely

from pursuit_env.scenarios import load_scenario
from train.batch_eval import run_episodes
from train.curriculum import Stage, learn_stages
from train.policies import load_model
from train.residual import BaseActions
from train.switch import Skills, SwitchActions, SwitchPolicy, switch_action
from train.views import EvaderVecEnv

SCENARIO = "paper_escape"


def test_the_switch_picks_hide_above_zero_and_run_elsewhere():
    run = np.array([[1.0, 0.0], [0.0, 1.0], [0.5, 0.5]])
    hide = -run
    chosen = switch_action(run, hide, np.array([[0.25], [0.0], [-1.0]]))
    assert np.array_equal(chosen, [[-1.0, 0.0], [0.0, 1.0], [0.5, 0.5]])


def test_bad_switch_arguments_are_refused():
    with pytest.raises(ValueError, match=r"switch must be one of \['hide_or_dash'\], got 'flee'"):
        Skills("flee", SCENARIO)
    with pytest.raises(ValueError, match="must have evader_goals and zones"):
        Skills("hide_or_dash", "paper")  # no goals to run to
    with pytest.raises(ValueError, match="must have evader_goals and zones"):
        Skills("hide_or_dash", load_scenario("paper_escape", zones=()))
    with pytest.raises(ValueError, match="switch is for the evader's side"):
        learn_stages("pursuers", [Stage("dash", 8)], "unused", SCENARIO, "dash", switch="hide_or_dash")
    with pytest.raises(ValueError, match="at most one of residual and switch"):
        learn_stages("evader", [Stage("greedy", 8)], "unused", SCENARIO, "greedy", residual="dash", switch="hide_or_dash")


def test_a_switch_that_always_runs_trains_on_dash_and_plays_it_to_the_bit():
    venv = EvaderVecEnv(SCENARIO, n_envs=3, opponent="greedy", max_steps=40)
    wrapped = SwitchActions(EvaderVecEnv(SCENARIO, n_envs=3, opponent="greedy", max_steps=40), "hide_or_dash", SCENARIO)
    assert wrapped.action_space.shape == (1,)
    dash = BaseActions("dash", SCENARIO)
    venv.seed(5)
    wrapped.seed(5)
    plain_obs, switch_obs = venv.reset(), wrapped.reset()
    for _ in range(60):  # past the first episode's end: the skills act on the next episode's first observation
        plain_obs, plain_rewards, plain_dones, _ = venv.step(dash(plain_obs).astype(np.float32))
        switch_obs, rewards, dones, _ = wrapped.step(-np.ones((3, 1), np.float32))
        assert np.array_equal(plain_obs, switch_obs) and np.array_equal(plain_rewards, rewards)
        assert np.array_equal(plain_dones, dones)


def test_the_hide_skill_drives_into_the_nearest_zone_and_stays():
    scenario = load_scenario(SCENARIO)
    env = EvaderVecEnv(SCENARIO, n_envs=1, opponent="greedy", max_steps=200)
    wrapped = SwitchActions(env, "hide_or_dash", SCENARIO)
    wrapped.seed(3)
    observations = wrapped.reset()
    skills = Skills("hide_or_dash", SCENARIO)
    for _ in range(150):
        observations, _, dones, _ = wrapped.step(np.ones((1, 1), np.float32))
        assert not dones[0]  # the greedy pursuers cannot follow it in; no goal is ever reached
    position = skills.dash.layout.split(observations[0].astype(float))["own_position"]
    assert shapely.contains_xy(scenario.polygons[0], *position)
    assert np.abs(skills(observations)[1]).max() < 1e-5  # at the pole (to float32's rounding of the observation): still


def test_a_saved_switch_plays_with_its_skills_and_starts_as_dash(tmp_path):
    result = learn_stages(
        "evader", [Stage("greedy", 64)], tmp_path, SCENARIO, "greedy", [20_000], every=64, n_envs=2,
        overrides={"max_steps": 20}, ppo={"n_steps": 16, "batch_size": 32, "n_epochs": 1}, switch="hide_or_dash",
    )  # fmt: skip
    config = json.loads((tmp_path / "best_0.json").read_text())
    assert config["switch"] == "hide_or_dash" and config["scenario"] == SCENARIO
    loaded = load_model(result["best"][0].path)
    assert isinstance(loaded, SwitchPolicy)
    observations = EvaderVecEnv(SCENARIO, n_envs=2, opponent="greedy").reset()
    switch = loaded.model.predict(observations, deterministic=True)[0]
    expected = switch_action(*Skills("hide_or_dash", SCENARIO)(observations), switch).astype(np.float32)
    assert np.array_equal(loaded.predict(observations, deterministic=True)[0], expected)
    assert loaded.predict(observations[0], deterministic=True)[0].shape == (2,)
    untrained = load_model(result["untrained"])  # the switch starts at "run": the untrained evader plays dash
    played = run_episodes("greedy", untrained, SCENARIO, [7, 8], record=2, max_steps=60)
    scripted = run_episodes("greedy", "dash", SCENARIO, [7, 8], record=2, max_steps=60)
    for a, b in zip(played, scripted, strict=True):
        assert a.outcome == b.outcome and np.array_equal(a.evader_actions, b.evader_actions)
