"""The paper's plant (1): ``x(k+1) = A x(k) + b_m (u(k) + θ(k)ᵀ x(k) + ξ(k))``.

θ and ξ may be constant or time-varying; given the box Θ × Ξ of Assumption 1 (``box=``), :meth:`PaperPlant.step`
refuses a step whose θ(k), ξ(k) are outside it, so that a run the guarantees (12)–(16) speak of cannot leave their
premise unnoticed.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import ArrayLike

from rampc._inputs import real_array
from rampc.adaptive.params import ParameterBox
from rampc.errors import ConfigurationError, check_finite
from rampc.linear.lti import Array, as_matrix, as_vector

ThetaSource = ArrayLike | Callable[[int], ArrayLike]
XiSource = float | Callable[[int], float]


class PaperPlant:
    """Simulator of (1) for one axis.

    Parameters
    ----------
    A, b_m
        the plant matrices (the same as the controller's model in the paper's setting).
    theta
        a constant vector θ or a function ``k ↦ θ(k)``.
    xi
        a constant ξ or a function ``k ↦ ξ(k)``.
    dt
        the sample time [s] (a :class:`~rampc.plants.base.Plant` attribute; (1) itself is in samples).
    box
        Θ × Ξ (a :class:`~rampc.adaptive.ParameterBox` of ``n`` θ entries) or None. Given, a constant θ, ξ outside
        it is refused here and a time-varying one at the step where it leaves the box (before anything changes).

    Raises
    ------
    ConfigurationError
        A bad ``dt`` or box, or a constant θ, ξ outside ``box``.
    """

    def __init__(self, A: ArrayLike, b_m: ArrayLike, theta: ThetaSource, xi: XiSource, dt: float = 1.0, *,
                 box: ParameterBox | None = None) -> None:
        if not (np.isfinite(dt) and dt > 0):
            raise ConfigurationError(f"PaperPlant: dt must be a finite number > 0 s; got {dt}")
        self.dt = float(dt)
        self.A = as_matrix("A", A)
        n = self.A.shape[0]
        self.b_m = as_vector("b_m", b_m, n)
        self._theta = theta if callable(theta) else as_vector("theta", theta, n)
        self._xi = xi if callable(xi) else float(xi)
        if box is not None and not isinstance(box, ParameterBox):
            raise ConfigurationError(f"PaperPlant: box must be a rampc.adaptive.ParameterBox or None; got "
                                     f"{type(box).__name__}")
        if box is not None and box.n != n:
            raise ConfigurationError(f"PaperPlant: box has {box.n} θ entries for a plant of {n} states")
        self._box = box
        self._x = np.zeros(n)
        self._k = 0
        if box is not None and not callable(theta) and not callable(xi):
            self._check_box(self.theta(0), self.xi(0), "")

    @property
    def n(self) -> int:
        """The state dimension."""
        return int(self.A.shape[0])

    def theta(self, k: int) -> Array:
        """θ(k) at step ``k``."""
        th = self._theta(k) if callable(self._theta) else self._theta
        return np.asarray(th, dtype=float).ravel()

    def xi(self, k: int) -> float:
        """ξ(k) at step ``k``."""
        return float(self._xi(k) if callable(self._xi) else self._xi)

    @property
    def box(self) -> ParameterBox | None:
        """Θ × Ξ that θ(k), ξ(k) are checked against (None: not checked)."""
        return self._box

    def _check_box(self, th: Array, xi: float, where: str) -> None:
        box = self._box
        if box is None or box.contains(np.append(th, xi)):
            return
        raise ConfigurationError(
            f"PaperPlant: θ{where} = {th.tolist()}, ξ{where} = {xi} is outside the box Θ × Ξ (θ in "
            f"[{box.theta_min.tolist()}, {box.theta_max.tolist()}], ξ in [{box.xi_min}, {box.xi_max}]): Assumption 1, "
            "which the guarantees (12)–(16) rest on, does not hold; widen the box, or build the plant with box=None to "
            "fly outside it. Nothing was updated.")

    def reset(self, x0: ArrayLike, rng: np.random.Generator | None = None) -> Array:
        """Start at ``x0``; ``rng`` is unused (the plant is deterministic; a Plant-protocol argument)."""
        self._x = as_vector("x0", x0, self.n)
        self._k = 0
        return self._x.copy()

    @property
    def state(self) -> Array:
        """The current state (a copy)."""
        return self._x.copy()

    @property
    def true_state(self) -> Array:
        """The current state (a copy; plant (1) is measured exactly)."""
        return self._x.copy()

    def step(self, u: float | ArrayLike) -> Array:
        """Apply ``u(k)`` (a number, or a command of one entry); return ``x(k+1)``."""
        ua = real_array(u, "PaperPlant.step input u").ravel()
        if ua.size != 1:
            raise ConfigurationError(f"PaperPlant.step: one input per step; got {ua.size}")
        u = float(ua[0])
        check_finite("plant input u", u, f"at step k={self._k}")
        th = self.theta(self._k)
        if th.size != self.n:
            raise ConfigurationError(f"θ(k) must have {self.n} entries; got {th.size} at k={self._k}")
        xi = self.xi(self._k)
        self._check_box(th, xi, f"(k={self._k})")
        x = self._x
        self._x = self.A @ x + self.b_m * (float(u) + float(th @ x) + xi)
        self._k += 1
        return self._x.copy()
