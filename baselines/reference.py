"""The paper's strategy as a pursuer controller: ``ReferencePursuers`` and the variants that change one stage.

Each step, from the pursuers' observations only:

1. Targets.  Evader visible: every pursuer's target is the evader (Sec. II).  Evader hidden in zone ``Z_j``
   (the zone nearest its entry point): the reachable set ``R_j = B(e(tau), v_max (t - tau)) ∩ Z_j``, Lloyd's
   iteration to a centroidal Voronoi tessellation of it (Algorithm 2, warm-started from the previous step's
   centroids), the Hungarian assignment of centroids to pursuers, and each centroid projected to the nearest point
   of ``dZ_j`` (Proposition 1).  The other zones stay obstacles.  If the last seen point is not next to a zone
   (possible with ``visibility="line_of_sight"``), the target is that point.
2. Algorithm 1 (``baselines.planner.Planner``) turns each target into a dummy evader ``e_i*`` and a safety
   ellipse ``Q_eps``.
3. The robust MPC (``baselines.rmpc.RobustMPC``, Theorem 1 + Proposition 2, with the input limits on) gives
   ``u = F x`` for ``x`` = the pursuer's state minus the hover point ``(e_i*, h_i, 0)``.

Re-solving (``resolve=``): ``"every_step"`` solves the RMPC at every step, as the paper does.
``"certified"`` keeps a pursuer's last solution while its certificate still holds for the new state and safety
ellipse (``RobustMPC.certificate_holds``: ``x^T Q^-1 x <= 1`` and Proposition 2's output condition at every model
of the box, microseconds of linear algebra) and re-solves only when it fails.  The guarantee is the same: the gain
in use is always certified for the current state, ellipse and every model in the set.

Fallbacks, counted per episode in ``fallback_count`` (and by kind in ``fallbacks``) and never NaN:

1. ``previous_gain``: the RMPC failed; the pursuer's last feasible gain, if its certificate holds now;
2. ``backoff``: else Algorithm 1's back-off: the dummy evader moves toward the pursuer
   (``e* <- theta_p p + (1 - theta_p) e*``, as step 21), a new safety ellipse, a new solve; up to ``max_backoffs``;
3. ``hover``: else brake to a stop where it is, with the nominal LQR gain on velocity and altitude (saturated),
   which has no certificate but commands zero horizontal target offset.
``planner``: Algorithm 1 itself used a fallback (``PlanResult.fallback``); counted too.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
import scipy.linalg as sla
import shapely

from .common import TeamKnowledge, input_limits, inputs_to_action, pursuer_names, read_team
from .coverage import assign_targets, centroidal_voronoi, project_to_boundary, reachable_set
from .planner import Planner, PlanResult
from .rmpc import RMPCResult, RobustMPC, default_weights

RESOLVE_MODES = ("every_step", "certified")
FALLBACK_KINDS = ("planner", "previous_gain", "backoff", "hover")


class ReferencePursuers:
    """The paper's reference strategy for all pursuers of ``env``.

    :param env: the env; read are its scenario (map, altitudes, limits), agent names, observation layout and
        ``pursuer_uncertainty`` (nominal model and interval set) -- never its ground truth.
    :param resolve: ``"every_step"`` (the paper) or ``"certified"`` (re-solve only when the certificate fails).
    :param r_min: planner's lower semi-axis bound (m).
    :param r_max: planner's upper semi-axis bound (m).
    :param eps: planner's SDP margin.
    :param max_backoffs: fallback back-off attempts per pursuer and step (>= 0).
    :param lloyd_iterations: cap on Lloyd iterations per step (>= 1).
    :param lloyd_tol: Lloyd convergence tolerance (m).
    :param rmpc_options: extra keyword arguments of ``RobustMPC`` (e.g. ``formulation``, ``solver``).
    """

    name = "reference"

    def __init__(
        self,
        env: Any,
        resolve: str = "certified",
        r_min: float = 0.15,
        r_max: float = 1.0,
        eps: float = 0.05,
        max_backoffs: int = 2,
        lloyd_iterations: int = 50,
        lloyd_tol: float = 1e-3,
        rmpc_options: dict[str, Any] | None = None,
    ) -> None:
        if resolve not in RESOLVE_MODES:
            raise ValueError(f"resolve must be one of {RESOLVE_MODES}, got {resolve!r}")
        if isinstance(max_backoffs, bool) or not isinstance(max_backoffs, int) or max_backoffs < 0:
            raise ValueError(f"max_backoffs must be an integer >= 0, got {max_backoffs!r}")
        self.env = env
        self.scenario = s = env.unwrapped.scenario
        self.names = pursuer_names(env)
        self.zones = list(s.polygons)
        self.altitudes = s.altitudes
        self.resolve = resolve
        self.max_backoffs = max_backoffs
        self.lloyd_iterations = lloyd_iterations
        self.lloyd_tol = lloyd_tol
        self.planner = Planner(self.zones, r_min=r_min, r_max=r_max, eps=eps)
        self.theta_p = self.planner.theta_p
        uncertainty = env.unwrapped.pursuer_uncertainty
        state_weight, input_weight = default_weights()
        self.limits = input_limits(s)
        self.rmpc = RobustMPC.from_uncertainty(
            uncertainty, state_weight, input_weight, input_limits=self.limits, **(rmpc_options or {})
        )
        P = sla.solve_discrete_are(uncertainty.A, uncertainty.B, state_weight, input_weight)
        BtP = uncertainty.B.T @ P
        self.lqr_gain = -np.linalg.solve(input_weight + BtP @ uncertainty.B, BtP @ uncertainty.A)
        self.reset()

    # ------------------------------------------------------------------ episode state
    def reset(self) -> None:
        n = len(self.names)
        self.previous: list[RMPCResult | None] = [None] * n
        self.generators: np.ndarray | None = None
        self.fallbacks = dict.fromkeys(FALLBACK_KINDS, 0)
        self.solves = 0
        self.diagnostics: dict[str, Any] = {}

    @property
    def fallback_count(self) -> int:
        return int(sum(self.fallbacks.values()))

    # ------------------------------------------------------------------ one step
    def __call__(self, observations: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        team = read_team(self.env, observations)
        t0 = time.perf_counter()
        targets, coverage = self.targets(team)
        t1 = time.perf_counter()
        n = len(self.names)
        u = np.zeros((n, 3))
        plans: list[PlanResult] = []
        gammas = np.full(n, np.nan)
        solve_seconds = np.zeros(n)
        plan_seconds = np.zeros(n)
        solved = np.zeros(n, dtype=bool)
        for i in range(n):
            ts = time.perf_counter()
            plan = self.planner.plan(team.states[i, :2], targets[i])
            plan_seconds[i] = time.perf_counter() - ts
            if plan.fallback is not None:
                self.fallbacks["planner"] += 1
            u[i], plan, result, solved[i], solve_seconds[i] = self._control(i, team.states[i], plan)
            plans.append(plan)
            gammas[i] = result.gamma if result is not None else np.nan
        self.diagnostics = {
            "targets": targets,
            "dummy_evaders": np.array([p.target for p in plans]),
            "ellipses": [p.Q for p in plans],
            "gamma": gammas,
            "solved": solved,
            "coverage_seconds": t1 - t0,
            "plan_seconds": plan_seconds,
            "rmpc_seconds": solve_seconds,
            "fallbacks": dict(self.fallbacks),
            **coverage,
        }
        actions = inputs_to_action(u, self.scenario)
        return {a: actions[i] for i, a in enumerate(self.names)}

    # ------------------------------------------------------------------ stage 1: targets
    def targets(self, team: TeamKnowledge) -> tuple[np.ndarray, dict[str, Any]]:
        """Each pursuer's target evader ``e_i(k)``, shape (n, 2), and coverage diagnostics."""
        n = len(self.names)
        if team.visible or not self.zones:
            self.generators = None
            return np.repeat(team.evader[None], n, axis=0), {"cells": [], "centroids": None, "region": None}
        zone_index = self._hiding_zone(team.evader)
        if zone_index is None:
            self.generators = None
            return np.repeat(team.evader[None], n, axis=0), {"cells": [], "centroids": None, "region": None}
        zone = self.zones[zone_index]
        region = reachable_set(zone, team.evader, self.scenario.evader_speed, team.time_since_seen)
        if region.is_empty or region.area < 1e-6:
            return np.repeat(team.evader[None], n, axis=0), {"cells": [], "centroids": None, "region": None}
        targets, extra = self.hiding_targets(team, zone, region)
        return targets, {"region": region, "zone_index": zone_index, **extra}

    def hiding_targets(self, team: TeamKnowledge, zone: Any, region: Any) -> tuple[np.ndarray, dict[str, Any]]:
        """Algorithm 2 + Hungarian + Proposition 1 (override to change the coverage rule)."""
        positions = team.states[:, :2]
        start = self.generators if self.generators is not None else positions
        centroids, cells = centroidal_voronoi(region, start, max_iter=self.lloyd_iterations, tol=self.lloyd_tol)
        self.generators = centroids
        assignment = assign_targets(positions, centroids)
        ordered = centroids[assignment]
        return project_to_boundary(zone, ordered), {"cells": cells, "centroids": ordered}

    def _hiding_zone(self, entry: np.ndarray) -> int | None:
        """The zone the evader entered: the nearest to its last seen point, if within two evader steps (plus the
        observation noise); else None."""
        point = shapely.Point(entry)
        distances = np.array([zone.distance(point) for zone in self.zones])
        k = int(np.argmin(distances))
        reach = 2 * self.scenario.evader_speed * self.scenario.dt + 3 * self.scenario.observation_noise + 1e-9
        return k if distances[k] <= reach else None

    # ------------------------------------------------------------------ stages 2-3: ellipse and RMPC
    def _control(
        self, i: int, state: np.ndarray, plan: PlanResult
    ) -> tuple[np.ndarray, PlanResult, RMPCResult | None, bool, float]:
        """``(u, plan used, result, solved this step, solve seconds)`` for pursuer ``i``."""
        x = self._deviation(i, state, plan.target)
        previous = self.previous[i]
        seconds = 0.0
        if (
            plan.Q is not None
            and self.resolve == "certified"
            and previous is not None
            and self.rmpc.certificate_holds(x, plan.Q, previous)
        ):
            return previous.F @ x, plan, previous, False, seconds
        result = None
        if plan.Q is not None:
            result = self.rmpc.solve(x, plan.Q)
            self.solves += 1
            seconds += result.solve_time
            if result.feasible:
                self.previous[i] = result
                return result.F @ x, plan, result, True, seconds
        if previous is not None and plan.Q is not None and self.rmpc.certificate_holds(x, plan.Q, previous):
            self.fallbacks["previous_gain"] += 1
            return previous.F @ x, plan, previous, False, seconds
        p = state[:2]
        target = plan.target
        for _ in range(self.max_backoffs):
            target = self.theta_p * p + (1.0 - self.theta_p) * target
            Q = self.planner.safety_ellipsoid(target, p)
            if Q is None:
                continue
            x = self._deviation(i, state, target)
            result = self.rmpc.solve(x, Q)
            self.solves += 1
            seconds += result.solve_time
            if result.feasible:
                self.fallbacks["backoff"] += 1
                self.previous[i] = result
                return (
                    result.F @ x,
                    PlanResult(target, Q, plan.iterations, plan.backoffs, "rmpc_backoff"),
                    result,
                    True,
                    seconds,
                )
        self.fallbacks["hover"] += 1
        return self._hover(i, state), PlanResult(p.copy(), None, plan.iterations, plan.backoffs, "hover"), None, False, seconds

    def _deviation(self, i: int, state: np.ndarray, target: np.ndarray) -> np.ndarray:
        x = np.asarray(state, dtype=float).copy()
        x[:2] -= target
        x[2] -= self.altitudes[i]
        return x

    def _hover(self, i: int, state: np.ndarray) -> np.ndarray:
        """Brake to a stop at the current position and hold the altitude (nominal LQR, saturated)."""
        x = self._deviation(i, state, state[:2])
        return np.clip(self.lqr_gain @ x, -self.limits, self.limits)

    # ------------------------------------------------------------------ overlay for the renderer
    def draw(self, ax: Any) -> None:
        """Draw the last step's cells, targets and safety ellipses on matplotlib axes ``ax``."""
        from matplotlib.patches import Ellipse as EllipsePatch

        d = self.diagnostics
        if not d:
            return
        for cell in d.get("cells", []):
            for part in getattr(cell, "geoms", [cell]):
                if part.geom_type == "Polygon" and not part.is_empty:
                    xy = np.asarray(part.exterior.coords)
                    ax.plot(xy[:, 0], xy[:, 1], "-", color="tab:red", lw=0.6, alpha=0.7)
        if d.get("centroids") is not None:
            ax.plot(d["centroids"][:, 0], d["centroids"][:, 1], "+", color="tab:red", ms=6)
        for centre, Q in zip(d["dummy_evaders"], d["ellipses"], strict=True):
            ax.plot(*centre, "x", color="black", ms=5)
            if Q is not None:
                w, V = np.linalg.eigh(Q)
                angle = np.degrees(np.arctan2(V[1, 0], V[0, 0]))
                ax.add_patch(
                    EllipsePatch(
                        centre, 2 / np.sqrt(w[0]), 2 / np.sqrt(w[1]), angle=angle, fill=False, ec="black", lw=0.6, ls="--"
                    )
                )


class EntryHoverPursuers(ReferencePursuers):
    """While the evader hides, every pursuer waits at the boundary point nearest the entry point (the rest as the
    reference)."""

    name = "entry_hover"

    def hiding_targets(self, team: TeamKnowledge, zone: Any, region: Any) -> tuple[np.ndarray, dict[str, Any]]:
        nearest = np.array(shapely.get_coordinates(shapely.shortest_line(zone.exterior, shapely.Point(team.evader)))[0])
        return np.repeat(nearest[None], len(self.names), axis=0), {"cells": [], "centroids": None}


class UniformPerimeterPursuers(ReferencePursuers):
    """While the evader hides, the pursuers spread evenly along the zone's boundary (starting at the point nearest
    the entry), assigned by the Hungarian algorithm (the rest as the reference)."""

    name = "uniform_perimeter"

    def hiding_targets(self, team: TeamKnowledge, zone: Any, region: Any) -> tuple[np.ndarray, dict[str, Any]]:
        ring = zone.exterior
        n = len(self.names)
        start = ring.project(shapely.Point(team.evader))
        spots = np.array([ring.interpolate((start + k * ring.length / n) % ring.length).coords[0] for k in range(n)])
        ordered = spots[assign_targets(team.states[:, :2], spots)]
        return ordered, {"cells": [], "centroids": None}
