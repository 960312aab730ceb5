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
from rampc.adaptive.simulate import L1LoopResult, simulate_l1_paper_plant

__all__ = [
    "AxisModel",
    "L1AdaptiveController",
    "L1Design",
    "L1LoopResult",
    "ParameterBox",
    "bandwidth_scan",
    "design_quantities",
    "g_transfer",
    "input_to_state",
    "simulate_l1_paper_plant",
]
