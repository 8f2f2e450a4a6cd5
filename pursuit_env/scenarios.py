"""Built-in scenarios and ``load_scenario(name_or_path)``.

======================  ==========================================================================================
name                    world
======================  ==========================================================================================
``paper`` (default)     the paper's lab: 5 x 4 m arena, one non-convex (L-shaped) zone near the middle as in its
                        Figs. 1 and 5, three pursuers at 0.8/1.0/1.2 m, evader 0.25 m/s, dt 0.1 s, capture 0.1 m
``open``                the same arena with no zone (pure pursuit; every reference stage but coverage idles)
``two_zones``           the same arena with an L-shaped and a U-shaped zone, for hopping between hiding places
``urban``               a 10 x 8 m block of six buildings (rectangles, an L, a U and a T), four pursuers,
                        evader 0.4 m/s, 1,200 steps
======================  ==========================================================================================
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from .scenario import Scenario

PAPER_ZONE = ((-0.9, -0.7), (0.9, -0.7), (0.9, 0.0), (0.1, 0.0), (0.1, 0.8), (-0.9, 0.8))
"""An L-shaped zone about 1.8 x 1.5 m, off-centre so that x/y mix-ups show (the paper's Fig. 5 shows one
non-convex building in the middle of the lab; its exact outline is not given)."""


def paper() -> Scenario:
    return Scenario(name="paper", zones=(PAPER_ZONE,))


def open_arena() -> Scenario:
    return Scenario(name="open")


def two_zones() -> Scenario:
    l_shape = ((-2.0, -1.4), (-0.6, -1.4), (-0.6, -0.9), (-1.4, -0.9), (-1.4, 0.6), (-2.0, 0.6))
    u_shape = ((0.4, -0.4), (2.0, -0.4), (2.0, 1.5), (1.5, 1.5), (1.5, 0.2), (0.9, 0.2), (0.9, 1.5), (0.4, 1.5))
    return Scenario(name="two_zones", zones=(l_shape, u_shape))


def urban() -> Scenario:
    buildings = (
        ((1.0, 1.0), (2.5, 1.0), (2.5, 2.5), (1.0, 2.5)),
        ((4.0, 0.8), (6.0, 0.8), (6.0, 1.6), (4.8, 1.6), (4.8, 3.0), (4.0, 3.0)),  # L
        ((7.2, 1.0), (9.0, 1.0), (9.0, 3.2), (8.4, 3.2), (8.4, 1.8), (7.8, 1.8), (7.8, 3.2), (7.2, 3.2)),  # U
        ((1.0, 4.5), (3.2, 4.5), (3.2, 5.2), (2.5, 5.2), (2.5, 7.0), (1.7, 7.0), (1.7, 5.2), (1.0, 5.2)),  # T
        ((4.6, 4.6), (6.2, 4.6), (6.2, 6.8), (4.6, 6.8)),
        ((7.4, 5.0), (9.2, 5.0), (9.2, 6.0), (7.4, 6.0)),
    )
    return Scenario(name="urban", arena=(0.0, 0.0, 10.0, 8.0), zones=buildings, n_pursuers=4, evader_speed=0.4, max_steps=1200)


BUILTIN_SCENARIOS: dict[str, Callable[[], Scenario]] = {
    "paper": paper,
    "open": open_arena,
    "two_zones": two_zones,
    "urban": urban,
}


def scenario_names() -> list[str]:
    """Names accepted by ``load_scenario``."""
    return sorted(BUILTIN_SCENARIOS)


def load_scenario(scenario: str | Path | Scenario = "paper") -> Scenario:
    """A scenario from a built-in name, a TOML file path, or a ``Scenario`` (returned as is)."""
    if isinstance(scenario, Scenario):
        return scenario
    if isinstance(scenario, Path) or (isinstance(scenario, str) and scenario.endswith(".toml")):
        path = Path(scenario)
        if not path.is_file():
            raise ValueError(f"scenario file {str(path)!r} does not exist")
        return Scenario.from_toml(path)
    if isinstance(scenario, str):
        if scenario in BUILTIN_SCENARIOS:
            return BUILTIN_SCENARIOS[scenario]()
        raise ValueError(f"scenario must be one of {scenario_names()}, a .toml path or a Scenario, got {scenario!r}")
    raise ValueError(f"scenario must be a name, a .toml path or a Scenario, got {type(scenario).__name__}")
