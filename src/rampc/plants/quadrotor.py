"""A nonlinear quadrotor with a Bebop-like autopilot: the truth the controllers do not know.

Outer interface (the paper's): commanded accelerations ``a_x, a_y`` [m/s²] and commanded vertical velocity
``v_z`` [m/s], global frame, yaw held at 0. Inside:

* autopilot: roll/pitch set-points ``ϑ = atan(a_x/g)``, ``φ = atan(−a_y cos ϑ / g)`` clipped to the tilt
  limit, tracked by first-order attitude loops (time constant τ_att); thrust
  ``T = m_nom (g + k_vz (v_z,cmd − v_z)) / (cos φ cos ϑ)`` clipped to ``[0, T_max]`` — the autopilot knows only
  the *nominal* mass;
* rigid body: ``m ṗ̇ = T R e₃ − m g e₃ − D₁ (v − w) − D₂ |v − w| (v − w)`` with the true mass ``m``, linear
  and quadratic drag (per axis) and the wind ``w`` (mean plus a seeded Ornstein–Uhlenbeck turbulence);
* a command delay (whole control periods), motion-capture position noise, and velocity by numerical
  differentiation of the noisy positions (backward difference, first-order smoothing ``α``);
* integration by RK4 at ``substeps`` per control period (≥ 10).

State order of measurements: ``[p_x, v_x, p_y, v_y, p_z, v_z]`` (m, m/s).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike

from rampc._checked import checked
from rampc._inputs import real_array
from rampc.errors import ConfigurationError, check_finite
from rampc.plants.base import plant_rng, quadrotor_start

G = 9.81
MAX_RK4_SUBSTEPS = 100_000
"""The most RK4 steps per control period :class:`Quadrotor` takes (10⁵: 1 µs steps at a 0.1 s period)."""
MAX_DT_S = 1.0
"""The longest control period :class:`Quadrotor` takes [s] (its attitude loop's time constants are tens of ms)."""


@dataclass(frozen=True)
class QuadrotorParams:
    """The nonlinear quadrotor (Bebop-2-like numbers; ``docs/quadrotor.md``); the ``[plant]`` config section.

    Parameters
    ----------
    nominal_mass_kg : float, default 0.5
        The mass the autopilot believes [kg].
    mass_kg : float, default 0.5
        The true mass [kg].
    drag_linear_N_s_m, drag_quadratic_N_s2_m2 : tuple of float
        Linear and quadratic drag per axis.
    attitude_time_constant_s : float, default 0.08
        τ_att of the attitude loop [s].
    vertical_velocity_gain_1_s : float, default 3.333
        k_vz of the vertical-velocity loop [1/s].
    max_tilt_deg : float, default 25.0
        The autopilot's tilt limit [deg].
    max_thrust_to_weight : float, default 2.0
        The total thrust over the nominal weight.
    command_delay_s : float, default 0.02
        The command's transport delay [s].
    wind_mean_m_s : tuple of float
        The mean wind [m/s].
    turbulence_std_m_s : float, default 0.0
        The Ornstein–Uhlenbeck gust's standard deviation [m/s].
    turbulence_time_constant_s : float, default 1.0
        Its time constant [s].
    position_noise_std_m : float, default 2e-4
        Motion-capture noise [m].
    velocity_filter_alpha : float, default 0.5
        The velocity estimate's filter constant, in (0, 1].
    actuator_model : str, default "ideal"
        ``"ideal"`` or ``"motors"`` (four motors behind a mixer, rotational dynamics, motor lag).
    arm_length_m : float, default 0.17
        The arm length of the motors model [m].
    inertia_kg_m2 : tuple of float
        Roll and pitch inertia of the motors model [kg·m²].
    motor_time_constant_s : float, default 0.03
        The motors' lag [s].
    attitude_damping : float, default 0.9
        The attitude PD's damping of the motors model.
    saturation_policy : str, default "proportional"
        The mixer's policy (:class:`MotorMixer`).
    """

    nominal_mass_kg: float = 0.5
    mass_kg: float = 0.5
    drag_linear_N_s_m: tuple[float, float, float] = (0.15, 0.15, 0.10)
    drag_quadratic_N_s2_m2: tuple[float, float, float] = (0.02, 0.02, 0.02)
    attitude_time_constant_s: float = 0.08
    vertical_velocity_gain_1_s: float = 3.333
    max_tilt_deg: float = 25.0
    max_thrust_to_weight: float = 2.0
    command_delay_s: float = 0.02
    wind_mean_m_s: tuple[float, float, float] = (0.0, 0.0, 0.0)
    turbulence_std_m_s: float = 0.0
    turbulence_time_constant_s: float = 1.0
    position_noise_std_m: float = 0.0002
    velocity_filter_alpha: float = 0.5
    # actuators: "ideal" (the autopilot's total thrust clipped to [0, T_max]; attitude a first-order lag) or
    # "motors" (four motors within [0, T_max/4] each behind a mixer, rotational dynamics with an attitude PD
    # of natural frequency 2/τ_att, motor lag; thrust and torques share the motors: rampc.plants.actuators)
    actuator_model: Literal["ideal", "motors"] = "ideal"
    arm_length_m: float = 0.17
    inertia_kg_m2: tuple[float, float] = (2.0e-3, 2.0e-3)
    motor_time_constant_s: float = 0.03
    attitude_damping: float = 0.9
    saturation_policy: Literal["proportional", "vertical_priority"] = "proportional"

    def __post_init__(self) -> None:
        if self.actuator_model not in ("ideal", "motors"):
            raise ConfigurationError(f"plant.actuator_model must be 'ideal' or 'motors'; got {self.actuator_model!r}")
        if self.saturation_policy not in ("proportional", "vertical_priority"):
            raise ConfigurationError(f"plant.saturation_policy must be 'proportional' or 'vertical_priority'; got "
                                     f"{self.saturation_policy!r}")
        for k in ("arm_length_m", "motor_time_constant_s", "attitude_damping"):
            v = getattr(self, k)
            if not (math.isfinite(v) and v > 0):
                raise ConfigurationError(f"plant.{k} must be a finite number > 0; got {v}")
        if len(self.inertia_kg_m2) != 2 or not all(math.isfinite(float(c)) and c > 0 for c in self.inertia_kg_m2):
            raise ConfigurationError(f"plant.inertia_kg_m2 must be 2 numbers > 0 (roll, pitch); got "
                                     f"{self.inertia_kg_m2}")
        for k in ("nominal_mass_kg", "mass_kg", "attitude_time_constant_s", "vertical_velocity_gain_1_s",
                  "max_tilt_deg", "max_thrust_to_weight", "turbulence_time_constant_s"):
            v = getattr(self, k)
            if not (math.isfinite(v) and v > 0):
                raise ConfigurationError(f"plant.{k} must be > 0; got {v}")
        for k in ("command_delay_s", "turbulence_std_m_s", "position_noise_std_m"):
            if not getattr(self, k) >= 0:
                raise ConfigurationError(f"plant.{k} must be ≥ 0; got {getattr(self, k)}")
        if not (0 < self.velocity_filter_alpha <= 1):
            raise ConfigurationError(f"plant.velocity_filter_alpha must be in (0, 1]; got {self.velocity_filter_alpha}")
        if self.max_tilt_deg >= 89:
            raise ConfigurationError(f"plant.max_tilt_deg must be < 89; got {self.max_tilt_deg}")
        for k in ("drag_linear_N_s_m", "drag_quadratic_N_s2_m2", "wind_mean_m_s"):
            v = getattr(self, k)
            if len(v) != 3 or not all(math.isfinite(float(c)) for c in v):
                raise ConfigurationError(f"plant.{k} must be 3 finite numbers; got {v}")


    @classmethod
    def small_quadrotor(cls, mass_scale: float = 1.0, **changes: object) -> QuadrotorParams:
        """The documented "small quadrotor" (docs/quadrotor.md): 33 g, thrust-to-weight 1.49 at the nominal mass,
        tilt ≤ 35°, per-motor limits behind a mixer; ``mass_scale`` × the nominal mass is the true mass
        (1.3: thrust-to-weight 1.15)."""
        import dataclasses

        p = QuadrotorParams(nominal_mass_kg=0.033, mass_kg=0.033 * mass_scale, drag_linear_N_s_m=(0.01, 0.01, 0.007),
                            drag_quadratic_N_s2_m2=(0.0013, 0.0013, 0.0013), attitude_time_constant_s=0.08,
                            max_tilt_deg=35.0, max_thrust_to_weight=1.49, actuator_model="motors", arm_length_m=0.046,
                            inertia_kg_m2=(1.4e-5, 1.4e-5), motor_time_constant_s=0.03)
        return dataclasses.replace(p, **changes)  # type: ignore[arg-type]


class Quadrotor:
    """Simulator; ``reset(state, rng)``, then ``step(cmd)`` once per control period ``dt`` (a
    :class:`~rampc.plants.base.Plant`).

    Parameters
    ----------
    params
        physical and autopilot parameters.
    dt
        control period [s].
    substeps
        RK4 steps per control period (≥ 10).
    """

    @checked()
    def __init__(self, params: QuadrotorParams, dt: float, substeps: int = 10) -> None:
        if not 10 <= substeps <= MAX_RK4_SUBSTEPS:
            raise ConfigurationError(f"substeps must be in [10, {MAX_RK4_SUBSTEPS}] (integration at ≥ 10× the control "
                                     f"rate); got {substeps}")
        if not 0 < dt <= MAX_DT_S:
            raise ConfigurationError(f"dt must be in (0, {MAX_DT_S:g}] s (the attitude loop's time constants are tens "
                                     f"of ms); got {dt}")
        self.p = params
        self.dt = float(dt)
        self.substeps = int(substeps)
        self.h = self.dt / self.substeps
        self.delay_steps = int(round(params.command_delay_s / self.dt))
        self._tilt = math.radians(params.max_tilt_deg)
        self._tmax = params.max_thrust_to_weight * params.nominal_mass_kg * G
        d1, d2 = params.drag_linear_N_s_m, params.drag_quadratic_N_s2_m2
        self._consts = (params.attitude_time_constant_s, params.nominal_mass_kg, params.mass_kg,
                        params.vertical_velocity_gain_1_s, d1[0], d1[1], d1[2], d2[0], d2[1], d2[2], self._tmax)
        self._rng = np.random.default_rng(0)
        self.motors = params.actuator_model == "motors"
        if self.motors:
            from rampc.plants.actuators import MotorMixer

            self.mixer = MotorMixer(params.arm_length_m, self._tmax / 4.0, params.saturation_policy)
        self.saturated_fraction: float | None = 0.0 if self.motors else None
        self.reset((0.0, 0.0, 1.0))


    # ------------------------------------------------------------------
    def reset(self, state: ArrayLike, rng: np.random.Generator | None = None) -> np.ndarray:
        """Start at ``state``: a position ``[p_x, p_y, p_z]`` (at rest) or a stacked state
        ``[p_x, v_x, p_y, v_y, p_z, v_z]`` (moving; level attitude); returns the first measurement."""
        p = quadrotor_start(state, "Quadrotor")
        self._rng = plant_rng(rng, "Quadrotor")
        # p, v, roll, pitch (+ roll rate, pitch rate, four motor forces at hover of the true mass with motors)
        self.s = [float(p[0]), float(p[2]), float(p[4]), float(p[1]), float(p[3]), float(p[5]), 0.0, 0.0]
        if self.motors:
            f0 = min(self.p.mass_kg * G / 4.0, self.mixer.f_max_N)
            self.s += [0.0, 0.0, f0, f0, f0, f0]
        self.saturated_fraction = 0.0 if self.motors else None
        self.t = 0.0
        tp = self.p
        self._wind_turb = [0.0, 0.0, 0.0]
        if tp.turbulence_std_m_s > 0:
            self._wind_turb = list(self._rng.normal(0.0, tp.turbulence_std_m_s, 3))
        self._queue: deque[tuple[float, float, float]] = deque([(0.0, 0.0, 0.0)] * self.delay_steps)
        self._p_meas_prev = self._measure_position()
        self._v_filt = [self.s[3], self.s[4], self.s[5]]
        self.substep_positions = np.array([self.s[:3]])
        return self.measurement()

    @property
    def wind(self) -> np.ndarray:
        """Current wind velocity [m/s]."""
        m = self.p.wind_mean_m_s
        return np.array([m[i] + self._wind_turb[i] for i in range(3)])

    @property
    def true_state(self) -> np.ndarray:
        """``[p_x, v_x, p_y, v_y, p_z, v_z]`` of the true vehicle."""
        s = self.s
        return np.array([s[0], s[3], s[1], s[4], s[2], s[5]])

    @property
    def attitude(self) -> tuple[float, float]:
        """(roll, pitch) [rad]."""
        return self.s[6], self.s[7]

    def _measure_position(self) -> list[float]:
        sig = self.p.position_noise_std_m
        if sig > 0:
            n = self._rng.normal(0.0, sig, 3)
            return [self.s[0] + n[0], self.s[1] + n[1], self.s[2] + n[2]]
        return [self.s[0], self.s[1], self.s[2]]

    def measurement(self) -> np.ndarray:
        """The measured stacked state ``[p_x, v_x, p_y, v_y, p_z, v_z]`` (noisy positions, filtered velocities)."""
        pm = self._p_meas_prev
        v = self._v_filt
        return np.array([pm[0], v[0], pm[1], v[1], pm[2], v[2]])

    # ------------------------------------------------------------------
    def _setpoints(self, cmd: tuple[float, float, float]) -> tuple[float, float]:
        """The autopilot's roll and pitch set-points for the command (constant over a control period)."""
        ax, ay, _ = cmd
        tilt = self._tilt
        pitch_sp = math.atan(ax / G)
        pitch_sp = min(max(pitch_sp, -tilt), tilt)
        roll_sp = math.atan(-ay * math.cos(pitch_sp) / G)
        roll_sp = min(max(roll_sp, -tilt), tilt)
        return roll_sp, pitch_sp

    def _deriv(self, s: list[float], cmd: tuple[float, float, float], wind: list[float],
               setpoints: tuple[float, float]) -> list[float]:
        """The state derivative: autopilot (nominal mass; ``setpoints`` = :meth:`_setpoints` of ``cmd``), rigid
        body (true mass), drag, wind."""
        roll_sp, pitch_sp = setpoints
        vz_c = cmd[2]
        tau, m_nom, m, kvz, d1x, d1y, d1z, d2x, d2y, d2z, tmax = self._consts
        roll, pitch = s[6], s[7]
        cr, sr, cp, sp = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch)
        T = m_nom * (G + kvz * (vz_c - s[5])) / (cr * cp)
        T = min(max(T, 0.0), tmax)
        rx, ry, rz = s[3] - wind[0], s[4] - wind[1], s[5] - wind[2]
        ax_t = (T * cr * sp - d1x * rx - d2x * abs(rx) * rx) / m
        ay_t = (-T * sr - d1y * ry - d2y * abs(ry) * ry) / m
        az_t = (T * cr * cp - d1z * rz - d2z * abs(rz) * rz) / m - G
        return [s[3], s[4], s[5], ax_t, ay_t, az_t, (roll_sp - roll) / tau, (pitch_sp - pitch) / tau]

    def step(self, cmd: ArrayLike) -> np.ndarray:
        """Apply ``[a_x, a_y, v_z]`` (m/s², m/s²; m/s) for one control period; return the next measurement."""
        c = real_array(cmd, "quadrotor command").ravel()
        if c.size != 3:
            raise ConfigurationError(f"command must be [a_x, a_y, v_z]; got {c.size} entries")
        check_finite("quadrotor command", c, f"at t = {self.t:.3f} s")
        self._queue.append((float(c[0]), float(c[1]), float(c[2])))
        applied = self._queue.popleft()
        h = self.h
        tp = self.p
        decay = math.exp(-h / tp.turbulence_time_constant_s)
        kick = tp.turbulence_std_m_s * math.sqrt(1.0 - decay * decay)
        mean = tp.wind_mean_m_s
        s = self.s
        pos = np.empty((self.substeps, 3))
        deriv, sps = self._deriv, self._setpoints(applied)
        hh, h6 = 0.5 * h, h / 6.0
        rng8 = range(8)
        n_sat = 0
        for j in range(self.substeps):
            if kick > 0:
                n = self._rng.normal(0.0, 1.0, 3)
                self._wind_turb = [decay * self._wind_turb[i] + kick * n[i] for i in range(3)]
            wind = [mean[i] + self._wind_turb[i] for i in range(3)]
            if self.motors:
                s, sat = self._integrate_motors(s, applied, wind, sps)
                n_sat += sat
                pos[j] = s[:3]
                continue
            # classical RK4 (hh = 0.5 h and h6 = h / 6 are the same numbers as written inline)
            k1 = deriv(s, applied, wind, sps)
            k2 = deriv([s[i] + hh * k1[i] for i in rng8], applied, wind, sps)
            k3 = deriv([s[i] + hh * k2[i] for i in rng8], applied, wind, sps)
            k4 = deriv([s[i] + h * k3[i] for i in rng8], applied, wind, sps)
            s = [s[i] + h6 * (k1[i] + 2 * k2[i] + 2 * k3[i] + k4[i]) for i in rng8]
            pos[j] = s[:3]
        self.s = s
        self.t += self.dt
        self.substep_positions = pos
        if self.motors:  # the share of integration steps whose motor demand hit a limit (None: ideal actuators)
            self.saturated_fraction = n_sat / self.substeps
        pm = self._measure_position()
        a = tp.velocity_filter_alpha
        prev = self._p_meas_prev
        self._v_filt = [a * (pm[i] - prev[i]) / self.dt + (1 - a) * self._v_filt[i] for i in range(3)]
        self._p_meas_prev = pm
        return self.measurement()

    # ------------------------------------------------------------------ the motors model
    def _deriv_motors(self, s: list[float], cmd: tuple[float, float, float], wind: list[float],
                      setpoints: tuple[float, float]) -> tuple[list[float], bool]:
        """Derivative with rotational dynamics, the mixer and motor lag; and whether the mixer saturated."""
        p = self.p
        roll_sp, pitch_sp = setpoints
        vz_c = cmd[2]
        tau, m_nom, m, kvz, d1x, d1y, d1z, d2x, d2y, d2z, _ = self._consts
        roll, pitch, wr, wp = s[6], s[7], s[8], s[9]
        Ixx, Iyy = p.inertia_kg_m2
        wa, za = 2.0 / tau, p.attitude_damping
        tau_phi = Ixx * (wa * wa * (roll_sp - roll) - 2 * za * wa * wr)
        tau_theta = Iyy * (wa * wa * (pitch_sp - pitch) - 2 * za * wa * wp)
        cr, sr, cp, sp = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch)
        T_cmd = m_nom * (G + kvz * (vz_c - s[5])) / (cr * cp)
        f_cmd, sat = self.mixer.allocate(T_cmd, tau_phi, tau_theta)
        f = s[10:14]
        T, t_phi, t_theta = self.mixer.wrench(tuple(f))
        tm = p.motor_time_constant_s
        rx, ry, rz = s[3] - wind[0], s[4] - wind[1], s[5] - wind[2]
        ax_t = (T * cr * sp - d1x * rx - d2x * abs(rx) * rx) / m
        ay_t = (-T * sr - d1y * ry - d2y * abs(ry) * ry) / m
        az_t = (T * cr * cp - d1z * rz - d2z * abs(rz) * rz) / m - G
        return ([s[3], s[4], s[5], ax_t, ay_t, az_t, wr, wp, t_phi / Ixx, t_theta / Iyy]
                + [(f_cmd[i] - f[i]) / tm for i in range(4)], sat)

    def _integrate_motors(self, s: list[float], applied: tuple[float, float, float], wind: list[float],
                          sps: tuple[float, float]) -> tuple[list[float], bool]:
        h = self.h
        hh, h6 = 0.5 * h, h / 6.0
        n = len(s)
        k1, sat = self._deriv_motors(s, applied, wind, sps)
        k2, _ = self._deriv_motors([s[i] + hh * k1[i] for i in range(n)], applied, wind, sps)
        k3, _ = self._deriv_motors([s[i] + hh * k2[i] for i in range(n)], applied, wind, sps)
        k4, _ = self._deriv_motors([s[i] + h * k3[i] for i in range(n)], applied, wind, sps)
        return [s[i] + h6 * (k1[i] + 2 * k2[i] + 2 * k3[i] + k4[i]) for i in range(n)], sat
