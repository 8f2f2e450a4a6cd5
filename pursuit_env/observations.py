"""Observation layouts: which slice of an observation vector holds what, with its meaning and bounds.

Each layout is a list of named ``Field`` objects, built for a scenario (sizes depend on ``n_pursuers`` and
``n_rays``; the range bounds on ``Scenario.sensor_range``).  The fields are the one written definition of the
observations: ``Layout.table()`` renders them (the README's table is that rendering for ``paper``, and a test keeps
the two equal), ``Layout.split(obs)`` names the slices of a vector or batch, ``Layout.space()`` is the Box.
Nothing in a pursuer's observation depends on where a hidden evader is.  A scenario with goals appends the same goal
fields to both layouts (``goal_fields``); without goals the layouts are exactly those of the pure pursuit game.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from gymnasium import spaces

from .scenario import Scenario

INF = np.inf


@dataclass(frozen=True)
class Field:
    """One named slice; ``low`` / ``high`` are scalars or one bound per element."""

    name: str
    size: int
    low: float | tuple[float, ...]
    high: float | tuple[float, ...]
    meaning: str = ""


class Layout:
    """An ordered list of named fields of a flat float32 observation vector.

    ``layout.split(obs)`` maps a vector (or a batch of shape (..., size)) to ``{name: slice of it}``;
    ``layout.space()`` is the matching ``gymnasium.spaces.Box``; ``layout.slices[name]`` is the index slice.
    """

    def __init__(self, fields: list[Field]) -> None:
        self.fields = tuple(f for f in fields if f.size > 0)
        self.slices: dict[str, slice] = {}
        start = 0
        for f in self.fields:
            self.slices[f.name] = slice(start, start + f.size)
            start += f.size
        self.size = start

    def space(self) -> spaces.Box:
        low = np.concatenate([np.broadcast_to(np.asarray(f.low, dtype=np.float32), (f.size,)) for f in self.fields])
        high = np.concatenate([np.broadcast_to(np.asarray(f.high, dtype=np.float32), (f.size,)) for f in self.fields])
        return spaces.Box(low=low, high=high, dtype=np.float32)

    def split(self, observation: np.ndarray) -> dict[str, np.ndarray]:
        observation = np.asarray(observation)
        if observation.shape[-1] != self.size:
            raise ValueError(f"observation must have last dimension {self.size}, got shape {observation.shape}")
        return {name: observation[..., s] for name, s in self.slices.items()}

    def table(self) -> str:
        """The layout as a markdown table (index range, field, meaning, low, high)."""
        rows = ["| index | field | meaning | low | high |", "|---|---|---|---|---|"]
        for f in self.fields:
            s = self.slices[f.name]
            index = f"{s.start}" if f.size == 1 else f"{s.start}-{s.stop - 1}"
            rows.append(f"| {index} | `{f.name}` | {f.meaning} | {_bound(f.low)} | {_bound(f.high)} |")
        return "\n".join(rows)


def _bound(value: float | tuple[float, ...]) -> str:
    return f"{value:g}" if np.isscalar(value) else "(" + ", ".join(f"{v:g}" for v in value) + ")"


def pursuer_layout(scenario: Scenario) -> Layout:
    n, k, r = scenario.n_pursuers, scenario.n_rays, scenario.sensor_range
    return Layout(
        [
            Field("own_state", 6, -INF, INF, "own `[x, y, z, vx, vy, vz]` (world frame, m and m/s)"),
            Field("others", 6 * (n - 1), -INF, INF, "each other pursuer in index order: relative position (3), velocity (3)"),
            Field("evader_relative", 2, -INF, INF, "last known evader `[x, y]` minus own `[x, y]`"),
            Field("evader_visible", 1, 0.0, 1.0, "1 if the evader is seen this step, else 0"),
            Field("time_since_seen", 1, 0.0, INF, "`t - tau` (s), 0 while visible"),
            Field("reachable_radius", 1, 0.0, INF, "`evader_speed (t - tau)` (m), the ball of Sec. III"),
            Field("zone_vector", 2, -INF, INF, "own `[x, y]` to the nearest zone-boundary point"),
            Field("zone_distance", 1, -r, r, "signed distance to it (negative inside a zone), capped at the sensor range"),
            Field("ranges", k, 0.0, r, "distance to the first zone edge along K fixed world directions, the first along +x"),
            *goal_fields(scenario),
        ]
    )


def goal_fields(scenario: Scenario) -> list[Field]:
    """The goal fields that end both agents' observations (none without goals, so the layouts are as without them):
    per goal, in the order of ``evader_goals``, the vector to its nearest point and the distance (both 0 inside it),
    capped at the arena's diagonal ``D`` (only a pursuer far outside the arena reaches the cap)."""
    G, D = len(scenario.evader_goals), scenario.arena_diagonal
    return [
        Field("goal_vectors", 2 * G, -D, D, "per goal: own `[x, y]` to its nearest point (0 inside it), capped at ±D"),
        Field("goal_distances", G, 0.0, D, "per goal: distance to it (0 inside it), capped at the arena diagonal D"),
    ]


def evader_layout(scenario: Scenario) -> Layout:
    n, k, r = scenario.n_pursuers, scenario.n_rays, scenario.sensor_range
    xmin, ymin, xmax, ymax = scenario.arena
    own = Field("own_position", 2, min(xmin, ymin), max(xmax, ymax), "own `[x, y]`")
    return Layout(
        [
            own,
            Field(
                "pursuers",
                6 * n,
                -INF,
                INF,
                "each pursuer: position relative to the evader (3; the third is its altitude), velocity (3)",
            ),
            Field("inside_zone", 1, 0.0, 1.0, "1 while the evader is inside a zone (hidden from the pursuers)"),
            Field("zone_vector", 2, -INF, INF, "own `[x, y]` to the nearest zone-boundary point"),
            Field("zone_distance", 1, -r, r, "signed distance to it (negative inside a zone)"),
            Field("ranges", k, 0.0, r, "distance to the first zone edge along K fixed world directions"),
            *goal_fields(scenario),
        ]
    )


def state_layout(scenario: Scenario) -> Layout:
    """Global state for centralized critics (it includes the true evader position, hidden or not)."""
    return Layout(
        [
            Field("pursuer_states", 6 * scenario.n_pursuers, -INF, INF, "every pursuer's `[x, y, z, vx, vy, vz]`"),
            Field("evader_position", 2, -INF, INF, "the true evader `[x, y]`, hidden or not"),
            Field("evader_visible", 1, 0.0, 1.0, "1 if the pursuers see the evader"),
            Field("last_seen", 2, -INF, INF, "the last seen evader position (the entry point while it hides)"),
            Field("time_since_seen", 1, 0.0, INF, "`t - tau` (s)"),
            Field("time", 1, 0.0, INF, "time since reset (s)"),
        ]
    )
