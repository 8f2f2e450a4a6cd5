"""Reference (robust MPC + Voronoi coverage) and comparison pursuer controllers.

Every controller is built from a team spec, ``Controller(spec)`` with ``spec = pursuit_env.TeamSpec.from_scenario(
"paper")`` (or ``Controller(env)``, which takes ``env.unwrapped.team_spec``), and used as
``actions = controller(observations)``, with ``controller.reset()`` at the start of each episode.  It reads only the
spec (the map, limits, names, observation layout, nominal model and uncertainty set) and the observations, exposes
``diagnostics`` for the last step and counts solver ``fallback_count`` for the current episode.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from .greedy import GreedyPursuers
from .nominal_mpc import NominalMPCPursuers
from .reference import (
    ReferencePursuers,
    entry_hover,
    reference_goal,
    reference_literal,
    reference_lloyd,
    reference_minimax,
    uniform_perimeter,
)

#: Every pursuer controller by name: ``PURSUER_POLICIES[name](spec, **kwargs)``.  ``reference`` is the paper's
#: strategy; its variants are ``ReferencePursuers`` with other deviation keywords (``reference_literal``: all at the
#: paper's setting) or another coverage rule (``baselines.coverage_rules``).
PURSUER_POLICIES: dict[str, Callable[..., Any]] = {
    "reference": ReferencePursuers,
    "reference_literal": reference_literal,
    "reference_minimax": reference_minimax,
    "reference_lloyd": reference_lloyd,
    "reference_goal": reference_goal,
    "nominal_mpc": NominalMPCPursuers,
    "greedy": GreedyPursuers,
    "entry_hover": entry_hover,
    "uniform_perimeter": uniform_perimeter,
}


#: The policies that step many worlds at once (``n_worlds=``, ``act_worlds``): the reference and its variants.
BATCHED_POLICIES: frozenset[str] = frozenset(
    {
        "reference",
        "reference_literal",
        "reference_minimax",
        "reference_lloyd",
        "reference_goal",
        "entry_hover",
        "uniform_perimeter",
    }
)


def make_pursuer_policy(name: str, spec: Any, **kwargs: Any) -> Any:
    """The pursuer controller called ``name`` for ``spec`` (a ``TeamSpec``, or anything ``TeamSpec.of`` takes)."""
    if name not in PURSUER_POLICIES:
        raise ValueError(f"pursuer policy must be one of {sorted(PURSUER_POLICIES)} or a saved SB3 model (.zip), got {name!r}")
    return PURSUER_POLICIES[name](spec, **kwargs)


__all__ = [
    "BATCHED_POLICIES",
    "PURSUER_POLICIES",
    "GreedyPursuers",
    "NominalMPCPursuers",
    "ReferencePursuers",
    "make_pursuer_policy",
]
