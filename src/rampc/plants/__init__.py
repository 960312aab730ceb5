"""The truth the controllers do not know: the paper's plant (1) and a nonlinear quadrotor."""

from rampc.plants.paper import PaperPlant

__all__ = ["PaperPlant"]
