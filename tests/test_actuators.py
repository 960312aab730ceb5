"""Actuator authority: the motor mixer, the small quadrotor, the command envelope and its tube tightening."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cvxpy_reference import lp_support
from rampc.errors import ConfigurationError
from rampc.plants import Quadrotor, QuadrotorParams
from rampc.plants.actuators import MotorMixer
from rampc.plants.envelope import G, command_envelope, steady_thrust, tube_tightening


@pytest.mark.parametrize("policy", ["proportional", "vertical_priority"])
def test_mixer_allocates_within_limits_and_exactly_when_it_can(policy: str) -> None:
    rng = np.random.default_rng(3)
    mx = MotorMixer(0.046, 0.12, policy)
    for _ in range(2000):
        T = rng.uniform(-0.1, 0.6)
        tp, tt = rng.normal(0, 2e-3, 2)
        f, sat = mx.allocate(T, tp, tt)
        assert all(0.0 <= v <= mx.f_max_N + 1e-15 for v in f)
        if mx.fits(T, tp, tt):
            assert not sat
            np.testing.assert_allclose(mx.wrench(f), (T, tp, tt), atol=1e-15)
        else:
            assert sat
            if policy == "vertical_priority" and 0 <= T <= 4 * mx.f_max_N:
                assert mx.wrench(f)[0] == pytest.approx(T, abs=1e-12)  # the collective thrust is kept
    with pytest.raises(ConfigurationError, match="policy"):
        MotorMixer(0.05, 0.1, "yaw_first")


def test_small_quadrotor_sinks_with_extra_mass_and_saturates_under_load() -> None:
    """The nominal-mass autopilot lets a +30 % heavier vehicle sink (what the ℓ1 layer must compensate); a
    lateral demand of 6 m/s² (tilt limit 35°: 6.87) saturates its motors — it needs 1.3 · √(1 + (6/g)²) = 1.52 of
    its nominal weight, the motors give 1.49 — not those of the vehicle at its nominal mass (1.17)."""
    out = {}
    for scale in (1.0, 1.3):
        p = Quadrotor(QuadrotorParams.small_quadrotor(scale, position_noise_std_m=0.0), 0.02)
        p.reset([0.0, 0.0, 1.0])
        for _ in range(50):
            p.step([0.0, 0.0, 0.0])
        sink = 1.0 - p.true_state[4]
        p.reset([0.0, 0.0, 1.0])
        sat = []
        for _ in range(100):
            p.step([6.0, 0.0, 0.0])
            sat.append(p.saturated_fraction)
        out[scale] = (sink, float(np.mean(sat)))
    assert abs(out[1.0][0]) < 1e-3 and out[1.0][1] == 0.0
    assert out[1.3][0] > 0.3 and out[1.3][1] > 0.3


def test_envelope_commands_are_achievable_without_saturation() -> None:
    """For random limits: every command inside the envelope, with attitude torques up to the reserve, is
    achieved by the mixer without saturation (steady flight at the tilt set-point)."""
    rng = np.random.default_rng(11)
    checked = 0
    for _ in range(60):
        tw = rng.uniform(1.15, 3.0)
        tilt = rng.uniform(15.0, 45.0)
        scale = rng.uniform(1.0, max(1.0, min(1.3, 0.8 * tw)))
        rho = rng.uniform(0.0, 0.3)
        try:
            env = command_envelope(tw, tilt, mass_scale_max=scale, vertical_margin_m_s2=rng.uniform(0, 1.5),
                                   torque_reserve=rho)
        except ConfigurationError:
            continue  # no authority left at these limits: refused, checked below
        m_nom = 0.033
        mx = MotorMixer(0.046, tw * m_nom * G / 4, "proportional")
        assert env.a_h_max <= G * math.tan(math.radians(tilt)) + 1e-12
        for _ in range(200):
            a = rng.uniform([-env.a_h_max, -env.a_h_max, env.a_z_min], [env.a_h_max, env.a_h_max, env.a_z_max])
            if not env.contains(a):
                continue
            T = steady_thrust(a, m_nom)
            share = min(rho * mx.f_max_N, T / 4) * rng.uniform(0, 1)  # per-motor torque share within the reserve
            w = rng.uniform(0, 1)
            tp, tt = 4 * mx.d * share * w, 4 * mx.d * share * (1 - w) * rng.choice([-1, 1])
            assert mx.fits(T, tp, tt, tol=1e-12), (tw, tilt, scale, rho, a)
            checked += 1
    assert checked > 2000
    with pytest.raises(ConfigurationError, match="no horizontal authority"):
        command_envelope(1.15, 35.0, mass_scale_max=1.3)  # the small quadrotor at +30 %: nothing left


def test_envelope_is_not_needlessly_small() -> None:
    env = command_envelope(1.49, 60.0, mass_scale_max=1.0, vertical_margin_m_s2=1.0, torque_reserve=0.0)
    # on the disc's boundary at the largest vertical demand the budget is used exactly
    assert steady_thrust([env.a_h_max, 0.0, env.a_z_max], 1.0) == pytest.approx(1.49 * G, rel=1e-12)
    assert env.contains([env.a_h_max * math.cos(math.pi / 8), 0.0, 0.0])
    assert not env.contains([env.a_h_max * 1.01, 0.0, 0.0])


def test_tube_tightening_is_the_support_of_z() -> None:
    rng = np.random.default_rng(5)
    for _ in range(30):
        n, p = 6, rng.integers(6, 20)
        Gz = rng.normal(0, 0.1, (n, p))
        c = rng.normal(0, 0.01, n)
        rows = rng.normal(0, 1, (4, n))
        h = tube_tightening(rows, Gz, c)
        for j in range(4):
            assert h[j] == pytest.approx(lp_support(c, Gz, rows[j]), rel=1e-9, abs=1e-12)


def test_runs_report_saturation_and_the_longest_fallback_run() -> None:
    import dataclasses

    from rampc.closed_loop import simulate
    from rampc.design import QuadrotorDesign
    from rampc.trajectories import make_trajectory

    c = QuadrotorDesign().build("l1_only")
    traj = make_trajectory("circle", 3.0)
    r = simulate(c, Quadrotor(QuadrotorParams.small_quadrotor(1.3), 0.02), traj, np.random.default_rng(0))
    m = r.metrics()
    assert 0.0 <= m["motor_saturation_fraction"] <= 1.0 and m["longest_fallback_run"] == 0
    ideal = simulate(c, Quadrotor(QuadrotorParams(), 0.02), traj, np.random.default_rng(0)).metrics()
    assert "motor_saturation_fraction" not in ideal  # ideal actuators: nothing to report
    fb = np.zeros(r.t.size, dtype=bool)
    fb[[3, 4, 5, 10, 20, 21]] = True
    assert dataclasses.replace(r, fallback=fb).metrics()["longest_fallback_run"] == 3
