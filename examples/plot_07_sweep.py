"""
A small sweep on a local Dask cluster and its report
====================================================

A campaign is a TOML-like spec: tasks × controllers × seeds over a grid of scenario parameters. Runs go to a
Dask cluster (local, or a running scheduler), results to SQLite; a sweep can be interrupted and resumed, and
the report aggregates the database. Here: RAMPC and AMPC on a short circle, the true mass at 0.8, 1.0 and
1.3 × the nominal, one seed — 6 runs, the controllers designed (and Γ characterised) on the nominal scenario.
"""

import tempfile
from pathlib import Path

import matplotlib.pyplot as plt
from dask.distributed import LocalCluster

from rampc.campaigns import SweepSpec, run_sweep, sweep_report

spec = SweepSpec.from_dict({
    "name": "gallery",
    "tasks": ["circle"],
    "controllers": ["rampc", "ampc"],
    "seeds": 1,
    "base": {"tracking": {"duration_s": 6.0}},
    "grid": {"mass_factor": [0.8, 1.0, 1.3]},
})
work = Path(tempfile.mkdtemp())
# a local cluster of two workers in this process (``rampc sweep`` starts one with worker processes itself; a
# script run with ``python`` could do the same under ``if __name__ == "__main__":``)
cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=False, dashboard_address=None)
outcome = run_sweep(spec, work / "gallery.db", scheduler=cluster.scheduler_address, log=lambda line: None)
cluster.close()
print(f"{outcome.executed} runs in {outcome.wall_time_s:.1f} s, {outcome.failed} failed")
agg = sweep_report(work / "gallery.db", work / "report")

# %%
# The aggregate, one row per (task, controller, point)
for row in agg["table"]:
    print(f"{row['controller']:6} mass × {row['mass_factor']:.1f}: e = {row['e_median_m']:.3f} m")

fig, ax = plt.subplots(figsize=(6, 3.4))
for c, color in (("rampc", "C0"), ("ampc", "C1")):
    rows = sorted((r for r in agg["table"] if r["controller"] == c), key=lambda r: r["mass_factor"])
    ax.plot([r["mass_factor"] for r in rows], [r["e_median_m"] for r in rows], "o-", color=color, label=c.upper())
ax.set(xlabel="true mass / nominal mass", ylabel="mean position error [m]", title="circle, 6 s")
ax.legend()
fig.tight_layout()
plt.show()
