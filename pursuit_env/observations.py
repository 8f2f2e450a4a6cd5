"""Observation layouts: which slice of an observation vector holds what, with bounds, and a helper to split it.

Pursuer ``i`` (``6 (n - 1) + 14 + K`` values, n pursuers, K = ``n_rays``):

=====================  ======  ===========================================================  ========  =======
field                  size    meaning                                                      low       high
=====================  ======  ===========================================================  ========  =======
``own_state``          6       own ``[x, y, z, vx, vy, vz]`` (world frame, m and m/s)       -inf      inf
``others``             6(n-1)  each other pursuer in index order: relative position (3),    -inf      inf
                               velocity (3)
``evader_relative``    2       last known evader ``[x, y]`` minus own ``[x, y]``            -inf      inf
``evader_visible``     1       1 if the evader is seen this step                            0         1
``time_since_seen``    1       ``t - tau`` (s), 0 while visible                             0         inf
``reachable_radius``   1       ``evader_speed * (t - tau)`` (m), the ball of Sec. III      0         inf
``zone_vector``        2       own ``[x, y]`` to the nearest zone-boundary point            -inf      inf
``zone_distance``      1       signed distance to it (negative inside), capped at range    -range    range
``ranges``             K       distance to the first zone edge along K fixed world          0         range
                               directions (the first along +x)
=====================  ======  ===========================================================  ========  =======

Evader (``6 n + 6 + K`` values):

=====================  ======  ===========================================================  ========  =======
``own_position``       2       own ``[x, y]``                                               arena     arena
``pursuers``           6n      each pursuer: position relative to the evader (3, the        -inf      inf
                               third is its altitude), velocity (3)
``inside_zone``        1       1 while the evader is inside a zone (hidden from pursuers)   0         1
``zone_vector``        2       as for pursuers                                              -inf      inf
``zone_distance``      1       as for pursuers                                              -range    range
``ranges``             K       as for pursuers                                              0         range
=====================  ======  ===========================================================  ========  =======

"range" is ``Scenario.sensor_range``.  Nothing in a pursuer's observation depends on where a hidden evader is.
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
        """The layout as a markdown table (index range, field, low, high)."""
        rows = ["| index | field | low | high |", "|---|---|---|---|"]
        for f in self.fields:
            s = self.slices[f.name]
            rows.append(f"| {s.start}-{s.stop - 1} | `{f.name}` | {_bound(f.low)} | {_bound(f.high)} |")
        return "\n".join(rows)


def _bound(value: float | tuple[float, ...]) -> str:
    return f"{value:g}" if np.isscalar(value) else "(" + ", ".join(f"{v:g}" for v in value) + ")"


def pursuer_layout(scenario: Scenario) -> Layout:
    n, k, r = scenario.n_pursuers, scenario.n_rays, scenario.sensor_range
    return Layout(
        [
            Field("own_state", 6, -INF, INF),
            Field("others", 6 * (n - 1), -INF, INF),
            Field("evader_relative", 2, -INF, INF),
            Field("evader_visible", 1, 0.0, 1.0),
            Field("time_since_seen", 1, 0.0, INF),
            Field("reachable_radius", 1, 0.0, INF),
            Field("zone_vector", 2, -INF, INF),
            Field("zone_distance", 1, -r, r),
            Field("ranges", k, 0.0, r),
        ]
    )


def evader_layout(scenario: Scenario) -> Layout:
    n, k, r = scenario.n_pursuers, scenario.n_rays, scenario.sensor_range
    xmin, ymin, xmax, ymax = scenario.arena
    own = Field("own_position", 2, min(xmin, ymin), max(xmax, ymax))
    return Layout(
        [
            own,
            Field("pursuers", 6 * n, -INF, INF),
            Field("inside_zone", 1, 0.0, 1.0),
            Field("zone_vector", 2, -INF, INF),
            Field("zone_distance", 1, -r, r),
            Field("ranges", k, 0.0, r),
        ]
    )


def state_layout(scenario: Scenario) -> Layout:
    """Global state for centralized critics (it includes the true evader position, hidden or not)."""
    return Layout(
        [
            Field("pursuer_states", 6 * scenario.n_pursuers, -INF, INF),
            Field("evader_position", 2, -INF, INF),
            Field("evader_visible", 1, 0.0, 1.0),
            Field("last_seen", 2, -INF, INF),
            Field("time_since_seen", 1, 0.0, INF),
            Field("time", 1, 0.0, INF),
        ]
    )
