"""Switching evaders: a learned high level that chooses, every step, between running for a goal and hiding.

The two skills are memoryless functions of the evader's observation of its scenario:

- ``run``: ``dash``'s action (the run to a goal with the largest margin against the pursuers' reach,
  ``pursuit_env.goal_runs.GoalRuns.best_run``);
- ``hide``: full speed to the pole of inaccessibility of the nearest zone, and still once there (where the
  pursuers see only where it went in).

The network's action is one number, the *switch* ``s`` in ``[-1, 1]``: the evader hides when ``s > 0`` and runs
otherwise (:func:`switch_action`).  It is the evader's counterpart of the pursuers' waypoint mode: the network learns
when, not how.  Of the scripted evaders ``dash`` escapes the reference most and ``hide_dash`` (hide, wait, leave,
run) next; the two together escape on more of the test seeds than either alone, so the room a learned evader has is
in choosing between them from what it sees (``docs/design.md``, "Learned adversary").  A switch of -1 everywhere
plays ``dash`` to the bit.

- :class:`Skills`: both skills' actions for a batch of evader observations;
- :class:`SwitchActions`: the training side, an SB3 ``VecEnvWrapper`` whose actions are switches;
- :class:`SwitchPolicy`: the playing side, the saved or live model with its skills, with SB3's ``predict``.

A switching model plays the scenario it was trained on (the skills read its zones and goals; the sidecar ``.json``
names both).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper

from pursuit_env.checks import choice
from pursuit_env.evaders import DashEvader
from pursuit_env.scenario import Scenario
from pursuit_env.scenarios import load_scenario

__all__ = ["SWITCHES", "Skills", "SwitchActions", "SwitchPolicy", "switch_action"]

#: the skill pairs a switch can be learned over
SWITCHES = ("hide_or_dash",)


def switch_action(run: np.ndarray, hide: np.ndarray, switch: np.ndarray) -> np.ndarray:
    """The evader's actions (n, 2): ``hide`` where the switch (n,) or (n, 1) is above 0, ``run`` elsewhere."""
    hiding = np.reshape(np.asarray(switch, dtype=np.float64), (-1, 1)) > 0.0
    return np.where(hiding, hide, run)


class Skills:
    """The skills' actions for each row of a batch of evader observations of ``scenario`` (module docstring).

    :param name: the skill pair, one of ``SWITCHES``.
    :param scenario: the world the observations come from; it must have goals (to run to) and zones (to hide in).
    """

    def __init__(self, name: str, scenario: Scenario | str) -> None:
        self.name = choice("switch", name, SWITCHES)
        self.scenario = load_scenario(scenario)
        if not self.scenario.evader_goals or not self.scenario.polygons:
            raise ValueError(
                f"scenario {self.scenario.name!r} must have evader_goals and zones for a switching evader "
                f"(goals: {len(self.scenario.evader_goals)}, zones: {len(self.scenario.polygons)})"
            )
        self.dash = DashEvader()
        self.dash.reset(self.scenario, np.random.default_rng(0))  # memoryless: the generator is never drawn from
        self.poles = [self.dash.interior_point(k) for k in range(len(self.scenario.polygons))]

    def __call__(self, observations: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(run, hide)``: each skill's action for every observation, both shape (n, 2), float64."""
        rows = np.asarray(observations).reshape(-1, np.shape(observations)[-1])
        run = np.stack([self.dash(row) for row in rows]).astype(np.float64)
        hide = np.stack([self._hide(row) for row in rows])
        return run, hide

    def _hide(self, observation: np.ndarray) -> np.ndarray:
        position = self.dash.layout.split(np.asarray(observation, dtype=float))["own_position"]
        return self.dash.toward(position, self.poles[self.dash.nearest_zone(position)])


class SwitchActions(VecEnvWrapper):
    """An evader VecEnv (``EvaderVecEnv`` or copies of ``EvaderEnv``) whose actions are switches, shape (1,) in
    ``[-1, 1]``: each step both skills act on every world's last observation and the switch picks one
    (:func:`switch_action`).  Wrap the evader env itself (its observations are what the skills read)."""

    def __init__(self, venv: VecEnv, name: str, scenario: Scenario | str) -> None:
        super().__init__(venv, action_space=spaces.Box(-1.0, 1.0, (1,), np.float32))
        self.skills = Skills(name, scenario)
        self._observations: np.ndarray | None = None

    def reset(self) -> np.ndarray:
        self._observations = self.venv.reset()
        return self._observations

    def step_async(self, actions: np.ndarray) -> None:
        if self._observations is None:
            raise RuntimeError("SwitchActions.step_async before reset")
        self.venv.step_async(switch_action(*self.skills(self._observations), actions).astype(np.float32))

    def step_wait(self) -> Any:
        observations, rewards, dones, infos = self.venv.step_wait()
        self._observations = observations  # after an episode's end, the next one's first observation (SB3's rule)
        return observations, rewards, dones, infos


class SwitchPolicy:
    """A trained switch ``model`` (an SB3 model) with its skills: the evader as it plays.  Has SB3's ``predict``
    (one observation or a batch), so everything that plays a saved evader model plays it."""

    def __init__(self, model: Any, name: str, scenario: Scenario | str) -> None:
        self.model = model
        self.skills = Skills(name, scenario)

    def predict(
        self, observation: np.ndarray, state: Any = None, episode_start: Any = None, deterministic: bool = False
    ) -> tuple[np.ndarray, Any]:
        switch, state = self.model.predict(observation, state, episode_start, deterministic)
        action = switch_action(*self.skills(observation), switch)
        return action.reshape((*np.shape(observation)[:-1], 2)).astype(np.float32), state
