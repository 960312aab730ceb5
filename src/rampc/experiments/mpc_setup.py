"""The MPCs of the quadrotor experiments, built from a :class:`ScenarioConfig` and the ℓ1 ideal models.

All axes are solved in one problem: block-diagonal dynamics ``x = [p_x, v_x, p_y, v_y, p_z, v_z]``,
inputs ``u = [r_x, r_y, r_z]`` (the ℓ1 references), coupled only through constraints (the obstacle's
half-planes). The ancillary gain K is placed per axis at ``ω(−ζ ± j√(1−ζ²))`` (continuous-time equivalent).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
import scipy.linalg as sla

from rampc.adaptive.controller import L1AdaptiveController
from rampc.experiments.axes import AXES
from rampc.experiments.config import MPCConfig
from rampc.linear.lti import Array, place_poles
from rampc.mpc.core import LinearMPC
from rampc.mpc.nominal import NominalMPC
from rampc.mpc.tube import TubeMPC
from rampc.sets.polytope import HPolytope
from rampc.sets.zonotope import Zonotope

STATE_NAMES = ("p_x [m]", "v_x [m/s]", "p_y [m]", "v_y [m/s]", "p_z [m]", "v_z [m/s]")


def ideal_model(controllers: Mapping[str, L1AdaptiveController]) -> tuple[Array, Array]:
    """Block-diagonal ``(A, B)`` of the ideal models (15) of the three axes."""
    mats = [controllers[a].ideal_model for a in AXES]
    return sla.block_diag(*[m[0] for m in mats]), sla.block_diag(*[m[1] for m in mats])


def ancillary_gain(A: Array, B: Array, cfg: MPCConfig, dt: float) -> Array:
    """Per-axis pole placement of ``A + B K`` (K block diagonal)."""
    w, zeta = cfg.ancillary_frequency_rad_s, cfg.ancillary_damping
    root = np.sqrt(max(0.0, 1 - zeta**2))
    poles = np.exp(w * np.array([-zeta + 1j * root, -zeta - 1j * root]) * dt)
    if root == 0.0:
        poles = np.exp(w * np.array([-1.0, -1.1]) * dt)
    K = np.zeros((B.shape[1], A.shape[0]))
    for i in range(B.shape[1]):
        idx = slice(2 * i, 2 * i + 2)
        K[i, idx] = -place_poles(A[idx, idx], B[idx, i], poles)
    return K


def state_constraints(cfg: MPCConfig) -> tuple[HPolytope, list[str]]:
    lo = np.empty(6)
    hi = np.empty(6)
    for i in range(3):
        lo[2 * i], hi[2 * i] = cfg.position_min_m[i], cfg.position_max_m[i]
        lo[2 * i + 1], hi[2 * i + 1] = -cfg.velocity_max_m_s[i], cfg.velocity_max_m_s[i]
    X = HPolytope.box(lo, hi)
    names = [f"{n} ≤ {hi[i]:.4g}" for i, n in enumerate(STATE_NAMES)] + [
        f"{n} ≥ {lo[i]:.4g}" for i, n in enumerate(STATE_NAMES)
    ]
    return X, names


def make_mpc(
    kind: str,
    cfg: MPCConfig,
    controllers: Mapping[str, L1AdaptiveController],
    dt: float,
    W: Zonotope | None = None,
    horizon: int | None = None,
    solver: str | None = None,
) -> LinearMPC:
    """``kind`` is ``"tube"`` (needs W, the one-step model-error set) or ``"nominal"``; identical weights."""
    A, B = ideal_model(controllers)
    N = horizon or cfg.horizon
    Q = cfg.q * np.eye(6)
    R = cfg.r * np.eye(3)
    P: Array | str = "dare" if cfg.terminal == "dare" else cfg.p * np.eye(6)
    X, names = state_constraints(cfg)
    K = ancillary_gain(A, B, cfg, dt)
    common: dict[str, Any] = dict(
        P=P, state_constraints=X, constraint_names=names, input_lower=np.array(cfg.input_min_m),
        input_upper=np.array(cfg.input_max_m), K=K, solver=solver or cfg.solver, on_failure=cfg.on_failure,
    )
    if kind == "tube":
        if W is None:
            raise ValueError("the tube MPC needs W")
        return TubeMPC(
            A, B, Q, R, N, W=W, mrpi_epsilon=cfg.mrpi_epsilon, max_generators=cfg.mrpi_max_generators or None,
            terminal_set=cfg.terminal_set, terminal_lambda=cfg.terminal_lambda, **common
        )
    if kind == "nominal":
        return NominalMPC(A, B, Q, R, N, **common)
    raise ValueError(f"unknown MPC kind {kind!r}")
