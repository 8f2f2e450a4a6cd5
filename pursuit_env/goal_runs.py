"""Runs to the goals scored against the pursuers' reach: what the goal-seeking scripted evaders plan with.

A run is a straight leg, or two, at the evader's full speed.  Its *margin* is the smallest, over points sampled along
it, of the nearest pursuer's distance to the point minus the distance a pursuer covers at ``pursuer_speed`` by the
time the evader gets there: a positive margin means no pursuer moving at that speed could be at any point of the run
first.  The pursuers' speed is a guess (the evader knows no model of them), ``pursuer_speed_ratio`` times its own; a
high guess makes the evader value time, a low one distance from the pursuers.
"""

from __future__ import annotations

import numpy as np
import shapely
from shapely.ops import polylabel

from .scenario import Scenario, is_disc

_INSET = 0.05  # m: targets lie this far inside a goal's boundary, so that reaching one is inside the goal


def goal_targets(scenario: Scenario, spacing: float = 0.1) -> np.ndarray:
    """Points to aim at, shape (T, 2): along every goal's boundary every ``spacing`` m, moved ``min(0.05 m, a
    third of the goal's inner radius)`` inside it (a disc's circle of radius ``r - inset``; a polygon's inward
    buffer, or its pole when the buffer is empty)."""
    points = []
    for goal, region in zip(scenario.evader_goals, scenario.goal_regions, strict=True):
        if is_disc(goal):
            x, y, r = goal
            inner = r - min(_INSET, r / 3)
            k = max(8, int(np.ceil(2 * np.pi * inner / spacing)))
            angles = 2 * np.pi * np.arange(k) / k
            points.append(np.column_stack([x + inner * np.cos(angles), y + inner * np.sin(angles)]))
            continue
        inset = min(_INSET, _inner_radius(region) / 3)
        ring = region.buffer(-inset) if inset > 0 else region
        if ring.is_empty or ring.geom_type != "Polygon":
            points.append(np.array(shapely.get_coordinates(region.representative_point())))
            continue
        boundary = ring.exterior
        distances = np.arange(0.0, boundary.length, spacing)
        points.append(shapely.get_coordinates(shapely.line_interpolate_point(boundary, distances)))
    return np.concatenate(points) if points else np.zeros((0, 2))


def _inner_radius(polygon: shapely.Polygon) -> float:
    """The radius of the largest disc inside ``polygon`` (to 1 %, through its pole of inaccessibility)."""
    extent = max(polygon.bounds[2] - polygon.bounds[0], polygon.bounds[3] - polygon.bounds[1])
    pole = polylabel(polygon, tolerance=0.01 * extent)
    return float(polygon.exterior.distance(pole))


class GoalRuns:
    """Scores runs from a point to the goal targets against the pursuers' reach.

    :param scenario: the world (its goals, arena and evader speed).
    :param pursuer_speed_ratio: the pursuers' assumed speed over the evader's.
    :param samples: points sampled per leg (the start excluded, where every run has the same margin).
    """

    n_headings = 16  # first legs of the detours, evenly spread
    detour_length = 1.0  # m, the first leg of a detour

    def __init__(self, scenario: Scenario, pursuer_speed_ratio: float = 2.0, samples: int = 12) -> None:
        self.speed = scenario.evader_speed
        self.reach_speed = pursuer_speed_ratio * scenario.evader_speed
        self.targets = goal_targets(scenario)
        self.low, self.high = np.array(scenario.arena[:2]), np.array(scenario.arena[2:])
        self.fractions = np.arange(1, samples + 1) / samples
        angles = 2 * np.pi * np.arange(self.n_headings) / self.n_headings
        self.headings = np.column_stack([np.cos(angles), np.sin(angles)])

    def leg(
        self, start: np.ndarray, end: np.ndarray, pursuers: np.ndarray, elapsed: np.ndarray | float = 0.0
    ) -> tuple[np.ndarray, np.ndarray]:
        """``(margin, arrival)`` of straight legs from ``start`` to ``end`` (broadcast, shape (..., 2)) begun
        ``elapsed`` seconds from now: the leg's margin (see the module docstring) and the time it ends, shape (...)."""
        start, end = np.broadcast_arrays(np.asarray(start, dtype=float), np.asarray(end, dtype=float))
        delta = end - start
        points = start[..., None, :] + self.fractions[:, None] * delta[..., None, :]  # (..., S, 2)
        gaps = np.linalg.norm(points[..., None, :] - pursuers, axis=-1).min(axis=-1)  # (..., S)
        duration = np.hypot(delta[..., 0], delta[..., 1]) / self.speed
        times = np.asarray(elapsed)[..., None] + self.fractions * duration[..., None]
        return (gaps - self.reach_speed * times).min(axis=-1), elapsed + duration

    def best_run(self, position: np.ndarray, pursuers: np.ndarray) -> np.ndarray:
        """The first point to drive to: the end of the straight run to a goal target, or of a detour's first leg
        (``detour_length`` along one of ``n_headings`` headings, clamped to the arena, then straight to a target),
        whichever run has the largest margin (ties: the first, direct runs before detours)."""
        direct, _ = self.leg(position, self.targets, pursuers)  # (T,)
        vias = np.clip(position + self.detour_length * self.headings, self.low, self.high)  # (V, 2)
        first, arrival = self.leg(position, vias, pursuers)  # (V,)
        second, _ = self.leg(vias[:, None, :], self.targets[None], pursuers, arrival[:, None])  # (V, T)
        detours = np.minimum(first[:, None], second).max(axis=1)  # (V,)
        k = int(np.argmax(np.concatenate([direct, detours])))
        return self.targets[k] if k < len(direct) else vias[k - len(direct)]

    def best_exit(self, position: np.ndarray, exits: np.ndarray, pursuers: np.ndarray, safe: float) -> int:
        """Index of the exit (E, 2) from which the evader, hidden until it gets there, reaches a goal soonest with
        a margin of at least ``safe`` on the open run (the pursuers' reach counted from when it emerges); when no
        exit allows that, the exit whose run has the largest margin."""
        hidden = np.hypot(*(exits - position).T) / self.speed  # (E,)
        margin, run = self.leg(exits[:, None, :], self.targets[None], pursuers)  # (E, T)
        total = hidden[:, None] + run
        ok = margin >= safe
        if ok.any():
            return int(np.unravel_index(np.argmin(np.where(ok, total, np.inf)), total.shape)[0])
        return int(np.unravel_index(np.argmax(margin), margin.shape)[0])
