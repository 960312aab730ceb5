"""Regression tests for the QP-core defects of issue 8 and a fault matrix: every bad input gives a typed error
or a recorded fallback, and the object afterwards answers exactly as a fresh (or an untouched twin) one."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest

from cvxpy_reference import CvxpyMPC
from mpc_fixtures import CFG, CTRLS, circle_window, obstacle_halfplanes, quad_mpc
from rampc import NominalMPC, TubeMPC
from rampc.closed_loop import Cylinder
from rampc.errors import (
    ConfigurationError,
    MPCInfeasibleError,
    MPCSolveError,
    NonFiniteInputError,
    RampcError,
    SolveStatus,
)
from rampc.experiments import tube_validation as tv
from rampc.experiments.mpc_setup import make_mpc
from rampc.mpc.qp import VALUE_LIMIT, VerifiedQP
from rampc.sets import HPolytope, Zonotope

DATA = Path(__file__).parent / "data"


def _same(a, b) -> None:
    """Bit-identical solutions."""
    assert a.status == b.status and a.fallback == b.fallback
    for name in ("u", "u0", "x0", "x_plan", "u_plan"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)


def _two_state_tube(rng: np.random.Generator, capacity) -> TubeMPC:
    A = np.array([[1.0, 0.1], [0.0, 1.0]]) + rng.normal(0, 0.01, (2, 2))
    B = np.array([[0.005], [0.1]]) + rng.normal(0, 0.002, (2, 1))
    return TubeMPC(A, B, np.diag([10.0, 1.0]), np.eye(1), 8, W=Zonotope.box([0.002, 0.01]),
                   state_constraints=HPolytope.box([-2.0, -1.5], [2.0, 1.5]), input_lower=[-2.0], input_upper=[2.0],
                   screening_capacity=capacity)


# ---------------------------------------------------------------- defect 1: state after growth and failure
@pytest.mark.parametrize("capacity", [1, 2, 5])
def test_reused_object_after_infeasible_and_growth_equals_fresh(capacity) -> None:
    """One object, reset between problems, an infeasible problem (which grows the screening to every row) in
    between: every later answer equals a freshly built object's, bit for bit, and matches cvxpy."""
    rng = np.random.default_rng(capacity)
    for _model in range(6):
        seed = int(rng.integers(1 << 30))
        reused = _two_state_tube(np.random.default_rng(seed), capacity)
        cvx = CvxpyMPC(reused)
        for j in range(12):
            reused.reset()
            if j % 3 == 1:  # infeasible: x far outside X ⊕ Z
                with pytest.raises(MPCInfeasibleError):
                    reused.solve(np.array([9.0, 0.0]), np.zeros((reused.N + 1, 2)))
                reused.reset()
            x = rng.uniform(-1.5, 1.5, 2)
            ref = np.tile(rng.uniform(-2.5, 2.5, 2), (reused.N + 1, 1))
            a = np.tile([1.0, 0.3], (reused.N + 1, 1))
            hp = (a, np.full(reused.N + 1, rng.uniform(-0.5, 1.5)))
            fresh = _two_state_tube(np.random.default_rng(seed), capacity)
            try:
                f = fresh.solve(x, ref, halfplanes=hp)
            except MPCInfeasibleError:
                with pytest.raises(MPCInfeasibleError):
                    reused.solve(x, ref, halfplanes=hp)
                continue
            r = reused.solve(x, ref, halfplanes=hp)
            _same(r, f)
            with warnings.catch_warnings():  # cvxpy warns of the inaccurate status it returns, handled here
                warnings.filterwarnings("ignore", "Solution may be inaccurate", UserWarning)
                status, u_ref, *_ = cvx.solve(x, ref, halfplanes=hp)
            if status == "optimal_inaccurate":
                continue  # the reference is undecided here; ours is verified (r.kkt) and equal to a fresh one's
            assert status == "optimal" and r.kkt.ok
            np.testing.assert_allclose(r.u, u_ref, atol=1e-6)


def test_hold_policy_after_one_infeasible_step_stays_exact() -> None:
    """With on_failure="hold" one infeasible step must not make later answers suspect."""
    mpc = quad_mpc("tube", on_failure="hold")
    cvx = CvxpyMPC(mpc)
    ref = circle_window(0, mpc.N)
    mpc.solve(ref[0], ref)
    bad = ref[0].copy()
    bad[0] = 10.0
    assert mpc.solve(bad, ref).fallback == "hold"
    for k in range(1, 8):
        ref = circle_window(k, mpc.N)
        hp = obstacle_halfplanes(ref, radius=0.9)
        sol = mpc.solve(ref[0], ref, halfplanes=hp)
        assert sol.ok and sol.kkt is not None and sol.kkt.ok
        status, u_ref, *_ = cvx.solve(ref[0], ref, halfplanes=hp)
        assert status == "optimal"
        np.testing.assert_allclose(sol.u, u_ref, atol=1e-6)


# ---------------------------------------------------------------- defect 2: the recorded step-127 problem
def test_validate_tube_seed1_run2012_step127_is_optimal() -> None:
    """`rampc validate tube --runs 2500 --steps 400 --seed 1` failed at run 2012, step 127 with "constraint
    screening did not settle" (recorded from the previous main); the same QP is solved and verified."""
    d = np.load(DATA / "validate_tube_seed1_run2012_step127.npz")
    mpc = make_mpc("tube", CFG.mpc, CTRLS, CFG.dt, W=Zonotope.box(list(tv.DEFAULT_GAMMA) * 3))
    sol = mpc.solve(d["x"], d["x_ref"], halfplanes=(d["a"], d["b"]))
    assert sol.status is SolveStatus.OPTIMAL and sol.kkt.ok
    status, u_ref, x0_ref, *_ = CvxpyMPC(mpc).solve(d["x"], d["x_ref"], halfplanes=(d["a"], d["b"]))
    assert status == "optimal"
    np.testing.assert_allclose(sol.u, u_ref, atol=1e-6)
    np.testing.assert_allclose(sol.x0, x0_ref, atol=1e-6)


@pytest.mark.parametrize("rounds", [0, 1, 3])
def test_a_screening_that_does_not_settle_falls_back_to_all_rows(rounds: int) -> None:
    """A chain of rows (z_0 ≤ 1, z_{i+1} − z_i ≤ 1) from z_u = 100: each screened solve violates exactly the next
    row, so a screening that only grew by violated rows would need one attempt per row (30) and run out of
    attempts. After ``screening_rounds`` screened attempts every row is used: optimal, on the full problem."""
    n = 30
    A = np.zeros((n, n))
    A[0, 0] = 1.0
    for i in range(1, n):
        A[i, i - 1], A[i, i] = -1.0, 1.0
    qp = VerifiedQP(np.eye(n), A, 0, screening_capacity=1, screening_rounds=rounds, active_set_updates=0)
    res = qp.solve(np.full(n, -100.0), np.full(n, -np.inf), np.ones(n))
    assert res.status is SolveStatus.OPTIMAL and res.kkt.ok and res.path == "full"
    np.testing.assert_allclose(res.z, np.arange(1.0, n + 1.0), atol=1e-9)  # z_i = i + 1: every row active


@pytest.mark.parametrize(("excess", "expected"), [(0.0, "feasible"), (2e-12, "feasible"), (1e-8, "undecided"),
                                                  (1e-6, "infeasible")])
def test_a_daqp_failure_is_reported_infeasible_only_when_the_phase1_lp_proves_it(excess: float,
                                                                                  expected: str) -> None:
    """DAQP made to fail on every call (its iteration limit): the phase-1 LP decides. Rows z_0 ≤ 1, z_1 ≤ 1,
    z_0 + z_1 ≥ 2 + excess; the verification's tolerance is 2e-10 here. Excess 0: feasible. 2e-12: the true τ* ≈
    5.9e-13 is within the tolerance; HiGHS (feasibility tolerance 1e-7) reports τ* = 0 and its point meets every
    row to within 2e-12, so the problem is reported feasible. 1e-8: HiGHS again reports 0, but its point violates a
    row by 1e-8 > tolerance: undecided, and said so. 1e-6: τ* > tolerance proves infeasibility. A failure on a
    problem the LP does not prove infeasible keeps DAQP's own status, never INFEASIBLE."""
    qp = VerifiedQP(np.eye(2), np.array([[1.0, 0.0], [0.0, 1.0], [1.0, 1.0]]), 0, active_set_updates=0)
    fail = (SolveStatus.ITERATION_LIMIT, -4, np.full(2, np.nan), np.zeros(0), 1, 0.0)
    qp._daqp_solve = lambda *a, **k: fail  # an instance attribute: this object only
    res = qp.solve(np.zeros(2), np.array([-np.inf, -np.inf, 2.0 + excess]), np.array([1.0, 1.0, np.inf]))
    assert not res.status.ok
    if expected == "infeasible":
        assert res.status is SolveStatus.INFEASIBLE and "phase-1 LP" in res.message
    elif expected == "feasible":
        assert res.status is SolveStatus.ITERATION_LIMIT and res.feasible is True, res.message
    else:
        assert res.status is SolveStatus.ITERATION_LIMIT and not res.feasible and "undecided" in res.message


@pytest.mark.parametrize("infeasible", ["bounds crossed", "phase-1 LP"])
def test_a_failed_solve_drops_the_warm_start(infeasible: str) -> None:
    """``solve``'s contract: the warm start is replaced only by a verified solution and dropped on any failure.
    Solved twice, the second solve starts from the first's active set (path 'warm'); after an infeasible problem
    (a row whose bounds cross, or rows the phase-1 LP proves inconsistent) the next solve starts cold, as a fresh
    object does: the same path and the same floats."""
    def make() -> VerifiedQP:
        return VerifiedQP(np.eye(3), np.vstack([np.eye(3), [[1.0, 1.0, 0.0]]]), 0)

    f, bl, bu = np.full(3, -2.0), np.full(4, -np.inf), np.array([1.0, 1.0, 1.0, 1.5])
    qp = make()
    first, again = qp.solve(f, bl, bu), qp.solve(f, bl, bu)
    assert first.status.ok and again.status.ok and again.path == "warm" and first.path != "warm"
    bad = bl.copy()
    if infeasible == "bounds crossed":
        bad[3] = 1.8  # z_0 + z_1 ≥ 1.8 and ≤ 1.5
    else:
        bad[:2] = 0.9  # z_0, z_1 ≥ 0.9 and z_0 + z_1 ≤ 1.5
    res = qp.solve(f, bad, bu)
    assert res.status is SolveStatus.INFEASIBLE
    after, fresh = qp.solve(f, bl, bu), make().solve(f, bl, bu)
    assert after.status.ok and after.path == fresh.path == first.path
    np.testing.assert_array_equal(after.z, fresh.z)


def test_reset_forgets_the_plan_that_hold_would_shift() -> None:
    """``on_failure="hold"`` shifts the previous successful plan, one stage per failed step. After ``reset()``
    there is none: an infeasible step (the state far outside X) falls back to the ancillary feedback, as on a
    fresh object, not to the plan from before the reset."""
    A, B = np.array([[1.0, 0.1], [0.0, 1.0]]), np.array([[0.005], [0.1]])

    def make() -> TubeMPC:
        return TubeMPC(A, B, np.eye(2), np.eye(1), 10, W=Zonotope.box([0.01, 0.05]), on_failure="hold",
                       state_constraints=HPolytope.box([-1, -1], [1, 1]), input_lower=[-2.0], input_upper=[2.0])

    mpc, ref, far = make(), np.tile([0.8, 0.0], (11, 1)), np.array([5.0, 0.0])
    plan = mpc.solve(np.array([-0.5, 0.0]), ref)
    assert plan.ok and np.unique(plan.x_plan[:4, 0]).size == 4  # a plan that moves: each stage its own
    for j in (1, 2, 3):  # each failed step advances one stage along the last successful plan
        held = mpc.solve(far, ref)
        assert held.fallback == "hold"
        np.testing.assert_array_equal(held.u0, plan.u_plan[j])
        np.testing.assert_array_equal(held.x0, plan.x_plan[j])
    mpc.reset()
    after, fresh = mpc.solve(far, ref), make().solve(far, ref)
    assert after.fallback == fresh.fallback == "ancillary" and after.fallbacks_total == fresh.fallbacks_total == 1
    np.testing.assert_array_equal(after.u, fresh.u)
    assert np.isnan(after.x_plan).all() and np.isnan(fresh.x_plan).all()


@pytest.mark.slow
def test_validate_tube_2500_runs_seed1_exits_0(capsys) -> None:
    from rampc.cli.main import main

    assert main(["validate", "tube", "--runs", "2500", "--steps", "400", "--seed", "1", "--json"]) == 0


# ---------------------------------------------------------------- defect 3: no sentinel
def test_huge_finite_measurement_is_refused_not_clamped() -> None:
    mpc = quad_mpc("tube", on_failure="raise")
    ref = circle_window(0, mpc.N)
    x = ref[0].copy()
    x[0] = float(np.finfo(np.float32).max)
    with pytest.raises(NonFiniteInputError, match="numeric domain"):
        mpc.solve(x, ref)
    nominal = NominalMPC(np.array([[1.0, 0.1], [0.0, 1.0]]), np.array([[0.005], [0.1]]), np.eye(2), np.eye(1), 10,
                         state_constraints=HPolytope.box([-5, -5], [5, 5]), input_lower=[-1], input_upper=[1])
    with pytest.raises(NonFiniteInputError, match="numeric domain"):
        nominal.solve(np.array([1e100, 0.0]), np.zeros((11, 2)))
    # just inside the domain: a clean infeasible, not an "optimal" u = 0
    with pytest.raises(MPCInfeasibleError):
        nominal.solve(np.array([0.9 * VALUE_LIMIT, 0.0]), np.zeros((11, 2)))


def test_halfplane_offsets_minus_inf_and_huge() -> None:
    mpc = quad_mpc("tube", on_failure="raise")
    ref = circle_window(0, mpc.N)
    a, b = obstacle_halfplanes(ref, radius=0.5)
    with pytest.raises(NonFiniteInputError, match="numeric domain"):
        mpc.solve(ref[0], ref, halfplanes=(a, np.where(np.arange(b.size) == 3, -2e20, b)))
    with pytest.raises(MPCInfeasibleError, match="−inf"):
        mpc.solve(ref[0], ref, halfplanes=(a, np.where(np.arange(b.size) == 3, -np.inf, b)))
    # +inf: that stage is unconstrained, exactly as a zero row
    b_inf = np.where(np.arange(b.size) == 3, np.inf, b)
    a_zero = a.copy()
    a_zero[3] = 0.0
    s1 = quad_mpc("tube").solve(ref[0], ref, halfplanes=(a, b_inf))
    s2 = quad_mpc("tube").solve(ref[0], ref, halfplanes=(a_zero, b))
    np.testing.assert_allclose(s1.u_plan, s2.u_plan, atol=1e-12)


def test_dynamic_rows_are_verified() -> None:
    """A half-plane violated by the unconstrained optimum must be active in the returned plan."""
    mpc = quad_mpc("tube")
    ref = circle_window(0, mpc.N, speed=1.5)
    a, b = obstacle_halfplanes(ref, center=(0.85, 0.45), radius=0.2)  # the reference passes through it
    assert np.any(np.einsum("ij,ij->i", a, ref) > b)
    sol = mpc.solve(ref[0], ref, halfplanes=(a, b))
    assert sol.ok and sol.kkt.ok
    lhs = np.einsum("ij,ij->i", a, sol.x_plan)
    assert np.all(lhs <= b - mpc.support_of_tube(a) + 1e-8)
    assert np.max(lhs - (b - mpc.support_of_tube(a))) > -1e-9  # active somewhere


# ---------------------------------------------------------------- rows at the edge of the double range
def _short(v: np.ndarray) -> np.ndarray:
    """``v`` rounded to multiples of 1/8 (a few significant bits: exact after scaling by 2^-1062)."""
    return np.round(np.asarray(v) * 8.0) / 8.0


@pytest.mark.parametrize("kind", ["tube", "nominal"])
@pytest.mark.parametrize("k", [200, 520, 1000, 1062])
def test_a_halfplane_scaled_by_a_power_of_two_is_the_same_constraint(kind, k) -> None:
    """``(a, b)`` and ``(2^-k a, 2^-k b)`` are the same half-planes, down to subnormal normals: the same status and
    plan, bit for bit (before: 1/‖a‖ overflowed for a normal below ≈ 1e-308, the row's coefficients became inf
    and NaN, and a plan breaking the half-planes by 1 m was verified OPTIMAL)."""
    ref = circle_window(0, 12, speed=1.5)
    a, b = obstacle_halfplanes(ref, center=(0.85, 0.45), radius=0.2)  # the reference passes through it: active
    a, b = _short(a), _short(b)
    x = ref[0] if kind == "tube" else ref[0] + 0.01
    plain = quad_mpc(kind).solve(x, ref, halfplanes=(a, b))
    assert plain.ok
    assert np.einsum("ij,ij->i", a, plain.x_plan)[1:].max() > (b[1:] - (quad_mpc(kind).support_of_tube(a)[1:]
                                                                        if kind == "tube" else 0.0)).min() - 1e-6
    scaled = quad_mpc(kind).solve(x, ref, halfplanes=(np.ldexp(a, -k), np.ldexp(b, -k)))
    _same(scaled, plain)
    # infeasible at every scale: p_x ≤ −1 at every stage, the state at p_x ≈ 1
    a1 = np.zeros_like(a)
    a1[:, 0] = 1.0
    b1 = np.full(b.shape, -1.0)
    for s in (0, k):
        with pytest.raises(MPCInfeasibleError):
            quad_mpc(kind, on_failure="raise").solve(x, ref, halfplanes=(np.ldexp(a1, -s), np.ldexp(b1, -s)))


@pytest.mark.parametrize("k", [-600, 600, 1000, 1070])
def test_verified_qp_dynamic_rows_scaled_by_a_power_of_two_are_the_same_rows(k) -> None:
    """A dynamic row and its bounds scaled by 2^-k (entries down to subnormal, or up to 2^600): the same answer bit
    for bit, feasible and infeasible; warm (candidates) and cold (DAQP)."""
    rng = np.random.default_rng(k % 97)
    n, md = 6, 4
    M = rng.normal(size=(n, n))
    H = M @ M.T + n * np.eye(n)
    A_s = np.vstack([np.eye(n), -np.eye(n)])
    A_d = _short(rng.normal(size=(md, n)))
    f = _short(rng.normal(size=n) * 8.0)
    bl = np.concatenate([np.full(2 * n, -np.inf), np.full(md, -np.inf)])
    bu = np.concatenate([np.full(2 * n, 2.0), _short(rng.normal(size=md) - 1.0)])
    for warm in (False, True):
        plain, scaled = VerifiedQP(H, A_s, md), VerifiedQP(H, A_s, md)
        for _ in range(2):  # the second solve starts from the first's active set
            r1 = plain.solve(f, bl, bu, A_d, warm=warm)
            r2 = scaled.solve(f, bl, np.concatenate([bu[: 2 * n], np.ldexp(bu[2 * n :], -k)]), np.ldexp(A_d, -k),
                              warm=warm)
            assert r1.status is SolveStatus.OPTIMAL and r2.status is SolveStatus.OPTIMAL
            np.testing.assert_array_equal(r2.z, r1.z)
            assert r1.kkt.ok and r2.kkt.ok
    # infeasible: 2^-k (row) z ≤ 2^-k (−100) contradicts |z| ≤ 2
    bu_inf = bu.copy()
    bu_inf[-1] = -100.0
    for s in (0, k):
        r = VerifiedQP(H, A_s, md).solve(f, bl, np.concatenate([bu_inf[: 2 * n], np.ldexp(bu_inf[2 * n :], -s)]),
                                         np.ldexp(A_d, -s))
        assert r.status is SolveStatus.INFEASIBLE, (s, r.status, r.message)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_qp_data_is_refused_and_a_nan_row_value_never_verifies(bad) -> None:
    """``solve`` and ``solve_buffered`` refuse a non-finite row coefficient or linear term and a NaN bound, and
    change nothing; the verification itself counts a NaN row value as a violation (before: NaN compared as no
    violation, and a buffered row holding inf verified z = 0 as OPTIMAL)."""
    n = 3
    A_s = np.vstack([np.eye(n), -np.eye(n)])
    bl, bu = np.full(2 * n + 1, -np.inf), np.r_[np.ones(2 * n), 0.5]
    qp = VerifiedQP(np.eye(n), A_s, 1)
    twin = VerifiedQP(np.eye(n), A_s, 1)
    ok_row = np.array([[1.0, 1.0, 0.0]])
    f = np.array([-1.0, -2.0, 0.5])
    for args in ((f, bl, bu, np.array([[bad, 0.0, 0.0]])), (np.r_[bad, 0.0, 0.0], bl, bu, ok_row)):
        with pytest.raises(NonFiniteInputError, match="nothing was solved"):
            qp.solve(*args)
    if np.isnan(bad):
        with pytest.raises(NonFiniteInputError, match="NaN at row"):
            qp.solve(f, bl, np.r_[bu[:-1], bad], ok_row)
    r1, r2 = qp.solve(f, bl, bu, ok_row), twin.solve(f, bl, bu, ok_row)
    np.testing.assert_array_equal(r1.z, r2.z)
    qp.dynamic_rows[0] = [bad, 0.0, 0.0]
    with pytest.raises(NonFiniteInputError, match="dynamic rows"):
        qp.solve_buffered(np.zeros(n))
    # the check: a NaN row value is a violation, whatever the bounds
    z = np.zeros(n)
    Az = np.r_[np.zeros(2 * n), np.nan]
    rep, _ = twin.verify(z, np.zeros(0, dtype=int), np.zeros(0, dtype=int), np.zeros(0), None,
                         twin.bl_buffer.copy(), np.full(2 * n + 1, np.inf), Az)
    assert not rep.ok and rep.primal == np.inf


def test_verified_qp_refuses_constant_rows_outside_the_double_range_it_normalises() -> None:
    for row in ([1e-160, 0.0], [0.0, 1e160], [0.0, 0.0]):
        with pytest.raises(ConfigurationError, match=r"2\^-500"):
            VerifiedQP(np.eye(2), np.array([row, [1.0, 1.0]]), 0)
    VerifiedQP(np.eye(2), np.array([[1e-150, 0.0], [1e150, 1.0]]), 0)  # inside: accepted


# ---------------------------------------------------------------- defect 4: NaN bounds
@pytest.mark.parametrize("kw", [dict(input_upper=[np.nan]), dict(input_lower=[np.nan]),
                                dict(input_upper=[1e20]), dict(input_lower=["a"])])
def test_bad_input_bounds_refused_at_construction(kw) -> None:
    A, B = np.array([[1.0, 0.1], [0.0, 1.0]]), np.array([[0.005], [0.1]])
    with pytest.raises((ConfigurationError, ValueError)):
        NominalMPC(A, B, np.eye(2), np.eye(1), 5, **kw)


def test_construction_refuses_what_it_cannot_build_with_a_typed_error() -> None:
    """Found by a fuzz of the constructors: a horizon whose condensed QP would not fit in memory (before: numpy's
    MemoryError after trying to allocate 30 GiB), sets of the wrong type (AttributeError), bounds given as a dict
    (float()'s TypeError), and weights so far apart that scipy's Riccati solution is wrong without a word
    (Q = 1e100 · diag(10, 1), R = 1: relative residual 0.33, and a plan verified for the wrong terminal weight;
    refused then, solved and verified since dlqr rescales the weights)."""
    from rampc.errors import DesignConditionError
    from rampc.linear.lti import dlqr

    A, B = np.array([[1.0, 0.1], [0.0, 1.0]]), np.array([[0.005], [0.1]])
    W = Zonotope.box([0.002, 0.01])
    with pytest.raises(ConfigurationError, match=r"horizon 1000000000 is too long.*GiB.*at most"):
        NominalMPC(A, B, np.eye(2), np.eye(1), 10**9)
    for kw in (dict(W=np.eye(2)), dict(W="box"), dict(W=W, state_constraints=np.eye(2)), dict(Z=[0.1, 0.1])):
        with pytest.raises(ConfigurationError, match=r"must be a rampc\.sets"):
            TubeMPC(A, B, np.eye(2), np.eye(1), 5, **kw)
    with pytest.raises(ConfigurationError, match=r"state_constraints must be a rampc\.sets\.HPolytope"):
        NominalMPC(A, B, np.eye(2), np.eye(1), 5, state_constraints="x")
    with pytest.raises(ConfigurationError, match="input_upper"):
        NominalMPC(A, B, np.eye(2), np.eye(1), 5, input_upper={"u": 1.0})
    # Q = 1e100 · diag(10, 1), R = 1 was refused (scipy's P wrong: relative residual 0.33); solved divided by a
    # power of two (dlqr), its P passes the residual check and K is the cheap-control limit of Q = 1e12 · diag
    K_cheap = dlqr(A, B, np.diag([10.0, 1.0]) * 1e12, np.eye(1))[0]
    np.testing.assert_allclose(dlqr(A, B, np.diag([10.0, 1.0]) * 1e100, np.eye(1))[0], K_cheap, rtol=1e-6)
    with pytest.raises(DesignConditionError, match="no stabilising solution"):  # the expensive-control limit
        dlqr(A, B, np.diag([10.0, 1.0]) * 1e-300, np.eye(1))
    with pytest.raises(DesignConditionError, match=r"does not stabilise.*not detectable"):
        dlqr(A, B, np.zeros((2, 2)), np.eye(1))  # the double integrator's modes unpenalised: K = 0
    K, _P = dlqr(A, B, np.diag([10.0, 1.0]) * 1e50, np.eye(1))  # far apart but accurate: accepted
    np.testing.assert_allclose(K, dlqr(A, B, np.diag([10.0, 1.0]) * 1e12, np.eye(1))[0], rtol=1e-6)


_ODD = {"text": "abc", "None": None, "nan": np.nan, "inf": np.inf, "negative": -5, "zero": 0, "fraction": 2.5,
        "bool": True, "complex": 1 + 1j, "list": [1, 2], "dict": {}, "array": np.ones(3), "huge": 1e300}
# each option keyword and the odd values it must refuse (the others are valid there: None is "every row" for
# screening_capacity, "no reduction" for max_generators; inf/huge generators are "no reduction" too)
_REFUSE = {
    "screening_capacity": set(_ODD) - {"None"},
    "recovery_penalty": set(_ODD) - {"fraction"},
    "terminal_lambda": set(_ODD),
    "on_failure": set(_ODD),
    "solver": set(_ODD),
    "terminal_set": set(_ODD),
    "constraint_names": set(_ODD) - {"None"},
    "max_generators": set(_ODD) - {"None"},
}


@pytest.mark.parametrize("kind", ["tube", "nominal"])
def test_option_keywords_refuse_what_they_cannot_take(kind) -> None:
    """Found by a fuzz of the constructors' keywords (/work/notes/fuzz_kwargs.py): 53 untyped errors before
    (``int("abc")``'s ValueError, ``float(None)``'s TypeError, an array's ambiguous truth value in ``on_failure
    not in (…)``, ``range()`` on a float ``max_generators``), and ``screening_capacity`` 0, −5 or 2.5, a bool
    ``recovery_penalty`` and a text ``constraint_names`` were accepted (clamped, truncated or read letter by
    letter)."""
    A, B = np.array([[1.0, 0.1], [0.0, 1.0]]), np.array([[0.005], [0.1]])
    base = dict(state_constraints=HPolytope.box([-2.0, -1.5], [2.0, 1.5]), input_lower=[-2.0], input_upper=[2.0])
    if kind == "tube":
        base["W"] = Zonotope.box([0.002, 0.01])
    cls = TubeMPC if kind == "tube" else NominalMPC
    for key, refused in _REFUSE.items():
        if key == "max_generators" and kind == "nominal":
            continue
        for name in refused:
            extra = {"on_failure": "recover"} if key == "recovery_penalty" else {}
            with pytest.raises(ConfigurationError, match=key.replace("_", "[_ ]") if key != "solver" else "solver"):
                cls(A, B, np.eye(2), np.eye(1), 5, **(base | extra | {key: _ODD[name]}))
    with pytest.raises(ConfigurationError, match="2 names for 4"):
        cls(A, B, np.eye(2), np.eye(1), 5, **base, constraint_names=["a", "b"])
    names = ["p ≤ 2", "v ≤ 1.5", "p ≥ −2", "v ≥ −1.5"]
    ok = cls(A, B, np.eye(2), np.eye(1), 5, **base, constraint_names=names, screening_capacity=np.int64(3),
             recovery_penalty=np.float32(100.0), terminal_lambda=np.float64(0.9))
    assert ok.qp._cap == 3 and ok.recovery_penalty == 100.0


@pytest.mark.parametrize("kw", [dict(F=[[1j, 0.0]]), dict(F=[[True, False]]), dict(h=["1"]), dict(names="ab"),
                                dict(names=(1,)), dict(tighten="yes"), dict(G=np.ones((1, 1, 1)))])
def test_stage_constraints_refuse_what_they_cannot_take(kw) -> None:
    from rampc.mpc.core import StageConstraints

    args = dict(F=[[1.0, 0.0]], G=[[0.0]], h=[1.0]) | kw
    with pytest.raises(ConfigurationError, match="StageConstraints"):
        StageConstraints(**args)


@pytest.mark.parametrize("build", [lambda: Zonotope.box([0.1 + 1j]), lambda: Zonotope.box(["a"]),
                                   lambda: HPolytope.box(["a"], [1.0]), lambda: HPolytope.box([0j], [1.0]),
                                   lambda: HPolytope.box(None, None), lambda: Zonotope(np.zeros(2), np.eye(2) > 0),
                                   lambda: Cylinder("ab", 1.0, 0.1),
                                   lambda: Cylinder((0j, 0.0), 1.0, 0.1),
                                   lambda: Cylinder(None, 1.0, 0.1),
                                   lambda: Cylinder((0.0, 0.0), True, 0.1)])
def test_sets_and_obstacles_refuse_what_is_not_real_numbers(build) -> None:
    with pytest.raises(ConfigurationError):
        build()


def test_ancillary_fallback_is_finite_and_clipped() -> None:
    A, B = np.array([[1.0, 0.1], [0.0, 1.0]]), np.array([[0.005], [0.1]])
    mpc = NominalMPC(A, B, np.eye(2), np.eye(1), 5, state_constraints=HPolytope.box([-1, -1], [1, 1]),
                     input_lower=[-3.5], input_upper=[3.5], on_failure="ancillary")
    sol = mpc.solve(np.array([5.0, 0.0]), np.zeros((6, 2)))
    assert sol.fallback == "ancillary" and np.isfinite(sol.u).all() and abs(sol.u[0]) <= 3.5


# ---------------------------------------------------------------- defect 5: the ℓ1 controller's domain
@pytest.mark.parametrize("x, r", [([1.3e154, 0.0], 0.0), ([0.0, 2e154], 0.0), ([0.1, 0.0], 1e308),
                                  ([np.nan, 0.0], 0.0), ([0.0, np.inf], 0.0), ([0.0, 0.0], -np.inf),
                                  ([2e12, 0.0], 0.0)])
def test_l1_refuses_overflowing_sample_with_state_unchanged(x, r) -> None:
    a, b = (CTRLS_FACTORY() for _ in range(2))
    for c in (a, b):
        c.reset(np.array([0.1, 0.0]))
        c.step(np.array([0.1, 0.0]), 0.2)
        c.step(np.array([0.11, 0.1]), 0.2)
    with pytest.raises(NonFiniteInputError):
        a.step(np.array(x), r)
    for _ in range(5):
        assert a.step(np.array([0.12, 0.05]), 0.2) == b.step(np.array([0.12, 0.05]), 0.2)
    np.testing.assert_array_equal(a.rho_hat, b.rho_hat)
    np.testing.assert_array_equal(a.x_hat, b.x_hat)


_X = np.array([0.1, 0.0])


@pytest.mark.parametrize("x, r", [(_X + 1e-3j, 0.2), (_X.astype(np.longdouble), 0.2), (_X.astype(str), 0.2),
                                  (_X > 0, 0.2), ("abc", 0.2), (None, 0.2), ({"x": 0.1}, 0.2), (b"\0" * 16, 0.2),
                                  ((v for v in _X), 0.2), (np.ma.masked_array(_X, mask=[True, False]), 0.2),
                                  (_X, "0.2"), (_X, True), (_X, 0.2 + 0j), (_X, None), (_X, [0.2])])
def test_l1_refuses_what_is_not_real_numbers_with_state_unchanged(x, r) -> None:
    """A complex, long-double, text, boolean or masked state, or a reference that is not a real number: a
    ConfigurationError (before: numba's TypingError for the arrays of 2 entries, the imaginary part dropped or
    strings read as numbers for the others), and the controller goes on as an untouched twin."""
    a, b = (CTRLS_FACTORY() for _ in range(2))
    for c in (a, b):
        c.reset(np.array([0.1, 0.0]))
        c.step(np.array([0.11, 0.1]), 0.2)
    if isinstance(x, np.ndarray) and x.dtype == np.longdouble:  # real numbers: converted (float64's range)
        assert a.step(x, r) == b.step(np.array(x, dtype=float), r)
    else:
        with pytest.raises(ConfigurationError):
            a.step(x, r)
    for _ in range(3):
        assert a.step(np.array([0.12, 0.05]), 0.2) == b.step(np.array([0.12, 0.05]), 0.2)
    np.testing.assert_array_equal(a.rho_hat, b.rho_hat)


def _twin_controllers():
    """Two rampc controllers with the same history (reset at the circle's start, one step): ``(a, b, x, traj)``."""
    from rampc.experiments.scenario import make_controller, make_plant
    from rampc.trajectories.library import make_trajectory

    traj = make_trajectory("circle", duration_s=5.0)
    a, b = (make_controller("rampc", CFG, Zonotope.box([0.003, 0.04] * 3)) for _ in range(2))
    x = make_plant(CFG).reset(traj.sample(np.array([0.0]))[0][0], np.random.default_rng(0))
    for c in (a, b):
        c.reset(x)
        c.step(0.0, x, traj)
    return a, b, x, traj


@pytest.mark.parametrize("t", [None, "0.02", True, 0.02 + 0j, [0.02], np.array([0.02])])
def test_composed_step_refuses_a_time_that_is_not_a_real_number(t) -> None:
    """ComposedController.step's time: a typed error (before: float()'s TypeError, or "0.02" and True read as
    numbers), and the next steps equal an untouched twin's; a numpy scalar or 0-d array is a real number."""
    a, b, x, traj = _twin_controllers()
    with pytest.raises(ConfigurationError, match="step time t"):
        a.step(t, x, traj)
    for k in (1, 2, 3):
        np.testing.assert_array_equal(a.step(k * CFG.dt, x, traj).u, b.step(k * CFG.dt, x, traj).u)
    assert a.step(np.float64(4 * CFG.dt), x, traj).u.shape == (3,)
    assert a.step(np.array(5 * CFG.dt), x, traj).u.shape == (3,)


@pytest.mark.parametrize("bad", ["raise", "nan", "short", "complex", "text"])
def test_a_faulty_halfplane_generator_changes_nothing(bad) -> None:
    """A host's half-plane generator that raises keeps its own exception (not swallowed, not re-typed: the bug is
    the host's), and one that returns NaN, the wrong number of stages, complex or text data gives a
    ConfigurationError or NonFiniteInputError; either way the controller's next steps equal an untouched twin's."""
    a, b, x, traj = _twin_controllers()
    n_rows, nx = a.horizon + 1, a.mpc.nx
    faulty = {"raise": None, "nan": (np.full((n_rows, nx), np.nan), np.zeros(n_rows)),
              "short": (np.zeros((3, nx)), np.zeros(3)), "complex": (np.zeros((n_rows, nx)) + 1j, np.zeros(n_rows)),
              "text": ("a", "b")}
    on = {"faulty": True}

    def generator(window, t):
        if not on["faulty"]:
            return None
        if bad == "raise":
            raise KeyError("the host's bug")
        return faulty[bad]

    a.add_halfplane_generator(generator)
    with pytest.raises(KeyError if bad == "raise" else (ConfigurationError, NonFiniteInputError)):
        a.step(CFG.dt, x, traj)
    on["faulty"] = False
    for k in (1, 2, 3):
        np.testing.assert_array_equal(a.step(k * CFG.dt, x, traj).u, b.step(k * CFG.dt, x, traj).u)


def CTRLS_FACTORY():
    from rampc.experiments.axes import axis_controller

    return axis_controller("x", CFG.dt, CFG.l1)


# ---------------------------------------------------------------- the fault matrix
def _faults(N: int, nx: int):
    ref = circle_window(0, N)
    a, b = obstacle_halfplanes(ref, radius=0.9)
    x = ref[0]
    bad_x = lambda v: np.where(np.arange(nx) == 1, v, x)  # noqa: E731
    return {
        "nan state": dict(x=bad_x(np.nan)),
        "inf state": dict(x=bad_x(np.inf)),
        "huge state": dict(x=bad_x(1e300)),
        "wrong shape state": dict(x=x[:3]),
        "wrong type state": dict(x="abc"),
        # numpy would convert these: the imaginary part dropped, booleans as 0/1, digits read as numbers
        "complex state": dict(x=x + 1e-3j),
        "boolean state": dict(x=x > 0),
        "text state": dict(x=x.astype(str)),
        "masked state": dict(x=np.ma.masked_array(x, mask=np.arange(nx) == 1)),
        "None state": dict(x=None),
        "complex reference": dict(x_ref=ref.astype(complex)),
        "None half-planes": dict(halfplanes=(None, None)),
        "one-array half-planes": dict(halfplanes=(a,)),
        "boolean half-plane normal": dict(halfplanes=(a > 0, b)),
        "nan reference": dict(x_ref=np.where(np.arange(nx) == 2, np.nan, ref)),
        "huge reference": dict(x_ref=ref * 1e15),
        "wrong shape reference": dict(x_ref=ref[:-1]),
        "nan half-plane normal": dict(halfplanes=(np.where(a == a[0, 0], np.nan, a), b)),
        "nan half-plane offset": dict(halfplanes=(a, np.where(np.arange(N + 1) == 2, np.nan, b))),
        "-inf half-plane": dict(halfplanes=(a, np.where(np.arange(N + 1) == 2, -np.inf, b))),
        "huge half-plane": dict(halfplanes=(a, b * 1e15)),
        "wrong shape half-plane": dict(halfplanes=(a[:, :3], b)),
        "infeasible state": dict(x=np.where(np.arange(nx) == 0, 10.0, x)),
    }


@pytest.mark.parametrize("policy", ["raise", "hold", "ancillary"])
@pytest.mark.parametrize("kind", ["tube", "nominal"])
def test_fault_matrix_typed_error_or_recorded_fallback_then_exact(kind, policy) -> None:
    probe = quad_mpc(kind)
    for name, fault in _faults(probe.N, probe.nx).items():
        mpc, twin = quad_mpc(kind, on_failure=policy), quad_mpc(kind, on_failure=policy)
        for m in (mpc, twin):  # the same history: a warm start in both
            r0 = circle_window(0, m.N)
            m.solve(r0[0], r0)
        ref = circle_window(1, mpc.N)
        args = dict(x=ref[0], x_ref=ref, halfplanes=None) | fault
        failed_solve = False
        try:
            sol = mpc.solve(args["x"], args["x_ref"], halfplanes=args["halfplanes"])
            assert sol.fallback is not None, f"{name}: accepted silently"
            assert sol.fallbacks_total == 1 and np.isfinite(sol.u).all()
            failed_solve = True
        except (NonFiniteInputError, ConfigurationError):
            pass  # refused before anything changed
        except (MPCInfeasibleError, MPCSolveError):
            assert policy == "raise", name
            failed_solve = True
        except Exception as e:  # pragma: no cover - the point of the test
            pytest.fail(f"{name}: untyped {type(e).__name__}: {e}")
        # afterwards: a refused input changed nothing (equal to the twin); a failed solve dropped the warm
        # start (equal to a cold solve of a fresh object)
        ref2 = circle_window(2, mpc.N)
        hp = obstacle_halfplanes(ref2, radius=0.9)
        after = mpc.solve(ref2[0], ref2, halfplanes=hp)
        expect = (quad_mpc(kind).solve(ref2[0], ref2, halfplanes=hp, warm_start=False) if failed_solve
                  else twin.solve(ref2[0], ref2, halfplanes=hp))
        _same(after, expect)


@pytest.mark.parametrize("policy", ["raise", "hold", "ancillary"])
@pytest.mark.parametrize("kind", ["tube", "nominal"])
def test_fault_matrix_iteration_limit_then_exact(kind, policy) -> None:
    """The iteration limit, the fault the host cannot pass in: DAQP stopped after 2 iterations (the active-set
    updates off) is a typed error or a recorded fallback with status ITERATION_LIMIT, never a plan; with the
    limit restored the object answers as a fresh object's cold solve, bit for bit."""
    N = quad_mpc(kind).N
    # at the edge of the arena: DAQP needs 18 (tube, with half-planes) or 13 (nominal) iterations from a cold start
    ref = circle_window(0, N, radius=1.5, speed=2.5) if kind == "tube" else circle_window(0, N, radius=2.0, speed=3.0)
    hp = obstacle_halfplanes(ref, radius=0.9) if kind == "tube" else None
    x = ref[0]
    mpc = quad_mpc(kind, on_failure=policy)
    mpc.backend.set_active_set_updates(0)
    easy = circle_window(0, N)
    mpc.solve(easy[0], easy)  # a plan to hold
    mpc.backend.set_iteration_limit(2)
    try:
        sol = mpc.solve(x, ref, halfplanes=hp, warm_start=False)
        assert policy != "raise" and sol.fallback == policy and sol.status is SolveStatus.ITERATION_LIMIT
        assert sol.fallbacks_total == 1 and np.isfinite(sol.u).all()
    except MPCSolveError as e:
        assert policy == "raise" and e.status is SolveStatus.ITERATION_LIMIT
    mpc.backend.set_iteration_limit(2000)
    after = mpc.solve(x, ref, halfplanes=hp)
    fresh = quad_mpc(kind, on_failure=policy)
    fresh.backend.set_active_set_updates(0)
    expect = fresh.solve(x, ref, halfplanes=hp, warm_start=False)
    assert after.ok and after.iterations > 2
    _same(after, expect)


@pytest.mark.parametrize("bad", ["abc", 2.5, None, np.nan, True])
def test_backend_settings_refuse_what_is_not_an_integer(bad) -> None:
    backend = quad_mpc("tube").backend
    for setter in (backend.set_iteration_limit, backend.set_active_set_updates):
        with pytest.raises(ConfigurationError, match="integer"):
            setter(bad)


def test_every_error_is_a_rampc_error() -> None:
    assert issubclass(NonFiniteInputError, RampcError) and issubclass(MPCInfeasibleError, RampcError)


def _nearly_empty(gap: float, rng: np.random.Generator):
    """A QP whose rows z₀ ≤ b and z₀ ≥ b + gap meet to within ``gap`` (the smallest largest violation is gap/2),
    in a random rotation of R⁴ with H random positive definite, on the DAQP route (no active-set updates)."""
    from rampc.mpc.qp import VerifiedQP

    Q, _ = np.linalg.qr(rng.normal(size=(4, 4)))
    M = rng.normal(size=(4, 4))
    H = M @ M.T + 4 * np.eye(4)
    a = Q[0]
    A = np.vstack([a, -a, Q[1:]])
    b = float(rng.uniform(0.5, 1.5))
    bu = np.array([b, -(b + gap), 5.0, 5.0, 5.0])
    bl = np.full(5, -np.inf)
    f = rng.normal(size=4)
    return VerifiedQP(H, A, 0, active_set_updates=0), f, bl, bu, a, b


@pytest.mark.parametrize("seed", range(5))
def test_a_qp_feasible_only_within_the_tolerance_is_solved_not_failed(seed: int) -> None:
    """DAQP at its own tight tolerance reports these infeasible; the problem is feasible within the verification's
    ε_p(1 + ‖z‖∞): the core asks DAQP again at that accuracy and returns a verified optimum (before: a
    solver_error on a feasible problem)."""
    rng = np.random.default_rng(seed)
    for gap in (2e-11, 8e-11):  # (200 of 200 seeds each in a local sweep; all of them failed before)
        qp, f, bl, bu, a, b = _nearly_empty(gap, rng)
        r = qp.solve(f, bl, bu)
        assert r.status is SolveStatus.OPTIMAL and r.kkt.ok, (gap, r.message)
        assert abs(a @ r.z - (b + gap / 2)) <= 1e-9  # on the sliver between the two rows
        again = qp.solve(f, bl, bu)  # the object reused: a verified answer on the same sliver
        assert again.status is SolveStatus.OPTIMAL and np.allclose(again.z, r.z, atol=1e-9)
    # τ* = 7.5e-11 against a tolerance of 1.6–2e-10: solved on most seeds, and never called infeasible
    qp, f, bl, bu, a, b = _nearly_empty(1.5e-10, rng)
    r = qp.solve(f, bl, bu)
    assert r.status is not SolveStatus.INFEASIBLE and (r.status.ok or "verification" in r.message
                                                       or "feasib" in r.message), r.message


@pytest.mark.parametrize("seed", range(3))
def test_a_qp_infeasible_beyond_the_tolerance_is_never_called_feasible(seed: int) -> None:
    """Rows apart by more than the tolerance but by less than HiGHS's own 1e-7: the phase-1 LP's τ* reads 0, so
    the answer is a failure marked undecided (its point's real violation reported), never an optimum and never
    "feasible"; apart by 1e-3 the phase-1 LP proves infeasibility."""
    rng = np.random.default_rng(seed)
    for gap in (6e-10, 1e-8):  # τ* 3e-10 and 5e-9: beyond ε_p(1 + ‖z‖∞) here
        qp, f, bl, bu, _a, _b = _nearly_empty(gap, rng)
        r = qp.solve(f, bl, bu)
        assert not r.status.ok and r.status is not SolveStatus.OPTIMAL, r.message
        if gap == 1e-8:  # (before: "the problem is feasible (phase-1 LP: every row within 0.00e+00)")
            assert "is feasible" not in r.message and ("undecided" in r.message
                                                       or r.status is SolveStatus.INFEASIBLE), r.message
    qp, f, bl, bu, _a, _b = _nearly_empty(1e-3, rng)
    r = qp.solve(f, bl, bu)
    assert r.status is SolveStatus.INFEASIBLE, r.message


# ---------------------------------------------------------------- any odd value: a rampc error or an answer
def _odd_value(draw, good: np.ndarray):
    """A value a host might pass by mistake in place of ``good``: another dtype, a wrong shape, a non-array, a
    non-finite or huge entry, or ``good`` itself as a list or a strided view (which must be answered)."""
    from hypothesis import strategies as st

    kind = draw(st.sampled_from(["complex", "bool", "text", "None", "dict", "str", "bytes", "nested", "ragged",
                                 "nan", "inf", "huge", "short", "long", "2d", "scalar", "list", "strided",
                                 "float32", "int", "masked", "object"]))
    g = np.asarray(good, dtype=float)
    i = draw(st.integers(0, g.size - 1))
    bad = g.copy()
    if kind in ("nan", "inf", "huge"):
        bad.flat[i] = {"nan": np.nan, "inf": -np.inf, "huge": 1e200}[kind]
        return bad
    return {"complex": g + 1j, "bool": g > 0, "text": g.astype(str), "None": None, "dict": {"x": 1.0}, "str": "x",
            "bytes": b"\0" * 8, "nested": [g.tolist(), g.tolist()], "ragged": [[1.0], [1.0, 2.0]],
            "short": g.ravel()[:-1], "long": np.append(g.ravel(), 0.0), "2d": np.zeros((3, 3)), "scalar": 1.0,
            "list": g.tolist(), "strided": np.repeat(g, 2, axis=-1)[..., ::2], "float32": g.astype(np.float32),
            "int": np.rint(g).astype(int), "masked": np.ma.masked_array(g, mask=g == g.flat[i]),
            "object": g.astype(object)}[kind]


def test_any_odd_input_to_the_step_apis_gives_a_rampc_error_or_an_answer_and_changes_nothing() -> None:
    """Property (hypothesis, 300 examples): whatever a host passes in place of the state, the window, the
    half-planes, the step time or the ℓ1 inputs, the call returns or raises a RampcError — never numpy's,
    numba's or Python's own error — and a call that raised leaves the controller answering as an untouched twin."""
    from hypothesis import HealthCheck, given, settings
    from hypothesis import strategies as st

    from rampc.experiments.scenario import make_controller, make_plant
    from rampc.trajectories.library import make_trajectory

    W = Zonotope.box([0.003, 0.04] * 3)
    traj = make_trajectory("circle", duration_s=30.0)
    x0 = make_plant(CFG).reset(traj.sample(np.array([0.0]))[0][0], np.random.default_rng(0))
    ctrl, twin = make_controller("rampc", CFG, W), make_controller("rampc", CFG, W)
    win = ctrl.window(0.0, traj)
    hp = ctrl.halfplanes(win)

    @settings(max_examples=300, deadline=None, derandomize=True, suppress_health_check=list(HealthCheck))
    @given(st.data())
    def check(data) -> None:
        where = data.draw(st.sampled_from(["step x", "step t", "window", "normals", "offsets", "solve x",
                                           "l1 x", "l1 r"]))
        for c in (ctrl, twin):
            c.reset(x0)
            c.step(0.0, x0, traj)
        a, b = hp if hp is not None else (np.zeros((ctrl.horizon + 1, 6)), np.zeros(ctrl.horizon + 1))
        calls = {
            "step x": lambda v: ctrl.step(CFG.dt, v, traj),
            "step t": lambda v: ctrl.step(v, x0, traj),
            "window": lambda v: ctrl.step_window(x0, v, hp),
            "normals": lambda v: ctrl.step_window(x0, win, (v, b)),
            "offsets": lambda v: ctrl.step_window(x0, win, (a, v)),
            "solve x": lambda v: ctrl.mpc.solve(v, win, halfplanes=hp),
            "l1 x": lambda v: ctrl.l1["x"].step(v, 0.1),
            "l1 r": lambda v: ctrl.l1["x"].step(np.array([0.01, 0.0]), v),
        }
        good = {"step x": x0, "step t": np.array([CFG.dt]), "window": win, "normals": a, "offsets": b,
                "solve x": x0, "l1 x": np.array([0.01, 0.0]), "l1 r": np.array([0.1])}[where]
        v = _odd_value(data.draw, good)
        if where in ("step t", "l1 r") and isinstance(v, np.ndarray) and v.size == 1:
            v = v.reshape(()) if data.draw(st.booleans()) else v
        try:
            calls[where](v)
            return  # answered (an accepted form): nothing to compare, the twin did not take this step
        except RampcError:
            pass
        except Exception as e:  # pragma: no cover - the point of the test
            raise AssertionError(f"{where} = {type(v).__name__} {np.asarray(v, dtype=object).dtype}: untyped "
                                 f"{type(e).__name__}: {e}") from e
        for k in (1, 2):  # refused: the controller goes on exactly as the twin
            np.testing.assert_array_equal(ctrl.step(k * CFG.dt, x0, traj).u, twin.step(k * CFG.dt, x0, traj).u)

    check()


def test_a_controller_reset_after_a_long_run_with_failures_equals_a_fresh_one() -> None:
    """The way a host reuses a controller between flights: 300 closed-loop steps past an obstacle, with two
    measurements far outside the constraints (the MPC fails; the configured policy's fallback is applied and
    counted) and the Γ monitor counting; then reset() — and the next 150 steps (the plant simulated between them,
    the obstacle still configured) equal a freshly built controller's bit for bit: commands, plans, estimates,
    fallback counts and the monitor's checks."""
    from rampc.experiments.scenario import make_controller, make_plant
    from rampc.trajectories.library import make_trajectory

    W = Zonotope.box([0.003, 0.04] * 3)
    traj = make_trajectory("circle", duration_s=10.0)

    def flight(c, steps: int, faults: tuple[int, ...] = ()) -> list:
        plant = make_plant(CFG)
        x = plant.reset(traj.sample(np.array([0.0]))[0][0], np.random.default_rng(7))
        c.reset(x, traj)
        out = []
        for k in range(steps):
            meas = x + np.array([5.0, 0, 5.0, 0, 0, 0]) if k in faults else x
            cmd = c.step(k * CFG.dt, meas, traj)
            out.append(cmd)
            x = plant.step(cmd.u)
        return out

    used = make_controller("rampc", CFG, W)
    used.add_obstacle(Cylinder((0.0, 0.0), 0.5, 0.2))
    first = flight(used, 300, faults=(120, 121))
    assert sum(c.fallback for c in first) >= 2 and first[-1].mpc.fallbacks_total >= 2
    fresh = make_controller("rampc", CFG, W)
    fresh.add_obstacle(Cylinder((0.0, 0.0), 0.5, 0.2))
    again, ref = flight(used, 150), flight(fresh, 150)
    for k, (a, b) in enumerate(zip(again, ref, strict=True)):
        np.testing.assert_array_equal(a.u, b.u, err_msg=f"step {k}")
        np.testing.assert_array_equal(a.r, b.r, err_msg=f"step {k}")
        np.testing.assert_array_equal(a.estimates, b.estimates, err_msg=f"step {k}")
        np.testing.assert_array_equal(a.mpc.u_plan, b.mpc.u_plan, err_msg=f"step {k}")
        assert a.mpc.fallbacks_total == b.mpc.fallbacks_total and a.fallback == b.fallback
        assert (a.gamma is None) == (b.gamma is None)
        if a.gamma is not None:
            np.testing.assert_array_equal(a.gamma.residual, b.gamma.residual, err_msg=f"step {k}")


@pytest.mark.parametrize("cls", [NominalMPC, TubeMPC])
def test_cost_weights_must_be_symmetric_and_semidefinite(cls) -> None:
    """An indefinite terminal weight P (or offset weight T) was accepted, and the plan then rewarded x_N along
    P's negative direction; an asymmetric Q or P reached scipy's Riccati solver ("Matrix q should be
    symmetric/hermitian", as a DesignConditionError). Each is now a ConfigurationError that names the weight and
    the number; a symmetric positive (semi)definite weight is accepted as before."""
    A, B = np.array([[1.0, 0.1], [0.0, 1.0]]), np.array([[0.005], [0.1]])
    kw = dict(state_constraints=HPolytope.box([-1, -1], [1, 1]), input_lower=[-2], input_upper=[2])
    if cls is TubeMPC:
        kw["W"] = Zonotope.box([0.01, 0.05])
    bad = [({"Q": np.array([[1.0, 2.0], [0.0, 1.0]])}, r"Q must be symmetric; \|Q − Qᵀ\| reaches 2"),
           ({"Q": -np.eye(2)}, "Q must be positive semidefinite; its smallest eigenvalue is -1"),
           ({"R": np.zeros((1, 1))}, "R must be positive definite; its smallest eigenvalue is 0"),
           ({"P": np.diag([1.0, -1.0])}, "P must be positive semidefinite; its smallest eigenvalue is -1"),
           ({"P": np.array([[1.0, 0.5], [0.0, 1.0]])}, "P must be symmetric"),
           ({"offset_weight": -np.eye(2)}, "offset_weight must be positive semidefinite"),
           # at the boundary: −1e-6 of the largest entry is indefinite, not rounding (the tolerance is 1e-12)
           ({"P": np.diag([1.0, -1e-6])}, "P must be positive semidefinite; its smallest eigenvalue is -1e-06")]
    for over, msg in bad:
        args = {"Q": np.eye(2), "R": np.eye(1), **over}
        Q, R = args.pop("Q"), args.pop("R")
        with pytest.raises(ConfigurationError, match=msg):
            cls(A, B, Q, R, 10, **kw, **args)
    ok = cls(A, B, np.diag([1.0, 0.0]), np.eye(1), 10, P=np.diag([2.0, 1.0]), offset_weight=np.eye(2), **kw)
    assert ok.solve(np.array([0.5, 0.0]), np.zeros((11, 2))).ok
    # rounding below the tolerance: a semidefinite weight whose zero eigenvalue came out as −1e-15
    cls(A, B, np.diag([1.0, -1e-15]), np.eye(1), 10, P=np.diag([2.0, -1e-15]), **kw)
