"""Mixed state–input stage rows in the MPC (a command envelope) and the recovery QP."""

from __future__ import annotations

import numpy as np
import pytest

from cvxpy_reference import CvxpyMPC, lp_support
from rampc import NominalMPC, TubeMPC
from rampc.errors import ConfigurationError, SolveStatus
from rampc.mpc import StageConstraints
from rampc.sets import HPolytope, Zonotope

A0 = np.array([[1.0, 0.1], [0.0, 1.0]])
B0 = np.array([[0.005], [0.1]])
KM = np.array([[4.0, 2.5]])  # an inner loop u = −k_mᵀx + k_g r, as the ℓ1 ideal model's
KG = 4.0  # unit DC gain from r to the position
A = A0 - B0 @ KM
B = B0 * KG


def _envelope(limit: float) -> StageConstraints:
    # the inner loop's command: |−k_mᵀx + k_g r| ≤ limit
    return StageConstraints(np.vstack([-KM, KM]), np.array([[KG], [-KG]]), np.full(2, limit),
                            ("command ≤ limit", "command ≥ −limit"))


def _mpc(kind: str, limit: float = 1.5, on_failure: str = "raise", terminal: str = "tracking"):
    X = HPolytope.box([-2.0, -1.0], [2.0, 1.0])
    kw = dict(state_constraints=X, input_lower=[-3.0], input_upper=[3.0], stage_constraints=_envelope(limit),
              on_failure=on_failure)
    Q, R = np.diag([10.0, 1.0]), np.array([[0.5]])
    if kind == "tube":
        return TubeMPC(A, B, Q, R, 12, W=Zonotope.box([0.004, 0.02]), terminal_set=terminal, **kw)
    return NominalMPC(A, B, Q, R, 12, **kw)


def _ref(k: int, N: int, amp: float) -> np.ndarray:
    t = (k + np.arange(N + 1)) * 0.1
    return np.column_stack([amp * np.sin(0.8 * t), amp * 0.8 * np.cos(0.8 * t)])


@pytest.mark.parametrize("kind", ["tube", "nominal"])
def test_stage_rows_match_an_independent_formulation(kind: str) -> None:
    rng = np.random.default_rng(21)
    mpc = _mpc(kind)
    oracle = CvxpyMPC(mpc)
    active = checked = 0
    for k in range(40):
        ref = _ref(k, mpc.N, rng.uniform(0.4, 1.1))
        x = ref[0] + rng.normal(0, [0.05, 0.1])
        status, _, x0_ref, U_ref, _ = oracle.solve(x, ref)
        if status != "optimal":
            continue
        sol = mpc.solve(x, ref)
        assert sol.ok, sol.message
        np.testing.assert_allclose(sol.u_plan, U_ref, atol=1e-7)
        np.testing.assert_allclose(sol.x0, x0_ref, atol=1e-7)
        res = np.array([mpc.stage_constraints.residual(sol.x_plan[i], sol.u_plan[i]) for i in range(mpc.N)])
        assert res.max() <= mpc.stage_tightening.max() * -1 + 1e-8 if kind == "tube" else res.max() <= 1e-8
        active += bool(res.max() > -1e-6 - mpc.stage_tightening.max())
        checked += 1
    assert checked >= 30 and active >= 5  # the rows bind in some of the problems, or the test proves nothing


def test_tube_tightening_is_the_support_of_the_tube_in_the_command_direction() -> None:
    """The real command −k_mᵀx + u with x = x_i + e, u = u_i + K e stays within the limit for every e ∈ Z:
    the margin is max over Z of the command deviation, checked at Z's vertices (sampled) and by an LP."""
    mpc = _mpc("tube")
    Z = mpc.Z
    for j, row in enumerate(mpc.stage_constraints.F + mpc.stage_constraints.G @ mpc.K):
        assert mpc.stage_tightening[j] == pytest.approx(lp_support(Z.c, Z.G, row), rel=1e-9, abs=1e-12)
    rng = np.random.default_rng(2)
    sol = mpc.solve([0.3, 0.0], _ref(0, mpc.N, 1.8))
    assert sol.ok
    worst = -np.inf
    for _ in range(2000):
        e = Z.c + Z.G @ rng.choice([-1.0, 1.0], Z.G.shape[1])  # vertices of Z (a superset of them)
        for i in range(mpc.N):
            worst = max(worst, mpc.stage_constraints.residual(sol.x_plan[i] + e, sol.u_plan[i] + mpc.K @ e).max())
    assert worst <= 1e-9


def test_terminal_set_for_tracking_keeps_the_stage_rows_and_the_loop_feasible() -> None:
    """With the stage rows in the invariant set for tracking, the tube MPC stays feasible under disturbances at
    the vertices of W and every applied command is within the limit (recursive feasibility)."""
    mpc = _mpc("tube", limit=1.2)
    assert mpc.terminal is not None and mpc.terminal.certified
    rng = np.random.default_rng(7)
    x = np.array([0.0, 0.0])
    worst = -np.inf
    for k in range(300):
        ref = np.tile([1.9 * np.sign(np.sin(0.05 * k)), 0.0], (mpc.N + 1, 1))  # steps to the edge of X
        sol = mpc.solve(x, ref)
        assert sol.ok, (k, sol.message)
        worst = max(worst, float(mpc.stage_constraints.residual(x, sol.u).max()))
        w = np.array([0.004, 0.02]) * rng.choice([-1.0, 1.0], 2)
        x = A @ x + B @ sol.u + w
    assert worst <= 1e-9


def test_recovery_qp_returns_to_the_constraints_and_is_exact_when_feasible() -> None:
    hard = _mpc("tube", on_failure="hold")
    soft = _mpc("tube", on_failure="recover")
    ref = _ref(0, hard.N, 1.0)
    # feasible: the recovery policy changes nothing
    a, b = hard.solve([0.2, 0.1], ref), soft.solve([0.2, 0.1], ref)
    assert a.ok and b.ok
    np.testing.assert_array_equal(a.u, b.u)
    # far outside X (velocity 1.6 > 1): the hard problem is infeasible, the recovery plan comes back
    x = np.array([1.5, 1.6])
    s = soft.solve(x, ref)
    assert s.status is SolveStatus.INFEASIBLE and s.fallback == "recover" and s.kkt is not None and s.kkt.ok
    assert s.violation[0] > 0.05 and s.violation[-1] == 0.0
    first_ok = int(np.flatnonzero(s.violation <= 1e-9)[0])
    assert np.all(s.violation[first_ok:] <= 1e-9)  # once back inside, it stays inside
    assert s.fallbacks_total == 1
    # closed loop from there: back to verified optimal plans within a few steps
    steps = 0
    for k in range(40):
        s = soft.solve(x, _ref(k, soft.N, 1.0))
        if s.ok:
            break
        steps += 1
        x = A @ x + B @ s.u
    assert s.ok and steps <= first_ok + 3
    # after infeasible steps and the recovery QP, reset() leaves an object that answers as a fresh one
    soft.reset()
    fresh = _mpc("tube", on_failure="recover")
    for k in range(5):
        xk = np.array([0.2 - 0.05 * k, 0.1])
        a, b = soft.solve(xk, _ref(k, soft.N, 1.0)), fresh.solve(xk, _ref(k, fresh.N, 1.0))
        assert a.ok and b.ok
        np.testing.assert_array_equal(a.u, b.u)
        assert a.fallbacks_total == b.fallbacks_total == 0


def test_stage_constraints_refuse_bad_data() -> None:
    with pytest.raises(ConfigurationError, match="as many rows"):
        StageConstraints(np.zeros((2, 2)), np.zeros((1, 1)), np.zeros(2))
    with pytest.raises(ConfigurationError, match="finite"):
        StageConstraints(np.zeros((1, 2)), np.ones((1, 1)), [-np.inf])
    with pytest.raises(ConfigurationError, match="finite"):
        StageConstraints(np.array([[np.nan, 0.0]]), np.ones((1, 1)), [1.0])
    with pytest.raises(ConfigurationError, match="columns"):
        NominalMPC(A, B, np.eye(2), np.eye(1), 5, stage_constraints=StageConstraints(np.zeros((1, 3)), np.ones((1, 1)),
                                                                                      [1.0]))
    with pytest.raises(ConfigurationError, match="recover"):
        NominalMPC(A, B, np.eye(2), np.eye(1), 5, on_failure="retry")
