"""Built-in scenarios and ``load_scenario(name_or_path)``.

======================  ==========================================================================================
name                    world
======================  ==========================================================================================
``paper`` (default)     the paper's setting as far as its text and figures give it: three pursuers (Sec. V) and one
                        non-convex zone near the middle (Figs. 1 and 5); the 5 x 4 m arena, the L-shaped outline,
                        the altitudes 0.8/1.0/1.2 m, the evader's 0.25 m/s, dt 0.1 s and the 0.1 m capture radius are
                        ours (the paper states none of them; ``Scenario`` says why each)
``open``                the same arena with no zone (pure pursuit; every reference stage but coverage idles)
``two_zones``           the same arena with an L-shaped and a U-shaped zone, for hopping between hiding places
``urban``               a 10 x 8 m block of six buildings (rectangles, an L, a U and a T), four pursuers,
                        evader 0.4 m/s, 1,200 steps
``paper_escape``        ``paper`` with two exits, 0.2 x 1.2 m strips on the left and right walls: the evader wins by
                        reaching one (a reach-avoid game)
``urban_escape``        ``urban`` with three exits: strips on the west and east walls, a disc on the north wall
``random:SEED[:N[:G]]`` ``random_scenario(SEED, n_zones=N, n_goals=G)`` (defaults N = 3, G = 0): a map nobody tuned
                        for, with G exits on its walls
======================  ==========================================================================================
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import shapely
from shapely.geometry import Polygon, box

from .checks import integer, number
from .scenario import Scenario

PAPER_ZONE = ((-0.9, -0.7), (0.9, -0.7), (0.9, 0.0), (0.1, 0.0), (0.1, 0.8), (-0.9, 0.8))
"""An L-shaped zone about 1.8 x 1.5 m, off-centre so that x/y mix-ups show (ours: the paper's Figs. 1 and 5 show one
non-convex building in the middle of the lab, with no outline or size given)."""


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


def random_scenario(
    seed: int,
    n_zones: int = 3,
    arena: tuple[float, float, float, float] = (-2.5, -2.0, 2.5, 2.0),
    zone_size: tuple[float, float] = (0.4, 0.8),
    gap: float = 0.6,
    max_area_fraction: float = 0.35,
    n_goals: int = 0,
    goal_size: tuple[float, float] = (1.0, 0.2),
    **fields: object,
) -> Scenario:
    """A random valid map: ``n_zones`` disjoint, mostly non-convex zones (star-shaped polygons with 7-11 vertices
    whose radii vary by up to a factor 2.5) at least ``gap`` apart and from the walls, covering at most
    ``max_area_fraction`` of the arena, and ``n_goals`` exits: strips along the walls (``goal_size``: length along
    the wall, depth into the arena) clear of the zones and at least ``gap`` apart.  The goals are drawn after the
    zones, so a map's zones do not depend on ``n_goals``.  Everything else takes the ``Scenario`` defaults (spawns
    are drawn in free space at reset), or ``fields``.

    :param seed: the map's seed (the episode seed is separate).
    :param n_zones: number of zones (>= 0).
    :param arena: ``[xmin, ymin, xmax, ymax]``.
    :param zone_size: range of a zone's outer radius (m).
    :param gap: free clearance between zones and from the walls (m).
    :param max_area_fraction: cap on the zones' total area over the arena's.
    :param n_goals: number of exits on the walls (>= 0).
    :param goal_size: an exit's length along its wall and depth into the arena (m, both > 0).
    """
    n_zones = integer("n_zones", n_zones, low=0)
    n_goals = integer("n_goals", n_goals, low=0)
    lo, hi = zone_size
    if not 0 < lo <= hi:
        raise ValueError(f"zone_size must satisfy 0 < low <= high, got {list(zone_size)}")
    number("max_area_fraction", max_area_fraction, low=0, high=1, low_open=True, high_open=True)
    rng = np.random.default_rng(seed)
    xmin, ymin, xmax, ymax = arena
    inner = box(xmin + gap, ymin + gap, xmax - gap, ymax - gap)
    budget = max_area_fraction * (xmax - xmin) * (ymax - ymin)
    zones: list[Polygon] = []
    for _ in range(20):  # restarts: greedy placement can paint itself into a corner
        zones = _place_zones(rng, arena, inner, n_zones, (lo, hi), gap, budget)
        if len(zones) == n_zones:
            break
    if len(zones) < n_zones:
        raise ValueError(f"could not place {n_zones} zones in arena {list(arena)} with gap {gap}; use fewer or smaller zones")
    coords = tuple(tuple(map(tuple, np.asarray(z.exterior.coords)[:-1].tolist())) for z in zones)
    goals = _place_goals(rng, arena, zones, n_goals, goal_size, gap) if n_goals else ()
    name = f"random:{seed}:{n_zones}" + (f":{n_goals}" if n_goals else "")
    return Scenario(**{"name": name, "arena": arena, "zones": coords, "evader_goals": goals, **fields})


def _place_goals(
    rng: np.random.Generator,
    arena: tuple[float, float, float, float],
    zones: list[Polygon],
    n_goals: int,
    size: tuple[float, float],
    gap: float,
) -> tuple[tuple[tuple[float, float], ...], ...]:
    """``n_goals`` wall strips of ``size`` (length, depth), each on a uniform wall at a uniform place along it, kept
    if it meets no zone and lies ``gap`` from the strips kept so far (up to ``200 n_goals`` draws)."""
    length, depth = (number(f"goal_size[{k}]", v, low=0, low_open=True) for k, v in enumerate(size))
    xmin, ymin, xmax, ymax = arena
    strips: list[Polygon] = []
    for _ in range(200 * n_goals):
        if len(strips) == n_goals:
            break
        wall = int(rng.integers(4))
        span = (xmax - xmin) if wall < 2 else (ymax - ymin)
        if length > span or 2 * depth > min(xmax - xmin, ymax - ymin):
            break
        s = float(rng.uniform(0.0, span - length))
        strip = [
            box(xmin + s, ymin, xmin + s + length, ymin + depth),  # south
            box(xmin + s, ymax - depth, xmin + s + length, ymax),  # north
            box(xmin, ymin + s, xmin + depth, ymin + s + length),  # west
            box(xmax - depth, ymin + s, xmax, ymin + s + length),  # east
        ][wall]
        if any(strip.intersects(z) for z in zones) or any(strip.distance(g) < gap for g in strips):
            continue
        strips.append(strip)
    if len(strips) < n_goals:
        raise ValueError(
            f"could not place {n_goals} goals of size {list(size)} on the walls of arena {list(arena)}; use fewer or smaller"
        )
    return tuple(tuple(map(tuple, np.asarray(g.exterior.coords)[:-1].tolist())) for g in strips)


def _place_zones(
    rng: np.random.Generator,
    arena: tuple[float, float, float, float],
    inner: Polygon,
    n_zones: int,
    size: tuple[float, float],
    gap: float,
    budget: float,
) -> list[Polygon]:
    """Greedy placement: up to ``200 n_zones`` random zones, each kept if it is valid, inside ``inner``, ``gap`` from
    the zones kept so far and within the area ``budget``.  May return fewer than ``n_zones``."""
    zones: list[Polygon] = []
    for _ in range(200 * max(n_zones, 1)):
        if len(zones) == n_zones:
            break
        poly = _random_zone(rng, arena, *size)
        if not poly.is_valid or poly.area < 0.05 or not inner.contains(poly):
            continue
        if any(poly.distance(z) < gap for z in zones) or sum(z.area for z in zones) + poly.area > budget:
            continue
        zones.append(shapely.set_precision(poly, 1e-6))
    return zones


def _random_zone(rng: np.random.Generator, arena: tuple[float, float, float, float], lo: float, hi: float) -> Polygon:
    """A star-shaped polygon around a uniform centre: sorted random angles, radii in [0.4, 1] x a radius in [lo, hi]."""
    xmin, ymin, xmax, ymax = arena
    radius = rng.uniform(lo, hi)
    k = int(rng.integers(7, 12))
    angles = np.sort(rng.uniform(0, 2 * math.pi, k))
    radii = radius * rng.uniform(0.4, 1.0, k)
    centre = rng.uniform((xmin, ymin), (xmax, ymax))
    return Polygon(np.column_stack([centre[0] + radii * np.cos(angles), centre[1] + radii * np.sin(angles)]))


PAPER_EXITS = (
    ((-2.5, -0.6), (-2.3, -0.6), (-2.3, 0.6), (-2.5, 0.6)),
    ((2.3, -0.6), (2.5, -0.6), (2.5, 0.6), (2.3, 0.6)),
)
"""Exits on the left and right walls of ``paper``, 0.2 m deep and 1.2 m long, 1.4 m from the zone (ours)."""


def paper_escape() -> Scenario:
    return paper().replace(name="paper_escape", evader_goals=PAPER_EXITS)


def urban_escape() -> Scenario:
    exits = (
        ((0.0, 3.2), (0.2, 3.2), (0.2, 4.2), (0.0, 4.2)),  # west wall, between the rows of buildings
        ((9.8, 3.6), (10.0, 3.6), (10.0, 4.6), (9.8, 4.6)),  # east wall
        (4.0, 7.7, 0.3),  # a disc touching the north wall
    )
    return urban().replace(name="urban_escape", evader_goals=exits)


BUILTIN_SCENARIOS: dict[str, Callable[[], Scenario]] = {
    "paper": paper,
    "open": open_arena,
    "two_zones": two_zones,
    "urban": urban,
    "paper_escape": paper_escape,
    "urban_escape": urban_escape,
}


def scenario_names() -> list[str]:
    """Names accepted by ``load_scenario``."""
    return sorted(BUILTIN_SCENARIOS)


def load_scenario(scenario: str | Path | Scenario = "paper", **overrides: Any) -> Scenario:
    """A scenario from a built-in name, a TOML file path, or a ``Scenario``, with ``overrides`` (scenario fields;
    unknown names raise ValueError) applied."""
    base = _load(scenario)
    return base.replace(**overrides) if overrides else base


def _load(scenario: str | Path | Scenario) -> Scenario:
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
        if scenario.startswith("random:"):
            parts = scenario.split(":")[1:]
            try:
                numbers = [int(p) for p in parts]
            except ValueError:
                numbers = []
            if len(numbers) not in (1, 2, 3) or min(numbers) < 0:
                raise ValueError(
                    f"a random scenario is named 'random:SEED', 'random:SEED:N_ZONES' or 'random:SEED:N_ZONES:N_GOALS', "
                    f"got {scenario!r}"
                )
            return random_scenario(*numbers[:2], n_goals=numbers[2] if len(numbers) == 3 else 0)
        raise ValueError(
            f"scenario must be one of {scenario_names()}, 'random:SEED[:N_ZONES[:N_GOALS]]', a .toml path or a Scenario, "
            f"got {scenario!r}"
        )
    raise ValueError(f"scenario must be a name, a .toml path or a Scenario, got {type(scenario).__name__}")
