"""Differential test of the MPC's QP core against an independent solver (cvxpy + Clarabel, high accuracy).

Each hypothesis example builds one random tube or nominal MPC (stable and open-loop-unstable models, short
horizons, random W, boxes, one-sided bounds, small screening capacities that force the full-row path) and
reuses that one object over a sequence of problems that mixes feasible and infeasible ones, half-planes
(random, near-parallel to the box rows, ``+inf``, ``−inf``, strongly infeasible), cold and warm solves and
``reset()`` — the way a closed loop uses it. Every status and every optimal u, x_0, plan and cost is
compared with cvxpy's non-condensed formulation (``tests/cvxpy_reference.py``).

Default suite: 25 objects × 400 problems = 10⁴ QPs compared; ``-m slow``: 10⁵. A problem on which the reference
is undecided (Clarabel inaccurate or failed) is not counted, and the sequence draws one more in its place.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from cvxpy_reference import CvxpyMPC
from rampc import NominalMPC, TubeMPC
from rampc.errors import (
    ConfigurationError,
    DesignConditionError,
    MPCInfeasibleError,
    MPCSolveError,
    SetComputationError,
)
from rampc.sets import HPolytope, Zonotope

TOL = 1e-6
MAX_MODEL_DRAWS = 20


def _random_model(rng: np.random.Generator, nx: int, nu: int, unstable: bool):
    while True:
        A = rng.normal(size=(nx, nx))
        rho = max(abs(np.linalg.eigvals(A)))
        target = rng.uniform(1.05, 1.2) if unstable else rng.uniform(0.5, 0.98)
        A = A * target / rho
        B = rng.normal(size=(nx, nu))
        ctrb = np.hstack([np.linalg.matrix_power(A, i) @ B for i in range(nx)])
        if np.linalg.matrix_rank(ctrb, tol=1e-6) == nx:
            return A, B


def _build(rng: np.random.Generator, kind: str, nx: int, nu: int, N: int, unstable: bool, capacity,
           terminal: str = "none", cost_scale: float = 1.0):
    A, B = _random_model(rng, nx, nu, unstable)
    Q = cost_scale * np.diag(rng.uniform(0.5, 10.0, nx))
    R = cost_scale * np.diag(rng.uniform(0.1, 2.0, nu))
    hi = rng.uniform(2.0, 5.0, nx)
    lo = -rng.uniform(2.0, 5.0, nx)
    if rng.random() < 0.3:
        hi[int(rng.integers(nx))] = np.inf  # a one-sided state bound
    ulo, uhi = -rng.uniform(1.0, 4.0, nu), rng.uniform(1.0, 4.0, nu)
    if rng.random() < 0.2:
        ulo[0] = -np.inf
    kw = dict(state_constraints=HPolytope.box(lo, hi), input_lower=ulo, input_upper=uhi, on_failure="raise",
              screening_capacity=capacity)
    if kind == "tube":
        W = Zonotope.box(rng.uniform(0.005, 0.04, nx))
        if terminal == "tracking":
            try:
                return TubeMPC(A, B, Q, R, N, W=W, mrpi_epsilon=1e-3, terminal_set="tracking", **kw)
            except (ConfigurationError, SetComputationError):
                pass  # unbounded X or U (one-sided bounds), or no set: the paper's formulation instead
        return TubeMPC(A, B, Q, R, N, W=W, mrpi_epsilon=1e-3, terminal_set="none", **kw)
    return NominalMPC(A, B, Q, R, N, **kw)


def _halfplanes(rng: np.random.Generator, mpc, ref: np.ndarray):
    N1, nx = mpc.N + 1, mpc.nx
    mode = rng.choice(["random", "parallel", "mixed"])
    a = rng.normal(size=(N1, nx))
    if mode == "parallel":  # nearly parallel to the first box row: near-degenerate active sets
        a = np.zeros((N1, nx))
        a[:, 0] = 1.0
        a[:, 1] = rng.normal(0, 1e-7, N1)
    a /= np.linalg.norm(a, axis=1, keepdims=True)
    b = np.einsum("ij,ij->i", a, ref) + rng.uniform(-0.2, 2.0, N1)
    if mode == "mixed":
        zero = rng.random(N1) < 0.3
        a[zero] = 0.0
        b[rng.random(N1) < 0.2] = np.inf
    u = rng.random()
    if u < 0.03:
        b[int(rng.integers(N1))] = -np.inf
        a[a.sum(axis=1) == 0] = 1.0 / np.sqrt(nx)
    elif u < 0.08:  # a stage far outside X: clearly infeasible
        i = int(rng.integers(N1))
        a[i] = 0.0
        a[i, 0] = 1.0
        b[i] = -100.0
    return a, b


def _ours(mpc, x, ref, hp, warm: bool):
    try:
        return "optimal", mpc.solve(x, ref, halfplanes=hp, warm_start=warm)
    except MPCInfeasibleError:
        return "infeasible", None
    except MPCSolveError as e:
        return f"error: {e}", None


def _reference(cvx: CvxpyMPC, mpc, x, ref, hp):
    a, b = hp if hp is not None else (np.zeros((mpc.N + 1, mpc.nx)), np.full(mpc.N + 1, np.inf))
    a = a.copy()
    b = b.copy()
    live = (a != 0).any(axis=1)
    if not mpc.tube:
        live[0] = False  # stage 0 of the nominal MPC is the measured state: not a constraint
    if np.any(live & (b == -np.inf)):
        return "infeasible", None
    a[~np.isfinite(b)] = 0.0
    b[~np.isfinite(b)] = 0.0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            out = cvx.solve(x, ref, halfplanes=(a, b))
        except Exception as e:  # cvxpy's SolverError: an undecided reference, not a verdict
            return f"undecided: {type(e).__name__}", None
    return out[0], out


def _violation_in_reference(cvx: CvxpyMPC, sol) -> float:
    """Largest violation of cvxpy's (non-condensed, independent) constraints by our plan."""
    cvx.X.value = sol.x_plan
    cvx.U.value = sol.u_plan
    if cvx.theta is not None:  # the terminal formulation's artificial steady state
        cvx.theta.value = np.atleast_1d(sol.theta)
    for v in cvx.prob.variables():
        if v is cvx.X or v is cvx.U or v is cvx.theta:
            continue
        # the error variables, defined by equalities: of the states, the inputs, or the steady state's offset
        if v.shape == cvx.X.shape:
            v.value = sol.x_plan - cvx.Xr.value
        elif v.shape == cvx.U.shape:
            v.value = sol.u_plan - cvx.Ur.value
        else:
            v.value = cvx.mpc.terminal.M_x @ np.atleast_1d(sol.theta) - cvx.Xr.value[-1]
    return max(float(np.max(c.violation())) for c in cvx.prob.constraints)


def _check_sequence(seed: int, kind: str, nx: int, nu: int, N: int, unstable: bool, capacity, n_problems: int,
                    terminal: str = "none"):
    rng = np.random.default_rng(seed)
    if kind == "tube":
        nx = 2
    for _ in range(MAX_MODEL_DRAWS):
        try:
            mpc = _build(rng, kind, nx, nu, N, unstable, capacity, terminal)
            break
        except (SetComputationError, DesignConditionError):
            continue  # no tube (or no LQR) for this random model: draw another one
    else:
        raise AssertionError(f"seed {seed} {kind}: no model of {MAX_MODEL_DRAWS} draws had a tube")
    cvx = CvxpyMPC(mpc, solver="CLARABEL")
    mismatches: list[str] = []
    counts = {"optimal": 0, "infeasible": 0, "undecided": 0}
    phase = rng.uniform(0, 2 * np.pi)
    j = -1
    while counts["optimal"] + counts["infeasible"] < n_problems:  # n_problems compared; undecided ones don't count
        j += 1
        assert j < 2 * n_problems, f"seed {seed} {kind}: the reference was undecided on {counts['undecided']} problems"
        if rng.random() < 0.05:
            mpc.reset()
        t = 0.1 * (j + np.arange(mpc.N + 1)) + phase
        amp = rng.uniform(0.3, 4.0)  # beyond ≈ 3 the targets are outside X: unreachable
        ref = np.stack([amp * np.sin(t + i) for i in range(mpc.nx)], axis=1)
        x = ref[0] + rng.normal(0, 0.2, mpc.nx)
        if rng.random() < 0.03:
            x = x + rng.choice([-1, 1]) * 20.0  # far outside X
        hp = _halfplanes(rng, mpc, ref) if rng.random() < 0.6 else None
        warm = bool(rng.random() < 0.85)
        s_ours, sol = _ours(mpc, x, ref, hp, warm)
        s_ref, out = _reference(cvx, mpc, x, ref, hp)
        if s_ref not in ("optimal", "infeasible"):
            counts["undecided"] += 1  # Clarabel inaccurate or failed: not counted either way
            continue
        counts[s_ref] += 1
        if s_ours != s_ref:
            mismatches.append(f"problem {j}: ours {s_ours}, cvxpy {s_ref}")
            continue
        if s_ref == "optimal":
            if not (np.all(sol.u >= mpc.input_lower) and np.all(sol.u <= mpc.input_upper)):  # exactly, not ± tol
                mismatches.append(f"problem {j}: applied input {sol.u} outside U (path {sol.path})")
            _, u_r, x0_r, U_r, cost_r = out
            scale = 1.0 + float(np.max(np.abs(U_r)))
            diffs = []
            for name, mine, theirs in (("u", sol.u, u_r), ("x0", sol.x0, x0_r), ("u_plan", sol.u_plan, U_r)):
                d = float(np.max(np.abs(np.asarray(mine) - theirs)))
                if d > TOL * scale:
                    diffs.append(f"problem {j}: |Δ{name}| = {d:.3g} (path {sol.path})")
            if abs(sol.cost - cost_r) > TOL * (1.0 + abs(cost_r)):
                diffs.append(f"problem {j}: cost {sol.cost:.12g} vs {cost_r:.12g} (path {sol.path})")
            if diffs:
                # A flat optimum (cond(H) ~ 1e5) lets an interior-point answer sit 1e-5 away in z. Ours is not
                # wrong if it is feasible in cvxpy's own formulation and no costlier than Clarabel's optimum.
                viol = _violation_in_reference(cvx, sol)
                if viol <= 1e-7 and sol.cost <= cost_r + 1e-9 * (1.0 + abs(cost_r)):
                    counts["reference_less_accurate"] = counts.get("reference_less_accurate", 0) + 1
                else:
                    mismatches += [m + f" (ours violates cvxpy's constraints by {viol:.2e})" for m in diffs]
    assert not mismatches, f"seed {seed} {kind}: {len(mismatches)} mismatches: {mismatches[:10]} (counts {counts})"
    return counts


_structure = dict(
    seed=st.integers(0, 2**31 - 1),
    kind=st.sampled_from(["tube", "tube", "nominal"]),
    nx=st.sampled_from([2, 2, 3]),  # 3 states: nominal MPC only (a 3-D Z has thousands of facets)
    nu=st.sampled_from([1, 1, 2]),
    N=st.integers(2, 12),
    unstable=st.booleans(),
    capacity=st.sampled_from([1, 3, 8, -1, None]),
    terminal=st.sampled_from(["tracking", "none"]),
)


@settings(max_examples=25, deadline=None, derandomize=True, suppress_health_check=list(HealthCheck))
@given(**_structure)
def test_qp_core_matches_cvxpy_on_reused_objects(seed, kind, nx, nu, N, unstable, capacity, terminal) -> None:
    _check_sequence(seed, kind, nx, nu, N, unstable, capacity, n_problems=400, terminal=terminal)


@pytest.mark.slow
@settings(max_examples=250, deadline=None, derandomize=True, suppress_health_check=list(HealthCheck))
@given(**_structure)
def test_qp_core_matches_cvxpy_on_reused_objects_slow(seed, kind, nx, nu, N, unstable, capacity, terminal) -> None:
    _check_sequence(seed, kind, nx, nu, N, unstable, capacity, n_problems=400, terminal=terminal)


@pytest.mark.parametrize("N", [9, 10])
def test_the_two_examples_the_slow_run_found_now_match(N: int) -> None:
    """The slow run's falsifying examples (seed 699, tube, nx = nu = 2, capacity 1, terminal set; failing at
    77c4247). N = 9, problem 68: DAQP failed on all rows and the phase-1 LP's dual simplex without presolve
    failed too ("HiGHS Status 0: Not Set"), so ours said solver error where cvxpy says infeasible; HiGHS' default
    now decides it. N = 10: this file's `_violation_in_reference` gave a (10, 2) value to the terminal
    formulation's θ."""
    _check_sequence(699, "tube", 2, 2, N, False, 1, n_problems=400, terminal="tracking")


@pytest.mark.parametrize(("seed", "kind", "nu", "N", "unstable", "capacity", "terminal"), [
    (92561587, "nominal", 2, 8, True, 1, "none"),
    (1018936730, "tube", 1, 9, True, 3, "tracking"),
])
@pytest.mark.parametrize("cost_scale", [1e-12, 1e-9, 1e12, 1e20])
def test_a_scaled_cost_gives_the_same_plans(seed, kind, nu, N, unstable, capacity, terminal, cost_scale) -> None:
    """Q and R times c > 0 pose the same QPs: every status and input must be those of the unscaled object, both
    reused over one sequence (warm starts, half-planes, resets). At 1e-12 the tube's LQR failed its Riccati
    check before dlqr rescaled the weights; at 1e12 DAQP, whose tolerances are absolute, called solvable QPs
    infeasible before its unknown was scaled (``VerifiedQP._ldp_shift``). Before the dual check's move
    (``KKTReport.dual_move``) every multiplier was below the relative check's floor of 1e-8, wrong-sign sets
    verified, and these two sequences (drawn by a units fuzz) gave 10 and 26 inputs off by up to 0.3 and 0.72
    (bounds of 1 to 4) in 150 problems at 1e-9."""
    def build(scale):
        rng = np.random.default_rng(seed)
        for draw in range(MAX_MODEL_DRAWS):
            try:
                return _build(rng, kind, 2, nu, N, unstable, capacity, terminal, cost_scale=scale), rng, draw
            except (SetComputationError, DesignConditionError):
                continue
        raise AssertionError("no model")

    (ref_mpc, rng, draw), (mpc, _, draw_scaled) = build(1.0), build(cost_scale)
    assert draw == draw_scaled  # the same model, its cost scaled, in the same formulation (no fallback in _build)
    assert mpc.nz == ref_mpc.nz and (mpc.terminal is None) == (ref_mpc.terminal is None)
    assert ref_mpc.qp._ldp_shift == 0  # ordinary weights: DAQP sees the same floats as before its scaling existed
    compared = 0
    for j in range(150):
        if rng.random() < 0.05:
            ref_mpc.reset()
            mpc.reset()
        t = 0.1 * (j + np.arange(N + 1))
        ref = np.stack([rng.uniform(0.3, 4.0) * np.sin(t + i) for i in range(2)], axis=1)
        x = ref[0] + rng.normal(0, 0.2, 2)
        hp = _halfplanes(rng, ref_mpc, ref) if rng.random() < 0.6 else None
        warm = bool(rng.random() < 0.85)
        (s1, a), (s2, b) = _ours(ref_mpc, x, ref, hp, warm), _ours(mpc, x, ref, hp, warm)
        assert s1 == s2, f"problem {j}: {s1} unscaled, {s2} scaled by {cost_scale:g}"
        if s1 == "optimal":
            compared += 1
            np.testing.assert_allclose(b.u, a.u, rtol=0, atol=1e-6 * (1 + np.abs(a.u).max()),
                                       err_msg=f"problem {j} (paths {a.path}, {b.path})")
            np.testing.assert_allclose(b.x0, a.x0, rtol=0, atol=1e-6 * (1 + np.abs(a.x0).max()),
                                       err_msg=f"problem {j} (paths {a.path}, {b.path})")
    assert compared >= 50
