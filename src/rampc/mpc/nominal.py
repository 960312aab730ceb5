"""Nominal MPC: the tube MPC's cost, weights and constraints with x_0 fixed to the measured state and no
tightening (the MPC of the paper's "adaptive MPC")."""

from __future__ import annotations

from typing import Any

from numpy.typing import ArrayLike

from rampc.mpc.core import LinearMPC


class NominalMPC(LinearMPC):
    """Nominal MPC: the tube MPC's cost, weights and constraints with ``x_0`` fixed to the measured state and no
    tightening (the MPC of the paper's "adaptive MPC").

    Parameters
    ----------
    A, B : array_like
        The model ``x+ = A x + B u``.
    Q, R : array_like
        Stage weights.
    horizon : int
        N ≥ 1.

    Other Parameters
    ----------------
    **kwargs
        Every keyword of :class:`~rampc.mpc.LinearMPC` (``K`` is used only by the ``"ancillary"`` fallback;
        ``Z`` and ``W`` are ignored).
    """

    tube = False

    def __init__(self, A: ArrayLike, B: ArrayLike, Q: ArrayLike, R: ArrayLike, horizon: int, **kwargs: Any) -> None:
        kwargs.pop("Z", None)
        kwargs.pop("W", None)
        super().__init__(A, B, Q, R, horizon, **kwargs)
