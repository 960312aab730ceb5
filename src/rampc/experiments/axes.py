"""The quadrotor's per-axis models and ℓ1 controllers; they live in :mod:`rampc.design.quadrotor` (the library
layer) and are re-exported here for the experiments' earlier import paths."""

from rampc.design.quadrotor import AXES, axis_controller, axis_controllers, axis_design, axis_gain, axis_model

__all__ = ["AXES", "axis_controller", "axis_controllers", "axis_design", "axis_gain", "axis_model"]
