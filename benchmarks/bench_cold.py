"""What makes a control step slow after other work: the step (``step_window``, N = 20) on the recorded problems of
the benchmark's closed loop (``bench_mpc.py``), each step right after one kind of work, the kinds in rotation
(so every kind sees every part of the flight, and the controller replays the problems in their order). A twin
controller of the same design replays the same problems: its step on problem k comes before the work (so the
work evicts it too), except in ``read64+twin``.

Kinds of work before a step:

* ``none`` — the step right after the twin's step on the same problem (code and shared data warm; not a tight
  loop's median, which ``bench_mpc.py``'s tight replay gives);
* ``cvxpy``, ``osqp`` — one solve of the same problem by cvxpy (Clarabel) or OSQP used directly (what the
  benchmark's tight replay runs between blocks);
* ``code`` — a fixed set of small numpy/scipy routines on 5 × 5 matrices: much code, little data;
* ``read64``, ``write64`` — one pass reading or writing a preallocated 64 MB array: data, no code, no allocation;
* ``read64+data`` — ``read64``, then the controller's fixed arrays (its MPC's packed data, 1.4 MB at N = 20)
  read again before the step: how much of a cold step is that data;
* ``read64+twin`` — ``read64``, then the twin's step: the code and everything the two objects share warm again,
  the timed object's own data still cold.

Beside the step, the floor of any call after ``read64``: a Python no-op, ``np.empty(69)``, a numba call with one
and with 13 array arguments. Prints median and p90 per kind (µs) and the ratio to ``none``; ``--json`` writes
them.

    python benchmarks/bench_cold.py [--steps 1200] [--json benchmarks/results/cold.json]
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from pathlib import Path

import numpy as np
import scipy.linalg as sla

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_mpc import W_BENCH, OSQPDirect, record_closed_loop

from cvxpy_reference import CvxpyMPC
from rampc._kernel import JIT
from rampc.experiments.scenario import make_controller


def _code_only() -> None:
    rng = np.random.default_rng(0)
    M = rng.standard_normal((5, 5))
    np.linalg.eig(M)
    np.linalg.svd(M[:4])
    sla.expm(M * 0.1)
    sla.solve_discrete_lyapunov(0.1 * M, np.eye(5))
    np.fft.fft(np.arange(8.0))
    np.unique(np.arange(10) % 3)
    np.interp(0.5, [0.0, 1.0], [0.0, 1.0])


def _arrays(obj, acc: list) -> list:
    if isinstance(obj, np.ndarray):
        acc.append(obj.reshape(-1))
    elif isinstance(obj, tuple | list):
        for v in obj:
            _arrays(v, acc)
    return acc


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=1200)
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()
    N = 20
    loop = record_closed_loop(N, args.steps, 0)
    cfg, problems = loop["cfg"], loop["problems"]
    ctrl, twin = make_controller("rampc", cfg, W_BENCH), make_controller("rampc", cfg, W_BENCH)
    ctrl.reset(problems[0][0])
    twin.reset(problems[0][0])
    mpc = make_controller("rampc", cfg, W_BENCH).mpc
    cvx, osq = CvxpyMPC(mpc, high_accuracy=False), OSQPDirect(mpc)
    buf = np.ones(8_000_000)  # 64 MB, allocated once
    ctrl.step_window(*problems[0])  # (the fixed arrays exist after the first step)
    twin.step_window(*problems[0])
    fixed = _arrays(ctrl.mpc._fixed, [])

    def touch() -> None:
        for a in fixed:
            a[::8].sum()  # every cache line of the array (8 entries of 8 bytes each)

    work = {
        "none": lambda k: None,
        "cvxpy": lambda k: cvx.solve(problems[k][0], problems[k][1], halfplanes=problems[k][2]),
        "osqp": lambda k: osq.solve(*problems[k]),
        "code": lambda k: _code_only(),
        "read64": lambda k: buf.sum(),
        "write64": lambda k: buf.fill(1.0),
        "read64+data": lambda k: (buf.sum(), touch()),
        "read64+twin": lambda k: (buf.sum(), twin.step_window(*problems[k])),
    }
    kinds = list(work)
    times: dict[str, list[float]] = {w: [] for w in kinds}
    for k in range(1, len(problems)):
        w = kinds[k % len(kinds)]
        if w != "read64+twin":
            twin.step_window(*problems[k])
        work[w](k)
        t0 = time.perf_counter()
        ctrl.step_window(*problems[k])
        times[w].append(time.perf_counter() - t0)
    # the floor of a call after a 64 MB read
    floor: dict[str, list[float]] = {}
    calls = {"python no-op": lambda: None, "np.empty(69)": lambda: np.empty(69)}
    if JIT:
        import numba

        @numba.njit
        def one(a):  # pragma: no cover - compiled
            return a[0]

        @numba.njit
        def thirteen(a, b, c, d, e, f, g, h, i, j, k_, l_, m):  # pragma: no cover - compiled
            return a[0]

        arrs = [np.zeros(8) for _ in range(13)]
        one(arrs[0])
        thirteen(*arrs)
        calls["numba, 1 array"] = lambda: one(arrs[0])
        calls["numba, 13 arrays"] = lambda: thirteen(*arrs)
    for name, f in calls.items():
        for cold in (False, True):
            key = f"{name} ({'after read64' if cold else 'warm'})"
            floor[key] = []
            for _ in range(300):
                if cold:
                    buf.sum()
                t0 = time.perf_counter()
                f()
                floor[key].append(time.perf_counter() - t0)

    def st(v: list[float]) -> dict[str, float]:
        a = np.asarray(v) * 1e6
        return {"n": int(a.size), "median_us": float(np.median(a)), "p90_us": float(np.percentile(a, 90))}

    res = {"steps": {w: st(v) for w, v in times.items()}, "floor": {k: st(v) for k, v in floor.items()},
           "horizon": N, "jit": JIT, "machine": platform.processor() or platform.machine()}
    base = res["steps"]["none"]["median_us"]
    print(f"the step (N = {N}) after each kind of work, µs   (median / p90, × none's median)")
    for w, s in res["steps"].items():
        print(f"  {w:12s} {s['median_us']:7.1f} / {s['p90_us']:7.1f}   {s['median_us'] / base:4.1f}×   (n = {s['n']})")
    print("the floor of a call, µs (median / p90)")
    for k, s in res["floor"].items():
        print(f"  {k:34s} {s['median_us']:7.2f} / {s['p90_us']:7.2f}")
    if args.json is not None:
        args.json.write_text(json.dumps(res, indent=1) + "\n")


if __name__ == "__main__":
    main()
