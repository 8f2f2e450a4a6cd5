"""Switching evaders: a learned high level that chooses, every step, between running for a goal and hiding.

The two skills are memoryless functions of the evader's observation of its scenario:

- ``run``: ``dash``'s action (the run to a goal with the largest margin against the pursuers' reach,
  ``pursuit_env.goal_runs.GoalRuns.best_run``);
- ``hide``: full speed to the pole of inaccessibility of the nearest zone, and still once there (where the
  pursuers see only where it went in).

The network's action is one number, the *switch* ``s`` in ``[-1, 1]``: the evader hides when ``s > 0`` and runs
otherwise (:func:`hides`).  It is the evader's counterpart of the pursuers' waypoint mode: the network learns
when, not how.  Of the scripted evaders ``dash`` escapes the reference most and ``hide_dash`` (hide, wait, leave,
run) next; the two together escape on more of the test seeds than either alone, so the room a learned evader has is
in choosing between them from what it sees (``docs/design.md``, "Learned adversary").  A switch of -1 everywhere
plays ``dash`` to the bit.

- :class:`Skills`: the rule, the chosen skill's action for a batch of evader observations and switches;
- :class:`SwitchActions`: the training side, an SB3 ``VecEnvWrapper`` whose actions are switches;
- :class:`SwitchPolicy`: the playing side, the saved or live model with its skills, with SB3's ``predict``;
- :func:`start_at_run`: a fresh network that plays ``dash`` (``learn_stages`` starts a switch with it).

A switching model plays the scenario it was trained on (the skills read its zones and goals; the sidecar ``.json``
names both).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env import VecEnv

from pursuit_env.checks import choice
from pursuit_env.evaders import DashEvader
from pursuit_env.scenario import Scenario
from pursuit_env.scenarios import load_scenario

from .high_level import HighLevelActions, HighLevelPolicy

__all__ = ["SWITCHES", "SWITCH_START", "Skills", "SwitchActions", "SwitchPolicy", "hides", "start_at_run"]

#: the skill pairs a switch can be learned over
SWITCHES = ("hide_or_dash",)
#: a fresh switch network's last bias (:func:`start_at_run`): its layer's weights (SB3's orthogonal init, gain 0.01) move
#: the mean by at most 0.08, so the untrained network runs (plays ``dash``) wherever it is, and explores hiding through
#: its noise (a start at -1 explored too little: ``docs/design.md``)
SWITCH_START = -0.3


def hides(switch: np.ndarray) -> np.ndarray:
    """Where the evader hides, shape (n,): the switch (n,) or (n, 1) above 0; elsewhere it runs."""
    return np.reshape(np.asarray(switch, dtype=np.float64), -1) > 0.0


class Skills:
    """The rule of a switching evader (``train.high_level``): for each row of a batch of evader observations of
    ``scenario`` and its switch, the chosen skill's action (module docstring).  Only the chosen skill is computed:
    ``dash``'s planning is most of a training step's cost.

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

    def __call__(self, observations: np.ndarray, switch: np.ndarray) -> np.ndarray:
        """The evader's actions (n, 2), float64: ``hide``'s where :func:`hides`, ``run``'s (``dash``'s) elsewhere."""
        rows = np.asarray(observations).reshape(-1, np.shape(observations)[-1])
        return np.stack(
            [self._hide(row) if hide else self.dash(row) for row, hide in zip(rows, hides(switch), strict=True)]
        ).astype(np.float64)

    def _hide(self, observation: np.ndarray) -> np.ndarray:
        position = self.dash.layout.split(np.asarray(observation, dtype=float))["own_position"]
        return self.dash.toward(position, self.poles[self.dash.nearest_zone(position)])


def start_at_run(model: Any) -> None:
    """Set a fresh switch network's last bias to ``SWITCH_START``: it then runs (plays ``dash``) wherever it is."""
    import torch

    with torch.no_grad():
        model.policy.action_net.bias.fill_(SWITCH_START)


class SwitchActions(HighLevelActions):
    """An evader VecEnv whose actions are switches, shape (1,) in ``[-1, 1]``: each step the chosen skill acts on
    every world's last observation (:class:`Skills`; ``train.high_level``)."""

    def __init__(self, venv: VecEnv, name: str, scenario: Scenario | str) -> None:
        self.skills = Skills(name, scenario)
        super().__init__(venv, self.skills, spaces.Box(-1.0, 1.0, (1,), np.float32))


class SwitchPolicy(HighLevelPolicy):
    """A trained switch ``model`` (an SB3 model) with its skills: the evader as it plays, with SB3's ``predict``
    (``train.high_level``)."""

    def __init__(self, model: Any, name: str, scenario: Scenario | str) -> None:
        self.skills = Skills(name, scenario)
        super().__init__(model, self.skills)
