"""A third-party quadrotor simulator as a plant: rotorpy's ``Multirotor`` behind an autopilot that takes the
paper's commands (``pip install 'rampc[rotorpy]'``).

The autopilot turns ``[a_x, a_y, v_z]`` (commanded accelerations [m/s²], commanded vertical velocity [m/s])
into rotorpy's ``cmd_ctatt`` abstraction (collective thrust and attitude quaternion), **using the nominal
mass** — rotorpy's own ``cmd_acc``/``cmd_vel`` abstractions use the true mass internally and would hide a
mass error:

* desired force ``F = m_nom (a_x, a_y, g + k_vz (v_z,cmd − v_z))``, its horizontal part limited to the tilt
  limit ``|F_xy| ≤ F_z tan(tilt_max)``;
* thrust ``T = F · b₃`` (the current body z axis), within ``[0, 4 k_η ω_max²]``; attitude: ``b₃ = F/|F|``, yaw 0;
* rotorpy's attitude PD (its ``kp_att``, ``kd_att``), motor dynamics (τ_m), rotor speed limits and (with
  ``aero``) its drag and rotor aerodynamics do the rest, integrated by rotorpy's own ``step`` at
  ``physics_rate_hz``; the true vehicle mass is ``mass_scale ×`` the parameter set's.

Wind through rotorpy's wind-profile interface: a mean wind plus, with ``turbulence_std_m_s > 0``, a seeded
Ornstein–Uhlenbeck gust per axis (``wind_model = "ou"``, the same model as :class:`~rampc.plants.Quadrotor`),
or rotorpy's Dryden gust (``"dryden"``; rotorpy needs PyTorch for it). Measurement: motion capture as in the
project's plant (position noise, velocity by filtered differences). Stacked state ``[p_x, v_x, p_y, v_y, p_z,
v_z]``.
"""

from __future__ import annotations

import importlib
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike
from scipy.spatial.transform import Rotation as _Rotation

from rampc._checked import checked
from rampc._inputs import point, real_array
from rampc.errors import ConfigurationError, check_finite
from rampc.plants.base import plant_rng, quadrotor_start
from rampc.plants.quadrotor import MAX_DT_S

G = 9.81
VEHICLES = ("hummingbird", "crazyflie")


def rotorpy_available() -> bool:
    try:
        importlib.import_module("rotorpy.vehicles.multirotor")
    except ImportError:
        return False
    return True


def _require_rotorpy() -> Any:
    try:
        return importlib.import_module("rotorpy.vehicles.multirotor")
    except ImportError as e:
        raise ConfigurationError(
            f"the rotorpy plant needs the rotorpy package ({e}); install it with pip install 'rampc[rotorpy]'"
        ) from None


@dataclass(frozen=True)
class RotorpyParams:
    """The rotorpy plant: which vehicle, its true mass (``mass_scale`` × nominal), wind, autopilot, sensing;
    the ``[rotorpy]`` config section."""

    vehicle: Literal["hummingbird", "crazyflie"] = "hummingbird"
    mass_scale: float = 1.0
    wind_mean_m_s: tuple[float, float, float] = (0.0, 0.0, 0.0)
    turbulence_std_m_s: float = 0.0
    turbulence_time_constant_s: float = 1.0
    wind_model: Literal["ou", "dryden"] = "ou"
    physics_rate_hz: float = 200.0
    vertical_velocity_gain_1_s: float = 3.333
    max_tilt_deg: float = 25.0
    aero: bool = True
    position_noise_std_m: float = 0.0002
    velocity_filter_alpha: float = 0.5

    def __post_init__(self) -> None:
        if self.vehicle not in VEHICLES:
            raise ConfigurationError(f"rotorpy.vehicle must be one of {list(VEHICLES)}; got {self.vehicle!r}")
        for k in ("mass_scale", "turbulence_time_constant_s", "physics_rate_hz", "vertical_velocity_gain_1_s",
                  "max_tilt_deg"):
            v = getattr(self, k)
            if not (math.isfinite(v) and v > 0):
                raise ConfigurationError(f"rotorpy.{k} must be a finite number > 0; got {v}")
        if not self.max_tilt_deg < 89:
            raise ConfigurationError(f"rotorpy.max_tilt_deg must be < 89; got {self.max_tilt_deg}")
        for k in ("turbulence_std_m_s", "position_noise_std_m"):
            v = getattr(self, k)
            if not (math.isfinite(v) and v >= 0):
                raise ConfigurationError(f"rotorpy.{k} must be a finite number ≥ 0; got {v}")
        if len(self.wind_mean_m_s) != 3 or not all(math.isfinite(float(c)) for c in self.wind_mean_m_s):
            raise ConfigurationError(f"rotorpy.wind_mean_m_s must be 3 finite numbers; got {self.wind_mean_m_s}")
        if not (0 < self.velocity_filter_alpha <= 1):
            raise ConfigurationError(f"rotorpy.velocity_filter_alpha must be in (0, 1]; got "
                                     f"{self.velocity_filter_alpha}")
        if self.wind_model not in ("ou", "dryden"):
            raise ConfigurationError(f"rotorpy.wind_model must be 'ou' or 'dryden'; got {self.wind_model!r}")

    def quad_params(self) -> dict[str, Any]:
        """rotorpy's parameter dictionary of the vehicle (nominal mass)."""
        _require_rotorpy()
        name = {"hummingbird": "hummingbird_params", "crazyflie": "crazyflie_params"}[self.vehicle]
        return dict(importlib.import_module(f"rotorpy.vehicles.{name}").quad_params)


class _OUWind:
    """Mean wind plus a seeded Ornstein–Uhlenbeck gust per axis, in rotorpy's wind-profile interface
    (``update(t, position) -> wind``), advanced once per call at the physics step ``h``."""

    def __init__(self, mean: ArrayLike, std: float, tau: float, h: float, rng: np.random.Generator) -> None:
        self.mean = np.asarray(mean, dtype=float)
        self.std, self.rng = float(std), rng
        self.decay = math.exp(-h / tau)
        self.kick = self.std * math.sqrt(1.0 - self.decay**2)
        self.gust = rng.normal(0.0, self.std, 3) if self.std > 0 else np.zeros(3)

    def update(self, t: float, position: ArrayLike) -> np.ndarray:
        if self.std > 0:
            self.gust = self.decay * self.gust + self.kick * self.rng.normal(0.0, 1.0, 3)
        return self.mean + self.gust


@checked(allow_inf=("max_thrust_N",), shapes={"cmd": "3"})
def ctatt_command(cmd: ArrayLike, state: dict[str, Any], nominal_mass_kg: float,
                  vertical_velocity_gain_1_s: float = 3.333, max_tilt_deg: float = 25.0,
                  max_thrust_N: float = float("inf")) -> dict[str, Any]:
    """The autopilot: rotorpy's ``cmd_ctatt`` control ``{"cmd_thrust", "cmd_q"}`` for the paper's command
    ``[a_x, a_y, v_z]`` at the rotorpy ``state`` (``"v"``, ``"q"`` read), with the **nominal** mass (see the
    module docstring); for a host that steps rotorpy itself."""
    if not isinstance(state, Mapping) or "v" not in state or "q" not in state:
        raise ConfigurationError(f"ctatt_command: state must be rotorpy's state dict with 'v' and 'q'; got "
                                 f"{type(state).__name__} {state!r:.60}")
    v = point(state["v"], 3, "ctatt_command: state['v']")
    q = point(state["q"], 4, "ctatt_command: state['q']")
    if not (0 < nominal_mass_kg <= 1e6 and 0 < vertical_velocity_gain_1_s <= 1e3 and max_thrust_N > 0):
        raise ConfigurationError(f"ctatt_command: need nominal_mass_kg in (0, 1e6], vertical_velocity_gain_1_s in "
                                 f"(0, 1e3] and max_thrust_N > 0; got {nominal_mass_kg}, {vertical_velocity_gain_1_s}, "
                                 f"{max_thrust_N}")
    if not 0 < max_tilt_deg < 89:
        raise ConfigurationError(f"ctatt_command: max_tilt_deg must be in (0, 89); got {max_tilt_deg}")
    ax, ay, vz_c = np.asarray(cmd).tolist()  # (a finite float64 (3,) array: checked)
    fz = nominal_mass_kg * (G + vertical_velocity_gain_1_s * (vz_c - float(v[2])))
    fz = max(fz, 1e-3 * nominal_mass_kg * G)
    fxy = nominal_mass_kg * np.array([ax, ay])
    lim = fz * math.tan(math.radians(max_tilt_deg))
    n = float(np.hypot(fxy[0], fxy[1]))
    if n > lim:
        fxy *= lim / n
    F = np.array([fxy[0], fxy[1], fz])
    R = _Rotation.from_quat(q).as_matrix()
    thrust = float(np.clip(F @ R[:, 2], 0.0, max_thrust_N))
    b3 = F / np.linalg.norm(F)
    b2 = np.cross(b3, np.array([1.0, 0.0, 0.0]))
    b2 /= np.linalg.norm(b2)
    b1 = np.cross(b2, b3)
    q = _Rotation.from_matrix(np.column_stack([b1, b2, b3])).as_quat()
    return {"cmd_thrust": thrust, "cmd_q": q}


class RotorpyQuadrotor:
    """rotorpy's multirotor as a :class:`~rampc.plants.base.Plant`: ``reset(state, rng)``, ``step(cmd)`` once
    per control period ``dt``.

    Parameters
    ----------
    params
        vehicle, mass scale, wind, autopilot, sensing.
    dt
        control period [s]; the physics runs at ``params.physics_rate_hz`` (a whole number of steps per
        period, at least one).
    """

    @checked()
    def __init__(self, params: RotorpyParams, dt: float) -> None:
        mod = _require_rotorpy()
        if not 0 < dt <= MAX_DT_S:
            raise ConfigurationError(f"dt must be in (0, {MAX_DT_S:g}] s; got {dt}")
        self.p = params
        self.dt = float(dt)
        self.substeps = max(1, int(round(self.dt * params.physics_rate_hz)))
        self.h = self.dt / self.substeps
        qp = params.quad_params()
        self.nominal_mass_kg = float(qp["mass"])
        qp["mass"] = self.nominal_mass_kg * params.mass_scale
        self.mass_kg = float(qp["mass"])
        self._qp = qp
        self.vehicle = mod.Multirotor(qp, control_abstraction="cmd_ctatt", aero=params.aero, enable_ground=True)
        self.max_thrust_N = float(qp["num_rotors"] * qp["k_eta"] * qp["rotor_speed_max"] ** 2)
        self.reset((0.0, 0.0, 1.0))

    @property
    def thrust_to_weight(self) -> float:
        """Thrust-to-weight ratio at the true mass."""
        return self.max_thrust_N / (self.mass_kg * G)

    def _wind(self, rng: np.random.Generator) -> Any:
        p = self.p
        if p.wind_model == "dryden" and p.turbulence_std_m_s > 0:
            try:
                dry = importlib.import_module("rotorpy.wind.dryden_winds")
            except ImportError as e:
                raise ConfigurationError(f"rotorpy's Dryden wind needs PyTorch ({e}); install torch or use "
                                         "rotorpy.wind_model = 'ou'") from None
            return dry.DrydenGust(dt=self.h, avg_wind=np.asarray(p.wind_mean_m_s, float),
                                  sig_wind=np.full(3, p.turbulence_std_m_s))
        return _OUWind(p.wind_mean_m_s, p.turbulence_std_m_s, p.turbulence_time_constant_s, self.h, rng)

    def reset(self, state: ArrayLike, rng: np.random.Generator | None = None) -> np.ndarray:
        """Start at a position (3, at rest) or a stacked state (6), level, rotors at the hover speed of the
        true mass; returns the first measurement."""
        x = quadrotor_start(state, "RotorpyQuadrotor")
        self._rng = plant_rng(rng, "RotorpyQuadrotor")
        qp = self._qp
        hover = math.sqrt(self.mass_kg * G / (qp["num_rotors"] * qp["k_eta"]))
        self.state = {"x": x[0::2].copy(), "v": x[1::2].copy(), "q": np.array([0.0, 0.0, 0.0, 1.0]),
                      "w": np.zeros(3), "wind": np.zeros(3), "rotor_speeds": np.full(qp["num_rotors"], hover)}
        self.t = 0.0
        self.wind_profile = self._wind(self._rng)
        self.state["wind"] = np.asarray(self.wind_profile.update(0.0, self.state["x"]), dtype=float)
        self._p_meas_prev = self._measure_position()
        self._v_filt = self.state["v"].copy()
        self.substep_positions = self.state["x"][None, :].copy()
        self.saturated_fraction = 0.0
        return self.measurement()

    @property
    def true_state(self) -> np.ndarray:
        s = self.state
        return np.array([s["x"][0], s["v"][0], s["x"][1], s["v"][1], s["x"][2], s["v"][2]])

    def _measure_position(self) -> np.ndarray:
        sig = self.p.position_noise_std_m
        x = np.asarray(self.state["x"], dtype=float)
        return x + self._rng.normal(0.0, sig, 3) if sig > 0 else x.copy()

    def measurement(self) -> np.ndarray:
        pm, v = self._p_meas_prev, self._v_filt
        return np.array([pm[0], v[0], pm[1], v[1], pm[2], v[2]])

    def autopilot(self, cmd: tuple[float, float, float]) -> dict[str, Any]:
        """The ``cmd_ctatt`` control for the command ``[a_x, a_y, v_z]`` at the current state (nominal mass)."""
        return ctatt_command(cmd, self.state, self.nominal_mass_kg, self.p.vertical_velocity_gain_1_s,
                             self.p.max_tilt_deg, self.max_thrust_N)

    def step(self, cmd: ArrayLike) -> np.ndarray:
        """Apply ``[a_x, a_y, v_z]`` for one control period; return the next measurement."""
        c = real_array(cmd, "rotorpy command").ravel()
        if c.size != 3:
            raise ConfigurationError(f"command must be [a_x, a_y, v_z]; got {c.size} entries")
        check_finite("rotorpy command", c, f"at t = {self.t:.3f} s")
        applied = (float(c[0]), float(c[1]), float(c[2]))
        pos = np.empty((self.substeps, 3))
        sat = 0
        wmax, wmin = float(self._qp["rotor_speed_max"]), float(self._qp["rotor_speed_min"])
        for j in range(self.substeps):
            control = self.autopilot(applied)
            wc = self.vehicle.get_cmd_motor_speeds(self.state, control)
            sat += bool(np.any(wc > wmax) or np.any(wc < wmin))
            self.state = self.vehicle.step(self.state, control, self.h)
            self.t += self.h
            self.state["wind"] = np.asarray(self.wind_profile.update(self.t, self.state["x"]), dtype=float)
            pos[j] = self.state["x"]
        self.saturated_fraction = sat / self.substeps  # physics steps whose motor commands hit a limit
        self.substep_positions = pos
        pm = self._measure_position()
        a = self.p.velocity_filter_alpha
        self._v_filt = a * (pm - self._p_meas_prev) / self.dt + (1 - a) * self._v_filt
        self._p_meas_prev = pm
        return self.measurement()
