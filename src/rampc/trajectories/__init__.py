"""Desired trajectories: our set of six tracking trajectories and the obstacle detour.

Fig. 2 of the paper is not in the text, so the six are *our* choice spanning what it suggests (planar
curves, 3-D curves, vertical motion); their parameters are in ``TRAJECTORY_PARAMETERS`` and
``docs/quadrotor.md``. Every trajectory starts from rest: time is warped by a smooth ramp
``ṡ(t) = smoothstep(t / T_ramp)``, so velocity and acceleration start at zero.
"""

from rampc.trajectories.library import (
    TRAJECTORY_NAMES,
    TRAJECTORY_PARAMETERS,
    ObstacleDetour,
    Trajectory,
    make_trajectory,
)
from rampc.trajectories.reference import Reference

__all__ = ["TRAJECTORY_NAMES", "TRAJECTORY_PARAMETERS", "ObstacleDetour", "Reference", "Trajectory",
           "make_trajectory"]
