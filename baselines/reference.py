"""The paper's strategy as a pursuer controller: ``ReferencePursuers``, with one keyword per deviation from it.

Each step, from the pursuers' observations only:

1. Targets.  Evader visible: every pursuer's target is the evader (Sec. II).  Evader hidden: the zone ``Z_j`` it
   entered (the zone next to its last seen point, :func:`~baselines.area_coverage.hiding_zone`), its reachable set
   ``R_j = B(e(tau), v_max (t - tau)) ∩ Z_j`` (:func:`~baselines.area_coverage.reachable_set`), and the coverage
   rule (a :class:`~baselines.coverage_rules.CoverageRule`): by default the paper's, Algorithm 2 with the uniform
   density on ``R_j``, the Hungarian assignment and Proposition 1's projection.  The other zones stay obstacles.
   If the last seen point is not next to a zone (possible with ``visibility="line_of_sight"``), the target is that
   point.
2. Algorithm 1 with Procedure 1 (``baselines.planner.Planner``) turns each target into a dummy evader ``e_i*`` and
   a safety ellipse ``Q_eps``, the SDP (2).
3. The robust MPC (``baselines.rmpc.RobustMPC``, Theorem 1 + Proposition 2) gives ``u = F x`` for ``x`` = the
   pursuer's state minus the hover point ``(e_i*, h_i, 0)``.

Re-solving, fallbacks and their counts are those of ``baselines.tracking.SafeTracker``.

The defaults are the paper's strategy with the project's engineering choices that keep its guarantee (each gain in
use is certified by Theorem 1 + Proposition 2 for the current state, ellipse and every model of the box): certified
re-solving with the team pool and the shipped library, ellipse reuse, the detour choice on ``E_Z``, the waiting
ring and the input-limit LMI.  Each is a keyword; :data:`LITERAL` sets every one to the paper's choice
(``reference_literal``).  ``docs/paper-map.md`` lists them with their measured effect.

The registered variants (``baselines.PURSUER_POLICIES``), each a ``ReferencePursuers``: :func:`reference_literal`,
:func:`reference_minimax` (the worst-case exit rule, ours), :func:`reference_lloyd`, :func:`reference_goal` (Lloyd
along the ring with the exits weighted by their time to a goal), :func:`entry_hover` and :func:`uniform_perimeter`.
The plain reference is the paper's and uses no goals; only the goal rule reads them (from the spec's scenario).
"""

from __future__ import annotations

import copy
import time
from typing import Any

import numpy as np

from pursuit_env.checks import choice, flag, indices, integer, number
from pursuit_env.team import TeamSpec

from .area_coverage import hiding_zone, reachable_set
from .common import TeamKnowledge, inputs_to_action, read_team
from .coverage_rules import COVERAGE_RULES, CoverageRule, Hiding, WaitingRings, make_coverage_rule
from .tracking import SafeTracker


class ReferencePursuers:
    """The paper's reference strategy for a pursuer team.

    :param spec: the team's :class:`~pursuit_env.team.TeamSpec` (or anything ``TeamSpec.of`` takes: a scenario,
        its name, an env): map, altitudes, limits, agent names, observation layout, nominal model and interval set.

    One keyword per deviation from the paper (the paper's setting in :data:`LITERAL`):

    :param coverage: the coverage rule: a name in ``baselines.coverage_rules.COVERAGE_RULES`` (default ``"area"``,
        the paper's), built around the zones' waiting rings (``"goal"`` with the spec's scenario, for its goals),
        or a :class:`~baselines.coverage_rules.CoverageRule` (used as given; it then belongs to this controller).
    :param lead: seconds ahead the reachable set is taken (>= 0; default 0, the paper's ``R_j(t)``).
    :param resolve: ``"certified"`` (default: keep a solution while its certificate holds, re-solve when it fails)
        or ``"every_step"`` (the paper: a solve every step, no pool or library).
    :param library: certified mode: the ``SolutionLibrary`` tried before a solve (``"default"``: the shipped one when
        it fits the controller; ``None``: none; see ``baselines.solution_library``).
    :param keep_ellipse: reuse the last safety ellipse while it satisfies (2) (default: with ``"certified"``).
    :param detour: Algorithm 1's shortest clear route on ``E_Z`` (True, default) or the literal Procedure 1 (False).
    :param waiting_ring: the rules' targets on the zone dilated by the planner's clearance (True, default) or on the
        zone's boundary, Proposition 1 as written (False).
    :param limit_inputs: the input-limit LMI in Theorem 1 (True, default) or the paper's problem without it.

    Other parameters:

    :param zone_margin: metres (>= 0) by which the controller grows every no-fly zone before it plans, covers and
        waits (``TeamSpec.dilated``; 0, default: the zones as they are).  A margin against what the model of the box
        leaves out (``docs/design.md``, "Beyond the linear model"; ``python -m baselines.identify`` sizes one).

    :param r_min: planner's lower semi-axis bound (m).
    :param r_max: planner's upper semi-axis bound (m).
    :param eps: planner's SDP margin.
    :param max_backoffs: fallback back-off attempts per pursuer and step (>= 0).
    :param lloyd_iterations: cap on Lloyd iterations per step of a rule built by name (>= 1).
    :param lloyd_tol: Lloyd convergence tolerance of a rule built by name (m).
    :param rmpc_options: extra keyword arguments of ``RobustMPC`` (e.g. ``formulation``, ``solver``).
    :param tracker: the low level (default: a ``SafeTracker`` from the arguments above); anything with
        ``reset()``, ``track(states, targets) -> inputs``, ``diagnostics``, ``fallbacks``, ``planner`` and
        ``draw(ax)``.  The tracker's own keywords (``resolve``, ``library``, ``keep_ellipse``, ``detour``,
        ``limit_inputs``) are then ignored.  Only with ``n_worlds=1``.
    :param n_worlds: number of worlds whose teams :meth:`act_worlds` steps at once (>= 1).  Each world has its own
        coverage state and episode; the tracker steps them together (``SafeTracker(n_worlds=...)``), so world
        ``w``'s actions are those a one-world controller computes for it.  ``__call__`` (a dict of observations) is
        the one-world interface.
    """

    name = "reference"

    def __init__(
        self,
        spec: Any,
        coverage: str | CoverageRule = "area",
        lead: float = 0.0,
        resolve: str = "certified",
        library: Any = "default",
        keep_ellipse: bool | None = None,
        detour: bool = True,
        waiting_ring: bool = True,
        limit_inputs: bool = True,
        r_min: float = 0.15,
        r_max: float = 1.0,
        eps: float = 0.05,
        max_backoffs: int = 2,
        lloyd_iterations: int = 50,
        lloyd_tol: float = 1e-3,
        rmpc_options: dict[str, Any] | None = None,
        tracker: Any = None,
        n_worlds: int = 1,
        zone_margin: float = 0.0,
    ) -> None:
        self.spec = spec = TeamSpec.of(spec).dilated(zone_margin)
        self.zone_margin = float(zone_margin)
        self.scenario = s = spec.scenario
        self.names = list(spec.names)
        self.zones = list(spec.zones)
        if isinstance(coverage, CoverageRule) and (not waiting_ring or lloyd_iterations != 50 or lloyd_tol != 1e-3):
            raise ValueError(
                "waiting_ring, lloyd_iterations and lloyd_tol shape a rule built by name; a rule object has its own"
            )
        if not isinstance(coverage, CoverageRule):
            choice("coverage", coverage, COVERAGE_RULES)
        self.lead = number("lead", lead, low=0.0)
        self.waiting_ring = flag("waiting_ring", waiting_ring)
        lloyd_iterations = integer("lloyd_iterations", lloyd_iterations, low=1)
        lloyd_tol = number("lloyd_tol", lloyd_tol, low=0.0, low_open=True)
        self.n_worlds = integer("n_worlds", n_worlds, low=1)
        if tracker is None:
            tracker = SafeTracker(
                s, spec.uncertainty, resolve, r_min, r_max, eps, max_backoffs, rmpc_options,
                keep_ellipse=keep_ellipse, library=library, detour=detour, limit_inputs=limit_inputs,
                n_worlds=self.n_worlds,
            )  # fmt: skip
        elif self.n_worlds != 1:
            raise ValueError("n_worlds must be 1 with a tracker given")
        self.tracker = tracker
        if not isinstance(coverage, CoverageRule):
            if self.waiting_ring:
                waiting = WaitingRings.around(self.zones, self.planner.clearance)
            else:
                waiting = WaitingRings.on_boundaries(self.zones)
            coverage = make_coverage_rule(coverage, waiting, spec.n_pursuers, lloyd_iterations, lloyd_tol, scenario=s)
        self.coverage: CoverageRule = coverage
        #: each world's coverage rule (world 0's is ``coverage``; the others are copies: a rule keeps state)
        self.coverages: list[CoverageRule] = [coverage] + [copy.deepcopy(coverage) for _ in range(self.n_worlds - 1)]
        # how far the evader can be from the zone it entered when last seen: two of its steps and the observation noise
        self.reach = 2 * s.evader_speed * s.dt + 3 * s.observation_noise + 1e-9
        self.reset()

    # ------------------------------------------------------------------ episode state
    def reset(self, worlds: Any = None) -> None:
        """Start a new episode in ``worlds`` (every world by default)."""
        chosen = range(self.n_worlds) if worlds is None else indices("worlds", worlds, self.n_worlds)
        if worlds is None or self.n_worlds == 1:
            self.tracker.reset()  # also a custom tracker's one-world reset()
        else:
            self.tracker.reset(chosen)
        for w in chosen:
            self.coverages[w].reset()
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
        if self.n_worlds != 1:
            raise ValueError(f"this controller steps {self.n_worlds} worlds: call act_worlds(observations)")
        team = read_team(self.spec, observations)
        start = time.perf_counter()
        targets, coverage = self.targets(team)
        coverage_seconds = time.perf_counter() - start
        u = self.tracker.track(team.states, targets)
        self.diagnostics = {"targets": targets, "coverage_seconds": coverage_seconds, **self.tracker.diagnostics, **coverage}
        actions = inputs_to_action(u, self.scenario)
        return {a: actions[i] for i, a in enumerate(self.names)}

    def act_worlds(self, observations: np.ndarray) -> np.ndarray:
        """Actions (W, n, 3), float32, for every world's pursuers from their observations (W, n, obs_dim)."""
        obs = np.asarray(observations, dtype=float)
        expected = (self.n_worlds, len(self.names), self.spec.layout.size)
        if obs.shape != expected:
            raise ValueError(f"observations must have shape {expected} (worlds, pursuers, observation), got {obs.shape}")
        fields = self.spec.layout.split(obs)
        states = fields["own_state"]
        evader = fields["evader_relative"][:, 0] + states[:, 0, :2]  # read_team's arithmetic, for every world at once
        visible = fields["evader_visible"][:, 0, 0] > 0.5
        targets = np.repeat(evader[:, None], len(self.names), axis=1)
        for w in range(self.n_worlds):
            if visible[w]:
                self.coverages[w].reset()  # what targets() does while the evader is seen
                continue
            since = float(fields["time_since_seen"][w, 0, 0])
            team = TeamKnowledge(states[w], evader[w], False, since, {k: v[w] for k, v in fields.items()})
            targets[w] = self.targets(team, w)[0]
        u = self.tracker.track_worlds(states, targets)
        return inputs_to_action(u, self.scenario)

    # ------------------------------------------------------------------ stage 1: targets
    def targets(self, team: TeamKnowledge, world: int = 0) -> tuple[np.ndarray, dict[str, Any]]:
        """Each pursuer's target evader ``e_i(k)``, shape (n, 2), and coverage diagnostics: the evader itself, or
        while it hides in a zone the coverage rule's targets for its reachable set ``lead`` seconds ahead (with
        ``world``'s coverage rule)."""
        rule = self.coverages[world]
        chase = np.repeat(team.evader[None], len(self.names), axis=0), {"cells": [], "centroids": None, "region": None}
        zone_index = None if team.visible else hiding_zone(self.zones, team.evader, self.reach)
        if zone_index is None:
            rule.reset()  # not hiding: the next hiding phase starts afresh
            return chase
        elapsed = team.time_since_seen + self.lead
        region = reachable_set(self.zones[zone_index], team.evader, self.scenario.evader_speed, elapsed)
        if region.is_empty or region.area < 1e-6:
            return chase
        hiding = Hiding(zone_index, team.evader, self.scenario.evader_speed * elapsed, region)
        targets, extra = rule.targets(team.states[:, :2], hiding)
        return targets, {"region": region, "zone_index": zone_index, **extra}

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
        if d.get("samples") is not None:  # the points the rule covers: reachable exits or ring points next to them
            ax.plot(d["samples"][:, 0], d["samples"][:, 1], ".", color="tab:red", ms=1, alpha=0.5)
        if d.get("centroids") is not None:
            ax.plot(d["centroids"][:, 0], d["centroids"][:, 1], "+", color="tab:red", ms=6)
        self.tracker.draw(ax)

    def overlay(self) -> dict[str, Any]:
        """The last step's plan as plain data, for a live view (``pursuit_env.window.Window``): per pursuer its
        ``dummy_evaders`` (n, 2) and ``ellipses`` (the (2, 2) ``Q`` of the safety ellipse ``{p : (p - e*)^T Q (p -
        e*) <= 1}``, or None), and while the evader hides the coverage rule's ``targets`` (n, 2), the ``region`` it
        covers (shapely), its ``cells`` and ``samples`` where the rule has them; ``{}`` before the first step."""
        d = self.diagnostics
        if not d:
            return {}
        shapes = {"dummy_evaders": d.get("dummy_evaders"), "ellipses": d.get("ellipses")}
        if d.get("region") is not None:
            shapes.update(targets=d["targets"], region=d["region"], cells=d.get("cells", []), samples=d.get("samples"))
        return shapes


LITERAL: dict[str, Any] = {
    "coverage": "area",
    "lead": 0.0,
    "resolve": "every_step",
    "library": None,
    "keep_ellipse": False,
    "detour": False,
    "waiting_ring": False,
    "limit_inputs": False,
}
"""Every deviation keyword of :class:`ReferencePursuers` at the paper's setting: the area rule on ``R_j(t)``, the RMPC
and the min-trace SDP (2) solved at every step with no pool, library or kept solution, the literal Procedure 1,
Proposition 1 onto the zone's boundary, no input-limit LMI.  Where the paper is silent the controller keeps its
smallest documented choice: the hiding zone is the one next to the last seen point, the hover point is at the
pursuer's own altitude, the fallbacks are counted and brake in place (``docs/design.md``)."""


def reference_literal(spec: Any, **kwargs: Any) -> ReferencePursuers:
    """The paper's strategy with every deviation off (:data:`LITERAL`); keyword arguments as ``ReferencePursuers``."""
    return ReferencePursuers(spec, **{**LITERAL, **kwargs})


def reference_minimax(spec: Any, **kwargs: Any) -> ReferencePursuers:
    """The reference with the worst-case exit rule on the waiting ring, covering the exits reachable 2 s ahead
    (``coverage="minimax"``, ``lead=2``; ours, see ``docs/design.md``)."""
    return ReferencePursuers(spec, **{"coverage": "minimax", "lead": 2.0, **kwargs})


def reference_lloyd(spec: Any, **kwargs: Any) -> ReferencePursuers:
    """The reference with Lloyd's iteration along the waiting ring over the exits reachable 2 s ahead
    (``coverage="boundary"``, ``lead=2``)."""
    return ReferencePursuers(spec, **{"coverage": "boundary", "lead": 2.0, **kwargs})


def reference_goal(spec: Any, **kwargs: Any) -> ReferencePursuers:
    """The reference with Lloyd's iteration along the waiting ring over the exits reachable 2 s ahead, each weighted
    by the evader's time from it to a goal (``coverage="goal"``, ``lead=2``; ours); ``reference_lloyd`` on a map
    without goals."""
    return ReferencePursuers(spec, **{"coverage": "goal", "lead": 2.0, **kwargs})


def entry_hover(spec: Any, **kwargs: Any) -> ReferencePursuers:
    """The reference with every pursuer waiting at the ring point nearest the entry (``coverage="entry_hover"``)."""
    return ReferencePursuers(spec, **{"coverage": "entry_hover", "lead": 2.0, **kwargs})


def uniform_perimeter(spec: Any, **kwargs: Any) -> ReferencePursuers:
    """The reference with the pursuers spread evenly along the waiting ring (``coverage="uniform_perimeter"``)."""
    return ReferencePursuers(spec, **{"coverage": "uniform_perimeter", "lead": 2.0, **kwargs})
