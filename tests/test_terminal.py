"""Terminal ingredients for tracking: the invariant set (certificate, an independent computation) and the
recursive feasibility it buys on open-loop-unstable models, where the paper's formulation goes infeasible."""

from __future__ import annotations

import cvxpy as cp
import numpy as np
import pytest

from rampc import TubeMPC
from rampc.errors import (
    ConfigurationError,
    DesignConditionError,
    MPCInfeasibleError,
    MPCSolveError,
    NonFiniteInputError,
    SetComputationError,
)
from rampc.linear import dlqr
from rampc.sets import HPolytope, Zonotope
from rampc.sets.tracking import tracking_invariant_set

X_BOX = HPolytope.box([-2.0, -2.0], [2.0, 2.0])


def _unstable_model(rng: np.random.Generator):
    while True:
        A = rng.normal(size=(2, 2))
        A *= rng.uniform(1.05, 1.2) / max(abs(np.linalg.eigvals(A)))
        B = rng.normal(size=(2, 1))
        if np.linalg.matrix_rank(np.hstack([B, A @ B])) == 2:
            return A, B


def _small_case(seed: int):
    rng = np.random.default_rng(seed)
    A, B = _unstable_model(rng)
    K = -dlqr(A, B, np.eye(2), np.eye(1))[0]
    return A, B, K


@pytest.mark.parametrize("seed", range(4))
def test_terminal_set_is_certified_and_keeps_every_trajectory_feasible(seed: int) -> None:
    A, B, K = _small_case(seed)
    S = tracking_invariant_set(A, B, K, X_BOX, [-3.0], [3.0], lam=0.95)
    assert S.certified and S.certificate_margin >= -1e-7
    # the points of Ω (sampled on its boundary and inside) stay in X and U forever under u = u_s + K(x − x_s)
    rng = np.random.default_rng(seed)
    G = np.hstack([S.G_x, S.G_theta])
    Phi = np.block([[A + B @ K, B @ (S.M_u - K @ S.M_x)], [np.zeros((S.n_theta, 2)), np.eye(S.n_theta)]])
    found = 0
    for _ in range(400):
        w = rng.uniform(-3, 3, 2 + S.n_theta)
        if not np.all(G @ w <= S.g):
            continue
        found += 1
        for _k in range(300):
            x, th = w[:2], w[2:]
            u = S.M_u @ th + K @ (x - S.M_x @ th)
            assert np.all(np.abs(x) <= 2.0 + 1e-9) and abs(u[0]) <= 3.0 + 1e-9
            w = Phi @ w
            assert np.all(G @ w <= S.g + 1e-9)
    assert found > 20


@pytest.mark.parametrize("seed", range(3))
def test_terminal_set_equals_an_independent_computation(seed: int) -> None:
    """An independent construction (no redundancy removal: every row H Φ^k for k ≤ 150) has the same support
    function, computed with cvxpy, in random directions."""
    A, B, K = _small_case(seed)
    lam = 0.95
    S = tracking_invariant_set(A, B, K, X_BOX, [-3.0], [3.0], lam=lam)
    Mx, Mu = S.M_x, S.M_u
    nt = Mx.shape[1]
    Phi = np.block([[A + B @ K, B @ (Mu - K @ Mx)], [np.zeros((nt, 2)), np.eye(nt)]])
    Cu = np.hstack([K, Mu - K @ Mx])
    H = np.vstack([np.hstack([X_BOX.F, np.zeros((4, nt))]), Cu, -Cu])
    h = np.concatenate([X_BOX.g, [3.0, 3.0]])
    rows, rhs = [], []
    Hk = H
    for _ in range(151):
        rows.append(Hk)
        rhs.append(h)
        Hk = Hk @ Phi
    # steady state in the λ-contracted sets (the box centre is 0 here)
    rows += [np.hstack([np.zeros((4, 2)), X_BOX.F @ Mx]), np.hstack([np.zeros((1, 2)), Mu]),
             np.hstack([np.zeros((1, 2)), -Mu])]
    rhs += [lam * X_BOX.g, [lam * 3.0], [lam * 3.0]]
    R, r = np.vstack(rows), np.concatenate(rhs)
    G = np.hstack([S.G_x, S.G_theta])
    w = cp.Variable(2 + nt)
    rng = np.random.default_rng(10 + seed)
    for _ in range(12):
        d = rng.normal(size=2 + nt)
        a = cp.Problem(cp.Maximize(d @ w), [G @ w <= S.g]).solve(solver="CLARABEL")
        b = cp.Problem(cp.Maximize(d @ w), [R @ w <= r]).solve(solver="CLARABEL")
        assert a == pytest.approx(b, rel=1e-6, abs=1e-7)


def _closed_loop(mpc: TubeMPC, A, B, w_vertex, steps: int, rng: np.random.Generator, mode: str) -> tuple[int, int]:
    x = np.zeros(2)
    infeasible = violations = 0
    target = np.zeros(2)
    for k in range(steps):
        if k % 40 == 0:  # piecewise-constant targets, many of them outside X (unreachable)
            target = rng.uniform(-5.0, 5.0, 2)
        try:
            sol = mpc.solve(x, np.tile(target, (mpc.N + 1, 1)))
        except NonFiniteInputError:  # the state diverged (after infeasible steps): count the rest as failures
            return infeasible + steps - k, violations + steps - k
        infeasible += not sol.ok
        w = w_vertex if mode == "constant" else w_vertex * np.sign(rng.normal(size=2))  # vertices of W
        x = A @ x + B @ sol.u + w
        violations += bool(np.any(np.abs(x) > 2.0 + 1e-9) or abs(sol.u[0]) > 3.0 + 1e-9)
    return infeasible, violations


def _campaign_case(seed: int) -> tuple[np.ndarray, np.ndarray, int, np.ndarray, np.ndarray]:
    """The campaign's case of ``seed``: an open-loop-unstable model (A, B), the horizon N, W's half-widths and
    the vertex of W the disturbance starts from."""
    rng = np.random.default_rng(seed)
    A, B = _unstable_model(rng)
    N = int(rng.integers(4, 15))
    half = rng.uniform(0.005, 0.03, 2)
    return A, B, N, half, half * np.sign(rng.normal(size=2))


def _campaign(loops: int, steps: int) -> dict[str, list[int]]:
    tot = {"tracking": [0, 0], "none": [0, 0]}
    for seed in range(loops):
        A, B, N, half, w_vertex = _campaign_case(seed)
        mode = "constant" if seed % 2 else "vertices"
        for ts in ("tracking", "none"):
            try:
                mpc = TubeMPC(A, B, np.eye(2), np.eye(1), N, W=Zonotope.box(half), terminal_set=ts,
                              state_constraints=X_BOX, input_lower=[-3.0], input_upper=[3.0], on_failure="hold")
            except (SetComputationError, ConfigurationError, DesignConditionError):
                continue  # no tube for this model (both formulations are skipped alike)
            inf, viol = _closed_loop(mpc, A, B, w_vertex, steps, np.random.default_rng(seed + 1000), mode)
            tot[ts][0] += inf
            tot[ts][1] += viol
    return tot


def test_terminal_ingredients_make_unstable_loops_recursively_feasible() -> None:
    """50 loops × 200 steps on open-loop-unstable models (spectral radius 1.05–1.2, N = 4–14, disturbances
    at vertices of W, constant or switching, targets jumping inside and outside X)."""
    tot = _campaign(50, 200)
    assert tot["tracking"] == [0, 0], tot  # 0 infeasible steps, 0 true-state or input violations
    assert tot["none"][0] > 0 and tot["none"][1] > 0, tot  # the paper's formulation does go infeasible


@pytest.mark.slow
def test_terminal_ingredients_unstable_loops_slow() -> None:
    tot = _campaign(500, 200)
    assert tot["tracking"] == [0, 0], tot
    assert tot["none"][0] > 0, tot


def _stacked(blocks):
    """Block-diagonal (A, B, K) and a box X of the 2-state, 1-input blocks ``[(A, B, K), …]``."""
    from scipy.linalg import block_diag

    A = block_diag(*[b[0] for b in blocks])
    B = block_diag(*[b[1] for b in blocks])
    K = block_diag(*[b[2] for b in blocks])
    n = A.shape[0]
    return A, B, K, HPolytope.box([-2.0] * n, [2.0] * n)


def _full_certificate(S, A, B, K, X, lo, hi) -> float:
    """The certificate written out on the whole set: every LP over all of Ω's rows (the tracking module's
    _certify before its LPs were split by components)."""
    from rampc.sets.tracking import _constraint_rows, _lp_max

    nx, nt = A.shape[0], S.n_theta
    G = np.hstack([S.G_x, S.G_theta])
    Phi = np.block([[A + B @ K, B @ (S.M_u - K @ S.M_x)], [np.zeros((nt, nx)), np.eye(nt)]])
    H, h = _constraint_rows(K, S.M_x, S.M_u, X.F, X.g, np.asarray(lo, float), np.asarray(hi, float), nx)
    checks = [*zip(G @ Phi, S.g, strict=True), *zip(H, h, strict=True)]
    margins = [(b - _lp_max(r, G, S.g)) / (1.0 + abs(b)) for r, b in checks]
    return float(min(margins))


@pytest.mark.parametrize("seed", range(3))
def test_twin_blocks_are_computed_once_and_the_certificate_by_components_equals_the_whole(seed: int,
                                                                                            monkeypatch) -> None:
    """Blocks equal bit for bit (the quadrotor's x and y) give one block set, computed once; the set equals the
    one of each block alone; the certificate, whose LPs are split by the components of the assembled rows, equals
    the certificate with every LP over the whole set; a set made too large (one block's rows moved out) is refused
    by both."""
    import dataclasses

    import rampc.sets.tracking as tracking

    a = _small_case(seed)
    b = _small_case(seed + 10)
    A, B, K, X = _stacked([a, a, b, a])
    lo, hi = [-3.0] * 4, [3.0] * 4
    calls = []
    orig = tracking._block_set
    monkeypatch.setattr(tracking, "_block_set", lambda *args, **kw: calls.append(1) or orig(*args, **kw))
    S = tracking_invariant_set(A, B, K, X, lo, hi, lam=0.95)
    assert len(calls) == 2  # a once, b once
    monkeypatch.undo()
    alone = tracking_invariant_set(*a, X_BOX, [-3.0], [3.0], lam=0.95)
    rows = np.flatnonzero(np.any(S.G_x[:, :2] != 0, axis=1) | np.any(S.G_theta[:, :1] != 0, axis=1))
    assert np.array_equal(S.G_x[rows][:, :2], alone.G_x) and np.array_equal(S.g[rows], alone.g)
    assert S.certified
    full = _full_certificate(S, A, B, K, X, lo, hi)
    assert abs(S.certificate_margin - full) <= 1e-9
    # the first block's rows on x moved out by half: the set grows beyond X (and its invariance)
    g_bad = S.g.copy()
    first = np.any(S.G_x[:, :2] != 0, axis=1)
    g_bad[first] += 0.5 * (1.0 + np.abs(g_bad[first]))
    bad = dataclasses.replace(S, g=g_bad)
    m_split = tracking._certify(A, B, K, S.M_x, S.M_u, S.G_x, S.G_theta, g_bad, X.F, X.g, np.asarray(lo),
                                np.asarray(hi))
    m_full = _full_certificate(bad, A, B, K, X, lo, hi)
    assert m_split < -1e-7 and m_full < -1e-7 and abs(m_split - m_full) <= 1e-9


def test_certificate_of_an_empty_set_is_not_a_pass() -> None:
    """An LP that fails (the rows infeasible) counts as −inf: the set is not certified (the full LPs' failures
    used to be skipped by ``min``)."""
    import rampc.sets.tracking as tracking

    A, B, K = _small_case(0)
    S = tracking_invariant_set(A, B, K, X_BOX, [-3.0], [3.0], lam=0.95)
    g_empty = S.g.copy()
    j = int(np.argmax(S.G_x[:, 0] > 0))  # x_0 ≤ g_j and, by a row of −x_0, x_0 ≥ 1 + g_j: empty
    G = np.vstack([np.hstack([S.G_x, S.G_theta]), np.hstack([-S.G_x[j], -S.G_theta[j]])])
    g2 = np.append(g_empty, -(g_empty[j] + 1.0))
    nt = S.n_theta
    m = tracking._certify(A, B, K, S.M_x, S.M_u, G[:, :2], G[:, 2:], g2, X_BOX.F, X_BOX.g, np.array([-3.0]),
                          np.array([3.0]))
    assert m == -np.inf and nt >= 1


def _seed_454_loop(tube_margin: float) -> list[int]:
    """The slow campaign's loop of seed 454 (test_terminal_ingredients_unstable_loops_slow): the steps that
    failed."""
    A, B, N, half, w_vertex = _campaign_case(454)
    mpc = TubeMPC(A, B, np.eye(2), np.eye(1), N, W=Zonotope.box(half), terminal_set="tracking",
                  state_constraints=X_BOX, input_lower=[-3.0], input_upper=[3.0], on_failure="hold",
                  tube_margin=tube_margin)
    r2 = np.random.default_rng(1454)
    x, target, failed = np.zeros(2), np.zeros(2), []
    for k in range(60):
        if k % 40 == 0:
            target = r2.uniform(-5.0, 5.0, 2)
        sol = mpc.solve(x, np.tile(target, (mpc.N + 1, 1)))
        if not sol.ok:
            failed.append(k)
        x = A @ x + B @ sol.u + w_vertex * np.sign(r2.normal(size=2))
    return failed


def test_the_tube_margin_absorbs_the_verification_tolerance() -> None:
    """Seed 454 of the slow campaign: with Z as computed (margin 0 on a facet) the plan verified at step 40 leaves
    x − x₀ outside Z by 2e-10 (within the QP's tolerance), the vertex disturbance carries the state 3e-10 beyond
    X's bound, and step 41 cannot be solved; with Z enlarged by 1 + 1e-6 (the default) every step is solved."""
    assert _seed_454_loop(0.0) == [41]
    assert _seed_454_loop(1e-6) == []


def _scaled_loop(seed: int, scale: float, tube_margin, steps: int = 200) -> tuple[float, float, TubeMPC]:
    """The campaign's loop of ``seed`` with X, U and the targets times ``scale`` and W unchanged (coordinates
    of thousands of units with disturbances of millimetres): the largest excess of the true state over X's
    bound and of the input over U's (< 0: inside), and the MPC."""
    A, B, N, half, w_vertex = _campaign_case(seed)
    X = HPolytope.box([-2.0 * scale] * 2, [2.0 * scale] * 2)
    mpc = TubeMPC(A, B, np.eye(2), np.eye(1), N, W=Zonotope.box(half), terminal_set="tracking", state_constraints=X,
                  input_lower=[-3.0 * scale], input_upper=[3.0 * scale], on_failure="hold", tube_margin=tube_margin)
    r2 = np.random.default_rng(seed + 1000)
    x, target, x_excess, u_excess = np.zeros(2), np.zeros(2), -np.inf, -np.inf
    for k in range(steps):
        if k % 40 == 0:
            target = r2.uniform(-5.0 * scale, 5.0 * scale, 2)
        sol = mpc.solve(x, np.tile(target, (mpc.N + 1, 1)))
        assert sol.ok, (seed, scale, k, sol.message)
        u_excess = max(u_excess, float(abs(sol.u[0])) - 3.0 * scale)
        x = A @ x + B @ sol.u + w_vertex * np.sign(r2.normal(size=2))
        x_excess = max(x_excess, float(np.max(np.abs(x))) - 2.0 * scale)
    return x_excess, u_excess, mpc


def test_the_derived_tube_margin_keeps_the_true_state_in_x_at_large_coordinates() -> None:
    """Seed 17 of the campaign scaled by 1000 (X = ±2000, U = ±3000, W 5–30 mm): plans are verified to within
    ε_p(1 + ‖z‖∞) ≈ 7e-7, which a fixed κ = 1e-6 (margin ≈ 5e-9 here) does not absorb — the true state leaves
    X by 5e-8 from step 41 on (on the machine of the earlier runs); ``"auto"`` (the default) derives κ from
    the design, and the state stays inside X (by ≥ 1e-6). At the campaign's own scale "auto" stays near the
    former fixed 1e-6. How far the fixed κ's state goes is rounding: on an AMD EPYC (2026-12-17) the same loop
    stays 5.4e-9 *inside* X (−2.5e-9 or −5.4e-9 by the OpenBLAS kernel forced with ``OPENBLAS_CORETYPE``: the
    last bits of the machine's floats), so the test asserts what holds on both: the fixed
    κ leaves the state within 1e-8 of X's bound (no margin that covers the verification's tolerance), "auto"
    at least 1e-6 inside."""
    fixed, _, _ = _scaled_loop(17, 1000.0, 1e-6, steps=60)
    assert fixed > -1e-8
    auto, _, mpc = _scaled_loop(17, 1000.0, "auto", steps=60)
    assert auto < -1e-6
    b = mpc.tube_margin_basis
    assert b.source == "derived" and mpc.tube_margin == b.kappa > 1e-5 and b.plan_bound >= 3000.0
    assert b.tolerance == pytest.approx(1e-10 * (1 + b.plan_bound)) and b.kappa == pytest.approx(4 * b.required)
    assert 1e-6 <= _scaled_loop(17, 1.0, "auto", steps=1)[2].tube_margin < 2e-6


@pytest.mark.parametrize("scale", [1.0, 100.0, 1000.0])
def test_the_derived_tube_margin_holds_across_the_scaled_campaign(scale: float) -> None:
    """25 loops of the campaign at each scale, W unchanged: every step solved, the true state never outside
    X (not even by rounding: the margin is ≥ 1e-9 of X's bound), and the applied input never outside U. The
    input is clipped to U: before, u = u₀ + K(x − x₀) of a plan verified to within its tolerance left U by up
    to 4e-15 at scale 1 (seeds 18, 26, 28, … of these 25) and 2e-10 at scale 1000."""
    for seed in range(25):
        try:
            x_excess, u_excess, _ = _scaled_loop(seed, scale, "auto")
        except (SetComputationError, ConfigurationError, DesignConditionError):
            continue  # no tube for this model (as in the campaign)
        assert x_excess < -1e-9 * 2.0 * scale, seed
        assert u_excess <= 0.0, seed


def test_a_solver_failure_on_a_feasible_problem_says_so_and_names_the_units() -> None:
    """Seed 13 of the campaign scaled by 10⁴ (X = ±2·10⁴, W 5–30 mm): at step 40 DAQP reports infeasible on a
    QP the phase-1 LP shows feasible (its optimum has multipliers ≈ 1e10). Never applied, never called
    infeasible; with on_failure="raise" the error says the problem is feasible and what to change."""
    from rampc.errors import MPCSolveError

    A, B, N, half, w_vertex = _campaign_case(13)
    S = 1e4
    mpc = TubeMPC(A, B, np.eye(2), np.eye(1), N, W=Zonotope.box(half), terminal_set="tracking",
                  state_constraints=HPolytope.box([-2 * S] * 2, [2 * S] * 2), input_lower=[-3 * S],
                  input_upper=[3 * S], on_failure="raise")
    r2 = np.random.default_rng(1013)
    x, target = np.zeros(2), np.zeros(2)
    for k in range(40):
        if k % 40 == 0:
            target = r2.uniform(-5 * S, 5 * S, 2)
        x = A @ x + B @ mpc.solve(x, np.tile(target, (N + 1, 1))).u + w_vertex * np.sign(r2.normal(size=2))
    target = r2.uniform(-5 * S, 5 * S, 2)
    with pytest.raises(MPCSolveError, match=r"solver_error .*the problem is feasible.*choose units") as info:
        mpc.solve(x, np.tile(target, (N + 1, 1)))
    assert info.value.status.value == "solver_error"


def test_derive_tube_margin_falls_back_refuses_and_reports() -> None:
    from rampc.mpc.tube import TUBE_MARGIN_FLOOR, derive_tube_margin

    A, B, K = _small_case(1)
    W = Zonotope.box([0.01, 0.01])
    kw = dict(input_lower=[-3.0], input_upper=[3.0], terminal_set="none")
    open_x = HPolytope.box([-2.0, -np.inf], [2.0, np.inf])  # no bound on x₂: no plan bound
    m = TubeMPC(A, B, np.eye(2), np.eye(1), 5, W=W, state_constraints=open_x, **kw)
    assert m.tube_margin == TUBE_MARGIN_FLOOR and m.tube_margin_basis.source == "floor"
    assert "unbounded" in m.tube_margin_basis.reason
    # a general polytope: the plan bound from LPs, the same κ as the equal box
    rot = HPolytope([[1.0, 1.0], [1.0, -1.0], [-1.0, 1.0], [-1.0, -1.0]], [2.0] * 4)  # |x₁| + |x₂| ≤ 2
    Z = TubeMPC(A, B, np.eye(2), np.eye(1), 5, W=W, state_constraints=X_BOX, tube_margin=0.0, **kw).mrpi.Z
    b_box = derive_tube_margin(A, B, K, W, Z, X_BOX, [-3.0], [3.0])
    b_rot = derive_tube_margin(A, B, K, W, Z, rot, [-3.0], [3.0])
    assert b_rot.plan_bound == pytest.approx(b_box.plan_bound)
    # a design built again takes κ from the cache (the same inputs bit for bit: the same result)
    assert derive_tube_margin(A, B, K, W, Z, X_BOX, [-3.0], [3.0]) is b_box
    assert derive_tube_margin(A, B, K, W, Z, X_BOX, [-3.0], [3.0 + 1e-12]) is not b_box
    # coordinates of 1e6 with W of 1 cm: κ would have to exceed 0.1; at 1e8 the tolerance rivals Z itself
    for S, msg in ((1e6, r"needs κ = 0\.\d+ > 0\.1"), (1e8, "needs more than any κ can give")):
        box = HPolytope.box([-S, -S], [S, S])
        with pytest.raises(ConfigurationError, match=r'tube_margin="auto" ' + msg + ".*Rescale"):
            TubeMPC(A, B, np.eye(2), np.eye(1), 5, W=W, state_constraints=box, input_lower=[-S], input_upper=[S],
                    terminal_set="none")
    big = HPolytope.box([-1e8, -1e8], [1e8, 1e8])
    # ... while an explicit κ is used as given
    m = TubeMPC(A, B, np.eye(2), np.eye(1), 5, W=W, state_constraints=big, input_lower=[-1e8], input_upper=[1e8],
                terminal_set="none", tube_margin=1e-6)
    assert m.tube_margin == 1e-6


def test_tube_margin_is_checked_and_reported() -> None:
    A, B, _K = _small_case(1)
    W = Zonotope.box([0.01, 0.01])
    kw = dict(state_constraints=X_BOX, input_lower=[-3.0], input_upper=[3.0], terminal_set="none")
    plain = TubeMPC(A, B, np.eye(2), np.eye(1), 5, W=W, tube_margin=0.0, **kw)
    wide = TubeMPC(A, B, np.eye(2), np.eye(1), 5, W=W, tube_margin=1e-6, **kw)
    assert wide.tube_margin == 1e-6 and np.array_equal(wide.Z.G, plain.Z.G * (1 + 1e-6))
    assert wide.tube_margin_basis.source == "given" and plain.tube_margin_basis.kappa == 0.0
    assert plain.tube_epsilon == plain.mrpi.epsilon_achieved
    assert wide.tube_epsilon > plain.tube_epsilon
    # the enlarged set is strictly invariant: its certificate's margin is at least κ·min_f h_W(f) − rounding
    from rampc.sets import certify

    assert certify(wide.A_K, W, wide.Z) >= 1e-6 * 0.01 * 0.5
    given = TubeMPC(A, B, np.eye(2), np.eye(1), 5, Z=plain.Z, **kw)  # a Z given directly is used as it is
    assert given.tube_margin == 0.0 and given.Z is plain.Z and given.tube_epsilon is None
    assert given.tube_margin_basis.source == "none"
    for bad in (-1e-6, 0.5, float("nan"), float("inf"), "1e-6", "Auto", True, np.bool_(True), None, [1e-6]):
        with pytest.raises(ConfigurationError, match="tube_margin"):
            TubeMPC(A, B, np.eye(2), np.eye(1), 5, W=W, tube_margin=bad, **kw)
    for good in (np.float32(1e-6), np.int64(0), 0, np.float64(2e-6)):  # any real type, numpy's too
        assert TubeMPC(A, B, np.eye(2), np.eye(1), 5, W=W, tube_margin=good, **kw).tube_margin == float(good)


def test_tube_margin_reaches_the_tube_from_the_designs_and_the_config() -> None:
    from rampc.design import AxisDesign, ControllerDesign, MPCDesign
    from rampc.design.quadrotor import MPCConfig, mpc_design

    axis = AxisDesign.from_continuous("x", [[0, 1], [0, 0]], [[0], [1]], 0.02, pole_frequency_rad_s=3,
                                      pole_damping=0.85, filter_bandwidth_rad_s=20, theta_min=[-0.1, -0.5],
                                      theta_max=[0.1, 0.5], xi_min=-1, xi_max=1)
    margins = {}
    for kappa in (0.0, 1e-3):
        mpc = MPCDesign(10, np.eye(2), np.eye(1), [-2, -1], [2, 1], [-3], [3], terminal_set="none",
                        tube_margin=kappa)
        margins[kappa] = ControllerDesign((axis,), mpc, np.array([0.002, 0.02])).build("rampc").mpc
    assert margins[0.0].tube_margin == 0.0 and margins[1e-3].tube_margin == 1e-3
    assert np.array_equal(margins[1e-3].Z.G, margins[0.0].Z.G * (1 + 1e-3))
    assert MPCDesign(10, np.eye(2), np.eye(1), [-2, -1], [2, 1], [-3], [3]).tube_margin == "auto"
    assert MPCConfig().tube_margin == "auto" and mpc_design(MPCConfig()).tube_margin == "auto"
    with pytest.raises(ConfigurationError, match=r"MPCDesign\.tube_margin"):
        MPCDesign(10, np.eye(2), np.eye(1), [-2, -1], [2, 1], [-3], [3], tube_margin=0.2)
    assert mpc_design(MPCConfig(tube_margin=3e-6)).tube_margin == 3e-6
    with pytest.raises(ConfigurationError, match=r"mpc\.tube_margin"):
        MPCConfig(tube_margin=-1.0)


# ---- certificates are enforced, not only reported: a given Z or terminal set is certified for this design


def _double_integrator(scale: float = 1.0):
    A = np.array([[1.0, 0.1], [0.0, 1.0]])
    B = np.array([[0.005], [0.1]])
    W = Zonotope.box([0.01 * scale, 0.05 * scale])
    kw = dict(state_constraints=HPolytope.box([-scale, -scale], [scale, scale]), input_lower=[-2.0 * scale],
              input_upper=[2.0 * scale])
    return A, B, W, kw


def _push_to_the_bound(mpc: TubeMPC, A, B, steps: int, scale: float = 1.0) -> tuple[float, int]:
    """The tube pushed by the disturbance at W's corner toward the bound p_x ≤ 1: the largest p_x, the steps
    flown before the MPC failed (``steps``: none failed)."""
    x, worst = np.array([0.9, 0.0]) * scale, -np.inf
    ref = np.tile([0.98 * scale, 0.0], (mpc.N + 1, 1))
    for k in range(steps):
        try:
            sol = mpc.solve(x, ref)
        except (MPCInfeasibleError, MPCSolveError):
            return worst, k
        x = A @ x + B @ (sol.u + mpc.K @ (x - sol.x0)) + np.array([0.01, 0.05]) * scale
        worst = max(worst, float(x[0]))
    return worst, steps


def test_a_given_z_is_certified_against_w_and_refused_when_not_invariant() -> None:
    """A Z given with W used to be taken as it was. 0.3 × the mRPI set (certificate −0.036) let the state, pushed
    at W's corner, cross p_x ≤ 1 at step 9 (p_x = 1.006) and the MPC go infeasible, where the certified Z keeps
    it at 0.905 for 200 steps. Now that Z is refused with the numbers; the certified one is accepted with its
    margin."""
    A, B, W, kw = _double_integrator()
    good = TubeMPC(A, B, np.eye(2), np.eye(1), 10, W=W, **kw)
    same = TubeMPC(A, B, np.eye(2), np.eye(1), 10, W=W, Z=good.mrpi.Z, K=good.K, **kw)
    assert same.z_certificate_margin is not None and same.z_certificate_margin >= -1e-9 * 0.5
    wider = TubeMPC(A, B, np.eye(2), np.eye(1), 10, W=W, Z=good.mrpi.Z.scale(1.2), K=good.K, **kw)
    assert wider.z_certificate_margin > 1e-3  # strictly invariant: a margin of 0.2 × Z's own facet offsets
    assert good.z_certificate_margin is None and good.mrpi.certified  # computed: the mRPI result's certificate
    # at the tolerance (1e-9 of Z's largest facet offset, 0.75 here): 1 − 1e-6 of Z misses by 1e-8, refused;
    # 1 − 1e-10 misses by 1e-12 (rounding's order), accepted
    with pytest.raises(DesignConditionError, match="not robustly invariant"):
        TubeMPC(A, B, np.eye(2), np.eye(1), 10, W=W, Z=good.mrpi.Z.scale(1 - 1e-6), K=good.K, **kw)
    TubeMPC(A, B, np.eye(2), np.eye(1), 10, W=W, Z=good.mrpi.Z.scale(1 - 1e-10), K=good.K, **kw)
    small = good.mrpi.Z.scale(0.3)
    with pytest.raises(DesignConditionError, match=r"not robustly invariant .* by 0\.03\d+ on its worst facet"):
        TubeMPC(A, B, np.eye(2), np.eye(1), 10, W=W, Z=small, K=good.K, **kw)
    # why: the same Z without W (nothing to certify against: accepted, the guarantee on the caller) fails
    unchecked = TubeMPC(A, B, np.eye(2), np.eye(1), 10, Z=small, K=good.K, **kw)
    assert unchecked.z_certificate_margin is None
    worst, flown = _push_to_the_bound(unchecked, A, B, 200)
    assert worst > 1.0 and flown < 200
    worst, flown = _push_to_the_bound(same, A, B, 200)
    assert worst <= 1.0 and flown == 200


@pytest.mark.parametrize("terminal", ["none", "tracking"])
def test_a_given_z_with_w_is_enlarged_like_the_computed_one(terminal: str) -> None:
    """The tube margin κ absorbs the plans' verification tolerance; its argument needs only Z's invariance, so a
    certified Z given with W gets it too. Until now such a Z was used with κ = 0 (the computed one with the
    derived κ), so handing a design its own mRPI set changed the design. Now the two are the same: κ and its
    basis, the tube, the tightening and the plans. Without W, ``"auto"`` leaves Z as given and a number is
    applied as given."""
    A, B, W, kw = _double_integrator()
    kw = dict(kw, terminal_set=terminal)
    computed = TubeMPC(A, B, np.eye(2), np.eye(1), 10, W=W, **kw)
    given = TubeMPC(A, B, np.eye(2), np.eye(1), 10, W=W, Z=computed.mrpi.Z, K=computed.K, **kw)
    assert computed.tube_margin_basis.source == "derived" and computed.tube_margin > 0
    assert given.tube_margin_basis == computed.tube_margin_basis
    np.testing.assert_array_equal(given.Z.G, computed.Z.G)
    np.testing.assert_array_equal(given.Z.c, computed.Z.c)
    rng = np.random.default_rng(7)
    for _ in range(20):
        x = rng.uniform(-0.6, 0.6, 2)
        ref = np.tile(rng.uniform(-0.8, 0.8, 2), (11, 1))
        a, b = computed.solve(x, ref), given.solve(x, ref)
        assert a.ok and b.ok
        np.testing.assert_array_equal(a.u, b.u)
    fixed = TubeMPC(A, B, np.eye(2), np.eye(1), 10, W=W, Z=computed.mrpi.Z, K=computed.K, tube_margin=1e-4, **kw)
    assert fixed.tube_margin_basis.source == "given"
    np.testing.assert_array_equal(fixed.Z.G, computed.mrpi.Z.G * (1 + 1e-4))
    alone = TubeMPC(A, B, np.eye(2), np.eye(1), 10, Z=computed.mrpi.Z, K=computed.K, **kw)
    assert alone.tube_margin == 0.0 and alone.Z is computed.mrpi.Z and alone.tube_margin_basis.source == "none"
    alone_k = TubeMPC(A, B, np.eye(2), np.eye(1), 10, Z=computed.mrpi.Z, K=computed.K, tube_margin=1e-4, **kw)
    np.testing.assert_array_equal(alone_k.Z.G, computed.mrpi.Z.G * (1 + 1e-4))
    assert alone_k.tube_margin_basis.source == "given"


@pytest.mark.parametrize("scale", [1e-8, 1e6])
def test_the_invariance_tolerance_follows_the_sets_scale(scale: float) -> None:
    """The certificate's tolerance is relative to Z's facet offsets: the same design in units of 10⁻⁸ or
    in units of 10⁶ certifies and refuses alike (an absolute 1e-9 would accept 0.3 × Z at 1e-8, whose
    certificate is −3.6e-10)."""
    A, B, W, kw = _double_integrator(scale)
    kw.update(terminal_set="none", tube_margin=0.0, mrpi_epsilon=1e-3 * scale)  # (κ: for plans of order 1)
    good = TubeMPC(A, B, np.eye(2), np.eye(1), 10, W=W, **kw)
    assert good.mrpi.certified
    TubeMPC(A, B, np.eye(2), np.eye(1), 10, W=W, Z=good.mrpi.Z, K=good.K, **kw)
    with pytest.raises(DesignConditionError, match="not robustly invariant"):
        TubeMPC(A, B, np.eye(2), np.eye(1), 10, W=W, Z=good.mrpi.Z.scale(0.3), K=good.K, **kw)


def test_an_uncertified_mrpi_set_or_tracking_set_is_refused(monkeypatch: pytest.MonkeyPatch) -> None:
    """Both certificates were computed and reported (``mrpi.certified``, ``terminal.certified``) but a failed one
    was used all the same; now the construction stops with the slack."""
    import rampc.sets.mrpi as mrpi_mod
    import rampc.sets.tracking as tracking_mod

    A, B, W, kw = _double_integrator()
    monkeypatch.setattr(mrpi_mod, "certify", lambda *a, **k: -1e-3)
    with pytest.raises(DesignConditionError, match="failed its certificate"):
        TubeMPC(A, B, np.eye(2), np.eye(1), 10, W=W, terminal_set="none", **kw)
    monkeypatch.undo()
    monkeypatch.setattr(tracking_mod, "_CACHE", {})
    monkeypatch.setattr(tracking_mod, "_certify", lambda *a, **k: -1e-3)
    with pytest.raises(DesignConditionError, match=r"invariant set for tracking .* failed its certificate"):
        TubeMPC(A, B, np.eye(2), np.eye(1), 10, W=W, terminal_set="tracking", **kw)


def test_a_given_terminal_set_is_certified_for_this_design() -> None:
    """A TrackingSet given to ``terminal_set`` was used without a check: one computed for other constraints (a
    wider X) or a faster gain K, whose invariance proves nothing here, was accepted. Now it is certified on this
    model, K and the tightened constraints by the same LPs, and refused when it fails; the set computed for this
    very design is accepted and gives the same plans."""
    A, B, W, kw = _double_integrator()
    mpc = TubeMPC(A, B, np.eye(2), np.eye(1), 10, W=W, terminal_set="tracking", **kw)
    again = TubeMPC(A, B, np.eye(2), np.eye(1), 10, W=W, terminal_set=mpc.terminal, **kw)
    assert again.terminal_note == "given"
    x, ref = np.array([0.5, 0.2]), np.tile([0.3, 0.0], (11, 1))
    np.testing.assert_array_equal(again.solve(x, ref).u, mpc.solve(x, ref).u)
    wide = dict(kw, state_constraints=HPolytope.box([-3.0, -3.0], [3.0, 3.0]))
    other = TubeMPC(A, B, np.eye(2), np.eye(1), 10, W=W, terminal_set="tracking", **wide).terminal
    with pytest.raises(DesignConditionError, match="given terminal set is not invariant and admissible"):
        TubeMPC(A, B, np.eye(2), np.eye(1), 10, W=W, terminal_set=other, **kw)
    fast_K = -dlqr(A, B, np.eye(2), 0.3 * np.eye(1))[0]
    with pytest.raises(DesignConditionError, match="given terminal set"):
        TubeMPC(A, B, np.eye(2), np.eye(1), 10, W=W, K=fast_K, terminal_set=mpc.terminal, **kw)
    from rampc.sets.tracking import certify_tracking_set

    assert certify_tracking_set(mpc.A, mpc.B, mpc.K, mpc.X_t, mpc.u_lo_t, mpc.u_hi_t, mpc.terminal) >= -1e-7
    with pytest.raises(ConfigurationError, match="TrackingSet"):
        certify_tracking_set(mpc.A, mpc.B, mpc.K, mpc.X_t, mpc.u_lo_t, mpc.u_hi_t, "not a set")


def test_an_admissible_terminal_set_that_is_not_invariant_is_refused() -> None:
    """The certificate checks invariance, not only the constraints: the design's own set cut by a row on the
    velocity (v ≤ c) still lies inside every constraint, but a point on the cut moving at the top speed the cut
    allows leaves it. Cut at half the set's largest speed it is refused (its invariance slack is negative, its
    constraints' slack is not); cut above the largest speed (a redundant row) it is accepted."""
    import dataclasses

    from scipy.optimize import linprog

    from rampc.sets.tracking import certify_tracking_set

    A, B, W, kw = _double_integrator()
    mpc = TubeMPC(A, B, np.eye(2), np.eye(1), 10, W=W, terminal_set="tracking", **kw)
    S = mpc.terminal
    G = np.hstack([S.G_x, S.G_theta])
    c = np.zeros(G.shape[1])
    c[1] = -1.0
    v_max = -linprog(c, A_ub=G, b_ub=S.g, bounds=[(None, None)] * c.size, method="highs").fun
    assert v_max > 0.1

    def cut(level: float):
        row = np.zeros((1, 2))
        row[0, 1] = 1.0
        return dataclasses.replace(S, G_x=np.vstack([S.G_x, row]),
                                   G_theta=np.vstack([S.G_theta, np.zeros((1, S.n_theta))]), g=np.append(S.g, level))

    certify = lambda T: certify_tracking_set(mpc.A, mpc.B, mpc.K, mpc.X_t, mpc.u_lo_t, mpc.u_hi_t, T)  # noqa: E731
    half = cut(0.5 * v_max)
    assert certify(half) < -1e-3
    with pytest.raises(DesignConditionError, match="given terminal set is not invariant and admissible"):
        TubeMPC(A, B, np.eye(2), np.eye(1), 10, W=W, terminal_set=half, **kw)
    assert certify(cut(1.01 * v_max)) >= -1e-7
    redundant = TubeMPC(A, B, np.eye(2), np.eye(1), 10, W=W, terminal_set=cut(1.01 * v_max), **kw)
    assert redundant.terminal_note == "given"


@pytest.mark.parametrize("scale", [1e-8, 1e-3, 1e6])
def test_the_invariant_set_for_tracking_does_not_depend_on_the_units(scale: float) -> None:
    """The same design in other units gives the same set: the same rows and k*, offsets in proportion, a
    certificate of 0. On c3a4663, in units of 1e-8 it kept 6 of the 68 rows (k* = 0) and was reported certified
    with a margin of −7e-10 on offsets of ≈ 1e-8, a 7 % violation; in units of 1e-3 its certificate was −9.6e-8.
    The LPs now run on data brought to order 1 (HiGHS's tolerances and the redundancy test's are absolute)."""
    A, B, W, kw = _double_integrator()
    _, _, Ws, kws = _double_integrator(scale)

    def build(W, kw, s):
        return TubeMPC(A, B, np.eye(2), np.eye(1), 10, W=W, terminal_set="tracking", tube_margin=0.0,
                       mrpi_epsilon=1e-3 * s, **kw).terminal

    ref, t = build(W, kw, 1.0), build(Ws, kws, scale)
    assert t.G_x.shape == ref.G_x.shape and t.k_star == ref.k_star and t.certified
    np.testing.assert_allclose(t.g, ref.g * scale, rtol=1e-12, atol=0)
    assert t.certificate_margin >= -1e-12


def test_an_ancillary_gain_that_does_not_stabilise_the_model_is_refused() -> None:
    """A K with A + B K not Schur was accepted by the nominal MPC and by the tube with Z given alone: their
    'ancillary' fallback u = u_ref + K (x − r), repeated, lets the error grow without bound (spectral radius 1.165)."""
    from rampc import NominalMPC

    A, B, W, kw = _double_integrator()
    bad = np.array([[1.0, 1.0]])  # spectral radius of A + B K: 1.165
    for build in (lambda: NominalMPC(A, B, np.eye(2), np.eye(1), 10, K=bad, **kw),
                  lambda: TubeMPC(A, B, np.eye(2), np.eye(1), 10, Z=Zonotope.box([0.1, 0.1]), K=bad, **kw),
                  lambda: TubeMPC(A, B, np.eye(2), np.eye(1), 10, W=W, K=bad, **kw)):
        with pytest.raises(DesignConditionError, match=r"spectral radius .*1\.165"):
            build()
    good = -dlqr(A, B, np.eye(2), np.eye(1))[0]
    assert NominalMPC(A, B, np.eye(2), np.eye(1), 10, K=good, **kw).K is not None
    # at the boundary: K = 0 leaves the double integrator's spectral radius at exactly 1 (errors never decay):
    # refused; a weak gain just inside (0.999) is accepted
    with pytest.raises(DesignConditionError, match=r"spectral radius of A \+ B K is 1 ≥ 1"):
        NominalMPC(A, B, np.eye(2), np.eye(1), 10, K=np.zeros((1, 2)), **kw)
    assert NominalMPC(A, B, np.eye(2), np.eye(1), 10, K=np.array([[-1e-4, -0.02]]), **kw).K is not None
