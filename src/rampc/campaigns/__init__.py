"""Campaigns: Monte-Carlo sweeps over scenarios on Dask distributed, results in SQLite, resumable."""

from rampc.campaigns.spec import RunSpec, SweepSpec, load_sweep_spec
from rampc.campaigns.store import ResultStore


def __getattr__(name: str) -> object:
    # run_sweep needs Dask (the sweep extra) only when it runs; sweep_report needs matplotlib: both lazily
    if name in ("run_sweep", "SweepOutcome"):
        from rampc.campaigns import engine

        return getattr(engine, name)
    if name == "sweep_report":
        from rampc.campaigns.report import sweep_report

        return sweep_report
    raise AttributeError(f"module 'rampc.campaigns' has no attribute {name!r}")


__all__ = ["ResultStore", "RunSpec", "SweepOutcome", "SweepSpec", "load_sweep_spec", "run_sweep", "sweep_report"]
