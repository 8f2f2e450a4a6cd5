"""Coverage rules: the point each pursuer holds while the evader hides in a no-fly zone.

The reference controller (:class:`baselines.reference.ReferencePursuers`) finds the zone ``Z_j`` the evader entered
and its reachable set ``R_j`` (a :class:`Hiding`); a coverage rule turns that and the pursuers' positions into one
target per pursuer.  A rule is one object, built once per controller from the zones' waiting rings
(:class:`WaitingRings`: where a pursuer may wait next to each zone).  What it carries from one step to the next (a
warm start) it forgets in ``reset()``, which the controller calls at the start of every episode and at every step
the evader is not hiding, so a rule's targets depend on the current hiding phase only.

The rules, by their names in :data:`COVERAGE_RULES` (``ReferencePursuers(spec, coverage=name)``):

* ``"area"`` (:class:`AreaCoverage`, the reference's default): the paper's (Sec. III, Algorithm 2): a centroidal
  Voronoi tessellation of ``R_j`` with the uniform density, the Hungarian assignment and Proposition 1's projection.
* ``"minimax"`` (:class:`MinimaxCoverage`, ours, ``reference_minimax``): the spots on the waiting ring that minimise the
  largest distance from the reachable exit points ``dZ_j ∩ R_j`` to the nearest pursuer.
* ``"boundary"`` (:class:`BoundaryLloydCoverage`): Lloyd's iteration in arc length along the waiting ring over the
  ring's points next to the reachable exits.
* ``"goal"`` (:class:`GoalCoverage`, ``reference_goal``): the same iteration with each of those points weighted by
  how soon the evader reaches a goal from its exit (a scenario's ``evader_goals``); ``"boundary"`` without goals.
* ``"entry_hover"`` (:class:`EntryHover`): every pursuer at the ring point nearest the entry.
* ``"uniform_perimeter"`` (:class:`UniformPerimeter`): an even spread along the ring from the point nearest the
  entry.

Every rule's targets lie on the waiting ring or outside it.  With the default rings (the zones dilated by the
planner's clearance, :meth:`WaitingRings.around`) they keep that clearance from the zone; with the zones' own
boundaries (:meth:`WaitingRings.on_boundaries`, the paper's Proposition 1 as written) Algorithm 1 moves them off.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import shapely
from shapely.geometry import LinearRing, Polygon
from shapely.geometry.base import BaseGeometry

from pursuit_env import checks
from pursuit_env.scenario import Scenario, is_disc

from .area_coverage import assign_targets, centroidal_voronoi, project_to_boundary
from .boundary_coverage import ExitCover, boundary_lloyd, emergence_points

__all__ = [
    "COVERAGE_RULES",
    "AreaCoverage",
    "BoundaryLloydCoverage",
    "CoverageRule",
    "EntryHover",
    "GoalCoverage",
    "Hiding",
    "MinimaxCoverage",
    "UniformPerimeter",
    "WaitingRings",
    "exit_weights",
    "goal_times",
    "make_coverage_rule",
]

#: The names :func:`make_coverage_rule` builds (see the module docstring).
COVERAGE_RULES = ("minimax", "boundary", "goal", "area", "entry_hover", "uniform_perimeter")


@dataclass(frozen=True)
class WaitingRings:
    """Where a pursuer may wait next to each zone: on or outside the zone dilated by ``margin``.

    Build it with :meth:`around` from the planner's clearance (Procedure 1's threshold), so that a target on a ring
    keeps that clearance from its zone and Algorithm 1 need not move it off the zone.  The margin is 1.02 times the
    clearance: a ring is a polygon with 8 segments per quarter circle, whose chords cut inside the exact offset curve
    by up to ``1 - cos(pi / 16)``, under 2 % of the margin.

    :ivar zones: the no-fly zones ``Z_j``.
    :ivar margin: metres.
    :ivar admissible: each zone dilated by ``margin`` (the set a pursuer may not enter while it waits).
    :ivar rings: their exteriors, the waiting rings.
    """

    zones: tuple[Polygon, ...]
    margin: float
    admissible: tuple[Polygon, ...]
    rings: tuple[LinearRing, ...]

    @classmethod
    def around(cls, zones: Sequence[Polygon], clearance: float) -> WaitingRings:
        """The rings around ``zones`` for a planner that keeps ``clearance`` metres (> 0) from every zone."""
        margin = 1.02 * checks.number("clearance", clearance, low=0.0, low_open=True)
        admissible = tuple(zone.buffer(margin, quad_segs=8) for zone in zones)
        return cls(tuple(zones), margin, admissible, tuple(region.exterior for region in admissible))

    @classmethod
    def on_boundaries(cls, zones: Sequence[Polygon]) -> WaitingRings:
        """The zones' own boundaries as the rings (margin 0): Proposition 1 as written projects onto ``dZ_j``, and
        Algorithm 1 then moves each target off the zone (steps 5-6 and Procedure 1)."""
        zones = tuple(zones)
        return cls(zones, 0.0, zones, tuple(zone.exterior for zone in zones))


@dataclass(frozen=True)
class Hiding:
    """What the pursuers know of a hiding evader at one step.

    :ivar zone_index: the zone ``Z_j`` it entered, an index into the rings' zones.
    :ivar entry: its last seen point ``e(tau)``, shape (2,).
    :ivar radius: ``v_max (t - tau + lead)``, metres: how far from the entry it can be, ``lead`` seconds ahead.
    :ivar region: the reachable set ``R_j = B(entry, radius) ∩ Z_j`` (positive area).
    """

    zone_index: int
    entry: np.ndarray
    radius: float
    region: BaseGeometry


class CoverageRule:
    """One coverage rule (see the module docstring); subclasses implement ``targets``.  An instance belongs to one
    controller.

    :cvar name: the rule's name in :data:`COVERAGE_RULES` (a rule of one's own may pick any).
    """

    name = ""

    def reset(self) -> None:
        """Forget what the rule carries from step to step (a rule without a warm start has nothing to forget)."""

    def targets(self, positions: np.ndarray, hiding: Hiding) -> tuple[np.ndarray, dict[str, Any]]:
        """``(targets, diagnostics)``: one target per pursuer, shape (n, 2), in the order of ``positions`` (the
        pursuers' positions, shape (n, 2)), and what the overlay draws: ``cells`` (a list of polygons),
        ``centroids`` ((n, 2) or None) and, if the rule has them, ``samples`` (the points covered, (m, 2))."""
        raise NotImplementedError


class _LloydRule(CoverageRule):
    """What the two rules that run Lloyd's iteration share: its caps and the warm start within a hiding phase
    (``generators``: the previous step's result; the pursuers' positions at a phase's first step).

    :param waiting: the zones' waiting rings.
    :param lloyd_iterations: cap on Lloyd iterations per step (>= 1).
    :param lloyd_tol: Lloyd convergence tolerance, metres (> 0).
    """

    def __init__(self, waiting: WaitingRings, lloyd_iterations: int = 50, lloyd_tol: float = 1e-3) -> None:
        self.waiting = waiting
        self.lloyd_iterations = checks.integer("lloyd_iterations", lloyd_iterations, low=1)
        self.lloyd_tol = checks.number("lloyd_tol", lloyd_tol, low=0.0, low_open=True)
        self.reset()

    def reset(self) -> None:
        self.generators: np.ndarray | None = None

    def _start(self, positions: np.ndarray) -> np.ndarray:
        return self.generators if self.generators is not None else positions


class AreaCoverage(_LloydRule):
    """The paper's rule (Sec. III): Algorithm 2 on the uniform density over ``R_j``, warm-started within a hiding
    phase from the previous step's centroids (from the pursuers' positions at its first step), the Hungarian
    assignment of the centroids to the pursuers, and Proposition 1's projection.

    Proposition 1 projects onto the boundary of ``waiting.admissible``: by default the zone dilated by the margin,
    the nearest points a pursuer may actually hold (the proof holds for any closed admissible set); with
    :meth:`WaitingRings.on_boundaries` the zone itself, as the paper writes it, which leaves targets Algorithm 1
    must move again, to the bounding ellipse ``E_Z``.

    :param waiting: the zones' waiting rings.
    :param lloyd_iterations: cap on Lloyd iterations per step (>= 1).
    :param lloyd_tol: Lloyd convergence tolerance, metres (> 0).
    """

    name = "area"

    def targets(self, positions: np.ndarray, hiding: Hiding) -> tuple[np.ndarray, dict[str, Any]]:
        start = self._start(positions)
        centroids, cells = centroidal_voronoi(hiding.region, start, max_iter=self.lloyd_iterations, tol=self.lloyd_tol)
        self.generators = centroids
        ordered = centroids[assign_targets(positions, centroids)]
        return project_to_boundary(self.waiting.admissible[hiding.zone_index], ordered), {"cells": cells, "centroids": ordered}


class MinimaxCoverage(CoverageRule):
    """The worst-case exit: the spots on the waiting ring that minimise the largest distance from the exit points
    (the points of ``dZ_j`` within ``radius`` of the entry, every ``spacing`` metres) to the nearest pursuer, by the
    circumcentre law (:class:`~baselines.boundary_coverage.ExitCover`), then the Hungarian assignment.

    Capture can only happen after the evader crosses ``dZ_j``, and it chooses where: what matters is how far the
    nearest pursuer is from the point where it comes out, and the evader can pick the farthest.  The law is local,
    so every step starts from the zone's whole-boundary placement (``ExitCover.placement``, computed once per zone)
    rather than from the last step's spots: the spots then depend only on the entry and the radius, not on how the
    reachable set grew, and once the whole boundary is reachable they are that placement.

    :param waiting: the zones' waiting rings.
    :param n_pursuers: the number of spots (>= 1).
    :param spacing: arc length between the ring's spots and between the exit points, metres (> 0).
    """

    name = "minimax"

    def __init__(self, waiting: WaitingRings, n_pursuers: int, spacing: float = 0.05) -> None:
        n_pursuers = checks.integer("n_pursuers", n_pursuers, low=1)
        self.waiting = waiting
        pairs = zip(waiting.rings, waiting.zones, strict=True)
        self.covers = [ExitCover(ring, zone.exterior, spacing) for ring, zone in pairs]
        self.placements = [cover.placement(n_pursuers) for cover in self.covers]

    def targets(self, positions: np.ndarray, hiding: Hiding) -> tuple[np.ndarray, dict[str, Any]]:
        k = hiding.zone_index
        spots, exits = self.covers[k].cover(hiding.entry, hiding.radius, self.placements[k], restart=False)
        ordered = spots[assign_targets(positions, spots)]
        return ordered, {"cells": [], "centroids": ordered, "samples": exits}


class BoundaryLloydCoverage(_LloydRule):
    """Lloyd's iteration in arc length along the waiting ring (:func:`~baselines.boundary_coverage.boundary_lloyd`)
    over the ring's points within ``radius + margin`` of the entry (the waiting points next to every exit the evader
    can have reached: Remark 1 with the density of the emergence point), warm-started within a hiding phase from
    the previous step's spots, then the Hungarian assignment.  Over the whole boundary it spreads the pursuers
    evenly in arc length.

    :param waiting: the zones' waiting rings.
    :param lloyd_iterations: cap on Lloyd iterations per step (>= 1).
    :param lloyd_tol: Lloyd convergence tolerance, metres (> 0).
    """

    name = "boundary"

    def weights(self, zone_index: int, arcs: np.ndarray) -> np.ndarray | None:
        """The density on the ring points at arc positions ``arcs`` (m,) around zone ``zone_index``: None, equal
        weights."""
        return None

    def targets(self, positions: np.ndarray, hiding: Hiding) -> tuple[np.ndarray, dict[str, Any]]:
        ring = self.waiting.rings[hiding.zone_index]
        samples, arcs = emergence_points(ring, hiding.entry, hiding.radius + self.waiting.margin)
        weights = self.weights(hiding.zone_index, arcs)
        spots, _ = boundary_lloyd(
            ring, arcs, self._start(positions), max_iter=self.lloyd_iterations, tol=self.lloyd_tol, weights=weights
        )
        self.generators = spots
        ordered = spots[assign_targets(positions, spots)]
        return ordered, {"cells": [], "centroids": ordered, "samples": samples}


class GoalCoverage(BoundaryLloydCoverage):
    """The boundary rule with a density that knows the goals: each ring point next to a reachable exit is weighted
    by :func:`exit_weights` of the evader's time from that exit (the zone-boundary point nearest the ring point) to
    the nearest goal, :func:`goal_times`.  Remark 1 allows any density on what is covered; this one puts the
    pursuers where an escape would be fastest.

    The weight is ``1 / t_goal^2``.  A pursuer that waits ``d`` metres (of ring) from where the evader comes out has
    about ``t_goal`` to reach it before it reaches the goal, so what counts is ``d / t_goal``, the speed it would
    need; the weighted cost ``sum w d^2`` sums the square of that speed over the exits, and Lloyd's iteration lowers
    it.  It is scale-free: only the weights' ratios move the spots, so the evader's speed cancels and there is no
    time constant to choose (``exp(-t_goal / tau)`` would need a ``tau``).

    The weights are tabulated once per zone, every ``spacing`` metres of ring, and read by linear interpolation in
    arc length.  Without goals (or with ``scenario=None``) the weights are None and the rule is
    :class:`BoundaryLloydCoverage`, bit for bit: ``reference_goal`` is then ``reference_lloyd``.

    :param waiting: the zones' waiting rings.
    :param scenario: the world whose ``evader_goals``, ``evader_speed`` and ``dt`` the weights use (a controller
        passes its ``TeamSpec``'s scenario; the goals are part of the map the pursuers know), or None: no goals.
    :param lloyd_iterations: cap on Lloyd iterations per step (>= 1).
    :param lloyd_tol: Lloyd convergence tolerance, metres (> 0).
    :param spacing: arc length between the tabulated weights, metres (> 0).
    """

    name = "goal"

    def __init__(
        self,
        waiting: WaitingRings,
        scenario: Scenario | None,
        lloyd_iterations: int = 50,
        lloyd_tol: float = 1e-3,
        spacing: float = 0.02,
    ) -> None:
        if scenario is not None and not isinstance(scenario, Scenario):
            raise ValueError(f"scenario must be a Scenario or None, got {type(scenario).__name__}")
        spacing = checks.number("spacing", spacing, low=0.0, low_open=True)
        super().__init__(waiting, lloyd_iterations, lloyd_tol)
        self.scenario = scenario if scenario is not None and scenario.evader_goals else None
        self.tables = [] if self.scenario is None else [self._table(k, spacing) for k in range(len(waiting.rings))]

    def _table(self, zone_index: int, spacing: float) -> tuple[np.ndarray, np.ndarray]:
        """``(arcs, weights)`` every ``spacing`` metres along the zone's ring: ``exit_weights`` of the time to a
        goal from each ring point's exit (its nearest point of ``dZ_j``)."""
        ring, boundary = self.waiting.rings[zone_index], self.waiting.zones[zone_index].exterior
        count = max(int(np.ceil(ring.length / spacing)), 3)
        arcs = np.arange(count) * (ring.length / count)
        points = shapely.line_interpolate_point(ring, arcs)
        exits = shapely.line_interpolate_point(boundary, shapely.line_locate_point(boundary, points))
        return arcs, exit_weights(goal_times(shapely.get_coordinates(exits), self.scenario), self.scenario.dt)

    def weights(self, zone_index: int, arcs: np.ndarray) -> np.ndarray | None:
        """The tabulated weights at ``arcs``, linearly interpolated around the ring; None without goals."""
        if self.scenario is None:
            return None
        table_arcs, table_weights = self.tables[zone_index]
        return np.interp(arcs, table_arcs, table_weights, period=self.waiting.rings[zone_index].length)


def goal_times(points: np.ndarray, scenario: Scenario) -> np.ndarray:
    """The evader's time from each point (m, 2) to the nearest of ``scenario.evader_goals``, seconds, shape (m,):
    the straight-line distance to it (exact for a disc, 0 inside a goal) over ``scenario.evader_speed``.

    The straight line, not a route around the zones: the zones bar the pursuers, not the evader, so the segment is
    the evader's shortest way (and part of it may be hidden).  With no goals every time is infinite."""
    p = checks.points("points", points, single=False)
    distance = np.full(len(p), np.inf)
    for goal, region in zip(scenario.evader_goals, scenario.goal_regions, strict=True):
        if is_disc(goal):
            gap = np.maximum(np.hypot(p[:, 0] - goal[0], p[:, 1] - goal[1]) - goal[2], 0.0)
        else:
            gap = shapely.distance(region, shapely.points(p))
        distance = np.minimum(distance, gap)
    return distance / scenario.evader_speed


def exit_weights(times: np.ndarray, dt: float) -> np.ndarray:
    """The goal rule's density, ``1 / max(t, dt)^2`` per time to a goal ``t`` (seconds, shape (m,)): see
    :class:`GoalCoverage` for why.  A time is floored at one step ``dt`` (> 0), since no escape comes sooner than
    the next step, which keeps every weight finite."""
    step = checks.number("dt", dt, low=0.0, low_open=True)
    t = np.asarray(times, dtype=float)
    if t.ndim != 1 or np.isnan(t).any() or (t < 0).any():
        raise ValueError(f"times must have shape (m,) with values >= 0, got shape {t.shape}")
    return 1.0 / np.maximum(t, step) ** 2


class EntryHover(CoverageRule):
    """Every pursuer waits at the point of the waiting ring nearest the entry.

    :param waiting: the zones' waiting rings.
    """

    name = "entry_hover"

    def __init__(self, waiting: WaitingRings) -> None:
        self.waiting = waiting

    def targets(self, positions: np.ndarray, hiding: Hiding) -> tuple[np.ndarray, dict[str, Any]]:
        ring = self.waiting.rings[hiding.zone_index]
        nearest = np.array(shapely.get_coordinates(shapely.shortest_line(ring, shapely.Point(hiding.entry)))[0])
        return np.repeat(nearest[None], len(positions), axis=0), {"cells": [], "centroids": None}


class UniformPerimeter(CoverageRule):
    """The pursuers spread evenly in arc length along the waiting ring, starting at the ring point nearest the
    entry, assigned by the Hungarian algorithm.

    :param waiting: the zones' waiting rings.
    """

    name = "uniform_perimeter"

    def __init__(self, waiting: WaitingRings) -> None:
        self.waiting = waiting

    def targets(self, positions: np.ndarray, hiding: Hiding) -> tuple[np.ndarray, dict[str, Any]]:
        ring = self.waiting.rings[hiding.zone_index]
        n = len(positions)
        start = ring.project(shapely.Point(hiding.entry))
        spots = np.array([ring.interpolate((start + k * ring.length / n) % ring.length).coords[0] for k in range(n)])
        return spots[assign_targets(positions, spots)], {"cells": [], "centroids": None}


def make_coverage_rule(
    name: str,
    waiting: WaitingRings,
    n_pursuers: int,
    lloyd_iterations: int = 50,
    lloyd_tol: float = 1e-3,
    scenario: Scenario | None = None,
) -> CoverageRule:
    """The rule called ``name`` (one of :data:`COVERAGE_RULES`) for ``n_pursuers`` pursuers around ``waiting``;
    ``lloyd_iterations`` and ``lloyd_tol`` go to the rules that run Lloyd's iteration ("area", "boundary", "goal"),
    ``scenario`` (its goals; None: none) to the only rule that reads it, "goal"."""
    name = checks.choice("coverage", name, COVERAGE_RULES)
    if name == "area":
        return AreaCoverage(waiting, lloyd_iterations, lloyd_tol)
    if name == "boundary":
        return BoundaryLloydCoverage(waiting, lloyd_iterations, lloyd_tol)
    if name == "goal":
        return GoalCoverage(waiting, scenario, lloyd_iterations, lloyd_tol)
    if name == "minimax":
        return MinimaxCoverage(waiting, n_pursuers)
    if name == "entry_hover":
        return EntryHover(waiting)
    return UniformPerimeter(waiting)
