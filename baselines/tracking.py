"""The safe inner loop: Algorithm 1 (dummy evader + safety ellipse) then the robust MPC, with counted fallbacks.

``SafeTracker.track(states, targets)`` flies each pursuer toward its target point the paper's way; the reference
strategy, its coverage variants and the learned "waypoint" pursuers all use it, so they inherit its safety.

Re-solving (``resolve=``): ``"every_step"`` solves the RMPC at every step, as the paper does.
``"certified"`` keeps a pursuer's last solution while its certificate still holds for the new state and safety
ellipse and re-solves only when it fails.  The check (``RobustMPC.rescaled``'s, run compiled by
``certified_search.smallest_certified``; no solve) uses that Theorem 1's LMIs are homogeneous in ``(Q, G, gamma)``:
the same gain is certified on every scaled ellipsoid ``E(alpha Q)``, so the solution is rescaled to the smallest one
holding the new deviation and kept if the input limits and Proposition 2's output condition (at every model of the
box) still hold there.  Before solving it also tries the team's ``pool_size`` most recent feasible solutions the
same way (all pursuers share the nominal model and its box, so one pursuer's solution is as good for another), then
the library.  The guarantee is the same: the gain in use is always certified for the current state, ellipse and
every model in the set.  ``reused`` counts the steps a pursuer took a pooled solution other than its own last one.

The step runs compiled over every world (``tracking_kernels.track_worlds``; ``docs/design.md``, "Compiled step over
many worlds"); the solves and fallbacks below are the Python part.

Fallbacks, counted per episode in ``fallbacks`` (by kind) and never NaN:

1. ``previous_gain``: the RMPC failed; the pursuer's last feasible gain, if its certificate holds now (rescaled to
   the current state, ``RobustMPC.rescaled``);
2. ``backoff``: else Algorithm 1's back-off: the dummy evader moves toward the pursuer
   (``e* <- theta_p p + (1 - theta_p) e*``, as step 21), a new safety ellipse, a new solve; up to ``max_backoffs``;
3. ``hover``: else brake to a stop where it is, with the nominal LQR gain on velocity and altitude (saturated):
   no certificate, but no commanded motion toward anything.  A pursuer inside the zones as the controller sees
   them (the true zones grown by ``zone_margin``: a plant outside the model pushed it past the margin, and there
   Algorithm 1 has no plan) instead flies back to the nearest point ``RETREAT_CLEARANCE`` clear of them, with the
   same gain on the position error: braking in place would let the wind carry it on into the zone.
``planner``: Algorithm 1 itself used a fallback (``PlanResult.fallback``); counted too.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from pursuit_env.checks import choice, flag, indices, integer
from pursuit_env.dynamics import UncertaintySet
from pursuit_env.geometry import ZoneMap
from pursuit_env.scenario import Scenario

from .certificate import RMPCResult
from .common import discrete_lqr, input_limits
from .planner import Planner, PlanResult
from .rmpc import RobustMPC, default_weights
from .solution_library import SolutionLibrary, fingerprint
from .solution_store import library_arrays, new_state, remember, reset_worlds, solution_arrays, supported
from .tracking_kernels import EVENT_NONE, EVENT_PLAN, TrackState, track_worlds

RESOLVE_MODES = ("every_step", "certified")
FALLBACK_KINDS = ("planner", "previous_gain", "backoff", "hover")
#: how far past the controller's zone boundary (m) the brake takes a pursuer it finds inside: the planner's SDP margin
#: ``eps`` default, so that the point it stops at is one Algorithm 1 can plan from again
RETREAT_CLEARANCE = 0.05


class Tracker:
    """What every low level shares: Algorithm 1's planner for the dummy evaders, the hover point ``(e*, h_i, 0)``,
    the braking fallback, counted fallbacks and the overlay.  Subclasses implement ``track``.

    :param scenario: the world (zones, altitudes, input limits).
    :param uncertainty: the nominal model (and its interval set, for robust subclasses).
    :param r_min: planner's lower semi-axis bound (m).
    :param r_max: planner's upper semi-axis bound (m).
    :param eps: planner's SDP margin.
    :param detour: Algorithm 1's choice on ``E_Z`` (``Planner(detour=...)``).
    """

    fallback_kinds: tuple[str, ...] = ("planner", "hover")

    def __init__(
        self,
        scenario: Scenario,
        uncertainty: UncertaintySet,
        r_min: float = 0.15,
        r_max: float = 1.0,
        eps: float = 0.05,
        detour: bool = True,
    ) -> None:
        self.scenario = scenario
        self.altitudes = scenario.altitudes
        self.planner = Planner(list(scenario.polygons), r_min=r_min, r_max=r_max, eps=eps, detour=detour)
        self.zones = ZoneMap(scenario.polygons, scenario.sensor_range)
        self.limits = input_limits(scenario)
        self.state_weight, self.input_weight = default_weights()
        self.lqr_gain, self.riccati = discrete_lqr(uncertainty.A, uncertainty.B, self.state_weight, self.input_weight)
        self.reset()

    def reset(self) -> None:
        self.fallbacks = dict.fromkeys(self.fallback_kinds, 0)
        self.solves = 0
        self.diagnostics: dict[str, Any] = {}

    @property
    def fallback_count(self) -> int:
        return int(sum(self.fallbacks.values()))

    def track(self, states: np.ndarray, targets: np.ndarray) -> np.ndarray:
        """Inputs ``[dU, phi, theta]`` (n, 3) that fly pursuers with ``states`` (n, 6) toward ``targets`` (n, 2)."""
        raise NotImplementedError

    def _deviation(self, i: int, state: np.ndarray, target: np.ndarray) -> np.ndarray:
        """The controller's state: ``state`` minus the hover point ``(target, h_i, 0, 0, 0)``."""
        x = np.asarray(state, dtype=float).copy()
        x[:2] -= target
        x[2] -= self.altitudes[i]
        return x

    def hover_point(self, position: np.ndarray) -> np.ndarray:
        """Where the brake stops a pursuer at ``position`` (2,): there, or, inside the controller's zones, the nearest
        point ``RETREAT_CLEARANCE`` outside them."""
        vector, distance = self.zones.nearest_boundary(position)
        if distance >= 0.0:
            return np.array(position, dtype=float)
        return position + vector * (1.0 + RETREAT_CLEARANCE / float(np.linalg.norm(vector)))

    def _hover(self, i: int, state: np.ndarray) -> np.ndarray:
        """The last fallback: brake to a stop at ``hover_point`` and hold the altitude (nominal LQR on the position,
        velocity and altitude error, saturated; where the pursuer is, the position error is zero)."""
        x = self._deviation(i, state, self.hover_point(state[:2]))
        return np.clip(self.lqr_gain @ x, -self.limits, self.limits)

    def draw(self, ax: Any) -> None:
        """Draw the last step's dummy evaders and safety ellipses on matplotlib axes ``ax``."""
        from matplotlib.patches import Ellipse as EllipsePatch

        d = self.diagnostics
        if not d:
            return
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


class SafeTracker(Tracker):
    """Algorithm 1 + RMPC for the pursuers of ``n_worlds`` worlds (one by default), stepped together.

    Each world's pursuers go through the compiled step (``baselines.tracking_kernels.track_worlds``): Algorithm 1,
    then in the certified mode the search for a kept, pooled or stored solution; what needs Python (a planner
    fallback, an SDP for Clarabel, an RMPC solve and its fallbacks) is done here, pursuer by pursuer, and the
    compiled step goes on from there.  Worlds share nothing but the library, so world ``w``'s inputs are those a
    one-world tracker computes for it (tested bit for bit).

    :param scenario: the world (zones, altitudes, input limits).
    :param uncertainty: the nominal model and its interval set (``env.unwrapped.pursuer_uncertainty``).
    :param resolve: ``"every_step"`` (the paper) or ``"certified"`` (re-solve only when the certificate fails).
    :param r_min: planner's lower semi-axis bound (m).
    :param r_max: planner's upper semi-axis bound (m).
    :param eps: planner's SDP margin.
    :param max_backoffs: fallback back-off attempts per pursuer and step (>= 0).
    :param rmpc_options: extra keyword arguments of ``RobustMPC`` (e.g. ``formulation``, ``solver``); the output
        must stay two-dimensional (the paper's ``C = [I_2 | 0]``).
    :param keep_ellipse: pass the last safety ellipse to Algorithm 1 to reuse while it still satisfies (2) at the new
        dummy evader (``Planner.plan(reuse=...)``); default: on with ``resolve="certified"``, off with the paper's
        ``"every_step"`` (which solves (2) every step).
    :param pool_size: with ``resolve="certified"``, how many of the team's most recent feasible RMPC solutions are
        tried (certificate checks) before a solve (>= 0; 0: only the pursuer's own last solution).
    :param library: with ``resolve="certified"``, a ``SolutionLibrary`` tried after the pool and before a solve;
        ``"default"``: the shipped one if it was built for this controller (``SolutionLibrary.load``), else none;
        ``None``: none.
    :param detour: Algorithm 1's choice on ``E_Z`` (``Planner(detour=...)``): the shortest clear route (True, ours)
        or the literal Procedure 1 and steps 13-15 (False).
    :param limit_inputs: add the input-limit LMI to Theorem 1 (True, ours: the gain's inputs stay within the
        actuator limits, so the certificate covers the inputs actually applied) or solve the paper's problem without
        it (False).
    :param n_worlds: number of worlds stepped by :meth:`track_worlds` (>= 1).
    """

    def __init__(
        self,
        scenario: Scenario,
        uncertainty: UncertaintySet,
        resolve: str = "certified",
        r_min: float = 0.15,
        r_max: float = 1.0,
        eps: float = 0.05,
        max_backoffs: int = 2,
        rmpc_options: dict[str, Any] | None = None,
        keep_ellipse: bool | None = None,
        pool_size: int = 32,
        library: Any = "default",
        detour: bool = True,
        limit_inputs: bool = True,
        n_worlds: int = 1,
    ) -> None:
        self.pool_size = integer("pool_size", pool_size, low=0)
        self.resolve = choice("resolve", resolve, RESOLVE_MODES)
        self.keep_ellipse = resolve == "certified" if keep_ellipse is None else flag("keep_ellipse", keep_ellipse)
        self.max_backoffs = integer("max_backoffs", max_backoffs, low=0)
        self.limit_inputs = flag("limit_inputs", limit_inputs)
        self.n_worlds = integer("n_worlds", n_worlds, low=1)
        options = {"input_limits": input_limits(scenario) if self.limit_inputs else None, **(rmpc_options or {})}
        self.rmpc = RobustMPC.from_uncertainty(uncertainty, *default_weights(), **options)
        if not supported(self.rmpc):
            raise ValueError("rmpc_options: the tracker needs a two-dimensional output (output_matrix of 2 rows)")
        self.library: SolutionLibrary | None = _library_for(self.rmpc, library, self.resolve)
        self._library, self._use_library = library_arrays(self.library, self.rmpc)
        #: RMPC solves since the tracker was built, over every world and episode (what benchmarks report)
        self.total_solves = 0
        # built before Tracker.__init__ resets the episode state
        self.state = new_state(self.n_worlds, scenario.n_pursuers, self.pool_size, self.rmpc)
        super().__init__(scenario, uncertainty, r_min, r_max, eps, detour)

    fallback_kinds = FALLBACK_KINDS

    # ------------------------------------------------------------------ episode state
    def reset(self, worlds: Any = None) -> None:
        """Start a new episode in ``worlds`` (all by default): no kept solution, an empty pool, zero counts."""
        n, W = self.scenario.n_pursuers, self.n_worlds
        if worlds is None or not hasattr(self, "world_fallbacks"):
            self.world_fallbacks = np.zeros((W, len(self.fallback_kinds)), np.int64)
            self.world_solves = np.zeros(W, np.int64)
            self.world_reused = np.zeros(W, np.int64)
            self.world_library_hits = np.zeros(W, np.int64)
            self.previous: list[list[RMPCResult | None]] = [[None] * n for _ in range(W)]
            self._last: _Step | None = None  # the last step's arrays (world_diagnostics)
            self._built: dict[int, dict[str, Any]] = {}
            self._cleared: set[int] = set()
            worlds = np.arange(W)
        worlds = indices("worlds", worlds, W)
        for counts in (self.world_fallbacks, self.world_solves, self.world_reused, self.world_library_hits):
            counts[worlds] = 0
        for w in worlds:
            self.previous[w] = [None] * n
        self._cleared.update(int(w) for w in worlds)  # a new episode there: no last step to report
        reset_worlds(self.state, worlds)

    # the counts and diagnostics of world 0 (the one world of a one-world tracker)
    @property
    def fallbacks(self) -> dict[str, int]:
        return dict(zip(self.fallback_kinds, self.world_fallbacks[0].tolist(), strict=True))

    @property
    def solves(self) -> int:
        return int(self.world_solves[0])

    @property
    def reused(self) -> int:
        return int(self.world_reused[0])

    @property
    def library_hits(self) -> int:
        return int(self.world_library_hits[0])

    @property
    def pool_count(self) -> int:
        """How many solutions world 0's pool holds."""
        return int(self.state.pool_count[0])

    @property
    def diagnostics(self) -> dict[str, Any]:
        return self.world_diagnostics(0) if hasattr(self, "_last") else {}

    def fallback_counts(self, w: int) -> dict[str, int]:
        """World ``w``'s fallbacks of this episode, by kind."""
        return dict(zip(self.fallback_kinds, self.world_fallbacks[w].tolist(), strict=True))

    # ------------------------------------------------------------------ one step
    def track(self, states: np.ndarray, targets: np.ndarray) -> np.ndarray:
        """Inputs ``[dU, phi, theta]`` (n, 3) that fly pursuers with ``states`` (n, 6) toward ``targets`` (n, 2), in
        world 0."""
        return self.track_worlds(np.asarray(states, float)[None], np.asarray(targets, float)[None])[0]

    def track_worlds(self, states: np.ndarray, targets: np.ndarray) -> np.ndarray:
        """Inputs (W, n, 3) for pursuers with ``states`` (W, n, 6) toward ``targets`` (W, n, 2), every world."""
        W, n = self.n_worlds, self.scenario.n_pursuers
        states = np.ascontiguousarray(states, dtype=float).reshape(W, n, -1)
        targets = np.ascontiguousarray(targets, dtype=float).reshape(W, n, 2)
        step = _Step(W, n)
        start = time.perf_counter()
        cursor, given, plan = np.zeros(W, np.int64), np.zeros(W, bool), np.zeros((W, 6))
        certified = self.resolve == "certified"
        while True:
            track_worlds(
                states, targets, self.altitudes, cursor, given, plan, self.planner.geometry, self.planner.parameters,
                certified, self.keep_ellipse, self._use_library, self.state, self._library, 1e-7,
                step.u, step.dummy, step.alpha, step.source, step.events,
            )  # fmt: skip
            done = step.events[:, 0] == EVENT_NONE
            cursor[done] = n  # nothing left in these worlds: the next pass skips them
            pending = np.flatnonzero(~done)
            if not len(pending):
                break
            for w in pending:
                cursor[w], given[w] = self._event(int(w), step, states[w], targets[w], plan)
        seconds = time.perf_counter() - start - float(step.rmpc_seconds.sum())
        self._finish(step, seconds)
        return step.u

    def _event(self, w: int, step: _Step, states: np.ndarray, targets: np.ndarray, plan: np.ndarray) -> tuple[int, bool]:
        """Handle what stopped world ``w``; returns its new cursor and whether ``plan[w]`` is that pursuer's plan."""
        kind, i = int(step.events[w, 0]), int(step.events[w, 1])
        if kind == EVENT_PLAN:  # a planner fallback or an SDP for Clarabel: Algorithm 1 in Python for this pursuer
            reuse = self.state.ellipses[w, i] if self.keep_ellipse and self.state.has_ellipse[w, i] else None
            result = self.planner.plan(states[i, :2], targets[i], reuse=reuse)
            if result.fallback is not None:
                self.world_fallbacks[w, 0] += 1
            plan[w] = (*result.target, result.Q is not None, *(_triple(result.Q)))
            return i, True
        result = PlanResult(step.dummy[w, i].copy(), _matrix(self.state, w, i), 0)
        step.u[w, i], used, solution, step.solved[w, i], seconds = self._control(w, i, states[i], result)
        step.rmpc_seconds[w, i] += seconds
        step.dummy[w, i] = used.target
        step.used_ellipses[(w, i)] = used.Q  # a back-off's own ellipse, or None when braking
        step.gamma[w, i] = solution.gamma if solution is not None else np.nan
        step.resolved[w, i] = True
        return i + 1, False

    def _finish(self, step: _Step, seconds: float) -> None:
        """The counts of the step just taken; its per-world diagnostics are kept as arrays and built into
        :meth:`world_diagnostics` dicts only when asked for (a batched caller rarely reads them)."""
        certified = ~step.resolved & (step.source >= 0)
        self.world_reused += np.sum(certified & (step.source == 1), axis=1)
        self.world_library_hits += np.sum(certified & (step.source == 2), axis=1)
        step.gamma = np.where(certified, step.alpha * self.state.kept.gamma, step.gamma)
        step.ellipses, step.has_ellipse = self.state.ellipses.copy(), self.state.has_ellipse.copy()
        step.plan_seconds = seconds / step.u.shape[0] / step.u.shape[1]
        step.fallbacks = self.world_fallbacks.copy()
        self._last, self._built, self._cleared = step, {}, set()

    def world_diagnostics(self, w: int) -> dict[str, Any]:
        """World ``w``'s diagnostics of the last step: dummy evaders, safety ellipses (None where there was none),
        gamma of the gains in use, which pursuers solved, seconds, the episode's fallbacks ({} before a step)."""
        step = self._last
        if step is None or w in self._cleared:
            return {}
        if w not in self._built:
            n = step.u.shape[1]
            self._built[w] = {
                "dummy_evaders": step.dummy[w].copy(),
                "ellipses": [
                    step.used_ellipses[(w, i)] if (w, i) in step.used_ellipses
                    else (step.ellipses[w, i].copy() if step.has_ellipse[w, i] else None)
                    for i in range(n)
                ],
                "gamma": step.gamma[w],
                "solved": step.solved[w],
                "plan_seconds": np.full(n, step.plan_seconds),
                "rmpc_seconds": step.rmpc_seconds[w],
                "fallbacks": dict(zip(self.fallback_kinds, step.fallbacks[w].tolist(), strict=True)),
            }  # fmt: skip
        return self._built[w]

    def _control(
        self, w: int, i: int, state: np.ndarray, plan: PlanResult
    ) -> tuple[np.ndarray, PlanResult, RMPCResult | None, bool, float]:
        """``(u, plan used, result, solved this step, solve seconds)`` for pursuer ``i`` of world ``w`` when no stored
        solution certifies the step: a solve, else (every-step mode) the last gain rescaled, else back-offs, else
        the brake."""
        x = self._deviation(i, state, plan.target)
        previous = self.previous[w][i]
        seconds = 0.0
        if plan.Q is not None:
            result = self.rmpc.solve(x, plan.Q)
            self.world_solves[w] += 1
            self.total_solves += 1
            seconds += result.solve_time
            if result.feasible:
                self._remember(w, i, result)
                return result.F @ x, plan, result, True, seconds
        # (in the certified mode the compiled search already tried exactly this and failed)
        retry = plan.Q is not None and previous is not None and self.resolve != "certified"
        kept = self.rmpc.rescaled(x, plan.Q, previous) if retry else None
        if kept is not None:
            self.world_fallbacks[w, 1] += 1
            self.previous[w][i] = kept
            return kept.F @ x, plan, kept, False, seconds
        p = state[:2]
        target = plan.target
        for _ in range(self.max_backoffs):
            target = self.planner.theta_p * p + (1.0 - self.planner.theta_p) * target
            Q = self.planner.safety_ellipsoid(target, p)
            if Q is None:
                continue
            x = self._deviation(i, state, target)
            result = self.rmpc.solve(x, Q)
            self.world_solves[w] += 1
            self.total_solves += 1
            seconds += result.solve_time
            if result.feasible:
                self.world_fallbacks[w, 2] += 1
                self._remember(w, i, result)
                backed_off = PlanResult(target, Q, plan.iterations, plan.backoffs, "rmpc_backoff")
                return result.F @ x, backed_off, result, True, seconds
        self.world_fallbacks[w, 3] += 1
        hover = PlanResult(self.hover_point(p), None, plan.iterations, plan.backoffs, "hover")
        return self._hover(i, state), hover, None, False, seconds

    def _remember(self, w: int, i: int, result: RMPCResult) -> None:
        """Pursuer ``i``'s new feasible solution, also offered to its team in the certified mode (the pool keeps the
        newest; the every-step mode never searches it)."""
        self.previous[w][i] = result
        if self.resolve != "certified":
            return
        arrays = solution_arrays(self.rmpc, result)
        if arrays is None:
            self.state.has_kept[w, i] = False
            return
        remember(self.state, w, i, arrays)
        self.state.scales[w, i] = 1.0

    def solution_in_use(self, i: int, world: int = 0) -> RMPCResult | None:
        """Pursuer ``i``'s solution in world ``world`` as it was used at the last step (rescaled to that step's scale;
        the every-step mode's last solve), or None when it has none."""
        if self.resolve != "certified":
            return self.previous[world][i]
        st = self.state
        if not st.has_kept[world, i]:
            return None
        alpha = float(st.scales[world, i])
        L = np.linalg.inv(st.kept.inverse_factors[world, i])
        Q = alpha * (L @ L.T)
        F = st.kept.gains[world, i].copy()
        return RMPCResult(F, alpha * float(st.kept.gamma[world, i]), True, "kept", 0.0, Q, F @ Q)


class _Step:
    """The arrays of one :meth:`SafeTracker.track_worlds` call."""

    def __init__(self, W: int, n: int) -> None:
        self.u = np.zeros((W, n, 3))
        self.dummy = np.zeros((W, n, 2))
        self.alpha = np.ones((W, n))
        self.source = np.full((W, n), -1, np.int64)
        self.events = np.zeros((W, 3), np.int64)
        self.solved = np.zeros((W, n), bool)
        self.resolved = np.zeros((W, n), bool)  # handled in Python (solve, back-off or brake)
        self.gamma = np.full((W, n), np.nan)
        self.rmpc_seconds = np.zeros((W, n))
        self.used_ellipses: dict[tuple[int, int], np.ndarray | None] = {}  # of the pursuers handled in Python


def _triple(Q: np.ndarray | None) -> tuple[float, float, float]:
    return (0.0, 0.0, 0.0) if Q is None else (float(Q[0, 0]), float(Q[0, 1]), float(Q[1, 1]))


def _matrix(state: TrackState, w: int, i: int) -> np.ndarray | None:
    """Pursuer ``i``'s safety ellipse of this step in world ``w`` (None if Algorithm 1 gave none)."""
    return state.ellipses[w, i].copy() if state.has_ellipse[w, i] else None


def _library_for(rmpc: RobustMPC, library: Any, resolve: str) -> SolutionLibrary | None:
    """The ``library`` argument of :class:`SafeTracker` for ``rmpc``: ``"default"`` loads the shipped one (None if it
    was built for another controller, or with ``resolve="every_step"``, which solves instead), a ``SolutionLibrary``
    must fit ``rmpc`` and passes its verification before first use, ``None`` is none."""
    if isinstance(library, str):
        if library != "default":
            raise ValueError(f"library must be 'default', None or a SolutionLibrary, got {library!r}")
        return SolutionLibrary.load(rmpc) if resolve == "certified" else None
    if library is None:
        return None
    if not isinstance(library, SolutionLibrary):
        raise ValueError(f"library must be 'default', None or a SolutionLibrary, got {type(library).__name__}")
    if resolve != "certified":
        raise ValueError("library is tried only with resolve='certified'; resolve='every_step' solves at every step")
    if library.rmpc is not rmpc and fingerprint(library.rmpc) != fingerprint(rmpc):
        raise ValueError("library was built for a different controller (model, box, weights or limits)")
    return library.check()
