"""The quadrotor's controller design: the paper's application (x, y commanded acceleration, z commanded
vertical velocity), as data (:class:`L1Config`, :class:`MPCConfig`) and one builder (:class:`QuadrotorDesign`).

x, y: double integrator with commanded acceleration, state ``[p, v]`` ([m], [m/s]), input [m/s²];
z: commanded vertical velocity through a first-order loop of time constant τ, input [m/s]. All axes are
solved in one MPC: block-diagonal dynamics ``x = [p_x, v_x, p_y, v_y, p_z, v_z]``, inputs
``u = [r_x, r_y, r_z]`` (the ℓ1 references), coupled only through constraints (obstacle half-planes). The
ancillary gain K is placed per axis at ``ω(−ζ ± j√(1−ζ²))`` (continuous-time equivalent). The choice of
Θ, Ξ and of every number is documented in ``docs/quadrotor.md``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike

from rampc._checked import checked, convert
from rampc.adaptive.controller import L1AdaptiveController
from rampc.adaptive.params import AxisModel, ParameterBox
from rampc.closed_loop.controllers import ComposedController
from rampc.config import check_field_types
from rampc.design.checks import MAX_HORIZON, MAX_RATE_HZ, _at_most, _positive
from rampc.design.generic import (
    AxisDesign,
    CommandConstraints,
    ControllerDesign,
    MPCDesign,
    _half_widths,
    discrete_poles,
)
from rampc.errors import ConfigurationError
from rampc.linear.filters import MAX_FILTER_ORDER, LowPassFilter
from rampc.linear.lti import Array, place_poles, zoh
from rampc.sets.polytope import HPolytope
from rampc.sets.zonotope import Zonotope

AXES = ("x", "y", "z")
G = 9.81
STATE_NAMES = ("p_x [m]", "v_x [m/s]", "p_y [m]", "v_y [m/s]", "p_z [m]", "v_z [m/s]")


@dataclass(frozen=True)
class AxisL1Config:
    """ℓ1 design of one axis: poles of A_m, filter C(z), the box Θ × Ξ.

    ``pole_frequency_rad_s`` and ``pole_damping`` give the continuous-time pair
    ``s = ω(−ζ ± j√(1−ζ²))`` mapped by ``z = e^{s dt}``: the eigenvalues of A_m.

    Parameters
    ----------
    pole_frequency_rad_s : float, default 3.0
        ω of the poles of A_m [rad/s].
    pole_damping : float, default 0.85
        ζ of the poles of A_m, in (0, 1).
    filter_bandwidth_rad_s : float, default 20.0
        The bandwidth of the low-pass C(z) [rad/s].
    filter_order : int, default 1
        The order of C(z).
    theta_min, theta_max : tuple of float
        The box Θ (per state: position, velocity).
    xi_min, xi_max : float
        The interval Ξ [the axis input's unit].
    adaptation_gain : float, default 0.02
        γ of (4) (the paper: 1; ``docs/quadrotor.md`` has why 0.02).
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
        check_field_types(self, "l1")
        _positive("l1", pole_frequency_rad_s=self.pole_frequency_rad_s,
                  filter_bandwidth_rad_s=self.filter_bandwidth_rad_s)
        if not (0 < self.pole_damping < 1):
            raise ConfigurationError(f"l1.pole_damping must be in (0, 1); got {self.pole_damping}")
        if not 1 <= self.filter_order <= MAX_FILTER_ORDER:
            raise ConfigurationError(f"l1.filter_order must be an integer in [1, {MAX_FILTER_ORDER}]; got "
                                     f"{self.filter_order}")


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
    """The three axis designs of the quadrotor (``[l1]``, ``[l1.x]``, ``[l1.y]``, ``[l1.z]``); z's nominal model is a
    first-order vertical-velocity loop.

    Parameters
    ----------
    x, y, z : AxisL1Config
        The axes.
    z_velocity_time_constant_s : float, default 0.3
        τ of the z model ``v̇ = (u − v)/τ`` [s] (1/k_vz of the autopilot).
    filter_start : str, default "equilibrium"
        C(z) at reset: ``"equilibrium"`` (holding the start position: no start-up kick) or ``"zero"`` (the paper's,
        the one the bounds (12)–(16) assume).
    """

    x: AxisL1Config = field(default_factory=AxisL1Config)
    y: AxisL1Config = field(default_factory=AxisL1Config)
    z: AxisL1Config = field(default_factory=_z_axis_default)
    z_velocity_time_constant_s: float = 0.3
    # the filter C(z) at start: "equilibrium" (holding the start position: no start-up kick; ours) or "zero"
    # (the paper's zero initial state, the one the bounds (12)-(16) assume)
    filter_start: Literal["equilibrium", "zero"] = "equilibrium"

    def __post_init__(self) -> None:
        check_field_types(self, "l1")
        _positive("l1", z_velocity_time_constant_s=self.z_velocity_time_constant_s)
        if self.filter_start not in ("equilibrium", "zero"):
            raise ConfigurationError(f"l1.filter_start must be 'equilibrium' or 'zero'; got {self.filter_start!r}")

    def axis(self, name: str) -> AxisL1Config:
        """The design of axis ``name`` (``x``, ``y`` or ``z``)."""
        return {"x": self.x, "y": self.y, "z": self.z}[name]


@dataclass(frozen=True)
class MPCConfig:
    """Weights ``Q = qI``, ``R = rI``, ``P = pI`` (or DARE) and constraints, identical for AMPC and RAMPC.

    The MPC input is the reference of the ℓ1 controllers (position-like, [m]); constraining it keeps the
    vehicle in the arena, as in the paper.

    Parameters
    ----------
    horizon : int, default 20
        N.
    q, r, p : float
        ``Q = qI``, ``R = rI``, ``P = pI``.
    terminal : str, default "pI"
        ``"pI"`` or ``"dare"`` (P from the Riccati equation).
    position_min_m, position_max_m : tuple of float
        The position box of X [m].
    velocity_max_m_s : tuple of float
        The velocity bounds of X [m/s].
    input_min_m, input_max_m : tuple of float
        The box U on the ℓ1 references [m].
    solver : str, default "daqp"
        The QP core (the only one).
    on_failure : str, default "hold"
        ``"raise"``, ``"hold"``, ``"ancillary"`` or ``"recover"`` (:class:`~rampc.mpc.LinearMPC`).
    ancillary_frequency_rad_s, ancillary_damping : float
        The poles of ``A + B K`` per axis.
    mrpi_epsilon : float, default 2e-3
        The accuracy of Z.
    mrpi_max_generators : int, default 0
        0: the exact ε-outer mRPI set; > 0: a certified reduction to at most this many generators per axis.
    tube_margin : "auto" or float, default "auto"
        κ of the tube ``(1 + κ) Z`` (:class:`~rampc.mpc.TubeMPC`; ``"auto"``: derived from the design, at least
        1e-6; a number in [0, 0.1]; 0: Z as computed).
    terminal_set : str, default "tracking"
        ``"tracking"`` (terminal ingredients for tracking) or ``"none"`` (the paper's (20)–(21)).
    terminal_lambda : float, default 0.95
        λ of the invariant set for tracking.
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
    on_failure: Literal["raise", "hold", "ancillary", "recover"] = "hold"
    ancillary_frequency_rad_s: float = 5.0
    ancillary_damping: float = 0.9
    mrpi_epsilon: float = 2e-3
    mrpi_max_generators: int = 0  # 0: exact ε-outer mRPI; > 0: certified reduction to ≤ this many per axis
    tube_margin: float | Literal["auto"] = "auto"  # κ of the tube (1 + κ) Z (TubeMPC)
    # terminal ingredients for tracking of the tube MPC (artificial steady state, offset cost, invariant set for
    # tracking); "none" is the paper's (20)-(21) without a terminal set
    terminal_set: Literal["tracking", "none"] = "tracking"
    terminal_lambda: float = 0.95

    def __post_init__(self) -> None:
        check_field_types(self, "mpc")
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
        from rampc.mpc.tube import check_tube_margin

        check_tube_margin(self.tube_margin, "mpc.tube_margin")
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


@dataclass(frozen=True)
class EnvelopeConfig:
    """The command envelope as a constraint of the MPC (``[envelope]``; off by default: the paper has none).

    From the vehicle's stated limits (:class:`~rampc.plants.envelope.VehicleLimits`: thrust-to-weight, tilt,
    vertical gain) :func:`~rampc.plants.command_envelope` gives the commands the motors can follow
    with ``torque_reserve`` of each motor kept for attitude torques and the thrust to carry
    ``mass_scale_max`` × the nominal mass plus ``vertical_margin_m_s2``; the MPC constrains its ideal command
    to that envelope minus the ℓ1 layer's adaptive share (``adaptive_share``: empty = the worst case over
    Θ × Ξ and X, :func:`~rampc.design.adaptive_share_bound`; or 3 numbers [m/s², m/s², m/s]) and the
    tube (``tube_tightening = false``: not by the tube — the plan's commands only, a weaker guarantee for a
    vehicle whose tightened envelope is empty). ``anti_windup`` (independent of ``enabled``; off by default):
    the x, y ℓ1 controllers know the autopilot's tilt clip (±g·tan(tilt)) and feed the applied command to the
    predictor and the filter (``docs/theory.md``).

    Parameters
    ----------
    enabled : bool, default False
        The envelope as a constraint of the MPC.
    mass_scale_max : float, default 1.0
        The heaviest true mass over the nominal that the envelope reserves thrust for.
    vertical_margin_m_s2 : float, default 1.0
        Vertical acceleration kept beyond that [m/s²].
    torque_reserve : float, default 0.1
        The share of each motor kept for attitude torques, in [0, 1).
    adaptive_share : tuple of float
        Empty: the worst case over Θ × Ξ; or ``(δ_x [m/s²], δ_y [m/s²], δ_z [m/s])``.
    anti_windup : bool, default False
        The x, y ℓ1 controllers know the tilt clip.
    tube_tightening : bool, default True
        Tighten the envelope by the tube too.
    """

    enabled: bool = False
    mass_scale_max: float = 1.0
    vertical_margin_m_s2: float = 1.0
    torque_reserve: float = 0.1
    adaptive_share: tuple[float, ...] = ()
    anti_windup: bool = False
    tube_tightening: bool = True

    def __post_init__(self) -> None:
        check_field_types(self, "envelope")
        _positive("envelope", mass_scale_max=self.mass_scale_max)
        if not (np.isfinite(self.vertical_margin_m_s2) and self.vertical_margin_m_s2 >= 0):
            raise ConfigurationError(f"envelope.vertical_margin_m_s2 must be ≥ 0; got {self.vertical_margin_m_s2}")
        if not 0 <= self.torque_reserve < 1:
            raise ConfigurationError(f"envelope.torque_reserve must be in [0, 1); got {self.torque_reserve}")
        if self.adaptive_share and (len(self.adaptive_share) != 3
                                    or not all(np.isfinite(v) and v >= 0 for v in self.adaptive_share)):
            raise ConfigurationError(f"envelope.adaptive_share must be empty (worst case over Θ × Ξ) or 3 numbers ≥ 0 "
                                     f"[a_x m/s², a_y m/s², v_z m/s]; got {list(self.adaptive_share)}")


# ---------------------------------------------------------------------------- the per-axis models
def axis_model(name: str, dt: float, l1: L1Config) -> AxisModel:
    if name in ("x", "y"):
        Ac = np.array([[0.0, 1.0], [0.0, 0.0]])
        Bc = np.array([[0.0], [1.0]])
    elif name == "z":
        tau = l1.z_velocity_time_constant_s
        Ac = np.array([[0.0, 1.0], [0.0, -1.0 / tau]])
        Bc = np.array([[0.0], [1.0 / tau]])
    else:
        raise ConfigurationError(f"unknown axis {name!r}; expected one of {AXES}")
    A, B = zoh(Ac, Bc, dt)
    return AxisModel(A, B[:, 0], np.array([1.0, 0.0]), dt, name, (f"p_{name} [m]", f"v_{name} [m/s]"))


def axis_gain(model: AxisModel, cfg: AxisL1Config) -> np.ndarray:
    return place_poles(model.A, model.b_m, discrete_poles(cfg.pole_frequency_rad_s, cfg.pole_damping, model.dt))


def axis_design(name: str, dt: float, l1: L1Config) -> AxisDesign:
    cfg = l1.axis(name)
    model = axis_model(name, dt, l1)
    return AxisDesign(model, axis_gain(model, cfg), LowPassFilter(cfg.filter_bandwidth_rad_s, dt, cfg.filter_order),
                      ParameterBox(np.asarray(cfg.theta_min), np.asarray(cfg.theta_max), cfg.xi_min, cfg.xi_max),
                      cfg.adaptation_gain)


def axis_controller(name: str, dt: float, l1: L1Config) -> L1AdaptiveController:
    return axis_design(name, dt, l1).controller()


def axis_controllers(dt: float, l1: L1Config) -> dict[str, L1AdaptiveController]:
    return {a: axis_controller(a, dt, l1) for a in AXES}


def state_constraints(cfg: MPCConfig) -> tuple[HPolytope, list[str]]:
    lo, hi = state_bounds(cfg)
    X = HPolytope.box(lo, hi)
    names = [f"{n} ≤ {hi[i]:.4g}" for i, n in enumerate(STATE_NAMES)] + [
        f"{n} ≥ {lo[i]:.4g}" for i, n in enumerate(STATE_NAMES)
    ]
    return X, names


def state_bounds(cfg: MPCConfig) -> tuple[Array, Array]:
    lo = np.empty(6)
    hi = np.empty(6)
    for i in range(3):
        lo[2 * i], hi[2 * i] = cfg.position_min_m[i], cfg.position_max_m[i]
        lo[2 * i + 1], hi[2 * i + 1] = -cfg.velocity_max_m_s[i], cfg.velocity_max_m_s[i]
    return lo, hi


def mpc_design(cfg: MPCConfig, commands: Any = None) -> MPCDesign:
    """The :class:`MPCDesign` of :class:`MPCConfig`: ``Q = qI``, ``R = rI``, ``P = pI`` (or DARE); ``commands``
    a :class:`~rampc.design.generic.CommandConstraints` (the command envelope) or None."""
    lo, hi = state_bounds(cfg)
    _, names = state_constraints(cfg)
    return MPCDesign(
        horizon=cfg.horizon, Q=cfg.q * np.eye(6), R=cfg.r * np.eye(3), x_min=lo, x_max=hi,
        u_min=np.array(cfg.input_min_m), u_max=np.array(cfg.input_max_m),
        P="dare" if cfg.terminal == "dare" else cfg.p * np.eye(6),
        ancillary_frequency_rad_s=cfg.ancillary_frequency_rad_s, ancillary_damping=cfg.ancillary_damping,
        terminal_set=cfg.terminal_set, terminal_lambda=cfg.terminal_lambda, mrpi_epsilon=cfg.mrpi_epsilon,
        mrpi_max_generators=cfg.mrpi_max_generators, tube_margin=cfg.tube_margin, on_failure=cfg.on_failure,
        solver=cfg.solver,
        constraint_names=tuple(names), commands=commands)


# ---------------------------------------------------------------------------- the design object
@dataclass(frozen=True)
class QuadrotorDesign:
    """The whole quadrotor controller design: sample time, per-axis ℓ1 designs (incl. the z-axis time
    constant, Θ/Ξ, filters, hence k_m), MPC weights and constraints, and Γ (6 half-widths of the one-step
    model-error box, in the stacked order; needed for ``rampc``).

    ``QuadrotorDesign(dt=0.02).with_gamma(Γ).build("rampc")`` is RAMPC; ``build("ampc" | "l1_only" |
    "mpc_no_l1")`` the comparisons, with the same weights and constraints.

    Parameters
    ----------
    dt : float, default 0.02
        The control period [s].
    l1 : L1Config
        The ℓ1 designs.
    mpc : MPCConfig
        The MPC's weights and constraints.
    gamma : tuple of float or None
        Γ: 6 half-widths ``[p_x, v_x, p_y, v_y, p_z, v_z]`` (:meth:`~rampc.design.QuadrotorDesign.with_gamma`).
    envelope : EnvelopeConfig
        The command envelope and the anti-windup (off by default).
    vehicle : VehicleLimits or None
        The vehicle's stated limits (needed by the envelope and the anti-windup).

    Examples
    --------
    >>> import numpy as np
    >>> from rampc.design import QuadrotorDesign
    >>> rampc = QuadrotorDesign().with_gamma([0.002, 0.05, 0.002, 0.05, 0.002, 0.045]).build("rampc")
    >>> hover = lambda t: np.array([0.0, 0.0, 1.0])
    >>> x = np.array([0.0, 0.0, 0.0, 0.0, 1.0, 0.0])
    >>> rampc.reset(x, hover)
    >>> rampc.step(0.0, x, hover).mpc.status.value
    'optimal'
    """

    dt: float = 0.02
    l1: L1Config = field(default_factory=L1Config)
    mpc: MPCConfig = field(default_factory=MPCConfig)
    gamma: tuple[float, ...] | None = None
    envelope: EnvelopeConfig = field(default_factory=EnvelopeConfig)
    vehicle: Any = None  # rampc.plants.envelope.VehicleLimits: needed when the envelope is enabled

    def __post_init__(self) -> None:
        check_field_types(self, "QuadrotorDesign")
        _positive("QuadrotorDesign", dt=self.dt)
        _at_most("QuadrotorDesign rate 1/dt", 1.0 / self.dt, MAX_RATE_HZ, "control steps per simulated second")
        if self.gamma is not None:
            g = tuple(float(v) for v in self.gamma)
            if len(g) != 6 or not all(np.isfinite(v) and v > 0 for v in g):
                raise ConfigurationError(f"QuadrotorDesign.gamma must be 6 finite half-widths > 0 "
                                         f"[p_x, v_x, p_y, v_y, p_z, v_z]; got {list(self.gamma)}")
            object.__setattr__(self, "gamma", g)
        if (self.envelope.enabled or self.envelope.anti_windup) and self.vehicle is None:
            raise ConfigurationError("QuadrotorDesign: the command envelope and the anti-windup need the vehicle's "
                                     "limits (vehicle="
                                     "VehicleLimits(thrust_to_weight, max_tilt_deg, vertical_velocity_gain_1_s))")
        cd = self.controller_design()  # every ℓ1 check (Schur A_m, the box, the filter) at construction
        if cd.mpc is not None and cd.mpc.commands is not None:  # an envelope used up by the adaptive share: now
            from rampc.design.generic import command_stage_constraints
            from rampc.errors import EmptyTightenedSetError

            try:
                command_stage_constraints(cd.mpc.commands, [a.controller() for a in cd.axes], cd.mpc.x_min,
                                          cd.mpc.x_max)
            except EmptyTightenedSetError as e:
                raise EmptyTightenedSetError(f"envelope: {e} (envelope.adaptive_share states the share per axis; "
                                             "empty = the worst case over Θ × Ξ)") from None

    @classmethod
    def from_scenario(cls, cfg: Any, gamma: ArrayLike | Zonotope | None = None) -> QuadrotorDesign:
        """The design part of an experiment's ``ScenarioConfig`` (``rampc.experiments.config``)."""
        from rampc.experiments.config import ScenarioConfig
        from rampc.plants.envelope import VehicleLimits

        if not isinstance(cfg, ScenarioConfig):
            raise ConfigurationError(f"QuadrotorDesign.from_scenario takes a rampc.experiments.config.ScenarioConfig; "
                                     f"got {type(cfg).__name__} {cfg!r:.60}")
        gamma = convert(gamma, ArrayLike | Zonotope | None, "QuadrotorDesign.from_scenario: gamma")

        g = _half_widths(gamma)
        env = getattr(cfg, "envelope", EnvelopeConfig())
        vehicle = None
        if env.enabled or env.anti_windup:
            vehicle = VehicleLimits.of(cfg.rotorpy if cfg.plant_model == "rotorpy" else cfg.plant)
        return cls(dt=cfg.dt, l1=cfg.l1, mpc=cfg.mpc, gamma=None if g is None else tuple(g.tolist()), envelope=env,
                   vehicle=vehicle)

    @checked()
    def with_gamma(self, gamma: ArrayLike | Zonotope | None) -> QuadrotorDesign:
        """This design with Γ (6 half-widths, or a box zonotope centred at 0; None: without)."""
        g = _half_widths(gamma)
        return dataclasses.replace(self, gamma=None if g is None else tuple(g.tolist()))

    def axes(self) -> tuple[AxisDesign, ...]:
        """The three :class:`AxisDesign` (with the anti-windup's limits on x, y when it is on)."""
        axes = tuple(axis_design(a, self.dt, self.l1) for a in AXES)
        if self.envelope.anti_windup:
            lim = G * float(np.tan(np.radians(self.vehicle.max_tilt_deg)))
            axes = tuple(dataclasses.replace(a, input_limits=(-lim, lim)) if a.name in ("x", "y") else a for a in axes)
        return axes

    def command_envelope(self) -> Any:
        """The :class:`~rampc.plants.envelope.CommandEnvelope` of the vehicle's limits (None when disabled)."""
        from rampc.plants.envelope import command_envelope

        e = self.envelope
        if not e.enabled:
            return None
        v = self.vehicle
        return command_envelope(v.thrust_to_weight, v.max_tilt_deg, mass_scale_max=e.mass_scale_max,
                                vertical_margin_m_s2=e.vertical_margin_m_s2, torque_reserve=e.torque_reserve)

    def command_constraints(self) -> CommandConstraints | None:
        """The envelope as :class:`~rampc.design.generic.CommandConstraints` on the paper's commands."""
        from rampc.plants.envelope import quadrotor_command_rows

        env = self.command_envelope()
        if env is None:
            return None
        E, D, d, names = quadrotor_command_rows(env, self.vehicle.vertical_velocity_gain_1_s)
        share: Any = tuple(self.envelope.adaptive_share) or "box"
        return CommandConstraints(E, D, d, share, names, self.envelope.tube_tightening)

    def controller_design(self) -> ControllerDesign:
        """The generic :class:`ControllerDesign` this quadrotor design is."""
        return ControllerDesign(self.axes(), mpc_design(self.mpc, self.command_constraints()),
                                None if self.gamma is None else np.asarray(self.gamma), STATE_NAMES,
                                filter_start=self.l1.filter_start)

    @checked()
    def build(self, kind: str = "rampc") -> ComposedController:
        """A fresh controller: ``"rampc" | "ampc" | "l1_only" | "mpc_no_l1"``."""
        return self.controller_design().build(kind)

    @checked()
    def make_mpc(self, kind: Literal["tube", "nominal"], **overrides: Any) -> Any:
        """The outer MPC alone: ``tube`` (needs Γ) or ``nominal``; ``overrides`` replace constructor arguments."""
        return self.controller_design().make_mpc(kind, **overrides)


def ideal_model(controllers: Mapping[str, L1AdaptiveController]) -> tuple[Array, Array]:
    """Block-diagonal ``(A, B)`` of the ideal models (15) of the three axes."""
    import scipy.linalg as sla

    mats = [controllers[a].ideal_model for a in AXES]
    return sla.block_diag(*[m[0] for m in mats]), sla.block_diag(*[m[1] for m in mats])
