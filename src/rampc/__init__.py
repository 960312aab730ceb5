"""rampc: robust adaptive model predictive control.

A discrete-time state-feedback ℓ1 adaptive controller makes an uncertain plant behave close to a linear
ideal model; a tube MPC on that model, with the model error bounded by Γ, keeps the real state safe.
"""

from __future__ import annotations

from rampc.errors import (
    ConcurrentUseError,
    ConfigurationError,
    DesignConditionError,
    EmptyTightenedSetError,
    MPCInfeasibleError,
    MPCSolveError,
    NonFiniteInputError,
    RampcError,
    SetComputationError,
    SolveStatus,
)

__version__ = "0.1.0"

__all__ = [
    "ConcurrentUseError",
    "ConfigurationError",
    "DesignConditionError",
    "EmptyTightenedSetError",
    "L1AdaptiveController",
    "MPCInfeasibleError",
    "MPCSolveError",
    "NominalMPC",
    "NonFiniteInputError",
    "RampcError",
    "SetComputationError",
    "SolveStatus",
    "TubeMPC",
    "__version__",
]


def __getattr__(name: str) -> object:
    # Lazy imports keep `import rampc` cheap and free of import cycles.
    if name == "L1AdaptiveController":
        from rampc.adaptive.controller import L1AdaptiveController

        return L1AdaptiveController
    if name == "TubeMPC":
        from rampc.mpc.tube import TubeMPC

        return TubeMPC
    if name == "NominalMPC":
        from rampc.mpc.nominal import NominalMPC

        return NominalMPC
    raise AttributeError(f"module 'rampc' has no attribute {name!r}")
