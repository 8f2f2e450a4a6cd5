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
- :func:`residual_action`: the one rule both apply (``BaseActions.corrected``, through ``train.high_level``).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from stable_baselines3.common.vec_env import VecEnv

from pursuit_env.checks import choice
from pursuit_env.evaders import make_evader_policy
from pursuit_env.scenario import Scenario
from pursuit_env.scenarios import load_scenario

from .high_level import HighLevelActions, HighLevelPolicy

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

    def corrected(self, observations: np.ndarray, corrections: np.ndarray) -> np.ndarray:
        """The residual evader's actions: the base's for ``observations`` plus ``corrections`` (the rule of
        ``train.high_level``)."""
        return residual_action(self(observations), corrections)


class ResidualActions(HighLevelActions):
    """An evader VecEnv whose actions are corrections to ``base``'s: each step the base acts on every world's last
    observation and the learner's action is added (:func:`residual_action`; ``train.high_level``)."""

    def __init__(self, venv: VecEnv, base: str, scenario: Scenario | str) -> None:
        self.base = BaseActions(base, scenario)
        super().__init__(venv, self.base.corrected)


class ResidualPolicy(HighLevelPolicy):
    """A trained correction ``model`` (an SB3 model) with its ``base`` added: the evader as it plays, with SB3's
    ``predict`` (``train.high_level``)."""

    def __init__(self, model: Any, base: str, scenario: Scenario | str) -> None:
        self.base = BaseActions(base, scenario)
        super().__init__(model, self.base.corrected)
