"""The discrete-time state-feedback ℓ1 adaptive controller (Section III-A of the paper)."""

from rampc.adaptive.controller import (
    L1AdaptiveController,
    L1Design,
    bandwidth_scan,
    design_quantities,
    g_transfer,
    input_to_state,
)
from rampc.adaptive.params import AxisModel, ParameterBox

__all__ = [
    "AxisModel",
    "L1AdaptiveController",
    "L1Design",
    "ParameterBox",
    "bandwidth_scan",
    "design_quantities",
    "g_transfer",
    "input_to_state",
]
