"""The quadrotor experiments' MPCs, built by the library (:func:`rampc.design.generic.outer_mpc` on the
:func:`~rampc.design.quadrotor.mpc_design` of an :class:`MPCConfig`); kept for the earlier import paths."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from rampc.adaptive.controller import L1AdaptiveController
from rampc.design.generic import outer_mpc
from rampc.design.quadrotor import (
    AXES,
    STATE_NAMES,
    MPCConfig,
    ideal_model,
    mpc_design,
    state_bounds,
    state_constraints,
)
from rampc.mpc.core import LinearMPC
from rampc.sets.zonotope import Zonotope

__all__ = ["STATE_NAMES", "ideal_model", "make_mpc", "state_bounds", "state_constraints"]


def make_mpc(
    kind: str,
    cfg: MPCConfig,
    controllers: Mapping[str, L1AdaptiveController],
    dt: float,
    W: Zonotope | None = None,
    horizon: int | None = None,
    solver: str | None = None,
) -> LinearMPC:
    """``kind`` is ``"tube"`` (needs W, the one-step model-error set, a box) or ``"nominal"``; identical weights."""
    over: dict[str, Any] = {}
    if horizon is not None:
        over["horizon"] = horizon
    if solver is not None:
        over["solver"] = solver
    out: LinearMPC = outer_mpc(kind, mpc_design(cfg), [controllers[a] for a in AXES], W, **over)
    return out
