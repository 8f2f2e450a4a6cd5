"""Single-side views of the pursuit world for Stable-Baselines3.

Gymnasium envs (registered as ``PursuitEvader-v0`` and ``PursuitPursuers-v0``; ``gymnasium.make(id, **kwargs)``):

- ``EvaderEnv``: the evader learns; the pursuers are driven by ``opponent`` (a pursuer policy name such as
  ``"reference"`` or ``"greedy"``, or a saved model).  Reward: the evader's (the negative of the team reward).
- ``PursuersEnv``: one joint agent for all pursuers (observations concatenated in agent order, actions likewise);
  the evader is driven by ``evader`` (a scripted name or a saved model).  Reward: the team reward; ``info["cost"]``
  the number of pursuers inside a zone.

``gymnasium.make_vec(id, num_envs=N)`` of either id builds the batched form (``vector_entry_point``:
``evader_vector_env`` / ``pursuers_vector_env``, a ``GymnasiumVectorEnv`` over ``EvaderVecEnv`` /
``JointPursuersVecEnv``: the same single-env spaces and numbers, one simulation for all N worlds).

SB3 vectorized envs over the batched simulation core (``pursuit_env.simulator.Simulation`` with ``n_envs``
worlds; no second copy of the physics), with per-world auto-reset as SB3 expects (``terminal_observation`` in the
info of the slot that finished):

- ``SharedPursuersVecEnv``: parameter sharing, one slot per pursuer per world (``n_envs * n_pursuers`` slots), so
  PPO trains one network for every pursuer.  Slot ``w * n + i`` is pursuer ``i`` of world ``w``.
- ``EvaderVecEnv``: one slot per world, an opponent controller per world.
- ``JointPursuersVecEnv``: one slot per world holding ``PursuersEnv``'s joint agent.

``GymnasiumVectorEnv(venv)`` exposes either of them as a ``gymnasium.vector.VectorEnv`` (the same worlds and
numbers; Gymnasium's ``SAME_STEP`` auto-reset), for libraries that speak Gymnasium's vector API rather than SB3's.

The pursuer views accept ``action_mode``: ``"direct"`` (the env's ``[dU, roll, pitch]`` actions) or ``"waypoint"``
(a target point per pursuer, flown by the reference's safe inner loop: ``train.waypoints``).  Opponents are built
from the team's ``TeamSpec`` and fed observations only, as in evaluation.

Seeding: ``env.reset(seed=s)`` as Gymnasium; ``VecEnv.seed(s)`` gives world ``w`` the seed ``s + w`` at the next
reset, after which worlds continue their own streams through auto-resets; world ``w`` is then bit-identical to
``parallel_env(...).reset(seed=s + w)`` followed by ``reset()`` calls (tested).
"""

from __future__ import annotations

from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space
from stable_baselines3.common.vec_env import VecEnv

from baselines import BATCHED_POLICIES, make_pursuer_policy
from pursuit_env.actions import check_action, check_batch
from pursuit_env.checks import integer
from pursuit_env.environment import PursuitEvasionEnv
from pursuit_env.observations import evader_layout
from pursuit_env.scenarios import load_scenario
from pursuit_env.simulator import Simulation
from pursuit_env.team import EVADER, TeamSpec

from .policies import make_evader, make_pursuers
from .waypoints import WaypointActions, pursuer_action_size


def _pursuer_action_space(action_mode: str, count: int = 1) -> spaces.Box:
    size = pursuer_action_size(action_mode)
    return spaces.Box(-1.0, 1.0, (size * count,) if count > 1 else (size,), np.float32)


# ---------------------------------------------------------------------------------------------- gymnasium envs
class EvaderEnv(gym.Env):
    """The evader's side of the game as a Gymnasium env (see the module docstring).

    :param scenario: a scenario name, TOML path or ``Scenario``.
    :param opponent: pursuer policy name (``baselines.PURSUER_POLICIES``) or saved SB3 model (.zip).
    :param render_mode: ``None``, ``"rgb_array"`` or ``"human"`` (the env's live window, drawn every step).
    :param scenario_overrides: ``Scenario`` fields to override.
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 10}  # noqa: RUF012 - Gymnasium's convention

    def __init__(
        self, scenario: Any = "paper", opponent: Any = "reference", render_mode: str | None = None, **scenario_overrides: Any
    ) -> None:
        self.game = PursuitEvasionEnv(scenario, render_mode=render_mode, **scenario_overrides)
        self.team_spec = self.game.team_spec
        self.render_mode = render_mode
        self.opponent = make_pursuers(opponent, self.team_spec)
        self.observation_space = self.game.observation_space(EVADER)
        self.action_space = self.game.action_space(EVADER)
        self._observations: dict[str, np.ndarray] = {}

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        self._observations, infos = self.game.reset(seed=seed, options=options)
        self.opponent.reset()
        return self._observations[EVADER], infos[EVADER]

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        pursuers = self.opponent({a: self._observations[a] for a in self.game.pursuers})
        self._observations, rewards, terms, truncs, infos = self.game.step({**pursuers, EVADER: action})
        return self._observations[EVADER], float(rewards[EVADER]), bool(terms[EVADER]), bool(truncs[EVADER]), infos[EVADER]

    def render(self) -> np.ndarray | None:
        return self.game.render()

    def close(self) -> None:
        self.game.close()


class PursuersEnv(gym.Env):
    """All pursuers as one joint Gymnasium agent (see the module docstring).

    :param scenario: a scenario name, TOML path or ``Scenario``.
    :param evader: scripted evader name or saved SB3 model (.zip).
    :param action_mode: ``"direct"`` or ``"waypoint"``.
    :param render_mode: ``None``, ``"rgb_array"`` or ``"human"`` (the env's live window, drawn every step).
    :param scenario_overrides: ``Scenario`` fields to override.
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 10}  # noqa: RUF012

    def __init__(
        self,
        scenario: Any = "paper",
        evader: Any = "flee",
        action_mode: str = "direct",
        render_mode: str | None = None,
        **scenario_overrides: Any,
    ) -> None:
        self._per_agent = pursuer_action_size(action_mode)
        evader_policy = make_evader(evader)
        self.game = PursuitEvasionEnv(scenario, render_mode=render_mode, evader_policy=evader_policy, **scenario_overrides)
        self.team_spec = self.game.team_spec
        self.render_mode = render_mode
        self.action_mode = action_mode
        self.names = self.game.pursuers
        n = len(self.names)
        single = self.game.observation_space(self.names[0])
        self.observation_space = spaces.Box(np.tile(single.low, n), np.tile(single.high, n), dtype=np.float32)
        self.action_space = _pursuer_action_space(action_mode, n)
        self.waypoints = WaypointActions(self.game.team_spec) if action_mode == "waypoint" else None
        self._observations: dict[str, np.ndarray] = {}

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        self._observations, infos = self.game.reset(seed=seed, options=options)
        if self.waypoints is not None:
            self.waypoints.reset()
        return self._joint(self._observations), infos[self.names[0]]

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        n = len(self.names)
        joint = check_action("pursuers", action, n * self._per_agent).reshape(n, self._per_agent)
        if self.waypoints is not None:
            joint = self.waypoints(np.stack([self._observations[a] for a in self.names]), joint)
        self._observations, rewards, terms, truncs, infos = self.game.step({a: joint[i] for i, a in enumerate(self.names)})
        first = self.names[0]
        info = {**infos[first], "cost": float(sum(infos[a]["cost"] for a in self.names))}
        return self._joint(self._observations), float(rewards[first]), bool(terms[first]), bool(truncs[first]), info

    def _joint(self, observations: dict[str, np.ndarray]) -> np.ndarray:
        return np.concatenate([observations[a] for a in self.names]).astype(np.float32)

    def render(self) -> np.ndarray | None:
        return self.game.render()

    def close(self) -> None:
        self.game.close()


# ---------------------------------------------------------------------------------------------- SB3 VecEnvs
class _BatchedVecEnv(VecEnv):
    """What both batched VecEnvs share: ``n_envs`` worlds of one ``Simulation``, seeds, per-world auto-reset with
    ``terminal_observation`` / ``TimeLimit.truncated`` / ``episode`` infos.  Subclasses say how slots map to worlds
    (``slots_per_world``), what a slot observes, and how slot actions become world actions."""

    slots_per_world = 1

    def __init__(self, spec: TeamSpec, n_envs: int, evader: Any, observation_space: Any, action_space: Any) -> None:
        self.n_worlds = integer("n_envs", n_envs, low=1)
        self.render_mode = None
        policies = [make_evader(evader) for _ in range(n_envs)] if evader is not None else None
        self.sim = Simulation(spec.scenario, n_worlds=n_envs, evader_policies=policies)
        self.episode_return = np.zeros(n_envs)
        self.episode_length = np.zeros(n_envs, dtype=int)
        self._actions: np.ndarray | None = None
        super().__init__(n_envs * self.slots_per_world, observation_space, action_space)

    # -- to implement
    def _observe(self) -> np.ndarray:
        raise NotImplementedError

    def _world_actions(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        """``(pursuer_actions (W, n, 3), evader_actions (W, 2) or None)`` from the slots' actions."""
        raise NotImplementedError

    def _slot_rewards(self, team_reward: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def _reset_controllers(self, worlds: np.ndarray) -> None:
        """Reset per-world controller state (opponents, waypoint trackers) of ``worlds``."""

    # -- VecEnv API
    def seed(self, seed: int | None = None) -> list[int | None]:
        """World ``w`` gets ``seed + w`` at the next reset (every slot of a world lists its world's seed)."""
        if seed is None:
            seed = int(np.random.randint(0, 2**31 - 1))  # SB3's own convention for seed(None)
        self._seeds = [seed + w for w in range(self.n_worlds) for _ in range(self.slots_per_world)]
        return self._seeds

    def reset(self) -> np.ndarray:
        seeds = [self._seeds[w * self.slots_per_world] for w in range(self.n_worlds)]
        self.sim.reset(seeds=seeds)
        self.episode_return[:] = 0.0
        self.episode_length[:] = 0
        self._reset_controllers(np.arange(self.n_worlds))
        self._reset_seeds()
        return self._observe()

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = check_batch("actions", actions, (self.num_envs, *self.action_space.shape))

    def step_wait(self):
        pursuer_actions, evader_actions = self._world_actions(self._actions)
        outcome = self.sim.step(pursuer_actions, evader_actions)
        rewards = self._slot_rewards(outcome.reward)
        self.episode_return += rewards.reshape(self.n_worlds, -1)[:, 0]
        self.episode_length += 1
        done = outcome.terminated | outcome.truncated
        obs = self._observe()
        k = self.slots_per_world
        infos: list[dict[str, Any]] = []
        for w in range(self.n_worlds):
            base, costs = self.sim.step_info(w, outcome)
            for slot in range(w * k, (w + 1) * k):
                info = {**base, "cost": self._slot_cost(costs, slot - w * k)}
                if done[w]:
                    info["terminal_observation"] = obs[slot].copy()
                    info["TimeLimit.truncated"] = bool(outcome.truncated[w])
                    info["episode"] = {"r": float(self.episode_return[w]), "l": int(self.episode_length[w])}
                infos.append(info)
        finished = np.flatnonzero(done)
        if len(finished):
            self.sim.reset(worlds=finished)
            self.episode_return[finished] = 0.0
            self.episode_length[finished] = 0
            self._reset_controllers(finished)
            obs = self._observe()
        return obs, rewards, np.repeat(done, k), infos

    def _slot_cost(self, costs: list[float], index: int) -> float:
        """Slot ``index`` of a world's cost, from its pursuers' ``costs``."""
        return 0.0

    def close(self) -> None:
        pass

    def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
        return [getattr(self, attr_name)] * len(list(self._get_indices(indices)))

    def set_attr(self, attr_name: str, value: Any, indices: Any = None) -> None:
        setattr(self, attr_name, value)

    def env_method(self, method_name: str, *args: Any, indices: Any = None, **kwargs: Any) -> list[Any]:
        raise AttributeError(f"{type(self).__name__} has no per-slot envs; method {method_name!r} cannot be called")

    def env_is_wrapped(self, wrapper_class: type, indices: Any = None) -> list[bool]:
        return [False] * len(list(self._get_indices(indices)))


class SharedPursuersVecEnv(_BatchedVecEnv):
    """Parameter-shared pursuers: ``n_envs`` worlds x ``n_pursuers`` slots; slot ``w * n + i`` is pursuer ``i`` of
    world ``w``.  Every slot of a world gets the team reward.

    :param scenario: a scenario name, TOML path or ``Scenario``.
    :param n_envs: number of worlds (>= 1).
    :param evader: scripted evader name or saved SB3 model (.zip); a callable is shared by all worlds.
    :param action_mode: ``"direct"`` or ``"waypoint"``.
    :param overrides: ``Scenario`` fields to override.
    """

    joint = False  # JointPursuersVecEnv: one slot per world holding every pursuer

    def __init__(
        self, scenario: Any = "paper", n_envs: int = 1, evader: Any = "flee", action_mode: str = "direct", **overrides: Any
    ) -> None:
        self.team_spec = TeamSpec.from_scenario(load_scenario(scenario, **overrides))
        n = self.team_spec.n_pursuers
        self.slots_per_world = 1 if self.joint else n
        self.action_mode = action_mode
        #: one batched safe inner loop flies every world's team (``WaypointActions(n_worlds=...)``)
        self.waypoints = WaypointActions(self.team_spec, n_worlds=n_envs) if action_mode == "waypoint" else None
        single = self.team_spec.layout.space()
        if self.joint:
            observation_space = spaces.Box(np.tile(single.low, n), np.tile(single.high, n), dtype=np.float32)
        else:
            observation_space = single
        action_space = _pursuer_action_space(action_mode, n if self.joint else 1)
        super().__init__(self.team_spec, n_envs, evader, observation_space, action_space)

    def _observe(self) -> np.ndarray:
        return self.sim.observe()[0].reshape(self.num_envs, -1).copy()

    def _world_actions(self, actions: np.ndarray) -> tuple[np.ndarray, None]:
        per_world = actions.reshape(self.n_worlds, self.team_spec.n_pursuers, -1)
        if self.waypoints is not None:
            per_world = self.waypoints.worlds(self.sim.observe()[0], per_world)
        return per_world, None

    def _slot_rewards(self, team_reward: np.ndarray) -> np.ndarray:
        return np.repeat(team_reward, self.slots_per_world).astype(np.float32)

    def _slot_cost(self, costs: list[float], index: int) -> float:
        return costs[index]

    def _reset_controllers(self, worlds: np.ndarray) -> None:
        if self.waypoints is not None:
            self.waypoints.reset(worlds)


class JointPursuersVecEnv(SharedPursuersVecEnv):
    """``PursuersEnv`` over ``n_envs`` batched worlds: one slot per world with the joint observation and action of
    all pursuers (agent order), the team reward, ``cost`` the number of pursuers inside a zone.  Arguments as
    ``SharedPursuersVecEnv``."""

    joint = True

    def _slot_rewards(self, team_reward: np.ndarray) -> np.ndarray:
        return team_reward.astype(np.float32)

    def _slot_cost(self, costs: list[float], index: int) -> float:
        return float(sum(costs))


class EvaderVecEnv(_BatchedVecEnv):
    """The evader's side over ``n_envs`` batched worlds, with an opponent pursuer controller per world.

    :param scenario: a scenario name, TOML path or ``Scenario``.
    :param n_envs: number of worlds (>= 1).
    :param opponent: pursuer policy name or saved SB3 model (.zip).
    :param overrides: ``Scenario`` fields to override.
    """

    def __init__(self, scenario: Any = "paper", n_envs: int = 1, opponent: Any = "reference", **overrides: Any) -> None:
        self.team_spec = TeamSpec.from_scenario(load_scenario(scenario, **overrides))
        self.names = list(self.team_spec.names)
        n_envs = integer("n_envs", n_envs, low=1)
        #: the reference and its variants step every world's team in one call (``ReferencePursuers(n_worlds=...)``)
        self.batched = isinstance(opponent, str) and opponent in BATCHED_POLICIES
        if self.batched:
            self.opponent = make_pursuer_policy(opponent, self.team_spec, n_worlds=n_envs)
            self.opponents: list[Any] = []
        else:
            self.opponents = [make_pursuers(opponent, self.team_spec) for _ in range(n_envs)]
        evader_space = evader_layout(self.team_spec.scenario).space()
        super().__init__(self.team_spec, n_envs, None, evader_space, spaces.Box(-1.0, 1.0, (2,), np.float32))

    def _observe(self) -> np.ndarray:
        return self.sim.observe()[1].copy()

    def _world_actions(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        observations = self.sim.observe()[0]
        if self.batched:
            return self.opponent.act_worlds(observations).astype(float), actions
        pursuer_actions = np.zeros((self.n_worlds, len(self.names), 3))
        for w, opponent in enumerate(self.opponents):
            chosen = opponent({a: observations[w, i] for i, a in enumerate(self.names)})
            pursuer_actions[w] = [check_action(a, chosen[a], 3, source="opponent") for a in self.names]
        return pursuer_actions, actions

    def _slot_rewards(self, team_reward: np.ndarray) -> np.ndarray:
        return (-team_reward).astype(np.float32)

    def _reset_controllers(self, worlds: np.ndarray) -> None:
        if self.batched:
            self.opponent.reset(worlds)
            return
        for w in worlds:
            self.opponents[w].reset()


class GymnasiumVectorEnv(VectorEnv):
    """One of the batched VecEnvs (``SharedPursuersVecEnv`` or ``EvaderVecEnv``) as a Gymnasium vector env: the
    same simulation core, worlds and numbers, Gymnasium's API.

    - ``reset(seed=s)`` gives world ``w`` the seed ``s + w`` (Gymnasium's convention for an int seed; a slot of
      ``SharedPursuersVecEnv`` belongs to world ``slot // n_pursuers``); ``seed=None`` lets every world go on with its
      own stream.  Returns ``(observations, {})``.
    - ``step(actions)`` returns ``(observations, rewards, terminations, truncations, infos)``, one row per sub-env.
      Auto-reset is ``AutoresetMode.SAME_STEP`` (``metadata["autoreset_mode"]``): a sub-env whose episode ended
      already returns the first observation of its next episode; the ended episode's last observation is in
      ``infos["final_obs"]`` and its info in ``infos["final_info"]`` (with the masks ``infos["_final_obs"]`` and
      ``infos["_final_info"]``).  ``truncations`` is the step limit, ``terminations`` capture or escape (or a
      violation with ``terminate_on_violation``).  Infos are dicts of arrays with a ``_key`` mask per key, as
      Gymnasium's vector envs give them: ``captured``, ``escaped``, ``evader_visible``, ``violation``,
      ``pursuers_in_zones``, ``cost``.

    :param venv: a ``SharedPursuersVecEnv`` or an ``EvaderVecEnv``.
    """

    metadata: ClassVar[dict[str, Any]] = {"autoreset_mode": AutoresetMode.SAME_STEP}

    def __init__(self, venv: _BatchedVecEnv) -> None:
        if not isinstance(venv, _BatchedVecEnv):
            raise TypeError(f"venv must be a SharedPursuersVecEnv or an EvaderVecEnv, got {type(venv).__name__}")
        self.venv = venv
        self.num_envs = venv.num_envs
        self.single_observation_space = venv.observation_space
        self.single_action_space = venv.action_space
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.render_mode = None

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        if options:
            raise ValueError(f"options are not supported by this env, got {options!r}")
        if seed is not None:
            self.venv.seed(integer("seed", seed))  # world w gets seed + w
        return self.venv.reset(), {}

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        observations, rewards, dones, slot_infos = self.venv.step(actions)
        truncations = np.array([bool(info.get("TimeLimit.truncated", False)) for info in slot_infos]) & dones
        terminations = dones & ~truncations
        infos: dict[str, Any] = {}
        for k, info in enumerate(slot_infos):
            info = dict(info)
            final_observation = info.pop("terminal_observation", None)
            info.pop("TimeLimit.truncated", None)
            episode = {"episode": info.pop("episode")} if "episode" in info else {}
            if final_observation is not None:
                infos = self._add_info(infos, {"final_obs": final_observation, "final_info": {**info, **episode}}, k)
            infos = self._add_info(infos, info, k)
        return observations, rewards, terminations, truncations, infos

    def close_extras(self, **kwargs: Any) -> None:
        venv = getattr(self, "venv", None)  # absent when __init__ refused its argument
        if venv is not None:
            venv.close()


def evader_vector_env(num_envs: int = 1, render_mode: str | None = None, **kwargs: Any) -> GymnasiumVectorEnv:
    """``PursuitEvader-v0``'s ``vector_entry_point``: ``EvaderVecEnv(n_envs=num_envs, **kwargs)`` as a Gymnasium
    vector env (``gymnasium.make_vec("PursuitEvader-v0", num_envs=8, opponent="greedy")``)."""
    _no_vector_render(render_mode)
    return GymnasiumVectorEnv(EvaderVecEnv(n_envs=num_envs, **kwargs))


def pursuers_vector_env(num_envs: int = 1, render_mode: str | None = None, **kwargs: Any) -> GymnasiumVectorEnv:
    """``PursuitPursuers-v0``'s ``vector_entry_point``: ``JointPursuersVecEnv(n_envs=num_envs, **kwargs)``."""
    _no_vector_render(render_mode)
    return GymnasiumVectorEnv(JointPursuersVecEnv(n_envs=num_envs, **kwargs))


def _no_vector_render(render_mode: str | None) -> None:
    if render_mode is not None:
        raise ValueError(
            f"render_mode must be None for the batched vector envs, got {render_mode!r}; render a single env "
            "(gymnasium.make) or use vectorization_mode='sync'"
        )
