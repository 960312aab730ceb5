"""The :class:`Plant` protocol: what :func:`rampc.closed_loop.simulate` and
:func:`rampc.bounds.characterize` need of a plant.

A plant has a sample time ``dt`` [s], ``reset(state, rng=None) -> measurement`` and
``step(command) -> measurement``; states and measurements are stacked axis states (the quadrotor's
``[p_x, v_x, p_y, v_y, p_z, v_z]``), a command has one entry per axis. Optional: ``true_state`` (the
unmeasured truth, for metrics) and ``substep_positions`` ``(M, 3)`` (the positions passed through during the
last period, for clearance). Implemented by :class:`~rampc.plants.quadrotor.Quadrotor`,
:class:`~rampc.plants.paper.PaperPlant` and :class:`~rampc.plants.rotorpy.RotorpyQuadrotor`; plants of single
axes are one plant as a :class:`~rampc.plants.stacked.StackedPlant`.
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike

from rampc._inputs import real_array
from rampc.errors import ConfigurationError, check_finite


@runtime_checkable
class Plant(Protocol):
    """What :func:`~rampc.closed_loop.simulate` and :func:`~rampc.bounds.characterize` need of a plant: its
    control period ``dt`` [s], ``reset(state, rng)`` and ``step(command)``, each returning the measurement (the
    stacked state the controllers use). :class:`~rampc.plants.Quadrotor`, :class:`~rampc.plants.PaperPlant`,
    :class:`~rampc.plants.StackedPlant` and ``rampc.plants.rotorpy.RotorpyQuadrotor`` implement it; a plant may
    also offer ``true_state`` and ``saturated_fraction``, which the recorder reports when present."""

    dt: float

    def reset(self, state: ArrayLike, rng: np.random.Generator | None = None) -> Any:
        """Start at ``state`` (with ``rng`` for noise and disturbances); return the first measurement."""
        ...

    def step(self, command: ArrayLike) -> Any:
        """Apply ``command`` for one period ``dt``; return the next measurement."""
        ...


def plant_rng(rng: Any, who: str) -> np.random.Generator:
    """A plant's random generator: ``rng`` when it is a numpy Generator, the seed-0 generator for None."""
    if rng is None:
        return np.random.default_rng(0)
    if not isinstance(rng, np.random.Generator):
        raise ConfigurationError(f"{who}.reset: rng must be a numpy Generator (np.random.default_rng(seed)) or None; "
                                 f"got {type(rng).__name__}")
    return rng


def quadrotor_start(state: ArrayLike, who: str) -> np.ndarray:
    """A quadrotor's start as the stacked ``[p_x, v_x, p_y, v_y, p_z, v_z]``: given as a position (3, at rest) or
    that state (6); anything else, or a non-finite entry, is refused naming ``who``."""
    x = real_array(state, f"{who}.reset state").ravel()
    if x.size == 3:
        x = np.array([x[0], 0.0, x[1], 0.0, x[2], 0.0])
    if x.size != 6:
        raise ConfigurationError(f"{who}.reset: state must be a position (3) or [p_x, v_x, p_y, v_y, p_z, v_z] (6); "
                                 f"got {x.size} entries")
    check_finite(f"{who}.reset state", x)
    return x
