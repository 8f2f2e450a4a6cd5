"""Curriculum training on tiny budgets: stages, probes (the learning curve), the best model of each stage, goal
shaping's arithmetic, determinism, and bad arguments."""

import itertools
import json

import numpy as np
import pytest
import torch

from train.curriculum import GoalShaping, Stage, learn_stages
from train.policies import load_model
from train.views import EvaderVecEnv

TINY = {"n_steps": 8, "batch_size": 32, "n_epochs": 2}


def _evader_run(out, **kwargs):
    stages = [Stage("greedy", 128), Stage("greedy", 128, overrides={"capture_radius": 0.2})]
    return learn_stages(
        "evader", stages, out, probe_opponent="greedy", probe_seeds=[20_000, 20_001], every=128, n_envs=4,
        overrides={"max_steps": 30, "distance_weight": 0.0}, shaping=1.0, ppo=TINY, **kwargs,
    )  # fmt: skip


def test_stages_probe_save_and_pick_each_stages_best(tmp_path):
    lines = []
    result = _evader_run(tmp_path / "a", log=lines.append)
    probes = result["probes"]
    assert probes[0].timesteps == 0 and probes[0].stage == -1  # the untrained model
    assert [p.stage for p in probes[1:]] == sorted(p.stage for p in probes[1:]) and {0, 1} <= {p.stage for p in probes}
    assert all(b.timesteps > a.timesteps for a, b in itertools.pairwise(probes))
    assert probes[-1].timesteps == 256 and len(lines) == len(probes)
    for k, best in enumerate(result["best"]):
        in_stage = [p for p in probes if p.stage == k]
        assert best.escape_rate == max(p.escape_rate for p in in_stage) and best.path.endswith(f"best_{k}.zip")
        assert json.loads((tmp_path / "a" / f"best_{k}.json").read_text())["side"] == "evader"
    for name in ("untrained.zip", "model.zip", "best_0.zip", "best_1.zip"):
        assert load_model(tmp_path / "a" / name).num_timesteps >= 0
    again = _evader_run(tmp_path / "b")  # same seed, same training, to the bit
    for a, b in zip(load_model(tmp_path / "a" / "model.zip").policy.parameters(),
                    load_model(tmp_path / "b" / "model.zip").policy.parameters(), strict=True):  # fmt: skip
        assert torch.equal(a, b)
    assert [p.escape_rate for p in again["probes"]] == [p.escape_rate for p in probes]


def test_pursuers_learn_in_waypoint_mode_and_continue_from_a_saved_model(tmp_path):
    first = learn_stages(
        "pursuers", [Stage("dash", 96)], tmp_path / "p", probe_opponent="dash", probe_seeds=[20_000], every=96, n_envs=2,
        overrides={"max_steps": 20}, action_mode="waypoint", ppo={**TINY, "n_steps": 4, "batch_size": 24},
    )  # fmt: skip
    assert json.loads((tmp_path / "p" / "model.json").read_text())["action_mode"] == "waypoint"
    assert first["probes"][-1].timesteps >= 96
    second = learn_stages(
        "pursuers", [Stage("dash", 48)], tmp_path / "q", probe_opponent="dash", probe_seeds=[20_000], every=1_000,
        n_envs=2, overrides={"max_steps": 20}, action_mode="waypoint", start_from=first["model"],
    )  # fmt: skip
    assert second["probes"][0].timesteps == first["probes"][-1].timesteps  # went on from the saved model
    assert second["probes"][-1].timesteps >= second["probes"][0].timesteps + 48


def test_goal_shaping_adds_the_potential_difference():
    plain = EvaderVecEnv("paper_escape", n_envs=3, opponent="greedy", max_steps=12)
    shaped = GoalShaping(EvaderVecEnv("paper_escape", n_envs=3, opponent="greedy", max_steps=12), "paper_escape", 2.0, 0.9)
    for env in (plain, shaped):
        env.seed(5)
    obs = plain.reset()
    assert shaped.reset().tobytes() == obs.tobytes()
    rng = np.random.default_rng(1)
    ends = 0
    for _ in range(30):
        actions = rng.uniform(-1, 1, (3, 2)).astype(np.float32)
        after, reward, done, infos = plain.step(actions)
        _, shaped_reward, shaped_done, _ = shaped.step(actions)
        arrived = shaped.potential(after)
        for k in np.flatnonzero(done):
            ends += 1
            truncated = infos[k]["TimeLimit.truncated"]
            arrived[k] = shaped.potential(infos[k]["terminal_observation"]) if truncated else 0.0
        expected = reward + 2.0 * (0.9 * arrived - shaped.potential(obs))
        np.testing.assert_allclose(shaped_reward, expected, rtol=1e-6, atol=1e-6)
        np.testing.assert_array_equal(shaped_done, done)
        obs = after
    assert ends >= 3  # episodes ended (truncated at 12 steps) and restarted within the run
    with pytest.raises(ValueError, match="needs a scenario with goals"):
        GoalShaping(EvaderVecEnv("paper", n_envs=1, opponent="greedy"), "paper", 1.0, 0.99)
    with pytest.raises(ValueError, match="weight must be"):
        GoalShaping(plain, "paper_escape", -1.0, 0.99)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"side": "referee"}, "side must be one of"),
        ({"stages": []}, "stages must hold at least one Stage"),
        ({"stages": [Stage("greedy", 0)]}, r"stages\[0\].timesteps must be an integer >= 1"),
        ({"stages": [Stage("nobody", 10)]}, "pursuer policy must be one of"),
        ({"probe_opponent": "nobody"}, "pursuer policy must be one of"),
        ({"every": 0}, "every must be an integer >= 1"),
        ({"action_mode": "jump"}, "action_mode must be one of"),
    ],
)
def test_bad_arguments_raise_value_errors_naming_them(tmp_path, kwargs, message):
    arguments = {"side": "evader", "stages": [Stage("greedy", 10)], "out": tmp_path, **kwargs}
    with pytest.raises(ValueError, match=message):
        learn_stages(**arguments)


def test_a_critic_only_stage_moves_the_critic_and_not_the_policy(tmp_path):
    stages = [Stage("greedy", 64, critic_only=True), Stage("greedy", 64)]  # 2 rollouts of 8 steps in 4 worlds each
    result = learn_stages(
        "evader", stages, tmp_path, probe_opponent="greedy", probe_seeds=[20_000], every=64, n_envs=4,
        overrides={"max_steps": 20}, ppo=TINY,
    )  # fmt: skip
    untrained, warm, trained = (load_model(p) for p in [result["untrained"], *(b.path for b in result["best"])])

    def policy(m):
        return [*m.policy.mlp_extractor.policy_net.parameters(), *m.policy.action_net.parameters(), m.policy.log_std]

    def critic(m):
        return [*m.policy.mlp_extractor.value_net.parameters(), *m.policy.value_net.parameters()]

    assert all(torch.equal(a, b) for a, b in zip(policy(untrained), policy(warm), strict=True))
    assert not all(torch.equal(a, b) for a, b in zip(critic(untrained), critic(warm), strict=True))
    assert not all(torch.equal(a, b) for a, b in zip(policy(warm), policy(trained), strict=True))  # then it learns
    assert [p.escape_rate for p in result["probes"] if p.stage <= 0] == [result["probes"][0].escape_rate] * 2
