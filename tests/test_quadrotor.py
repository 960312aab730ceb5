from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from rampc.errors import ConfigurationError, NonFiniteInputError
from rampc.plants import Quadrotor, QuadrotorParams


def _quiet(**kw) -> QuadrotorParams:
    return dataclasses.replace(QuadrotorParams(position_noise_std_m=0.0), **kw)


def test_hover_holds_with_nominal_mass() -> None:
    q = Quadrotor(_quiet(), 0.02, 10)
    q.reset([0.3, -0.2, 1.0])
    for _ in range(250):
        q.step([0.0, 0.0, 0.0])
    np.testing.assert_allclose(q.true_state, [0.3, 0, -0.2, 0, 1.0, 0], atol=1e-9)


def test_heavier_vehicle_sinks_at_the_velocity_loop_offset() -> None:
    """With a P vertical-velocity loop, +30 % mass settles at v_z = −Δm g / (m_nom k_vz)."""
    p = _quiet(mass_kg=0.65)
    q = Quadrotor(p, 0.02, 10)
    q.reset([0.0, 0.0, 5.0])
    for _ in range(300):
        q.step([0.0, 0.0, 0.0])
    vz = q.true_state[5]
    # steady state of m v̇ = m_nom(g + k(0 − v)) − m g − d1 v − d2 |v| v
    from scipy.optimize import brentq

    f = lambda v: p.nominal_mass_kg * (9.81 - p.vertical_velocity_gain_1_s * v) - p.mass_kg * 9.81 - (  # noqa: E731
        p.drag_linear_N_s_m[2] * v + p.drag_quadratic_N_s2_m2[2] * abs(v) * v)
    assert vz == pytest.approx(brentq(f, -5, 0), abs=1e-6)


def test_constant_wind_gives_expected_steady_drag_force() -> None:
    """Holding zero commanded acceleration in a 3 m/s wind, the vehicle drifts at the wind speed (zero drag);
    holding position (tilted into the wind), the tilt supplies the drag force D1 w + D2 w²."""
    p = _quiet(wind_mean_m_s=(3.0, 0.0, 0.0), drag_quadratic_N_s2_m2=(0.02, 0.02, 0.02))
    q = Quadrotor(p, 0.02, 10)
    q.reset([0.0, 0.0, 1.0])
    for _ in range(1500):
        q.step([0.0, 0.0, 0.0])
    assert q.true_state[1] == pytest.approx(3.0, abs=1e-3)
    # hold still against the wind: command the acceleration that cancels the drag
    drag = p.drag_linear_N_s_m[0] * 3.0 + p.drag_quadratic_N_s2_m2[0] * 9.0  # N, pushing +x
    q.reset([0.0, 0.0, 1.0])
    a_cmd = -drag / p.mass_kg
    for _ in range(600):
        q.step([a_cmd, 0.0, 0.0])
    assert abs(q.true_state[1]) < 2e-3  # the vehicle is (almost) at rest relative to the ground
    _roll, pitch = q.attitude
    assert 9.81 * np.tan(pitch) == pytest.approx(a_cmd, rel=1e-3)


def test_interface_units_acceleration_and_velocity_commands() -> None:
    p = _quiet(command_delay_s=0.0, drag_linear_N_s_m=(0.0, 0.0, 0.0), drag_quadratic_N_s2_m2=(0.0, 0.0, 0.0))
    q = Quadrotor(p, 0.02, 10)
    q.reset([0.0, 0.0, 1.0])
    for _ in range(100):  # 2 s of 1 m/s² along y
        q.step([0.0, 1.0, 0.0])
    v_y = q.true_state[3]
    # m/s after 2 s: 2 m/s less what the first-order attitude loop loses, 1 m/s² · τ_att
    assert v_y == pytest.approx(2.0 - p.attitude_time_constant_s, abs=5e-3)
    assert q.true_state[5] == pytest.approx(0.0, abs=1e-9)  # thrust compensates the tilt
    q.reset([0.0, 0.0, 1.0])
    for _ in range(100):  # 0.5 m/s up
        q.step([0.0, 0.0, 0.5])
    assert q.true_state[5] == pytest.approx(0.5, rel=0.02)
    assert q.true_state[4] > 1.8


def test_command_delay_is_whole_periods() -> None:
    q = Quadrotor(_quiet(command_delay_s=0.04), 0.02, 10)
    q.reset([0.0, 0.0, 1.0])
    q.step([0.0, 0.0, 1.0])
    q.step([0.0, 0.0, 1.0])
    assert abs(q.true_state[5]) < 1e-12  # not applied yet
    q.step([0.0, 0.0, 1.0])
    assert q.true_state[5] > 0


def test_measurement_noise_and_differentiated_velocity_are_seeded() -> None:
    p = QuadrotorParams(position_noise_std_m=0.001, turbulence_std_m_s=0.3)
    a, b = Quadrotor(p, 0.02, 10), Quadrotor(p, 0.02, 10)
    ma = a.reset([0, 0, 1], np.random.default_rng(3))
    mb = b.reset([0, 0, 1], np.random.default_rng(3))
    for _ in range(20):
        ma, mb = a.step([0.1, 0, 0]), b.step([0.1, 0, 0])
    np.testing.assert_array_equal(ma, mb)
    assert abs(ma[0] - a.true_state[0]) < 0.01


def test_plant_refuses_bad_input() -> None:
    with pytest.raises(ConfigurationError, match=r"substeps must be in \[10, 100000\]"):
        Quadrotor(QuadrotorParams(), 0.02, 5)
    q = Quadrotor(QuadrotorParams(), 0.02, 10)
    with pytest.raises(NonFiniteInputError):
        q.step([np.nan, 0, 0])


def test_the_designs_z_model_is_the_simulators_vertical_loop() -> None:
    """Without drag, delay and mass error, and level, the simulator's vertical loop is v̇_z = k_vz (v_z,c − v_z):
    the design's z model, the zero-order hold of it with τ = 1/k_vz, gives the same positions and velocities
    (the default τ = 0.3 s is 1/k_vz to 1e-4: k_vz = 3.333 1/s)."""
    from rampc.design.quadrotor import L1Config, axis_model

    p = _quiet(command_delay_s=0.0, drag_linear_N_s_m=(0.0, 0.0, 0.0), drag_quadratic_N_s2_m2=(0.0, 0.0, 0.0))
    assert L1Config().z_velocity_time_constant_s * p.vertical_velocity_gain_1_s == pytest.approx(1.0, abs=1e-4)
    z = axis_model("z", 0.02, L1Config(z_velocity_time_constant_s=1.0 / p.vertical_velocity_gain_1_s))
    q = Quadrotor(p, 0.02, 10)
    q.reset([0.0, 0.0, 1.0])
    x = np.array([1.0, 0.0])
    rng = np.random.default_rng(4)
    u = 0.0
    for k in range(200):
        if k % 25 == 0:
            u = float(rng.uniform(-1.0, 1.0))
        q.step([0.0, 0.0, u])
        x = z.A @ x + z.b_m * u
        assert q.true_state[4:] == pytest.approx(x, abs=1e-9)  # (the measured velocity is filtered)
    assert np.abs(x[1]) > 0.1
