"""Bounds of the ℓ1 controller: theory (12), (13), (16) and empirical model-error sets Γ."""

from rampc.bounds.theory import (
    IdealDeviationTerms,
    L1BoundsReport,
    h1_coefficient,
    h1_transfer,
    l1_bounds,
    prediction_error_bound,
)

__all__ = [
    "IdealDeviationTerms",
    "L1BoundsReport",
    "h1_coefficient",
    "h1_transfer",
    "l1_bounds",
    "prediction_error_bound",
]
