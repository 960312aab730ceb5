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


def two_axes(dt: float = 0.02):
    """Two 2-state AxisDesigns in the form (1) (``from_continuous``): a double integrator "x" and a damped "y"
    (pole 0.5 rad/s), each with the box θ ∈ [−0.05, 0.05] × [−0.6, 0.1], ξ ∈ [−2.5, 2.5] and C(z) at 20 rad/s."""
    from rampc.design import AxisDesign

    kw = dict(filter_bandwidth_rad_s=20.0, theta_min=[-0.05, -0.6], theta_max=[0.05, 0.1], xi_min=-2.5, xi_max=2.5)
    return (AxisDesign.from_continuous("x", [[0, 1], [0, 0]], [[0], [1]], dt, pole_frequency_rad_s=3.0,
                                       pole_damping=0.8, **kw),
            AxisDesign.from_continuous("y", [[0, 1], [0, -0.5]], [[0], [1]], dt, pole_frequency_rad_s=4.0,
                                       pole_damping=0.9, **kw))


def integrator_axis(n: int, order: int, **kw):
    """An ℓ1 axis of ``n`` states (a chain of integrators; n = 1: a velocity axis) with a C(z) of ``order``."""
    from rampc.adaptive import AxisModel, L1AdaptiveController, ParameterBox
    from rampc.linear import LowPassFilter, place_poles

    dt = 0.02
    Ac = np.zeros((n, n))
    for i in range(n - 1):
        Ac[i, i + 1] = 1.0
    bc = np.zeros(n)
    bc[-1] = 1.0
    import scipy.linalg as sla

    M = sla.expm(np.block([[Ac, bc[:, None]], [np.zeros((1, n + 1))]]) * dt)
    A, b = M[:n, :n], M[:n, n]
    model = AxisModel(A, b, np.eye(n)[0], dt, "axis")
    km = place_poles(A, b, np.exp(-np.linspace(2.0, 4.0, n) * dt))
    box = ParameterBox([-0.05] * n, [0.05] * n, -2.5, 2.5)
    return L1AdaptiveController(model, km, LowPassFilter(20.0, dt, order), box, require_condition=False, **kw)


def impulse_response(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, T: int) -> np.ndarray:
    """Markov parameters g(0) = D, g(k) = C A^(k−1) B, k < T: (T, p, m), by plain recursion (a test's own ℓ1
    norms, independent of rampc.linear.l1_norm)."""
    g = np.empty((T, C.shape[0], B.shape[1]))
    g[0] = D
    S = B.copy()
    for k in range(1, T):
        g[k] = C @ S
        S = A @ S
    return g


def l1_of_impulse(g: np.ndarray) -> float:
    """The ℓ1 norm of an impulse response ``g`` (T, p, m): max over outputs of Σ_k Σ_inputs |g|."""
    return float(np.abs(g).sum(axis=(0, 2)).max())
