"""Scripted evaders: policies that map the evader's observation to its action.

An evader policy is any callable ``policy(observation) -> action`` (observation: the evader's float32 vector,
action: shape (2,), norm clipped to 1).  If it also has ``reset(scenario, rng)``, the env calls it at every reset
with the scenario and a ``numpy.random.Generator`` derived from the env's seed, so scripted episodes are
reproducible.  A trained SB3 model fits the same shape (``lambda obs: model.predict(obs, deterministic=True)[0]``).

Built-ins (``EVADER_POLICIES``):

- ``waypoints``: a path planned at reset that alternates points inside zones (where it dwells 3-10 s) with points
  in free space, like the paper's first experiment; it loops when the path ends.
- ``random``: full speed on a heading that changes at random (on average every 4 s) and when a wall stops it.
- ``flee``: away from the pursuers (closer ones weigh more) and from the walls; when a pursuer comes within
  ``chase_distance`` it runs into the nearest zone and stays there until every pursuer is 1.5 times that far.
- ``hide``: drives into the nearest zone, waits 5-20 s, and leaves through the boundary point farthest from the
  pursuers, runs away for 3-10 s, then hides again.
- ``dash`` (reach-avoid): every step, the run to a goal with the largest margin against the pursuers' reach
  (``goal_runs.GoalRuns.best_run``: straight to a goal, or by a 1 m detour on one of 16 headings).
- ``hide_dash`` (reach-avoid): drives into the nearest zone, waits 3-10 s, leaves by the exit point from which a goal
  is reached soonest with a safe margin given where the pursuers are (``GoalRuns.best_exit``), then runs as ``dash``.
  With goals but no zone it is ``dash``.

Without goals ``dash`` is ``flee`` and ``hide_dash`` is ``hide``, to the bit.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import shapely
from shapely.geometry import Polygon
from shapely.ops import polylabel

from .geometry import ZoneMap
from .goal_runs import GoalRuns
from .observations import evader_layout
from .scenario import Scenario

EvaderPolicy = Callable[[np.ndarray], np.ndarray]


class ScriptedEvader:
    """Base class: keeps the scenario, the generator and the parsed observation; subclasses implement ``act``."""

    def reset(self, scenario: Scenario, rng: np.random.Generator) -> None:
        self.scenario = scenario
        self.rng = rng
        self.layout = evader_layout(scenario)
        self.zones = ZoneMap(scenario.polygons, scenario.sensor_range)
        self.step_length = scenario.evader_speed * scenario.dt

    def __call__(self, observation: np.ndarray) -> np.ndarray:
        if not hasattr(self, "scenario"):
            raise RuntimeError(f"{type(self).__name__}.reset(scenario, rng) must be called before use")
        fields = self.layout.split(np.asarray(observation, dtype=float))
        position = fields["own_position"]
        pursuers = fields["pursuers"].reshape(-1, 6)[:, :2] + position
        return np.asarray(self.act(position, pursuers), dtype=np.float32)

    def act(self, position: np.ndarray, pursuers: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    # -------------------------------------------------------------- helpers shared by the built-ins
    def toward(self, position: np.ndarray, target: np.ndarray) -> np.ndarray:
        """Action that moves to ``target`` at full speed without overshooting it."""
        delta = np.asarray(target) - position
        distance = float(np.hypot(*delta))
        if distance < 1e-9:
            return np.zeros(2)
        return delta / distance * min(1.0, distance / self.step_length)

    def away(self, position: np.ndarray, pursuers: np.ndarray) -> np.ndarray:
        """Unit direction away from the pursuers (weights 1/d^2) and from walls closer than 0.5 m."""
        rel = position - pursuers
        d2 = np.maximum(np.einsum("ij,ij->i", rel, rel), 1e-6)
        push = (rel / d2[:, None]).sum(axis=0)
        xmin, ymin, xmax, ymax = self.scenario.arena
        margin = 0.5
        for distance, direction in (
            (position[0] - xmin, (1.0, 0.0)),
            (xmax - position[0], (-1.0, 0.0)),
            (position[1] - ymin, (0.0, 1.0)),
            (ymax - position[1], (0.0, -1.0)),
        ):
            if distance < margin:
                push = push + np.array(direction) * (margin - distance) / margin * np.linalg.norm(push) * 2
        norm = float(np.hypot(*push))
        return push / norm if norm > 1e-9 else np.zeros(2)

    def interior_point(self, zone: int) -> np.ndarray:
        """The zone's pole of inaccessibility (the interior point farthest from its edges)."""
        return np.array(polylabel(self.scenario.polygons[zone], tolerance=0.01).coords[0])

    def random_point_in(self, polygon: Polygon) -> np.ndarray:
        xmin, ymin, xmax, ymax = polygon.bounds
        for _ in range(1000):
            p = self.rng.uniform((xmin, ymin), (xmax, ymax))
            if shapely.contains_xy(polygon, *p):
                return p
        return np.array(polygon.representative_point().coords[0])

    def random_free_point(self, clearance: float = 0.3) -> np.ndarray:
        xmin, ymin, xmax, ymax = self.scenario.arena
        for _ in range(1000):
            p = self.rng.uniform((xmin + 0.2, ymin + 0.2), (xmax - 0.2, ymax - 0.2))
            if self.zones.nearest_boundary(p)[1] >= clearance:
                return p
        return np.array(self.scenario.arena[:2]) + 0.2

    def nearest_zone(self, position: np.ndarray) -> int:
        return int(np.argmin([poly.distance(shapely.Point(position)) for poly in self.scenario.polygons]))


class RandomEvader(ScriptedEvader):
    mean_turn_time = 4.0

    def reset(self, scenario: Scenario, rng: np.random.Generator) -> None:
        super().reset(scenario, rng)
        self.heading = rng.uniform(0, 2 * np.pi)
        self.previous: np.ndarray | None = None

    def act(self, position: np.ndarray, pursuers: np.ndarray) -> np.ndarray:
        stuck = self.previous is not None and np.hypot(*(position - self.previous)) < 0.5 * self.step_length
        if stuck or self.rng.random() < self.scenario.dt / self.mean_turn_time:
            self.heading = self.rng.uniform(0, 2 * np.pi)
        self.previous = position.copy()
        return np.array([np.cos(self.heading), np.sin(self.heading)])


class WaypointEvader(ScriptedEvader):
    n_legs = 8

    def reset(self, scenario: Scenario, rng: np.random.Generator) -> None:
        super().reset(scenario, rng)
        self.path: list[tuple[np.ndarray, int]] = []  # (point, dwell steps)
        for leg in range(self.n_legs):
            if scenario.polygons and leg % 2 == 0:
                zone = scenario.polygons[int(rng.integers(len(scenario.polygons)))]
                dwell = int(rng.uniform(3.0, 10.0) / scenario.dt)
                self.path.append((self.random_point_in(zone), dwell))
            else:
                self.path.append((self.random_free_point(), 0))
        self.leg = 0
        self.dwell_left: int | None = None

    def act(self, position: np.ndarray, pursuers: np.ndarray) -> np.ndarray:
        target, dwell = self.path[self.leg]
        if np.hypot(*(target - position)) > 1e-6:
            return self.toward(position, target)
        if self.dwell_left is None:
            self.dwell_left = dwell
        if self.dwell_left > 0:
            self.dwell_left -= 1
            return np.zeros(2)
        self.dwell_left = None
        self.leg = (self.leg + 1) % len(self.path)
        return self.toward(position, self.path[self.leg][0])


class FleeEvader(ScriptedEvader):
    chase_distance = 1.0

    def reset(self, scenario: Scenario, rng: np.random.Generator) -> None:
        super().reset(scenario, rng)
        self.sheltering = False

    def act(self, position: np.ndarray, pursuers: np.ndarray) -> np.ndarray:
        nearest = float(np.min(np.hypot(*(pursuers - position).T)))
        if not self.scenario.polygons:
            return self.away(position, pursuers)
        inside = bool(self.zones.inside(position))
        if inside and nearest > 1.5 * self.chase_distance:
            self.sheltering = False
        elif nearest < self.chase_distance:
            self.sheltering = True
        if not self.sheltering:
            return self.away(position, pursuers)
        if inside:
            return self.toward(position, self.interior_point(self.zones.zone_index(position)))
        zone = self.nearest_zone(position)
        return self.toward(position, self.interior_point(zone))


class HideEvader(ScriptedEvader):
    def reset(self, scenario: Scenario, rng: np.random.Generator) -> None:
        super().reset(scenario, rng)
        self.phase = "enter"
        self.countdown = 0
        self.target: np.ndarray | None = None
        self.zone = -1

    def act(self, position: np.ndarray, pursuers: np.ndarray) -> np.ndarray:
        if not self.scenario.polygons:
            return self.away(position, pursuers)
        if self.phase == "enter":
            if self.target is None:
                self.zone = self.nearest_zone(position)
                self.target = self.interior_point(self.zone)
            if np.hypot(*(self.target - position)) < 1e-6:
                self.phase, self.countdown = "wait", int(self.rng.uniform(5.0, 20.0) / self.scenario.dt)
            else:
                return self.toward(position, self.target)
        if self.phase == "wait":
            if self.countdown > 0:
                self.countdown -= 1
                return np.zeros(2)
            self.phase, self.target = "exit", self._exit_point(pursuers)
        if self.phase == "exit":
            if np.hypot(*(self.target - position)) > 1e-6:
                return self.toward(position, self.target)
            self.phase, self.countdown = "run", int(self.rng.uniform(3.0, 10.0) / self.scenario.dt)
        if self.countdown > 0:  # run
            self.countdown -= 1
            return self.away(position, pursuers)
        self.phase, self.target = "enter", None
        return self.act(position, pursuers)

    def _exit_point(self, pursuers: np.ndarray) -> np.ndarray:
        """A point 0.4 m outside the boundary point of the current zone farthest from every pursuer."""
        zone = self.scenario.polygons[self.zone]
        boundary = zone.exterior
        samples = np.array([boundary.interpolate(d).coords[0] for d in np.arange(0.0, boundary.length, 0.1)])
        clearance = np.min(np.linalg.norm(samples[:, None, :] - pursuers[None], axis=-1), axis=1)
        best = samples[int(np.argmax(clearance))]
        outward = best - self.interior_point(self.zone)
        outward /= max(float(np.hypot(*outward)), 1e-9)
        xmin, ymin, xmax, ymax = self.scenario.arena
        return np.clip(best + 0.4 * outward, (xmin, ymin), (xmax, ymax))


class DashEvader(FleeEvader):
    """Runs for a goal along the run with the largest margin against the pursuers' reach; ``flee`` without goals."""

    def reset(self, scenario: Scenario, rng: np.random.Generator) -> None:
        super().reset(scenario, rng)
        self.runs = GoalRuns(scenario) if scenario.evader_goals else None

    def act(self, position: np.ndarray, pursuers: np.ndarray) -> np.ndarray:
        if self.runs is None:
            return super().act(position, pursuers)
        return self.toward(position, self.runs.best_run(position, pursuers))


class HideDashEvader(HideEvader):
    """Hides in the nearest zone, waits, leaves by the exit that reaches a goal soonest given the pursuers, then
    runs as ``dash``; ``hide`` without goals."""

    wait_range = (3.0, 10.0)  # s
    exit_offset = 0.05  # m outside the boundary
    safe_margin = 0.3  # m: an exit's run keeps this margin against the pursuers' reach, if any exit's can

    def reset(self, scenario: Scenario, rng: np.random.Generator) -> None:
        super().reset(scenario, rng)
        self.runs = GoalRuns(scenario) if scenario.evader_goals else None

    def act(self, position: np.ndarray, pursuers: np.ndarray) -> np.ndarray:
        if self.runs is None:
            return super().act(position, pursuers)
        if not self.scenario.polygons or self.phase == "dash":
            return self.toward(position, self.runs.best_run(position, pursuers))
        if self.phase == "enter":
            if self.target is None:
                self.zone = self.nearest_zone(position)
                self.target = self.interior_point(self.zone)
            if np.hypot(*(self.target - position)) >= 1e-6:
                return self.toward(position, self.target)
            self.phase, self.countdown = "wait", int(self.rng.uniform(*self.wait_range) / self.scenario.dt)
        if self.phase == "wait":
            if self.countdown > 0:
                self.countdown -= 1
                return np.zeros(2)
            self.phase, self.target = "exit", self._goal_exit(position, pursuers)
        if np.hypot(*(self.target - position)) >= 1e-6:  # exit
            return self.toward(position, self.target)
        self.phase = "dash"
        return self.act(position, pursuers)

    def _goal_exit(self, position: np.ndarray, pursuers: np.ndarray) -> np.ndarray:
        """The exit point: a boundary point of the current zone (every 0.1 m) moved ``exit_offset`` outward from the
        zone's pole, in free space, chosen by ``GoalRuns.best_exit``."""
        boundary = self.scenario.polygons[self.zone].exterior
        samples = shapely.get_coordinates(shapely.line_interpolate_point(boundary, np.arange(0.0, boundary.length, 0.1)))
        outward = samples - self.interior_point(self.zone)
        outward /= np.maximum(np.hypot(*outward.T), 1e-9)[:, None]
        low, high = np.array(self.scenario.arena[:2]), np.array(self.scenario.arena[2:])
        exits = np.clip(samples + self.exit_offset * outward, low, high)
        free = ~self.zones.inside(exits)
        exits = exits[free] if free.any() else exits
        return exits[self.runs.best_exit(position, exits, pursuers, self.safe_margin)]


EVADER_POLICIES: dict[str, type[ScriptedEvader]] = {
    "waypoints": WaypointEvader,
    "random": RandomEvader,
    "flee": FleeEvader,
    "hide": HideEvader,
    "dash": DashEvader,
    "hide_dash": HideDashEvader,
}


def make_evader_policy(spec: str | EvaderPolicy | Any) -> EvaderPolicy:
    """A built-in evader by name, or a user callable returned as is."""
    if isinstance(spec, str):
        if spec not in EVADER_POLICIES:
            raise ValueError(f"evader_policy must be one of {sorted(EVADER_POLICIES)} or a callable, got {spec!r}")
        return EVADER_POLICIES[spec]()
    if callable(spec):
        return spec
    raise ValueError(f"evader_policy must be one of {sorted(EVADER_POLICIES)} or a callable, got {type(spec).__name__}")
