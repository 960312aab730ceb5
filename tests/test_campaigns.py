from __future__ import annotations

import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytest.importorskip("dask.distributed")

from rampc.campaigns.engine import run_sweep
from rampc.campaigns.report import sweep_report
from rampc.campaigns.spec import SweepSpec, load_sweep_spec
from rampc.campaigns.store import ResultStore
from rampc.campaigns.worker import characterize_design
from rampc.errors import ConfigurationError

TIMING = {"solve_ms_median", "solve_ms_p99"}
DURATION = 1.0  # the circle's length in the sweeps below that start from a stored Γ
MASSES = [0.9, 1.0, 1.1, 1.2, 1.3, 1.4]  # the grid of the resume and two-client tests: the same 12 runs


def _spec(name: str, masses: list[float], duration: float = 1.5, tilts: list[float] | None = None) -> dict:
    grid: dict = {"mass_factor": masses}
    if tilts:
        grid["plant.max_tilt_deg"] = tilts
    return {"name": name, "tasks": ["circle"], "controllers": ["rampc", "mpc_no_l1"], "seeds": 1,
            "base": {"tracking": {"duration_s": duration}}, "grid": grid}


def _table(db: Path) -> dict[str, tuple]:
    with ResultStore(db) as s:
        return {r["id"]: (r["status"], tuple(sorted((k, v) for k, v in (r["metrics"] or {}).items()
                                                     if k not in TIMING))) for r in s.rows()}


@pytest.fixture(scope="module")
def gamma() -> dict:
    """Γ of the design of every sweep below but the first (the circle of DURATION s), characterised once here.

    Γ is characterised once per design and stored in the database; a sweep that finds it there starts at its
    runs. The first test characterises its own design on a worker (the path a new database takes); the others
    are about scheduling, kills and resumption, so each starts from this stored Γ instead of characterising the
    same design again on its own cluster (≈ 11 s each on the slower CI machine).
    """
    run = SweepSpec.from_dict(_spec("gamma", [1.0], duration=DURATION)).runs()[0]
    return {"design_id": run.design_id, **characterize_design(run.design)}


def _store_gamma(db: Path, gamma: dict) -> None:
    with ResultStore(db) as s:
        s.write_gamma(gamma["design_id"], gamma["gamma"], gamma["characterization"])


@pytest.fixture(scope="module")
def reference_table(tmp_path_factory: pytest.TempPathFactory, gamma: dict) -> dict[str, tuple]:
    """The table of one clean sweep of the 12 runs of MASSES, on a new database: what a resumed or a repaired
    sweep must end up with."""
    db = tmp_path_factory.mktemp("reference") / "ref.db"
    _store_gamma(db, gamma)
    res = run_sweep(SweepSpec.from_dict(_spec("reference", MASSES, duration=DURATION)), db, workers=2,
                    log=lambda s: None)
    assert (res.executed, res.failed) == (12, 0)
    return _table(db)


def test_small_sweep_completes_and_rerun_executes_nothing(tmp_path: Path) -> None:
    spec = SweepSpec.from_dict(_spec("small", [1.0, 1.3], tilts=[25.0, 95.0]))
    db = tmp_path / "s.db"
    with pytest.raises(ConfigurationError, match="max_tilt_deg"):  # refused on the client by default
        run_sweep(spec, db, workers=2, log=lambda s: None)
    lines: list[str] = []
    first = run_sweep(spec, db, workers=2, log=lines.append, validate=False)
    assert (first.total, first.executed, first.skipped) == (8, 8, 0)
    assert "Γ ready for 1 design(s) (1 characterised now)" in lines  # a new database: Γ characterised on a worker
    with ResultStore(db) as s:
        assert s.gamma(spec.runs()[0].design_id) is not None
    # a deliberately failing run (tilt limit 95° is refused by the plant config) is recorded, not fatal
    assert first.failed == 4
    with ResultStore(db) as s:
        rows = s.rows()
    failed = [r for r in rows if r["status"] == "failed"]
    assert len(failed) == 4 and all("max_tilt_deg must be < 89" in r["error"] for r in failed)
    ok = [r for r in rows if r["status"] == "ok"]
    assert all(r["metrics"]["mean_position_error_m"] > 0 for r in ok) and len(ok) == 4
    assert all(r["version"] and r["duration_s"] > 0 for r in rows)
    again = run_sweep(spec, db, workers=2, log=lambda s: None, validate=False)
    assert (again.executed, again.skipped) == (0, 8)
    rep = sweep_report(db, tmp_path / "rep")
    assert rep["ok"] == 4 and len(rep["failed"]) == 4
    assert (tmp_path / "rep" / "sweep_report.md").exists() and (tmp_path / "rep" / "sweep_circle.png").exists()


def test_interrupted_sweep_resumes_to_the_same_table(tmp_path: Path, gamma: dict,
                                                     reference_table: dict[str, tuple]) -> None:
    spec_d = _spec("kill", MASSES, duration=DURATION)
    spec_file = tmp_path / "kill.toml"
    from rampc.config import dumps_toml

    spec_file.write_text(dumps_toml({k: v for k, v in spec_d.items() if not isinstance(v, dict)}) + "\n"
                         + dumps_toml({"base": spec_d["base"], "grid": spec_d["grid"]}))
    db = tmp_path / "killed.db"
    _store_gamma(db, gamma)
    proc = subprocess.Popen([sys.executable, "-m", "rampc.cli.main", "sweep", str(spec_file), "--db", str(db),
                             "--workers", "2"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    n = 0
    deadline = time.time() + 180
    try:
        while time.time() < deadline:
            time.sleep(0.05)
            if db.exists():
                try:
                    with sqlite3.connect(db, timeout=1) as c:
                        n = c.execute("SELECT COUNT(*) FROM runs").fetchone()[0]
                except sqlite3.OperationalError:
                    continue
                if n >= 3:
                    break
            if proc.poll() is not None:
                break
    finally:
        os.killpg(proc.pid, signal.SIGKILL)  # the client and its local cluster, mid-sweep
        proc.wait()
    assert 3 <= n < 12, f"expected to kill mid-sweep, saw {n} rows"
    with ResultStore(db) as s:  # what was committed is intact
        assert all(r["status"] == "ok" and r["metrics"] for r in s.rows())
    spec = SweepSpec.from_dict(spec_d)
    resumed = run_sweep(spec, db, workers=2, log=lambda s: None)
    assert resumed.skipped >= 3 and resumed.skipped + resumed.executed == 12
    assert _table(db) == reference_table


def test_spec_validation_and_stable_ids() -> None:
    with pytest.raises(ConfigurationError, match=r"unknown key\(s\) \['grids'\].*valid keys"):
        SweepSpec.from_dict({"name": "x", "grids": {}})
    with pytest.raises(ConfigurationError, match="sweep task 'spiral'"):
        SweepSpec.from_dict({"name": "x", "tasks": ["spiral"]})
    with pytest.raises(ConfigurationError, match=r"unknown key\(s\) \['horizn'\] in \[mpc\]"):
        SweepSpec.from_dict({"name": "x", "base": {"mpc": {"horizn": 3}}})
    a = SweepSpec.from_dict(_spec("ids", [1.0, 1.2])).runs()
    b = SweepSpec.from_dict(_spec("ids", [1.2, 1.0])).runs()
    assert {r.id for r in a} == {r.id for r in b} and len(a) == 4
    c = SweepSpec.from_dict(_spec("ids", [1.0, 1.21])).runs()
    assert len({r.id for r in a} & {r.id for r in c}) == 2
    # plant parameters do not change the design (one Γ characterisation)
    assert len({r.design_id for r in a}) == 1
    d = SweepSpec.from_dict({**_spec("ids", [1.0]), "grid": {"mpc.horizon": [10, 20]}}).runs()
    assert len({r.design_id for r in d}) == 2


def test_default_spec_ships_and_expands() -> None:
    spec = load_sweep_spec(None)
    runs = spec.runs()
    assert len(runs) == 5 * 5 * 3 * 4 * 3
    masses = {round(r.config["plant"]["mass_kg"] / r.config["plant"]["nominal_mass_kg"], 6) for r in runs}
    assert masses == {0.6, 0.8, 1.0, 1.2, 1.4}


def test_killed_worker_loses_nothing(tmp_path: Path, gamma: dict) -> None:
    """A worker process dies in the middle of a run: Dask reschedules the run, every run ends up stored once."""
    spec = SweepSpec.from_dict(_spec("killworker", [1.0, 1.1, 1.2], duration=DURATION))
    marker = tmp_path / "killed"
    target = spec.runs()[2].id
    _store_gamma(tmp_path / "k.db", gamma)
    lines: list[str] = []
    res = run_sweep(spec, tmp_path / "k.db", workers=2, log=lines.append, dashboard=True,
                    inject=lambda d: {"kill_once_marker": str(marker)} if d["id"] == target else {})
    assert marker.exists()  # a worker really died
    # (and, on the side, --dashboard says where its dashboard is: it used to start one on a port nobody was told)
    assert any(t.startswith("Dask dashboard: http://") and t.endswith("/status") for t in lines), lines
    assert res.executed == 6 and res.failed == 0
    with ResultStore(tmp_path / "k.db") as s:
        rows = s.rows()
    assert len(rows) == 6 and all(r["status"] == "ok" for r in rows)


def test_store_precedence_ok_row_is_never_replaced(tmp_path: Path) -> None:
    base = {"sweep": "p", "task": "circle", "controller": "rampc", "seed": 0, "params": {}, "design_id": "d",
            "config": {}, "metrics": {"e": 1.0}, "error": None}
    with ResultStore(tmp_path / "p.db") as s:
        assert s.write_run({**base, "id": "a", "status": "ok"})
        assert not s.write_run({**base, "id": "a", "status": "failed", "error": "late failure"})
        assert not s.write_run({**base, "id": "a", "status": "ok", "metrics": {"e": 2.0}})  # a duplicate
        assert s.write_run({**base, "id": "b", "status": "failed", "error": "x"})
        assert s.write_run({**base, "id": "b", "status": "ok"})  # a retry replaces a failed row
        rows = {r["id"]: r for r in s.rows()}
    assert rows["a"]["status"] == "ok" and rows["a"]["metrics"] == {"e": 1.0}
    assert rows["b"]["status"] == "ok"


def _open_store_at_once(db: str, barrier, results) -> None:
    barrier.wait()  # every process opens the new file at the same moment
    try:
        with ResultStore(db):
            pass
        results.put("ok")
    except Exception as e:  # (reported to the parent, which asserts)
        results.put(f"{type(e).__name__}: {e}")


@pytest.mark.skipif(sys.platform != "linux", reason="fork start method")
def test_clients_opening_one_new_database_at_once_all_succeed(tmp_path: Path) -> None:
    """Four processes open the same new database at the same moment, 150 times: SQLite refused the switch to WAL
    at once as "database is locked" (without waiting for the busy timeout) in ≈ 1.4 % of the opens before the
    store retried it; every open succeeds now."""
    import multiprocessing as mp

    ctx = mp.get_context("fork")
    got: dict[str, int] = {}
    for trial in range(150):
        barrier, results = ctx.Barrier(4), ctx.Queue()
        procs = [ctx.Process(target=_open_store_at_once, args=(str(tmp_path / f"{trial}.db"), barrier, results))
                 for _ in range(4)]
        for p in procs:
            p.start()
        for p in procs:
            p.join(timeout=60)
        for _ in procs:
            r = results.get(timeout=10)
            got[r] = got.get(r, 0) + 1
    assert got == {"ok": 600}


_CLIENT = """
import json, sys
from pathlib import Path
from rampc.campaigns.engine import run_sweep
from rampc.campaigns.spec import SweepSpec
spec = SweepSpec.from_dict(json.loads(Path(sys.argv[1]).read_text()))
log = Path(sys.argv[3])
fail = sys.argv[4] == "failing"
def inject(d):
    with log.open("a") as fh:
        fh.write(d["id"] + "\\n")
    return {"fail": "injected failure"} if fail else {}
res = run_sweep(spec, sys.argv[2], workers=1, inject=inject, log=lambda s: None)
print(json.dumps({"executed": res.executed, "failed": res.failed, "skipped": res.skipped}))
"""


def test_two_concurrent_clients_one_failing_keep_every_ok_row(tmp_path: Path, gamma: dict,
                                                              reference_table: dict[str, tuple]) -> None:
    import json

    # the clients' sweeps overlap in two grid points (4 runs): whoever claims a run first runs it
    specs = {"clean": _spec("two", MASSES[:4], duration=DURATION),
             "failing": _spec("two", MASSES[2:], duration=DURATION)}
    spec_d = _spec("two", MASSES, duration=DURATION)  # the union: 12 runs
    db = tmp_path / "two.db"
    _store_gamma(db, gamma)
    logs = {k: tmp_path / f"{k}.ids" for k in specs}
    procs = {}
    for k, sd in specs.items():
        f = tmp_path / f"{k}.json"
        f.write_text(json.dumps(sd))
        procs[k] = subprocess.Popen([sys.executable, "-c", _CLIENT, str(f), str(db), str(logs[k]), k],
                                    stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    outs = {}
    for k, p in procs.items():
        out, err = p.communicate(timeout=300)
        assert p.returncode == 0 and out.strip(), f"client {k!r} exited {p.returncode}: {err.strip()[-2000:]}"
        outs[k] = json.loads(out.strip().splitlines()[-1])
    ids = {k: set(logs[k].read_text().split()) if logs[k].exists() else set() for k in logs}
    assert not (ids["clean"] & ids["failing"]), "a run was executed by both clients"
    assert outs["clean"]["executed"] + outs["failing"]["executed"] == 12
    assert outs["failing"]["executed"] >= 4 and outs["clean"]["executed"] >= 4
    with ResultStore(db) as s:
        rows = s.rows()
        assert s.conn.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
        assert s.conn.execute("SELECT COUNT(*) FROM claims").fetchone()[0] == 0  # every claim released
    assert {r["id"] for r in rows if r["status"] == "ok"} == ids["clean"]
    assert {r["id"] for r in rows if r["status"] == "failed"} == ids["failing"]
    # a clean retry completes the sweep: exactly the table of a clean sweep, the ok rows untouched
    ok_before = {r["id"]: r["finished_at"] for r in rows if r["status"] == "ok"}
    spec = SweepSpec.from_dict(spec_d)
    run_sweep(spec, db, workers=2, retry_failed=True, log=lambda s: None)
    assert _table(db) == reference_table
    with ResultStore(db) as s:
        after = {r["id"]: r["finished_at"] for r in s.rows()}
    assert all(after[i] == t for i, t in ok_before.items())
