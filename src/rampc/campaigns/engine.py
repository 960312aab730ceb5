"""Run a sweep on Dask distributed: a local cluster sized to the machine, or a remote scheduler.

The client submits Γ characterisations (one per design) and the runs; each finished run is written to the
SQLite store in its own transaction as it arrives. Runs already in the store are skipped, so a sweep that was
interrupted (Ctrl-C, a killed worker, a killed client) resumes where it stopped and loses no finished run.
"""

from __future__ import annotations

import os
import socket
import sys
import time
import uuid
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
    """What :func:`run_sweep` did.

    Parameters
    ----------
    total : int
        Runs in the spec.
    skipped : int
        Already in the database (finished, or failed without ``retry_failed``).
    executed : int
        Run now.
    failed : int
        Of those, recorded as failed.
    wall_time_s : float
        The sweep's wall time [s].
    interrupted : bool, default False
        Stopped by Ctrl-C (what finished is kept; rerun to resume).
    """
    total: int
    skipped: int
    executed: int
    failed: int
    wall_time_s: float
    interrupted: bool = False


LOCAL_CONNECT_TIMEOUT_S = 120  # a local cluster's connect timeout (Dask's default: 30 s)


def _client(scheduler: str | None, workers: int | None, dashboard: bool = False) -> Any:
    try:
        from dask.distributed import Client, LocalCluster
    except ImportError as exc:  # pragma: no cover - depends on the installation
        raise ConfigurationError(
            "rampc sweep needs Dask distributed: pip install 'rampc[sweep]' (or 'dask[distributed]')"
        ) from exc
    if scheduler:
        try:
            return Client(scheduler, timeout="10s")
        except (OSError, TimeoutError) as exc:
            raise ConfigurationError(f"--scheduler {scheduler!r}: no Dask scheduler answered within 10 s ({exc}); "
                                     "start one with `dask scheduler` or omit --scheduler") from None
    n = workers or max(1, min(os.cpu_count() or 1, 8))
    # Without a dashboard the scheduler's HTTP server still starts: on a free port (":0"), so that sweeps on one
    # host do not collide on Dask's default 8787 (and warn "Port 8787 is already in use")
    # Dask's 30-s connect timeout (attempts of 6 s) is too short on a loaded machine: in the test suite, beside a
    # second test process on 2 cores in the machine's slow phase, the cluster once failed to reach its own
    # scheduler within it ("Cluster failed to start"). The local cluster and its workers get 120 s.
    import dask

    with dask.config.set({"distributed.comm.timeouts.connect": f"{LOCAL_CONNECT_TIMEOUT_S}s"}):
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                               dashboard_address=":8787" if dashboard else ":0",
                               scheduler_kwargs={"dashboard": bool(dashboard)}, silence_logs=40)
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
    dashboard: bool = False,
    lease_s: float = 120.0,
    validate: bool = True,
) -> SweepOutcome:
    """Execute every run of ``spec`` not yet in ``db`` on Dask (a local cluster or a running scheduler); resumable.

    Parameters
    ----------
    spec : SweepSpec
        The sweep.
    db : str or Path
        The SQLite results database (created, or resumed).
    scheduler : str or None
        ``tcp://host:port`` of a running Dask scheduler; default a local cluster.
    workers : int or None
        Local cluster size (default: the number of CPUs).
    retry_failed : bool, default False
        Rerun runs recorded as failed (default: a failed run counts as finished).
    series_dir : str, Path or None
        Save each run's time series (``<id>.npz`` + ``.json``) there (a path the workers can see).
    inject : callable or None
        Fault-injection hook for tests, ``run dict → extra fields`` (``fail``: raise that message;
        ``kill_once_marker``: the worker kills itself the first time, i.e. while that file does not exist).
    log : callable or None
        Progress lines (default: stderr).
    dashboard : bool, default False
        Start Dask's dashboard (a local cluster's on port 8787, or a free one if that is taken) and log its
        address.
    lease_s : float, default 120.0
        How long this client's claim on a run lasts without renewal (renewed as runs finish); another client on
        the same database skips claimed runs and takes over expired claims, or at once those of a client on the
        same host whose process is gone.
    validate : bool, default True
        Check every grid value and random bound against the scenario before anything starts
        (:meth:`SweepSpec.validate_on_client`); ``False`` lets invalid values reach the workers, where they are
        recorded as failed runs (a fault-injection path for tests).

    Returns
    -------
    SweepOutcome
        Counts and the wall time.
    """
    say = log or (lambda s: print(s, file=sys.stderr, flush=True))
    t0 = time.perf_counter()
    if validate:
        spec.validate_on_client()
    runs = spec.runs()
    ids = [r.id for r in runs]
    if len(set(ids)) != len(ids):
        raise ConfigurationError("the sweep expands to duplicate runs (identical effective configurations)")
    store = ResultStore(db)
    store.write_sweep(spec.name, {"name": spec.name, "tasks": spec.tasks, "controllers": spec.controllers,
                                  "seeds": spec.seeds, "base": spec.base, "grid": spec.grid})
    done = store.finished_ids(include_failed=not retry_failed)
    client_id = f"{socket.gethostname()}:{os.getpid()}:{uuid.uuid4().hex[:8]}"
    claimed = set(store.claim([r.id for r in runs if r.id not in done], client_id, lease_s, retry_failed))
    todo = [r for r in runs if r.id in claimed]
    others = len(runs) - len(done & set(ids)) - len(todo)
    say(f"sweep '{spec.name}': {len(runs)} runs, {len(runs) - len(todo) - others} already in {db}, {others} claimed "
        f"by another client, {len(todo)} to run")
    if not todo:
        store.close()
        return SweepOutcome(len(runs), len(runs), 0, 0, time.perf_counter() - t0)
    try:
        client = _client(scheduler, workers, dashboard)
    except BaseException:
        store.release(client_id)
        store.close()
        raise
    if dashboard:
        say(f"Dask dashboard: {client.dashboard_link}")
    executed = failed = 0
    renewed = time.time()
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
        store.renew(client_id, lease_s)
        renewed = time.time()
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
            store.write_run(rec, client_id)
            if time.time() - renewed > lease_s / 3:
                store.renew(client_id, lease_s)
                renewed = time.time()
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
        store.release(client_id)
        store.close()
    return SweepOutcome(len(runs), len(runs) - len(todo), executed, failed, time.perf_counter() - t0, interrupted)
