"""Benchmark: independent closed loops one after the other against the same loops in parallel threads.

Each loop is the benchmark's scenario (``bench_mpc.py``: the rampc controller past the obstacle on the circle, the
project's quadrotor simulated between steps), its own controller and plant, ``--steps`` steps; ``--loops`` of them
run one after the other, then at once in as many threads (alternating which comes first, ``--reps`` times). It
prints the wall time of each, their ratio, and whether the inputs of the threaded loops are bit for bit those of
the sequential ones. The compiled step releases the GIL, but the Python around it (the window, the half-planes,
the results, the plant) holds it: threads give the loops no speed, processes do (``rampc reproduce``, the sweeps).

    python benchmarks/bench_threads.py [--loops 2] [--steps 1500] [--reps 5] [--controller rampc]
"""

from __future__ import annotations

import argparse
import sys
import threading
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_mpc import OBSTACLE, W_BENCH, bench_config

from rampc.experiments.scenario import make_controller, make_plant
from rampc.trajectories.library import make_trajectory


def loop(name: str, steps: int, seed: int) -> list[np.ndarray]:
    """One closed loop of ``steps`` steps (its own controller and plant); the applied inputs."""
    cfg = bench_config(20)
    traj = make_trajectory("circle", duration_s=max(20.0, steps * cfg.dt))
    ctrl = make_controller(name, cfg, W_BENCH)
    if ctrl.uses_mpc:
        ctrl.add_obstacle(OBSTACLE)
    plant = make_plant(cfg)
    x = plant.reset(traj.sample(np.array([0.0]))[0][0], np.random.default_rng(seed))
    ctrl.reset(x)
    us = []
    for k in range(steps):
        u = ctrl.step(k * cfg.dt, x, traj).u
        us.append(u)
        x = plant.step(u)
    return us


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--loops", type=int, default=2)
    ap.add_argument("--steps", type=int, default=1500)
    ap.add_argument("--reps", type=int, default=5)
    ap.add_argument("--controller", default="rampc")
    args = ap.parse_args()
    n, seeds = args.loops, range(args.loops)
    loop(args.controller, 50, 0)  # compiled kernel loaded, caches warm
    seq_t, par_t, same = [], [], True
    for rep in range(args.reps):
        for mode in (("seq", "par") if rep % 2 == 0 else ("par", "seq")):
            out: dict[int, list[np.ndarray]] = {}
            t0 = time.perf_counter()
            if mode == "seq":
                for s in seeds:
                    out[s] = loop(args.controller, args.steps, s)
                seq_t.append(time.perf_counter() - t0)
                ref = out
            else:
                ts = [threading.Thread(target=lambda s=s, o=out: o.__setitem__(s, loop(args.controller, args.steps, s)))
                      for s in seeds]
                for t in ts:
                    t.start()
                for t in ts:
                    t.join()
                par_t.append(time.perf_counter() - t0)
                par = out
        same &= all(np.array_equal(np.array(ref[s]), np.array(par[s])) for s in seeds)
    a, b = float(np.median(seq_t)), float(np.median(par_t))
    print(f"{n} loops of {args.steps} steps ({args.controller}, controller built in the loop): one after the other "
          f"{a:.3f} s, in {n} threads {b:.3f} s (medians of {args.reps}); threads / sequential {b / a:.2f}; "
          f"inputs bit for bit the same: {same}")


if __name__ == "__main__":
    main()
