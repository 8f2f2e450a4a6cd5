"""The README's recipes for other MARL libraries, run as a user would: TorchRL, BenchMARL, SuperSuit + SB3."""

import numpy as np
import pytest

import pursuit_env


def test_torchrl_wrapper_with_groups_passes_check_env_specs():
    pytest.importorskip("torchrl")
    from torchrl.envs import PettingZooWrapper
    from torchrl.envs.utils import check_env_specs

    game = pursuit_env.parallel_env("paper_escape", max_steps=40)
    env = PettingZooWrapper(
        env=game,
        group_map={"pursuers": game.pursuers, "evader": [pursuit_env.EVADER]},
        return_state=True,
        use_mask=False,
        categorical_actions=False,
        seed=0,
    )
    check_env_specs(env)
    rollout = env.rollout(30)
    assert rollout["pursuers", "observation"].shape == (30, 3, 40)
    assert rollout["evader", "observation"].shape == (30, 1, 38)
    assert (rollout["next", "evader", "reward"] == -rollout["next", "pursuers", "reward"][:, :1]).all()  # zero-sum
    env.close()


def test_benchmarl_task_runs_an_iteration_of_mappo(tmp_path):
    pytest.importorskip("benchmarl")
    from benchmarl.algorithms import MappoConfig
    from benchmarl.experiment import Experiment, ExperimentConfig
    from benchmarl.models.mlp import MlpConfig

    from train.benchmarl_task import PursuitTask

    config = ExperimentConfig.get_from_yaml()
    config.max_n_iters, config.on_policy_collected_frames_per_batch, config.on_policy_n_envs_per_worker = 1, 60, 2
    config.on_policy_n_minibatch_iters, config.on_policy_minibatch_size = 1, 30
    config.loggers, config.evaluation, config.render, config.create_json = [], False, False, False
    config.checkpoint_interval, config.checkpoint_at_end = 0, False
    config.sampling_device = config.train_device = config.buffer_device = "cpu"
    config.save_folder = str(tmp_path)
    task = PursuitTask.PAPER.get_task({"max_steps": 30})
    assert task.max_steps(None) == 30
    experiment = Experiment(
        task=task,
        algorithm_config=MappoConfig.get_from_yaml(),
        model_config=MlpConfig.get_from_yaml(),
        critic_model_config=MlpConfig.get_from_yaml(),
        seed=0,
        config=config,
    )
    experiment.run()
    assert experiment.n_iters_performed == 1 and experiment.total_frames == 60
    with pytest.raises(ValueError, match="continuous_actions must be True"):
        task.get_env_fun(1, continuous_actions=False, seed=0, device="cpu")


def test_supersuit_copies_play_distinct_seeded_worlds_and_sb3_trains():
    pytest.importorskip("supersuit")
    from stable_baselines3 import PPO

    from train.supersuit_vec import sb3_vec_env

    def make():
        return pursuit_env.parallel_env("paper", evader_policy="flee", max_steps=20)

    venv = sb3_vec_env(make(), copies=3)
    venv.seed(10)
    first = venv.reset()
    n = 3  # pursuers per copy, one slot each
    for k in range(3):
        alone, _ = make().reset(seed=10 + k)
        assert np.array_equal(first[n * k], alone["pursuer_0"])
    assert not np.array_equal(first[0], first[n])
    model = PPO("MlpPolicy", venv, n_steps=8, batch_size=24, n_epochs=1, seed=0)  # SB3 seeds the VecEnv: no crash
    model.learn(48)
    again = sb3_vec_env(make(), copies=3)
    again.seed(10)
    assert np.array_equal(again.reset(), first)
    with pytest.raises(ValueError, match="copies"):
        sb3_vec_env(make(), copies=0)
