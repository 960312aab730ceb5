"""Building blocks of the experiments from a :class:`ScenarioConfig`: the plant under a run's conditions
(the project's quadrotor or rotorpy's), the controllers (through :class:`rampc.design.QuadrotorDesign`), the
obstacle task."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np

from rampc.closed_loop.controllers import ComposedController
from rampc.closed_loop.obstacles import Cylinder
from rampc.design.quadrotor import QuadrotorDesign
from rampc.errors import ConfigurationError
from rampc.experiments.config import PlantConfig, ScenarioConfig
from rampc.experiments.mpc_setup import state_constraints
from rampc.linear.lti import Array
from rampc.plants.base import Plant
from rampc.plants.quadrotor import Quadrotor
from rampc.sets.zonotope import Zonotope
from rampc.trajectories.library import ObstacleDetour


@dataclass(frozen=True)
class Conditions:
    """The conditions of one run, whichever plant: the true mass as a multiple of the nominal mass (None: the
    configured plant's), the mean wind [m/s] and the turbulence intensity [m/s] (None: the configured)."""

    mass_scale: float | None = None
    wind_mean_m_s: tuple[float, float, float] | None = None
    turbulence_std_m_s: float | None = None

    def wind_changes(self) -> dict[str, Any]:
        """The wind keys to replace in a plant's parameters (the same names for every plant)."""
        out: dict[str, Any] = {}
        if self.wind_mean_m_s is not None:
            out["wind_mean_m_s"] = tuple(self.wind_mean_m_s)
        if self.turbulence_std_m_s is not None:
            out["turbulence_std_m_s"] = self.turbulence_std_m_s
        return out


PLANTS = ("quadrotor", "rotorpy")


def make_plant(cfg: ScenarioConfig, conditions: Conditions | PlantConfig | None = None) -> Plant:
    """The configured plant (``cfg.plant_model``) under ``conditions`` (a :class:`Conditions`, or for the
    project's quadrotor its full :class:`PlantConfig`)."""
    if isinstance(conditions, PlantConfig):
        if cfg.plant_model != "quadrotor":
            raise ConfigurationError(f"a PlantConfig describes the project's quadrotor; plant_model is "
                                     f"{cfg.plant_model!r}")
        return Quadrotor(conditions, cfg.dt, cfg.integration_substeps)
    c = conditions or Conditions()
    if cfg.plant_model == "quadrotor":
        pc = cfg.plant
        changes = c.wind_changes()
        if c.mass_scale is not None:
            changes["mass_kg"] = pc.nominal_mass_kg * c.mass_scale
        return Quadrotor(dataclasses.replace(pc, **changes), cfg.dt, cfg.integration_substeps)
    if cfg.plant_model == "rotorpy":
        from rampc.plants.rotorpy import RotorpyQuadrotor

        rchanges = c.wind_changes()
        if c.mass_scale is not None:
            rchanges["mass_scale"] = c.mass_scale
        return RotorpyQuadrotor(dataclasses.replace(cfg.rotorpy, **rchanges), cfg.dt)
    raise ConfigurationError(f"unknown plant {cfg.plant_model!r}; valid: {list(PLANTS)}")


def condition_description(cfg: ScenarioConfig, c: Conditions) -> dict[str, Any]:
    """What a report states about the plant of a run."""
    if cfg.plant_model == "rotorpy":
        rp = cfg.rotorpy
        scale = rp.mass_scale if c.mass_scale is None else c.mass_scale
        return {"plant": "rotorpy", "vehicle": rp.vehicle, "mass_scale": scale,
                "wind_mean_m_s": list(c.wind_mean_m_s or rp.wind_mean_m_s),
                "wind_speed_m_s": round(float(np.linalg.norm(c.wind_mean_m_s or rp.wind_mean_m_s)), 9),
                "turbulence_std_m_s": rp.turbulence_std_m_s if c.turbulence_std_m_s is None else c.turbulence_std_m_s,
                "wind_model": rp.wind_model}
    pc = cfg.plant
    wind = round(float(np.linalg.norm(c.wind_mean_m_s or pc.wind_mean_m_s)), 9)
    return {"plant": "quadrotor", "wind_speed_m_s": wind,
            "turbulence_std_m_s": pc.turbulence_std_m_s if c.turbulence_std_m_s is None else c.turbulence_std_m_s,
            "mass_kg": pc.mass_kg if c.mass_scale is None else pc.nominal_mass_kg * c.mass_scale,
            "nominal_mass_kg": pc.nominal_mass_kg}


def make_controller(name: str, cfg: ScenarioConfig, W: Zonotope | None) -> ComposedController:
    """A fresh controller through the library's builder (:class:`rampc.design.QuadrotorDesign`): ``rampc`` and
    ``ampc`` share every weight and constraint; only the MPC differs. ``W`` is Γ (needed for ``rampc``)."""
    return QuadrotorDesign.from_scenario(cfg, W).build(name)


def x_bounds(cfg: ScenarioConfig) -> tuple[Array, Array]:
    X, _ = state_constraints(cfg.mpc)
    return -X.g[6:], X.g[:6]


def obstacle_task(cfg: ScenarioConfig) -> tuple[ObstacleDetour, Cylinder]:
    o = cfg.obstacle
    det = ObstacleDetour(o.center_m, o.path_radius_m, o.speed_m_s, o.approach_m, o.altitude_m)
    return det, Cylinder(o.center_m, o.radius_m, o.vehicle_radius_m)


def obstacle_conditions(cfg: ScenarioConfig, seed: int) -> Conditions:
    """The plant conditions of one obstacle run: wind of the configured speed from a seeded direction,
    turbulence; the configured mass."""
    rng = np.random.default_rng([cfg.seed, seed, 7])
    psi = rng.uniform(0, 2 * np.pi)
    w = cfg.obstacle.wind_speed_m_s
    return Conditions(None, (w * float(np.cos(psi)), w * float(np.sin(psi)), 0.0), cfg.obstacle.turbulence_std_m_s)


DISTURBED = {"mass_factor": 1.3, "wind_m_s": 3.0}


def disturbed_conditions() -> Conditions:
    """+30 % mass and a 3 m/s constant wind (along +x): the adaptation check of the report."""
    return Conditions(DISTURBED["mass_factor"], (DISTURBED["wind_m_s"], 0.0, 0.0), None)
