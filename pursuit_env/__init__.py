"""pursuit-env: multi-quadrotor pursuit-evasion with no-fly zones.

>>> import pursuit_env
>>> env = pursuit_env.parallel_env(scenario="paper", render_mode="rgb_array")
>>> obs, infos = env.reset(seed=7)
"""

from .dynamics import UncertaintySet, quadrotor_model
from .env import EVADER, PursuitEvasionEnv, env, parallel_env
from .evaders import EVADER_POLICIES, make_evader_policy
from .scenario import Scenario
from .scenarios import load_scenario, scenario_names
from .simulator import Simulation

__all__ = [
    "EVADER",
    "EVADER_POLICIES",
    "PursuitEvasionEnv",
    "Scenario",
    "Simulation",
    "UncertaintySet",
    "env",
    "load_scenario",
    "make_evader_policy",
    "parallel_env",
    "quadrotor_model",
    "scenario_names",
]
