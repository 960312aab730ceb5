"""The quadrotor scenario configuration: defaults embedded, every value overridable from TOML.

Units are in the names. The per-axis ℓ1 designs and the choice of Θ, Ξ are documented in
``docs/quadrotor.md``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np

from rampc.config import check_field_types, from_dict, load_toml, merge, to_dict
from rampc.design.checks import (  # noqa: F401  (re-exported: the limits are part of the config's API)
    MAX_DURATION_S,
    MAX_HORIZON,
    MAX_RATE_HZ,
    MAX_SUBSTEPS,
    _at_most,
    _positive,
)
from rampc.design.quadrotor import EnvelopeConfig, L1Config, MPCConfig
from rampc.errors import ConfigurationError
from rampc.plants.quadrotor import MAX_DT_S, MAX_RK4_SUBSTEPS, QuadrotorParams
from rampc.plants.rotorpy import RotorpyParams

# The nonlinear quadrotor (the truth): one dataclass, validated at construction, shared with the plant.
PlantConfig = QuadrotorParams
RotorpyConfig = RotorpyParams


@dataclass(frozen=True)
class GammaConfig:
    """Characterisation of the model error Γ (step responses and one-step residuals)."""

    method: Literal["residual", "step"] = "residual"
    margin: float = 1.2
    step_amplitudes_m: tuple[float, ...] = (0.25, 0.5, 1.0)
    step_duration_s: float = 4.0
    excitation_duration_s: float = 20.0
    # coverage target of the residual box (scenario approach, see rampc.bounds.coverage_statement): the
    # number of excitation runs follows from it (3 runs of 20 s at 50 Hz for the defaults)
    coverage_epsilon: float = 0.005
    coverage_beta: float = 1e-6

    def __post_init__(self) -> None:
        check_field_types(self, "gamma")
        for k, v in (("coverage_epsilon", self.coverage_epsilon), ("coverage_beta", self.coverage_beta)):
            if not (np.isfinite(v) and 0 < v < 1):
                raise ConfigurationError(f"gamma.{k} must be in (0, 1); got {v}")
        if not (np.isfinite(self.margin) and self.margin >= 1.0):
            raise ConfigurationError(f"gamma.margin must be a finite number ≥ 1 (a stated safety factor); got "
                                     f"{self.margin}")
        _positive("gamma", step_duration_s=self.step_duration_s, excitation_duration_s=self.excitation_duration_s)
        _at_most("gamma.step_duration_s", self.step_duration_s, MAX_DURATION_S, "simulated seconds per step test")
        _at_most("gamma.excitation_duration_s", self.excitation_duration_s, MAX_DURATION_S, "simulated seconds")
        if not self.step_amplitudes_m or not all(np.isfinite(a) and a > 0 for a in self.step_amplitudes_m):
            raise ConfigurationError(f"gamma.step_amplitudes_m must be a non-empty list of numbers > 0; got "
                                     f"{list(self.step_amplitudes_m)}")


@dataclass(frozen=True)
class TrackingConfig:
    duration_s: float = 20.0
    trajectories: tuple[str, ...] = ("circle", "figure_eight", "rounded_square", "helix", "lissajous", "zigzag")
    speed_scale: float = 1.0
    # seeds per trajectory × controller × condition: measurement noise, turbulence and (seed ≥ 1) a start offset
    seeds: int = 5
    initial_offset_m: float = 0.05  # seed ≥ 1 starts at rest within ±this per axis of the trajectory's start

    def __post_init__(self) -> None:
        check_field_types(self, "tracking")
        from rampc.trajectories.library import TRAJECTORY_NAMES

        _positive("tracking", duration_s=self.duration_s, speed_scale=self.speed_scale)
        if self.seeds < 1:
            raise ConfigurationError(f"tracking.seeds must be ≥ 1; got {self.seeds}")
        _at_most("tracking.seeds", self.seeds, 10_000, "runs per trajectory and controller")
        if not (np.isfinite(self.initial_offset_m) and 0 <= self.initial_offset_m <= 1.0):
            raise ConfigurationError(f"tracking.initial_offset_m must be in [0, 1] m; got {self.initial_offset_m}")
        _at_most("tracking.duration_s", self.duration_s, MAX_DURATION_S, "simulated seconds per run")
        if not self.trajectories:
            raise ConfigurationError("tracking.trajectories must name at least one trajectory")
        for t in self.trajectories:
            if t not in TRAJECTORY_NAMES:
                raise ConfigurationError(f"tracking.trajectories: {t!r} is unknown; valid: {list(TRAJECTORY_NAMES)}")


@dataclass(frozen=True)
class ObstacleConfig:
    """A vertical cylinder and a desired path that wraps around it at the collision distance."""

    center_m: tuple[float, float] = (0.0, 0.0)
    radius_m: float = 0.3
    vehicle_radius_m: float = 0.2
    path_radius_m: float = 0.5
    speed_m_s: float = 1.0
    approach_m: float = 2.0
    altitude_m: float = 1.0
    seeds: int = 20
    wind_speed_m_s: float = 2.0
    turbulence_std_m_s: float = 0.3

    def __post_init__(self) -> None:
        check_field_types(self, "obstacle")
        _positive("obstacle", radius_m=self.radius_m, path_radius_m=self.path_radius_m, speed_m_s=self.speed_m_s,
                  approach_m=self.approach_m)
        if self.vehicle_radius_m < 0:
            raise ConfigurationError(f"obstacle.vehicle_radius_m must be ≥ 0; got {self.vehicle_radius_m}")
        if self.seeds < 1:
            raise ConfigurationError(f"obstacle.seeds must be ≥ 1; got {self.seeds}")
        _at_most("obstacle.seeds", self.seeds, 100_000, "runs per controller")
        if self.wind_speed_m_s < 0 or self.turbulence_std_m_s < 0:
            raise ConfigurationError(f"obstacle.wind_speed_m_s and obstacle.turbulence_std_m_s must be ≥ 0; got "
                                     f"{self.wind_speed_m_s}, {self.turbulence_std_m_s}")


@dataclass(frozen=True)
class ScenarioConfig:
    """Everything one experiment needs; ``rampc reproduce`` runs on these defaults with no file."""

    control_rate_hz: float = 50.0
    integration_substeps: int = 10
    seed: int = 0
    l1: L1Config = field(default_factory=L1Config)
    mpc: MPCConfig = field(default_factory=MPCConfig)
    envelope: EnvelopeConfig = field(default_factory=EnvelopeConfig)
    plant: PlantConfig = field(default_factory=PlantConfig)
    # which plant the experiments fly: the project's quadrotor ([plant]) or rotorpy's multirotor ([rotorpy])
    plant_model: Literal["quadrotor", "rotorpy"] = "quadrotor"
    rotorpy: RotorpyConfig = field(default_factory=RotorpyConfig)
    gamma: GammaConfig = field(default_factory=GammaConfig)
    tracking: TrackingConfig = field(default_factory=TrackingConfig)
    obstacle: ObstacleConfig = field(default_factory=ObstacleConfig)

    def __post_init__(self) -> None:
        check_field_types(self, "")
        _positive("", control_rate_hz=self.control_rate_hz)
        if self.control_rate_hz < 1.0 / MAX_DT_S:
            raise ConfigurationError(f"control_rate_hz must be ≥ {1.0 / MAX_DT_S:g} (the simulated quadrotor's "
                                     f"longest control period is {MAX_DT_S:g} s); got {self.control_rate_hz}")
        _at_most("control_rate_hz", self.control_rate_hz, MAX_RATE_HZ, "control steps per simulated second")
        _at_most("integration_substeps", self.integration_substeps, MAX_SUBSTEPS, "plant integration steps per "
                 "control step")
        if self.plant_model not in ("quadrotor", "rotorpy"):
            raise ConfigurationError(f"plant_model must be 'quadrotor' or 'rotorpy'; got {self.plant_model!r}")
        if not 0 <= self.seed < 2**32:
            raise ConfigurationError(f"seed must be an integer in [0, 2^32); got {self.seed}")
        if self.integration_substeps > MAX_RK4_SUBSTEPS:  # (the plant's own limit: --allow-large cannot lift it)
            raise ConfigurationError(f"integration_substeps must be ≤ {MAX_RK4_SUBSTEPS} (the simulated quadrotor's "
                                     f"most RK4 steps per control period); got {self.integration_substeps}")
        if self.integration_substeps < 10:
            raise ConfigurationError(
                f"integration_substeps must be ≥ 10 (plant integrated at ≥ 10× the control rate); "
                f"got {self.integration_substeps}"
            )

    @property
    def dt(self) -> float:
        return 1.0 / self.control_rate_hz

    def replace(self, **changes: Any) -> ScenarioConfig:
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = to_dict(self)
        return out


def load_scenario(path: str | Path | None = None, overrides: dict[str, Any] | None = None) -> ScenarioConfig:
    """Defaults, then the TOML file (if any), then ``overrides``; unknown keys are refused."""
    data: dict[str, Any] = {}
    if path is not None:
        data = load_toml(path)
    if overrides:
        data = merge(data, overrides)
    return from_dict(ScenarioConfig, data)
