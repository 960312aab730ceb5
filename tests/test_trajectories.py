"""The reference trajectories: each one's velocity is the time derivative of its position and its acceleration the
derivative of its velocity (through the start-from-rest ramp as well), it starts at rest, and a window past its end
holds the end position at zero velocity."""

from __future__ import annotations

import numpy as np
import pytest

from rampc.trajectories import TRAJECTORY_NAMES, ObstacleDetour, make_trajectory

H = 1e-3  # the step of the central differences in t here (the library's own are in s, with 1e-4)


@pytest.mark.parametrize("name", TRAJECTORY_NAMES)
def test_velocity_and_acceleration_are_the_time_derivatives_through_the_ramp(name: str) -> None:
    tr = make_trajectory(name, 12.0)
    t = np.linspace(0.01, 11.9, 600)  # 100 of them inside the 2 s ramp
    assert np.sum(t < tr.ramp_s) >= 90
    _, v, a = tr.sample(t)
    pp, vp, _ = tr.sample(t + H)
    pm, vm, _ = tr.sample(t - H)
    assert np.allclose(v, (pp - pm) / (2 * H), rtol=0, atol=1e-5)
    assert np.allclose(a, (vp - vm) / (2 * H), rtol=0, atol=1e-4)
    _, v0, a0 = tr.sample(np.array([0.0]))
    assert np.allclose(v0, 0.0, atol=1e-12) and np.allclose(a0, 0.0, atol=1e-6)  # from rest


def test_the_detours_velocity_is_the_time_derivative_of_its_position() -> None:
    tr = ObstacleDetour((0.0, 0.0), 0.9, 0.5, 1.5, 1.0).trajectory()
    t = np.linspace(0.01, tr.duration_s - 0.01, 800)
    _, v, _ = tr.sample(t)
    pp, _, _ = tr.sample(t + H)
    pm, _, _ = tr.sample(t - H)
    assert np.allclose(v, (pp - pm) / (2 * H), rtol=0, atol=1e-4)


@pytest.mark.parametrize("name", ["circle", "helix"])
def test_a_window_past_the_end_holds_the_end_position_at_zero_velocity(name: str) -> None:
    tr = make_trajectory(name, 4.0)
    dt = 0.02
    w = tr.window(190, 20, dt)  # rows at 3.8 … 4.2 s: 10 past the end
    t = (190 + np.arange(21)) * dt
    end = tr.states(np.array([4.0]))[0]
    past = t > 4.0 + 1e-9
    assert past.sum() == 10 and np.abs(end[1::2]).max() > 0.1  # the trajectory still moves at its end
    assert np.allclose(w[past][:, 0::2], end[0::2], rtol=0, atol=1e-12)
    assert np.array_equal(w[past][:, 1::2], np.zeros((10, 3)))
    assert np.allclose(w[~past], tr.states(t[~past]), rtol=0, atol=1e-12)
