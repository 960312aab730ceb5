from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from conftest import double_integrator, integrator_axis, make_controller
from rampc.adaptive import AxisModel, L1AdaptiveController, ParameterBox, bandwidth_scan
from rampc.adaptive.simulate import simulate_l1_paper_plant
from rampc.errors import ConfigurationError, DesignConditionError, NonFiniteInputError
from rampc.linear import LowPassFilter, StateSpace, place_poles

finite = st.floats(-1e6, 1e6, allow_nan=False, allow_infinity=False)


@given(xs=hnp.arrays(float, st.tuples(st.integers(1, 40), st.just(2)), elements=finite),
       r=st.floats(-100, 100))
def test_estimates_stay_in_box_for_any_state_sequence(xs: np.ndarray, r: float) -> None:
    ctrl = make_controller()
    ctrl.reset(np.zeros(2))
    seq = np.vstack([np.zeros(2), xs, [[1e6, -1e6]], np.zeros((1, 2))])
    for x in seq:
        u = ctrl.step(x, r)
        assert np.isfinite(u)
        assert ctrl.params.contains(ctrl.rho_hat)


def test_non_finite_measurement_raises_and_changes_nothing() -> None:
    ctrl = make_controller()
    ctrl.reset([0.1, 0.0])
    for k in range(5):
        ctrl.step([0.1 * k, 0.2], 0.5)
    before = (ctrl.rho_hat, ctrl.x_hat, ctrl.u_l1, ctrl.k)
    for bad in ([np.nan, 0.0], [0.0, np.inf]):
        with pytest.raises(NonFiniteInputError, match="not finite"):
            ctrl.step(bad, 0.5)
    for r in (float("nan"), float("inf"), -2e300):  # named as the reference (not as an overflow of the update)
        with pytest.raises(NonFiniteInputError, match=r"reference r\[0\] = .* (is not finite|numeric domain)"):
            ctrl.step([0.0, 0.0], r)
    after = (ctrl.rho_hat, ctrl.x_hat, ctrl.u_l1, ctrl.k)
    np.testing.assert_array_equal(before[0], after[0])
    np.testing.assert_array_equal(before[1], after[1])
    assert before[2:] == after[2:]


def test_no_uncertainty_reproduces_reference_system_to_round_off(rng: np.random.Generator) -> None:
    ctrl = make_controller(box=ParameterBox([-0.05, -0.6], [0.05, 0.1], -2.5, 2.5))
    r = np.repeat(rng.uniform(-2, 2, 10), 60)
    res = simulate_l1_paper_plant(ctrl, r, [0.0, 0.0], 0.0)
    assert np.max(np.abs(res.rho_hat)) < 1e-14
    np.testing.assert_allclose(res.x, res.x_ref, atol=1e-12)
    # and the ideal model differs only by the filtering of r (not zero: C(z) is a real low-pass)
    assert res.ideal_deviation > 1e-3


def test_constant_uncertainty_is_learned_and_prediction_error_decays() -> None:
    ctrl = make_controller()
    theta, xi = np.array([0.03, -0.4]), 1.5
    r = np.ones(1500) * 0.5
    res = simulate_l1_paper_plant(ctrl, r, theta, xi)
    assert np.linalg.norm(res.rho_hat[5] - 0.0) > 0.1  # the estimates move
    err = np.abs(res.x_hat - res.x).max(axis=1)
    assert err[-100:].max() < 1e-3 * err[:20].max()
    # the loop regulates the output to r despite θ, ξ
    assert abs(res.x[-1, 0] - 0.5) < 5e-3


def _papers_law(ctrl: L1AdaptiveController, x0: np.ndarray):
    """The paper's (3), (4), (5) written out from its text, sharing nothing with the library but the design's
    inputs (A, b_m, c_m, k_m, Θ×Ξ, the realisation of C(z)): a generator that takes x(k), r(k) and yields
    u(k) = −k_mᵀx(k) + u_ℓ1(k), θ̂, ξ̂ and x̂(k)."""
    A, b, c = ctrl.model.A, ctrl.model.b_m, ctrl.model.c_m
    k_m = ctrl.k_m
    A_m = A - np.outer(b, k_m)
    k_g = 1.0 / (c @ np.linalg.solve(np.eye(b.size) - A_m, b))  # k_g ≜ (c_mᵀ(I − A_m)⁻¹b_m)⁻¹
    b0 = b / (b @ b)  # b_0 ≜ b_m / (b_mᵀb_m)
    lo, hi = ctrl.params.lower, ctrl.params.upper
    Ac, Bc, Cc = ctrl.filter.A, ctrl.filter.B[:, 0], ctrl.filter.C[0]
    assert not np.any(ctrl.filter.D)  # C(z) strictly proper, zero initial state
    x_hat, rho, w = np.array(x0, float), np.clip(np.zeros(b.size + 1), lo, hi), np.zeros(Ac.shape[0])
    x_prev = u_l1_prev = None
    x, r = yield
    while True:
        x_ext = np.append(x, 1.0)
        if x_prev is not None:
            xp_ext = np.append(x_prev, 1.0)
            # (3): x̂(k) = A_m x̂(k−1) + b_m (u_ℓ1(k−1) + θ̂ᵀ(k−1) x(k−1) + ξ̂(k−1))
            x_hat = A_m @ x_hat + b * (u_l1_prev + rho @ xp_ext)
            # θᵀx(k−1) + ξ from the measurements and (2): b_0ᵀ(x(k) − A_m x(k−1) − b_m u_ℓ1(k−1))
            eta = b0 @ (x - A_m @ x_prev - b * u_l1_prev)
            # (4), then the orthogonal projection onto the box Θ × Ξ
            rho = np.clip(rho + xp_ext * (eta - rho @ xp_ext) / (1.0 + x_prev @ x_prev), lo, hi)
        # (5): u_ℓ1 = −C(z)(η̂ − k_g r), η̂(k) = ρ̂ᵀ(k) x_ext(k); C(z) strictly proper: u_ℓ1(k) = −C_c w(k)
        u_l1 = -(Cc @ w)
        w = Ac @ w + Bc * (rho @ x_ext - k_g * r)
        x_prev, u_l1_prev = x, u_l1
        x, r = yield -k_m @ x + u_l1, rho.copy(), x_hat.copy()


@pytest.mark.parametrize(("n", "order"), [(2, 1), (1, 1), (3, 2)])
def test_the_update_equals_the_papers_equations_written_out(n: int, order: int) -> None:
    """Each step of the controller (3)–(5) equals the paper's equations transcribed from its text (the sign and
    the normaliser 1 + xᵀx of (4), the estimate of the previous step in (3), k_g in (5)), on the paper's plant (1)
    with θ, ξ changing inside Θ × Ξ and a changing reference, with the projection binding; 2 states with a
    first-order C(z) is the compiled two-state update, the others the general one. Agreement tests between the
    library's implementations cannot see a mistake they share; this one can."""
    ctrl = make_controller() if (n, order) == (2, 1) else integrator_axis(n, order)
    rng = np.random.default_rng(7)
    x = np.zeros(n)
    x[0] = 0.3
    ctrl.reset(x)
    law = _papers_law(ctrl, x)
    next(law)
    A, b = ctrl.model.A, ctrl.model.b_m
    lo, hi = ctrl.params.lower, ctrl.params.upper
    bound = 0
    for k in range(400):
        if k % 50 == 0:  # (1)'s θ, ξ: a new value inside the box every 50 steps
            rho_true = rng.uniform(lo, hi)
        r = float(np.sin(0.03 * k) + (0.5 if k % 120 < 60 else -0.5))
        u, rho, x_hat = law.send((x, r))
        got = ctrl.step(x, r)
        assert got == pytest.approx(u, rel=1e-9, abs=1e-12), k
        np.testing.assert_allclose(ctrl.rho_hat, rho, rtol=1e-9, atol=1e-12, err_msg=f"k = {k}")
        np.testing.assert_allclose(ctrl.x_hat, x_hat, rtol=1e-9, atol=1e-12, err_msg=f"k = {k}")
        bound += int(np.any((rho == lo) | (rho == hi)))
        x = A @ x + b * (u + rho_true[:n] @ x + rho_true[n])  # the plant (1)
    assert bound > 10  # the projection acted (the comparison covers it)


def test_readable_state_is_a_copy() -> None:
    ctrl = make_controller()
    ctrl.reset([0.0, 0.0])
    ctrl.step([0.1, 0.0], 1.0)
    rho = ctrl.rho_hat
    rho[:] = 99.0
    assert not np.allclose(ctrl.rho_hat, 99.0)
    A_m, _B = ctrl.ideal_model
    A_m[:] = 0
    assert np.any(ctrl.A_m)


def test_refuses_non_schur_A_m() -> None:
    m = double_integrator()
    with pytest.raises(DesignConditionError, match=r"not Schur \(spectral radius 1 ≥ 1\)"):
        L1AdaptiveController(m, [0.0, 0.0], LowPassFilter(10, 0.02), ParameterBox.symmetric([0.1, 0.1], 1))


def test_refuses_uncontrollable_pair() -> None:
    with pytest.raises(DesignConditionError, match="not controllable"):
        AxisModel(np.eye(2), [1.0, 0.0], [1.0, 0.0], 0.02, "x")


def test_refuses_inadmissible_filter() -> None:
    m = double_integrator()
    km = place_poles(m.A, m.b_m, [0.9, 0.9])
    bad = StateSpace([[0.5]], [[1.0]], [[0.6]], [[0.0]], 0.02)  # C(1) = 1.2
    with pytest.raises(DesignConditionError, match=r"C\(1\) = 1.2"):
        L1AdaptiveController(m, km, bad, ParameterBox.symmetric([0.1, 0.1], 1))


def test_refuses_violated_l1_condition_with_numbers() -> None:
    m = double_integrator()
    km = place_poles(m.A, m.b_m, [0.99, 0.99])
    box = ParameterBox.symmetric([5.0, 5.0], 1.0)
    with pytest.raises(DesignConditionError) as ei:
        L1AdaptiveController(m, km, LowPassFilter(0.5, 0.02), box)
    msg = str(ei.value)
    assert "condition (6) violated on axis 'x'" in msg
    assert "= ‖G‖ℓ1·Lθ =" in msg and "·10 = " in msg and "bandwidth" in msg


def test_refuses_rho0_outside_box_and_bad_gain() -> None:
    with pytest.raises(ConfigurationError, match="outside Θ×Ξ"):
        make_controller(rho0=[0.0, 0.0, 10.0])
    with pytest.raises(ConfigurationError, match="adaptation_gain"):
        make_controller(adaptation_gain=2.5)


def test_parameter_box_validation() -> None:
    with pytest.raises(ConfigurationError, match=r"theta_min\[1\] = 1.0 > theta_max\[1\] = 0.0"):
        ParameterBox([0.0, 1.0], [1.0, 0.0], -1, 1)


def test_bandwidth_scan_reports_condition() -> None:
    m = double_integrator()
    km = place_poles(m.A, m.b_m, [0.99, 0.99])
    box = ParameterBox.symmetric([0.3, 0.3], 1.0)
    rows = bandwidth_scan(m, km, box, [0.5, 50.0])
    assert [r["condition_holds"] for r in rows] == [False, True]
    assert rows[0]["lambda_theta"] >= 1 > rows[1]["lambda_theta"]


def test_reset_at_equilibrium_holds_hover_without_kick() -> None:
    ctrl = make_controller()
    x0 = np.array([1.2, 0.0])
    ctrl.reset(x0, r0=1.2)
    u = ctrl.step(x0, 1.2)
    assert abs(u) < 1e-12  # u = −k_mᵀx + u_ℓ1 = 0: the double integrator stays at rest
    ctrl.reset(x0)  # the paper's zero start kicks: u = −k_mᵀ x0
    assert ctrl.step(x0, 1.2) == pytest.approx(-ctrl.k_m @ x0)


def _saturated_run(anti_windup: bool, lim: float = 2.5, steps: int = 6000):
    """Plant (1) with θ = (0.03, −0.4), ξ = 1.5 and the input limited to ±lim; square-wave reference ±1 m."""
    from rampc.plants import PaperPlant

    ctrl = make_controller(input_limits=(-lim, lim) if anti_windup else None)
    m = double_integrator()
    plant = PaperPlant(m.A, m.b_m, [0.03, -0.4], 1.5, dt=0.02)
    x = plant.reset(np.zeros(2))
    ctrl.reset(x)
    xs, states, sat = [], [], 0
    for k in range(steps):
        r = 1.0 if (k // 300) % 2 == 0 else -1.0
        u = ctrl.step(x, r)
        assert ctrl.params.contains(ctrl.rho_hat)  # the projection keeps the estimates in Θ × Ξ
        sat += abs(u) > lim
        states.append(max(np.max(np.abs(ctrl.x_hat)), np.max(np.abs(ctrl._state()[2]))))
        x = plant.step(np.clip(u, -lim, lim))
        xs.append(abs(x[0] - r))
    return np.array(xs), np.array(states), (ctrl.saturated_steps if anti_windup else sat)


def test_anti_windup_keeps_the_l1_state_bounded_under_saturation() -> None:
    err, states, sat = _saturated_run(True)
    err_plain, _, sat_plain = _saturated_run(False)
    assert sat > 500  # the input really saturates
    assert np.all(np.isfinite(states))
    half = states.size // 2
    assert np.max(states[half:]) <= 1.05 * np.max(states[:half])  # no wind-up: the ℓ1 state does not grow
    # fed the applied input, the loop saturates less and tracks better than the same law clipped outside
    assert sat < sat_plain
    assert np.mean(err) < np.mean(err_plain)


def test_input_limits_that_never_bind_change_nothing(rng: np.random.Generator) -> None:
    a, b = make_controller(), make_controller(input_limits=(-1e6, 1e6))
    x0 = np.array([0.1, -0.2])
    a.reset(x0, r0=0.3)
    b.reset(x0, r0=0.3)
    for _ in range(500):
        x = rng.normal(0, 1, 2)
        r = float(rng.uniform(-2, 2))
        assert a.step(x, r) == b.step(x, r)
    np.testing.assert_array_equal(a.rho_hat, b.rho_hat)
    assert b.saturated_steps == 0
    with pytest.raises(ConfigurationError, match="input_limits"):
        make_controller(input_limits=(1.0, -1.0))
