"""The truth the controllers do not know: the paper's plant (1) and a nonlinear quadrotor."""

from rampc.plants.paper import PaperPlant
from rampc.plants.quadrotor import Quadrotor, QuadrotorParams

__all__ = ["PaperPlant", "Quadrotor", "QuadrotorParams"]
