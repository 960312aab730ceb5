"""Campaigns: Monte-Carlo sweeps over scenarios on Dask distributed, results in SQLite, resumable."""

from rampc.campaigns.spec import RunSpec, SweepSpec, load_sweep_spec
from rampc.campaigns.store import ResultStore

__all__ = ["ResultStore", "RunSpec", "SweepSpec", "load_sweep_spec"]
