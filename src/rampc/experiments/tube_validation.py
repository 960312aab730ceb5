"""`rampc validate tube`: Monte Carlo of the tube MPC's guarantees on the ideal model with disturbances in W.

Scenario (documented, the same for both MPCs): the quadrotor's ideal model (15) of all three axes,
``x+ = A x + B u + w``, ``w ∈ W = Γ`` (a box per axis, default ±3 mm, ±0.04 m/s per step); the reference
is a circle of radius 1 m at 0.8 m/s whose right part lies beyond the half-plane ``p_x ≤ 0.7 m`` (given to
the MPC at every stage), so both MPCs ride that constraint. Disturbances per run cycle through
``vertices`` (a random vertex of W each step), ``uniform`` (uniform in W) and ``adversarial`` (the vertex
pushing toward the constraint: +p_x, +v_x). Counts: infeasible/fallback steps, tube misses
``x − x_0* ∉ Z``, violations of X (box and half-plane) and of U by the true state and applied input.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from rampc.experiments.axes import axis_controllers
from rampc.experiments.config import ScenarioConfig
from rampc.experiments.mpc_setup import make_mpc
from rampc.mpc.core import LinearMPC
from rampc.sets.zonotope import Zonotope

MODES = ("vertices", "uniform", "adversarial")
DEFAULT_GAMMA = (0.003, 0.04)
HALFPLANE_X_M = 0.7


def _reference(k: int, N: int, dt: float, phase: float) -> np.ndarray:
    t = (k + np.arange(N + 1)) * dt
    R, v = 1.0, 0.8
    w = v / R
    th = w * t + phase
    return np.stack([R * np.cos(th), -v * np.sin(th), R * np.sin(th), v * np.cos(th), 1.0 + 0 * t, 0 * t], axis=1)


def _run(mpc: LinearMPC, W: np.ndarray, mode: str, steps: int, rng: np.random.Generator, dt: float,
         X_lo: np.ndarray, X_hi: np.ndarray) -> dict[str, Any]:
    mpc.reset()
    N = mpc.N
    phase = rng.uniform(0.6 * np.pi, 1.4 * np.pi)  # start on the left, away from the constraint
    x = _reference(0, N, dt, phase)[0] + rng.uniform(-0.3, 0.3, 6) * np.tile(W, 3)
    a = np.zeros((N + 1, 6))
    a[:, 0] = 1.0
    hp = (a, np.full(N + 1, HALFPLANE_X_M))
    HZ = mpc.Z.to_hpolytope() if mpc.tube and mpc.Z is not None else None
    out: dict[str, Any] = dict.fromkeys(
        ("infeasible", "tube_misses", "state_violations", "input_violations", "fallbacks"), 0
    )
    worst_x = -np.inf
    times = []
    w_half = np.tile(W, 3)
    for k in range(steps):
        ref = _reference(k, N, dt, phase)
        sol = mpc.solve(x, ref, halfplanes=hp)
        times.append(sol.solve_time_s)
        if not sol.status.ok:
            out["infeasible"] += 1
        if sol.fallback is not None:
            out["fallbacks"] += 1
        if HZ is not None and sol.status.ok and not HZ.contains_point(x - sol.x0, tol=1e-8):
            out["tube_misses"] += 1
        u = sol.u
        if np.any(u > mpc.input_upper + 1e-8) or np.any(u < mpc.input_lower - 1e-8):
            out["input_violations"] += 1
        if mode == "vertices":
            w = w_half * rng.choice([-1.0, 1.0], 6)
        elif mode == "uniform":
            w = rng.uniform(-w_half, w_half)
        else:
            w = w_half * np.where(np.arange(6) < 2, 1.0, rng.choice([-1.0, 1.0], 6))
        x = mpc.A @ x + mpc.B @ u + w
        worst_x = max(worst_x, float(x[0]))
        if x[0] > HALFPLANE_X_M + 1e-9 or np.any(x > X_hi + 1e-9) or np.any(x < X_lo - 1e-9):
            out["state_violations"] += 1
    out["max_p_x_m"] = worst_x
    out["solve_ms"] = times
    return out


def _z_hull(mpc: LinearMPC) -> np.ndarray:
    if mpc.Z is None:
        raise ValueError("the tube MPC has no Z")
    return mpc.Z.interval_hull()[1]


def _mrpi_summary(mpc: LinearMPC) -> dict[str, Any]:
    m = getattr(mpc, "mrpi", None)
    if m is None:
        return {}
    return {"s": m.s, "certified": bool(m.certified), "epsilon_achieved": m.epsilon_achieved,
            "generators": mpc.Z.n_generators if mpc.Z is not None else 0}


def validate_tube(cfg: ScenarioConfig, runs: int = 50, steps: int = 400, seed: int = 0,
                  gamma: tuple[float, float] = DEFAULT_GAMMA) -> dict[str, Any]:
    ctrls = axis_controllers(cfg.dt, cfg.l1)
    W = Zonotope.box(list(gamma) * 3)
    tube = make_mpc("tube", cfg.mpc, ctrls, cfg.dt, W=W)
    nominal = make_mpc("nominal", cfg.mpc, ctrls, cfg.dt)
    from rampc.experiments.mpc_setup import state_constraints

    X, _ = state_constraints(cfg.mpc)
    X_hi, X_lo = X.g[:6], -X.g[6:]
    result: dict[str, Any] = {
        "seed": seed,
        "gamma": {"position_m": gamma[0], "velocity_m_s": gamma[1]},
        "halfplane_p_x_max_m": HALFPLANE_X_M,
        "z_extent": dict(zip(("p_x", "v_x", "p_y", "v_y", "p_z", "v_z"),
                             [float(v) for v in _z_hull(tube)], strict=True)),
        "mrpi": _mrpi_summary(tube),
    }
    t0 = time.perf_counter()
    for name, mpc in (("tube", tube), ("nominal", nominal)):
        rng = np.random.default_rng(seed)
        agg = dict.fromkeys(("infeasible", "tube_misses", "state_violations", "input_violations", "fallbacks"), 0)
        per_mode = {m: 0 for m in MODES}
        max_px = -np.inf
        times: list[float] = []
        for i in range(runs):
            mode = MODES[i % len(MODES)]
            r = _run(mpc, np.array(gamma), mode, steps, rng, cfg.dt, X_lo, X_hi)
            for k in agg:
                agg[k] += r[k]
            per_mode[mode] += r["state_violations"]
            max_px = max(max_px, r["max_p_x_m"])
            times.extend(r["solve_ms"])
        entry: dict[str, Any] = {"runs": runs, "steps": runs * steps, **agg}
        if name == "nominal":
            entry.pop("tube_misses")
        entry["state_violations_by_mode"] = per_mode
        entry["max_p_x_m"] = max_px
        entry["solve_ms_median"] = float(np.median(times) * 1e3)
        entry["solve_ms_p99"] = float(np.percentile(times, 99) * 1e3)
        result[name] = entry
    result["wall_time_s"] = time.perf_counter() - t0
    return result
