"""Actuator authority end to end: the command envelope in the MPC keeps the small quadrotor at +30 % mass in the
air; without it the same runs fall (issue 14's demonstration). The full study (20 obstacle seeds, six
trajectories) is ``-m slow`` and ``rampc authority``."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from cvxpy_reference import lp_support
from rampc.design import CommandConstraints, EnvelopeConfig, QuadrotorDesign, adaptive_share_bound
from rampc.design.generic import command_stage_constraints
from rampc.errors import ConfigurationError, EmptyTightenedSetError
from rampc.experiments.authority import MAX_CONSECUTIVE_FALLBACKS, envelope_config, run_authority, study_configs
from rampc.plants import QuadrotorParams
from rampc.plants.envelope import G, VehicleLimits, command_envelope, quadrotor_adaptive_share, quadrotor_command_rows
from rampc.trajectories import TRAJECTORY_NAMES

GAMMA = (0.0019, 0.0505, 0.0022, 0.0478, 0.0018, 0.0451)


def _check(res: dict, seeds: int, n_traj: int) -> None:
    env, none = res["summary"]["envelope"], res["summary"]["no_envelope"]
    assert env["runs"] == none["runs"] == seeds + n_traj
    # with the envelope: in the air, above z_min, no long fallback runs, collision-free
    assert env["floor_contacts"] == 0 and env["runs_with_z_violation"] == 0 and env["collisions"] == 0
    assert env["longest_fallback_run"] <= MAX_CONSECUTIVE_FALLBACKS and env["passes"]
    # the same runs without it: the vehicle comes down (the failure the envelope prevents)
    assert not none["passes"]
    assert none["floor_contacts"] >= (seeds + n_traj) // 2
    assert none["longest_fallback_run"] > 40


def test_envelope_keeps_the_small_quadrotor_in_the_air_and_its_absence_does_not() -> None:
    """A part of the study: 3 obstacle seeds and two trajectories (the full study, ``-m slow``, measured: with the
    envelope 26/26 runs meet the bar; without it 17/26 reach the floor, and circle, lissajous, zigzag and 3 of
    the 20 obstacle seeds fly without it too)."""
    res = run_authority(seeds=3, trajectories=("rounded_square", "figure_eight"), workers=2)
    _check(res, 3, 2)
    assert res["design"]["tube_tightened_envelope"].startswith("empty")  # stated, not hidden


@pytest.mark.slow
def test_full_authority_study() -> None:
    res = run_authority(seeds=20, trajectories=TRAJECTORY_NAMES, workers=2)
    _check(res, 20, len(TRAJECTORY_NAMES))


def test_defaults_build_no_envelope_and_no_input_limits() -> None:
    c = QuadrotorDesign(gamma=GAMMA).build("rampc")
    assert c.mpc.stage_constraints is None
    assert all(l1.input_limits is None for l1 in c.l1.values())


def test_envelope_rows_are_the_envelope_on_the_ideal_command() -> None:
    """Rows on (x, r) reproduce the envelope evaluated on the ideal command −k_mᵀx + k_g r (and a_z = k_vz (c_z −
    v_z)) minus the adaptive share, for random states and references."""
    v = VehicleLimits.of(QuadrotorParams.small_quadrotor())
    share = (0.3, 0.4, 0.1)
    d = QuadrotorDesign(envelope=EnvelopeConfig(True, 1.3, 0.5, 0.05, share), vehicle=v)
    ctrls = [a.controller() for a in d.axes()]
    sc, used = command_stage_constraints(d.command_constraints(), ctrls, [-3, -2.5, -3, -2.5, 0.2, -1.5],
                                         [3, 2.5, 3, 2.5, 2.8, 1.5])
    np.testing.assert_allclose(used, share)
    env = d.command_envelope()
    rng = np.random.default_rng(4)
    for _ in range(200):
        x = rng.uniform(-1, 1, 6)
        r = rng.uniform(-1, 1, 3)
        c = np.array([-ctrls[i].k_m @ x[2 * i: 2 * i + 2] + ctrls[i].k_g * r[i] for i in range(3)])
        a = np.array([c[0], c[1], v.vertical_velocity_gain_1_s * (c[2] - x[5])])
        margin = np.abs(env.rows) @ np.array([share[0], share[1], v.vertical_velocity_gain_1_s * share[2]])
        np.testing.assert_allclose(sc.residual(x, r), env.rows @ a - (env.b - margin), atol=1e-9)


def test_tube_tightening_of_the_envelope_is_the_support_of_z_in_the_command_direction() -> None:
    """On the default vehicle (thrust-to-weight 2, tilt 25°) with a fifth of the characterised Γ the tube-tightened
    envelope exists (with the full Γ it is empty: Z's velocity width ±0.5 m/s moves the command by more than the
    vehicle has); each row's margin is the LP maximum of the real command's deviation (−k_mᵀ + k_g K) e, e ∈ Z."""
    d = QuadrotorDesign(gamma=tuple(g / 5 for g in GAMMA),
                        envelope=EnvelopeConfig(True, 1.0, 2.0, 0.1, (0.5, 0.5, 0.05)),
                        vehicle=VehicleLimits.of(QuadrotorParams()))
    m = d.build("rampc").mpc
    sc = m.stage_constraints
    assert sc.tighten and m.terminal is not None and m.terminal.certified
    for j, row in enumerate(sc.F + sc.G @ m.K):
        assert m.stage_tightening[j] == pytest.approx(lp_support(m.Z.c, m.Z.G, row), rel=1e-9, abs=1e-12)


def test_adaptive_share_worst_case_and_the_stated_one() -> None:
    d = QuadrotorDesign()
    x_axis = d.axes()[0]
    # Θ × Ξ of x: θ_p ∈ ±0.1, θ_v ∈ [−0.6, 0.2], ξ ∈ ±4 over |p| ≤ 3, |v| ≤ 2.5, first-order C (‖C‖ℓ1 = 1)
    assert adaptive_share_bound(x_axis, [-3, -2.5], [3, 2.5]) == pytest.approx(0.3 + 1.5 + 4.0, rel=1e-6)
    p = QuadrotorParams.small_quadrotor()
    lat_x, lat_y, vz = quadrotor_adaptive_share(p, 1.3, 2.0)
    assert lat_y == lat_x
    assert lat_x == pytest.approx((0.01 * 2 + 0.0013 * 4) / 0.033)
    assert vz == pytest.approx(0.3 * G / p.vertical_velocity_gain_1_s)
    # the worst case uses up the small vehicle's whole envelope: refused with the numbers
    v = VehicleLimits.of(p)
    with pytest.raises(EmptyTightenedSetError, match="adaptive share"):
        QuadrotorDesign(gamma=GAMMA, envelope=EnvelopeConfig(True, 1.3, 0.5, 0.05), vehicle=v).build("rampc")


def test_envelope_config_and_design_refuse_bad_input() -> None:
    with pytest.raises(ConfigurationError, match="torque_reserve"):
        EnvelopeConfig(torque_reserve=1.0)
    with pytest.raises(ConfigurationError, match="adaptive_share"):
        EnvelopeConfig(adaptive_share=(1.0, -1.0, 0.0))
    with pytest.raises(ConfigurationError, match="vehicle"):
        QuadrotorDesign(envelope=EnvelopeConfig(enabled=True))
    with pytest.raises(ConfigurationError, match="adaptive_share"):
        CommandConstraints(np.zeros((1, 3)), np.zeros((1, 6)), [1.0], adaptive_share=(1.0,))
    with pytest.raises(ConfigurationError, match="mass_scale"):
        run_authority(seeds=1, mass_scale=0.9)
    cfgs = study_configs(1.3)
    assert cfgs["envelope"].envelope == envelope_config(cfgs["nominal"], 1.3)
    assert dataclasses.replace(cfgs["no_envelope"], envelope=cfgs["envelope"].envelope) == cfgs["envelope"]
    assert cfgs["no_envelope"].envelope == dataclasses.replace(cfgs["envelope"].envelope, enabled=False)


def test_envelope_rows_of_the_quadrotor() -> None:
    env = command_envelope(1.49, 35.0, mass_scale_max=1.3, vertical_margin_m_s2=0.5, torque_reserve=0.05)
    E, D, d, names = quadrotor_command_rows(env, 3.333)
    np.testing.assert_array_equal(d, env.b)
    assert E.shape == (10, 3) and D.shape == (10, 6) and len(names) == 10
    np.testing.assert_array_equal(D[:8], 0.0)
    assert D[8, 5] == pytest.approx(-3.333) and E[8, 2] == pytest.approx(3.333)
