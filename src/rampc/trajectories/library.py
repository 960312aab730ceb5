"""Trajectory definitions (positions in m, velocities in m/s, time in s)."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from rampc._inputs import integer, real_array, real_number
from rampc.errors import ConfigurationError
from rampc.linear.lti import Array

PositionFn = Callable[[Array], Array]  # s (T,) -> positions (T, 3)


def _ramp(t: Array, T: float) -> tuple[Array, Array, Array]:
    """Warped time ``s(t)`` with ``ṡ = 3x² − 2x³`` for ``x = t/T < 1`` and ``ṡ = 1`` after; returns s, ṡ, s̈."""
    if T <= 0.0:  # no ramp: the trajectory starts at full speed
        return t.copy(), np.ones_like(t), np.zeros_like(t)
    x = np.clip(t / T, 0.0, 1.0)
    s = np.where(t < T, T * (x**3 - 0.5 * x**4), T / 2 + (t - T))
    sd = np.where(t < T, 3 * x**2 - 2 * x**3, 1.0)
    sdd = np.where(t < T, (6 * x - 6 * x**2) / T, 0.0)
    return s, sd, sdd


MAX_WINDOW = 1_000_000
"""The longest window :meth:`Trajectory.window` gives (rows − 1; an MPC horizon is tens of steps)."""


@dataclass(frozen=True)
class Trajectory:
    """A desired trajectory ``p(s(t))`` with ``s`` the ramped time.

    Parameters
    ----------
    name
        label.
    position
        ``s ↦ p`` (vectorised), positions in m.
    duration_s
        length of the experiment.
    ramp_s
        the start-from-rest ramp.
    params
        the parameters, for reports.
    """

    name: str
    position: PositionFn
    duration_s: float
    ramp_s: float = 2.0
    params: dict[str, float] = field(default_factory=dict)

    def sample(self, t: ArrayLike) -> tuple[Array, Array, Array]:
        """Positions, velocities, accelerations at times ``t`` [s], each ``(T, 3)``."""
        tt = np.atleast_1d(real_array(t, "Trajectory.sample: t"))
        if tt.ndim != 1 or not np.isfinite(tt).all():
            raise ConfigurationError(f"Trajectory.sample: t must be finite times, a number or a 1-D array; got "
                                     f"{np.array2string(tt, threshold=8)}")
        s, sd, sdd = _ramp(tt, self.ramp_s)
        h = 1e-4
        p = self.position(s)
        pp, pm = self.position(s + h), self.position(s - h)
        dp = (pp - pm) / (2 * h)
        ddp = (pp - 2 * p + pm) / h**2
        v = dp * sd[:, None]
        a = ddp * (sd**2)[:, None] + dp * sdd[:, None]
        return p, v, a

    def states(self, t: ArrayLike) -> Array:
        """Reference states ``[p_x, v_x, p_y, v_y, p_z, v_z]`` at times t, shape ``(T, 6)``."""
        p, v, _ = self.sample(t)
        out = np.empty((p.shape[0], 6))
        out[:, 0::2] = p
        out[:, 1::2] = v
        return out

    def window(self, k: int, N: int, dt: float) -> Array:
        """Reference window at ``t_i = (k + i) dt`` (N+1 rows) for the MPC; after the end of the trajectory
        the end position is held at zero velocity (as every reference form of
        :class:`~rampc.trajectories.reference.Reference`)."""
        k = integer(k, "Trajectory.window: step k")
        N = integer(N, "Trajectory.window: horizon N", minimum=1)
        if N > MAX_WINDOW:
            raise ConfigurationError(f"Trajectory.window: horizon N must be ≤ {MAX_WINDOW}; got {N}")
        dt = real_number(dt, "Trajectory.window: dt")
        if not 0 < dt < float("inf"):
            raise ConfigurationError(f"Trajectory.window: dt must be a finite number > 0 s; got {dt}")
        t = (k + np.arange(N + 1)) * dt
        out = self.states(np.minimum(t, self.duration_s))
        out[t > self.duration_s + 1e-9, 1::2] = 0.0
        return out

    def __post_init__(self) -> None:
        if not (np.isfinite(self.duration_s) and self.duration_s > 0):
            raise ConfigurationError(f"Trajectory.duration_s must be a finite number > 0; got {self.duration_s}")
        if not (np.isfinite(self.ramp_s) and self.ramp_s >= 0):
            raise ConfigurationError(f"Trajectory.ramp_s must be a finite number ≥ 0; got {self.ramp_s}")


# The paths as small frozen dataclasses with __call__ (not closures): a Trajectory, and a controller that caches
# one, can be pickled (a worker process) and copied. Each computes the same floats as the closures it replaces.
@dataclass(frozen=True)
class _Circle:
    R: float
    w: float  # 2π/period
    z: float

    def __call__(self, s: Array) -> Array:
        R, w = self.R, self.w
        return np.stack([R * np.sin(w * s), -R * np.cos(w * s), np.full_like(s, self.z)], axis=1)


@dataclass(frozen=True)
class _FigureEight:
    A: float
    B: float
    w: float
    z: float

    def __call__(self, s: Array) -> Array:
        w = self.w
        return np.stack([self.A * np.sin(w * s), self.B * np.sin(2 * w * s), np.full_like(s, self.z)], axis=1)


@dataclass(frozen=True)
class _RoundedSquare:
    """Squircle ``x⁴ + y⁴ = a⁴`` (radial parametrisation, smooth), swept at angular rate 2π/period from (0, −a)."""

    a: float
    w: float
    z: float

    def __call__(self, s: Array) -> Array:
        th = self.w * s - np.pi / 2
        c, sn = np.cos(th), np.sin(th)
        r = self.a / (c**4 + sn**4) ** 0.25
        return np.stack([r * c, r * sn, np.full_like(s, self.z)], axis=1)


@dataclass(frozen=True)
class _Helix:
    R: float
    w: float
    z0: float
    dz: float
    wz: float  # 2π/z_period

    def __call__(self, s: Array) -> Array:
        R, w = self.R, self.w
        return np.stack(
            [R * np.sin(w * s), -R * np.cos(w * s), self.z0 + self.dz * (1 - np.cos(self.wz * s)) / 2], axis=1
        )


@dataclass(frozen=True)
class _Lissajous:
    A: float
    B: float
    C: float
    w: float
    z0: float

    def __call__(self, s: Array) -> Array:
        w, B = self.w, self.B
        return np.stack(
            [self.A * np.sin(w * s), B * np.cos(2 * w * s) - B, self.z0 + self.C * np.sin(3 * w * s)], axis=1
        )


@dataclass(frozen=True)
class _Zigzag:
    """x sweeps back and forth over ±L while z zig-zags (a rounded triangle wave of peak-to-peak ``dz``)
    ``n_zig`` times per sweep."""

    L: float
    w: float
    z0: float
    dz: float
    n_zig: int
    k: float = 0.9  # rounding of the triangle's corners (1 would be sharp)

    def __call__(self, s: Array) -> Array:
        w = self.w
        tri = np.arcsin(self.k * np.sin(self.n_zig * w * s)) / float(np.arcsin(self.k))
        return np.stack([self.L * np.sin(w * s), np.zeros_like(s), self.z0 + self.dz / 2 * tri], axis=1)


def _circle(R: float, period: float, z: float) -> PositionFn:
    return _Circle(R, 2 * np.pi / period, z)


def _figure_eight(A: float, B: float, period: float, z: float) -> PositionFn:
    return _FigureEight(A, B, 2 * np.pi / period, z)


def _rounded_square(a: float, period: float, z: float) -> PositionFn:
    return _RoundedSquare(a, 2 * np.pi / period, z)


def _helix(R: float, period: float, z0: float, dz: float, z_period: float) -> PositionFn:
    return _Helix(R, 2 * np.pi / period, z0, dz, 2 * np.pi / z_period)


def _lissajous(A: float, B: float, C: float, period: float, z0: float) -> PositionFn:
    return _Lissajous(A, B, C, 2 * np.pi / period, z0)


def _zigzag(L: float, period: float, z0: float, dz: float, n_zig: int) -> PositionFn:
    return _Zigzag(L, 2 * np.pi / period, z0, dz, n_zig)


TRAJECTORY_PARAMETERS: dict[str, dict[str, float]] = {
    "circle": {"radius_m": 1.0, "period_s": 6.0, "altitude_m": 1.0},
    "figure_eight": {"half_width_m": 1.2, "half_height_m": 0.6, "period_s": 8.0, "altitude_m": 1.0},
    "rounded_square": {"half_side_m": 1.0, "period_s": 8.0, "altitude_m": 1.0},
    "helix": {"radius_m": 0.8, "period_s": 5.0, "altitude_m": 0.6, "climb_m": 1.2, "climb_period_s": 10.0},
    "lissajous": {"a_m": 1.2, "b_m": 0.8, "c_m": 0.4, "period_s": 10.0, "altitude_m": 1.2},
    "zigzag": {"half_length_m": 1.2, "period_s": 10.0, "altitude_m": 1.2, "amplitude_m": 0.8, "zigs": 2.0},
}
TRAJECTORY_NAMES = tuple(TRAJECTORY_PARAMETERS)


def make_trajectory(name: str, duration_s: float = 20.0, speed_scale: float = 1.0) -> Trajectory:
    """One of the six tracking trajectories (``TRAJECTORY_NAMES``).

    Parameters
    ----------
    name : str
        ``circle``, ``figure_eight``, ``rounded_square``, ``helix``, ``lissajous`` or ``zigzag``.
    duration_s : float, default 20.0
        The length [s].
    speed_scale : float, default 1.0
        > 1 shortens every period (a faster trajectory).

    Returns
    -------
    Trajectory
        Positions, velocities and accelerations as functions of time.
    """
    if name not in TRAJECTORY_PARAMETERS:
        raise ConfigurationError(f"unknown trajectory {name!r}; valid: {list(TRAJECTORY_NAMES)}")
    speed_scale = real_number(speed_scale, "speed_scale")
    duration_s = real_number(duration_s, "duration_s")
    if not (math.isfinite(speed_scale) and speed_scale > 0):
        raise ConfigurationError(f"speed_scale must be a finite number > 0; got {speed_scale}")
    if not (math.isfinite(duration_s) and duration_s > 0):
        raise ConfigurationError(f"duration_s must be a finite number > 0 [s]; got {duration_s}")
    P = dict(TRAJECTORY_PARAMETERS[name])
    for k in list(P):
        if k.endswith("period_s"):
            P[k] = P[k] / speed_scale
    if name == "circle":
        fn = _circle(P["radius_m"], P["period_s"], P["altitude_m"])
    elif name == "figure_eight":
        fn = _figure_eight(P["half_width_m"], P["half_height_m"], P["period_s"], P["altitude_m"])
    elif name == "rounded_square":
        fn = _rounded_square(P["half_side_m"], P["period_s"], P["altitude_m"])
    elif name == "helix":
        fn = _helix(P["radius_m"], P["period_s"], P["altitude_m"], P["climb_m"], P["climb_period_s"])
    elif name == "lissajous":
        fn = _lissajous(P["a_m"], P["b_m"], P["c_m"], P["period_s"], P["altitude_m"])
    else:
        fn = _zigzag(P["half_length_m"], P["period_s"], P["altitude_m"], P["amplitude_m"], int(P["zigs"]))
    return Trajectory(name, fn, float(duration_s), params=P)


@dataclass(frozen=True)
class ObstacleDetour:
    """A U-turn around a vertical cylinder: straight in along ``y = c_y − R``, a half circle of radius R
    around the cylinder's far side, straight back along ``y = c_y + R``; constant speed with smooth start and
    stop (arc-length parametrisation).

    The default R is the obstacle radius plus the vehicle radius: the desired path grazes the obstacle,
    as the desired trajectory of the paper's Fig. 4 wraps around it.

    Parameters
    ----------
    center_m : tuple of float
        The cylinder's axis ``(x, y)`` [m].
    path_radius_m : float
        R, the radius of the half circle [m].
    speed_m_s : float
        The constant path speed [m/s].
    approach_m : float
        The length of each straight leg [m].
    altitude_m : float
        The constant altitude [m].
    """

    center_m: tuple[float, float]
    path_radius_m: float
    speed_m_s: float
    approach_m: float
    altitude_m: float

    @property
    def length_m(self) -> float:
        """The path length [m]."""
        return 2 * self.approach_m + np.pi * self.path_radius_m

    @property
    def duration_s(self) -> float:
        """Travel time including 1 s ramps at start and stop, plus 1 s hover at the end."""
        return self.length_m / self.speed_m_s + 2.0

    def _arc_position(self, s: Array) -> Array:
        """The position at path length ``s``; before 0 and past the end the straight legs go on (the path's
        central differences at its ends, in :meth:`Trajectory.sample`, then see the legs, not a clipped point)."""
        cx, cy = self.center_m
        R, L = self.path_radius_m, self.approach_m
        x = np.empty_like(s)
        y = np.empty_like(s)
        a = s <= L
        x[a], y[a] = cx - L + s[a], cy - R
        b = (s > L) & (s <= L + np.pi * R)
        th = (s[b] - L) / R - np.pi / 2
        x[b], y[b] = cx + R * np.cos(th), cy + R * np.sin(th)
        c = s > L + np.pi * R
        x[c], y[c] = cx - (s[c] - L - np.pi * R), cy + R
        return np.stack([x, y, np.full_like(s, self.altitude_m)], axis=1)

    def trajectory(self) -> Trajectory:
        """The detour as a :class:`Trajectory`."""
        return Trajectory("obstacle_detour", _DetourPath(self), self.duration_s, ramp_s=_DETOUR_RAMP_S,
                          params={"path_radius_m": self.path_radius_m, "speed_m_s": self.speed_m_s,
                                  "approach_m": self.approach_m})


_DETOUR_RAMP_S = 1.0


@dataclass(frozen=True)
class _DetourPath:
    """The detour's position at the ramped time (a dataclass, not a closure: picklable)."""

    detour: ObstacleDetour

    def __call__(self, s_time: Array) -> Array:
        d, T = self.detour, _DETOUR_RAMP_S
        v = d.speed_m_s
        # s_time is already ramped at the start; ramp down at the end symmetrically
        t_end = d.length_m / v + T / 2  # ramped time at which the path length is reached
        s_arc = v * s_time
        over = s_time > t_end - T
        if np.any(over):
            x = np.clip((s_time[over] - (t_end - T)) / T, 0.0, 1.0)
            # decelerate with the mirror of the start ramp
            s_arc[over] = v * (t_end - T) + v * T * (x - (x**3 - 0.5 * x**4))
        return d._arc_position(s_arc)
