"""The truth the controllers do not know: the paper's plant (1) and a nonlinear quadrotor."""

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

__all__ = ["CommandEnvelope", "MotorMixer", "PaperPlant", "Plant", "Quadrotor", "QuadrotorParams", "VehicleLimits",
           "command_envelope", "quadrotor_adaptive_share", "quadrotor_command_rows", "steady_thrust",
           "tube_tightening"]
