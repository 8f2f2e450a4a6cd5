"""The paper's strategy as a pursuer controller: ``ReferencePursuers`` and the variants that change one stage.

Each step, from the pursuers' observations only:

1. Targets.  Evader visible: every pursuer's target is the evader (Sec. II).  Evader hidden in zone ``Z_j``
   (the zone nearest its entry point): the reachable set ``R_j = B(e(tau), v_max (t - tau)) ∩ Z_j``, Lloyd's
   iteration to a centroidal Voronoi configuration (Algorithm 2, warm-started from the previous step's result),
   the Hungarian assignment to pursuers, and Proposition 1's projection to the nearest point a pursuer may hold.
   The density Lloyd covers is the ``coverage`` argument (below).  The other zones stay obstacles.  If the last
   seen point is not next to a zone (possible with ``visibility="line_of_sight"``), the target is that point.
2. Algorithm 1 (``baselines.planner.Planner``) turns each target into a dummy evader ``e_i*`` and a safety
   ellipse ``Q_eps``.
3. The robust MPC (``baselines.rmpc.RobustMPC``, Theorem 1 + Proposition 2, with the input limits on) gives
   ``u = F x`` for ``x`` = the pursuer's state minus the hover point ``(e_i*, h_i, 0)``.

Re-solving, fallbacks and their counts are those of ``baselines.tracking.SafeTracker``.

Coverage rule (our decision; README "Reference vs the other coverage rules" has the measurements).  The
paper's Algorithm 2 covers ``R_j`` with the uniform density (``coverage="area"``, registered as
``reference_paper``), then projects the centroids to the boundary.  But capture can only happen after the evader
crosses ``dZ_j``, and it chooses where: what matters is how far the nearest pursuer is from the point where it comes
out.  The default, ``coverage="minimax"``, holds the pursuers on the waiting ring (the zone dilated by the
clearance) where they minimise the largest distance from the reachable exit points ``dZ_j ∩ R_j`` to the nearest
pursuer: the circumcentre law of Cortes and Bullo (2005), the worst-case counterpart of Lloyd's iteration
(``baselines.coverage.boundary_minimax``).  Two choices make it work with pursuers that take seconds to move:

* Every step the law starts from the zone's whole-boundary placement (``ExitCover.placement``: the best worst case
  over the whole boundary, ties to the smallest mean distance), not from the last step's spots.  So the spots
  depend only on the entry point and the elapsed time, and once the whole boundary is reachable they are that
  placement, whatever the history.  The law is local: warm-started from the last step it settles in an optimum
  that depends on how the reachable set grew (from an even spread along the ring of ``paper`` it ends with the
  farthest exit 0.93 m from the nearest pursuer on average over the entries, against 0.90 m for the placement).
* ``lead`` (seconds, ours; default 2): the exits covered are those reachable ``lead`` seconds from now,
  ``B(e(tau), v_max (t - tau + lead))``.  The spots move while the reachable set grows, and the pursuers follow
  them about 0.5 m behind; 2 s ahead is about the time they need to get there.  ``lead=0`` is the paper's
  ``R_j(t)``.

Measured on ``paper`` with worst-case models, the nearest pursuer is closer at emergence than with the even spread
along the boundary (``uniform_perimeter``) against both scripted evaders: ``hide`` (which leaves where the pursuers
are farthest) and ``waypoints`` (which leaves toward a random point).
``coverage="boundary"`` (registered as ``reference_lloyd``) is Lloyd's iteration in arc length along the ring over
the same part of the boundary (Remark 1 with the density of the emergence point, ``baselines.coverage.boundary_lloyd``,
warm-started from the last step): over the whole boundary it spreads the pursuers evenly in arc length.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
import shapely

from pursuit_env.checks import choice, integer, number
from pursuit_env.team import TeamSpec

from .common import TeamKnowledge, inputs_to_action, read_team
from .coverage import (
    ExitCover,
    assign_targets,
    boundary_lloyd,
    centroidal_voronoi,
    emergence_points,
    project_to_boundary,
    reachable_set,
)
from .tracking import SafeTracker

#: The ``coverage`` rules of :class:`ReferencePursuers` (see the module docstring).
COVERAGE_RULES = ("minimax", "boundary", "area")


class ReferencePursuers:
    """The paper's reference strategy for a pursuer team.

    :param spec: the team's :class:`~pursuit_env.team.TeamSpec` (or anything ``TeamSpec.of`` takes: a scenario,
        its name, an env): map, altitudes, limits, agent names, observation layout, nominal model and interval set.
    :param resolve: ``"every_step"`` (the paper) or ``"certified"`` (re-solve only when the certificate fails).
    :param r_min: planner's lower semi-axis bound (m).
    :param r_max: planner's upper semi-axis bound (m).
    :param eps: planner's SDP margin.
    :param max_backoffs: fallback back-off attempts per pursuer and step (>= 0).
    :param lloyd_iterations: cap on Lloyd iterations per step (>= 1).
    :param lloyd_tol: Lloyd convergence tolerance (m).
    :param coverage: ``"minimax"`` (default: the worst-case exit point, see the module docstring), ``"boundary"``
        (Lloyd on the emergence density) or ``"area"`` (the paper's uniform density on ``R_j``).
    :param lead: seconds ahead the reachable set is taken (>= 0; default 2, see the module docstring; 0 is the
        paper's ``R_j(t)``).
    :param rmpc_options: extra keyword arguments of ``RobustMPC`` (e.g. ``formulation``, ``solver``).
    :param library: certified mode: the ``SolutionLibrary`` tried before a solve (``"default"``: the shipped one when
        it fits the controller; ``None``: none; see ``baselines.solution_library``).
    :param tracker: the low level (default: a ``SafeTracker`` from the arguments above); anything with
        ``reset()``, ``track(states, targets) -> inputs``, ``diagnostics``, ``fallbacks`` and ``draw(ax)``.
    """

    name = "reference"

    def __init__(
        self,
        spec: Any,
        resolve: str = "certified",
        r_min: float = 0.15,
        r_max: float = 1.0,
        eps: float = 0.05,
        max_backoffs: int = 2,
        lloyd_iterations: int = 50,
        lloyd_tol: float = 1e-3,
        coverage: str = "minimax",
        lead: float = 2.0,
        rmpc_options: dict[str, Any] | None = None,
        library: Any = "default",
        tracker: Any = None,
    ) -> None:
        self.spec = spec = TeamSpec.of(spec)
        self.scenario = s = spec.scenario
        self.names = list(spec.names)
        self.zones = list(spec.zones)
        self.coverage = choice("coverage", coverage, COVERAGE_RULES)
        self.lead = number("lead", lead, low=0.0)
        self.lloyd_iterations = integer("lloyd_iterations", lloyd_iterations, low=1)
        self.lloyd_tol = number("lloyd_tol", lloyd_tol, low=0.0, low_open=True)
        if tracker is None:
            tracker = SafeTracker(s, spec.uncertainty, resolve, r_min, r_max, eps, max_backoffs, rmpc_options, library=library)
        self.tracker = tracker
        # Where a pursuer may wait: outside each zone dilated by the planner's clearance (Procedure 1's threshold).
        self.margin = 1.02 * self.planner.clearance
        self.admissible = [zone.buffer(self.margin, quad_segs=8) for zone in self.zones]
        self.rings = [zone.exterior for zone in self.admissible]  # the waiting rings
        # "minimax": per zone, the waiting spots and exit points every 5 cm and the distances between them, once
        self.exit_covers = [ExitCover(r, z.exterior, spacing=0.05) for r, z in zip(self.rings, self.zones, strict=True)]
        # "minimax": each zone's whole-boundary placement, where every step's law starts
        self.placements = [cover.placement(len(self.names)) for cover in self.exit_covers] if coverage == "minimax" else []
        self.reset()

    # ------------------------------------------------------------------ episode state
    def reset(self) -> None:
        self.tracker.reset()
        self.generators: np.ndarray | None = None
        self.diagnostics: dict[str, Any] = {}

    @property
    def planner(self):
        return self.tracker.planner

    @property
    def rmpc(self):
        return self.tracker.rmpc

    @property
    def fallbacks(self) -> dict[str, int]:
        return self.tracker.fallbacks

    @property
    def fallback_count(self) -> int:
        return self.tracker.fallback_count

    @property
    def solves(self) -> int:
        return self.tracker.solves

    # ------------------------------------------------------------------ one step
    def __call__(self, observations: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        team = read_team(self.spec, observations)
        start = time.perf_counter()
        targets, coverage = self.targets(team)
        coverage_seconds = time.perf_counter() - start
        u = self.tracker.track(team.states, targets)
        self.diagnostics = {"targets": targets, "coverage_seconds": coverage_seconds, **self.tracker.diagnostics, **coverage}
        actions = inputs_to_action(u, self.scenario)
        return {a: actions[i] for i, a in enumerate(self.names)}

    # ------------------------------------------------------------------ stage 1: targets
    def targets(self, team: TeamKnowledge) -> tuple[np.ndarray, dict[str, Any]]:
        """Each pursuer's target evader ``e_i(k)``, shape (n, 2), and coverage diagnostics."""
        chase = np.repeat(team.evader[None], len(self.names), axis=0), {"cells": [], "centroids": None, "region": None}
        zone_index = None if team.visible or not self.zones else self._hiding_zone(team.evader)
        if zone_index is None:
            self.generators = None
            return chase
        elapsed = team.time_since_seen + self.lead
        region = reachable_set(self.zones[zone_index], team.evader, self.scenario.evader_speed, elapsed)
        if region.is_empty or region.area < 1e-6:
            return chase
        targets, extra = self.hiding_targets(team, zone_index, region)
        return targets, {"region": region, "zone_index": zone_index, **extra}

    def hiding_targets(self, team: TeamKnowledge, zone_index: int, region: Any) -> tuple[np.ndarray, dict[str, Any]]:
        """Algorithm 2 + Hungarian + Proposition 1 for the ``coverage`` rule (override to change the rule).

        ``"minimax"``: :func:`~baselines.coverage.boundary_minimax` of the exit points, the points of the zone's
        boundary within ``v_max (t - tau + lead)`` of the entry (:func:`~baselines.coverage.emergence_points` on
        ``dZ_j``, every 5 cm), with the pursuers' spots on the waiting ring (below), through the zone's
        :class:`~baselines.coverage.ExitCover`, started from its whole-boundary ``placement`` (``self.placements``,
        computed once, so the spots depend on the entry and the elapsed time only).

        ``"area"``: Lloyd on ``region``, then Proposition 1 projects onto the boundary of
        ``self.admissible[zone_index]``, the zone dilated by the planner's clearance: the nearest points a pursuer
        may actually hold (the proof applies to any closed admissible set).  Projecting onto the
        zone itself would leave targets Algorithm 1 must move again, to the bounding ellipse ``E_Z``.

        ``"boundary"``: :func:`~baselines.coverage.boundary_lloyd` on that same ring, over its points within
        ``v_max (t - tau + lead) + margin`` of the entry (:func:`~baselines.coverage.emergence_points`).

        :param zone_index: the zone ``Z_j`` the evader hides in.
        :param region: the reachable set ``R_j`` (``lead`` seconds ahead).
        """
        positions = team.states[:, :2]
        if self.coverage == "minimax":
            radius = self.scenario.evader_speed * (team.time_since_seen + self.lead)
            start = self.placements[zone_index]
            spots, exits = self.exit_covers[zone_index].cover(team.evader, radius, start, restart=False)
            assignment = assign_targets(positions, spots)
            return spots[assignment], {"cells": [], "centroids": spots[assignment], "samples": exits}
        start = self.generators if self.generators is not None else positions
        if self.coverage == "boundary":
            ring = self.rings[zone_index]
            radius = self.scenario.evader_speed * (team.time_since_seen + self.lead) + self.margin
            samples, arcs = emergence_points(ring, team.evader, radius)
            spots, _ = boundary_lloyd(ring, arcs, start, max_iter=self.lloyd_iterations, tol=self.lloyd_tol)
            self.generators = spots
            assignment = assign_targets(positions, spots)
            return spots[assignment], {"cells": [], "centroids": spots[assignment], "samples": samples}
        centroids, cells = centroidal_voronoi(region, start, max_iter=self.lloyd_iterations, tol=self.lloyd_tol)
        self.generators = centroids
        assignment = assign_targets(positions, centroids)
        ordered = centroids[assignment]
        return project_to_boundary(self.admissible[zone_index], ordered), {"cells": cells, "centroids": ordered}

    def _hiding_zone(self, entry: np.ndarray) -> int | None:
        """The zone the evader entered: the nearest to its last seen point, if within two evader steps (plus the
        observation noise); else None."""
        point = shapely.Point(entry)
        distances = np.array([zone.distance(point) for zone in self.zones])
        k = int(np.argmin(distances))
        reach = 2 * self.scenario.evader_speed * self.scenario.dt + 3 * self.scenario.observation_noise + 1e-9
        return k if distances[k] <= reach else None

    # ------------------------------------------------------------------ overlay for the renderer
    def draw(self, ax: Any) -> None:
        """Draw the last step's cells, targets and safety ellipses on matplotlib axes ``ax``."""
        d = self.diagnostics
        if not d:
            return
        for cell in d.get("cells", []):
            for part in getattr(cell, "geoms", [cell]):
                if part.geom_type == "Polygon" and not part.is_empty:
                    xy = np.asarray(part.exterior.coords)
                    ax.plot(xy[:, 0], xy[:, 1], "-", color="tab:red", lw=0.6, alpha=0.7)
        if d.get("samples") is not None:  # the reachable exits ("minimax") or ring points next to them ("boundary")
            ax.plot(d["samples"][:, 0], d["samples"][:, 1], ".", color="tab:red", ms=1, alpha=0.5)
        if d.get("centroids") is not None:
            ax.plot(d["centroids"][:, 0], d["centroids"][:, 1], "+", color="tab:red", ms=6)
        self.tracker.draw(ax)


class EntryHoverPursuers(ReferencePursuers):
    """While the evader hides, every pursuer waits at the boundary point nearest the entry point (the rest as the
    reference)."""

    name = "entry_hover"

    def hiding_targets(self, team: TeamKnowledge, zone_index: int, region: Any) -> tuple[np.ndarray, dict[str, Any]]:
        ring = self.admissible[zone_index].exterior
        nearest = np.array(shapely.get_coordinates(shapely.shortest_line(ring, shapely.Point(team.evader)))[0])
        return np.repeat(nearest[None], len(self.names), axis=0), {"cells": [], "centroids": None}


class UniformPerimeterPursuers(ReferencePursuers):
    """While the evader hides, the pursuers spread evenly along the zone's boundary (starting at the point nearest
    the entry), assigned by the Hungarian algorithm (the rest as the reference)."""

    name = "uniform_perimeter"

    def hiding_targets(self, team: TeamKnowledge, zone_index: int, region: Any) -> tuple[np.ndarray, dict[str, Any]]:
        ring = self.admissible[zone_index].exterior
        n = len(self.names)
        start = ring.project(shapely.Point(team.evader))
        spots = np.array([ring.interpolate((start + k * ring.length / n) % ring.length).coords[0] for k in range(n)])
        ordered = spots[assign_targets(team.states[:, :2], spots)]
        return ordered, {"cells": [], "centroids": None}


class LloydReferencePursuers(ReferencePursuers):
    """The reference with Lloyd's iteration along the waiting ring (``coverage="boundary"``), the rest as the
    reference."""

    name = "reference_lloyd"

    def __init__(self, spec: Any, **kwargs: Any) -> None:
        kwargs.setdefault("coverage", "boundary")
        super().__init__(spec, **kwargs)


class PaperReferencePursuers(ReferencePursuers):
    """The reference with the paper's coverage exactly: Algorithm 2 on the uniform density over ``R_j(t)``
    (``coverage="area"``, ``lead=0``), the rest as the reference."""

    name = "reference_paper"

    def __init__(self, spec: Any, **kwargs: Any) -> None:
        kwargs.setdefault("coverage", "area")
        kwargs.setdefault("lead", 0.0)
        super().__init__(spec, **kwargs)
