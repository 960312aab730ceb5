from __future__ import annotations

import numpy as np

from rampc.experiments.axes import axis_controllers
from rampc.experiments.config import ScenarioConfig
from rampc.experiments.mpc_setup import make_mpc
from rampc.sets import Zonotope

CFG = ScenarioConfig()
CTRLS = axis_controllers(CFG.dt, CFG.l1)
W_DEFAULT = Zonotope.box([0.002, 0.03] * 3)


def quad_mpc(kind: str, horizon: int = 12, **kw):
    import dataclasses

    mcfg = dataclasses.replace(CFG.mpc, **kw) if kw else CFG.mpc
    return make_mpc(kind, mcfg, CTRLS, CFG.dt, W=W_DEFAULT if kind == "tube" else None, horizon=horizon)


def circle_window(k: int, N: int, dt: float = 0.02, radius: float = 1.0, speed: float = 1.0) -> np.ndarray:
    t = (k + np.arange(N + 1)) * dt
    w = speed / radius
    return np.stack(
        [radius * np.cos(w * t), -radius * w * np.sin(w * t), radius * np.sin(w * t), radius * w * np.cos(w * t),
         1.0 + 0 * t, 0 * t], axis=1,
    )


def obstacle_halfplanes(ref: np.ndarray, center=(0.0, 0.0), radius: float = 0.9) -> tuple[np.ndarray, np.ndarray]:
    """Half-planes n_iᵀ p ≥ radius + n_iᵀ c, written as a_iᵀ x ≤ b_i with a_i = −n_i."""
    d = ref[:, [0, 2]] - np.asarray(center)
    n = d / np.linalg.norm(d, axis=1, keepdims=True)
    a = np.zeros((ref.shape[0], 6))
    a[:, 0], a[:, 2] = -n[:, 0], -n[:, 1]
    b = -(radius + n @ np.asarray(center))
    return a, b
