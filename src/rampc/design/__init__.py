"""Controller designs and the one builder: :class:`QuadrotorDesign` (the paper's application) and the generic
:class:`ControllerDesign` of any plant made of per-axis ``(A, b_m)`` models."""

from rampc.design.generic import AxisDesign, ControllerDesign, MPCDesign, ancillary_gain, discrete_poles, outer_mpc
from rampc.design.quadrotor import AxisL1Config, L1Config, MPCConfig, QuadrotorDesign

__all__ = ["AxisDesign", "AxisL1Config", "ControllerDesign", "L1Config", "MPCConfig", "MPCDesign", "QuadrotorDesign",
           "ancillary_gain", "discrete_poles", "outer_mpc"]
