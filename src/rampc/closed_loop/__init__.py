"""Composed controllers (RAMPC, AMPC, baselines) and the closed-loop simulation."""

from rampc.closed_loop.controllers import CONTROLLERS, ComposedController, ControlOutput
from rampc.closed_loop.monitor import GammaCheck, GammaMonitor
from rampc.closed_loop.simulate import Cylinder, SimulationResult, simulate

__all__ = ["CONTROLLERS", "ComposedController", "ControlOutput", "Cylinder", "GammaCheck", "GammaMonitor",
           "SimulationResult", "simulate"]
