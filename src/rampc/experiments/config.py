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

from rampc.config import from_dict, load_toml, merge, to_dict
from rampc.errors import ConfigurationError
from rampc.plants.quadrotor import QuadrotorParams


def _positive(where: str, **values: float) -> None:
    for k, v in values.items():
        if not (np.isfinite(v) and v > 0):
            name = f"{where}.{k}" if where else k
            raise ConfigurationError(f"{name} must be a finite number > 0; got {v}")


def _allow_large() -> bool:
    import os

    return bool(os.environ.get("RAMPC_ALLOW_LARGE"))


def _at_most(name: str, value: float, limit: float, what: str) -> None:
    """Refuse a value that sizes memory or time beyond ``limit`` (``--allow-large`` lifts it)."""
    if value > limit and not _allow_large():
        raise ConfigurationError(f"{name} = {value} is above the limit {limit} ({what}); lower it or pass "
                                 "--allow-large")


MAX_HORIZON = 500
MAX_SUBSTEPS = 1000
MAX_DURATION_S = 3600.0
MAX_RATE_HZ = 10_000.0


@dataclass(frozen=True)
class AxisL1Config:
    """ℓ1 design of one axis: poles of A_m, filter C(z), the box Θ × Ξ.

    ``pole_frequency_rad_s`` and ``pole_damping`` give the continuous-time pair
    ``s = ω(−ζ ± j√(1−ζ²))`` mapped by ``z = e^{s dt}``: the eigenvalues of A_m.
    """

    pole_frequency_rad_s: float = 3.0
    pole_damping: float = 0.85
    filter_bandwidth_rad_s: float = 20.0
    filter_order: int = 1
    theta_min: tuple[float, float] = (-0.1, -0.6)
    theta_max: tuple[float, float] = (0.1, 0.2)
    xi_min: float = -4.0
    xi_max: float = 4.0
    # The paper's law (4) is gain 1. With the autopilot's attitude lag and command delay that gain makes the
    # loop chatter in our simulation (docs/quadrotor.md has the measurement); 0.02 adapts in ~1 s.
    adaptation_gain: float = 0.02

    def __post_init__(self) -> None:
        _positive("l1", pole_frequency_rad_s=self.pole_frequency_rad_s,
                  filter_bandwidth_rad_s=self.filter_bandwidth_rad_s)
        if not (0 < self.pole_damping < 1):
            raise ConfigurationError(f"l1.pole_damping must be in (0, 1); got {self.pole_damping}")


def _z_axis_default() -> AxisL1Config:
    return AxisL1Config(
        pole_frequency_rad_s=3.0,
        pole_damping=0.85,
        filter_bandwidth_rad_s=20.0,
        adaptation_gain=0.02,
        theta_min=(-0.1, -0.5),
        theta_max=(0.1, 0.5),
        xi_min=-2.0,
        xi_max=2.0,
    )


@dataclass(frozen=True)
class L1Config:
    """The three axis designs; z's nominal model is a first-order vertical-velocity loop."""

    x: AxisL1Config = field(default_factory=AxisL1Config)
    y: AxisL1Config = field(default_factory=AxisL1Config)
    z: AxisL1Config = field(default_factory=_z_axis_default)
    z_velocity_time_constant_s: float = 0.3

    def __post_init__(self) -> None:
        _positive("l1", z_velocity_time_constant_s=self.z_velocity_time_constant_s)

    def axis(self, name: str) -> AxisL1Config:
        return {"x": self.x, "y": self.y, "z": self.z}[name]


@dataclass(frozen=True)
class MPCConfig:
    """Weights ``Q = qI``, ``R = rI``, ``P = pI`` (or DARE) and constraints, identical for AMPC and RAMPC.

    The MPC input is the reference of the ℓ1 controllers (position-like, [m]); constraining it keeps the
    vehicle in the arena, as in the paper.
    """

    horizon: int = 20
    q: float = 10.0
    r: float = 1.0
    p: float = 10.0
    terminal: Literal["pI", "dare"] = "pI"
    position_min_m: tuple[float, float, float] = (-3.0, -3.0, 0.2)
    position_max_m: tuple[float, float, float] = (3.0, 3.0, 2.8)
    velocity_max_m_s: tuple[float, float, float] = (2.5, 2.5, 1.5)
    input_min_m: tuple[float, float, float] = (-3.5, -3.5, 0.0)
    input_max_m: tuple[float, float, float] = (3.5, 3.5, 3.0)
    solver: Literal["daqp"] = "daqp"
    on_failure: Literal["raise", "hold", "ancillary"] = "hold"
    ancillary_frequency_rad_s: float = 5.0
    ancillary_damping: float = 0.9
    mrpi_epsilon: float = 2e-3
    mrpi_max_generators: int = 0  # 0: exact ε-outer mRPI; > 0: certified reduction to ≤ this many per axis
    # terminal ingredients for tracking of the tube MPC (artificial steady state, offset cost, invariant set for
    # tracking); "none" is the paper's (20)-(21) without a terminal set
    terminal_set: Literal["tracking", "none"] = "tracking"
    terminal_lambda: float = 0.95

    def __post_init__(self) -> None:
        if self.horizon < 1:
            raise ConfigurationError(f"mpc.horizon must be ≥ 1; got {self.horizon}")
        nz = 3 * self.horizon + 6
        _at_most("mpc.horizon", self.horizon, MAX_HORIZON,
                 f"the condensed QP would hold ≈ {8 * (nz * nz + 40 * self.horizon * nz) / 1e6:.0f} MB")
        _positive("mpc", q=self.q, r=self.r, p=self.p, ancillary_frequency_rad_s=self.ancillary_frequency_rad_s,
                  mrpi_epsilon=self.mrpi_epsilon)
        if not (0 < self.ancillary_damping <= 1):
            raise ConfigurationError(f"mpc.ancillary_damping must be in (0, 1]; got {self.ancillary_damping}")
        if not (np.isfinite(self.terminal_lambda) and 0 < self.terminal_lambda < 1):
            raise ConfigurationError(f"mpc.terminal_lambda must be in (0, 1); got {self.terminal_lambda}")
        if self.mrpi_max_generators < 0:
            raise ConfigurationError(f"mpc.mrpi_max_generators must be ≥ 0; got {self.mrpi_max_generators}")
        for i, a in enumerate("xyz"):
            lo, hi = self.position_min_m[i], self.position_max_m[i]
            if not lo < hi:
                raise ConfigurationError(f"mpc.position_min_m[{i}] = {lo} must be < mpc.position_max_m[{i}] = {hi} "
                                         f"(axis {a})")
            if not self.velocity_max_m_s[i] > 0:
                raise ConfigurationError(f"mpc.velocity_max_m_s[{i}] must be > 0; got {self.velocity_max_m_s[i]}")
            ulo, uhi = self.input_min_m[i], self.input_max_m[i]
            if not ulo < uhi:
                raise ConfigurationError(f"mpc.input_min_m[{i}] = {ulo} must be < mpc.input_max_m[{i}] = {uhi} "
                                         f"(axis {a})")


# The nonlinear quadrotor (the truth): one dataclass, validated at construction, shared with the plant.
PlantConfig = QuadrotorParams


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

    def __post_init__(self) -> None:
        from rampc.trajectories.library import TRAJECTORY_NAMES

        _positive("tracking", duration_s=self.duration_s, speed_scale=self.speed_scale)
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
    plant: PlantConfig = field(default_factory=PlantConfig)
    gamma: GammaConfig = field(default_factory=GammaConfig)
    tracking: TrackingConfig = field(default_factory=TrackingConfig)
    obstacle: ObstacleConfig = field(default_factory=ObstacleConfig)

    def __post_init__(self) -> None:
        _positive("", control_rate_hz=self.control_rate_hz)
        _at_most("control_rate_hz", self.control_rate_hz, MAX_RATE_HZ, "control steps per simulated second")
        _at_most("integration_substeps", self.integration_substeps, MAX_SUBSTEPS, "plant integration steps per "
                 "control step")
        if not 0 <= self.seed < 2**32:
            raise ConfigurationError(f"seed must be an integer in [0, 2^32); got {self.seed}")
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
