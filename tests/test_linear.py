from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from rampc.errors import ConfigurationError, DesignConditionError
from rampc.linear import (
    LowPassFilter,
    StateSpace,
    dlqr,
    l1_norm,
    place_poles,
    reference_gain,
    tf2ss,
    validate_filter,
    zoh,
)


@given(a=st.floats(-0.995, 0.995), b=st.floats(-10, 10).filter(lambda v: abs(v) > 1e-3))
def test_l1_norm_first_order_matches_analytic(a: float, b: float) -> None:
    res = l1_norm(tf2ss([b], [1, -a], 0.01))
    exact = abs(b) / (1 - abs(a))
    assert res.lower <= exact * (1 + 1e-12) + 1e-12
    assert res.upper >= exact * (1 - 1e-12) - 1e-12
    assert res.upper - res.lower <= 1e-8 * max(1.0, exact)


def test_l1_norm_fir_is_sum_of_absolute_taps() -> None:
    taps = [0.0, 1.5, -2.0, 0.25, 3.0]
    sys = tf2ss(taps, [1, 0, 0, 0, 0], 0.1)  # FIR: 1.5 z^-1 - 2 z^-2 + 0.25 z^-3 + 3 z^-4
    res = l1_norm(sys)
    assert res.upper == pytest.approx(6.75, abs=1e-12)
    assert res.truncation_bound == pytest.approx(0.0, abs=1e-12)


def _random_stable(rng: np.random.Generator, n: int, p: int, m: int) -> StateSpace:
    M = rng.standard_normal((n, n))
    A = M / (np.max(np.abs(np.linalg.eigvals(M))) / rng.uniform(0.5, 0.97))
    return StateSpace(A, rng.standard_normal((n, m)), rng.standard_normal((p, n)), rng.standard_normal((p, m)))


@pytest.mark.parametrize("seed", range(8))
def test_l1_norm_matches_long_brute_force_sum(seed: int) -> None:
    rng = np.random.default_rng(seed)
    sys = _random_stable(rng, n=int(rng.integers(1, 6)), p=int(rng.integers(1, 4)), m=int(rng.integers(1, 3)))
    res = l1_norm(sys)
    h = sys.impulse(20_000)
    brute = np.abs(h).sum(axis=(0, 2)).max()
    assert res.lower <= brute + 1e-9 * brute
    assert brute <= res.upper + 1e-9 * brute
    assert res.upper - res.lower <= 1e-6 * brute


@pytest.mark.parametrize("seed", range(6))
def test_reported_truncation_bound_bounds_the_remainder(seed: int) -> None:
    """Stop early (loose tolerance, one block) and compare the claimed tail with the real remainder."""
    rng = np.random.default_rng(100 + seed)
    sys = _random_stable(rng, n=3, p=2, m=1)
    early = l1_norm(sys, atol=1e300, rtol=1e300, block=8)  # stops after the first block
    assert early.n_samples == 9
    full = np.abs(sys.impulse(50_000)).sum(axis=(0, 2))
    remainder = full - early.per_output_lower
    claimed = early.per_output_upper - early.per_output_lower
    assert np.all(remainder >= -1e-12)
    assert np.all(remainder <= claimed + 1e-12)


def test_l1_norm_refuses_unstable_system() -> None:
    with pytest.raises(DesignConditionError, match=r"spectral radius 1\.1"):
        l1_norm(tf2ss([1.0], [1, -1.1], 0.1))


def test_zoh_double_integrator() -> None:
    A, B = zoh([[0, 1], [0, 0]], [[0], [1]], 0.1)
    np.testing.assert_allclose(A, [[1, 0.1], [0, 1]], atol=1e-14)
    np.testing.assert_allclose(B[:, 0], [0.005, 0.1], atol=1e-14)


def test_place_poles_and_reference_gain() -> None:
    A, B = zoh([[0, 1], [0, 0]], [[0], [1]], 0.02)
    poles = np.array([0.9, 0.8])
    k = place_poles(A, B[:, 0], poles)
    np.testing.assert_allclose(np.sort(np.linalg.eigvals(A - np.outer(B[:, 0], k)).real), [0.8, 0.9], atol=1e-10)
    A_m = A - np.outer(B[:, 0], k)
    kg = reference_gain(A_m, B[:, 0], [1, 0])
    # unit DC gain from r to position
    assert float(np.array([1, 0]) @ np.linalg.solve(np.eye(2) - A_m, B[:, 0] * kg)) == pytest.approx(1.0)


def test_dlqr_satisfies_riccati() -> None:
    A, B = zoh([[0, 1], [0, 0]], [[0], [1]], 0.05)
    K, P = dlqr(A, B, np.eye(2), np.eye(1))
    res = A.T @ P @ A - P - A.T @ P @ B @ K + np.eye(2)
    np.testing.assert_allclose(res, 0, atol=1e-9)


def test_low_pass_filter_properties() -> None:
    ss = LowPassFilter(10.0, 0.02, order=3).state_space()
    assert ss.dcgain()[0, 0] == pytest.approx(1.0)
    assert ss.D[0, 0] == 0.0
    assert np.max(np.abs(np.linalg.eigvals(ss.A))) < 1


@pytest.mark.parametrize(
    ("sys", "match"),
    [
        (StateSpace([[0.5]], [[1]], [[0.5]], [[0.1]], 0.02), "strictly proper"),
        (StateSpace([[1.2]], [[1]], [[-0.2]], [[0.0]], 0.02), "BIBO stable.*1.2"),
        (StateSpace([[0.5]], [[1]], [[0.7]], [[0.0]], 0.02), r"C\(1\) = 1.*1.4"),
    ],
)
def test_filter_validation_names_the_failed_property(sys: StateSpace, match: str) -> None:
    with pytest.raises(DesignConditionError, match=match):
        validate_filter(sys)


def test_low_pass_filter_rejects_bad_parameters() -> None:
    with pytest.raises(ConfigurationError, match="bandwidth"):
        LowPassFilter(-1.0, 0.02)
    with pytest.raises(ConfigurationError, match="order"):
        LowPassFilter(1.0, 0.02, order=0)


def test_statespace_rejects_bad_shapes() -> None:
    with pytest.raises(ConfigurationError, match=r"B must have shape \(2, \?\)"):
        StateSpace(np.eye(2), np.ones((3, 1)), np.ones((1, 2)), np.zeros((1, 1)))


@pytest.mark.parametrize("c", [1e-300, 1e-100, 1e-20, 1e-12, 1e12, 1e20, 1e100])
def test_dlqr_is_the_same_for_weights_scaled_together(c: float) -> None:
    """K is the same for c·Q, c·R and P is c times as large. scipy's solver missed the verification for
    weights × 1e∓12 and beyond (relative residual 6e-8 at 1e-12, no solution at 1e100), with a message that
    blamed the weights' ratio (2.06 here); the weights are now solved divided by a power of two."""
    A = np.array([[1.1, 0.2], [0.0, 0.9]])
    B = np.array([[0.0], [1.0]])
    Q, R = np.diag([3.0, 1.5]), np.array([[0.4]])
    K, P = dlqr(A, B, Q, R)
    Kc, Pc = dlqr(A, B, c * Q, c * R)
    np.testing.assert_allclose(Kc, K, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(Pc / c, P, rtol=1e-12)


def test_controllability_does_not_depend_on_the_units_of_the_input() -> None:
    """The rank test is relative to the largest singular value of ``[B, AB, …]`` alone: a triple integrator sampled
    at 1 kHz (singular values 1.7e-3, 1.4e-6, 4.1e-10: condition 4e6) is controllable, whatever the unit of its
    input, and a mode the input does not reach is not (the floor 1 the test had refused the first: its smallest
    singular value is below 1e-9 · 1)."""
    from rampc.linear import is_controllable

    A, B = zoh(np.diag([1.0, 1.0], 1), np.array([[0.0], [0.0], [1.0]]), 1e-3)
    for scale in (1e-12, 1.0, 1e12):
        assert is_controllable(A, scale * B)
    assert not is_controllable(A, 0.0 * B)
    assert not is_controllable(np.diag([0.5, 0.9]), np.array([[1.0], [0.0]]))  # the second mode is not reached
    assert not is_controllable(np.diag([0.5, 0.9]), 1e-12 * np.array([[1.0], [0.0]]))
    assert not is_controllable(np.eye(2), np.array([[1.0], [1.0]]))  # one eigenvalue, two Jordan blocks


def test_a_jerk_axis_at_1_khz_is_designed() -> None:
    """A triple integrator at 1 kHz and at 10 kHz (``AxisDesign.from_continuous``): refused as "not controllable"
    before the rank test was relative; its ℓ1 design builds, with the condition (6) certified."""
    from rampc.design import AxisDesign

    Ac, Bc = np.diag([1.0, 1.0], 1), np.array([0.0, 0.0, 1.0])
    for dt in (1e-3, 1e-4):
        ax = AxisDesign.from_continuous("j", Ac, Bc, dt, pole_frequency_rad_s=5.0, pole_damping=0.9,
                                        filter_bandwidth_rad_s=20.0, theta_min=[-0.01] * 3, theta_max=[0.01] * 3,
                                        xi_min=-0.1, xi_max=0.1)
        assert ax.controller().design.condition_holds


def _far_from_normal(rng: np.random.Generator) -> np.ndarray:
    """A Schur matrix ``Q T Qᵀ`` with T upper triangular, spectral radius 1 − 10^[-15, -1] and off-diagonal
    entries up to 10⁴ (far from normal: the Lyapunov equation's solution is ill-conditioned)."""
    n = int(rng.integers(1, 12))
    T = np.triu(rng.normal(0, 10 ** rng.uniform(-2, 4), (n, n)), 1)
    rho = 1 - 10 ** rng.uniform(-15, -1)
    ev = rho * rng.uniform(0.1, 1, n)
    ev[0] = rho
    T[np.diag_indices(n)] = ev
    Q, _ = np.linalg.qr(rng.normal(size=(n, n)))
    return Q @ T @ Q.T


def test_the_tail_certificate_holds_for_the_p_it_returns() -> None:
    """The ℓ1 norm's tail rests on ``‖Ã‖_P ≤ γ < 1`` (``Ã = D⁻¹AD``, ``P = LLᵀ``). For far-from-normal Schur
    matrices the Lyapunov solver's P was not positive definite or did not contract (of 3000 such draws, 578
    gave a γ below the contraction of their own P, e.g. γ = 0.99944 where it was 1.34, and others raised numpy's
    LinAlgError); every certificate is now checked on its P, here against ``‖Lᵀ Ã L⁻ᵀ‖₂`` computed in the other
    order (the generalized eigenvalues of ``(ÃᵀPÃ, P)`` are too inaccurate for these P: 1.72 where 50-digit
    arithmetic gives 0.95780 and the certificate 0.95788), and what cannot be certified is refused."""
    import scipy.linalg as sla

    from rampc.linear.lti import spectral_radius
    from rampc.linear.norms import _tail_certificate

    rng = np.random.default_rng(20261218)
    certified = refused = 0
    for _ in range(600):
        A = _far_from_normal(rng)
        if not spectral_radius(A) < 1:
            continue
        try:
            L, gamma, _cond, d = _tail_certificate(A)
        except DesignConditionError:
            refused += 1
            continue
        At = A * d[None, :] / d[:, None]  # D⁻¹ A D
        # ‖Ã‖_P = ‖Lᵀ Ã L⁻ᵀ‖₂, the product in the other order (Ã L⁻ᵀ first), with the rounding allowance of both
        M = L.T @ sla.solve_triangular(L, At.T, lower=True).T
        allowance = 16 * A.shape[0] * np.finfo(float).eps * (_cond * np.linalg.norm(At) + 1.0)
        contraction = float(np.linalg.norm(M, 2))
        assert gamma < 1.0 and contraction <= gamma + allowance, (A.tolist(), gamma, contraction)
        certified += 1
    assert certified > 100 and refused > 50  # both branches are exercised


@pytest.mark.parametrize(("A", "norm"), [
    # the old tail: NaN; its partial sum (float) 675754.548, 1e-4 below the norm
    ([[2426.051728, -1854.568294], [3171.683751, -2424.558207]], 675821.72868132624475),
    # the old tail: numpy's LinAlgError; its partial sum (float) 902988.19, 1.6e-4 above the norm
    ([[-989.739714, 817.371362], [-1200.353586, 991.305154]], 902839.43646899218559),
])
def test_a_far_from_normal_system_gets_an_interval_that_holds_its_norm(A, norm: float) -> None:
    """Two 2-state systems (spectral radii 0.996 and 0.999) whose entries ≈ 1000–3000 cancel: the old tail
    certificate gave ``upper = NaN`` for the first and raised numpy's LinAlgError for the second, and their
    partial sums in doubles are 1e-4 off the norm (``norm``: 40-digit arithmetic, 12 000 and 40 000 samples, the
    rest below 1e-14). The interval now bounds the partial sums' rounding too, so it holds the norm — here a wide
    one (the bound is what doubles can prove for a response this far from normal)."""
    ss = StateSpace(np.array(A), np.ones((2, 1)), np.ones((1, 2)), np.zeros((1, 1)), 0.01)
    r = l1_norm(ss)
    assert np.isfinite(r.upper) and 0.0 <= r.lower <= norm <= r.upper


def test_the_papers_l1_norms_hold_the_norm_computed_in_40_digits() -> None:
    """The quadrotor's ℓ1 systems G of (7) (x and z axes at 50 Hz): ``[lower, upper]`` holds the norm summed in
    40-digit arithmetic over 3000 samples (the rest below 1e-30), and stays narrow (the rounding bound adds
    ≈ 5e-13 to each end)."""
    from rampc.adaptive.controller import g_transfer
    from rampc.design.quadrotor import L1Config, axis_controllers

    norms = {"x": 0.099723025152187589528, "z": 0.32157192769161960475}
    ctrls = axis_controllers(0.02, L1Config())
    for axis, norm in norms.items():
        c = ctrls[axis]
        r = l1_norm(g_transfer(c.design.A_m, c.model.b_m, c.filter))
        assert r.lower <= norm <= r.upper
        assert r.upper - r.lower <= 1e-10 * norm


def test_the_reference_gain_does_not_depend_on_the_input_units() -> None:
    """k_g of (5) for b_m in other units (× 1e-14: an input in units 10¹⁴ times larger, with k_m in the inverse
    units, the same A_m) is the same gain in those units; the old absolute test (|DC gain| < 1e-12) refused it.
    A DC gain that cancels to rounding is refused, and so is an A_m with the eigenvalue 1 (numpy's LinAlgError
    escaped before)."""
    A_m = np.array([[1.0, 0.02], [-0.0708, 0.8666]])  # a Schur A_m (eigenvalues 0.988 and 0.878)
    b, c = np.array([2e-4, 0.02]), np.array([1.0, 0.0])
    kg = reference_gain(A_m, b, c)
    assert reference_gain(A_m, 1e-14 * b, c) == pytest.approx(1e14 * kg, rel=1e-12)
    x = np.linalg.solve(np.eye(2) - A_m, b)
    with pytest.raises(DesignConditionError, match="no DC gain"):
        reference_gain(A_m, b, np.array([x[1], -x[0]]))  # c ⟂ (I − A_m)⁻¹ b
    with pytest.raises(DesignConditionError, match="eigenvalue 1"):
        reference_gain(np.eye(2), b, c)


@pytest.mark.parametrize("block", [1, 7, 100, 256, 300])
def test_the_l1_norm_is_the_same_for_any_block(block: int) -> None:
    """The response is computed ``block`` samples at a time (``A^block`` by binary powering, its rounding tracked):
    any block gives an interval that holds the norm of the paper's x axis (40-digit reference, as above)."""
    from rampc.adaptive.controller import g_transfer
    from rampc.design.quadrotor import L1Config, axis_controllers

    c = axis_controllers(0.02, L1Config())["x"]
    r = l1_norm(g_transfer(c.design.A_m, c.model.b_m, c.filter), block=block)
    assert r.lower <= 0.099723025152187589528 <= r.upper
    assert r.upper - r.lower <= 1e-9


@pytest.mark.parametrize(("kw", "match"), [({"block": 0}, "block"), ({"block": 2.5}, "block"),
                                           ({"max_samples": 0}, "max_samples"), ({"rtol": -1.0}, "rtol"),
                                           ({"atol": float("nan")}, "atol")])
def test_the_l1_norm_refuses_bad_options(kw, match: str) -> None:
    ss = tf2ss([1.0], [1.0, -0.5], 0.01)
    with pytest.raises(ConfigurationError, match=match):
        l1_norm(ss, **kw)
