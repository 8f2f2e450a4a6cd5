"""Evaders with a learned high level: the env action is a fixed rule of the evader's observation and the network's
action (a correction to a scripted action, ``train.residual``; a switch between skills, ``train.switch``).

A *rule* is a callable ``rule(observations (n, O), learned (n, k)) -> actions (n, 2)``.  It is applied in two places,
which is why it lives in one object:

- :class:`HighLevelActions`: the training side, an SB3 ``VecEnvWrapper`` whose action space is the network's; each
  step the rule turns the learner's actions and every world's last observation into the env's actions;
- :class:`HighLevelPolicy`: the playing side, the saved or live model with its rule, with SB3's ``predict``, so
  everything that plays a saved evader model plays it as it was trained.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper

__all__ = ["HighLevelActions", "HighLevelPolicy", "Rule"]

Rule = Callable[[np.ndarray, np.ndarray], np.ndarray]


class HighLevelActions(VecEnvWrapper):
    """An evader VecEnv (``EvaderVecEnv`` or copies of ``EvaderEnv``) whose actions go through ``rule`` with the last
    observations; ``action_space``: the network's (None: the env's).  Wrap the evader env itself (its observations
    are what the rule reads)."""

    def __init__(self, venv: VecEnv, rule: Rule, action_space: spaces.Space | None = None) -> None:
        super().__init__(venv, action_space=action_space)
        self.rule = rule
        self._observations: np.ndarray | None = None

    def reset(self) -> np.ndarray:
        self._observations = self.venv.reset()
        return self._observations

    def step_async(self, actions: np.ndarray) -> None:
        if self._observations is None:
            raise RuntimeError(f"{type(self).__name__}.step_async before reset")
        self.venv.step_async(np.asarray(self.rule(self._observations, actions), dtype=np.float32))

    def step_wait(self) -> Any:
        observations, rewards, dones, infos = self.venv.step_wait()
        self._observations = observations  # after an episode's end, the next one's first observation (SB3's rule)
        return observations, rewards, dones, infos


class HighLevelPolicy:
    """A trained ``model`` (an SB3 model) with its ``rule``: the evader as it plays.  ``predict`` takes one observation
    or a batch, as SB3's does, and returns env actions of the same batch shape."""

    def __init__(self, model: Any, rule: Rule) -> None:
        self.model = model
        self.rule = rule

    def predict(
        self, observation: np.ndarray, state: Any = None, episode_start: Any = None, deterministic: bool = False
    ) -> tuple[np.ndarray, Any]:
        learned, state = self.model.predict(observation, state, episode_start, deterministic)
        rows = np.asarray(observation).reshape(-1, np.shape(observation)[-1])
        actions = self.rule(rows, np.reshape(learned, (len(rows), -1)))
        return np.asarray(actions, dtype=np.float32).reshape((*np.shape(observation)[:-1], 2)), state
