"""Curriculum training of one side with a held-out learning curve.

``learn_stages(side, stages, out, ...)`` trains one PPO model through a list of ``Stage`` s, each against its own
opponent for its own number of steps (a weaker or cheaper opponent first, then the one that matters), the model
carried from stage to stage.  Every ``every`` steps the model plays ``probe_seeds`` (validation seeds, disjoint from
the test seeds) against ``probe_opponent`` on the batched core (``train.batch_eval``), which gives the learning curve:
the escape rate against training steps.  Each probed model is saved, the end of every stage among them; the best probe
of each stage (highest escape rate for the evader, lowest for the pursuers) is copied to ``out/best_K.zip``: early
stopping on the validation seeds.

The evader learns on one ``EvaderVecEnv`` (the reference and its variants step every world's team in one call), the
pursuers with parameter sharing on a ``SharedPursuersVecEnv``; step counts are SB3's (one per slot: pursuer-steps for
the pursuers).  ``GoalShaping`` adds potential-based shaping toward the nearest goal to the evader's reward, which
leaves the optimal policies unchanged (potential-based shaping) and speeds up finding the exits.
"""

from __future__ import annotations

import dataclasses
import json
import shutil
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper, VecMonitor

from pursuit_env.checks import choice, integer, number
from pursuit_env.observations import evader_layout
from pursuit_env.scenarios import load_scenario

from .batch_eval import run_episodes, summarize
from .policies import check_spec, with_high_level
from .residual import RESIDUAL_BASES, ResidualActions
from .switch import SWITCHES, SwitchActions, start_at_run
from .views import EvaderVecEnv, SharedPursuersVecEnv
from .waypoints import pursuer_action_size

SIDES = ("evader", "pursuers")
#: the evader's high levels (``train.high_level``): the training wrapper of each kind a sidecar names
HIGH_LEVELS = {"residual": ResidualActions, "switch": SwitchActions}


@dataclasses.dataclass(frozen=True)
class Stage:
    """One stage of a curriculum: ``timesteps`` SB3 steps against ``opponent`` (a pursuer policy when the evader
    learns, an evader when the pursuers learn; a name or a saved model), with ``overrides`` of the scenario's fields
    on top of the run's.  With ``critic_only`` the policy is frozen and only the value function learns: a warm-up
    that fits the critic to the policy training starts from (a clone, a residual's base) before PPO's first updates
    move the policy on a random critic's advantages."""

    opponent: str
    timesteps: int
    overrides: dict[str, Any] = dataclasses.field(default_factory=dict)
    critic_only: bool = False


@dataclasses.dataclass
class Probe:
    """One point of the learning curve."""

    timesteps: int
    stage: int  # -1: the model before training
    escape_rate: float
    capture_rate: float
    seconds: float  # wall time of training so far (probes excluded)
    path: str  # the model as it was probed


class GoalShaping(VecEnvWrapper):
    """Adds ``weight * (gamma * phi(s') - phi(s)) - step_cost`` to an ``EvaderVecEnv``'s rewards, ``phi = -distance
    to the nearest goal`` read from the evader's observation (``goal_distances``); ``phi`` of a terminal state is 0,
    of a truncated one its value (the episode could have gone on).  The potential term leaves the optimal policy
    unchanged; ``step_cost`` makes time count, as in a reach-avoid game: holding out until truncation is then worse
    than a run that is likely to succeed.

    :param venv: the evader's VecEnv (under a ``VecMonitor``, which then logs the unshaped returns).
    :param scenario: its scenario, a name or ``Scenario`` (for the observation layout).
    :param weight: reward per metre of approach (>= 0).
    :param gamma: the learner's discount.
    :param step_cost: reward taken every step (>= 0).
    """

    def __init__(self, venv: VecEnv, scenario: Any, weight: float, gamma: float, step_cost: float = 0.0) -> None:
        super().__init__(venv)
        self.weight = number("weight", weight, low=0.0)
        self.gamma = number("gamma", gamma, low=0.0, high=1.0)
        self.step_cost = number("step_cost", step_cost, low=0.0)
        slices = evader_layout(load_scenario(scenario)).slices
        if "goal_distances" not in slices:
            raise ValueError("GoalShaping needs a scenario with goals (evader_goals)")
        self._goals = slices["goal_distances"]
        self._potential = np.zeros(venv.num_envs)

    def potential(self, observations: np.ndarray) -> np.ndarray:
        return -np.asarray(observations, dtype=float)[..., self._goals].min(axis=-1)

    def reset(self) -> np.ndarray:
        observations = self.venv.reset()
        self._potential = self.potential(observations)
        return observations

    def step_wait(self):
        observations, rewards, dones, infos = self.venv.step_wait()
        following = self.potential(observations)  # after an auto-reset: the next episode's first state
        arrived = following.copy()
        for k in np.flatnonzero(dones):
            truncated = infos[k].get("TimeLimit.truncated", False)
            arrived[k] = self.potential(infos[k]["terminal_observation"]) if truncated else 0.0
        shaped = rewards + self.weight * (self.gamma * arrived - self._potential) - self.step_cost
        self._potential = following
        return observations, shaped.astype(np.float32), dones, infos


class _Probes(BaseCallback):
    """Every ``every`` steps: save the model and measure it (``measure(model) -> summary``)."""

    def __init__(self, every: int, measure: Any, out: Path, stage: int, probes: list[Probe], clock: list[float], log: Any):
        super().__init__()
        self.every, self.measure, self.out, self.stage, self.probes, self.clock = every, measure, out, stage, probes, clock
        self.log = log
        self.next_at = every  # from the model's step count when training starts

    def _on_training_start(self) -> None:
        self.next_at = self.model.num_timesteps + self.every  # a model loaded to go on has trained before

    def _on_step(self) -> bool:
        if self.num_timesteps >= self.next_at:
            self.probe()
            self.next_at = self.num_timesteps + self.every
        return True

    def probe(self) -> None:
        """Save and measure the model as it is now (also before training, when the callback's own step count is
        not yet the model's)."""
        trained = self.clock[0] + time.perf_counter() - self.clock[1]
        steps = self.model.num_timesteps
        path = self.out / "probes" / f"model_{steps}.zip"
        self.model.save(path)
        summary = self.measure(self.model)
        probe = Probe(steps, self.stage, summary["escape_rate"], summary["capture_rate"], trained, str(path))
        self.probes.append(probe)
        if self.log is not None:
            self.log(
                f"{steps} steps (stage {self.stage}), {trained:.0f} s: escape rate "
                f"{probe.escape_rate:.3f}, capture rate {probe.capture_rate:.3f}"
            )
        self.clock[:] = [trained, time.perf_counter()]


def learn_stages(
    side: str,
    stages: Sequence[Stage],
    out: str | Path,
    scenario: str = "paper_escape",
    probe_opponent: str = "reference",
    probe_seeds: Sequence[int] = range(20_000, 20_032),
    every: int = 50_000,
    n_envs: int = 16,
    seed: int = 0,
    overrides: dict[str, Any] | None = None,
    shaping: float = 0.0,
    step_cost: float = 0.0,
    action_mode: str = "waypoint",
    ppo: dict[str, Any] | None = None,
    start_from: str | Path | None = None,
    log: Any = None,
    residual: str | None = None,
    switch: str | None = None,
) -> dict[str, Any]:
    """Train ``side`` through ``stages``; returns ``{"untrained", "model", "best", "probes", "seconds"}``: the paths of
    the untrained and the final model, ``best[k]`` the best probe of stage ``k`` (a ``Probe``, its model copied to
    ``out/best_K.zip``), the curve, and the seconds of training (probes excluded).

    :param side: ``"evader"`` or ``"pursuers"``.
    :param stages: at least one ``Stage``.
    :param out: folder for the models (``untrained.zip``, ``model.zip``, ``best.zip``, ``probes/``, each with the
        ``.json`` that ``train.policies`` reads: the action mode).
    :param probe_opponent: the opponent of the probes (a pursuer policy or an evader, as for the stages).
    :param probe_seeds: the probes' validation seeds.
    :param every: steps between probes (>= 1); the untrained model and the end of every stage are probed too.
    :param n_envs: worlds of the training VecEnv (>= 1).
    :param seed: stage ``k`` seeds its worlds ``seed + 1000 k + w``; the model's seed is ``seed``.
    :param overrides: ``Scenario`` fields of every stage's training env (e.g. rewards); the probes play the scenario
        as it is, with ``max_steps`` only from these.
    :param shaping: the evader's ``GoalShaping`` weight (0 with no ``step_cost``: no shaping).
    :param step_cost: the evader's ``GoalShaping`` cost per step.
    :param action_mode: the pursuers' ``"direct"`` or ``"waypoint"`` actions.
    :param ppo: keyword arguments of ``stable_baselines3.PPO`` (``device="cpu"`` and the seed are set here).
    :param start_from: a saved PPO model to go on training (its hyper-parameters; ``ppo`` is then ignored), or None.
    :param log: called with a line of text after every probe (e.g. ``print``), or None.
    :param residual: the evader learns a correction to this memoryless scripted evader's action
        (``train.residual``; one of ``RESIDUAL_BASES``), or None: the action itself.
    :param switch: the evader's action is a switch between this pair of skills (``train.switch``; one of
        ``SWITCHES``), or None; at most one of ``residual`` and ``switch``.
    """
    import torch

    high = _check(side, stages, probe_opponent, every, action_mode, residual, switch)
    torch.set_num_threads(1)  # as pursuit-train: the simulation, not the small network, is the work
    out = Path(out)
    (out / "probes").mkdir(parents=True, exist_ok=True)
    overrides = dict(overrides or {})
    sidecar = json.dumps({"side": side, "algo": "ppo", "action_mode": action_mode, "scenario": scenario} | high)
    probe_overrides = {k: v for k, v in overrides.items() if k == "max_steps"}

    def measure(model: Any) -> dict[str, Any]:
        played = with_high_level(model, {"scenario": scenario, **high})
        pair = (probe_opponent, played) if side == "evader" else ((model, action_mode), probe_opponent)
        return summarize(run_episodes(*pair, scenario, probe_seeds, len(probe_seeds), **probe_overrides))

    probes: list[Probe] = []
    clock = [0.0, 0.0]
    model = PPO.load(start_from, device="cpu") if start_from is not None else None
    gamma = model.gamma if model is not None else (ppo or {}).get("gamma", 0.99)
    for k, stage in enumerate(stages):
        shape = (shaping, gamma, step_cost)
        fields = {**overrides, **stage.overrides}
        venv = _venv(side, scenario, stage, n_envs, seed + 1000 * k, fields, shape, action_mode, high)
        callback = _Probes(every, measure, out, k, probes, clock, log)
        if k == 0:
            if model is None:
                model = PPO("MlpPolicy", venv, seed=seed, device="cpu", verbose=0, **(ppo or {}))
                if "switch" in high:
                    start_at_run(model)
            else:
                model.set_env(venv)
            _save(model, out / "untrained.zip", sidecar)
            callback.init_callback(model)
            clock[:] = [0.0, time.perf_counter()]
            callback.stage = -1  # the model before this run's training
            callback.probe()
            callback.stage = k
        else:
            model.set_env(venv)
        _freeze_policy(model, stage.critic_only)
        model.learn(stage.timesteps, callback=callback, reset_num_timesteps=False)
        if probes[-1].timesteps != model.num_timesteps:
            callback.probe()
        venv.close()
    _save(model, out / "model.zip", sidecar)
    for probe in probes:
        Path(probe.path).with_suffix(".json").write_text(sidecar)
    return {
        "untrained": str(out / "untrained.zip"),
        "model": str(out / "model.zip"),
        "best": [_best(probes, k, side, out, sidecar) for k in range(len(stages))],
        "probes": probes,
        "seconds": clock[0] + time.perf_counter() - clock[1],
    }


def _freeze_policy(model: Any, frozen: bool) -> None:
    """Freeze (or free) the policy's own parameters (its network, mean layer and log std; SB3's PPO keeps the critic's
    apart): with no gradient, Adam leaves them as they are."""
    policy = model.policy
    parts = [policy.mlp_extractor.policy_net, policy.action_net]
    for parameter in [p for part in parts for p in part.parameters()] + [policy.log_std]:
        parameter.requires_grad_(not frozen)


def _check(
    side: str, stages: Sequence[Stage], probe_opponent: str, every: int, action_mode: str, residual: str | None,
    switch: str | None,
) -> dict[str, str]:  # fmt: skip
    """ValueError naming the first bad argument of ``learn_stages``; returns the evader's high level for the sidecar
    (``{"residual": base}``, ``{"switch": pair}`` or ``{}``)."""
    choice("side", side, SIDES)
    high = {}
    for name, value, allowed in (("residual", residual, RESIDUAL_BASES), ("switch", switch, SWITCHES)):
        if value is None:
            continue
        high[name] = choice(name, value, allowed)
        if side != "evader":
            raise ValueError(f"{name} is for the evader's side, got side={side!r}")
    if len(high) > 1:
        raise ValueError(f"at most one of residual and switch, got residual={residual!r} and switch={switch!r}")
    if not stages:
        raise ValueError("stages must hold at least one Stage")
    opponents = "pursuers" if side == "evader" else "evader"
    for k, stage in enumerate(stages):
        integer(f"stages[{k}].timesteps", stage.timesteps, low=1)
        check_spec(opponents, stage.opponent)
    check_spec(opponents, probe_opponent)
    integer("every", every, low=1)
    pursuer_action_size(action_mode)
    return high


def _best(probes: list[Probe], k: int, side: str, out: Path, sidecar: str) -> Probe:
    """Stage ``k``'s best probe (the highest escape rate for the evader, the lowest for the pursuers; ties: the later
    one), its model copied to ``out/best_K.zip``."""
    sign = 1 if side == "evader" else -1
    chosen = max((p for p in probes if p.stage == k), key=lambda p: (sign * p.escape_rate, p.timesteps))
    shutil.copyfile(chosen.path, out / f"best_{k}.zip")
    (out / f"best_{k}.json").write_text(sidecar)
    return dataclasses.replace(chosen, path=str(out / f"best_{k}.zip"))


def _venv(
    side: str, scenario: str, stage: Stage, n_envs: int, seed: int, overrides: dict, shape: tuple, mode: str,
    high: dict[str, str] | None = None,
) -> VecEnv:  # fmt: skip
    """The stage's training VecEnv; ``shape``: the evader's ``(weight, gamma, step_cost)`` of ``GoalShaping``;
    ``high``: the evader's high level, ``{"residual": base}`` or ``{"switch": pair}`` (its wrapper sits on the evader
    env, whose observations it reads)."""
    if side == "evader":
        venv: VecEnv = EvaderVecEnv(scenario, n_envs=n_envs, opponent=stage.opponent, **overrides)
        world = load_scenario(scenario, **overrides)
        for kind, name in (high or {}).items():
            venv = HIGH_LEVELS[kind](venv, name, world)
        venv = VecMonitor(venv)
        if shape[0] or shape[2]:
            venv = GoalShaping(venv, world, *shape)
    else:
        venv = VecMonitor(SharedPursuersVecEnv(scenario, n_envs=n_envs, evader=stage.opponent, action_mode=mode, **overrides))
    venv.seed(seed)
    return venv


def _save(model: Any, path: Path, sidecar: str) -> None:
    model.save(path)
    path.with_suffix(".json").write_text(sidecar)
