"""The quadrotor's per-axis models and ℓ1 controllers built from a :class:`ScenarioConfig`.

x, y: double integrator with commanded acceleration, state ``[p, v]`` ([m], [m/s]), input [m/s²];
z: commanded vertical velocity through a first-order loop of time constant τ, input [m/s].
"""

from __future__ import annotations

import numpy as np

from rampc.adaptive.controller import L1AdaptiveController
from rampc.adaptive.params import AxisModel, ParameterBox
from rampc.experiments.config import AxisL1Config, L1Config
from rampc.linear.filters import LowPassFilter
from rampc.linear.lti import place_poles, zoh

AXES = ("x", "y", "z")


def axis_model(name: str, dt: float, l1: L1Config) -> AxisModel:
    if name in ("x", "y"):
        Ac = np.array([[0.0, 1.0], [0.0, 0.0]])
        Bc = np.array([[0.0], [1.0]])
    elif name == "z":
        tau = l1.z_velocity_time_constant_s
        Ac = np.array([[0.0, 1.0], [0.0, -1.0 / tau]])
        Bc = np.array([[0.0], [1.0 / tau]])
    else:
        raise ValueError(f"unknown axis {name!r}; expected one of {AXES}")
    A, B = zoh(Ac, Bc, dt)
    return AxisModel(A, B[:, 0], np.array([1.0, 0.0]), dt, name, (f"p_{name} [m]", f"v_{name} [m/s]"))


def axis_gain(model: AxisModel, cfg: AxisL1Config) -> np.ndarray:
    w, zeta = cfg.pole_frequency_rad_s, cfg.pole_damping
    s = w * np.array([-zeta + 1j * np.sqrt(1 - zeta**2), -zeta - 1j * np.sqrt(1 - zeta**2)])
    return place_poles(model.A, model.b_m, np.exp(s * model.dt))


def axis_controller(name: str, dt: float, l1: L1Config) -> L1AdaptiveController:
    cfg = l1.axis(name)
    model = axis_model(name, dt, l1)
    return L1AdaptiveController(
        model,
        axis_gain(model, cfg),
        LowPassFilter(cfg.filter_bandwidth_rad_s, dt, cfg.filter_order),
        ParameterBox(np.asarray(cfg.theta_min), np.asarray(cfg.theta_max), cfg.xi_min, cfg.xi_max),
        adaptation_gain=cfg.adaptation_gain,
    )


def axis_controllers(dt: float, l1: L1Config) -> dict[str, L1AdaptiveController]:
    return {a: axis_controller(a, dt, l1) for a in AXES}
