"""Observation layouts: which slice of an observation vector holds what, with its meaning and bounds.

Each layout is a list of named ``Field`` objects, built for a scenario (sizes depend on ``n_pursuers`` and
``n_rays``; the range bounds on ``Scenario.sensor_range``).  The fields are the one written definition of the
observations: ``Layout.table()`` renders them (the README's table is that rendering for ``paper``, and a test keeps
the two equal), ``Layout.split(obs)`` names the slices of a vector or batch, ``Layout.space()`` is the Box.
Nothing in a pursuer's observation depends on where a hidden evader is.  A scenario with goals appends the same goal
fields to both layouts (``goal_fields``); without goals the layouts are exactly those of the pure pursuit game.

Every bound is finite (``Bounds``, from the arena, the speeds and the limits), and the simulation clips each entry to
its field's bounds: only a pursuer far outside the arena or faster than ``Bounds.speed`` is ever clipped.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from gymnasium import spaces

from .quadrotor import speed_bound
from .scenario import Scenario


@dataclass(frozen=True)
class Bounds:
    """The finite bounds of the observations, derived from a scenario (``Bounds.of``).

    With ``D`` the arena's diagonal: positions lie in the arena padded by ``D`` on every side (altitudes: the pursuers'
    altitudes padded by ``D``); a relative position in ``±3 D`` (any two points of the padded arena); a velocity
    component in ``±speed``, the speed a pursuer reaches from rest accelerating at its largest command (with the
    uncertainty set's largest gain) across the distance ``D``: ``sqrt(2 D g max(max_tilt, max_thrust_deviation)
    (1 + uncertainty_b))``, about 6.4 m/s on ``paper``; on the nonlinear plant (``dynamics="nonlinear"``), whose
    thrust, drag and wind carry a pursuer beyond that figure, ``quadrotor.speed_bound``: its top speed against the
    drag in the strongest air its wind model gives (about 23 m/s in the identified wind); times in ``[0, max_steps
    dt]``.  A pursuer that leaves the padded arena or flies faster is clipped in what everyone observes
    (``ground_truth()`` is never clipped).
    """

    position_low: tuple[float, float, float]
    position_high: tuple[float, float, float]
    relative: float
    speed: float
    horizon: float

    @classmethod
    def of(cls, scenario: Scenario) -> Bounds:
        s, D = scenario, scenario.arena_diagonal
        xmin, ymin, xmax, ymax = s.arena
        altitudes = s.altitudes
        gain = s.g * max(s.max_tilt, s.max_thrust_deviation) * (1.0 + s.uncertainty_b)
        return cls(
            position_low=(xmin - D, ymin - D, float(altitudes.min()) - D),
            position_high=(xmax + D, ymax + D, float(altitudes.max()) + D),
            relative=3.0 * D,
            speed=speed_bound(s) if s.dynamics == "nonlinear" else math.sqrt(2.0 * D * gain),
            horizon=s.max_steps * s.dt,
        )

    def body(self, relative_position: bool) -> tuple[tuple[float, ...], tuple[float, ...]]:
        """``(low, high)`` of a body's ``[x, y, z, vx, vy, vz]``, its position absolute or relative."""
        v = self.speed
        if relative_position:
            R = self.relative
            return (-R, -R, -R, -v, -v, -v), (R, R, R, v, v, v)
        return (*self.position_low, -v, -v, -v), (*self.position_high, v, v, v)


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
    ``layout.space()`` is the matching ``gymnasium.spaces.Box`` (bounds ``layout.low`` / ``layout.high``, float32);
    ``layout.slices[name]`` is the index slice.
    """

    def __init__(self, fields: list[Field]) -> None:
        self.fields = tuple(f for f in fields if f.size > 0)
        self.slices: dict[str, slice] = {}
        start = 0
        for f in self.fields:
            self.slices[f.name] = slice(start, start + f.size)
            start += f.size
        self.size = start

        self.low, self.high = (
            np.concatenate([np.broadcast_to(np.asarray(getattr(f, side), dtype=np.float32), (f.size,)) for f in self.fields])
            if self.fields
            else np.zeros(0, np.float32)
            for side in ("low", "high")
        )

    def space(self) -> spaces.Box:
        return spaces.Box(low=self.low, high=self.high, dtype=np.float32)

    def clip(self, values: np.ndarray) -> np.ndarray:
        """``values`` (..., size) clipped to the bounds, as float32."""
        return np.clip(values, self.low, self.high).astype(np.float32)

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
    """A bound as the table shows it: one number, or the shortest repeating tuple with its count (``(a, b) × 3``)."""
    if np.isscalar(value):
        return f"{value:.4g}"
    values = tuple(value)
    period = next(p for p in range(1, len(values) + 1) if len(values) % p == 0 and values == values[:p] * (len(values) // p))
    if period == 1:
        return f"{values[0]:.4g}"
    text = "(" + ", ".join(f"{v:.4g}" for v in values[:period]) + ")"
    return text if period == len(values) else f"{text} × {len(values) // period}"


def pursuer_layout(scenario: Scenario) -> Layout:
    n, k, r = scenario.n_pursuers, scenario.n_rays, scenario.sensor_range
    b = Bounds.of(scenario)
    R, T = b.relative, b.horizon
    own_low, own_high = b.body(relative_position=False)
    other_low, other_high = b.body(relative_position=True)
    return Layout(
        [
            Field("own_state", 6, own_low, own_high, "own `[x, y, z, vx, vy, vz]` (world frame, m and m/s)"),
            Field(
                "others",
                6 * (n - 1),
                other_low * (n - 1),
                other_high * (n - 1),
                "each other pursuer in index order: relative position (3), velocity (3)",
            ),
            Field("evader_relative", 2, -R, R, "last known evader `[x, y]` minus own `[x, y]`"),
            Field("evader_visible", 1, 0.0, 1.0, "1 if the evader is seen this step, else 0"),
            Field("time_since_seen", 1, 0.0, T, "`t - tau` (s), 0 while visible"),
            Field("reachable_radius", 1, 0.0, scenario.evader_speed * T, "`evader_speed (t - tau)` (m), the ball of Sec. III"),
            Field("zone_vector", 2, -R, R, "own `[x, y]` to the nearest zone-boundary point (0 without zones)"),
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
    b = Bounds.of(scenario)
    low, high = b.body(relative_position=True)
    low, high = (*low[:2], b.position_low[2], *low[3:]), (*high[:2], b.position_high[2], *high[3:])
    return Layout(
        [
            Field("own_position", 2, (xmin, ymin), (xmax, ymax), "own `[x, y]`"),
            Field(
                "pursuers",
                6 * n,
                low * n,
                high * n,
                "each pursuer: position relative to the evader (3; the third is its altitude), velocity (3)",
            ),
            Field("inside_zone", 1, 0.0, 1.0, "1 while the evader is inside a zone (hidden from the pursuers)"),
            Field("zone_vector", 2, -b.relative, b.relative, "own `[x, y]` to the nearest zone-boundary point"),
            Field("zone_distance", 1, -r, r, "signed distance to it (negative inside a zone)"),
            Field("ranges", k, 0.0, r, "distance to the first zone edge along K fixed world directions"),
            *goal_fields(scenario),
        ]
    )


def state_layout(scenario: Scenario) -> Layout:
    """Global state for centralized critics (it includes the true evader position, hidden or not)."""
    n, b = scenario.n_pursuers, Bounds.of(scenario)
    low, high = b.body(relative_position=False)
    xy_low, xy_high = tuple(scenario.arena[:2]), tuple(scenario.arena[2:])
    return Layout(
        [
            Field("pursuer_states", 6 * n, low * n, high * n, "every pursuer's `[x, y, z, vx, vy, vz]`"),
            Field("evader_position", 2, xy_low, xy_high, "the true evader `[x, y]`, hidden or not"),
            Field("evader_visible", 1, 0.0, 1.0, "1 if the pursuers see the evader"),
            Field("last_seen", 2, xy_low, xy_high, "the last seen evader position (the entry point while it hides)"),
            Field("time_since_seen", 1, 0.0, b.horizon, "`t - tau` (s)"),
            Field("time", 1, 0.0, b.horizon, "time since reset (s)"),
        ]
    )
