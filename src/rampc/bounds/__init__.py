"""Bounds of the ℓ1 controller: theory (12), (13), (16) and empirical model-error sets Γ."""

from rampc.bounds.characterize import (
    Characterization,
    CharacterizationPlan,
    StepTest,
    SumOfSines,
    characterize,
    flight_residual_box,
)
from rampc.bounds.empirical import GammaBox, coverage_statement, deviation_box, residual_box
from rampc.bounds.theory import (
    IdealDeviationTerms,
    L1BoundsReport,
    free_response_sup,
    h1_coefficient,
    h1_transfer,
    l1_bounds,
    lyapunov_lambda_min,
    prediction_error_bound,
)

__all__ = [
    "Characterization",
    "CharacterizationPlan",
    "GammaBox",
    "IdealDeviationTerms",
    "L1BoundsReport",
    "StepTest",
    "SumOfSines",
    "characterize",
    "coverage_statement",
    "deviation_box",
    "flight_residual_box",
    "free_response_sup",
    "h1_coefficient",
    "h1_transfer",
    "l1_bounds",
    "lyapunov_lambda_min",
    "prediction_error_bound",
    "residual_box",
]
