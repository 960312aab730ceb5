"""Run a sweep on Dask distributed: a local cluster sized to the machine, or a remote scheduler.

The client submits Γ characterisations (one per design) and the runs; each finished run is written to the
SQLite store in its own transaction as it arrives. Runs already in the store are skipped, so a sweep that was
interrupted (Ctrl-C, a killed worker, a killed client) resumes where it stopped and loses no finished run.
"""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rampc.campaigns.spec import SweepSpec
from rampc.campaigns.store import ResultStore
from rampc.campaigns.worker import characterize_design, run_one
from rampc.errors import ConfigurationError


@dataclass(frozen=True)
class SweepOutcome:
    total: int
    skipped: int
    executed: int
    failed: int
    wall_time_s: float
    interrupted: bool = False


def _client(scheduler: str | None, workers: int | None) -> Any:
    try:
        from dask.distributed import Client, LocalCluster
    except ImportError as exc:  # pragma: no cover - depends on the installation
        raise ConfigurationError(
            "rampc sweep needs Dask distributed: pip install 'rampc[sweep]' (or 'dask[distributed]')"
        ) from exc
    if scheduler:
        return Client(scheduler, timeout="30s")
    n = workers or max(1, min(os.cpu_count() or 1, 8))
    cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None,
                           silence_logs=40)
    return Client(cluster)


def run_sweep(
    spec: SweepSpec,
    db: str | Path,
    *,
    scheduler: str | None = None,
    workers: int | None = None,
    retry_failed: bool = False,
    series_dir: str | Path | None = None,
    inject: Callable[[dict[str, Any]], dict[str, Any]] | None = None,
    log: Callable[[str], None] | None = None,
) -> SweepOutcome:
    """Execute every run of ``spec`` not yet in ``db``.

    Parameters
    ----------
    scheduler : ``tcp://host:port`` of a running Dask scheduler; default a local cluster.
    workers : local cluster size (default: the number of CPUs).
    retry_failed : rerun runs recorded as failed (default: a failed run counts as finished).
    series_dir : save each run's time series (``<id>.npz`` + ``.json``) there (a path the workers can see).
    inject : fault-injection hook for tests, ``run dict → extra fields`` (``fail``: raise that message;
        ``kill_once_marker``: the worker kills itself the first time, i.e. while that file does not exist).
    """
    say = log or (lambda s: print(s, file=sys.stderr, flush=True))
    t0 = time.perf_counter()
    runs = spec.runs()
    ids = [r.id for r in runs]
    if len(set(ids)) != len(ids):
        raise ConfigurationError("the sweep expands to duplicate runs (identical effective configurations)")
    store = ResultStore(db)
    store.write_sweep(spec.name, {"name": spec.name, "tasks": spec.tasks, "controllers": spec.controllers,
                                  "seeds": spec.seeds, "base": spec.base, "grid": spec.grid})
    done = store.finished_ids(include_failed=not retry_failed)
    todo = [r for r in runs if r.id not in done]
    say(f"sweep '{spec.name}': {len(runs)} runs, {len(runs) - len(todo)} already in {db}, {len(todo)} to run")
    if not todo:
        store.close()
        return SweepOutcome(len(runs), len(runs), 0, 0, time.perf_counter() - t0)
    client = _client(scheduler, workers)
    executed = failed = 0
    interrupted = False
    futures: list[Any] = []
    try:
        from dask.distributed import as_completed

        designs = {r.design_id: r.design for r in todo}
        gammas: dict[str, Any] = {}
        pending = {}
        for did, design in designs.items():
            g = store.gamma(did)
            if g is not None:
                gammas[did] = g
            else:
                pending[did] = client.submit(characterize_design, design, key=f"gamma-{did}", pure=False)
        for did, fut in pending.items():
            res = fut.result()
            store.write_gamma(did, res["gamma"], res["characterization"])
            gammas[did] = res["gamma"]
        say(f"Γ ready for {len(designs)} design(s) ({len(pending)} characterised now)")
        for r in todo:
            d = r.to_dict()
            if series_dir:
                d["series_dir"] = str(series_dir)
            if inject is not None:
                d.update(inject(d))
            futures.append(client.submit(run_one, d, gammas[r.design_id], key=f"run-{r.id}", pure=False))
        by_key = {f.key: r for f, r in zip(futures, todo, strict=True)}
        for fut in as_completed(futures):
            try:
                rec = fut.result()
            except Exception as exc:  # e.g. a worker that died (KilledWorker): record it, go on
                r = by_key[fut.key]
                rec = {**{k: v for k, v in r.to_dict().items() if k != "design"}, "status": "failed",
                       "error": f"{type(exc).__name__}: {exc}", "metrics": None, "finished_at": time.time()}
            store.write_run(rec)
            executed += 1
            failed += rec["status"] == "failed"
            if executed % max(1, len(todo) // 20) == 0 or executed == len(todo):
                say(f"  {executed}/{len(todo)} done ({failed} failed), {time.perf_counter() - t0:.0f} s")
    except KeyboardInterrupt:
        interrupted = True
        say(f"interrupted: {executed} runs of this session are stored; rerun the same command to resume")
        for f in futures:
            f.cancel()
    finally:
        client.close()
        cluster = getattr(client, "cluster", None)
        if cluster is not None and not scheduler:
            cluster.close()
        store.close()
    return SweepOutcome(len(runs), len(runs) - len(todo), executed, failed, time.perf_counter() - t0, interrupted)
