"""Switching evaders (``train.switch``): the switch rule and its skills, the checks on its arguments, a switch that always runs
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
from train.switch import Skills, SwitchActions, SwitchPolicy, hides
from train.views import EvaderVecEnv

SCENARIO = "paper_escape"


def test_the_switch_hides_above_zero_and_runs_elsewhere():
    assert hides(np.array([[0.25], [0.0], [-1.0]])).tolist() == [True, False, False]
    assert hides(np.array([1e-9, -1e-9])).tolist() == [True, False]  # (n,) as (n, 1)
    observations = EvaderVecEnv(SCENARIO, n_envs=2, opponent="greedy").reset()
    skills = Skills("hide_or_dash", SCENARIO)
    chosen = skills(observations, np.array([[1.0], [-1.0]]))
    assert np.array_equal(chosen[0], skills(observations[:1], np.ones(1))[0])  # a row's skill reads only its row
    assert np.array_equal(chosen[1], BaseActions("dash", SCENARIO)(observations[1:])[0])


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
        assert not dones[0]  # this episode: not caught on the way in, and a hidden evader reaches no goal
    position = skills.dash.layout.split(observations[0].astype(float))["own_position"]
    assert shapely.contains_xy(scenario.polygons[0], *position)
    # at the pole, still: the action is the float32 rounding of the observed position (at most one spacing of
    # float32 per coordinate, the arena's coordinates below 4 m) over a step's length
    rounding = np.spacing(np.float32(4.0)) / (scenario.evader_speed * scenario.dt)
    assert np.abs(skills(observations, np.ones(1))).max() <= rounding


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
    expected = Skills("hide_or_dash", SCENARIO)(observations, switch).astype(np.float32)
    assert np.array_equal(loaded.predict(observations, deterministic=True)[0], expected)
    assert loaded.predict(observations[0], deterministic=True)[0].shape == (2,)
    untrained = load_model(result["untrained"])  # the switch starts at "run": the untrained evader plays dash
    played = run_episodes("greedy", untrained, SCENARIO, [7, 8], record=2, max_steps=60)
    scripted = run_episodes("greedy", "dash", SCENARIO, [7, 8], record=2, max_steps=60)
    for a, b in zip(played, scripted, strict=True):
        assert a.outcome == b.outcome and np.array_equal(a.evader_actions, b.evader_actions)
