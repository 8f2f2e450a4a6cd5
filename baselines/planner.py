"""Algorithm 1 (path planning) with Procedure 1 (proximity): the dummy evader ``e_i*`` and ``Q_eps`` of one pursuer.

The paper's Section II, as a :class:`Planner` built once per zone set, on top of ``los`` and the boundary samples
(:mod:`baselines.zone_queries`), the bounding ellipses ``E_Z`` (:mod:`baselines.ellipses`), the SDP (2)
(:mod:`baselines.ellipsoid_sdp`) and the free-space queries (:mod:`baselines.free_space`).  No environment inside:
points are numpy arrays in metres, zones shapely Polygons (non-convex allowed).

Defaults (ours, sized for the ``paper`` scenario: a 5 m x 4 m arena, a zone about 1.5 m across, evader at 0.25 m/s,
dt = 0.1 s; the paper gives no values):
``r_min = 0.15`` m, ``r_max = 1.0`` m, ``eps = 0.05``, boundary sample spacing 0.05 m, ``theta_p = 0.5``, at most
10 outer iterations of Algorithm 1 and 30 back-off steps (step 21 halves the evader-pursuer distance, so 30 steps
reach ``1e-9`` of it).  Procedure 1's clearance ``1.05 r_min sqrt(1 + eps)`` and the margin of ``E_Z``,
``1.2 r_min sqrt(1 + eps)``, exceed the paper's ``r_min`` on purpose: with ``Q <= I / r_min^2`` the SDP (2) is
infeasible as soon as a boundary point is closer than ``r_min sqrt(1 + eps)`` to the ellipse centre, so a segment
only ``r_min`` from a zone can end where no ellipse exists; and ``E_Z`` needs more margin than the clearance so that
chords between nearby points of it still pass Procedure 1.

A planner remembers a few geometric answers between calls (exact-input memos) and re-solves cached cvxpy problems:
share one across threads only with a lock.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import shapely
from shapely.geometry import Polygon

from pursuit_env.checks import flag, integer, matrix, number, point

from .ellipses import Ellipse, bounding_ellipse
from .ellipsoid_sdp import (
    DEFAULT_EPS, DEFAULT_R_MAX, DEFAULT_R_MIN, SafetyEllipsoidSDP, radii, safety_ellipsoid, satisfies_constraints,
)  # fmt: skip
from .free_space import FreeSpace
from .planner_kernels import (
    ESCAPE, FALLBACK, NEEDS_SDP, OVERRIDE_NONE, OVERRIDE_SOLVED, REASONS, PlanGeometry, PlanParameters, proximity,
)  # fmt: skip
from .planner_kernels import plan as plan_kernel
from .zone_queries import DEFAULT_SPACING, polygons

__all__ = ["DEFAULT_THETA_P", "PlanResult", "Planner"]

DEFAULT_THETA_P = 0.5
"""Back-off factor of Algorithm 1's step 21: each back-off halves the distance from the pursuer."""


@dataclass(frozen=True)
class PlanResult:
    """What Algorithm 1 returns for one pursuer.

    :param target: the dummy evader ``e_i*``, shape (2,); outside every zone, in the pursuer's line of sight.
    :param Q: ``Q_eps`` of the safety ellipsoid centred at ``target`` (shape (2, 2)), or None when there is none
        (then the low-level controller has no certified ellipse and should hold).
    :param iterations: outer iterations of Algorithm 1 used (the ``L_1`` loop).
    :param backoffs: back-off steps (step 21) used.
    :param fallback: None when Algorithm 1 finished normally, else "retreat", "hold" or "escape" (see :class:`Planner`).
    :param reason: why a fallback was used: "outer_cap", "backoff_cap", "no_visible_point" or "pursuer_in_zone".
    """

    target: np.ndarray
    Q: np.ndarray | None
    iterations: int
    backoffs: int = 0
    fallback: str | None = None
    reason: str | None = None


@dataclass(frozen=True)
class _Ring:
    """``E_Z`` of one zone as a counter-clockwise ring of points, for the searches of steps 6 and 13-15."""

    points: np.ndarray  # (m, 2)
    free: np.ndarray  # (m,) bool: the point keeps the planner's clearance from every zone
    free_index: np.ndarray  # (f,) int: np.flatnonzero(free)
    arc: np.ndarray  # (m,) arc length from points[0], counter-clockwise
    length: float  # perimeter
    piece: np.ndarray  # (m,) int: label of the run of free points holding each point (-1 if not free)
    closed: bool  # every point is free: arcs may wrap around

    @classmethod
    def around(cls, ellipse: Ellipse, spacing: float, space: FreeSpace) -> _Ring:
        """Points of ``ellipse`` about ``spacing`` apart (at least 64), each marked free if it keeps ``space``'s
        clearance from every zone (``E_Z`` of one zone can cross another)."""
        a, b = ellipse.semi_axes
        perimeter = math.pi * (3 * (a + b) - math.sqrt((3 * a + b) * (a + 3 * b)))  # Ramanujan's approximation
        points = ellipse.boundary_points(max(64, math.ceil(perimeter / spacing)))
        free = shapely.distance(space.union, shapely.points(points)) >= space.clearance
        if not np.all(free) and np.any(free):  # start the ring at a blocked point so that no run of free points wraps
            shift = int(np.argmin(free))
            points, free = np.roll(points, -shift, axis=0), np.roll(free, -shift)
        step = np.linalg.norm(np.diff(np.vstack([points, points[:1]]), axis=0), axis=1)
        arc = np.r_[0.0, np.cumsum(step[:-1])]
        starts = free & ~np.r_[False, free[:-1]]
        piece = np.where(free, np.cumsum(starts) - 1, -1)
        return cls(points, free, np.flatnonzero(free), arc, float(np.sum(step)), piece, bool(np.all(free)))


class Planner:
    """Algorithm 1 (path planning) with Procedure 1 (proximity) for a fixed set of zones.

    Zone data are computed once: the :class:`~baselines.free_space.FreeSpace` of the zones (prepared polygons,
    boundary samples) and the bounding ellipses ``E_Z`` (kept as counter-clockwise rings of points ``ellipse_spacing``
    apart, with which of them are free of every zone).

    Reading of the algorithm, and what was added to it:

    * Steps 5-6: a target in a zone (boundary included) is replaced by the nearest boundary point of that zone.  That
      point is at distance 0 from the zone, so Procedure 1 then moves the target to ``E_Z``: pursuers wait on the
      bounding ellipse of the zone, near the projected centroid (Proposition 1).
    * Procedure 1 tests the distance from ``line(p, e)`` to the zones against ``clearance`` rather than the paper's
      ``r_min``, and ``E_Z`` is built with the larger ``ellipse_margin`` (the module docstring says why).  An ellipse
      point counts as free when it keeps ``clearance`` from every zone (``E_Z`` of one zone can cross another).
    * Step 6 (literal, ``detour=False``): the free point of ``E_Z`` nearest to ``x_z`` with ``los(x_z, e_z)``; the
      target is left unchanged if there is none.  Taken literally this stalls: once the pursuer stands on the point of
      ``E_Z`` nearest to ``x_z`` it is told to stay there, e.g. when the evader is close to the zone behind a corner.
    * Steps 12-15 (literal): the obstacle is the zone the segment from ``p`` meets first; the CW and CCW searches
      along ``E_Z`` start at the ring point nearest to ``e_i*`` and take the first free point with *clear* line of
      sight (``line(p, x)`` at least ``clearance`` from every zone, so step 16 accepts it and the loop cannot cycle),
      or with plain line of sight if no point has a clear one; the shorter arc wins.
    * ``detour=True`` (default) replaces the point choice of Procedure 1's step 6 where Algorithm 1's step 9 calls it,
      and that of steps 13-15 (for zone ``k``), by the same idea made consistent from one call to the next: the
      shortest route ``p -> a -> (along E_Zk) -> g -> e`` where ``a`` and ``g`` are free ring points, ``line(p, a)``
      and ``line(g, e)`` are clear and the arc from ``a`` to ``g`` passes free points only; the new target is ``a``.
      If no ring point sees ``e`` clearly (``e`` is on the zone's boundary: a coverage target) ``g`` is step 6's point
      (nearest to ``e`` with ``los(e, g)``).  When the pursuer sees no ring point clearly the literal choice is used.
      Then the pursuer goes round the zone on ``E_Z``.  Step 16 calls the literal Procedure 1: its input is already a
      point of ``E_Z``.
    * Steps 18-25: step 21 is read as ``e_i* <- theta_p p + (1 - theta_p) e_i*`` (the dummy evader moves towards the
      pursuer), at most ``max_backoff`` times.  Each point tried lies on a segment from ``p`` with line of sight, and a
      feasible SDP certifies that the target is at least ``r_min sqrt(1 + eps)`` from every zone (the nearest boundary
      point is always among the samples).

    Fallbacks (``PlanResult.fallback``), used when a cap is hit or the pursuer sees no point of ``E_Z``:

    * "retreat": the pursuer is within ``clearance`` of a zone: target = the pursuer pushed out, along the direction
      away from its nearest zone point, to distance ``clearance`` from that point, if the result keeps
      ``r_min sqrt(1 + eps)`` from every zone and is in line of sight; ``Q`` is the SDP there (may be None);
    * "hold": otherwise target = the pursuer's own position (free, trivially in line of sight), ``Q`` the SDP centred
      there (None when the pursuer is closer than ``r_min sqrt(1 + eps)`` to a zone);
    * "escape": the pursuer is inside or on a zone (the caller's dynamics let it in): target = the nearest point found,
      on rings of growing radius around the pursuer, that keeps ``clearance`` from every zone.  There is no line of
      sight from inside a zone, so this is the one result without it.

    Invariant: every returned target is outside every closed zone and, for a pursuer in free space, in the pursuer's
    line of sight; when ``fallback is None``, ``Q`` is a verified solution of (2) centred at it.

    :param zones: the no-fly zones (a Polygon or a sequence of Polygons; non-convex allowed).
    :param r_min: lower semi-axis bound of the safety ellipse, metres (0 < r_min < r_max).
    :param r_max: upper semi-axis bound, metres.
    :param eps: SDP margin, 0 < eps < 1.
    :param spacing: boundary sample spacing, metres (> 0).
    :param theta_p: back-off factor of step 21, 0 < theta_p < 1.
    :param clearance: Procedure 1 threshold, metres (>= r_min sqrt(1 + eps)); None for the default.
    :param ellipse_margin: the ``r_min`` of :func:`bounding_ellipse` for ``E_Z``, metres (>= clearance); None for the
        default.
    :param detour: use the shortest-route choice on ``E_Z`` (True) or the literal steps 6 and 13-15 (False).
    :param max_outer: cap on the outer loop of Algorithm 1 (>= 1).
    :param max_backoff: cap on the back-off steps (>= 0).
    :param ellipse_spacing: spacing of the ``E_Z`` rings, metres (> 0).
    """

    def __init__(
        self,
        zones: Polygon | Sequence[Polygon],
        r_min: float = DEFAULT_R_MIN,
        r_max: float = DEFAULT_R_MAX,
        eps: float = DEFAULT_EPS,
        *,
        spacing: float = DEFAULT_SPACING,
        theta_p: float = DEFAULT_THETA_P,
        clearance: float | None = None,
        ellipse_margin: float | None = None,
        detour: bool = True,
        max_outer: int = 10,
        max_backoff: int = 30,
        ellipse_spacing: float = 0.04,
    ):
        self.r_min, self.r_max, self.eps = radii(r_min, r_max, eps)
        self.spacing = number("spacing", spacing, 0.0, low_open=True)
        self.theta_p = number("theta_p", theta_p, 0.0, 1.0, low_open=True, high_open=True)
        self.sdp_clearance = self.r_min * math.sqrt(1.0 + self.eps)
        clearance = 1.05 * self.sdp_clearance if clearance is None else clearance
        self.clearance = number("clearance", clearance, self.sdp_clearance)
        margin = max(1.2 * self.sdp_clearance, self.clearance) if ellipse_margin is None else ellipse_margin
        self.ellipse_margin = number("ellipse_margin", margin, self.clearance)
        self.detour = flag("detour", detour)
        self.max_outer = integer("max_outer", max_outer, 1)
        self.max_backoff = integer("max_backoff", max_backoff, 0)
        ring_spacing = number("ellipse_spacing", ellipse_spacing, 0.0, low_open=True)
        self.sample_radius = self.r_max * math.sqrt(1.0 + self.eps)
        self.space = FreeSpace(polygons("zones", zones), self.clearance, self.spacing, self.sample_radius)
        self.ellipses: tuple[Ellipse, ...] = tuple(bounding_ellipse(z, self.ellipse_margin) for z in self.space.zones)
        self._rings = tuple(_Ring.around(ellipse, ring_spacing, self.space) for ellipse in self.ellipses)
        #: what the compiled Algorithm 1 reads (``baselines.planner_kernels``)
        self.geometry = _geometry(self.space, self._rings)
        self._parameters = PlanParameters(
            self.r_min, self.r_max, self.eps, self.clearance, self.theta_p, self.sample_radius, self.max_outer,
            self.max_backoff, self.detour, True,
        )  # fmt: skip

    @property
    def parameters(self) -> PlanParameters:
        """The numbers the compiled Algorithm 1 reads.  It solves (2) with the dedicated solver itself while
        ``SafetyEllipsoidSDP`` solves with its own solvers; where a test double replaces
        ``SafetyEllipsoidSDP._solve_problem`` (fault injection), every SDP goes through :meth:`safety_ellipsoid`."""
        if SafetyEllipsoidSDP.solvers_replaced():
            return PlanParameters(*self._parameters[:-1], False)
        return self._parameters

    # --- the SDP (2) at a point ------------------------------------------------------------------------------

    def safety_ellipsoid(self, evader: np.ndarray, pursuer: np.ndarray) -> np.ndarray | None:
        """The SDP (2) centred at ``evader`` with this planner's zones, radii and margin (None if infeasible)."""
        e = point("evader", evader)
        return safety_ellipsoid(e, pursuer, self.space.samples(e), self.r_min, self.r_max, self.eps)

    def ellipse_valid(self, Q: np.ndarray, evader: np.ndarray, pursuer: np.ndarray) -> bool:
        """Whether ``Q`` centred at ``evader`` satisfies the constraints of (2) for this planner's boundary samples
        and ``pursuer``: the check :class:`~baselines.ellipsoid_sdp.SafetyEllipsoidSDP` applies to its own answers."""
        e, p = point("evader", evader), point("pursuer", pursuer)
        return satisfies_constraints(Q, self.space.samples(e) - e, p - e, self.r_min, self.r_max, self.eps)

    # --- Procedure 1 ---------------------------------------------------------------------------------------------

    def proximity(self, pursuer: np.ndarray, evader: np.ndarray, *, detour: bool = False) -> np.ndarray:
        """Procedure 1: the dummy evader for ``line(pursuer, evader)``.

        If the segment keeps at least ``clearance`` from every zone, the evader itself (steps 3-4); otherwise, with
        ``x_z`` the point of the nearest zone ``Z_k`` to the segment, step 6's point: the free point of ``E_Zk``
        nearest to ``x_z`` with ``los(x_z, e_z)``, or the evader itself when there is none.  With ``detour`` step 6's
        point is replaced by the first waypoint of the shortest route round ``E_Zk`` to the evader (see
        :class:`Planner`), when there is one.

        :param pursuer: shape (2,).
        :param evader: shape (2,).
        :param detour: use the shortest-route choice for step 6.
        :returns: shape (2,).
        """
        p, e = point("pursuer", pursuer), point("evader", evader)
        x, y = proximity(self.geometry, p[0], p[1], e[0], e[1], self.clearance, flag("detour", detour))
        return np.array([x, y])

    # --- Algorithm 1 ---------------------------------------------------------------------------------------------

    def plan(self, pursuer: np.ndarray, target: np.ndarray, reuse: np.ndarray | None = None) -> PlanResult:
        """Algorithm 1 for one pursuer: the dummy evader ``e_i*`` and ``Q_eps``.

        The loop is compiled (``baselines.planner_kernels.plan``); the SDPs its dedicated solver leaves open are
        solved here with Clarabel and handed back to it, and the fallbacks are computed here.

        :param pursuer: ``p_i(k)``, shape (2,).
        :param target: the pursuer's target evader ``e_i(k)``, shape (2,) (the evader, or a coverage target).
        :param reuse: optional ``Q_eps`` from the previous step, shape (2, 2), symmetric: where the SDP (2) would be
            solved, this matrix is used instead if it satisfies (2)'s constraints there (:meth:`ellipse_valid`).  A
            feasible point of (2), though not its minimum-trace one; it keeps the ellipse's shape steady from step to
            step and skips the solve.
        :returns: a :class:`PlanResult`; see the class docstring for the guarantees and fallbacks.
        """
        p, t = point("pursuer", pursuer), point("target", target)
        given = _NO_REUSE if reuse is None else matrix("reuse", reuse, (2, 2))
        overrides, out, parameters = np.zeros((0, 6)), np.empty(8), self.parameters
        while True:
            status = plan_kernel(self.geometry, parameters, p[0], p[1], t[0], t[1], given, reuse is not None, overrides, out)
            if status != NEEDS_SDP:
                break
            at = out[:2].copy()
            Q = self.safety_ellipsoid(at, p)  # the dedicated solver left this one open: Clarabel decides
            answer = (OVERRIDE_NONE, 0.0, 0.0, 0.0) if Q is None else (OVERRIDE_SOLVED, Q[0, 0], Q[0, 1], Q[1, 1])
            overrides = np.vstack([overrides, [*at, *answer]])
        if status == ESCAPE:
            return PlanResult(self.space.escape_point(p), None, 0, 0, "escape", "pursuer_in_zone")
        if status == FALLBACK:
            return self._fallback(p, REASONS[int(out[7])], int(out[5]))
        Q = np.array([[out[2], out[3]], [out[3], out[4]]])
        return PlanResult(out[:2].copy(), Q, int(out[5]), int(out[6]))

    def _fallback(self, p: np.ndarray, reason: str, iterations: int) -> PlanResult:
        """The "retreat" or "hold" result (see :class:`Planner`) for a pursuer in free space."""
        backoffs = self.max_backoff if reason == "backoff_cap" else 0
        t = self.space.retreat_point(p)
        if t is not None and self.space.distance(t) >= self.sdp_clearance and self.space.visible(p, t):
            return PlanResult(t, self.safety_ellipsoid(t, p), iterations, backoffs, "retreat", reason)
        return PlanResult(p.copy(), self.safety_ellipsoid(p, p), iterations, backoffs, "hold", reason)


_NO_REUSE = np.zeros((2, 2))


def _geometry(space: FreeSpace, rings: Sequence[_Ring]) -> PlanGeometry:
    """The arrays of ``space``'s zones, boundary samples and the rings ``E_Z`` that the compiled planner reads."""
    table = space.table
    ring_sizes = [len(r.points) for r in rings]
    return PlanGeometry(
        table.edges, table.zone_start, space.sample_points, space.sample_start,
        np.ascontiguousarray(np.concatenate([r.points for r in rings]) if rings else np.zeros((0, 2))),
        np.concatenate([r.free for r in rings]) if rings else np.zeros(0, bool),
        np.concatenate([r.arc for r in rings]) if rings else np.zeros(0),
        np.concatenate([r.piece for r in rings]).astype(np.int64) if rings else np.zeros(0, np.int64),
        np.r_[0, np.cumsum(ring_sizes)].astype(np.int64),
        np.array([r.length for r in rings], dtype=float),
        np.array([r.closed for r in rings], dtype=bool),
        np.array([-1.0, np.nan, np.nan, 0.0]),
        np.zeros(max(ring_sizes, default=0), dtype=bool),
    )  # fmt: skip
