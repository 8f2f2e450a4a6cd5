"""pursuit-env: multi-quadrotor pursuit-evasion with no-fly zones.

>>> import pursuit_env
>>> env = pursuit_env.parallel_env(scenario="paper", render_mode="rgb_array")
>>> obs, infos = env.reset(seed=7)
"""

from .dynamics import UncertaintySet, quadrotor_model
from .environment import PursuitEvasionEnv, env, parallel_env
from .evaders import EVADER_POLICIES, make_evader_policy
from .scenario import Scenario
from .scenarios import load_scenario, scenario_names
from .simulator import Simulation
from .team import EVADER, TeamSpec


def _register() -> None:
    """Gymnasium ids of the single-side views in ``train.views`` (they need the ``train`` extra).  Gymnasium 1.x has no
    plugin discovery, so ``gymnasium.make("pursuit_env:PursuitEvader-v0")`` (which imports this package first) is the
    way to make one without an explicit ``import pursuit_env``."""
    import gymnasium

    for env_id, entry, vector in (
        ("PursuitEvader-v0", "train.views:EvaderEnv", "train.views:evader_vector_env"),
        ("PursuitPursuers-v0", "train.views:PursuersEnv", "train.views:pursuers_vector_env"),
    ):
        if env_id not in gymnasium.registry:
            gymnasium.register(env_id, entry_point=entry, vector_entry_point=vector)


_register()

__all__ = [
    "EVADER",
    "EVADER_POLICIES",
    "PursuitEvasionEnv",
    "Scenario",
    "Simulation",
    "TeamSpec",
    "UncertaintySet",
    "env",
    "load_scenario",
    "make_evader_policy",
    "parallel_env",
    "quadrotor_model",
    "scenario_names",
]
