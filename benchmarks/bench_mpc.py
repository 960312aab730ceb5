"""Benchmark: one MPC control step, rampc (DAQP, OSQP) vs an equivalent cvxpy formulation with Parameters.

Receding-horizon loop on the quadrotor's ideal model (3 axes), box constraints on states and inputs plus
one half-plane per stage (tangent to a cylinder of radius 0.9 m at the reference, moving every step),
warm-started, driven by rampc-DAQP's inputs with a seeded disturbance in W; every solver then solves the
same recorded problems, each in its own loop. Reports median and p99 per step, the ratio to cvxpy, and
the largest difference of the applied input from cvxpy's (Clarabel) solution.

    python benchmarks/bench_mpc.py [--steps 2000] [--horizons 20 50] [--out benchmarks/results/mpc.json]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from cvxpy_reference import CvxpyMPC
from rampc.experiments.axes import axis_controllers
from rampc.experiments.config import ScenarioConfig
from rampc.experiments.mpc_setup import make_mpc
from rampc.sets import Zonotope


def reference(k: int, N: int, dt: float) -> np.ndarray:
    t = (k + np.arange(N + 1)) * dt
    R, v = 1.2, 1.0
    w = v / R
    return np.stack([R * np.cos(w * t), -v * np.sin(w * t), R * np.sin(w * t), v * np.cos(w * t),
                     1.0 + 0.3 * np.sin(0.5 * t), 0.15 * np.cos(0.5 * t)], axis=1)


def halfplanes(ref: np.ndarray, radius: float = 0.9) -> tuple[np.ndarray, np.ndarray]:
    d = ref[:, [0, 2]]
    n = d / np.linalg.norm(d, axis=1, keepdims=True)
    a = np.zeros((ref.shape[0], 6))
    a[:, 0], a[:, 2] = -n[:, 0], -n[:, 1]
    return a, np.full(ref.shape[0], -radius)


def run(kind: str, N: int, steps: int, seed: int) -> dict:
    """Pass 1: the closed loop on rampc-DAQP, recording every problem. Pass 2, 3: the same problems replayed on
    rampc-OSQP and cvxpy (each solver in its own loop, so that none evicts another's caches)."""
    cfg = ScenarioConfig()
    ctrls = axis_controllers(cfg.dt, cfg.l1)
    W = Zonotope.box([0.003, 0.04] * 3)
    daqp_mpc = make_mpc(kind, cfg.mpc, ctrls, cfg.dt, W=W, horizon=N, solver="daqp")
    rng = np.random.default_rng(seed)
    x = reference(0, N, cfg.dt)[0]
    A, B = daqp_mpc.A, daqp_mpc.B
    problems, u_daqp, t_daqp, t_solver = [], [], [], []
    for k in range(steps):
        ref = reference(k, N, cfg.dt)
        hp = halfplanes(ref)
        sol = daqp_mpc.solve(x, ref, halfplanes=hp)
        if not sol.ok:
            raise RuntimeError(f"step {k}: rampc-daqp {sol.status}")
        problems.append((x.copy(), ref, hp))
        u_daqp.append(sol.u)
        t_daqp.append(sol.solve_time_s)
        t_solver.append(sol.solver_time_s)
        x = A @ x + B @ sol.u + rng.uniform(-1, 1, 6) * np.tile([0.003, 0.04], 3)
    osqp_mpc = make_mpc(kind, cfg.mpc, ctrls, cfg.dt, W=W, horizon=N, solver="osqp")
    t_osqp, du_osqp = [], 0.0
    for (xk, ref, hp), ud in zip(problems, u_daqp, strict=True):
        t0 = time.perf_counter()
        so = osqp_mpc.solve(xk, ref, halfplanes=hp)
        t_osqp.append(time.perf_counter() - t0)
        if so.ok:
            du_osqp = max(du_osqp, float(np.max(np.abs(so.u - ud))))
    cvx = CvxpyMPC(daqp_mpc, solver="CLARABEL")
    t_cvx, du_cvx = [], 0.0
    for k, ((xk, ref, hp), ud) in enumerate(zip(problems, u_daqp, strict=True)):
        t0 = time.perf_counter()
        status, u_cvx, *_ = cvx.solve(xk, ref, halfplanes=hp)
        t_cvx.append(time.perf_counter() - t0)
        if status != "optimal":
            raise RuntimeError(f"step {k}: cvxpy {status}")
        du_cvx = max(du_cvx, float(np.max(np.abs(ud - u_cvx))))
    out = {"kind": kind, "horizon": N, "steps": steps, "n_constraints": daqp_mpc.n_constraints}
    for name, ts in (("rampc_daqp", t_daqp), ("rampc_osqp", t_osqp), ("cvxpy_clarabel", t_cvx)):
        arr = np.asarray(ts[10:]) * 1e3  # drop the first steps (cvxpy compiles on its first solve)
        out[name] = {"median_ms": float(np.median(arr)), "p99_ms": float(np.percentile(arr, 99))}
    out["rampc_daqp"]["solver_only_median_ms"] = float(np.median(t_solver[10:]) * 1e3)
    base = out["cvxpy_clarabel"]["median_ms"]
    for name in ("rampc_daqp", "rampc_osqp"):
        out[name]["speedup_vs_cvxpy"] = base / out[name]["median_ms"]
    out["max_abs_du_vs_rampc_daqp"] = {"rampc_osqp": du_osqp, "cvxpy_clarabel": du_cvx}
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--horizons", type=int, nargs="+", default=[20, 50])
    ap.add_argument("--kinds", nargs="+", default=["tube", "nominal"])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default=str(Path(__file__).parent / "results" / "mpc.json"))
    args = ap.parse_args()
    results = []
    print(f"{'kind':8} {'N':>3} {'rows':>5} | {'daqp med/p99 [ms]':>18} {'solver':>7} | {'osqp med/p99':>14} | "
          f"{'cvxpy med/p99':>14} | {'x cvxpy':>8} | max|Δu| cvxpy")
    for kind in args.kinds:
        for N in args.horizons:
            r = run(kind, N, args.steps, args.seed)
            results.append(r)
            d, o, c = r["rampc_daqp"], r["rampc_osqp"], r["cvxpy_clarabel"]
            print(f"{kind:8} {N:>3} {r['n_constraints']:>5} | {d['median_ms']:8.3f}/{d['p99_ms']:<8.3f} "
                  f"{d['solver_only_median_ms']:7.4f} | {o['median_ms']:6.3f}/{o['p99_ms']:<7.3f} | "
                  f"{c['median_ms']:6.2f}/{c['p99_ms']:<7.2f} | {d['speedup_vs_cvxpy']:7.0f}x | "
                  f"{r['max_abs_du_vs_rampc_daqp']['cvxpy_clarabel']:.1e}", flush=True)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(results, indent=2))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
