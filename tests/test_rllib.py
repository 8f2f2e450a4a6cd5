"""pursuit-train rllib on tiny budgets (Ray RLlib PPO, new API stack): self-play, resume, one side, and the
checkpoints as pursuit-eval policies (loaded without Ray, deterministic)."""

import json
import sys

import numpy as np
import pytest
import ray  # the rllib extra: every test here runs in CI

import pursuit_env
from train import cli
from train import evaluate as pursuit_eval
from train.rllib_policy import INSTALL_HINT, RLlibEvader, RLlibPursuers, checkpoint_config, load_module
from train.rllib_train import train_rllib

TINY = ["--train-batch-size", "128", "--minibatch-size", "64", "--epochs", "1", "--max-steps", "40", "--hidden", "16,16"]
TINY_KWARGS = {"train_batch_size": 128, "minibatch_size": 64, "epochs": 1, "hidden": (16, 16), "progress": False}


@pytest.fixture(scope="module")
def selfplay(tmp_path_factory):
    """One self-play iteration through the command line, Ray started (and stopped) by the command itself."""
    out = tmp_path_factory.mktemp("rllib") / "selfplay"
    cli.main(["rllib", "--mode", "selfplay", "--iterations", "1", "--out", str(out), "--eval-episodes", "0", *TINY])
    assert not ray.is_initialized()
    return out


@pytest.fixture(scope="module")
def ray_up():
    """One Ray for the module's other runs (``train_rllib`` uses a running Ray and leaves it running)."""
    ray.init(num_cpus=2, include_dashboard=False)
    yield
    ray.shutdown()


def _eval_json(tmp_path, name, *args):
    out = tmp_path / f"{name}.json"
    pursuit_eval.cli([*args, "--episodes", "2", "--max-steps", "30", "--plot", "", "--no-progress", "--json", str(out)])
    return json.loads(out.read_text())


def _without_timing(report):
    """The report without wall-clock fields (controller time per step), which differ from run to run."""
    strip = lambda d: {k: v for k, v in d.items() if not k.startswith("controller_ms")}  # noqa: E731
    return {**report, "aggregate": strip(report["aggregate"]), "episodes": [strip(e) for e in report["episodes"]]}


def test_selfplay_writes_a_checkpoint_and_resume_runs_one_more_iteration(selfplay, ray_up, capsys):
    first = selfplay / "checkpoints" / "iter_000001"
    assert (first / "rllib_checkpoint.json").is_file()
    recorded = checkpoint_config(first)
    assert recorded["mode"] == "selfplay" and recorded["iteration"] == 1 and recorded["overrides"] == {"max_steps": 40}
    modules = first / "learner_group" / "learner" / "rl_module"
    assert sorted(p.name for p in modules.iterdir() if p.is_dir()) == ["evader", "pursuer"]
    report = json.loads((selfplay / "report.json").read_text())
    assert [r["iteration"] for r in report["iterations"]] == [1]
    assert report["iterations"][0]["env_steps"] >= 128 and set(report["iterations"][0]["returns"]) <= {"evader", "pursuer"}

    cli.main(
        ["rllib", "--mode", "selfplay", "--iterations", "2", "--resume", "--out", str(selfplay), "--eval-episodes", "0", *TINY]
    )
    assert "iteration 2" in capsys.readouterr().out
    second = selfplay / "checkpoints" / "iter_000002"
    assert checkpoint_config(selfplay)["iteration"] == 2  # the run directory stands for its newest checkpoint
    report = json.loads((selfplay / "report.json").read_text())
    assert [r["iteration"] for r in report["iterations"]] == [1, 2]
    assert report["iterations"][1]["env_steps_lifetime"] == sum(r["env_steps"] for r in report["iterations"])
    assert report["resumed_from"] == str(first)
    # the resumed run learned on from the first checkpoint's weights: the pursuer network moved, and only a little
    before = load_module(first, "pursuer").state_dict()
    after = load_module(second, "pursuer").state_dict()
    moved = [float((after[k] - before[k]).abs().max()) for k in before]
    assert 0 < max(moved) < 0.1


def test_pursuit_eval_plays_a_selfplay_checkpoint_on_either_side_deterministically(selfplay, tmp_path, monkeypatch):
    checkpoint = str(selfplay / "checkpoints" / "iter_000001")

    def no_ray(*args, **kwargs):
        raise AssertionError("loading a checkpoint must not start Ray")

    monkeypatch.setattr(ray, "init", no_ray)
    runs = [_eval_json(tmp_path, f"evader{k}", "--evader", checkpoint, "--pursuers", "greedy") for k in range(2)]
    assert runs[0]["aggregate"]["episodes"] == 2
    assert _without_timing(runs[0]) == _without_timing(runs[1])
    pursuers = _eval_json(tmp_path, "pursuers", "--pursuers", checkpoint, "--evader", "flee")
    assert pursuers["config"]["pursuers"] == checkpoint and pursuers["aggregate"]["episodes"] == 2

    # the deterministic action is the Gaussian's mean (the first half of the distribution inputs), clipped to [-1, 1]
    import torch

    env = pursuit_env.parallel_env("paper", max_steps=40)
    observations, _ = env.reset(seed=3)
    team = RLlibPursuers(checkpoint, env.unwrapped.team_spec)
    actions = team(observations)
    batch = torch.from_numpy(np.stack([observations[a] for a in env.unwrapped.pursuers]).astype(np.float32))
    with torch.no_grad():
        inputs = load_module(checkpoint, "pursuer").forward_inference({"obs": batch})["action_dist_inputs"].numpy()
    np.testing.assert_array_equal(np.stack(list(actions.values())), np.clip(inputs[:, :3], -1, 1))
    evader = RLlibEvader(checkpoint)
    first = evader(observations[pursuit_env.EVADER])
    assert first.shape == (2,) and np.array_equal(first, RLlibEvader(checkpoint)(observations[pursuit_env.EVADER]))


def test_pursuers_mode_trains_against_a_scripted_evader_and_evaluates(tmp_path, ray_up):
    out = tmp_path / "pursuers"
    report = train_rllib("pursuers", 1, opponent="flee", out=out, eval_episodes=1, overrides={"max_steps": 30}, **TINY_KWARGS)
    assert report["config"]["opponent"] == "flee" and set(report["evaluation"]) == {"pursuers vs flee"}
    assert set(report["iterations"][0]["returns"]) == {"default_policy"}
    evaluated = _eval_json(tmp_path, "joint", "--pursuers", str(out), "--evader", "hide")
    assert evaluated["aggregate"]["episodes"] == 2
    with pytest.raises(ValueError, match="holds no evader policy"):
        pursuit_eval.evaluate("greedy", str(out), episodes=1, max_steps=5)
    with pytest.raises(ValueError, match="pursuer module takes 102 observation values, this scenario gives 160"):
        pursuit_eval.evaluate(str(out), "flee", "urban", episodes=1, max_steps=5)  # trained on paper: 3 x 34 values


def test_evader_mode_trains_against_the_reference_inside_the_env(tmp_path, ray_up):
    out = tmp_path / "evader"
    report = train_rllib("evader", 1, out=out, eval_episodes=0, overrides={"max_steps": 30}, **TINY_KWARGS)
    assert report["config"]["opponent"] == "reference" and report["iterations"][0]["env_steps"] >= 128
    evaluated = _eval_json(tmp_path, "evader_mode", "--evader", str(out), "--pursuers", "reference")
    assert evaluated["aggregate"]["episodes"] == 2


def test_the_seed_fixes_a_run_without_remote_runners(tmp_path, ray_up):
    def weights(seed, name):
        out = tmp_path / name
        train_rllib("selfplay", 1, seed=seed, out=out, eval_episodes=0, overrides={"max_steps": 30}, **TINY_KWARGS)
        return [load_module(out, m).state_dict() for m in ("pursuer", "evader")]

    same = lambda a, b: all(bool((x[k] == y[k]).all()) for x, y in zip(a, b, strict=True) for k in x)  # noqa: E731
    first = weights(5, "a")
    assert same(first, weights(5, "b"))
    assert not same(first, weights(6, "c"))


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"mode": "coop"}, "mode must be one of"),
        ({"mode": "selfplay", "opponent": "flee"}, "takes no opponent"),
        ({"mode": "evader", "opponent": "hide"}, "pursuer policy must be one of"),
        ({"mode": "evader", "action_mode": "waypoint"}, "applies to --mode pursuers only"),
        ({"mode": "selfplay", "minibatch_size": 500}, r"minibatch_size must be an integer in \[1, 128\]"),
        ({"mode": "selfplay", "iterations": 0}, "iterations must be an integer >= 1"),
        ({"mode": "selfplay", "lr": 0.0}, "lr must be"),
        ({"mode": "selfplay", "address": "auto", "num_cpus": 2}, "num_cpus applies to a Ray started here"),
        ({"mode": "selfplay", "resume": True}, "no checkpoint"),
    ],
)
def test_bad_settings_fail_before_any_work(tmp_path, kwargs, message):
    settings = {"train_batch_size": 128, "out": tmp_path / "run", "eval_episodes": 0, **kwargs}
    with pytest.raises(ValueError, match=message):
        train_rllib(**settings)
    assert not (tmp_path / "run").exists()


def test_resume_refuses_a_run_of_another_mode(selfplay):
    with pytest.raises(ValueError, match="--resume: mode is 'evader'"):
        train_rllib("evader", 5, opponent="greedy", out=selfplay, resume=True, eval_episodes=0)


def test_a_directory_that_is_no_checkpoint_and_a_missing_ray_say_what_to_do(tmp_path, monkeypatch, capsys):
    with pytest.raises(ValueError, match="neither an RLlib checkpoint"):
        pursuit_eval.evaluate("greedy", str(tmp_path), episodes=1)
    monkeypatch.setitem(sys.modules, "ray.rllib", None)  # what an install without the rllib extra sees
    with pytest.raises(SystemExit):
        cli.main(["rllib", "--out", str(tmp_path / "run")])
    assert INSTALL_HINT in capsys.readouterr().err
