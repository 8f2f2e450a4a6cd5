"""``pursuit-train rllib``: PPO on Ray RLlib's new API stack (RLModules, env runners, learners).

    pursuit-train rllib --mode selfplay --iterations 50 --num-env-runners 2 --out runs/rllib_selfplay
    pursuit-train rllib --mode evader   --opponent reference --iterations 20 --out runs/rllib_evader
    pursuit-train rllib --mode pursuers --opponent flee --action-mode waypoint --out runs/rllib_pursuers
    pursuit-train rllib --mode selfplay --iterations 100 --resume --out runs/rllib_selfplay   # on to 100 in total
    pursuit-train rllib --mode evader --address auto --num-env-runners 16 --out runs/cluster  # an existing cluster

Modes:

- ``selfplay``: multi-agent PPO on the ParallelEnv through RLlib's ``ParallelPettingZooEnv``: one RLModule
  ``pursuer`` shared by every ``pursuer_i`` (each acts on its own observation, all share the team reward) and one
  RLModule ``evader``; both learn.
- ``evader``: the evader learns on ``train.views.EvaderEnv``; ``--opponent`` (a pursuer policy as ``pursuit-eval``
  takes it: a name such as ``reference``, an SB3 ``.zip`` or an RLlib checkpoint) flies the pursuers inside the
  env.  The reference is a team controller (one joint plan for all pursuers), so it plays from the env side.
- ``pursuers``: one joint module for all pursuers on ``train.views.PursuersEnv`` against ``--opponent`` (an evader:
  scripted name, SB3 ``.zip`` or RLlib checkpoint); ``--action-mode waypoint`` flies its targets with the safe
  inner loop.

Ray starts in this process (``ray.init(num_cpus=...)``) unless ``--address`` joins a running cluster (every node
needs this package installed).  ``--num-env-runners 0`` samples in the driver.  Runner ``r`` (0 for the driver)
seeds its env with ``--seed + r`` at its first reset; later episodes go on from that stream.

``--out`` gets ``checkpoints/iter_NNNNNN`` (RLlib Algorithm checkpoints, every ``--checkpoint-every`` iterations
and at the end; each with ``pursuit_train.json``: the run's settings, read back by ``pursuit-eval``) and
``report.json`` (every iteration's env steps, seconds and mean returns per module, plus an evaluation on held-out
seeds).  ``--resume`` restores the newest checkpoint and trains up to ``--iterations`` in total.
``pursuit-eval --evader DIR`` / ``--pursuers DIR`` take a checkpoint or the run directory (its newest checkpoint).
"""

from __future__ import annotations

import argparse
import json
import math
import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import pursuit_env
from pursuit_env.checks import choice, integer, number
from pursuit_env.team import EVADER

from .evaluate import evaluate, non_negative_int, positive_int
from .policies import check_spec
from .rllib_policy import (
    EVADER_MODULE,
    MODES,
    PURSUER_MODULE,
    SIDECAR,
    SINGLE_MODULE,
    checkpoints,
    require_rllib,
)
from .waypoints import ACTION_MODES

#: the settings a resumed run must share with the run it continues
RESUME_KEYS = ("mode", "scenario", "opponent", "action_mode", "overrides", "hidden")
DEFAULT_OPPONENTS = {"evader": "reference", "pursuers": "flee"}
ENV_NAME = "pursuit_env_rllib"  # registered with Ray Tune's registry, which every node of the cluster reads


# ---------------------------------------------------------------------------------------------- envs (on runners)
def module_for_agent(agent_id: str, *args: Any, **kwargs: Any) -> str:
    """RLlib's ``policy_mapping_fn`` for self-play: every pursuer to the shared ``pursuer`` module."""
    return PURSUER_MODULE if agent_id.startswith("pursuer_") else EVADER_MODULE


def make_env(env_config: Any) -> Any:
    """The env of one env runner (RLlib calls this with its ``EnvContext``; importable on every node)."""
    mode, scenario, overrides = env_config["mode"], env_config["scenario"], dict(env_config["overrides"])
    if mode == "selfplay":
        from ray.rllib.env.wrappers.pettingzoo_env import ParallelPettingZooEnv

        return ParallelPettingZooEnv(pursuit_env.parallel_env(scenario, **overrides))
    from .views import EvaderEnv, PursuersEnv

    if mode == "evader":
        return EvaderEnv(scenario, opponent=env_config["opponent"], **overrides)
    return PursuersEnv(scenario, evader=env_config["opponent"], action_mode=env_config["action_mode"], **overrides)


def ppo_config(run: dict[str, Any], num_env_runners: int) -> Any:
    """The ``PPOConfig`` of a run (``run`` as recorded in ``pursuit_train.json``); registers ``make_env``."""
    from ray.rllib.algorithms.ppo import PPOConfig
    from ray.rllib.core.rl_module.default_model_config import DefaultModelConfig
    from ray.tune.registry import register_env

    register_env(ENV_NAME, make_env)
    env_config = {k: run[k] for k in ("mode", "scenario", "opponent", "action_mode", "overrides")}
    config = (
        PPOConfig()
        .environment(env=ENV_NAME, env_config=env_config)
        .env_runners(num_env_runners=num_env_runners, num_envs_per_env_runner=1)
        .learners(num_learners=0)
        .training(
            lr=run["lr"],
            gamma=run["gamma"],
            lambda_=run["gae_lambda"],
            train_batch_size_per_learner=run["train_batch_size"],
            minibatch_size=run["minibatch_size"],
            num_epochs=run["epochs"],
        )
        .rl_module(model_config=DefaultModelConfig(fcnet_hiddens=list(run["hidden"])))
        .debugging(seed=run["seed"])
    )
    if run["mode"] == "selfplay":
        from ray.rllib.core.rl_module.multi_rl_module import MultiRLModuleSpec
        from ray.rllib.core.rl_module.rl_module import RLModuleSpec

        modules = {PURSUER_MODULE: RLModuleSpec(), EVADER_MODULE: RLModuleSpec()}
        config = config.multi_agent(policies=set(modules), policy_mapping_fn=module_for_agent).rl_module(
            rl_module_spec=MultiRLModuleSpec(rl_module_specs=modules)
        )
    return config


# ---------------------------------------------------------------------------------------------- Ray
@contextmanager
def ray_session(address: str | None = None, num_cpus: int | None = None) -> Iterator[None]:
    """Ray for the block: joins ``address`` if given, else starts Ray in this process with ``num_cpus`` (default:
    every core); a Ray already running in this process is used as it is and left running."""
    import ray

    if ray.is_initialized():
        yield
        return
    if address is not None:
        ray.init(address=address, include_dashboard=False)
    else:
        ray.init(num_cpus=num_cpus or os.cpu_count() or 1, include_dashboard=False)
    try:
        yield
    finally:
        ray.shutdown()


# ---------------------------------------------------------------------------------------------- training
def train_rllib(
    mode: str,
    iterations: int = 10,
    scenario: str = "paper",
    opponent: str | None = None,
    seed: int = 0,
    num_env_runners: int = 0,
    out: str | Path = "runs/rllib",
    resume: bool = False,
    address: str | None = None,
    num_cpus: int | None = None,
    action_mode: str = "direct",
    train_batch_size: int = 4000,
    minibatch_size: int = 128,
    epochs: int = 10,
    lr: float = 3e-4,
    hidden: tuple[int, ...] = (64, 64),
    checkpoint_every: int = 10,
    eval_episodes: int = 5,
    eval_seed: int = 10_000,
    overrides: dict[str, Any] | None = None,
    progress: bool = True,
) -> dict[str, Any]:
    """Train with RLlib PPO up to ``iterations`` in total; returns the report written to ``out/report.json``."""
    run = run_config(
        mode, scenario, opponent, seed, action_mode, train_batch_size, minibatch_size, epochs, lr, hidden, overrides
    )
    for name, value, low in (
        ("iterations", iterations, 1),
        ("num_env_runners", num_env_runners, 0),
        ("checkpoint_every", checkpoint_every, 1),
        ("eval_episodes", eval_episodes, 0),
        ("eval_seed", eval_seed, 0),
    ):
        integer(name, value, low=low)
    if address is not None and num_cpus is not None:
        raise ValueError("num_cpus applies to a Ray started here; with address the cluster's nodes set their own")
    if num_cpus is not None:
        integer("num_cpus", num_cpus, low=1)
    require_rllib()
    out = Path(out)
    start_from = _resume_point(out, run) if resume else None
    out.mkdir(parents=True, exist_ok=True)
    import torch

    torch.set_num_threads(1)  # small networks: one thread each for the learner and every runner
    rows = _previous_rows(out, start_from) if start_from is not None else []
    with ray_session(address, num_cpus):
        algo = ppo_config(run, num_env_runners).build_algo()
        try:
            if start_from is not None:
                algo.restore_from_path(str(start_from.resolve()))
            new_rows, last = _iterate(algo, run, out, iterations, checkpoint_every, progress)
        finally:
            algo.stop()
    rows += new_rows
    steps, seconds = sum(r["env_steps"] for r in new_rows), sum(r["seconds"] for r in new_rows)
    report: dict[str, Any] = {
        "config": run,
        "num_env_runners": num_env_runners,
        "resumed_from": None if start_from is None else str(start_from),
        "checkpoint": str(last),
        "iterations": rows,
        "env_steps_per_second": steps / seconds if seconds > 0 and steps else None,
    }
    if eval_episodes:
        report["evaluation"] = evaluate_checkpoint(last, run, eval_episodes, eval_seed)
    (out / "report.json").write_text(json.dumps(report, indent=2))
    return report


def run_config(
    mode: str,
    scenario: str,
    opponent: str | None,
    seed: int,
    action_mode: str,
    train_batch_size: int,
    minibatch_size: int,
    epochs: int,
    lr: float,
    hidden: tuple[int, ...],
    overrides: dict[str, Any] | None,
) -> dict[str, Any]:
    """The checked settings of a run, as ``pursuit_train.json`` records them."""
    choice("mode", mode, MODES)
    choice("action_mode", action_mode, ACTION_MODES)
    if mode == "selfplay" and opponent is not None:
        raise ValueError("opponent: --mode selfplay trains both sides, it takes no opponent")
    if mode != "pursuers" and action_mode != "direct":
        raise ValueError(f"action_mode {action_mode!r} applies to --mode pursuers only")
    integer("seed", seed, low=0)
    integer("train_batch_size", train_batch_size, low=2)
    integer("minibatch_size", minibatch_size, low=1, high=train_batch_size)
    integer("epochs", epochs, low=1)
    number("lr", lr, low=0.0, low_open=True)
    if not hidden:
        raise ValueError("hidden must name at least one layer size")
    for size in hidden:
        integer("hidden layer size", size, low=1)
    overrides = dict(overrides or {})
    spec = pursuit_env.load_scenario(scenario, **overrides)
    if mode != "selfplay":
        opponent = opponent or DEFAULT_OPPONENTS[mode]
        check_spec("pursuers" if mode == "evader" else "evader", opponent)
        opponent = _portable(opponent)
    game = pursuit_env.parallel_env(spec)
    return {
        "mode": mode,
        "scenario": _portable(scenario),
        "opponent": opponent,
        "seed": seed,
        "action_mode": action_mode,
        "overrides": overrides,
        "train_batch_size": train_batch_size,
        "minibatch_size": minibatch_size,
        "epochs": epochs,
        "lr": lr,
        "gamma": 0.99,
        "gae_lambda": 0.95,
        "hidden": [int(h) for h in hidden],
        "pursuer_observation_size": int(game.observation_space(game.pursuers[0]).shape[0]),
        "evader_observation_size": int(game.observation_space(EVADER).shape[0]),
    }


def _portable(spec: str) -> str:
    """An existing file or directory as an absolute path (runners elsewhere must find it); names unchanged."""
    return str(Path(spec).resolve()) if Path(spec).exists() else spec


def _resume_point(out: Path, run: dict[str, Any]) -> Path:
    """The newest checkpoint of ``out``, if its recorded run matches ``run`` on ``RESUME_KEYS``."""
    found = checkpoints(out)
    if not found:
        raise ValueError(f"--resume: no checkpoint (checkpoints/iter_*) in {str(out)!r}")
    recorded = json.loads((found[-1] / SIDECAR).read_text())
    for key in RESUME_KEYS:
        if recorded.get(key) != run[key]:
            raise ValueError(f"--resume: {key} is {run[key]!r}, but {str(found[-1])!r} was trained with {recorded.get(key)!r}")
    return found[-1]


def _previous_rows(out: Path, checkpoint: Path) -> list[dict[str, Any]]:
    """The iteration records of ``out/report.json`` up to ``checkpoint``'s iteration (a run stopped after its last
    checkpoint goes on from there)."""
    report = out / "report.json"
    rows = json.loads(report.read_text()).get("iterations", []) if report.is_file() else []
    reached = json.loads((checkpoint / SIDECAR).read_text())["iteration"]
    return [row for row in rows if row["iteration"] <= reached]


def _iterate(algo: Any, run: dict[str, Any], out: Path, iterations: int, every: int, progress: bool):
    """Train until ``algo.iteration`` reaches ``iterations``; returns ``(rows, newest checkpoint)``."""
    rows = []
    last = checkpoints(out)[-1] if algo.iteration >= iterations and checkpoints(out) else None
    while algo.iteration < iterations:
        result = algo.train()
        row = _row(result)
        rows.append(row)
        if progress:
            returns = ", ".join(f"{k} {v:.2f}" for k, v in row["returns"].items() if v is not None)
            print(
                f"iteration {row['iteration']}: {row['env_steps']} env steps in {row['seconds']:.1f} s"
                + (f"; mean return {returns}" if returns else "")
            )
        if algo.iteration % every == 0 or algo.iteration >= iterations:
            last = save_checkpoint(algo, run, out)
    return rows, last


def _row(result: dict[str, Any]) -> dict[str, Any]:
    """One iteration's record from ``Algorithm.train()``'s result."""
    runners = result.get("env_runners", {})
    returns = runners.get("module_episode_returns_mean") or {}
    if not returns and "episode_return_mean" in runners:  # a single-agent run: its one module
        returns = {SINGLE_MODULE: runners["episode_return_mean"]}
    return {
        "iteration": int(result["training_iteration"]),
        "env_steps": int(runners.get("num_env_steps_sampled", 0)),
        "env_steps_lifetime": int(result.get("num_env_steps_sampled_lifetime", 0)),
        "seconds": float(result["time_this_iter_s"]),
        "episodes": int(runners.get("num_episodes", 0)),
        "returns": {k: (None if v is None or math.isnan(v) else float(v)) for k, v in returns.items()},
    }


def save_checkpoint(algo: Any, run: dict[str, Any], out: Path) -> Path:
    """``out/checkpoints/iter_NNNNNN``: the Algorithm checkpoint and ``pursuit_train.json`` beside it."""
    import ray

    path = out / "checkpoints" / f"iter_{algo.iteration:06d}"
    algo.save_to_path(str(path.resolve()))
    recorded = {**run, "iteration": algo.iteration, "ray_version": ray.__version__}
    (path / SIDECAR).write_text(json.dumps(recorded, indent=2))
    return path


def evaluate_checkpoint(checkpoint: Path, run: dict[str, Any], episodes: int, seed: int) -> dict[str, Any]:
    """The trained side(s) on held-out seeds through ``pursuit-eval``'s ``evaluate``: a self-play evader against
    the reference, its pursuers against ``flee`` and the two against each other; a one-side run against its
    training opponent."""
    path = str(checkpoint)
    pairs = {
        "selfplay": {"evader vs reference": ("reference", path), "pursuers vs flee": (path, "flee"), "selfplay": (path, path)},
        "evader": {f"evader vs {run['opponent']}": (run["opponent"], path)},
        "pursuers": {f"pursuers vs {run['opponent']}": (path, run["opponent"])},
    }[run["mode"]]
    overrides = run["overrides"]
    rows = {}
    for label, (pursuers, evader) in pairs.items():
        report, _ = evaluate(
            pursuers, evader, run["scenario"], overrides.get("uncertainty"), seed, episodes, overrides.get("max_steps")
        )
        rows[label] = {**report["aggregate"], "goals": report["config"]["goals"]}
    return rows


# ---------------------------------------------------------------------------------------------- command line
def _hidden(text: str) -> tuple[int, ...]:
    try:
        sizes = tuple(int(part) for part in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be comma-separated layer sizes such as 64,64, got {text!r}") from None
    if not sizes or min(sizes) < 1:
        raise argparse.ArgumentTypeError(f"layer sizes must be integers >= 1, got {text!r}")
    return sizes


def add_parser(sub: Any) -> argparse.ArgumentParser:
    """The ``rllib`` subcommand of ``pursuit-train`` (its own options: the SB3 ones, such as ``--algo``, do not apply)."""
    p = sub.add_parser(
        "rllib",
        help="train with Ray RLlib PPO (self-play or one side)",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--mode", choices=MODES, default="selfplay")
    p.add_argument("--out", type=Path, required=True, help="checkpoints and report.json go here")
    p.add_argument("--scenario", default="paper")
    p.add_argument("--seed", type=non_negative_int, default=0)
    p.add_argument("--max-steps", type=positive_int, default=None, help="override the scenario's episode length")
    p.add_argument("--uncertainty", default=None, help="override the scenario's model draw")
    p.add_argument("--eval-episodes", type=non_negative_int, default=5, help="held-out episodes after training")
    p.add_argument("--eval-seed", type=non_negative_int, default=10_000)
    p.add_argument("--no-progress", action="store_true")
    p.add_argument("--opponent", default=None, help="evader mode: a pursuer policy; pursuers mode: an evader")
    p.add_argument("--iterations", type=positive_int, default=10, help="training iterations in total")
    p.add_argument("--num-env-runners", type=non_negative_int, default=0, help="0: sample in the driver")
    p.add_argument("--address", default=None, help="join this Ray cluster (e.g. auto or HOST:6379)")
    p.add_argument("--num-cpus", type=positive_int, default=None, help="CPUs of the Ray started here (default: all)")
    p.add_argument("--resume", action="store_true", help="continue from the newest checkpoint in --out")
    p.add_argument("--action-mode", choices=ACTION_MODES, default="direct", help="pursuers mode only")
    p.add_argument("--train-batch-size", type=positive_int, default=4000, help="env steps per iteration")
    p.add_argument("--minibatch-size", type=positive_int, default=128)
    p.add_argument("--epochs", type=positive_int, default=10, help="passes over each iteration's batch")
    p.add_argument("--lr", type=float, default=3e-4)
    p.add_argument("--hidden", type=_hidden, default=(64, 64), help="hidden layer sizes, e.g. 64,64")
    p.add_argument("--checkpoint-every", type=positive_int, default=10, help="iterations between checkpoints")
    return p


def run_cli(args: argparse.Namespace, overrides: dict[str, Any]) -> dict[str, Any]:
    """``pursuit-train rllib``: train from parsed arguments and print the outcome."""
    report = train_rllib(
        args.mode,
        args.iterations,
        args.scenario,
        args.opponent,
        args.seed,
        args.num_env_runners,
        args.out,
        args.resume,
        args.address,
        args.num_cpus,
        args.action_mode,
        args.train_batch_size,
        args.minibatch_size,
        args.epochs,
        args.lr,
        args.hidden,
        args.checkpoint_every,
        args.eval_episodes,
        args.eval_seed,
        overrides,
        not args.no_progress,
    )
    rate = report["env_steps_per_second"]
    reached = report["iterations"][-1]["iteration"] if report["iterations"] else args.iterations
    print(f"iteration {reached}" + (f" ({rate:.0f} env steps/s)" if rate else "") + f"; checkpoint {report['checkpoint']}")
    for label, a in report.get("evaluation", {}).items():
        escapes = f"{a['escape_rate']:.2f}" if a["goals"] else "n/a (no goals)"
        print(f"{label}: capture rate {a['capture_rate']:.2f}, escape rate {escapes}")
    return report
