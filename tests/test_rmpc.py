"""Robust MPC (baselines.rmpc, .rmpc_lmi, .certificate): Theorem 1 + Proposition 2 of the paper, checked against
derived bounds.

* delta = 0: gamma is the LQR cost x^T P x (scipy's DARE) and the first move is the LQR move;
* delta > 0: gamma >= the nominal gamma, fast == paper form (1e-3 relative), vertex form <= both, the closed loop
  of every vertex model is stable with the Lyapunov decrease (12), the realised cost under time-varying vertex
  models is <= gamma, the input limits and Proposition 2 hold on the whole invariant ellipsoid;
* receding horizon under random vertex models stays inside the safety ellipse (where the unconstrained RMPC
  leaves it);
* failures: infeasible, solver errors, inaccurate solutions -> feasible=False, F=None, never NaN.
"""

from __future__ import annotations

import itertools

import cvxpy as cp
import numpy as np
import pytest
import scipy.linalg as sla

from baselines.rmpc import FORMULATIONS, RMPCResult, RobustMPC, default_weights
from pursuit_env.dynamics import UncertaintySet, quadrotor_model

DT = 0.1
A, B = quadrotor_model(DT)
QW, RW = default_weights()
UNC = UncertaintySet.relative(A, B, 0.05, 0.10)  # n_delta = 6, the default scenario
LIMITS = np.array([0.3, 0.3, 0.3])  # the scenario's |dU|, roll and pitch limits
P_ARE = sla.solve_discrete_are(A, B, QW, RW)
K_LQR = np.linalg.solve(RW + B.T @ P_ARE @ B, B.T @ P_ARE @ A)


def _ellipse(a: float, b: float, angle: float) -> np.ndarray:
    """Q_eps of {y : y^T Q_eps y <= 1} with semi-axes a, b rotated by angle."""
    R = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
    return R @ np.diag([1 / a**2, 1 / b**2]) @ R.T


ELLIPSE = _ellipse(1.0, 0.5, np.pi / 6)
MINOR = np.array([-np.sin(np.pi / 6), np.cos(np.pi / 6)])  # unit vector along the minor axis (semi-axis 0.5)


def _start(fraction: float, speed: float, direction: np.ndarray = MINOR) -> np.ndarray:
    """Hover-deviation state at ``fraction`` of the way to the ellipse boundary, moving outward at ``speed``."""
    d = direction / np.sqrt(direction @ ELLIPSE @ direction)
    return np.r_[fraction * d, 0.1, speed * direction / np.linalg.norm(direction), 0.0]


def _random_states(seed: int, n: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.normal(size=(n, 6)) * np.array([0.6, 0.6, 0.3, 0.4, 0.4, 0.2])


@pytest.fixture(scope="module")
def nominal() -> RobustMPC:
    return RobustMPC(A, B, np.zeros((6, 9)), QW, RW)


@pytest.fixture(scope="module")
def fast() -> RobustMPC:
    return RobustMPC.from_uncertainty(UNC, QW, RW)


@pytest.fixture(scope="module")
def paper() -> RobustMPC:
    return RobustMPC.from_uncertainty(UNC, QW, RW, formulation="paper")


@pytest.fixture(scope="module")
def vertex() -> RobustMPC:
    return RobustMPC.from_uncertainty(UNC, QW, RW, formulation="vertex")


@pytest.fixture(scope="module")
def limited() -> RobustMPC:
    return RobustMPC.from_uncertainty(UNC, QW, RW, input_limits=LIMITS)


# ---------------------------------------------------------------------------------------------- nominal = LQR


def test_nominal_gamma_is_the_riccati_cost_and_the_moves_are_lqr(nominal):
    A_cl = A - B @ K_LQR
    for x in _random_states(0, 3):
        r = nominal.solve(x)
        assert r.feasible and r.status == "optimal"
        assert r.gamma == pytest.approx(x @ P_ARE @ x, rel=1e-5)
        # F is not unique; its action along the optimal trajectory x, A_cl x is.
        for z in (x, A_cl @ x):
            assert np.linalg.norm(r.F @ z + K_LQR @ z) <= 1e-3 * np.linalg.norm(K_LQR @ z)


@pytest.mark.parametrize("formulation", ["paper", "vertex"])
def test_without_uncertainty_every_formulation_is_the_lqr(formulation):
    c = RobustMPC(A, B, np.zeros((6, 9)), QW, RW, formulation=formulation)
    x = _random_states(9, 1)[0]
    assert c.solve(x).gamma == pytest.approx(x @ P_ARE @ x, rel=1e-5)


def test_nominal_solution_is_homogeneous_in_x(nominal):
    """gamma(s x) = s^2 gamma(x) and F(s x) = F(x): what the internal normalisation relies on, down to tiny x."""
    x = _random_states(1, 1)[0]
    r1 = nominal.solve(x)
    for s in (1e-5, 1e3):
        r = nominal.solve(s * x)
        assert r.gamma == pytest.approx(s**2 * r1.gamma, rel=1e-6)
        assert np.linalg.norm(r.F @ x - r1.F @ x) <= 1e-6 * np.linalg.norm(r1.F @ x)


def test_zero_state_is_feasible_with_zero_cost_and_a_usable_gain(fast):
    u, r = fast.control(np.zeros(6), ELLIPSE)
    assert r.feasible and r.gamma == 0.0
    assert np.all(np.isfinite(r.F)) and np.all(u == 0)
    assert fast.certificate_holds(np.zeros(6), ELLIPSE, r)


# ---------------------------------------------------------------------------------------------- robust gamma


def test_robust_gamma_is_not_below_the_nominal_one(nominal, fast):
    for x in _random_states(2, 3):
        r0, r = nominal.solve(x), fast.solve(x)
        assert r.feasible
        assert r.gamma >= r0.gamma * (1 - 1e-7)
        assert r.gamma > r0.gamma * 1.001  # 5 % / 10 % uncertainty does cost something


def test_fast_form_equals_paper_form(fast, paper):
    cases = [(x, None) for x in _random_states(3, 3)] + [(_start(0.5, 1.0), ELLIPSE)]
    t_fast, t_paper = [], []
    for x, ellipse in cases:
        rf, rp = fast.solve(x, ellipse), paper.solve(x, ellipse)
        assert rf.feasible and rp.feasible, (rf.status, rp.status)
        assert rf.gamma == pytest.approx(rp.gamma, rel=1e-3)
        t_fast.append(rf.solve_time)
        t_paper.append(rp.solve_time)
    # the output constraint is active in the last case, so Proposition 2's multipliers are compared as well
    assert fast.solve(cases[-1][0], ELLIPSE).gamma > 1.05 * fast.solve(cases[-1][0]).gamma
    assert np.median(t_fast) * 10 < np.median(t_paper)  # a loose bound, for a shared machine


def test_vertex_form_is_never_more_conservative(nominal, fast, vertex):
    """The vertex LMIs are exact for the box, the multiplier forms sufficient: nominal <= vertex <= fast."""
    for x, ellipse in [(_random_states(4, 1)[0], None), (_start(0.5, 1.0), ELLIPSE)]:
        rv, rf, r0 = vertex.solve(x, ellipse), fast.solve(x, ellipse), nominal.solve(x, ellipse)
        assert rv.feasible and rf.feasible
        assert r0.gamma * (1 - 1e-6) <= rv.gamma <= rf.gamma * (1 + 1e-6)


def test_fast_form_is_one_lmi_of_size_21_plus_n_delta(fast):
    sizes = sorted(c.shape[0] for c in fast.problem(False).constraints if isinstance(c, cp.constraints.PSD))
    assert sizes == [7, 21 + UNC.n_delta]  # [[1, x^T], [x, Q]] and Theorem 1
    sizes = sorted(c.shape[0] for c in fast.problem(True).constraints if isinstance(c, cp.constraints.PSD))
    n_out = sum(1 for i, _ in UNC.entries if i < 2)  # entries of the position rows reach y = C x
    assert sizes == [7, 6 + 2 + n_out, 21 + UNC.n_delta]


@pytest.mark.parametrize("formulation", FORMULATIONS)
def test_problems_are_dpp(formulation):
    c = RobustMPC.from_uncertainty(UNC, QW, RW, input_limits=LIMITS, formulation=formulation)
    for with_output in (False, True):
        assert c.problem(with_output).is_dcp(dpp=True)
        assert {p.name() for p in c.problem(with_output).parameters()} >= {"x", "umax_sq"}


# ---------------------------------------------------------------------------------------------- what a solution guarantees


def _vertex_models():
    return list(UNC.vertices())


def test_closed_loop_is_stable_with_lyapunov_decrease_at_every_vertex(fast):
    x = _random_states(5, 1)[0]
    r = fast.solve(x)
    P = r.P
    assert x @ P @ x <= r.gamma * (1 + 1e-6)
    stage = QW + r.F.T @ RW @ r.F
    for Av, Bv in _vertex_models():
        A_cl = Av + Bv @ r.F
        assert max(abs(np.linalg.eigvals(A_cl))) < 1
        decrease = A_cl.T @ P @ A_cl - P + stage  # (12): must be <= 0
        assert np.linalg.eigvalsh(decrease).max() <= 1e-6 * np.linalg.norm(P, 2)


def test_realised_cost_under_time_varying_vertex_models_is_at_most_gamma(fast):
    rng = np.random.default_rng(6)
    x0 = _random_states(6, 1)[0]
    r = fast.solve(x0)
    for _ in range(5):
        x, cost = x0.copy(), 0.0
        for zeta in UNC.sample_zeta(rng, (300,), vertex=True):
            Ak, Bk = UNC.matrices(zeta)
            u = r.F @ x
            cost += x @ QW @ x + u @ RW @ u
            x = Ak @ x + Bk @ u
        assert cost <= r.gamma * (1 + 1e-6)
        assert np.linalg.norm(x) < 1e-3 * np.linalg.norm(x0)


def test_input_limits_hold_on_the_whole_invariant_ellipsoid(fast, limited):
    x = _start(0.5, 1.0)
    free, r = fast.solve(x), limited.solve(x)
    assert np.any(np.abs(free.F @ x) > LIMITS)  # without the option the first move already saturates
    assert r.feasible and r.gamma >= free.gamma * (1 - 1e-7)
    # max over x in E = {x^T Q^-1 x <= 1} of |F_j x| is sqrt(F_j Q F_j^T)
    reach = np.sqrt(np.einsum("ij,jk,ik->i", r.F, r.Q, r.F))
    assert np.all(reach <= LIMITS * (1 + 1e-6))
    assert np.all(np.abs(r.F @ x) <= LIMITS * (1 + 1e-6))


def test_output_constraint_holds_for_every_vertex_and_the_certificate_agrees(fast):
    x = _start(0.5, 1.0)
    r = fast.solve(x, ELLIPSE)
    L = np.linalg.cholesky(r.Q)
    Le = np.linalg.cholesky(ELLIPSE)
    worst = max(np.linalg.norm(Le.T @ (Av + Bv @ r.F)[:2] @ L, 2) for Av, Bv in _vertex_models())
    assert worst <= 1 + 1e-6  # C (A + B F) maps E into the safety ellipse for every model
    assert worst >= 1 - 1e-3  # ... and the constraint is active here
    assert fast.certificate_holds(x, ELLIPSE, r)
    assert not fast.certificate_holds(x, _ellipse(0.8, 0.4, np.pi / 6), r)  # a smaller ellipse is not certified
    outside = 1.01 * x / np.sqrt(x @ np.linalg.solve(r.Q, x))
    assert not fast.certificate_holds(outside, ELLIPSE, r)  # a state outside E is not certified
    unconstrained = fast.solve(x)
    assert not fast.certificate_holds(x, ELLIPSE, unconstrained)
    assert not fast.certificate_holds(x, ELLIPSE, RMPCResult(None, np.inf, False, "infeasible", 0.0))


def test_certificate_triangle_bound_is_conservative(fast, monkeypatch):
    """With too many output vertices the check falls back to ||T0|| + sum ||dT_l||: never True where exact is False."""
    x = _start(0.5, 1.0)
    r = fast.solve(x, ELLIPSE)
    ellipses = [ELLIPSE * s for s in (0.6, 0.8, 0.9, 0.97, 1.0, 1.1)]
    exact = [fast.certificate_holds(x, E, r) for E in ellipses]
    monkeypatch.setattr(fast, "_vertex_outputs", None)  # what "too many vertices" leaves
    bound = [fast.certificate_holds(x, E, r) for E in ellipses]
    assert all(e for e, b in zip(exact, bound, strict=True) if b)
    assert bound[0] and not exact[-1]  # a roomy ellipse passes both, a tighter one neither
    assert bound != exact  # the bound is the one in use: it refuses an ellipse the exact check accepts


def _holds_at_scale(z: np.ndarray, r: RMPCResult, ellipse: np.ndarray) -> None:
    """Everything Theorem 1 + Proposition 2 + the input LMI promise, checked directly for ``r`` at state ``z``."""
    Q, F = r.Q, r.F
    assert z @ np.linalg.solve(Q, z) <= 1 + 1e-7  # z in E(Q)
    Le, L = np.linalg.cholesky(ellipse), np.linalg.cholesky(Q)
    for Av, Bv in _vertex_models():
        M = Av + Bv @ F
        assert np.linalg.eigvalsh(Q - M @ Q @ M.T).min() >= -1e-7 * np.abs(Q).max()  # E(Q) invariant at the vertex
        assert np.linalg.norm(Le.T @ M[:2] @ L, 2) <= 1 + 1e-6  # the next outputs stay in the safety ellipse
    assert np.all(np.sqrt(np.einsum("ij,jk,ik->i", F, Q, F)) <= LIMITS * (1 + 1e-6))  # inputs in limits on E(Q)


@pytest.mark.parametrize("far", [True, False])  # solved far out (the input limits bind) or near the target (slack)
def test_rescaled_solutions_keep_every_guarantee_at_their_new_scale(limited, far):
    ellipse = ELLIPSE
    x = _start(0.3, 0.5) if far else _start(0.05, 0.1)
    r = limited.solve(x, ellipse)
    assert r.feasible
    rng = np.random.default_rng(3)
    grown = shrunk = rejected = 0
    for z in list(_random_states(4, 200) * 0.5) + [x * k for k in (0.1, 0.5, 1.5, 3.0, 10.0)]:
        held = limited.certificate_holds(z, ellipse, r)
        s = limited.rescaled(z, ellipse, r)
        if held:
            assert s is not None  # rescaling accepts everything the plain certificate accepts
        if s is None:
            rejected += 1
            continue
        np.testing.assert_array_equal(s.F, r.F)  # the same gain, on the ellipsoid E(alpha Q)
        alpha = z @ np.linalg.solve(r.Q, z)
        assert s.gamma == pytest.approx(alpha * r.gamma) and np.allclose(s.Q, alpha * r.Q)
        _holds_at_scale(z, s, ellipse)
        grown += alpha > 1
        shrunk += alpha < 1
        # and the closed loop under random vertex models of the box keeps all of it
        for zeta in UNC.sample_zeta(rng, (25,), vertex=True):
            Ak, Bk = UNC.matrices(zeta)
            u = s.F @ z
            assert np.all(np.abs(u) <= LIMITS * (1 + 1e-6))
            z = Ak @ z + Bk @ u
            assert z @ np.linalg.solve(s.Q, z) <= 1 + 1e-7 and z[:2] @ ellipse @ z[:2] <= 1 + 1e-7
    assert shrunk > 0 and rejected > 0  # the teeth: too-large states are refused
    if not far:  # with slack in the limits, states outside E(Q) are kept on a grown ellipsoid
        assert grown > 0
    assert limited.rescaled(x, ELLIPSE, RMPCResult(None, np.inf, False, "infeasible", 0.0)) is None


@pytest.mark.parametrize(("fraction", "speed"), [(0.5, 1.5), (0.7, 1.0), (0.3, 2.0)])
def test_receding_horizon_under_random_vertex_models_never_leaves_the_safety_ellipse(fast, fraction, speed):
    rng = np.random.default_rng(int(100 * fraction + 10 * speed))
    x = _start(fraction, speed)
    assert x[:2] @ ELLIPSE @ x[:2] < 1
    # teeth: the unconstrained robust gain, applied to the nominal model, leaves the ellipse from this start
    F0, z, peak = fast.solve(x).F, x.copy(), 0.0
    for _ in range(60):
        z = A @ z + B @ (F0 @ z)
        peak = max(peak, z[:2] @ ELLIPSE @ z[:2])
    assert peak > 1
    gammas = []
    for zeta in UNC.sample_zeta(rng, (40,), vertex=True):
        r = fast.solve(x, ELLIPSE)
        assert r.feasible, r.status  # recursive feasibility: x(k+1) lies in the previous invariant ellipsoid
        gammas.append(r.gamma)
        Ak, Bk = UNC.matrices(zeta)
        x = Ak @ x + Bk @ (r.F @ x)
        assert x[:2] @ ELLIPSE @ x[:2] <= 1 + 1e-9
    assert all(g2 <= g1 * (1 + 1e-6) for g1, g2 in itertools.pairwise(gammas))  # gamma is non-increasing
    assert np.linalg.norm(x[:2]) < 0.5 * np.linalg.norm(_start(fraction, speed)[:2])


# ---------------------------------------------------------------------------------------------- failures


def test_infeasible_problem_gives_no_gain_and_no_nan(fast):
    before = fast.stats.feasible
    far = np.r_[3.0 * MINOR, 0, 0, 0, 0]  # 6x outside the 0.5 m semi-axis
    u, r = fast.control(far, ELLIPSE)
    assert u is None and not r.feasible and r.F is None and r.Q is None and r.gamma == np.inf
    assert r.status != "optimal"
    assert fast.stats.feasible == before


def test_solver_failures_are_caught_and_counted(monkeypatch):
    c = RobustMPC.from_uncertainty(UNC, QW, RW)
    x = _random_states(7, 1)[0]

    def raises(problem):
        raise cp.SolverError("injected")

    monkeypatch.setattr(c, "_solve_problem", raises)
    r = c.solve(x)
    assert not r.feasible and r.status == "solver_error" and "injected" in r.message and r.F is None
    monkeypatch.setattr(c, "_solve_problem", lambda problem: "infeasible")
    assert c.solve(x).status == "infeasible"
    assert c.stats.solver_errors == 1 and c.stats.infeasible == 1 and c.stats.feasible == 0


def test_optimal_inaccurate_is_accepted_only_if_it_verifies(monkeypatch):
    c = RobustMPC.from_uncertainty(UNC, QW, RW)
    x = _random_states(8, 1)[0]
    real = c._solve_problem
    exact = c.solve(x)

    def inaccurate(problem):
        real(problem)
        return cp.OPTIMAL_INACCURATE

    monkeypatch.setattr(c, "_solve_problem", inaccurate)
    r = c.solve(x)
    assert r.feasible and r.status == "optimal_inaccurate" and r.gamma == pytest.approx(exact.gamma, rel=1e-9)

    def corrupted(problem):
        real(problem)
        Q = problem.var_dict["Q"]
        Q.value = Q.value * 0.5  # violates x^T Q^-1 x <= 1 and the Lyapunov LMI
        return cp.OPTIMAL_INACCURATE

    monkeypatch.setattr(c, "_solve_problem", corrupted)
    r = c.solve(x)
    assert not r.feasible and r.status == "optimal_inaccurate_rejected" and r.F is None

    def not_definite(problem):
        real(problem)
        problem.var_dict["Q"].value = -np.eye(6)
        return cp.OPTIMAL

    monkeypatch.setattr(c, "_solve_problem", not_definite)
    r = c.solve(x)
    assert not r.feasible and r.status == "invalid_solution" and r.F is None and np.isinf(r.gamma)
    assert c.stats.inaccurate_accepted == 1 and c.stats.rejected == 2


# ---------------------------------------------------------------------------------------------- arguments


def test_bad_arguments_raise_clear_errors():
    delta = UNC.delta
    with pytest.raises(ValueError, match="A must be"):
        RobustMPC(np.ones((6, 5)), B, delta, QW, RW)
    with pytest.raises(ValueError, match="B must have shape"):
        RobustMPC(A, B[:5], delta, QW, RW)
    with pytest.raises(ValueError, match=r"delta must have shape \(6, 9\)"):
        RobustMPC(A, B, delta[:, :6], QW, RW)
    with pytest.raises(ValueError, match="delta must be >= 0"):
        RobustMPC(A, B, -delta, QW, RW)
    with pytest.raises(ValueError, match="delta must be finite"):
        RobustMPC(A, B, delta * np.nan, QW, RW)
    with pytest.raises(ValueError, match="state_weight must be positive definite"):
        RobustMPC(A, B, delta, np.diag([1, 1, 1, 1, 1, 0.0]), RW)
    with pytest.raises(ValueError, match="state_weight must be symmetric"):
        RobustMPC(A, B, delta, QW + np.triu(np.ones((6, 6)), 1), RW)
    with pytest.raises(ValueError, match="input_weight must be positive semidefinite"):
        RobustMPC(A, B, delta, QW, -RW)
    with pytest.raises(ValueError, match=r"input_weight must have shape \(3, 3\)"):
        RobustMPC(A, B, delta, QW, np.eye(2))
    with pytest.raises(ValueError, match="input_limits must be > 0"):
        RobustMPC(A, B, delta, QW, RW, input_limits=[0.3, 0.0, 0.3])
    with pytest.raises(ValueError, match=r"input_limits must have shape \(n_u,\) = \(3,\)"):
        RobustMPC(A, B, delta, QW, RW, input_limits=[0.3, 0.3])
    with pytest.raises(ValueError, match="formulation must be one of"):
        RobustMPC(A, B, delta, QW, RW, formulation="lifted")
    with pytest.raises(ValueError, match=r"enumerates 2\*\*n_delta vertices; n_delta=13 exceeds 12"):
        RobustMPC(A, B, np.where(np.arange(54).reshape(6, 9) < 13, 0.01, 0.0), QW, RW, formulation="vertex")
    with pytest.raises(ValueError, match="verify_tol"):
        RobustMPC(A, B, delta, QW, RW, verify_tol=0.0)
    c = RobustMPC(A, B, delta, QW, RW)
    with pytest.raises(ValueError, match=r"x must have shape \(6,\)"):
        c.solve(np.zeros(5))
    with pytest.raises(ValueError, match="x must be finite"):
        c.solve(np.full(6, np.nan))
    with pytest.raises(ValueError, match=r"ellipsoid must have shape \(2, 2\)"):
        c.solve(np.zeros(6), np.eye(3))
    with pytest.raises(ValueError, match="ellipsoid must be positive definite"):
        c.solve(np.zeros(6), np.diag([1.0, -1.0]))
    with pytest.raises(ValueError, match="ellipsoid must be symmetric"):
        c.solve(np.zeros(6), np.array([[1.0, 0.5], [0.0, 1.0]]))


def test_unlimited_inputs_may_be_marked_inf_and_zero_input_weight_is_allowed():
    c = RobustMPC(A, B, UNC.delta, QW, np.zeros((3, 3)), input_limits=[np.inf, 0.3, 0.3])
    x = _start(0.5, 1.0)
    r = c.solve(x, ELLIPSE)
    assert r.feasible
    reach = np.sqrt(np.einsum("ij,jk,ik->i", r.F, r.Q, r.F))
    assert np.all(reach[1:] <= 0.3 * (1 + 1e-6))
    assert c.problem(True).var_dict["X"].shape == (3, 3)


def test_output_gains_equal_the_largest_vertex_gain(fast, monkeypatch):
    """Proposition 2's check from the data solution sets keep (``output_data``) is the plain definition
    ``max over vertex models of ||Q_eps^1/2 C (A_v + B_v F) L||_2^2`` for ``Q = L L^T``, with one ellipsoid factor
    for all solutions or one each; the triangle-inequality bound used with too many vertices is never below it."""
    rng = np.random.default_rng(5)
    results = [r for r in (fast.solve(_start(*rng.uniform(0.1, 0.6, 2)), ELLIPSE) for _ in range(6)) if r.feasible]
    F = np.array([r.F for r in results])
    L = np.array([np.linalg.cholesky(r.Q) for r in results])
    H = np.concatenate([np.broadcast_to(np.eye(6), L.shape), F], axis=1) @ L
    assert len(H) >= 4
    data = fast.output_data(F, L)
    for E in (ELLIPSE, np.diag([4.0, 1.0]), np.array([[2.0, 0.7], [0.7, 1.0]])):
        Le = np.linalg.cholesky(E)
        want = [max(np.linalg.norm(Le.T @ fast.C @ np.hstack([Av, Bv]) @ h, 2) ** 2 for Av, Bv in _vertex_models()) for h in H]
        np.testing.assert_allclose(fast.output_gains(fast.ellipsoid_factor(E), data), want, rtol=1e-10)
        np.testing.assert_allclose(fast.output_gains(np.broadcast_to(Le, (len(H), 2, 2)), data), want, rtol=1e-10)
        with monkeypatch.context() as m:
            m.setattr(fast, "_vertex_outputs", None)
            bound = fast.output_gains(Le, fast.output_data(F, L))
            assert np.all(bound >= np.array(want) * (1 - 1e-12))
            np.testing.assert_array_equal(fast.output_gains(np.broadcast_to(Le, (len(H), 2, 2)), H), bound)
