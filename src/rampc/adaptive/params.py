"""The axis model (the known part of the paper's plant (1)) and the parameter box Θ × Ξ (Assumption 1)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from rampc._checked import check_fields
from rampc._inputs import ReadOnlyRecord
from rampc.errors import ConfigurationError, DesignConditionError
from rampc.linear.lti import Array, as_matrix, as_vector, controllability_matrix, is_controllable


@dataclass(frozen=True)
class ParameterBox(ReadOnlyRecord):
    """Θ × Ξ: boxes ``θ_min ≤ θ ≤ θ_max`` (Assumption 1) and ``ξ_min ≤ ξ ≤ ξ_max``.

    Orthogonal projection onto a box is component-wise clipping, so the projection in (4) is exact.

    Parameters
    ----------
    theta_min, theta_max : ndarray, shape (n,)
        The bounds of θ (``theta_min ≤ theta_max``).
    xi_min, xi_max : float
        The bounds of ξ (finite, ``xi_min ≤ xi_max``).

    Examples
    --------
    >>> import numpy as np
    >>> from rampc.adaptive import ParameterBox
    >>> box = ParameterBox(np.array([-0.1, -0.6]), np.array([0.1, 0.2]), -4.0, 4.0)
    >>> box.project(np.array([0.5, 0.0, -9.0])).tolist()
    [0.1, 0.0, -4.0]
    """

    theta_min: Array
    theta_max: Array
    xi_min: float
    xi_max: float

    def __post_init__(self) -> None:
        check_fields(self)
        tmin = as_vector("theta_min", self.theta_min)
        tmax = as_vector("theta_max", self.theta_max, tmin.size)
        if np.any(tmin > tmax):
            i = int(np.flatnonzero(tmin > tmax)[0])
            raise ConfigurationError(
                f"Θ is empty: theta_min[{i}] = {tmin[i]} > theta_max[{i}] = {tmax[i]}; swap or widen the bounds"
            )
        if not (np.isfinite(self.xi_min) and np.isfinite(self.xi_max)) or self.xi_min > self.xi_max:
            raise ConfigurationError(f"Ξ = [{self.xi_min}, {self.xi_max}] must be a finite, non-empty interval")
        tmin.setflags(write=False)
        tmax.setflags(write=False)
        object.__setattr__(self, "theta_min", tmin)
        object.__setattr__(self, "theta_max", tmax)
        object.__setattr__(self, "xi_min", float(self.xi_min))
        object.__setattr__(self, "xi_max", float(self.xi_max))

    @classmethod
    def symmetric(cls, theta_half_width: ArrayLike, xi_half_width: float) -> ParameterBox:
        """The symmetric box ``|θ_i| ≤ theta_half_width_i``, ``|ξ| ≤ xi_half_width`` (a class method)."""
        w = np.abs(as_vector("theta_half_width", theta_half_width))
        return cls(-w, w, -abs(float(xi_half_width)), abs(float(xi_half_width)))

    @property
    def n(self) -> int:
        """The dimension of θ."""
        return int(self.theta_min.size)

    @property
    def lower(self) -> Array:
        """Lower corner of Θ × Ξ as one vector ``[θ_min, ξ_min]``."""
        return np.concatenate([self.theta_min, [self.xi_min]])

    @property
    def upper(self) -> Array:
        """``(θ_max, ξ_max)`` stacked."""
        return np.concatenate([self.theta_max, [self.xi_max]])

    @property
    def L_theta(self) -> float:
        """``L_θ = max_{θ∈Θ} ‖θ‖₁`` of (7)."""
        return float(np.sum(np.maximum(np.abs(self.theta_min), np.abs(self.theta_max))))

    @property
    def L_xi(self) -> float:
        """``L_ξ = max_{ξ∈Ξ} |ξ|`` of (7)."""
        return float(max(abs(self.xi_min), abs(self.xi_max)))

    @property
    def rho_max(self) -> float:
        """``ρ_max = 4 max_{ρ∈Θ×Ξ} ‖ρ‖²`` of (12)."""
        return float(4.0 * np.sum(np.maximum(self.lower**2, self.upper**2)))

    def project(self, rho: Array) -> Array:
        """Orthogonal (Euclidean) projection onto Θ × Ξ."""
        return np.minimum(np.maximum(rho, self.lower), self.upper)

    def contains(self, rho: ArrayLike, tol: float = 0.0) -> bool:
        """Whether ``ρ = (θ, ξ)`` lies in Θ × Ξ (within ``tol``)."""
        r = np.asarray(rho, dtype=float)
        return bool(np.all(r >= self.lower - tol) and np.all(r <= self.upper + tol))

    def vertices(self) -> Array:
        """All ``2^(n+1)`` corners of Θ × Ξ, shape ``(2^(n+1), n+1)``."""
        lo, hi = self.lower, self.upper
        m = lo.size
        idx = (np.arange(2**m)[:, None] >> np.arange(m)[None, :]) & 1
        return np.where(idx == 1, hi, lo)

    def sample(self, rng: np.random.Generator, size: int) -> Array:
        """A uniform random ``(θ, ξ)`` in the box from ``rng``."""
        return rng.uniform(self.lower, self.upper, size=(size, self.lower.size))

    def to_dict(self) -> dict[str, object]:
        """The bounds as plain lists (for JSON)."""
        return {
            "theta_min": self.theta_min.tolist(),
            "theta_max": self.theta_max.tolist(),
            "xi_min": self.xi_min,
            "xi_max": self.xi_max,
        }


@dataclass(frozen=True)
class AxisModel(ReadOnlyRecord):
    """The known part of (1): ``x(k+1) = A x(k) + b_m (u(k) + θᵀx(k) + ξ)``, ``y = c_mᵀ x``.

    Parameters
    ----------
    A
        (n, n) known state matrix.
    b_m
        (n,) input vector; (A, b_m) must be controllable.
    c_m
        (n,) output vector (the regulated output, e.g. position).
    dt
        sample time [s].
    name
        a label used in messages (e.g. the axis ``'x'``).
    state_names
        names (with units) of the state components.
    """

    A: Array
    b_m: Array
    c_m: Array
    dt: float
    name: str = "axis"
    state_names: tuple[str, ...] = field(default=())

    def __post_init__(self) -> None:
        check_fields(self)
        A = as_matrix("A", self.A)
        n = A.shape[0]
        if A.shape != (n, n):
            raise ConfigurationError(f"axis '{self.name}': A must be square; got {A.shape}")
        b = as_vector("b_m", self.b_m, n)
        c = as_vector("c_m", self.c_m, n)
        if not (np.isfinite(self.dt) and self.dt > 0):
            raise ConfigurationError(f"axis '{self.name}': dt must be > 0 s; got {self.dt}")
        if not is_controllable(A, b):
            s = np.linalg.svd(controllability_matrix(A, b), compute_uv=False)
            raise DesignConditionError(
                f"axis '{self.name}': (A, b_m) is not controllable (controllability matrix singular values "
                f"{np.array2string(s, precision=3)}); the ℓ1 design of Section III-A needs it"
            )
        for v in (A, b, c):
            v.setflags(write=False)
        object.__setattr__(self, "A", A)
        object.__setattr__(self, "b_m", b)
        object.__setattr__(self, "c_m", c)
        if not self.state_names:
            object.__setattr__(self, "state_names", tuple(f"x{i}" for i in range(n)))

    @property
    def n(self) -> int:
        """The state dimension."""
        return int(self.A.shape[0])

    @property
    def b0(self) -> Array:
        """``b_0 = b_m / (b_mᵀ b_m)`` of (4)."""
        return self.b_m / float(self.b_m @ self.b_m)
