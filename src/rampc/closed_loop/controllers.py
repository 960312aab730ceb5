"""The composed controllers: an outer MPC (or none) over per-axis inner loops (ℓ1 or fixed).

* ``rampc`` — robust adaptive MPC: tube MPC on the ℓ1 ideal model → its input is the reference of the
  per-axis ℓ1 controllers (the paper's proposal);
* ``ampc`` — adaptive MPC: nominal MPC (same cost, weights, constraints; x_0 = measurement, no tightening)
  → ℓ1;
* ``l1_only`` — the ℓ1 controllers alone, the desired position as their reference (no MPC, no constraints);
* ``mpc_no_l1`` — the nominal MPC driving the fixed inner loop ``u = −k_mᵀx + k_g r`` per axis (the ℓ1
  controller without adaptation and filter: exactly the ideal model if the plant were (1) with θ = ξ = 0).

A host loop calls :meth:`ComposedController.reset` once and :meth:`ComposedController.step` once per sample
time with the measured state and its reference in any form :class:`~rampc.trajectories.reference.Reference`
takes; the controller builds its horizon window and its obstacle half-planes itself. Build one with
:class:`rampc.design.QuadrotorDesign` or :class:`rampc.design.ControllerDesign`.

The stacked state is the concatenation of the axis states in axis order (for the quadrotor
``[p_x, v_x, p_y, v_y, p_z, v_z]``); the command has one entry per axis.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from rampc import _kernel as _k
from rampc._checked import checked
from rampc._guard import CallGuard, busy, guarded, guarded_copies, read_guarded
from rampc._inputs import ReadOnlyRecord, read_only, read_only_view, real_array, real_number
from rampc.adaptive.controller import _LIMIT as _L1_LIMIT
from rampc.adaptive.controller import L1AdaptiveController
from rampc.closed_loop.monitor import GammaCheck, GammaMonitor
from rampc.closed_loop.obstacles import Cylinder, HalfplaneGenerator, cylinder_generator
from rampc.errors import ConfigurationError, NonFiniteInputError
from rampc.linear.lti import Array
from rampc.mpc.core import LinearMPC, MPCSolution
from rampc.mpc.qp import VALUE_LIMIT
from rampc.trajectories.reference import Reference

_NO_F = np.zeros(0)  # x_prev, r_prev of _kernel.control_step on the first step (not read)

CONTROLLERS = ("rampc", "ampc", "l1_only", "mpc_no_l1")
AXES = ("x", "y", "z")


class RateMismatchError(ConfigurationError):
    """The host calls the controller at a rate other than the design's sample time."""


@dataclass(frozen=True)
class Command(ReadOnlyRecord):
    """One control step (what :meth:`ComposedController.step` returns).

    Parameters
    ----------
    u : ndarray, shape (n_axes,)
        The plant command (the quadrotor's ``[a_x, a_y, v_z]``).
    r : ndarray, shape (n_axes,)
        The references of the inner loops (the MPC input).
    mpc : MPCSolution or None
        The MPC's solution (None without MPC).
    gamma : GammaCheck or None
        The Γ monitor's check of the previous step (None without a monitor or on the first step).
    estimates : ndarray or None
        The ℓ1 estimates ``[θ̂_x, ξ̂_x, …]``.
    window : ndarray or None
        The reference window used (row 0 is the desired state now): the controller's own in
        :meth:`ComposedController.step`, the caller's array in :meth:`ComposedController.step_window`.
    t : float
        The time [s].
    step_ms : float
        The wall time of the whole step [ms].

    Notes
    -----
    ``u``, ``r``, ``estimates`` and the arrays of ``mpc`` and ``gamma`` are read-only: the controller keeps
    ``r`` for the next step's Γ check and the solution's ``x_plan`` for the next half-planes, so a command is a
    record, not a buffer. Copy an array to change it (``cmd.u.copy()``).
    """

    u: Array
    r: Array
    mpc: MPCSolution | None
    gamma: GammaCheck | None = None
    estimates: Array | None = None
    window: Array | None = None
    t: float = float("nan")
    step_ms: float = float("nan")

    @property
    def fallback(self) -> bool:
        """True when the MPC failed and its failure policy produced the input."""
        return self.mpc is not None and self.mpc.fallback is not None

    @property
    def solve_ms(self) -> float:
        """The MPC step time [ms] (NaN without MPC)."""
        return self.mpc.solve_time_s * 1e3 if self.mpc is not None else float("nan")


ControlOutput = Command  # the name of earlier releases


@guarded_copies
class ComposedController:
    """An outer MPC (or none) over per-axis inner loops (ℓ1 or fixed); see the module docstring.

    Parameters
    ----------
    name
        one of ``CONTROLLERS`` (what the composition is: ``rampc`` needs a tube MPC, ...).
    l1
        the per-axis ℓ1 controllers in axis order (their names are the axes).
    mpc
        the outer MPC over the stacked ideal models, or None.
    adaptive
        False for ``mpc_no_l1``: the inner loop is the fixed ``u = −k_mᵀx + k_g r``.
    gamma
        half-widths of Γ (the W of the tube), one per stacked state, to monitor every step (see
        :class:`~rampc.closed_loop.monitor.GammaMonitor`); None: no monitor.
    filter_start
        ``"equilibrium"`` (the filters start holding ``r0``, see :meth:`reset`) or ``"zero"`` (the
        paper's zero initial state of C(z), which the bounds (12)–(16) assume).

    Notes
    -----
    A controller pickles and copies (a worker process, a branch of a run), and a copy steps like the original
    bit for bit. A copy does not take the reference last passed to :meth:`step` (it caches a reference's sampled
    rows by the reference's identity) and samples the one passed to its next step afresh: the same rows, when the
    steps' times are on the grid ``k dt`` (:meth:`~rampc.trajectories.Reference.window`).

    A controller is one loop's state and runs one call at a time: a call (:meth:`step`, :meth:`reset`, …, or a
    call on one of its parts: ``mpc``, ``l1``, ``monitor``) while another thread is inside one raises
    :class:`~rampc.ConcurrentUseError` and changes nothing. Independent controllers run in parallel threads bit
    for bit as alone (the compiled step releases the GIL). A copy (``copy.deepcopy``, ``copy.copy``, ``pickle``)
    is taken under the same guard, from any thread: it waits for a step in progress, a step waits for it, and it is
    the state between two steps (``rampc._guard.guarded_copies``); ``copy.copy`` is a deep copy. A pickle holds
    such a copy: a part pickled beside its controller (``pickle.dumps((ctrl, ctrl.mpc))``) unpickles as a copy of
    its own, not as ``ctrl.mpc`` (pickle the controller and reach the part through it). Reads of the
    estimates and counts (:meth:`estimates`, the parts' ``rho_hat``, ``max_ratio``, …) wait the same way.
    """

    @checked()
    def __init__(
        self,
        name: str,
        l1: Mapping[str, L1AdaptiveController],
        mpc: LinearMPC | None,
        adaptive: bool,
        gamma: ArrayLike | None = None,
        filter_start: str = "equilibrium",
    ) -> None:
        if filter_start not in ("equilibrium", "zero"):
            raise ConfigurationError(f"filter_start must be 'equilibrium' or 'zero'; got {filter_start!r}")
        self.filter_start = filter_start
        if name not in CONTROLLERS:
            raise ConfigurationError(f"unknown controller {name!r}; valid: {list(CONTROLLERS)}")
        if not l1:
            raise ConfigurationError("a composed controller needs at least one axis")
        self.name = name
        self.l1 = dict(l1)
        self.axes = tuple(self.l1)
        self._l1_list = tuple(self.l1[a] for a in self.axes)
        self._l1_steps = tuple(c.step_function for c in self._l1_list)
        dts = {c.model.dt for c in self._l1_list}
        if len(dts) != 1:
            raise ConfigurationError(f"every axis must have the same sample time; got {sorted(dts)}")
        self.dt = float(dts.pop())
        self.orders = tuple(c.model.n for c in self._l1_list)
        self._offsets = tuple(int(v) for v in np.cumsum((0, *self.orders[:-1])))
        self.nx = int(sum(self.orders))
        # the output (position) of each axis inside the stacked state
        self._out_idx = []
        for off, c in zip(self._offsets, self._l1_list, strict=True):
            cv = np.asarray(c.model.c_m, dtype=float)
            j = int(np.argmax(np.abs(cv)))
            if not (cv[j] == 1.0 and np.count_nonzero(cv) == 1):
                raise ConfigurationError(f"axis '{c.model.name}': the output must be one state (c a unit vector); "
                                         f"got c = {cv.tolist()}")
            self._out_idx.append(off + j)
        self.mpc = mpc
        if mpc is not None and (mpc.nx != self.nx or mpc.nu != len(self.axes)):
            raise ConfigurationError(f"the MPC has nx = {mpc.nx}, nu = {mpc.nu}; the axes need nx = {self.nx}, "
                                     f"nu = {len(self.axes)}")
        self.monitor: GammaMonitor | None = None
        if gamma is not None:
            if mpc is not None:
                A, B = mpc.A, mpc.B
            else:
                import scipy.linalg as sla

                A = sla.block_diag(*[c.ideal_model[0] for c in self._l1_list])
                B = sla.block_diag(*[c.ideal_model[1] for c in self._l1_list])
            names = tuple(f"{n.split(' ')[0]}" for c in self._l1_list for n in c.model.state_names)
            self.monitor = GammaMonitor(A, B, gamma, names if len(names) == self.nx else None)
        self.adaptive = adaptive
        # every axis a two-state one with a first-order C(z) (the paper's): the ℓ1 updates of all axes in one
        # compiled call (_kernel.l1_batch) on the axes' own state arrays, all or nothing
        self._l1_batch = adaptive and all(c._fast2 for c in self._l1_list)
        if self._l1_batch:
            self._l1_C = np.stack([c._cn for c in self._l1_list])
            self._l1_S = tuple(c._s for c in self._l1_list)
            self._l1_offs = np.array(self._offsets, dtype=np.int64)
        # with an MPC: its step, the ℓ1 updates and the Γ check in one compiled call (_kernel.control_step) when
        # the MPC's step verifies a candidate; the ℓ1 axes' and the monitor's arrays as a table (_post_table)
        self._fuse = True  # (False: the separate calls, for a test of the one call)
        self._post_tab: Any = None
        self._post_refs: tuple[Any, ...] | None = None  # (the monitor, the arrays of the table: kept alive)
        self._post_lay: tuple[Any, ...] = ()  # the one-call step's output array: its size and slices (_post_table)
        self._post_codes = [_k.POST_NOT_RUN, -1]  # the last one-call step's codes (l1_batch's, the Γ check's)
        self._generators: list[HalfplaneGenerator] = []
        self._cylinders: list[Cylinder] = []
        self._gen: HalfplaneGenerator | None = None
        self._ref_cache: tuple[Any, Reference] | None = None
        self._prev_xr: tuple[Array, Array] | None = None
        self._t_prev: float | None = None
        self.last: Command | None = None
        # one call at a time on the controller and its parts (rampc._guard): a part's own call (mpc.solve,
        # an axis's step) is refused while the controller steps in another thread, and the other way round
        self._guard = CallGuard()
        for c in self._l1_list:
            c._guard = self._guard
        if mpc is not None:
            mpc._share_guard(self._guard)
        if self.monitor is not None:
            self.monitor._guard = self._guard

    @property
    def uses_mpc(self) -> bool:
        """Whether the controller has an MPC (``rampc``, ``ampc``, ``mpc_no_l1``)."""
        return self.mpc is not None

    @property
    def horizon(self) -> int:
        """The MPC's horizon N (0 without MPC)."""
        return self.mpc.N if self.mpc is not None else 0

    # ------------------------------------------------------------------ obstacles
    @guarded
    def add_obstacle(self, obstacle: Cylinder, vehicle_radius: float | None = None) -> None:
        """Keep the vehicle (radius ``vehicle_radius`` [m], default the cylinder's own) out of ``obstacle``;
        the axes named ``x`` and ``y`` are its plane. Needs an MPC (the constraint is the MPC's)."""
        if self.mpc is None:
            raise ConfigurationError(f"controller {self.name!r} has no MPC: obstacles are constraints of the MPC; "
                                     "use 'rampc' or 'ampc'")
        if not isinstance(obstacle, Cylinder):
            raise ConfigurationError(f"add_obstacle takes a Cylinder; got {type(obstacle).__name__} (use "
                                     "add_halfplane_generator for other shapes)")
        if "x" not in self.axes or "y" not in self.axes:
            raise ConfigurationError(f"a cylinder needs axes named 'x' and 'y'; this controller has {self.axes}")
        if vehicle_radius is not None:
            obstacle = Cylinder(obstacle.center_m, obstacle.radius_m, vehicle_radius)  # (its checks: a real ≥ 0)
        # the half-planes' offsets are −(keep-out + n·c), |·| ≤ keep-out + |c|: inside the MPC's numeric domain,
        # or every step would refuse them
        reach = obstacle.keep_out_m + math.hypot(float(obstacle.center_m[0]), float(obstacle.center_m[1]))
        if not reach <= VALUE_LIMIT:
            raise ConfigurationError(
                f"add_obstacle: a cylinder at {tuple(obstacle.center_m)} with keep-out radius "
                f"{obstacle.keep_out_m:.6g} m gives half-plane offsets up to {reach:.3g}, outside the MPC's numeric "
                f"domain |value| ≤ "
                f"{VALUE_LIMIT:.0e}; rescale the units or leave out an obstacle that far")
        self._rebuild_generator([*self._cylinders, obstacle], self._generators)

    @guarded
    def add_halfplane_generator(self, generator: HalfplaneGenerator) -> None:
        """A general per-stage constraint ``(window, previous_plan) ↦ (a (N+1, nx), b (N+1,))``."""
        if self.mpc is None:
            raise ConfigurationError(f"controller {self.name!r} has no MPC: half-planes are constraints of the "
                                     "MPC; use 'rampc' or 'ampc'")
        if not callable(generator):
            raise ConfigurationError("add_halfplane_generator takes a callable (window, plan) -> (a, b)")
        self._rebuild_generator(self._cylinders, [*self._generators, generator])

    @guarded
    def clear_obstacles(self) -> None:
        """Remove every obstacle and half-plane generator."""
        self._cylinders.clear()
        self._generators.clear()
        self._gen = None

    @property
    def obstacles(self) -> tuple[Cylinder, ...]:
        """The obstacles the controller avoids."""
        return tuple(self._cylinders)

    def _rebuild_generator(self, cylinders: list[Cylinder], generators: list[HalfplaneGenerator]) -> None:
        """Take these obstacles and generators (checked first: on an error nothing changes)."""
        gens = list(generators)
        if cylinders:
            ix, iy = self._out_idx[self.axes.index("x")], self._out_idx[self.axes.index("y")]
            gens.insert(0, cylinder_generator(tuple(cylinders), self.nx, ix, iy))
            self._xy = (ix, iy)
        if len(gens) > 1:
            raise ConfigurationError("the MPC takes one half-plane per stage: combine the constraints in one "
                                     "generator (several cylinders are combined for you)")
        self._cylinders, self._generators = cylinders, generators
        self._gen = gens[0] if gens else None

    def halfplanes(self, window: Array, state: ArrayLike | None = None) -> tuple[Array, Array] | None:
        """This step's half-planes from the obstacles and generators (None without any). ``state``: the measured
        state, whose position gives the direction of a cylinder's half-plane at a point on its axis (a reference
        inside an obstacle: :meth:`rampc.closed_loop.Cylinder.halfplanes`)."""
        if self._gen is None:
            return None
        last = self.last.mpc if self.last is not None else None
        plan = None if last is None else last.x_plan
        if not self._cylinders:
            # a user's generator: (window, plan), plan None when not finite (a fallback's)
            if plan is not None and not np.isfinite(plan).all():
                plan = None
            return self._gen(window, plan)
        # the cylinders' generator takes any plan (a non-finite one: the window's points) and the position
        ix, iy = self._xy
        pos = None
        if state is not None:  # a state of real numbers (anything else: the MPC refuses it with its typed error)
            try:
                s = state if type(state) is np.ndarray else np.asarray(state)
            except (TypeError, ValueError):
                s = None
            if s is not None and s.dtype.kind in "fiu" and s.size == self.nx:
                s = s.reshape(-1)
                pos = (float(s[ix]), float(s[iy]))
        return self._gen(window, plan, pos)  # type: ignore[call-arg]

    # ------------------------------------------------------------------ reference
    def reference(self, reference: Any) -> Reference:
        """The :class:`~rampc.trajectories.Reference` of ``reference`` (cached while the same object is passed)."""
        if self._ref_cache is not None and self._ref_cache[0] is reference:
            return self._ref_cache[1]
        ref = Reference.of(reference, self.dt, len(self.axes))
        self._ref_cache = (reference, ref)
        return ref

    def window(self, t: float, reference: Any) -> Array:
        """The MPC's reference window at time ``t``: ``(N+1, nx)`` (one row without MPC)."""
        return self.reference(reference).window(t, self.horizon, self.dt, self.orders)

    # ------------------------------------------------------------------ loop
    def _check_state(self, state: ArrayLike, what: str) -> Array:
        x = real_array(state, what).reshape(-1)
        if x.size != self.nx:
            raise ConfigurationError(f"{what} must have {self.nx} entries (the stacked axis states "
                                     f"{self.axes}); got {x.size}")
        return x

    @guarded
    def reset(self, state: ArrayLike, reference: Any = None, t: float = 0.0) -> None:
        """Start at ``state`` (stacked, any start: hovering or moving) at time ``t``.

        Each ℓ1 filter starts at its equilibrium for the reference ``r0`` = the reference position at ``t`` (when
        a reference is given) or the current position: a vehicle holding ``r0`` is not kicked by the filter's
        start-up. The MPC's warm start, the Γ monitor and the step clock are cleared.
        """
        x = self._check_state(state, "reset state")
        p0 = None
        if reference is not None:
            t = real_number(t, "reset time t")
            if not np.isfinite(t):
                raise NonFiniteInputError(f"reset time t must be finite; got {t}")
            p0 = self.reference(reference).sample([float(t)], order=1)[0][0]
        for i, c in enumerate(self._l1_list):
            xa = x[self._offsets[i] : self._offsets[i] + self.orders[i]]
            if self.filter_start == "zero":
                c.reset(xa)
            else:
                c.reset(xa, r0=float(x[self._out_idx[i]] if p0 is None else p0[i]))
        if self.mpc is not None:
            self.mpc.reset()
        if self.monitor is not None:
            self.monitor.reset()
        self._prev_xr = None
        self._t_prev = None
        self.last = None

    def step(self, t: float, state: ArrayLike, reference: Any) -> Command:
        """One sample at time ``t`` [s]: the measured ``state`` (stacked) and the ``reference`` (callable,
        arrays sampled at the control rate, :class:`~rampc.trajectories.library.Trajectory` or
        :class:`~rampc.trajectories.Reference`) → :class:`Command`.

        Raises :class:`RateMismatchError` when ``t`` does not advance by the design's sample time since the
        previous step (the ℓ1 law and the MPC are discrete-time at that rate; to within 1e-6 dt plus the
        resolution of doubles near ``t``, so that an epoch time ``t₀ + k dt`` is on time) or when doubles near
        ``t`` are more than 1e-3 dt apart (``t`` ≳ 1e12 s at 50 Hz), and
        :class:`~rampc.ConcurrentUseError` (nothing changes) while another thread is inside a call on this
        controller or one of its parts: a controller is one loop's state, one per thread.
        """
        g = self._guard
        if not g.acquire(False) and not g.wait_for_copy():
            raise busy(f"controller {self.name!r}: step")
        try:
            return self._step(t, state, reference)
        finally:
            g.release()

    def _step(self, t: float, state: ArrayLike, reference: Any) -> Command:
        t0 = time.perf_counter()
        if type(t) is not float:
            t = real_number(t, "step time t")
        if not math.isfinite(t):
            raise NonFiniteInputError(f"step time t must be finite; got {t}")
        res = math.ulp(t)  # t's resolution: the gap of two doubles near t is exact to within it
        if res > 1e-3 * self.dt:
            raise RateMismatchError(
                f"step time t = {t:.6g} s: doubles there are {res:.3g} s apart, too coarse to resolve the design's "
                f"sample time dt = {self.dt:.6g} s; count t from the start of the run (t − t_start)")
        if self._t_prev is not None:
            gap = t - self._t_prev
            if abs(gap - self.dt) > 1e-6 * self.dt + res:
                raise RateMismatchError(
                    f"step at t = {t:.6g} s follows t = {self._t_prev:.6g} s: a period of {gap:.6g} s, but the "
                    f"design's sample time is dt = {self.dt:.6g} s ({1 / self.dt:.6g} Hz); call step once every dt "
                    "(run the host at that rate, or design the controller for the host's rate)")
        window = self.window(t, reference)
        hp = self.halfplanes(window, state)
        out = self._step_window(state, window, hp, t, t0)
        self._t_prev = t
        return out

    def step_window(self, x: ArrayLike, ref_window: Array, halfplanes: tuple[Array, Array] | None = None, *,
                    t: float = float("nan")) -> Command:
        """The step on a ready window ``(N+1, nx)`` (row 0 = now) and half-planes (the low-level form)."""
        g = self._guard
        if not g.acquire(False) and not g.wait_for_copy():
            raise busy(f"controller {self.name!r}: step_window")
        try:
            return self._step_window(x, ref_window, halfplanes, t, time.perf_counter())
        finally:
            g.release()

    def _step_window(self, x: ArrayLike, ref_window: Array, halfplanes: tuple[Array, Array] | None, t: float,
                     t0: float) -> Command:
        if self._fuse and self._l1_batch and self.mpc is not None:
            return self._step_fused(x, ref_window, halfplanes, t, t0)
        sol = None
        if self.mpc is not None:
            sol = self.mpc._solve(x, ref_window, None, halfplanes, True, None)
            r = sol.u
        else:
            # ℓ1 alone: the desired positions are the references
            r = np.asarray(ref_window)[0, self._out_idx]
        xa = np.array(x, dtype=float).reshape(-1)  # copies: the monitor keeps them for the next step, the
        ra = np.array(r, dtype=float)  # Command holds a read-only view of r
        return self._after_mpc(sol, xa, ra, ref_window, t, t0)

    def _post_table(self) -> Any:
        """The table of the ℓ1 axes' and the monitor's arrays for ``_kernel.control_step`` (built for the
        current monitor; dropped on a copy: :meth:`__getstate__`)."""
        mon = self.monitor
        if self._post_refs is None or self._post_refs[0] is not mon:
            arrays = None if mon is None else (mon._AB, mon._gamma, mon._inv_gamma, mon._max_ratio, mon._max_excess,
                                               mon._exceedances)
            self._post_tab = _k.post_table(self._l1_C, self._l1_S, self._l1_offs, arrays)
            self._post_refs = (mon, arrays, self._l1_C, self._l1_S, self._l1_offs)
            nx, na = self.nx, self._l1_offs.size
            n = 0 if mon is None else nx
            o = nx + 5 * na
            # out = [x | r | u | estimates (3 per axis) | the Γ check's g and excess (n each, with a monitor)]
            self._post_lay = (o + 2 * n, slice(0, nx), slice(nx, nx + na), slice(nx + na, nx + 2 * na),
                              slice(nx + 2 * na, o), slice(o, o + n), slice(o + n, o + 2 * n))
        return self._post_tab

    def __getstate__(self) -> dict[str, Any]:
        # the tables hold addresses: a copy (deepcopy, pickle) builds its own from its own arrays. The reference
        # cache holds the caller's object: a copy of it would never match the object passed to the copy's step
        # (the cache is by identity), and need not copy (a callable closing over a lock, a generator)
        return {k: (None if k in ("_post_tab", "_post_refs", "_ref_cache") else v) for k, v in self.__dict__.items()}

    def _step_fused(self, x: ArrayLike, ref_window: Array, halfplanes: tuple[Array, Array] | None, t: float,
                    t0: float) -> Command:
        """:meth:`step_window` with the MPC's step, the ℓ1 updates and the Γ check in one compiled call
        (``_kernel.control_step``: the same floats as the separate calls; its outputs are views of one array).
        When the MPC's step needs more than its verified candidates (DAQP, a failure), the ℓ1 updates and the
        check run after it as separate calls."""
        mpc, mon = self.mpc, self.monitor
        tab = self._post_table()
        size, s_x, s_r, s_u, s_est, s_res, s_exc = self._post_lay
        out = np.empty(size)
        prev = self._prev_xr
        xp, rp = prev if prev is not None else (_NO_F, _NO_F)
        codes = self._post_codes  # (solve writes l1_batch's code and the Γ check's hit on every call, or raises)
        sol = mpc._solve(x, ref_window, None, halfplanes, True,  # type: ignore[union-attr]
                         (tab, out, prev is not None, xp, rp, _L1_LIMIT, codes))
        code, hit = codes
        if code == _k.POST_NOT_RUN:  # no verified candidate: the MPC went on alone; the rest as separate calls
            return self._after_mpc(sol, np.array(x, dtype=float).reshape(-1), np.array(sol.u, dtype=float),
                                   ref_window, t, t0)
        xa, ra = out[s_x], out[s_r]
        if code:
            self._l1_refused(code, xa, ra)
        ro = out.view()  # the command's arrays, read-only (Command's Notes); the monitor keeps out's xa and ra
        ro.setflags(write=False)
        chk = None
        if mon is not None:
            if prev is not None:
                chk = mon._record(ro[s_res], ro[s_exc], hit == 1)
            self._prev_xr = (xa, ra)
        return self._command(ro[s_u], ro[s_r], sol, chk, ro[s_est], ref_window, t, t0)

    def _l1_refused(self, code: int, xa: Array, ra: Array) -> None:
        """Raise the error of the axis ``_kernel.l1_batch`` refused (its code; nothing changed on any axis)."""
        i = abs(code) - 1
        offs = self._offsets
        self._l1_list[i]._refuse(1 if code < 0 else 2, xa[offs[i] : offs[i] + 2].tolist(), float(ra[i]))
        raise AssertionError(f"l1_batch refused axis {i} (code {code}) and its step did not")

    def _after_mpc(self, sol: MPCSolution | None, xa: Array, ra: Array, ref_window: Array, t: float,
                   t0: float) -> Command:
        """The ℓ1 updates on the state ``xa`` and the references ``ra`` (the MPC's input, or the reference
        positions without MPC), the Γ check and the command (``xa``, ``ra``: copies the step owns)."""
        if xa.size != self.nx:
            raise ConfigurationError(f"state must have {self.nx} entries; got {xa.size}")
        offs, ords = self._offsets, self.orders
        r = ra
        est = None
        if self._l1_batch:
            u = np.empty(ra.size)
            est = np.empty(3 * ra.size)
            code = _k.l1_batch(self._l1_C, self._l1_S, xa, self._l1_offs, ra, u, est, _L1_LIMIT)
            if code:  # the axis's own step raises its error (nothing changed on any axis)
                self._l1_refused(code, xa, ra)
        elif self.adaptive:  # axis by axis, all or nothing: a sample one axis refuses leaves every axis unchanged
            xs, rs = xa.tolist(), ra.tolist()
            saved = [c._snapshot() for c in self._l1_list]
            try:
                u = np.array([step(xs[offs[i] : offs[i] + ords[i]], rs[i]) for i, step in enumerate(self._l1_steps)])
            except BaseException:
                for c, snap in zip(self._l1_list, saved, strict=True):
                    c._restore(snap)
                raise
        else:
            u = np.empty(len(self._l1_list))
            for i, c in enumerate(self._l1_list):
                u[i] = float(-c.design.k_m @ xa[offs[i] : offs[i] + ords[i]] + c.design.k_g * r[i])
        chk = None
        if self.monitor is not None:
            if self._prev_xr is not None:
                chk = self.monitor._check(self._prev_xr[0], self._prev_xr[1], xa)  # (sizes checked here)
            self._prev_xr = (xa, ra)
        read_only(u)  # (Command's Notes; est None: _command's)
        if est is not None:
            read_only(est)
        return self._command(u, read_only_view(ra), sol, chk, est, ref_window, t, t0)

    def _command(self, u: Array, ra: Array, sol: MPCSolution | None, chk: GammaCheck | None, est: Array | None,
                 ref_window: Array, t: float, t0: float) -> Command:
        if est is None:
            est = self.estimates()
            est.setflags(write=False)
        out = object.__new__(Command)  # the frozen dataclass without its per-field setattr (a tenth of the time)
        out.__dict__.update(u=u, r=ra, mpc=sol, gamma=chk, estimates=est,
                            window=ref_window,
                            t=t, step_ms=(time.perf_counter() - t0) * 1e3)
        self.last = out
        return out

    @read_guarded
    def estimates(self) -> Array:
        """The ℓ1 estimates ``[θ̂_x, ξ̂_x, θ̂_y, ξ̂_y, …]`` flattened (n_a θ + 1 ξ per axis): a new array."""
        return np.array([v for c in self._l1_list for v in c._state()[1]])
