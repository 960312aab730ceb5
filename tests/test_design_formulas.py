"""The any-plant design's formulas against their definitions, written out here: the poles placed for an axis,
its output row, the largest adaptive share the ℓ1 layer can add (by every corner of Θ × Ξ and the state box),
the command rows on the ideal command, and the stacked state box X."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import scipy.linalg as sla

from conftest import impulse_response, l1_of_impulse
from rampc.design import AxisDesign, CommandConstraints, MPCDesign, adaptive_share_bound, discrete_poles
from rampc.design.generic import command_stage_constraints

DT = 0.02


def _double_integrator(name: str = "x", **kw) -> AxisDesign:
    args = dict(pole_frequency_rad_s=3.0, pole_damping=0.7, filter_bandwidth_rad_s=20.0, theta_min=[-0.1, -0.6],
                theta_max=[0.2, 0.3], xi_min=-1.0, xi_max=3.0)
    args.update(kw)
    return AxisDesign.from_continuous(name, [[0, 1], [0, 0]], [[0], [1]], DT, **args)


def _filter_l1(ctrl, samples: int = 20_000) -> float:
    """Σ|h(k)| of C(z)'s impulse response, summed here (its tail after ``samples`` is below 1e-12 at 20 rad/s)."""
    F = ctrl.filter
    return l1_of_impulse(impulse_response(F.A, F.B, F.C, F.D, samples + 1))


def _worst_at_corners(b, x_lo, x_hi) -> float:
    """max |θᵀx + ξ| over Θ × Ξ and the box [x_lo, x_hi]: the function is bilinear, so at a corner of all three."""
    return max(abs(float(np.dot(th, x)) + xi)
               for th in itertools.product(*zip(b.theta_min, b.theta_max, strict=True))
               for xi in (b.xi_min, b.xi_max) for x in itertools.product(*zip(x_lo, x_hi, strict=True)))


@pytest.mark.parametrize(("w", "zeta"), [(3.0, 0.7), (5.0, 0.3), (2.0, 0.95)])
def test_the_poles_are_the_continuous_pair_mapped_by_the_exponential(w: float, zeta: float) -> None:
    s = np.roots([1.0, 2 * zeta * w, w * w])  # s² + 2ζωs + ω² = 0
    expected = np.sort_complex(np.exp(s * DT))
    assert np.allclose(np.sort_complex(discrete_poles(w, zeta, DT)), expected, rtol=0, atol=1e-14)
    axis = _double_integrator(pole_frequency_rad_s=w, pole_damping=zeta)
    A_m = axis.model.A - np.outer(axis.model.b_m, axis.k_m)
    assert np.allclose(np.sort_complex(np.linalg.eigvals(A_m)), expected, rtol=0, atol=1e-10)


def test_critical_damping_places_two_real_poles_at_omega_and_1p1_omega() -> None:
    assert np.allclose(np.sort(discrete_poles(4.0, 1.0, DT).real), np.sort(np.exp(-4.0 * np.array([1.0, 1.1]) * DT)),
                       rtol=0, atol=1e-15)


def test_a_third_order_axis_is_the_zero_order_hold_with_poles_at_minus_omega_times_1_to_1p2() -> None:
    Ac = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, -2.0]])
    Bc = np.array([[0.0], [0.0], [2.0]])
    axis = AxisDesign.from_continuous("jerk", Ac, Bc, DT, pole_frequency_rad_s=4.0, pole_damping=0.8,
                                      filter_bandwidth_rad_s=20.0, theta_min=[-0.1] * 3, theta_max=[0.1] * 3,
                                      xi_min=-1.0, xi_max=1.0)
    M = sla.expm(np.block([[Ac, Bc], [np.zeros((1, 4))]]) * DT)  # the zero-order hold, written out
    assert np.allclose(axis.model.A, M[:3, :3], rtol=0, atol=1e-14)
    assert np.allclose(axis.model.b_m, M[:3, 3], rtol=0, atol=1e-14)
    assert np.array_equal(axis.model.c_m, [1.0, 0.0, 0.0])  # the output is the first state
    A_m = axis.model.A - np.outer(axis.model.b_m, axis.k_m)
    expected = np.exp(-4.0 * np.array([1.0, 1.1, 1.2]) * DT)
    assert np.allclose(np.sort(np.linalg.eigvals(A_m).real), np.sort(expected), rtol=0, atol=1e-9)
    assert np.allclose(np.linalg.eigvals(A_m).imag, 0.0, atol=1e-9)


@pytest.mark.parametrize("seed", range(4))
def test_the_adaptive_share_is_the_largest_over_every_corner_of_the_boxes(seed: int) -> None:
    rng = np.random.default_rng([seed, 31])
    lo_t, hi_t = -rng.uniform(0.01, 0.5, 2), rng.uniform(0.01, 0.5, 2)
    xi_lo, xi_hi = -rng.uniform(0.1, 3.0), rng.uniform(0.1, 4.0)  # Ξ asymmetric: either side the larger
    axis = _double_integrator(theta_min=lo_t.tolist(), theta_max=hi_t.tolist(), xi_min=xi_lo, xi_max=xi_hi,
                              filter_order=2)
    x_lo, x_hi = -rng.uniform(0.5, 4.0, 2), rng.uniform(0.2, 4.0, 2)
    expected = _filter_l1(axis.controller()) * _worst_at_corners(axis.box, x_lo, x_hi)
    assert adaptive_share_bound(axis, x_lo, x_hi) == pytest.approx(expected, rel=1e-9)


def test_the_command_rows_are_E_times_the_ideal_command_tightened_by_abs_E_times_the_share() -> None:
    axes = (_double_integrator("x"), _double_integrator("y", pole_frequency_rad_s=4.0, xi_min=-2.0, xi_max=0.5))
    ctrls = [a.controller() for a in axes]
    E = np.array([[1.0, -0.5], [-2.0, 0.25], [0.0, -1.0]])
    D = np.array([[0.1, 0.0, -0.2, 0.0], [0.0, 0.3, 0.0, 0.0], [0.0, 0.0, 0.0, -0.1]])
    d = np.array([4.0, 6.0, 5.0])
    x_min, x_max = np.array([-3.0, -2.0, -1.0, -2.5]), np.array([2.0, 2.5, 3.0, 1.5])
    Cx = sla.block_diag(-ctrls[0].k_m[None, :], -ctrls[1].k_m[None, :])  # c_id = −k_mᵀx + k_g r per axis
    Cu = np.diag([c.k_g for c in ctrls])
    for share in ((0.3, 0.7), "box"):
        stage, used = command_stage_constraints(CommandConstraints(E, D, d, adaptive_share=share), ctrls, x_min,
                                                x_max)
        delta = (np.array(share) if share != "box" else
                 np.array([adaptive_share_bound(c, x_min[2 * i : 2 * i + 2], x_max[2 * i : 2 * i + 2])
                           for i, c in enumerate(ctrls)]))
        assert np.allclose(used, delta, rtol=1e-12, atol=0)
        assert np.allclose(stage.F, E @ Cx + D, rtol=1e-12, atol=1e-15)
        assert np.allclose(stage.G, E @ Cu, rtol=1e-12, atol=1e-15)
        assert np.allclose(stage.h, d - np.abs(E) @ delta, rtol=1e-12, atol=1e-15)


def test_the_stacked_state_box_has_one_row_per_finite_bound() -> None:
    m = MPCDesign(5, np.eye(3), np.eye(1), [-2.0, -np.inf, -0.5], [3.0, 1.0, np.inf], [-1.0], [1.0])
    X = m.state_set()
    assert X.F.shape == (4, 3)
    rng = np.random.default_rng(3)
    pts = rng.uniform([-4.0, -50.0, -2.0], [5.0, 3.0, 50.0], size=(4000, 3))
    inside = (pts[:, 0] >= -2.0) & (pts[:, 0] <= 3.0) & (pts[:, 1] <= 1.0) & (pts[:, 2] >= -0.5)
    assert inside.any() and (~inside).any()
    assert np.array_equal(np.all(pts @ X.F.T <= X.g, axis=1), inside)


def test_the_adaptive_share_scales_with_the_filters_l1_norm() -> None:
    """An underdamped C(z) of unit DC gain overshoots (‖C‖ℓ1 > 1): the share is that norm times the worst |θᵀx + ξ|
    (a LowPassFilter's impulse response is positive, its norm 1, so it cannot show the factor)."""
    from rampc.adaptive import L1AdaptiveController
    from rampc.linear import StateSpace, zoh

    w, zeta = 25.0, 0.25
    Af, Bf = zoh(np.array([[0.0, 1.0], [-w * w, -2 * zeta * w]]), np.array([[0.0], [w * w]]), DT)
    filt = StateSpace(Af, Bf, np.array([[1.0, 0.0]]), np.zeros((1, 1)), DT)
    axis = _double_integrator()
    ctrl = L1AdaptiveController(axis.model, axis.k_m, filt, axis.box, require_condition=False)
    norm = _filter_l1(ctrl)
    assert norm > 1.3  # the overshoot
    x_lo, x_hi = np.array([-2.0, -1.0]), np.array([1.0, 3.0])
    assert adaptive_share_bound(ctrl, x_lo, x_hi) == pytest.approx(norm * _worst_at_corners(axis.box, x_lo, x_hi),
                                                                 rel=1e-9)


def _two_axis_design(**mpc_kw):
    from rampc.design import ControllerDesign

    axes = (_double_integrator("x"), _double_integrator("y", pole_frequency_rad_s=4.0, pole_damping=0.9))
    Q, R = np.diag([1.0, 0.1, 2.0, 0.2]), np.diag([0.5, 1.0])
    m = MPCDesign(8, Q, R, [-3.0, -2.0, -3.0, -2.0], [3.0, 2.0, 3.0, 2.0], [-4.0, -4.0], [4.0, 4.0], **mpc_kw)
    return ControllerDesign(axes, m, np.array([0.002, 0.02, 0.003, 0.03]))


def test_each_controller_a_design_builds_is_the_one_its_builder_describes() -> None:
    """rampc: the tube MPC written out from the design's fields (here not their defaults), adaptive, with the Γ
    monitor; ampc: the nominal MPC, the same weights and boxes, adaptive; mpc_no_l1: the nominal MPC, not adaptive;
    l1_only: no MPC."""
    from rampc.design.generic import ancillary_gain, stacked_ideal_model
    from rampc.mpc import NominalMPC, TubeMPC
    from rampc.sets import Zonotope

    d = _two_axis_design(mrpi_epsilon=5e-3, terminal_lambda=0.9, ancillary_frequency_rad_s=6.0,
                         ancillary_damping=0.8)
    m = d.mpc
    built = {k: d.build(k) for k in ("rampc", "ampc", "mpc_no_l1", "l1_only")}
    assert [built[k].adaptive for k in built] == [True, True, False, True]
    assert built["rampc"].monitor is not None and np.array_equal(built["rampc"].monitor.gamma, d.gamma)
    assert isinstance(built["rampc"].mpc, TubeMPC) and built["l1_only"].mpc is None
    assert all(type(built[k].mpc) is NominalMPC for k in ("ampc", "mpc_no_l1"))
    A, B = stacked_ideal_model([a.controller() for a in d.axes])
    K = ancillary_gain(A, B, [2, 2], 6.0, 0.8, DT)
    ref = TubeMPC(A, B, m.Q, m.R, 8, W=Zonotope.box(d.gamma), K=K, P=np.asarray(m.Q), mrpi_epsilon=5e-3,
                  terminal_lambda=0.9, state_constraints=m.state_set(), input_lower=np.asarray(m.u_min, float),
                  input_upper=np.asarray(m.u_max, float))
    tube = built["rampc"].mpc
    assert np.array_equal(tube.K, ref.K) and np.array_equal(tube.P, ref.P)
    assert np.array_equal(tube.Z.G, ref.Z.G) and np.array_equal(tube.Z.c, ref.Z.c)
    assert np.array_equal(tube.X_t.g, ref.X_t.g) and np.array_equal(tube.u_lo_t, ref.u_lo_t)
    assert np.array_equal(tube.terminal.g, ref.terminal.g) and np.array_equal(tube.terminal.G_x, ref.terminal.G_x)
    for k in ("ampc", "mpc_no_l1"):
        nom = built[k].mpc
        for name in ("A", "B", "Q", "R", "P"):
            assert np.array_equal(getattr(nom, name), getattr(tube, name)), (k, name)
        assert np.array_equal(nom.X.F, tube.X.F) and np.array_equal(nom.X.g, tube.X.g)
        assert np.array_equal(nom.u_lo_t, np.asarray(m.u_min, float))  # nominal: U itself, not tightened
    rng = np.random.default_rng(5)
    window = np.zeros((9, 4))
    for _ in range(5):
        x = rng.uniform(-1.0, 1.0, 4)
        assert np.array_equal(tube.solve(x, window).u, ref.solve(x, window).u)


def test_the_ancillary_gain_places_each_axis_s_own_poles_for_axes_of_one_order() -> None:
    """Two two-state axes with different models (a double integrator and a damped velocity axis): each block of
    A + B K has the requested poles (one axis's gain reused for the other would not)."""
    from rampc.design.generic import ancillary_gain, axis_poles, stacked_ideal_model

    z = AxisDesign.from_continuous("z", [[0, 1], [0, -1 / 0.3]], [[0], [1 / 0.3]], DT, pole_frequency_rad_s=3.0,
                                   pole_damping=0.8, filter_bandwidth_rad_s=20.0, theta_min=[-0.1, -0.5],
                                   theta_max=[0.1, 0.5], xi_min=-1.0, xi_max=1.0)
    ctrls = [_double_integrator("x").controller(), z.controller()]
    A, B = stacked_ideal_model(ctrls)
    K = ancillary_gain(A, B, [2, 2], 5.0, 0.9, DT)
    expected = np.sort_complex(axis_poles(5.0, 0.9, 2, DT))
    for i in range(2):
        s = slice(2 * i, 2 * i + 2)
        assert np.array_equal(K[i, 2 * (1 - i) : 2 * (1 - i) + 2], [0.0, 0.0])  # block diagonal
        poles = np.linalg.eigvals(A[s, s] + np.outer(B[s, i], K[i, s]))
        assert np.allclose(np.sort_complex(poles), expected, rtol=0, atol=1e-9)
