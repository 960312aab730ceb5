"""Actuator authority of a quadrotor: the motor mixer with per-motor thrust limits and a saturation policy.

An X-configuration quadrotor with arm length ``l`` has the motor forces ``f = (f_1 … f_4)`` (front-right,
back-right, back-left, front-left) and produces

    T = Σ f_i,   τ_φ = d (f_3 + f_4 − f_1 − f_2),   τ_θ = d (f_1 + f_4 − f_2 − f_3),   d = l / √2

(collective thrust, roll and pitch torques; the yaw torque is held at zero by the alternating spin directions).
Thrust and attitude torques share the motors: a torque demand near full thrust saturates them, and tilting
costs vertical thrust (``T cos φ cos θ``). Each motor is limited to ``[0, f_max]``. Saturation policies:

* ``"proportional"``: the whole demand ``(T, τ_φ, τ_θ)`` is scaled by the largest factor that fits;
* ``"vertical_priority"``: the collective thrust is kept (clipped to ``[0, 4 f_max]``) and the torques are scaled
  down until the motors fit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from rampc._checked import check_fields
from rampc.errors import ConfigurationError

POLICIES = ("proportional", "vertical_priority")
# signs of (τ_φ, τ_θ) per motor: front-right, back-right, back-left, front-left
_ROLL = (-1.0, -1.0, 1.0, 1.0)
_PITCH = (1.0, -1.0, -1.0, 1.0)


@dataclass(frozen=True)
class MotorMixer:
    """Allocation of ``(T, τ_φ, τ_θ)`` to four motors within ``[0, f_max_N]`` each (the equations: the module
    docstring of ``rampc.plants.actuators``).

    Parameters
    ----------
    arm_m : float
        The arm length [m].
    f_max_N : float
        The largest thrust of one motor [N].
    policy : str, default "proportional"
        ``"proportional"`` (scale the whole demand) or ``"vertical_priority"`` (keep the thrust, scale the torques).
    """

    arm_m: float
    f_max_N: float
    policy: str = "proportional"

    def __post_init__(self) -> None:
        check_fields(self)
        if not (math.isfinite(self.arm_m) and self.arm_m > 0):
            raise ConfigurationError(f"MotorMixer.arm_m must be a finite number > 0; got {self.arm_m}")
        if not (math.isfinite(self.f_max_N) and self.f_max_N > 0):
            raise ConfigurationError(f"MotorMixer.f_max_N must be a finite number > 0; got {self.f_max_N}")
        if self.policy not in POLICIES:
            raise ConfigurationError(f"MotorMixer.policy must be one of {list(POLICIES)}; got {self.policy!r}")

    @property
    def d(self) -> float:
        """The moment arm of each motor about the roll and pitch axes, ``l/√2`` [m]."""
        return self.arm_m / math.sqrt(2.0)

    def unsaturated(self, T: float, tau_phi: float, tau_theta: float) -> tuple[float, float, float, float]:
        """The motor forces that produce the demand exactly (may leave ``[0, f_max]``)."""
        a, b, c = T / 4.0, tau_phi / (4.0 * self.d), tau_theta / (4.0 * self.d)
        return tuple(a + _ROLL[i] * b + _PITCH[i] * c for i in range(4))  # type: ignore[return-value]

    def fits(self, T: float, tau_phi: float, tau_theta: float, tol: float = 1e-12) -> bool:
        """Whether the demand is achievable without saturation."""
        return all(-tol <= f <= self.f_max_N + tol for f in self.unsaturated(T, tau_phi, tau_theta))

    def allocate(self, T: float, tau_phi: float, tau_theta: float) -> tuple[tuple[float, ...], bool]:
        """Motor forces within the limits, and whether the demand had to be changed (saturation)."""
        f = self.unsaturated(T, tau_phi, tau_theta)
        fm = self.f_max_N
        if all(0.0 <= v <= fm for v in f):
            return f, False
        if self.policy == "vertical_priority":
            Tc = min(max(T, 0.0), 4.0 * fm)
            a = Tc / 4.0
            # torque share per motor: s_i = f_i − T/4; scale it so that a + β s_i ∈ [0, fm] for all i
            shares = [v - T / 4.0 for v in f]
            beta = 1.0
            for s in shares:
                if s > 0:
                    beta = min(beta, (fm - a) / s)
                elif s < 0:
                    beta = min(beta, a / -s)
            beta = max(beta, 0.0)
            return tuple(min(max(a + beta * s, 0.0), fm) for s in shares), True
        # proportional: the largest α ∈ [0, 1] with α·f ∈ [0, fm] (f_i < 0 cannot be fixed by scaling: clipped)
        alpha = 1.0
        for v in f:
            if v > fm:
                alpha = min(alpha, fm / v)
        return tuple(min(max(alpha * v, 0.0), fm) for v in f), True

    def wrench(self, f: tuple[float, ...]) -> tuple[float, float, float]:
        """``(T, τ_φ, τ_θ)`` produced by the motor forces ``f``."""
        d = self.d
        return (f[0] + f[1] + f[2] + f[3], d * (f[2] + f[3] - f[0] - f[1]), d * (f[0] + f[3] - f[1] - f[2]))
