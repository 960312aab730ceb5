"""One exception hierarchy for rampc.

Every message says what failed, the numbers, where (axis, step, stage, constraint) and what to try.
"""

from __future__ import annotations

import enum


class RampcError(Exception):
    """Base class of every error raised by rampc."""


class ConfigurationError(RampcError, ValueError):
    """A parameter, shape or configuration key is invalid."""


class NonFiniteInputError(RampcError, ValueError):
    """A measurement, reference or parameter contains NaN or inf."""


class DesignConditionError(RampcError, ValueError):
    """A design condition of the paper does not hold (Schur stability, controllability, (6), ...)."""


class SetComputationError(RampcError):
    """A set computation failed or did not converge."""


class EmptyTightenedSetError(SetComputationError):
    """A constraint set tightened by the tube (X ⊖ Z, U ⊖ KZ) is empty."""


class MPCSolveError(RampcError):
    """The MPC's QP solve did not return a usable solution."""

    def __init__(self, message: str, status: SolveStatus | None = None) -> None:
        super().__init__(message)
        self.status = status


class MPCInfeasibleError(MPCSolveError):
    """The MPC problem is infeasible at the current state."""


class ConcurrentUseError(RampcError, RuntimeError):
    """A controller, MPC or ℓ1 controller was called while another thread was inside a call on the same object
    (or on the controller it belongs to): refused, with nothing changed. One object holds one loop's state; give
    each thread its own (``copy.deepcopy``, or build another). Also raised by a copy taken inside one of the
    object's own calls (a callback during its step), or one that waited 10 s for another thread's call to end."""


class SolveStatus(enum.Enum):
    """Outcome of one QP solve (the vocabulary follows common solver practice)."""

    OPTIMAL = "optimal"
    INFEASIBLE = "infeasible"
    ITERATION_LIMIT = "iteration_limit"
    NON_FINITE = "non_finite"
    SOLVER_ERROR = "solver_error"

    @property
    def ok(self) -> bool:
        """True for a verified optimal solution."""
        return self is SolveStatus.OPTIMAL


def check_finite(name: str, value: object, where: str = "") -> None:
    """Raise :class:`NonFiniteInputError` if ``value`` contains NaN or inf."""
    import numpy as np

    arr = np.asarray(value, dtype=float)
    if not np.all(np.isfinite(arr)):
        bad = np.flatnonzero(~np.isfinite(arr.ravel()))
        loc = f" {where}" if where else ""
        raise NonFiniteInputError(
            f"{name}{loc} is not finite at flat index {bad.tolist()[:8]} (values {arr.ravel()[bad][:8].tolist()}); "
            "check the sensor/estimator feeding it. Nothing was updated."
        )
