from __future__ import annotations

import numpy as np
import pytest

from cvxpy_reference import CvxpyMPC
from mpc_fixtures import CFG, circle_window, obstacle_halfplanes, quad_mpc
from rampc import NominalMPC, TubeMPC
from rampc.errors import (
    ConfigurationError,
    EmptyTightenedSetError,
    MPCInfeasibleError,
    MPCSolveError,
    NonFiniteInputError,
    SolveStatus,
)
from rampc.linear import dlqr
from rampc.sets import HPolytope, Zonotope


def _random_instance(rng: np.random.Generator, N: int):
    k = int(rng.integers(0, 500))
    ref = circle_window(k, N, radius=rng.uniform(0.8, 1.6), speed=rng.uniform(0.3, 1.5))
    x = ref[0] + rng.normal(0, [0.05, 0.05, 0.05, 0.05, 0.05, 0.05])
    hp = obstacle_halfplanes(ref, radius=rng.uniform(0.5, 0.95)) if rng.random() < 0.7 else None
    return x, ref, hp


@pytest.mark.parametrize("kind", ["tube", "nominal"])
def test_matches_independent_cvxpy_formulation(kind: str) -> None:
    rng = np.random.default_rng(3 if kind == "tube" else 4)
    mpc = quad_mpc(kind, horizon=10)
    ref_mpc = CvxpyMPC(mpc)
    checked = 0
    for _ in range(12):
        x, ref, hp = _random_instance(rng, mpc.N)
        status, u_ref, x0_ref, U_ref, cost_ref = ref_mpc.solve(x, ref, halfplanes=hp)
        if status != "optimal":
            continue
        sol = mpc.solve(x, ref, halfplanes=hp, warm_start=False)
        assert sol.ok, sol.message
        tol, ctol = 1e-6, 1e-5
        np.testing.assert_allclose(sol.u, u_ref, atol=tol)
        np.testing.assert_allclose(sol.u_plan, U_ref, atol=tol)
        np.testing.assert_allclose(sol.x0, x0_ref, atol=tol)
        assert sol.cost == pytest.approx(cost_ref, rel=ctol, abs=1e-7)
        checked += 1
    assert checked >= 8


def test_unconstrained_with_dare_terminal_equals_lqr() -> None:
    rng = np.random.default_rng(0)
    A = np.array([[1.0, 0.1], [0.0, 1.0]])
    B = np.array([[0.005], [0.1]])
    Q, R = np.diag([2.0, 0.5]), np.array([[0.3]])
    K, _ = dlqr(A, B, Q, R)
    mpc = NominalMPC(A, B, Q, R, 15, P="dare")
    for _ in range(5):
        x = rng.normal(size=2)
        sol = mpc.solve(x, np.zeros((16, 2)), np.zeros((15, 1)))
        np.testing.assert_allclose(sol.u, -K @ x, atol=1e-8)


def test_tube_unconstrained_first_input_is_ancillary_about_optimal_x0() -> None:
    A = np.array([[1.0, 0.1], [0.0, 1.0]])
    B = np.array([[0.005], [0.1]])
    K, _ = dlqr(A, B, np.eye(2), np.eye(1))
    mpc = TubeMPC(A, B, np.eye(2), np.eye(1), 10, W=Zonotope.box([0.01, 0.01]), K=-K)
    x = np.array([0.3, -0.2])
    sol = mpc.solve(x, np.zeros((11, 2)), np.zeros((10, 1)))
    # unconstrained: the optimal nominal state is the origin-side corner of x ⊖ Z closest in cost, and the
    # applied input combines the plan and the ancillary feedback
    np.testing.assert_allclose(sol.u, sol.u0 + (-K) @ (x - sol.x0), atol=1e-12)
    assert mpc.Z.to_hpolytope().contains_point(x - sol.x0, tol=1e-9)


@pytest.mark.parametrize("kind", ["tube", "nominal"])
def test_warm_start_gives_cold_start_optimum(kind: str) -> None:
    mpc = quad_mpc(kind, horizon=15)
    x = circle_window(0, 15)[0]
    A, B = mpc.A, mpc.B
    for k in range(60):
        ref = circle_window(k, 15)
        hp = obstacle_halfplanes(ref)
        warm = mpc.solve(x, ref, halfplanes=hp, warm_start=True)
        cold = mpc.solve(x, ref, halfplanes=hp, warm_start=False)
        assert warm.ok and cold.ok
        np.testing.assert_allclose(warm.u_plan, cold.u_plan, atol=1e-7)
        x = A @ x + B @ warm.u


def test_fault_injection_infeasible_then_recovers() -> None:
    mpc = quad_mpc("tube", on_failure="raise")
    ref = circle_window(0, mpc.N)
    bad = ref[0].copy()
    bad[0] = 10.0  # far outside X ⊕ Z: no x_0 with x ∈ x_0 ⊕ Z inside the tightened X
    with pytest.raises(MPCInfeasibleError, match="status infeasible"):
        mpc.solve(bad, ref)
    sol = mpc.solve(ref[0], ref)
    assert sol.ok and sol.status is SolveStatus.OPTIMAL
    fresh = quad_mpc("tube").solve(ref[0], ref, warm_start=False)
    np.testing.assert_allclose(sol.u_plan, fresh.u_plan, atol=1e-7)


def test_fault_injection_iteration_limit_then_recovers() -> None:
    mpc = quad_mpc("nominal", on_failure="raise")
    ref = circle_window(0, mpc.N, radius=4.0, speed=3.0)  # outside the arena: many active constraints
    x = np.array([0.0, 0.0, 0.0, 0.0, 1.0, 0.0])
    mpc.backend.set_active_set_updates(0)  # DAQP decides (the updates alone find this set)
    mpc.backend.set_iteration_limit(2)
    with pytest.raises(MPCSolveError) as ei:
        mpc.solve(x, ref, warm_start=False)
    assert ei.value.status is SolveStatus.ITERATION_LIMIT
    mpc.backend.set_iteration_limit(2000)
    sol = mpc.solve(x, ref)
    assert sol.ok and sol.iterations > 2
    # the failure dropped the warm start: the answer is bit-identical to a fresh object's cold solve
    fresh_mpc = quad_mpc("nominal")
    fresh_mpc.backend.set_active_set_updates(0)
    fresh = fresh_mpc.solve(x, ref, warm_start=False)
    np.testing.assert_array_equal(sol.u_plan, fresh.u_plan)
    np.testing.assert_array_equal(sol.u, fresh.u)


def test_fault_injection_nan_measurement() -> None:
    mpc = quad_mpc("tube")
    ref = circle_window(0, mpc.N)
    first = mpc.solve(ref[0], ref)
    x = ref[0].copy()
    x[3] = np.nan
    with pytest.raises(NonFiniteInputError, match="not finite"):
        mpc.solve(x, ref)
    again = mpc.solve(ref[0], ref)
    np.testing.assert_allclose(again.u_plan, first.u_plan, atol=1e-9)
    assert again.fallbacks_total == 0


def test_hold_policy_uses_shifted_plan_and_counts() -> None:
    mpc = quad_mpc("tube", on_failure="hold")
    ref = circle_window(0, mpc.N)
    ok = mpc.solve(ref[0], ref)
    bad = ref[0].copy()
    bad[0] = 10.0
    held = mpc.solve(bad, circle_window(1, mpc.N))
    assert held.fallback == "hold" and held.fallbacks_total == 1 and not held.ok
    np.testing.assert_allclose(held.x0, ok.x_plan[1])
    assert np.all(held.u <= mpc.input_upper) and np.all(held.u >= mpc.input_lower)
    # a failed solve is not the next warm start: the next normal solve equals a cold one
    nxt = mpc.solve(ref[0], ref)
    cold = quad_mpc("tube").solve(ref[0], ref, warm_start=False)
    np.testing.assert_allclose(nxt.u_plan, cold.u_plan, atol=1e-7)


def test_ancillary_policy() -> None:
    mpc = quad_mpc("nominal", on_failure="ancillary")
    ref = circle_window(0, mpc.N)
    bad = ref[0].copy()
    bad[1] = 50.0  # velocity far beyond the bound: stage-1 state constraints cannot hold
    sol = mpc.solve(bad, ref)
    assert sol.fallback == "ancillary" and sol.fallbacks_total == 1
    assert np.all(np.isfinite(sol.u))


def test_empty_tightened_input_set_is_refused_with_numbers() -> None:
    A = np.array([[1.0, 0.1], [0.0, 1.0]])
    B = np.array([[0.005], [0.1]])
    K, _ = dlqr(A, B, np.eye(2), np.eye(1))
    with pytest.raises(EmptyTightenedSetError, match=r"U ⊖ KZ is empty for input 0: \[-0.1, 0.1\]"):
        TubeMPC(A, B, np.eye(2), np.eye(1), 5, W=Zonotope.box([0.5, 0.5]), K=-K, input_lower=[-0.1],
                input_upper=[0.1])


def test_empty_tightened_state_set_names_constraint() -> None:
    A = np.array([[1.0, 0.1], [0.0, 1.0]])
    B = np.array([[0.005], [0.1]])
    K, _ = dlqr(A, B, np.eye(2), np.eye(1))
    X = HPolytope.box([-0.05, -10], [0.05, 10])
    with pytest.raises(EmptyTightenedSetError, match=r"p ≤ 0.05 and its opposite bound an interval of width 0.1"):
        TubeMPC(A, B, np.eye(2), np.eye(1), 5, W=Zonotope.box([0.2, 0.2]), K=-K, state_constraints=X,
                constraint_names=["p ≤ 0.05", "v ≤ 10", "p ≥ -0.05", "v ≥ -10"])


def test_bad_shapes_are_refused() -> None:
    mpc = quad_mpc("nominal")
    with pytest.raises(ConfigurationError, match=r"x_ref must have shape \(N\+1, nx\) = \(13, 6\)"):
        mpc.solve(np.zeros(6), np.zeros((12, 6)))
    with pytest.raises(ConfigurationError, match="on_failure"):
        quad_mpc("nominal", on_failure="ignore")


def test_solution_arrays_are_read_only_records_that_later_steps_do_not_change() -> None:
    mpc = quad_mpc("tube")
    ref = circle_window(0, mpc.N)
    x = ref[0].copy()
    s1 = mpc.solve(x, ref)
    before = {k: getattr(s1, k).copy() for k in ("u", "u0", "x0", "x_plan", "u_plan", "theta")}
    x[:] = 5.0  # mutate caller's array after the call
    for k in before:
        with pytest.raises(ValueError, match="read-only"):
            getattr(s1, k)[...] = 99.0
    s2 = mpc.solve(circle_window(3, mpc.N)[0], circle_window(3, mpc.N))  # another problem
    for k, v in before.items():
        assert np.array_equal(getattr(s1, k), v), k  # the first record is unchanged
    assert not np.array_equal(s2.u_plan, before["u_plan"])
    s3 = mpc.solve(ref[0], ref)
    np.testing.assert_allclose(s3.u_plan, before["u_plan"], atol=1e-9)  # the same problem, the same plan


@pytest.mark.parametrize("capacity", [2, 8, 33])
def test_constraint_screening_is_exact(capacity: int) -> None:
    """DAQP sees only `capacity` constant rows at a time; the optimum must equal the full QP's."""
    from mpc_fixtures import CTRLS, W_DEFAULT
    from rampc.experiments.mpc_setup import ideal_model, state_constraints

    A, B = ideal_model(CTRLS)
    X, _ = state_constraints(CFG.mpc)
    kw = dict(state_constraints=X, input_lower=np.array(CFG.mpc.input_min_m),
              input_upper=np.array(CFG.mpc.input_max_m))
    kw["on_failure"] = "ancillary"
    full = TubeMPC(A, B, 10 * np.eye(6), np.eye(3), 12, W=W_DEFAULT, screening_capacity=None, **kw)
    scr = TubeMPC(A, B, 10 * np.eye(6), np.eye(3), 12, W=W_DEFAULT, screening_capacity=capacity, **kw)
    rng = np.random.default_rng(capacity)
    rounds = []
    n_ok = 0
    for k in range(40):
        ref = circle_window(k, 12, radius=rng.uniform(1.0, 3.5), speed=rng.uniform(0.5, 3.0))
        x = ref[0] + rng.normal(0, 0.03, 6)
        hp = obstacle_halfplanes(ref, radius=0.8)
        a, b = full.solve(x, ref, halfplanes=hp), scr.solve(x, ref, halfplanes=hp)
        assert a.status == b.status
        if a.ok:
            n_ok += 1
            np.testing.assert_allclose(b.u_plan, a.u_plan, atol=1e-7)
            np.testing.assert_allclose(b.x0, a.x0, atol=1e-7)
        rounds.append(b.path)
    assert n_ok >= 20
    if capacity == 2:
        assert {"screened", "full", "updated"} & set(rounds)  # more than the warm path was exercised


def test_support_of_tube_fast_path_equals_zonotope_support() -> None:
    mpc = quad_mpc("tube")
    rng = np.random.default_rng(5)
    a = np.zeros((13, 6))
    a[:, 0], a[:, 2] = rng.normal(size=13), rng.normal(size=13)  # one coordinate per block: fast path
    np.testing.assert_allclose(mpc.support_of_tube(a), mpc.Z.support(a), rtol=1e-12, atol=1e-12)
    b = rng.normal(size=(13, 6))  # general rows: generator path
    np.testing.assert_allclose(mpc.support_of_tube(b), mpc.Z.support(b), rtol=1e-12, atol=1e-12)


def test_an_off_centre_tube_tightens_the_half_planes_by_its_centre_too() -> None:
    """A Z given off-centre (``c ≠ 0``: the error ``x − x_0`` is biased) tightens every row by ``h_Z(a) = aᵀc +
    Σ|aᵀg|``, the half-planes' included: the same plans as the independent (cvxpy) formulation,
    with the half-planes binding, and a centre term that matters (≥ 1e-3 on some row)."""
    mpc = quad_mpc("tube", horizon=10)
    c = np.array([0.004, -0.01, -0.006, 0.008, 0.002, -0.004])
    Z = Zonotope(mpc.Z.c + c, mpc.Z.G, mpc.Z.blocks)
    tube = TubeMPC(mpc.A, mpc.B, mpc.Q, mpc.R, mpc.N, Z=Z, K=mpc.K, state_constraints=mpc.X,
                   input_lower=mpc.input_lower, input_upper=mpc.input_upper, terminal_set="none")
    oracle = CvxpyMPC(tube)
    rng = np.random.default_rng(5)
    active = centre = -np.inf
    for i in range(8):
        ref = circle_window(int(rng.integers(0, 300)), mpc.N, speed=1.2)
        a, b = obstacle_halfplanes(ref, center=(0.85, 0.45), radius=0.2) if i % 2 else obstacle_halfplanes(ref)
        x = ref[0] + rng.normal(0, 0.03, 6)
        status, u, x0, u_plan, _ = oracle.solve(x, ref, halfplanes=(a, b))
        assert status == "optimal"
        sol = tube.solve(x, ref, halfplanes=(a, b), warm_start=False)
        assert sol.ok, sol.message
        np.testing.assert_allclose(sol.u, u, atol=1e-6)
        np.testing.assert_allclose(sol.x0, x0, atol=1e-6)
        np.testing.assert_allclose(sol.u_plan, u_plan, atol=1e-6)
        h = tube.support_of_tube(a)
        np.testing.assert_allclose(h, a @ Z.c + np.abs(a @ Z.G).sum(axis=1), rtol=1e-12, atol=1e-15)
        active = max(active, float(np.max(np.einsum("ij,ij->i", a, sol.x_plan) - (b - h))))
        centre = max(centre, float(np.abs(a @ Z.c).max()))
    assert active > -1e-9 and centre > 1e-3
