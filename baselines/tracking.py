"""The safe inner loop: Algorithm 1 (dummy evader + safety ellipse) then the robust MPC, with counted fallbacks.

``SafeTracker.track(states, targets)`` flies each pursuer toward its target point the paper's way; the reference
strategy, its coverage variants and the learned "waypoint" pursuers all use it, so they inherit its safety.

Re-solving (``resolve=``): ``"every_step"`` solves the RMPC at every step, as the paper does.
``"certified"`` keeps a pursuer's last solution while its certificate still holds for the new state and safety
ellipse and re-solves only when it fails.  The check (``RobustMPC.rescaled``, numpy alone, no solve) uses
that Theorem 1's LMIs are homogeneous in ``(Q, G, gamma)``: the same gain is certified on every scaled ellipsoid
``E(alpha Q)``, so the solution is rescaled to the smallest one holding the new deviation and kept if the input
limits and Proposition 2's output condition (at every model of the box) still hold there.  Before solving it also
tries the team's ``pool_size`` most recent feasible solutions the same way (all pursuers share the nominal model and
its box, so one pursuer's solution is as good for another).  The guarantee is the same: the gain in use is always
certified for the current state, ellipse and every model in the set.  ``reused`` counts the steps a pursuer took a
pooled solution other than its own last one.

Fallbacks, counted per episode in ``fallbacks`` (by kind) and never NaN:

1. ``previous_gain``: the RMPC failed; the pursuer's last feasible gain, if its certificate holds now (rescaled to
   the current state, ``RobustMPC.rescaled``);
2. ``backoff``: else Algorithm 1's back-off: the dummy evader moves toward the pursuer
   (``e* <- theta_p p + (1 - theta_p) e*``, as step 21), a new safety ellipse, a new solve; up to ``max_backoffs``;
3. ``hover``: else brake to a stop where it is, with the nominal LQR gain on velocity and altitude (saturated):
   no certificate, but no commanded motion toward anything.
``planner``: Algorithm 1 itself used a fallback (``PlanResult.fallback``); counted too.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from pursuit_env.checks import choice, flag, integer
from pursuit_env.dynamics import UncertaintySet
from pursuit_env.scenario import Scenario

from .certificate import RMPCResult, scaled_result
from .common import discrete_lqr, input_limits
from .planner import Planner, PlanResult
from .rmpc import RobustMPC, default_weights
from .solution_library import SolutionLibrary, SolutionSet, fingerprint

RESOLVE_MODES = ("every_step", "certified")
FALLBACK_KINDS = ("planner", "previous_gain", "backoff", "hover")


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

    def _hover(self, i: int, state: np.ndarray) -> np.ndarray:
        """The last fallback: brake to a stop where the pursuer is and hold its altitude (nominal LQR on the
        velocity and altitude error, saturated)."""
        x = self._deviation(i, state, state[:2])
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
    """Algorithm 1 + RMPC for the pursuers of one world.

    :param scenario: the world (zones, altitudes, input limits).
    :param uncertainty: the nominal model and its interval set (``env.unwrapped.pursuer_uncertainty``).
    :param resolve: ``"every_step"`` (the paper) or ``"certified"`` (re-solve only when the certificate fails).
    :param r_min: planner's lower semi-axis bound (m).
    :param r_max: planner's upper semi-axis bound (m).
    :param eps: planner's SDP margin.
    :param max_backoffs: fallback back-off attempts per pursuer and step (>= 0).
    :param rmpc_options: extra keyword arguments of ``RobustMPC`` (e.g. ``formulation``, ``solver``).
    :param pool_size: with ``resolve="certified"``, how many of the team's most recent feasible RMPC solutions are
        tried (certificate checks) before a solve (>= 0; 0: only the pursuer's own last solution).
    :param library: with ``resolve="certified"``, a ``SolutionLibrary`` tried after the pool and before a solve;
        ``"default"``: the shipped one if it was built for this controller (``SolutionLibrary.load``), else none;
        ``None``: none.
    :param keep_ellipse: pass the last safety ellipse to Algorithm 1 to reuse while it still satisfies (2) at the new
        dummy evader (``Planner.plan(reuse=...)``); default: on with ``resolve="certified"``, off with the paper's
        ``"every_step"`` (which solves (2) every step).
    :param detour: Algorithm 1's choice on ``E_Z`` (``Planner(detour=...)``): the shortest clear route (True, ours)
        or the literal Procedure 1 and steps 13-15 (False).
    :param limit_inputs: add the input-limit LMI to Theorem 1 (True, ours: the gain's inputs stay within the
        actuator limits, so the certificate covers the inputs actually applied) or solve the paper's problem without
        it (False).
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
    ) -> None:
        self.pool_size = integer("pool_size", pool_size, low=0)
        self.resolve = choice("resolve", resolve, RESOLVE_MODES)
        self.keep_ellipse = resolve == "certified" if keep_ellipse is None else flag("keep_ellipse", keep_ellipse)
        self.max_backoffs = integer("max_backoffs", max_backoffs, low=0)
        self.limit_inputs = flag("limit_inputs", limit_inputs)
        options = {"input_limits": input_limits(scenario) if self.limit_inputs else None, **(rmpc_options or {})}
        # built before Tracker.__init__ resets the episode state, which holds a pool of this controller's solutions
        self.rmpc = RobustMPC.from_uncertainty(uncertainty, *default_weights(), **options)
        self.library: SolutionLibrary | None = _library_for(self.rmpc, library, self.resolve)
        super().__init__(scenario, uncertainty, r_min, r_max, eps, detour)

    fallback_kinds = FALLBACK_KINDS

    def reset(self) -> None:
        super().reset()
        self.previous: list[RMPCResult | None] = [None] * self.scenario.n_pursuers
        self.ellipses: list[np.ndarray | None] = [None] * self.scenario.n_pursuers
        self.pool = SolutionSet(self.rmpc, max_size=self.pool_size)  # the team's most recent feasible solves
        # certified mode: each pursuer's solution in use, unscaled (``previous`` holds it rescaled to the last step)
        self.kept = [SolutionSet(self.rmpc, max_size=1) for _ in range(self.scenario.n_pursuers)]
        self.reused = 0
        self.library_hits = 0

    def track(self, states: np.ndarray, targets: np.ndarray) -> np.ndarray:
        """Inputs ``[dU, phi, theta]`` (n, 3) that fly pursuers with ``states`` (n, 6) toward ``targets`` (n, 2)."""
        n = len(states)
        u = np.zeros((n, 3))
        plans: list[PlanResult] = []
        gammas = np.full(n, np.nan)
        plan_seconds = np.zeros(n)
        rmpc_seconds = np.zeros(n)
        solved = np.zeros(n, dtype=bool)
        for i in range(n):
            start = time.perf_counter()
            plan = self.planner.plan(states[i, :2], targets[i], reuse=self.ellipses[i] if self.keep_ellipse else None)
            self.ellipses[i] = plan.Q
            plan_seconds[i] = time.perf_counter() - start
            if plan.fallback is not None:
                self.fallbacks["planner"] += 1
            u[i], plan, result, solved[i], rmpc_seconds[i] = self._control(i, states[i], plan)
            plans.append(plan)
            gammas[i] = result.gamma if result is not None else np.nan
        self.diagnostics = {
            "dummy_evaders": np.array([p.target for p in plans]),
            "ellipses": [p.Q for p in plans],
            "gamma": gammas,
            "solved": solved,
            "plan_seconds": plan_seconds,
            "rmpc_seconds": rmpc_seconds,
            "fallbacks": dict(self.fallbacks),
        }
        return u

    def _control(
        self, i: int, state: np.ndarray, plan: PlanResult
    ) -> tuple[np.ndarray, PlanResult, RMPCResult | None, bool, float]:
        """``(u, plan used, result, solved this step, solve seconds)`` for pursuer ``i``."""
        x = self._deviation(i, state, plan.target)
        previous = self.previous[i]
        if self.resolve == "certified" and plan.Q is not None:
            reuse = self._reuse(i, x, plan.Q)
            if reuse is not None:
                return reuse.F @ x, plan, reuse, False, 0.0
        seconds = 0.0
        if plan.Q is not None:
            result = self.rmpc.solve(x, plan.Q)
            self.solves += 1
            seconds += result.solve_time
            if result.feasible:
                self._remember(i, result)
                return result.F @ x, plan, result, True, seconds
        # (in the certified mode _reuse already tried exactly this and failed)
        retry = plan.Q is not None and previous is not None and self.resolve != "certified"
        kept = self.rmpc.rescaled(x, plan.Q, previous) if retry else None
        if kept is not None:
            self.fallbacks["previous_gain"] += 1
            self.previous[i] = kept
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
            self.solves += 1
            seconds += result.solve_time
            if result.feasible:
                self.fallbacks["backoff"] += 1
                self._remember(i, result)
                backed_off = PlanResult(target, Q, plan.iterations, plan.backoffs, "rmpc_backoff")
                return result.F @ x, backed_off, result, True, seconds
        self.fallbacks["hover"] += 1
        hover = PlanResult(p.copy(), None, plan.iterations, plan.backoffs, "hover")
        return self._hover(i, state), hover, None, False, seconds

    def _reuse(self, i: int, x: np.ndarray, ellipse: np.ndarray) -> RMPCResult | None:
        """A certified solution for deviation ``x`` and ``ellipse`` without solving, rescaled to ``x``: the pursuer's
        last one, else the team's pool, else the library (each at the smallest scale that certifies it).

        The last one is searched as a set of one unscaled solution: rescaling it from the scale of the step before or
        from its own is the same check (``alpha Q`` holds ``x`` at the scale ``x^T Q^-1 x`` either way)."""
        kept = self.kept[i]
        found = kept.search(x, ellipse)
        if found is None:
            found = self.pool.search(x, ellipse, skip=kept.results[0] if len(kept) else None)
            self.reused += found is not None
            if found is None and self.library is not None:
                found = self.library.search(x, ellipse)
                self.library_hits += found is not None
            if found is not None:
                self._keep(i, found[0])
        if found is None:
            return None
        self.previous[i] = result = scaled_result(*found)
        return result

    def _remember(self, i: int, result: RMPCResult) -> None:
        """Pursuer ``i``'s new feasible solution, also offered to the team in the certified mode (the pool keeps the
        newest; the every-step mode never searches it)."""
        self.previous[i] = result
        if self.resolve == "certified":
            self.pool.add([result])
            self._keep(i, result)

    def _keep(self, i: int, result: RMPCResult) -> None:
        """Pursuer ``i``'s solution in use, unscaled, searched first at the next step."""
        self.kept[i].clear()
        self.kept[i].add([result])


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
