"""Residual evaders: a learned correction added to a memoryless scripted evader's action.

Residual policy learning (a network learns ``a = clip(base(o) + r(o))`` on top of a fixed controller ``base``) starts
the learner at the controller it improves on: PPO's fresh network outputs a correction near zero, so the first
policy plays ``base`` and the best policy found can only be compared with ``base`` on equal terms.  Behaviour cloning
of ``base`` instead starts from an approximation of it, which on ``paper_escape`` escapes the reference less often
than ``base`` itself (``docs/design.md``, "Learned adversary").

The base must be memoryless (its action a function of the observation only), so that the corrected policy is still
a function of the observation and a saved model plays alone; of the scripted evaders that is ``dash``
(``RESIDUAL_BASES``).  A residual model plays the scenario it was trained on (the base reads the zones and goals of
that scenario; the sidecar ``.json`` names both).

- :class:`ResidualActions`: the training side, an SB3 ``VecEnvWrapper`` whose actions are corrections;
- :class:`ResidualPolicy`: the playing side, the saved or live model with the base added, with SB3's ``predict``;
- :func:`residual_action`: the one rule both apply.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper

from pursuit_env.checks import choice
from pursuit_env.evaders import make_evader_policy
from pursuit_env.scenario import Scenario
from pursuit_env.scenarios import load_scenario

__all__ = ["RESIDUAL_BASES", "BaseActions", "ResidualActions", "ResidualPolicy", "residual_action"]

#: the scripted evaders a residual can be learned on: memoryless ones
RESIDUAL_BASES = ("dash",)


def residual_action(base: np.ndarray, correction: np.ndarray) -> np.ndarray:
    """The evader's action: ``base + correction`` clipped to the action box ``[-1, 1]^2`` (the env then limits its
    norm to 1, as for every evader action)."""
    return np.clip(np.asarray(base, dtype=np.float64) + np.asarray(correction, dtype=np.float64), -1.0, 1.0)


class BaseActions:
    """The base evader's action for each row of a batch of evader observations of ``scenario``."""

    def __init__(self, base: str, scenario: Scenario | str) -> None:
        self.name = choice("residual base", base, RESIDUAL_BASES)
        self.scenario = load_scenario(scenario)
        self.policy = make_evader_policy(base)
        self.policy.reset(self.scenario, np.random.default_rng(0))  # memoryless: the generator is never drawn from

    def __call__(self, observations: np.ndarray) -> np.ndarray:
        rows = np.asarray(observations).reshape(-1, np.shape(observations)[-1])
        return np.stack([self.policy(row) for row in rows])


class ResidualActions(VecEnvWrapper):
    """An evader VecEnv (``EvaderVecEnv`` or copies of ``EvaderEnv``) whose actions are corrections to ``base``'s:
    each step the base acts on every world's last observation and the learner's action is added
    (:func:`residual_action`).  Wrap the evader env itself (its observations are what the base reads)."""

    def __init__(self, venv: VecEnv, base: str, scenario: Scenario | str) -> None:
        super().__init__(venv)
        self.base = BaseActions(base, scenario)
        self._observations: np.ndarray | None = None

    def reset(self) -> np.ndarray:
        self._observations = self.venv.reset()
        return self._observations

    def step_async(self, actions: np.ndarray) -> None:
        if self._observations is None:
            raise RuntimeError("ResidualActions.step_async before reset")
        self.venv.step_async(residual_action(self.base(self._observations), actions).astype(np.float32))

    def step_wait(self) -> Any:
        observations, rewards, dones, infos = self.venv.step_wait()
        self._observations = observations  # after an episode's end, the next one's first observation (SB3's rule)
        return observations, rewards, dones, infos


class ResidualPolicy:
    """A trained correction ``model`` (an SB3 model) with its ``base`` added: the evader as it plays.  Has SB3's
    ``predict`` (one observation or a batch), so everything that plays a saved evader model plays it."""

    def __init__(self, model: Any, base: str, scenario: Scenario | str) -> None:
        self.model = model
        self.base = BaseActions(base, scenario)

    def predict(
        self, observation: np.ndarray, state: Any = None, episode_start: Any = None, deterministic: bool = False
    ) -> tuple[np.ndarray, Any]:
        correction, state = self.model.predict(observation, state, episode_start, deterministic)
        action = residual_action(self.base(observation).reshape(np.shape(correction)), correction)
        return action.astype(np.float32), state
