"""Benchmark: sweep throughput with 1 and 2 Dask workers, and the engine's per-run overhead.

The same 24 runs (circle, 4 controllers, 6 masses, 1 seed, 20 s of flight each) are executed
(a) directly in this process, one after the other (`run_one`, no engine, no database),
(b) through `run_sweep` with a local cluster of 1 worker, (c) of 2 workers — each into a fresh database.
Γ is characterised once beforehand and handed to (a); the engine runs characterise it as their first task,
so that time is reported separately.

    python benchmarks/bench_sweep.py [--out benchmarks/results/sweep.json]
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

from rampc.campaigns.engine import run_sweep
from rampc.campaigns.spec import SweepSpec
from rampc.campaigns.worker import characterize_design, run_one

SPEC = {"name": "bench", "tasks": ["circle"], "controllers": ["rampc", "ampc", "l1_only", "mpc_no_l1"],
        "seeds": 1, "base": {"tracking": {"duration_s": 20.0}},
        "grid": {"mass_factor": [0.7, 0.85, 1.0, 1.15, 1.3, 1.45]}}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", default=str(Path(__file__).parent / "results" / "sweep.json"))
    args = ap.parse_args()
    spec = SweepSpec.from_dict(SPEC)
    runs = spec.runs()
    t = time.perf_counter()
    gamma = characterize_design(runs[0].design)
    t_gamma = time.perf_counter() - t
    t = time.perf_counter()
    for r in runs:
        rec = run_one(r.to_dict(), gamma)
        assert rec["status"] == "ok", rec["error"]
    t_direct = time.perf_counter() - t
    out = {"runs": len(runs), "gamma_s": t_gamma, "direct_s": t_direct,
           "direct_runs_per_min": 60 * len(runs) / t_direct}
    for w in (1, 2):
        with tempfile.TemporaryDirectory() as d:
            res = run_sweep(spec, Path(d) / "b.db", workers=w, log=lambda s: None)
            assert res.executed == len(runs) and res.failed == 0
            out[f"workers_{w}_s"] = res.wall_time_s
            out[f"workers_{w}_runs_per_min"] = 60 * len(runs) / res.wall_time_s
    out["scaling_2_over_1"] = out["workers_1_s"] / out["workers_2_s"]
    from dask.distributed import Client, LocalCluster

    t = time.perf_counter()
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None,
                      silence_logs=40) as cl, Client(cl):
        pass
    out["cluster_start_stop_s"] = time.perf_counter() - t
    # engine overhead per run: 1 worker vs direct, less the Γ characterisation and the cluster start/stop
    out["engine_overhead_per_run_s"] = (out["workers_1_s"] - t_gamma - out["cluster_start_stop_s"]
                                        - t_direct) / len(runs)
    print(json.dumps(out, indent=2))
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
