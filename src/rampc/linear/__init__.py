"""Linear tools: discrete LTI systems, discretisation, gains, the ℓ1 norm and the filters C(z)."""

from rampc.linear.filters import LowPassFilter, validate_filter
from rampc.linear.lti import (
    StateSpace,
    controllability_matrix,
    dlqr,
    is_controllable,
    is_schur,
    place_poles,
    reference_gain,
    spectral_radius,
    tf2ss,
    zoh,
)
from rampc.linear.norms import L1NormResult, l1_norm

__all__ = [
    "L1NormResult",
    "LowPassFilter",
    "StateSpace",
    "controllability_matrix",
    "dlqr",
    "is_controllable",
    "is_schur",
    "l1_norm",
    "place_poles",
    "reference_gain",
    "spectral_radius",
    "tf2ss",
    "validate_filter",
    "zoh",
]
