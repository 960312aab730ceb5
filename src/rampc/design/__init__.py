"""Controller designs and the one builder: :class:`QuadrotorDesign` (the paper's application) and the generic
:class:`ControllerDesign` of any plant made of per-axis ``(A, b_m)`` models."""

from rampc.design.generic import (
    AxisDesign,
    CommandConstraints,
    ControllerDesign,
    MPCDesign,
    adaptive_share_bound,
    ancillary_gain,
    command_stage_constraints,
    discrete_poles,
    outer_mpc,
)
from rampc.design.quadrotor import AxisL1Config, EnvelopeConfig, L1Config, MPCConfig, QuadrotorDesign

__all__ = ["AxisDesign", "AxisL1Config", "CommandConstraints", "ControllerDesign", "EnvelopeConfig", "L1Config",
           "MPCConfig", "MPCDesign", "QuadrotorDesign", "adaptive_share_bound", "ancillary_gain",
           "command_stage_constraints", "discrete_poles", "outer_mpc"]
