from __future__ import annotations

import numpy as np
import pytest
from hypothesis import settings

settings.register_profile("ci", max_examples=60, deadline=None)
settings.load_profile("ci")


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)


def double_integrator(dt: float = 0.02):
    from rampc.adaptive import AxisModel

    A = np.array([[1.0, dt], [0.0, 1.0]])
    b = np.array([dt**2 / 2, dt])
    return AxisModel(A, b, np.array([1.0, 0.0]), dt, "x")


def make_controller(bandwidth: float = 20.0, box=None, dt: float = 0.02, **kw):
    from rampc.adaptive import L1AdaptiveController, ParameterBox
    from rampc.linear import LowPassFilter, place_poles

    m = double_integrator(dt)
    km = place_poles(m.A, m.b_m, np.exp(np.array([-3 + 2j, -3 - 2j]) * dt))
    box = box or ParameterBox([-0.05, -0.6], [0.05, 0.1], -2.5, 2.5)
    return L1AdaptiveController(m, km, LowPassFilter(bandwidth, dt), box, **kw)
