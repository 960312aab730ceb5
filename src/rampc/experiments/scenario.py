"""Building blocks of the quadrotor experiments from a :class:`ScenarioConfig`."""

from __future__ import annotations

import dataclasses

import numpy as np

from rampc.closed_loop.controllers import ComposedController
from rampc.closed_loop.simulate import Cylinder
from rampc.experiments.axes import axis_controllers
from rampc.experiments.config import PlantConfig, ScenarioConfig
from rampc.experiments.mpc_setup import make_mpc, state_constraints
from rampc.linear.lti import Array
from rampc.plants.quadrotor import Quadrotor
from rampc.sets.zonotope import Zonotope
from rampc.trajectories.library import ObstacleDetour


def make_plant(cfg: ScenarioConfig, plant: PlantConfig | None = None) -> Quadrotor:
    return Quadrotor(plant or cfg.plant, cfg.dt, cfg.integration_substeps)


def make_controller(name: str, cfg: ScenarioConfig, W: Zonotope | None) -> ComposedController:
    """A fresh controller: ``rampc`` and ``ampc`` share every weight and constraint; only the MPC differs."""
    l1 = axis_controllers(cfg.dt, cfg.l1)
    if name == "rampc":
        gamma = None if W is None else W.interval_hull()[1] - W.c  # Γ half-widths: monitored every step
        return ComposedController(name, l1, make_mpc("tube", cfg.mpc, l1, cfg.dt, W=W), adaptive=True, gamma=gamma)
    if name == "ampc":
        return ComposedController(name, l1, make_mpc("nominal", cfg.mpc, l1, cfg.dt), adaptive=True)
    if name == "l1_only":
        return ComposedController(name, l1, None, adaptive=True)
    if name == "mpc_no_l1":
        return ComposedController(name, l1, make_mpc("nominal", cfg.mpc, l1, cfg.dt), adaptive=False)
    return ComposedController(name, l1, None, adaptive=True)  # raises: unknown name


def x_bounds(cfg: ScenarioConfig) -> tuple[Array, Array]:
    X, _ = state_constraints(cfg.mpc)
    return -X.g[6:], X.g[:6]


def obstacle_task(cfg: ScenarioConfig) -> tuple[ObstacleDetour, Cylinder]:
    o = cfg.obstacle
    det = ObstacleDetour(o.center_m, o.path_radius_m, o.speed_m_s, o.approach_m, o.altitude_m)
    return det, Cylinder(o.center_m, o.radius_m, o.vehicle_radius_m)


def obstacle_plant_config(cfg: ScenarioConfig, seed: int) -> PlantConfig:
    """The plant of one obstacle run: wind of the configured speed from a seeded direction, turbulence."""
    rng = np.random.default_rng([cfg.seed, seed, 7])
    psi = rng.uniform(0, 2 * np.pi)
    w = cfg.obstacle.wind_speed_m_s
    return dataclasses.replace(
        cfg.plant,
        wind_mean_m_s=(w * float(np.cos(psi)), w * float(np.sin(psi)), 0.0),
        turbulence_std_m_s=cfg.obstacle.turbulence_std_m_s,
    )
