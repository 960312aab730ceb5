"""The truth the controllers do not know: the paper's plant (1), a nonlinear quadrotor, and plants of single axes
stacked into one."""

from rampc.plants.actuators import MotorMixer
from rampc.plants.base import Plant
from rampc.plants.envelope import (
    CommandEnvelope,
    VehicleLimits,
    command_envelope,
    quadrotor_adaptive_share,
    quadrotor_command_rows,
    steady_thrust,
    tube_tightening,
)
from rampc.plants.paper import PaperPlant
from rampc.plants.quadrotor import Quadrotor, QuadrotorParams
from rampc.plants.stacked import StackedPlant

__all__ = ["CommandEnvelope", "MotorMixer", "PaperPlant", "Plant", "Quadrotor", "QuadrotorParams", "StackedPlant",
           "VehicleLimits", "command_envelope", "quadrotor_adaptive_share", "quadrotor_command_rows", "steady_thrust",
           "tube_tightening"]
