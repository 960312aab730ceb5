"""``simulate()``: one closed-loop run of a composed controller on the quadrotor, with a result that saves
itself (``.npz`` + ``.json``) and is plotted by :mod:`rampc.plotting`."""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from rampc.closed_loop.controllers import ComposedController
from rampc.linear.lti import Array
from rampc.plants.quadrotor import Quadrotor
from rampc.trajectories.library import Trajectory


@dataclass(frozen=True)
class Cylinder:
    """A vertical cylinder (infinite height) the vehicle (radius ``vehicle_radius_m``) must not touch."""

    center_m: tuple[float, float]
    radius_m: float
    vehicle_radius_m: float

    @property
    def keep_out_m(self) -> float:
        return self.radius_m + self.vehicle_radius_m

    def halfplanes(self, positions_xy: Array) -> tuple[Array, Array]:
        """Tangent half-planes at the points ``positions_xy`` (N+1, 2): ``n_iᵀ(p − c) ≥ R + r_v`` as
        ``a_iᵀ x ≤ b_i`` on the 6-state ``[p_x, v_x, p_y, v_y, p_z, v_z]``."""
        c = np.asarray(self.center_m)
        d = positions_xy - c
        nrm = np.linalg.norm(d, axis=1, keepdims=True)
        n = d / np.maximum(nrm, 1e-9)
        a = np.zeros((positions_xy.shape[0], 6))
        a[:, 0], a[:, 2] = -n[:, 0], -n[:, 1]
        b = -(self.keep_out_m + n @ c)
        return a, b

    def clearance(self, positions_xyz: Array) -> Array:
        d = np.linalg.norm(positions_xyz[:, :2] - np.asarray(self.center_m), axis=1)
        return d - self.keep_out_m


@dataclass(frozen=True)
class SimulationResult:
    """Time series of one run at the control rate (T steps); see :meth:`save`."""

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

    def position_error(self) -> Array:
        return np.linalg.norm(self.ref[:, 0::2] - self.x_true[:, 0::2], axis=1)

    def metrics(self) -> dict[str, Any]:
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
        for k, v in self.plans.items():
            arrays[f"plan_{k}"] = v
        np.savez_compressed(p.with_suffix(".npz"), **arrays)
        p.with_suffix(".json").write_text(json.dumps(
            {"controller": self.controller, "task": self.task, "dt": self.dt, "meta": self.meta,
             "metrics": self.metrics()}, indent=2, default=float))

    def save_csv(self, path: str | Path) -> None:
        cols = ["t"] + [f"{k}_{s}" for k in ("x_true", "x_meas", "ref") for s in
                        ("px", "vx", "py", "vy", "pz", "vz")] + [f"r_{a}" for a in "xyz"] + [f"u_{a}" for a in "xyz"]
        cols += ["solve_ms", "fallback", "clearance_m", "state_violation"]
        data = np.column_stack([self.t, self.x_true, self.x_meas, self.ref, self.r, self.u, self.solve_ms,
                                self.fallback.astype(float), self.clearance_m, self.state_violation.astype(float)])
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        np.savetxt(path, data, delimiter=",", header=",".join(cols), comments="", fmt="%.6g")

    @classmethod
    def load(cls, path: str | Path) -> SimulationResult:
        p = Path(path)
        meta = json.loads(p.with_suffix(".json").read_text())
        z = np.load(p.with_suffix(".npz"))
        plans = {int(k[5:]): z[k] for k in z.files if k.startswith("plan_")}
        kw = {k: z[k] for k in z.files if not k.startswith("plan_")}
        return cls(controller=meta["controller"], task=meta["task"], dt=meta["dt"], plans=plans, meta=meta["meta"],
                   **kw)


def simulate(
    controller: ComposedController,
    plant: Quadrotor,
    trajectory: Trajectory,
    rng: np.random.Generator,
    *,
    task: str | None = None,
    obstacle: Cylinder | None = None,
    X_bounds: tuple[Array, Array] | None = None,
    keep_plans_at_s: tuple[float, ...] = (),
) -> SimulationResult:
    """Run ``controller`` on ``plant`` along ``trajectory`` for its duration.

    With an obstacle, every MPC gets one half-plane per stage tangent to the (inflated) cylinder at the
    previous plan's positions (at the reference on the first step): the paper's convexification.
    """
    dt = plant.dt
    T = int(round(trajectory.duration_s / dt))
    N = controller.mpc.N if controller.mpc is not None else 0
    p0 = trajectory.sample(np.array([0.0]))[0][0]
    x = plant.reset(p0, rng)
    controller.reset(x)
    out = {k: np.full((T, 6), np.nan) for k in ("x_meas", "x_true", "ref", "x0_plan")}
    r = np.full((T, 3), np.nan)
    u = np.full((T, 3), np.nan)
    rho = np.full((T, 9), np.nan)
    solve_ms = np.full(T, np.nan)
    fallback = np.zeros(T, dtype=bool)
    clearance = np.full(T, np.nan)
    viol = np.zeros(T, dtype=bool)
    plans: dict[int, Array] = {}
    gamma_ratio = np.full(T, np.nan) if controller.monitor is not None else None
    keep = {int(round(s / dt)) for s in keep_plans_at_s}
    t_wall = time.perf_counter()
    for k in range(T):
        window = trajectory.window(k, max(N, 0), dt)
        hp = None
        if obstacle is not None and controller.mpc is not None:
            last = controller.last.mpc if controller.last is not None else None
            if last is not None and np.all(np.isfinite(last.x_plan)):
                pts = np.vstack([last.x_plan[1:, [0, 2]], last.x_plan[-1:, [0, 2]]])
            else:
                pts = window[:, [0, 2]]
            hp = obstacle.halfplanes(pts)
        co = controller.step(x, window, hp)
        out["x_meas"][k] = x
        out["x_true"][k] = plant.true_state
        out["ref"][k] = window[0]
        r[k], u[k] = co.r, co.u
        rho[k] = controller.estimates()
        if gamma_ratio is not None and co.gamma is not None and controller.monitor is not None:
            gamma_ratio[k] = float(np.max(np.abs(co.gamma.residual) / controller.monitor.gamma))
        if co.mpc is not None:
            solve_ms[k] = co.mpc.solve_time_s * 1e3
            fallback[k] = co.mpc.fallback is not None
            out["x0_plan"][k] = co.mpc.x0
            if k in keep:
                plans[k] = co.mpc.x_plan.copy()
        x = plant.step(co.u)
        xt = plant.true_state
        if obstacle is not None:
            c = obstacle.clearance(plant.substep_positions)
            clearance[k] = float(np.min(c))
            viol[k] |= bool(clearance[k] < 0)
        if X_bounds is not None:
            viol[k] |= bool(np.any(xt > X_bounds[1] + 1e-9) or np.any(xt < X_bounds[0] - 1e-9))
    return SimulationResult(
        controller=controller.name, task=task or trajectory.name, dt=dt, t=np.arange(T, dtype=float) * dt,
        x_meas=out["x_meas"],
        x_true=out["x_true"], ref=out["ref"], r=r, u=u, x0_plan=out["x0_plan"], rho_hat=rho, solve_ms=solve_ms,
        fallback=fallback, clearance_m=clearance, state_violation=viol, plans=plans, gamma_ratio=gamma_ratio,
        meta={"wall_time_s": time.perf_counter() - t_wall, "steps": T, "horizon": N},
    )
