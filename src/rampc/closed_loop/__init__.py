"""Composed controllers (RAMPC, AMPC, baselines), obstacles, the closed-loop simulation and its recorder."""

from rampc.closed_loop.controllers import CONTROLLERS, Command, ComposedController, ControlOutput, RateMismatchError
from rampc.closed_loop.monitor import GammaCheck, GammaMonitor
from rampc.closed_loop.obstacles import Cylinder, CylinderGenerator, HalfplaneGenerator, cylinder_generator
from rampc.closed_loop.simulate import Recorder, SimulationResult, simulate

__all__ = ["CONTROLLERS", "Command", "ComposedController", "ControlOutput", "Cylinder", "CylinderGenerator",
           "GammaCheck", "GammaMonitor", "HalfplaneGenerator", "RateMismatchError", "Recorder", "SimulationResult",
           "cylinder_generator", "simulate"]
