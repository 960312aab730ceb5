"""The command envelope: which paper commands ``[a_x, a_y, v_z]`` a quadrotor can follow without saturating.

The autopilot turns the commands into attitude set-points (``tan θ = a_x/g``, ``tan φ = −a_y cos θ/g``) and a
thrust ``T = m_nom (g + a_z)/(cos φ cos θ)`` with ``a_z = k_vz (v_z,cmd − v_z)``. For these set-points
``cos φ cos θ = g/√(g² + a_x² + a_y²)`` exactly, so in steady flight the demand is

    T = m_nom (g + a_z) √(g² + a_h²) / g,   a_h = √(a_x² + a_y²),

which the four motors (each ``≤ f_max = TW m_nom g/4``) deliver while keeping a share ``ρ`` of every motor for
the attitude torques iff ``(g + a_z) √(g² + a_h²) ≤ (1 − ρ) TW g²``. :func:`command_envelope` splits that budget
into a vertical range ``a_z ∈ [a_z_min, a_z_max]`` (``a_z_max`` first: the reserve to hold altitude, including a
heavier true mass) and a horizontal disc ``a_h ≤ a_h_max`` (also within the tilt limit), and returns a
polyhedral inner approximation: the regular octagon inscribed in the disc and the vertical interval.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from rampc._checked import check_fields, checked
from rampc.errors import ConfigurationError
from rampc.linear.lti import Array

G = 9.81
MAX_THRUST_TO_WEIGHT = 1000.0
"""The largest thrust-to-weight ratio :func:`command_envelope` takes (its budget squared stays far from overflow)."""


@dataclass(frozen=True)
class CommandEnvelope:
    """The envelope ``rows @ [a_x, a_y, a_z] ≤ b``: 8 octagon rows on ``(a_x, a_y)`` and 2 rows on ``a_z``
    (:func:`command_envelope`), and the numbers it came from.

    Parameters
    ----------
    rows : ndarray, shape (10, 3)
        The rows.
    b : ndarray, shape (10,)
        The bounds [m/s²].
    a_h_max : float
        The radius of the horizontal disc the octagon is inscribed in [m/s²].
    a_z_min, a_z_max : float
        The vertical range [m/s²] (in the nominal-mass autopilot's units).
    torque_reserve : float
        The share of each motor kept for attitude torques.
    thrust_to_weight : float
        The vehicle's thrust over its nominal weight.
    """

    rows: Array
    b: Array
    a_h_max: float
    a_z_min: float
    a_z_max: float
    torque_reserve: float
    thrust_to_weight: float

    def contains(self, a: ArrayLike, tol: float = 1e-12) -> bool:
        """Whether the command ``[a_x, a_y, a_z]`` satisfies every row within ``tol``."""
        return bool(np.all(self.rows @ np.asarray(a, dtype=float) <= self.b + tol))



@dataclass(frozen=True)
class VehicleLimits:
    """What a quadrotor states about its authority (:meth:`~rampc.plants.VehicleLimits.of` reads them from
    :class:`~rampc.plants.QuadrotorParams`).

    Parameters
    ----------
    thrust_to_weight : float
        The motors' total thrust over the nominal weight.
    max_tilt_deg : float
        The autopilot's tilt limit [deg].
    vertical_velocity_gain_1_s : float
        The autopilot's ``k_vz`` (``a_z = k_vz (v_z,cmd − v_z)``) [1/s].
    """

    thrust_to_weight: float
    max_tilt_deg: float
    vertical_velocity_gain_1_s: float

    def __post_init__(self) -> None:
        check_fields(self)
        for name in ("thrust_to_weight", "max_tilt_deg", "vertical_velocity_gain_1_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ConfigurationError(f"VehicleLimits.{name} must be a finite number > 0; got {v}")

    @classmethod
    def of(cls, params: object) -> VehicleLimits:
        """The limits stated by a :class:`~rampc.plants.QuadrotorParams` (its nominal-mass autopilot), or by a
        ``rampc.plants.rotorpy.RotorpyParams`` (thrust-to-weight from rotorpy's vehicle parameters,
        ``n k_η ω_max² / (m g)``, and the tilt limit and vertical gain of rampc's autopilot for it).

        Parameters
        ----------
        params : QuadrotorParams or RotorpyParams
            The plant's parameters.

        Returns
        -------
        VehicleLimits
            The stated limits.
        """
        p: Any = params
        if hasattr(p, "quad_params") and hasattr(p, "vehicle"):  # rotorpy
            q = p.quad_params()
            tw = q["num_rotors"] * q["k_eta"] * q["rotor_speed_max"] ** 2 / (q["mass"] * G)
            return cls(float(tw), float(p.max_tilt_deg), float(p.vertical_velocity_gain_1_s))
        return cls(float(params.max_thrust_to_weight), float(params.max_tilt_deg),  # type: ignore[attr-defined]
                   float(params.vertical_velocity_gain_1_s))  # type: ignore[attr-defined]


@checked()
def quadrotor_adaptive_share(params: object, mass_scale_max: float, wind_m_s: float) -> tuple[float, float, float]:
    """The adaptive share ``δ`` of the paper's commands that a quadrotor with these parameters
    (:class:`~rampc.plants.QuadrotorParams`) needs from its ℓ1 layer to carry ``mass_scale_max`` × its nominal mass
    in a wind of ``wind_m_s``: laterally the drag at that relative speed over the nominal mass,
    ``(D₁ v + D₂ v²)/m_nom`` [m/s²] (the lightest vehicle feels the most), vertically the velocity-command offset
    that makes the nominal-mass autopilot lift the heavier vehicle, ``(mass_scale_max − 1) g / k_vz`` [m/s].

    This is the share the plant's *stated* uncertainty needs, not the worst case the ℓ1 layer could add
    (:func:`~rampc.design.adaptive_share_bound`, over Θ × Ξ), which for a small vehicle exceeds its whole
    authority.

    Parameters
    ----------
    params : QuadrotorParams
        The vehicle (nominal mass, drag, ``k_vz``).
    mass_scale_max : float
        The heaviest true mass over the nominal, ≥ 1.
    wind_m_s : float
        The relative air speed the share must cover [m/s], ≥ 0.

    Returns
    -------
    tuple of float
        ``(δ_x [m/s²], δ_y [m/s²], δ_z [m/s])``.
    """
    if not (math.isfinite(wind_m_s) and wind_m_s >= 0):
        raise ConfigurationError(f"quadrotor_adaptive_share: wind_m_s must be ≥ 0; got {wind_m_s}")
    if not (math.isfinite(mass_scale_max) and mass_scale_max >= 1):
        raise ConfigurationError(f"quadrotor_adaptive_share: mass_scale_max must be ≥ 1; got {mass_scale_max}")
    m = float(params.nominal_mass_kg)  # type: ignore[attr-defined]
    d1, d2 = params.drag_linear_N_s_m, params.drag_quadratic_N_s2_m2  # type: ignore[attr-defined]
    lat = [(float(d1[i]) * wind_m_s + float(d2[i]) * wind_m_s**2) / m for i in range(2)]
    vz = (mass_scale_max - 1.0) * G / float(params.vertical_velocity_gain_1_s)  # type: ignore[attr-defined]
    return (lat[0], lat[1], vz)


@checked()
def quadrotor_command_rows(env: CommandEnvelope, k_vz: float) -> tuple[Array, Array, Array, tuple[str, ...]]:
    """The envelope as rows ``E c + D x ≤ d`` on the paper's commands ``c = [a_x, a_y, v_z,cmd]`` and the
    stacked state ``[p_x, v_x, p_y, v_y, p_z, v_z]`` (``a_z = k_vz (v_z,cmd − v_z)``): 8 octagon rows, 2 on a_z.

    Parameters
    ----------
    env : CommandEnvelope
        The envelope.
    k_vz : float
        The autopilot's vertical-velocity gain [1/s].

    Returns
    -------
    E : ndarray, shape (10, 3)
        Rows on the commands.
    D : ndarray, shape (10, 6)
        Rows on the stacked state.
    d : ndarray, shape (10,)
        The bounds.
    names : tuple of str
        The rows' labels.
    """
    m = env.rows.shape[0]
    E = np.zeros((m, 3))
    D = np.zeros((m, 6))
    E[:, :2] = env.rows[:, :2]
    E[:, 2] = k_vz * env.rows[:, 2]
    D[:, 5] = -k_vz * env.rows[:, 2]
    names = tuple([f"tilt octagon {j} (≤ {env.b[j]:.3g} m/s²)" for j in range(8)]
                  + [f"a_z ≤ {env.a_z_max:.3g} m/s²", f"a_z ≥ {env.a_z_min:.3g} m/s²"])
    return E, D, env.b.copy(), names


@checked()
def command_envelope(thrust_to_weight: float, max_tilt_deg: float, *, mass_scale_max: float = 1.0,
                     vertical_margin_m_s2: float = 1.0, torque_reserve: float = 0.1,
                     descent_m_s2: float | None = None) -> CommandEnvelope:
    """The envelope from the vehicle's stated limits (see the module docstring).

    Parameters
    ----------
    thrust_to_weight
        the motors' total thrust over the *nominal* weight ``m_nom g``.
    max_tilt_deg
        the autopilot's tilt limit.
    mass_scale_max
        the heaviest true mass the vehicle may carry, over the nominal mass: hovering it takes
        ``a_z = (mass_scale_max − 1) g`` in the nominal-mass autopilot's units, reserved in ``a_z_max``.
    vertical_margin_m_s2
        the vertical acceleration kept beyond that for manoeuvres.
    torque_reserve
        the share ``ρ`` of each motor kept for the attitude torques.
    descent_m_s2
        the largest commanded downward acceleration (default ``g/2``).

    Returns
    -------
    CommandEnvelope
        The octagon and vertical rows with the numbers they came from.

    Raises
    ------
    ConfigurationError
        when the vertical reserve alone exceeds the thrust (the vehicle cannot carry the mass).
    """
    for name, v in (("thrust_to_weight", thrust_to_weight), ("max_tilt_deg", max_tilt_deg),
                    ("mass_scale_max", mass_scale_max)):
        if not (math.isfinite(v) and v > 0):
            raise ConfigurationError(f"command_envelope: {name} must be a finite number > 0; got {v}")
    if thrust_to_weight > MAX_THRUST_TO_WEIGHT:
        raise ConfigurationError(f"command_envelope: thrust_to_weight must be ≤ {MAX_THRUST_TO_WEIGHT:g}; got "
                                 f"{thrust_to_weight}")
    if descent_m_s2 is not None and not 0 < descent_m_s2 <= G:
        raise ConfigurationError(f"command_envelope: descent_m_s2 must be in (0, g = {G}] (a rotor cannot push "
                                 f"down); got {descent_m_s2}")
    if not 0 < max_tilt_deg < 89:
        raise ConfigurationError(f"command_envelope: max_tilt_deg must be in (0, 89); got {max_tilt_deg}")
    if not 0 <= torque_reserve < 1:
        raise ConfigurationError(f"command_envelope: torque_reserve must be in [0, 1); got {torque_reserve}")
    if not (math.isfinite(vertical_margin_m_s2) and vertical_margin_m_s2 >= 0):
        raise ConfigurationError(f"command_envelope: vertical_margin_m_s2 must be ≥ 0; got {vertical_margin_m_s2}")
    budget = (1.0 - torque_reserve) * thrust_to_weight * G * G  # (g + a_z) √(g² + a_h²) ≤ budget
    a_z_max = (mass_scale_max - 1.0) * G + vertical_margin_m_s2
    if (G + a_z_max) * G > budget:
        raise ConfigurationError(
            f"command_envelope: no horizontal authority left: holding {mass_scale_max:g} × the nominal mass with "
            f"{vertical_margin_m_s2:g} m/s² of margin needs a thrust-to-weight of "
            f"{(G + a_z_max) / G / (1 - torque_reserve):.3f}, the vehicle has {thrust_to_weight:g}; lower the mass "
            "or the margin")
    a_h_budget = math.sqrt(max((budget / (G + a_z_max)) ** 2 - G * G, 0.0))
    a_h_max = min(a_h_budget, G * math.tan(math.radians(max_tilt_deg)))
    a_z_min = -(G / 2 if descent_m_s2 is None else float(descent_m_s2))
    inr = a_h_max * math.cos(math.pi / 8)  # the regular octagon inscribed in the disc of radius a_h_max
    ang = np.arange(8) * math.pi / 4
    rows = np.zeros((10, 3))
    rows[:8, 0], rows[:8, 1] = np.cos(ang), np.sin(ang)
    rows[8, 2], rows[9, 2] = 1.0, -1.0
    b = np.concatenate([np.full(8, inr), [a_z_max, -a_z_min]])
    return CommandEnvelope(rows, b, a_h_max, a_z_min, a_z_max, torque_reserve, thrust_to_weight)


@checked(shapes={"a": "3"})
def steady_thrust(a: ArrayLike, nominal_mass_kg: float) -> float:
    """The autopilot's thrust demand for ``[a_x, a_y, a_z]`` in steady flight (tilt at its set-point).

    Parameters
    ----------
    a : array_like, shape (3,)
        The commanded accelerations [m/s²].
    nominal_mass_kg : float
        The mass the autopilot believes [kg].

    Returns
    -------
    float
        ``m_nom (g + a_z) √(g² + a_x² + a_y²) / g`` [N].
    """
    ax, ay, az = (float(v) for v in np.asarray(a, dtype=float))
    return nominal_mass_kg * (G + az) * math.sqrt(G * G + ax * ax + ay * ay) / G


@checked(shapes={"rows": "r n", "Z_generators": "n g", "Z_center": "n"})
def tube_tightening(rows: Array, Z_generators: Array, Z_center: Array | None = None) -> Array:
    """The support ``h_Z(c_j)`` of a zonotope ``Z = c ⊕ G[−1, 1]^p`` in each row direction ``c_j``: what a row on the
    real command loses to the tube (rows already mapped into the state space, e.g. ``F + G K``).

    Parameters
    ----------
    rows : ndarray, shape (m, n)
        The directions.
    Z_generators : ndarray, shape (n, p)
        The generators of Z.
    Z_center : ndarray or None
        The centre of Z (zero when None).

    Returns
    -------
    ndarray, shape (m,)
        The support per row.
    """
    from rampc.sets.zonotope import Zonotope

    gens = np.asarray(Z_generators, dtype=float)
    c = np.zeros(gens.shape[0]) if Z_center is None else np.asarray(Z_center, dtype=float)
    h = Zonotope(c, gens).support(np.atleast_2d(np.asarray(rows, dtype=float)))
    return np.atleast_1d(np.asarray(h, dtype=float))
