"""``nominal_mpc``: the reference's targets and Algorithm 1, flown by a non-robust linear MPC on OSQP.

The comparison that isolates what robustness buys: the same coverage stage and the same dummy evaders as the
reference, but the low level is a finite-horizon quadratic MPC on the *nominal* model with box input limits and no
safety-ellipse constraint.  It ignores the uncertainty set, so nothing certifies that a pursuer stays clear of the
zones under the true model.

The QP is condensed (inputs only), set up once per controller, and re-solved each step with a new linear term.
Each solve depends on its call's data only, as if the solver had just been set up: it starts from zero
(``warm_starting=False``), and its ADMM step size ``rho``, which OSQP adapts during a solve and keeps for the next
one, is set back to :data:`RHO` first.  So a pursuer's inputs do not depend on earlier steps or episodes.  A QP that
OSQP does not solve falls back to braking in place (the same hover as the reference's last fallback) and is counted
in ``fallbacks["hover"]``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import osqp
import scipy.linalg as sla
import scipy.sparse as sp

from pursuit_env.checks import integer
from pursuit_env.dynamics import UncertaintySet
from pursuit_env.scenario import Scenario
from pursuit_env.team import TeamSpec

from .reference import ReferencePursuers
from .tracking import Tracker

#: OSQP's ADMM step size at setup, restored before every solve.
RHO = 0.1


class NominalMPCTracker(Tracker):
    """Algorithm 1 for the dummy evader, then a condensed nominal MPC.

    :param scenario: the world.
    :param uncertainty: only its nominal ``A``, ``B`` are used.
    :param horizon: prediction horizon N in steps (>= 1).
    """

    def __init__(
        self,
        scenario: Scenario,
        uncertainty: UncertaintySet,
        horizon: int = 20,
        r_min: float = 0.15,
        r_max: float = 1.0,
        eps: float = 0.05,
    ) -> None:
        horizon = integer("horizon", horizon, low=1)
        super().__init__(scenario, uncertainty, r_min, r_max, eps)
        A, B = uncertainty.A, uncertainty.B
        n_x, n_u = B.shape
        Qw, Rw, P = self.state_weight, self.input_weight, self.riccati
        powers = [np.linalg.matrix_power(A, k) for k in range(horizon + 1)]
        self.Phi = np.vstack(powers[1:])  # (N n_x, n_x): x_1..x_N from x_0
        Gamma = np.zeros((horizon * n_x, horizon * n_u))
        for k in range(horizon):
            for j in range(k + 1):
                Gamma[k * n_x : (k + 1) * n_x, j * n_u : (j + 1) * n_u] = powers[k - j] @ B
        Qbar = sla.block_diag(*([Qw] * (horizon - 1) + [P]))
        Rbar = sla.block_diag(*([Rw] * horizon))
        H = Gamma.T @ Qbar @ Gamma + Rbar
        self._linear = Gamma.T @ Qbar @ self.Phi  # q = linear @ x0
        lim = np.tile(self.limits, horizon)
        self.n_u = n_u
        self.solvers = []
        for _ in range(scenario.n_pursuers):
            solver = osqp.OSQP()
            solver.setup(
                P=sp.csc_matrix(np.triu(H)),
                q=np.zeros(len(H)),
                A=sp.identity(len(H), format="csc"),
                l=-lim,
                u=lim,
                verbose=False,
                eps_abs=1e-6,
                eps_rel=1e-6,
                polishing=False,
                rho=RHO,
                warm_starting=False,
            )
            self.solvers.append(solver)

    def track(self, states: np.ndarray, targets: np.ndarray) -> np.ndarray:
        """Inputs (n, 3) that fly pursuers with ``states`` (n, 6) toward ``targets`` (n, 2)."""
        u = np.zeros((len(states), self.n_u))
        dummies = []
        for i, state in enumerate(states):
            plan = self.planner.plan(state[:2], targets[i])
            if plan.fallback is not None:
                self.fallbacks["planner"] += 1
            dummies.append(plan.target)
            x = self._deviation(i, state, plan.target)
            solver = self.solvers[i]
            solver.update_settings(rho=RHO)
            solver.update(q=self._linear @ x)
            result = solver.solve(raise_error=False)
            self.solves += 1
            if result.info.status == "solved" and np.all(np.isfinite(result.x)):
                u[i] = np.clip(result.x[: self.n_u], -self.limits, self.limits)
            else:
                self.fallbacks["hover"] += 1
                u[i] = self._hover(i, state)
        self.diagnostics = {
            "dummy_evaders": np.array(dummies),
            "ellipses": [None] * len(states),
            "fallbacks": dict(self.fallbacks),
        }
        return u


class NominalMPCPursuers(ReferencePursuers):
    """The reference's coverage targets and Algorithm 1, with a nominal (non-robust) OSQP MPC as the low level."""

    name = "nominal_mpc"

    def __init__(self, spec: Any, horizon: int = 20, lloyd_iterations: int = 50, lloyd_tol: float = 1e-3) -> None:
        spec = TeamSpec.of(spec)
        tracker = NominalMPCTracker(spec.scenario, spec.uncertainty, horizon=horizon)
        super().__init__(spec, lloyd_iterations=lloyd_iterations, lloyd_tol=lloyd_tol, tracker=tracker)
