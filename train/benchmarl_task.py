"""The pursuit world as a BenchMARL task: ``PursuitTask.PAPER.get_task()`` in any BenchMARL experiment.

Two groups, ``pursuers`` (``pursuer_0`` ... ``pursuer_{n-1}``) and ``evader`` (``evader_0``), so BenchMARL's
algorithms (IPPO, MAPPO, MADDPG, ...) learn both sides, one policy per group; the env's global ``state()`` is the
critic's ``state`` (MAPPO).  Continuous actions only.  The task's config is a dict of ``Scenario`` overrides (for
example ``{"max_steps": 200, "uncertainty": "worst"}``); ``max_steps`` defaults to the scenario's.  Episodes are
seeded by BenchMARL's ``seed`` (TorchRL's ``PettingZooWrapper(seed=...)``).  Needs the ``marl`` extra and BenchMARL.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from benchmarl.environments.common import Task, TaskClass
from torchrl.data import Composite
from torchrl.envs import EnvBase, PettingZooWrapper

import pursuit_env

GROUPS = ("pursuers", "evader")


class PursuitTaskClass(TaskClass):
    """BenchMARL's view of one pursuit scenario (``name`` is the scenario in upper case)."""

    @property
    def scenario(self) -> str:
        return self.name.lower()

    def get_env_fun(self, num_envs: int, continuous_actions: bool, seed: int | None, device: Any) -> Callable[[], EnvBase]:
        if not continuous_actions:
            raise ValueError("continuous_actions must be True: the pursuit world has continuous actions only")
        overrides = dict(self.config)

        def make() -> EnvBase:
            game = pursuit_env.parallel_env(self.scenario, **overrides)
            group_map = {"pursuers": list(game.pursuers), "evader": [pursuit_env.EVADER]}
            return PettingZooWrapper(
                env=game, group_map=group_map, return_state=True, use_mask=False, categorical_actions=False, seed=seed,
                device=device,
            )  # fmt: skip

        return make

    def supports_continuous_actions(self) -> bool:
        return True

    def supports_discrete_actions(self) -> bool:
        return False

    def has_render(self, env: EnvBase) -> bool:
        return False

    def max_steps(self, env: EnvBase) -> int:
        return int(self.config.get("max_steps", pursuit_env.load_scenario(self.scenario).max_steps))

    def group_map(self, env: EnvBase) -> dict[str, list[str]]:
        return env.group_map

    def observation_spec(self, env: EnvBase) -> Composite:
        return self._only(env, "observation")

    def info_spec(self, env: EnvBase) -> Composite | None:
        return self._only(env, "info")

    def _only(self, env: EnvBase, key: str) -> Composite:
        spec = env.observation_spec.clone()
        for group in self.group_map(env):
            for name in list(spec[group].keys()):
                if name != key:
                    del spec[group][name]
        if "state" in spec.keys():
            del spec["state"]
        return spec

    def state_spec(self, env: EnvBase) -> Composite | None:
        return Composite({"state": env.observation_spec["state"].clone()})

    def action_mask_spec(self, env: EnvBase) -> Composite | None:
        return None

    def action_spec(self, env: EnvBase) -> Composite:
        return env.full_action_spec

    @staticmethod
    def env_name() -> str:
        return "pursuit_env"


class PursuitTask(Task):
    """The built-in scenarios as BenchMARL tasks; ``get_task()`` without a config uses the scenario as it is."""

    PAPER = None
    PAPER_ESCAPE = None
    TWO_ZONES = None
    URBAN = None
    URBAN_ESCAPE = None
    OPEN = None

    @staticmethod
    def associated_class() -> type[TaskClass]:
        return PursuitTaskClass

    def get_task(self, config: dict[str, Any] | None = None) -> TaskClass:
        return self.associated_class()(name=self.name, config=dict(config or {}))
