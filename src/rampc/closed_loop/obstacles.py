"""Obstacles as constraints of the controller: the paper's convexification of a keep-out cylinder.

A non-convex keep-out region is replaced, at every stage ``i`` of the horizon, by the half-plane tangent to
the inflated cylinder at the point the previous plan predicted for that stage (at the reference on the first
step). A :data:`HalfplaneGenerator` is the general form: ``(window, previous_plan) ↦ (a, b)`` with one row
``a_iᵀ x_i ≤ b_i`` per stage.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from rampc import _kernel as _k
from rampc._checked import checked
from rampc.config import check_field_types
from rampc.errors import ConfigurationError
from rampc.linear.lti import Array

# (reference window (N+1, nx), previous verified plan (N+1, nx) or None) -> (normals (N+1, nx), offsets (N+1,))
HalfplaneGenerator = Callable[[Array, Array | None], tuple[Array, Array]]


@dataclass(frozen=True)
class Cylinder:
    """A vertical cylinder (infinite height) that a vehicle of radius ``vehicle_radius_m`` must not touch.

    Parameters
    ----------
    center_m : tuple of float
        ``(x, y)`` of the axis [m].
    radius_m : float
        The cylinder's radius [m].
    vehicle_radius_m : float, default 0.0
        Added to the radius for the constraint [m].
    """

    center_m: tuple[float, float]
    radius_m: float
    vehicle_radius_m: float = 0.0

    def __post_init__(self) -> None:
        check_field_types(self, "Cylinder")  # center_m two finite numbers, the radii finite numbers
        if not self.radius_m > 0:
            raise ConfigurationError(f"Cylinder.radius_m must be a finite number > 0; got {self.radius_m}")
        if not self.vehicle_radius_m >= 0:
            raise ConfigurationError(f"Cylinder.vehicle_radius_m must be a finite number ≥ 0; got "
                                     f"{self.vehicle_radius_m}")

    @property
    def keep_out_m(self) -> float:
        """The radius the vehicle's centre must stay outside of: cylinder plus vehicle."""
        return self.radius_m + self.vehicle_radius_m

    def halfplanes(self, positions_xy: Array, nx: int = 6, ix: int = 0, iy: int = 2,
                   toward: tuple[float, float] | None = None) -> tuple[Array, Array]:
        """Tangent half-planes at the points ``positions_xy`` (N+1, 2): ``n_iᵀ(p − c) ≥ R + r_v`` written as
        ``a_iᵀ x ≤ b_i`` on a state of ``nx`` entries with the positions at ``ix``, ``iy``; ``n_i`` is the unit
        vector from the axis to the point. A point exactly on the axis has no such direction: it takes the
        direction from the axis to ``toward`` (the vehicle's position ``(x, y)``, say), or +x without one (or
        when ``toward`` is on the axis too) — any unit normal excludes the whole cylinder."""
        p = _k.as_kernel_array(positions_xy)
        if p.ndim != 2 or p.shape[1] != 2:
            raise ConfigurationError(f"Cylinder.halfplanes takes points of shape (k, 2); got {p.shape}")
        cx, cy = float(self.center_m[0]), float(self.center_m[1])
        _check_columns("Cylinder.halfplanes", nx, ix, iy)
        fx, fy = _direction(toward, cx, cy)
        a, b = np.zeros((p.shape[0], nx)), np.empty(p.shape[0])
        _k.tangent_halfplanes(p, cx, cy, self.keep_out_m, ix, iy, a, b, fx, fy)
        return a, b

    def clearance(self, positions_xyz: Array) -> Array:
        """Distance of each point to the inflated cylinder (< 0: collision)."""
        d = np.linalg.norm(positions_xyz[:, :2] - np.asarray(self.center_m), axis=1)
        return d - self.keep_out_m


def _direction(toward: tuple[float, float] | None, cx: float, cy: float) -> tuple[float, float]:
    """``toward − c`` as two floats for the kernels (0, 0 without ``toward``: +x there)."""
    if toward is None:
        return 0.0, 0.0
    try:
        if len(toward) != 2:
            raise ValueError
        return float(toward[0]) - cx, float(toward[1]) - cy
    except (TypeError, ValueError):
        raise ConfigurationError(f"toward must be a point (x, y); got {toward!r}") from None


def _check_columns(where: str, nx: int, ix: int, iy: int) -> None:
    """The positions' columns inside the state (the kernels write ``a[i, ix]``, ``a[i, iy]`` unchecked)."""
    if not (0 <= ix < nx and 0 <= iy < nx):
        raise ConfigurationError(f"{where}: the positions at ix = {ix}, iy = {iy} need 0 ≤ index < nx = {nx}")


class CylinderGenerator:
    """The half-plane generator of one or more cylinders (what :func:`cylinder_generator` returns): a plain
    object, so that a controller with obstacles can be pickled (a worker process, a saved design) and copied.

    ``generator(window, plan) ↦ (normals (N+1, nx), offsets (N+1,))``: per stage, the tangent half-plane of the
    cylinder nearest (by clearance) to the previous plan's point for that stage, shifted by one stage (the
    window's points when ``plan`` is None).

    Parameters
    ----------
    cylinders : tuple of Cylinder
        The obstacles (at least one).
    nx : int
        The stacked state's size.
    ix, iy : int
        The positions of x and y in the stacked state.
    """

    @checked()
    def __init__(self, cylinders: tuple[Cylinder, ...], nx: int, ix: int, iy: int) -> None:
        if not cylinders:
            raise ConfigurationError("cylinder_generator needs at least one Cylinder")
        _check_columns("cylinder_generator", nx, ix, iy)
        self.cylinders = tuple(cylinders)
        self.nx, self.ix, self.iy = nx, ix, iy
        c0 = cylinders[0]
        # one cylinder: the step's one compiled call (_kernel.plan_tangents) takes these
        self._one = (float(c0.center_m[0]), float(c0.center_m[1]), float(c0.keep_out_m)) if len(cylinders) == 1 \
            else None

    def __call__(self, window: Array, plan: Array | None, position: tuple[float, float] | None = None
                 ) -> tuple[Array, Array]:
        """The half-planes of one solve; ``position``: the vehicle's ``(x, y)``, whose direction from a cylinder's
        axis a point on that axis takes (:meth:`Cylinder.halfplanes`'s ``toward``; +x without it)."""
        nx, ix, iy = self.nx, self.ix, self.iy
        w = _k.as_kernel_array(window)
        if w.ndim != 2 or w.shape[1] != nx:
            raise ConfigurationError(f"the half-plane generator takes a window (N+1, {nx}); got {w.shape}")
        p = w if plan is None else _k.as_kernel_array(plan)
        if p.shape != w.shape:
            raise ConfigurationError(f"the previous plan {p.shape} and the window {w.shape} differ in shape")
        if self._one is not None:  # the same half-planes as the general form below, in one compiled call
            a, b = np.zeros((w.shape[0], nx)), np.empty(w.shape[0])
            cx, cy, ko = self._one
            fx, fy = _direction(position, cx, cy)
            _k.plan_tangents(w, p, plan is not None, cx, cy, ko, ix, iy, a, b, fx, fy)
            return a, b
        window, plan = w, (None if plan is None else p)
        cols = np.array([ix, iy])
        if plan is not None and np.isfinite(plan).all():
            # the previous plan shifted by one stage (its last point repeated): the prediction for this step
            pts = np.empty((plan.shape[0], 2))
            pts[:-1, 0] = plan[1:, ix]
            pts[:-1, 1] = plan[1:, iy]
            pts[-1] = pts[-2] if plan.shape[0] > 1 else plan[-1, cols]
        else:
            pts = window[:, cols]
        cylinders = self.cylinders
        pts3 = np.column_stack([pts, np.zeros(len(pts))])
        clr = np.stack([c.clearance(pts3) for c in cylinders])  # (n_cyl, N+1)
        pick = np.argmin(clr, axis=0)
        a = np.zeros((len(pts), nx))
        b = np.zeros(len(pts))
        for j, c in enumerate(cylinders):
            m = pick == j
            if np.any(m):
                a[m], b[m] = c.halfplanes(pts[m], nx, ix, iy, position)
        return a, b


@checked()
def cylinder_generator(cylinders: tuple[Cylinder, ...], nx: int, ix: int, iy: int) -> HalfplaneGenerator:
    """The convexification of one or more cylinders: per stage, the tangent half-plane of the cylinder nearest
    (by clearance) to the previous plan's point for that stage (the MPC takes one half-plane per stage).

    Parameters
    ----------
    cylinders : tuple of Cylinder
        The obstacles.
    nx : int
        The stacked state's size.
    ix, iy : int
        The positions of x and y in the stacked state.

    Returns
    -------
    CylinderGenerator
        ``(window, plan) ↦ (normals (N+1, nx), offsets (N+1,))``, the half-planes of one solve; a plan that is
        None or not finite everywhere is not used (the tangents are at the window's points).
    """
    return CylinderGenerator(cylinders, nx, ix, iy)
