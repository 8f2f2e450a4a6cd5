"""Batched evaluation: the episodes pursuit-eval plays, seed for seed, whatever the number of worlds; paths, goals and
summaries; the batched waypoint loop against one tracker per world; bad arguments."""

import numpy as np
import pytest
from stable_baselines3 import PPO

import pursuit_env
from pursuit_env.geometry import GoalMap
from train.batch_eval import BatchedPursuers, run_episodes, summarize
from train.evaluate import evaluate
from train.views import EvaderVecEnv, SharedPursuersVecEnv
from train.waypoints import WaypointActions


def _key(episode):
    return episode.seed, episode.outcome, episode.steps, episode.zone_steps, episode.hidden_steps


@pytest.mark.parametrize(("pursuers", "evader", "max_steps"), [("reference", "hide_dash", 50), ("greedy", "dash", 120)])
def test_episodes_are_pursuit_evals_whatever_the_number_of_worlds(pursuers, evader, max_steps):
    seeds = [4, 2, 3]
    report, _ = evaluate(pursuers, evader, "paper_escape", seed=2, episodes=3, max_steps=max_steps)
    expected = [report["episodes"][s - 2] for s in seeds]
    for n_worlds in (1, 2):  # two worlds for three seeds: one world plays a second episode after a reset
        episodes = run_episodes(pursuers, evader, "paper_escape", seeds, n_worlds=n_worlds, max_steps=max_steps)
        assert [e.seed for e in episodes] == seeds
        got = [(e.outcome, round(e.time, 6), e.zone_steps, e.hidden_steps, e.fallbacks) for e in episodes]
        want = [(e["outcome"], round(e["time"], 6), e["zone_violations"], e["hidden_steps"], e["fallbacks"]) for e in expected]
        assert got == want


def test_escapes_name_their_goal_and_recorded_paths_end_there():
    episodes = run_episodes("greedy", "dash", "paper_escape", range(6), n_worlds=4, record=6, max_steps=150)
    goals = GoalMap(pursuit_env.load_scenario("paper_escape").evader_goals, 10.0)
    assert any(e.outcome == "escaped" for e in episodes)
    for e in episodes:
        assert e.evader_path.shape == (e.steps + 1, 2) and e.pursuer_paths.shape == (e.steps + 1, 3, 2)
        inside = goals.query(e.evader_path[-1])[2]
        assert (e.goal is not None) == (e.outcome == "escaped") == bool(inside.any())
        if e.goal is not None:
            assert inside[e.goal]
    assert run_episodes("greedy", "dash", "paper_escape", [2], record=0, max_steps=150)[0].evader_path is None
    summary = summarize(episodes)
    assert summary["episodes"] == 6 and summary["captured"] + summary["escaped"] + summary["held"] == 6
    assert sum(summary["escapes_by_goal"].values()) == summary["escaped"]
    assert summary["escape_rate"] == summary["escaped"] / 6
    assert summary["fallbacks"] == sum(e.fallbacks for e in episodes) == 0  # greedy has no solver to fall back from


def test_a_loaded_evader_model_plays_as_its_saved_file(tmp_path):
    venv = EvaderVecEnv("paper_escape", n_envs=2, opponent="greedy", max_steps=30)
    model = PPO("MlpPolicy", venv, n_steps=16, batch_size=32, seed=1, device="cpu")
    model.save(tmp_path / "evader.zip")
    loaded = run_episodes("greedy", model, "paper_escape", range(3), max_steps=40)
    saved = run_episodes("greedy", str(tmp_path / "evader.zip"), "paper_escape", range(3), max_steps=40)
    report, _ = evaluate("greedy", str(tmp_path / "evader.zip"), "paper_escape", seed=0, episodes=3, max_steps=40)
    assert [_key(e) for e in loaded] == [_key(e) for e in saved]
    assert [e.outcome for e in saved] == [e["outcome"] for e in report["episodes"]]


def test_batched_waypoints_fly_each_world_as_its_own_tracker():
    spec = pursuit_env.TeamSpec.from_scenario("paper_escape")
    vec = SharedPursuersVecEnv("paper_escape", n_envs=3, evader="hide", action_mode="waypoint", max_steps=50)
    vec.seed(4)
    vec.reset()
    alone = [WaypointActions(spec) for _ in range(3)]
    rng = np.random.default_rng(0)
    for _ in range(12):
        targets = rng.uniform(-1, 1, (3, 3, 2))
        observations = vec.sim.observe()[0]
        expected = np.stack([alone[w](observations[w], targets[w]) for w in range(3)])
        assert vec.waypoints.worlds(observations, targets).tobytes() == expected.tobytes()
        vec.waypoints.reset([1])  # a world reset there and in its own tracker: the others go on
        alone[1].reset()
    with pytest.raises(ValueError, match="call worlds"):
        vec.waypoints(observations[0], targets[0])
    with pytest.raises(ValueError, match="actions must have shape"):
        vec.waypoints.worlds(observations, targets[:2])
    with pytest.raises(ValueError, match="n_worlds must be an integer >= 1"):
        WaypointActions(spec, n_worlds=0)


def test_bad_arguments_raise_value_errors_naming_them():
    with pytest.raises(ValueError, match="seeds must be at least one distinct"):
        run_episodes("greedy", "dash", seeds=[1, 1])
    with pytest.raises(ValueError, match="seeds must be at least one distinct"):
        run_episodes("greedy", "dash", seeds=[])
    with pytest.raises(ValueError, match="seeds must be an integer >= 0"):
        run_episodes("greedy", "dash", seeds=[-1])
    with pytest.raises(ValueError, match="record must be an integer >= 0"):
        run_episodes("greedy", "dash", seeds=[0], record=-1)
    with pytest.raises(ValueError, match="n_worlds must be an integer >= 1"):
        run_episodes("greedy", "dash", seeds=[0], n_worlds=0)
    with pytest.raises(ValueError, match="evader must be one of"):
        run_episodes("greedy", "sprint", seeds=[0])
    with pytest.raises(ValueError, match="pursuer policy must be one of"):
        run_episodes("nobody", "dash", seeds=[0])
    spec = pursuit_env.TeamSpec.from_scenario("paper_escape")
    with pytest.raises(ValueError, match="action_mode must be one of"):
        BatchedPursuers(PPO.__new__(PPO), spec, 1, action_mode="jump")
