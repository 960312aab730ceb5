"""``simulate()``: one closed-loop run of a controller on any :class:`~rampc.plants.base.Plant`, and the
:class:`Recorder` that turns any host loop's steps into the same :class:`SimulationResult` (metrics, saved
``.npz`` + ``.json``, plotted by :mod:`rampc.plotting`)."""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from rampc._inputs import real_array, real_number
from rampc.closed_loop.controllers import Command, ComposedController, RateMismatchError
from rampc.closed_loop.obstacles import Cylinder
from rampc.design.checks import MAX_DURATION_S, _at_most
from rampc.errors import ConfigurationError
from rampc.linear.lti import Array
from rampc.plants.base import Plant


@dataclass(frozen=True)
class SimulationResult:
    """Time series of one run at the control rate (T steps); :meth:`~rampc.closed_loop.SimulationResult.metrics`
    summarises it, :meth:`~rampc.closed_loop.SimulationResult.save` writes it.

    Parameters
    ----------
    controller, task : str
        What ran.
    dt : float
        The control period [s].
    t : ndarray, shape (T,)
        Times [s].
    x_meas : ndarray, shape (T, nx)
        The measurement used at step k.
    x_true : ndarray, shape (T, nx)
        The true state.
    ref : ndarray, shape (T, nx)
        The desired state.
    r : ndarray, shape (T, n_axes)
        The references of the inner loops (MPC inputs).
    u : ndarray, shape (T, n_axes)
        The plant commands.
    x0_plan : ndarray, shape (T, nx)
        The MPC's nominal initial state (NaN without MPC).
    rho_hat : ndarray
        The ℓ1 estimates per step.
    solve_ms : ndarray, shape (T,)
        The MPC step time (NaN without MPC).
    fallback : ndarray of bool, shape (T,)
        Steps whose input came from a failure policy.
    clearance_m : ndarray, shape (T,)
        The minimum clearance over the period's substeps (NaN without obstacle).
    state_violation : ndarray of bool, shape (T,)
        True state outside X (box) or inside the obstacle.
    plans : dict
        Step → planned states (N+1, nx), at the requested times.
    meta : dict
        Conditions, seeds, wall time.
    gamma_ratio : ndarray or None
        ``max_i |γ_i(k−1)|/Γ_i`` from the Γ monitor (NaN at k = 0); None without a monitor.
    position_columns : tuple of int or None
        The positions in the stacked state (None: 0, 2, 4).
    saturation : ndarray or None
        The plant's share of each period with saturated actuators; None when the plant does not tell.
    """

    controller: str
    task: str
    dt: float
    t: Array  # (T,)
    x_meas: Array  # (T, 6) measurement used at step k
    x_true: Array  # (T, 6)
    ref: Array  # (T, 6) desired state
    r: Array  # (T, 3) references of the inner loops (MPC inputs)
    u: Array  # (T, 3) plant commands
    x0_plan: Array  # (T, 6) nominal initial state of the MPC (NaN without MPC)
    rho_hat: Array  # (T, 9) ℓ1 estimates
    solve_ms: Array  # (T,) MPC step time (NaN without MPC)
    fallback: Array  # (T,) bool
    clearance_m: Array  # (T,) min clearance over the period's substeps (NaN without obstacle)
    state_violation: Array  # (T,) bool: true state outside X (box) or inside the obstacle
    plans: dict[int, Array] = field(default_factory=dict)  # step → planned states (N+1, 6)
    meta: dict[str, Any] = field(default_factory=dict)
    gamma_ratio: Array | None = None  # (T,) max_i |γ_i(k−1)|/Γ_i from the Γ monitor (NaN at k = 0); None: no monitor
    position_columns: tuple[int, ...] | None = None  # the positions in the stacked state (None: 0, 2, 4)
    saturation: Array | None = None  # (T,) the plant's share of the period with saturated actuators; None: not told

    def position_error(self) -> Array:
        """``‖p_desired − p_true‖`` per step [m]."""
        cols = list(self.position_columns) if self.position_columns is not None else slice(0, None, 2)
        return np.linalg.norm(self.ref[:, cols] - self.x_true[:, cols], axis=1)

    def metrics(self) -> dict[str, Any]:
        """e (mean position error), RMSE, max error, violations, MPC step-time median and p99 [ms],
        fallbacks; with an obstacle the minimum clearance; with a Γ monitor the exceedance rate."""
        e = self.position_error()
        sm = self.solve_ms[np.isfinite(self.solve_ms)]
        clr = self.clearance_m[np.isfinite(self.clearance_m)]
        out: dict[str, Any] = {
            "mean_position_error_m": float(np.mean(e)),
            "rmse_m": float(np.sqrt(np.mean(e**2))),
            "max_error_m": float(np.max(e)),
            "constraint_violations": int(np.sum(self.state_violation)),
            "solve_ms_median": float(np.median(sm)) if sm.size else None,
            "solve_ms_p99": float(np.percentile(sm, 99)) if sm.size else None,
            "fallbacks": int(np.sum(self.fallback)),
        }
        if clr.size:
            out["min_clearance_m"] = float(np.min(clr))
            out["collision"] = bool(np.min(clr) < 0)
        fb = np.asarray(self.fallback, dtype=bool)
        if fb.size:  # the longest run of consecutive fallback steps
            edges = np.flatnonzero(np.diff(np.concatenate([[0], fb.astype(np.int8), [0]])))
            out["longest_fallback_run"] = int(np.max(edges[1::2] - edges[::2])) if edges.size else 0
        if self.saturation is not None:
            out["motor_saturation_fraction"] = float(np.mean(self.saturation))
            out["steps_with_saturation"] = int(np.sum(self.saturation > 0))
        if self.gamma_ratio is not None:
            g = self.gamma_ratio[np.isfinite(self.gamma_ratio)]
            out["gamma_exceedance_rate"] = float(np.mean(g > 1.0)) if g.size else None
            out["gamma_max_ratio"] = float(np.max(g)) if g.size else None
        return out

    def save(self, path: str | Path) -> None:
        """``path.npz`` (arrays) and ``path.json`` (metadata and metrics)."""
        p = Path(path)
        p.parent.mkdir(parents=True, exist_ok=True)
        arrays = {k: getattr(self, k) for k in ("t", "x_meas", "x_true", "ref", "r", "u", "x0_plan", "rho_hat",
                                                 "solve_ms", "fallback", "clearance_m", "state_violation")}
        if self.gamma_ratio is not None:
            arrays["gamma_ratio"] = self.gamma_ratio
        if self.saturation is not None:
            arrays["saturation"] = self.saturation
        for k, v in self.plans.items():
            arrays[f"plan_{k}"] = v
        np.savez_compressed(p.with_suffix(".npz"), **arrays)
        extra = {} if self.position_columns is None else {"position_columns": list(self.position_columns)}
        p.with_suffix(".json").write_text(json.dumps(
            {"controller": self.controller, "task": self.task, "dt": self.dt, "meta": self.meta,
             "metrics": self.metrics(), **extra}, indent=2, default=float))

    def save_csv(self, path: str | Path) -> None:
        """One CSV row per step (time, states, commands, flags)."""
        cols = ["t"] + [f"{k}_{s}" for k in ("x_true", "x_meas", "ref") for s in
                        ("px", "vx", "py", "vy", "pz", "vz")] + [f"r_{a}" for a in "xyz"] + [f"u_{a}" for a in "xyz"]
        cols += ["solve_ms", "fallback", "clearance_m", "state_violation"]
        data = np.column_stack([self.t, self.x_true, self.x_meas, self.ref, self.r, self.u, self.solve_ms,
                                self.fallback.astype(float), self.clearance_m, self.state_violation.astype(float)])
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        np.savetxt(path, data, delimiter=",", header=",".join(cols), comments="", fmt="%.6g")

    @classmethod
    def load(cls, path: str | Path) -> SimulationResult:
        """A result written by :meth:`~rampc.closed_loop.SimulationResult.save` (``.npz`` + ``.json``), a class method.
        """
        p = Path(path)
        meta = json.loads(p.with_suffix(".json").read_text())
        z = np.load(p.with_suffix(".npz"))
        plans = {int(k[5:]): z[k] for k in z.files if k.startswith("plan_")}
        kw = {k: z[k] for k in z.files if not k.startswith("plan_")}
        pc = meta.get("position_columns")
        return cls(controller=meta["controller"], task=meta["task"], dt=meta["dt"], plans=plans, meta=meta["meta"],
                   position_columns=None if pc is None else tuple(pc), **kw)


def _require_controller(controller: object, who: str) -> None:
    if not isinstance(controller, ComposedController):
        raise ConfigurationError(f"{who}: controller must be a rampc ComposedController (a design's .build()); got "
                                 f"{type(controller).__name__}")


class Recorder:
    """Collects the steps of a closed loop, whoever runs it, into a :class:`SimulationResult`.

    Per step call :meth:`record` with the controller's :class:`Command` and the measured state (and the true
    state, when the host knows it; otherwise the measurement stands for it), then, after the plant moved,
    :meth:`record_plant` with the new true state and the positions passed through during the period (for
    the clearance to ``obstacle`` and the state-box check ``X_bounds``).

    Parameters
    ----------
    controller
        the controller (its name, axes, monitor and MPC horizon are read).
    task
        label of the run.
    obstacle
        a :class:`Cylinder` to measure clearance to (the constraint itself is the controller's).
    X_bounds
        ``(lower, upper)`` of the true state, for the violation count.
    keep_plans_at_s
        times whose MPC plans are kept.
    """

    def __init__(self, controller: ComposedController, task: str = "", *, obstacle: Cylinder | None = None,
                 X_bounds: tuple[Array, Array] | None = None, keep_plans_at_s: tuple[float, ...] = ()) -> None:
        _require_controller(controller, "Recorder")
        if obstacle is not None and not isinstance(obstacle, Cylinder):
            raise ConfigurationError(f"Recorder/simulate: obstacle must be a Cylinder or None; got "
                                     f"{type(obstacle).__name__}")
        if X_bounds is not None:
            if not (isinstance(X_bounds, tuple | list) and len(X_bounds) == 2):
                raise ConfigurationError(f"Recorder/simulate: X_bounds must be (lower, upper) arrays of the stacked "
                                         f"state; got {type(X_bounds).__name__}")
            lo = real_array(X_bounds[0], "X_bounds lower").ravel()
            hi = real_array(X_bounds[1], "X_bounds upper").ravel()
            if lo.size != controller.nx or hi.size != controller.nx:
                raise ConfigurationError(f"Recorder/simulate: X_bounds need {controller.nx} entries each; got "
                                         f"{lo.size} and {hi.size}")
            X_bounds = (lo, hi)
        # a state on its bound up to rounding is not a violation: 1e-9 of the coordinate's own magnitude (an
        # absolute 1e-9 hid a 3 % violation of a box of ±2e-8 and counted rounding of one of ±2e8 as a violation)
        mag = np.zeros(controller.nx) if X_bounds is None else np.maximum(
            np.where(np.isfinite(X_bounds[0]), np.abs(X_bounds[0]), 0.0),
            np.where(np.isfinite(X_bounds[1]), np.abs(X_bounds[1]), 0.0))
        self._x_slack = 1e-9 * mag
        keep = real_array(keep_plans_at_s, "keep_plans_at_s").ravel()
        if not np.isfinite(keep).all():
            raise ConfigurationError(f"keep_plans_at_s must be finite times [s]; got {keep.tolist()}")
        self.controller = controller
        self.task = task
        self.obstacle = obstacle
        self.X_bounds = X_bounds
        self.dt = controller.dt
        self._keep = {int(round(s / self.dt)) for s in keep.tolist()}
        self._rows: dict[str, list[Any]] = {k: [] for k in (
            "t", "x_meas", "x_true", "ref", "r", "u", "x0_plan", "rho_hat", "solve_ms", "fallback", "clearance_m",
            "state_violation", "gamma_ratio", "saturation")}
        self.plans: dict[int, Array] = {}
        self._t_wall = time.perf_counter()
        self._pending = False

    def __len__(self) -> int:
        return len(self._rows["t"])

    def record(self, command: Command, x_meas: Array, x_true: Array | None = None) -> None:
        """One step's command and the state it was computed from."""
        c = self.controller
        k = len(self)
        R = self._rows
        R["t"].append(command.t if np.isfinite(command.t) else k * self.dt)
        R["x_meas"].append(np.asarray(x_meas, dtype=float).copy())
        R["x_true"].append(np.asarray(x_meas if x_true is None else x_true, dtype=float).copy())
        R["ref"].append(np.asarray(command.window)[0].copy() if command.window is not None else
                        np.full(c.nx, np.nan))
        R["r"].append(command.r)
        R["u"].append(command.u)
        R["rho_hat"].append(command.estimates if command.estimates is not None else c.estimates())
        gr = float("nan")
        if command.gamma is not None and c.monitor is not None:
            gr = float(np.max(np.abs(command.gamma.residual) / c.monitor.gamma))
        R["gamma_ratio"].append(gr)
        m = command.mpc
        R["solve_ms"].append(m.solve_time_s * 1e3 if m is not None else float("nan"))
        R["fallback"].append(m is not None and m.fallback is not None)
        R["x0_plan"].append(m.x0 if m is not None else np.full(c.nx, np.nan))
        if m is not None and k in self._keep:
            self.plans[k] = m.x_plan.copy()
        R["clearance_m"].append(float("nan"))
        R["state_violation"].append(False)
        self._pending = True

    def record_plant(self, x_true_next: Array | None = None, positions: Array | None = None,
                     saturation: float | None = None) -> None:
        """After the plant's step: clearance of ``positions`` (M, 3) (default the next true positions), the
        box check of ``x_true_next`` and the share of the period with saturated actuators (when the plant
        reports it)."""
        if not self._pending:
            raise ConfigurationError("Recorder.record_plant follows record (one of each per step)")
        self._pending = False
        self._rows["saturation"].append(float("nan") if saturation is None else float(saturation))
        viol = False
        if self.obstacle is not None:
            pts = positions
            if pts is None and x_true_next is not None:
                pc = list(self.controller._out_idx)
                pts = np.asarray(x_true_next, dtype=float)[pc][None, :]
            if pts is not None:
                clr = float(np.min(self.obstacle.clearance(np.asarray(pts, dtype=float))))
                self._rows["clearance_m"][-1] = clr
                viol |= clr < 0
        if self.X_bounds is not None and x_true_next is not None:
            xt = np.asarray(x_true_next, dtype=float)
            viol |= bool(np.any(xt > self.X_bounds[1] + self._x_slack) or np.any(xt < self.X_bounds[0] - self._x_slack))
        self._rows["state_violation"][-1] = viol

    def result(self, meta: dict[str, Any] | None = None) -> SimulationResult:
        """The recorded steps as a :class:`SimulationResult`."""
        c = self.controller
        R = self._rows
        T = len(self)
        pcols = tuple(c._out_idx)
        sat = np.asarray(R["saturation"], dtype=float)  # kept when the plant told it at every step
        return SimulationResult(
            controller=c.name, task=self.task, dt=self.dt, t=np.asarray(R["t"], dtype=float).reshape(T),
            x_meas=np.asarray(R["x_meas"]).reshape(T, c.nx), x_true=np.asarray(R["x_true"]).reshape(T, c.nx),
            ref=np.asarray(R["ref"]).reshape(T, c.nx), r=np.asarray(R["r"]).reshape(T, -1),
            u=np.asarray(R["u"]).reshape(T, -1), x0_plan=np.asarray(R["x0_plan"]).reshape(T, c.nx),
            rho_hat=np.asarray(R["rho_hat"]).reshape(T, -1), solve_ms=np.asarray(R["solve_ms"], dtype=float),
            fallback=np.asarray(R["fallback"], dtype=bool), clearance_m=np.asarray(R["clearance_m"], dtype=float),
            state_violation=np.asarray(R["state_violation"], dtype=bool), plans=dict(self.plans),
            gamma_ratio=np.asarray(R["gamma_ratio"], dtype=float) if c.monitor is not None else None,
            position_columns=None if pcols == (0, 2, 4) else pcols,
            saturation=sat if sat.size == T and T and np.isfinite(sat).all() else None,
            meta={"wall_time_s": time.perf_counter() - self._t_wall, "steps": T, "horizon": c.horizon,
                  **(meta or {})},
        )

    def metrics(self) -> dict[str, Any]:
        """The metrics of the recorded steps (:meth:`SimulationResult.metrics`)."""
        return self.result().metrics()


def simulate(
    controller: ComposedController,
    plant: Plant,
    reference: Any,
    rng: np.random.Generator | None = None,
    *,
    task: str | None = None,
    duration_s: float | None = None,
    x0: ArrayLike | None = None,
    obstacle: Cylinder | None = None,
    X_bounds: tuple[Array, Array] | None = None,
    keep_plans_at_s: tuple[float, ...] = (),
) -> SimulationResult:
    """Run ``controller`` on ``plant`` along ``reference`` (any form :class:`~rampc.trajectories.Reference` takes).

    The plant starts at ``x0`` (stacked state; default the reference's desired state at t = 0), the
    controller at the plant's first measurement (hovering there); the run lasts ``duration_s`` (default the
    reference's end). ``obstacle`` is only *measured* (clearance, collisions): the constraint is the
    controller's (:meth:`ComposedController.add_obstacle`). The plant's sample time must equal the
    controller's (:class:`RateMismatchError` otherwise).

    Parameters
    ----------
    controller : ComposedController
        The controller (reset by this function).
    plant : Plant
        The plant (reset by this function), at the controller's rate.
    reference : callable, array, mapping or Trajectory
        The reference (:class:`~rampc.trajectories.Reference`).
    rng : numpy.random.Generator or None
        The plant's noise and turbulence (a fixed default seed when None).
    task : str or None
        A label recorded in the result.
    duration_s : float or None
        The run's length [s] (default: the reference's end).
    x0 : array_like or None
        The plant's initial stacked state.
    obstacle : Cylinder or None
        Measured only (clearance, collisions).
    X_bounds : tuple of ndarray or None
        ``(lower, upper)`` of the state box whose violations are counted.
    keep_plans_at_s : tuple of float
        Times at which the MPC's plan is kept in the result (for figures).

    Returns
    -------
    SimulationResult
        The run's time series and metadata.

    Raises
    ------
    RateMismatchError
        The plant's sample time differs from the controller's.
    """
    _require_controller(controller, "simulate")
    if not (callable(getattr(plant, "reset", None)) and callable(getattr(plant, "step", None))):
        raise ConfigurationError(f"simulate: plant must have reset(state, rng) and step(command) (the "
                                 f"rampc.plants.Plant protocol); got {type(plant).__name__}")
    dt = controller.dt
    pdt = real_number(getattr(plant, "dt", dt), "simulate: plant.dt")
    if abs(pdt - dt) > 1e-9 * dt:
        raise RateMismatchError(f"the plant steps every {pdt:.6g} s but the controller's design has dt = {dt:.6g} s; "
                                "build the plant with the controller's dt (or design for the plant's rate)")
    ref = controller.reference(reference)
    if duration_s is None:
        if ref.end_s is None:
            raise ConfigurationError("simulate: the reference has no end; pass duration_s")
        duration_s = ref.end_s - ref.t0
    duration_s = real_number(duration_s, "simulate: duration_s")
    if not (math.isfinite(duration_s) and duration_s > 0):
        raise ConfigurationError(f"simulate: duration_s must be a finite number > 0 [s]; got {duration_s}")
    _at_most("simulate: duration_s", duration_s, MAX_DURATION_S, "simulated seconds of one run")
    T = int(round(duration_s / dt))
    if x0 is None:
        x0 = ref.window(ref.t0, 0, dt, controller.orders)[0]
    x0 = real_array(x0, "simulate: x0")
    x = plant.reset(x0, rng) if rng is not None else plant.reset(x0)
    controller.reset(x)
    rec = Recorder(controller, str(task or getattr(reference, "name", "run")), obstacle=obstacle, X_bounds=X_bounds,
                   keep_plans_at_s=keep_plans_at_s)
    has_true = hasattr(plant, "true_state")
    for k in range(T):
        t = ref.t0 + k * dt
        cmd = controller.step(t, x, ref)
        rec.record(cmd, x, plant.true_state if has_true else None)  # type: ignore[attr-defined]
        x = plant.step(cmd.u)
        xt = plant.true_state if has_true else x  # type: ignore[attr-defined]
        rec.record_plant(xt, getattr(plant, "substep_positions", None), getattr(plant, "saturated_fraction", None))
    return rec.result()
