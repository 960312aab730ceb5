"""SQLite result store: one row per run, written in its own transaction as the run finishes."""

from __future__ import annotations

import contextlib
import json
import sqlite3
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

_BUSY_S = 30.0  # how long a client waits for another one's lock [s]

SCHEMA = """
CREATE TABLE IF NOT EXISTS runs (
    id TEXT PRIMARY KEY,
    sweep TEXT NOT NULL,
    task TEXT NOT NULL,
    controller TEXT NOT NULL,
    seed INTEGER NOT NULL,
    params TEXT NOT NULL,
    design_id TEXT NOT NULL,
    config TEXT NOT NULL,
    status TEXT NOT NULL CHECK (status IN ('ok', 'failed')),
    metrics TEXT,
    error TEXT,
    started_at REAL,
    finished_at REAL,
    duration_s REAL,
    worker TEXT,
    version TEXT
);
CREATE INDEX IF NOT EXISTS runs_sweep ON runs (sweep);
CREATE TABLE IF NOT EXISTS gammas (
    design_id TEXT PRIMARY KEY,
    gamma TEXT NOT NULL,
    characterization TEXT,
    created_at REAL NOT NULL
);
CREATE TABLE IF NOT EXISTS claims (
    id TEXT PRIMARY KEY,
    client TEXT NOT NULL,
    expires_at REAL NOT NULL
);
CREATE TABLE IF NOT EXISTS sweeps (
    name TEXT PRIMARY KEY,
    spec TEXT NOT NULL,
    updated_at REAL NOT NULL
);
"""

COLUMNS = ("id", "sweep", "task", "controller", "seed", "params", "design_id", "config", "status", "metrics",
           "error", "started_at", "finished_at", "duration_s", "worker", "version")


def _dead_local_client(client: str) -> bool:
    """Claims are named ``host:pid:nonce``; on this host, a pid that no longer exists is a dead client."""
    import os
    import socket

    parts = client.split(":")
    if len(parts) != 3 or parts[0] != socket.gethostname() or not parts[1].isdigit():
        return False
    try:
        os.kill(int(parts[1]), 0)
    except ProcessLookupError:
        return True
    except PermissionError:
        return False
    return False


class ResultStore:
    """The SQLite database of a sweep. Every write is one transaction: a killed process leaves no half row.

    Parameters
    ----------
    path : str or Path
        The database file (created if missing; an existing file must be a rampc sweep database).
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.conn = sqlite3.connect(self.path, timeout=_BUSY_S, isolation_level=None)  # explicit transactions
        self._wal()
        self.conn.execute("PRAGMA synchronous=NORMAL")
        self.conn.executescript(SCHEMA)

    def _wal(self) -> None:
        """The database in WAL mode (kept in the file). Switching the mode can be refused at once as "database is
        locked" while another client opens the same new file (SQLite does not wait there for the busy timeout:
        11 of 800 opens of four processes at once, before this retry), so it is retried for up to the same
        timeout."""
        deadline = time.monotonic() + _BUSY_S
        while True:
            try:
                self.conn.execute("PRAGMA journal_mode=WAL")
                return
            except sqlite3.OperationalError as e:
                if "locked" not in str(e) or time.monotonic() > deadline:
                    raise
                time.sleep(0.005)

    @contextlib.contextmanager
    def _tx(self) -> Iterator[None]:
        """One write transaction (``BEGIN IMMEDIATE``: concurrent writers wait up to the 30 s timeout)."""
        self.conn.execute("BEGIN IMMEDIATE")
        try:
            yield
        except BaseException:
            self.conn.execute("ROLLBACK")
            raise
        self.conn.execute("COMMIT")

    def close(self) -> None:
        """Close the database."""
        self.conn.close()

    def __enter__(self) -> ResultStore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def finished_ids(self, sweep: str | None = None, include_failed: bool = True) -> set[str]:
        """The ids of finished runs (of ``sweep``, or all), with the failed ones unless ``include_failed=False``."""
        q = "SELECT id FROM runs" + (" WHERE sweep = ?" if sweep else "")
        rows = self.conn.execute(q, (sweep,) if sweep else ()).fetchall()
        ids = {r[0] for r in rows}
        if not include_failed:
            failed = {r[0] for r in self.conn.execute("SELECT id FROM runs WHERE status = 'failed'").fetchall()}
            ids -= failed
        return ids

    def write_run(self, rec: dict[str, Any], client: str | None = None) -> bool:
        """Store one finished run (one transaction) with precedence: a new row is inserted; an existing
        ``failed`` row is replaced (a retry); an existing ``ok`` row is **never** replaced (neither by a failure
        nor by a duplicate). Releases ``client``'s claim on the run. Returns whether the row was written."""
        vals = [rec.get(c) for c in COLUMNS]
        for i, c in enumerate(COLUMNS):
            if c in ("params", "config", "metrics") and vals[i] is not None and not isinstance(vals[i], str):
                vals[i] = json.dumps(vals[i], sort_keys=True, default=float)
        updates = ", ".join(f"{c} = excluded.{c}" for c in COLUMNS if c != "id")
        with self._tx():
            cur = self.conn.execute(
                f"INSERT INTO runs ({', '.join(COLUMNS)}) VALUES ({', '.join('?' * len(COLUMNS))}) "
                f"ON CONFLICT(id) DO UPDATE SET {updates} WHERE runs.status = 'failed'", vals
            )
            if client is not None:
                self.conn.execute("DELETE FROM claims WHERE id = ? AND client = ?", (rec.get("id"), client))
        return cur.rowcount > 0

    def claim(self, ids: list[str], client: str, lease_s: float, retry_failed: bool = False) -> list[str]:
        """Claim the runs of ``ids`` that are neither stored (``ok``; or ``failed`` unless ``retry_failed``) nor
        claimed by another client with an unexpired lease; one ``BEGIN IMMEDIATE`` transaction, so two clients
        never claim the same run. Returns the ids now claimed by ``client`` (lease ``lease_s`` seconds)."""
        now = time.time()
        got: list[str] = []
        self.conn.execute("BEGIN IMMEDIATE")
        try:
            self.conn.execute("DELETE FROM claims WHERE expires_at < ?", (now,))  # stale claims expire
            others = self.conn.execute("SELECT DISTINCT client FROM claims WHERE client != ?", (client,)).fetchall()
            for (other,) in others:
                if _dead_local_client(other):  # a client on this host whose process is gone
                    self.conn.execute("DELETE FROM claims WHERE client = ?", (other,))
            done_q = "SELECT id FROM runs" + ("" if not retry_failed else " WHERE status = 'ok'")
            done = {r[0] for r in self.conn.execute(done_q)}
            taken = {r[0] for r in self.conn.execute("SELECT id FROM claims WHERE client != ?", (client,))}
            for i in ids:
                if i in done or i in taken:
                    continue
                self.conn.execute("INSERT OR REPLACE INTO claims (id, client, expires_at) VALUES (?, ?, ?)",
                                  (i, client, now + lease_s))
                got.append(i)
            self.conn.execute("COMMIT")
        except BaseException:
            self.conn.execute("ROLLBACK")
            raise
        return got

    def renew(self, client: str, lease_s: float) -> None:
        """Extend the lease of every claim of ``client`` (its heartbeat)."""
        with self._tx():
            self.conn.execute("UPDATE claims SET expires_at = ? WHERE client = ?", (time.time() + lease_s, client))

    def release(self, client: str) -> None:
        """Drop every claim of ``client`` (at the end of its sweep, or when it is interrupted)."""
        with self._tx():
            self.conn.execute("DELETE FROM claims WHERE client = ?", (client,))

    def write_sweep(self, name: str, spec: dict[str, Any]) -> None:
        """Record a sweep's spec (one transaction)."""
        with self._tx():
            self.conn.execute("INSERT OR REPLACE INTO sweeps (name, spec, updated_at) VALUES (?, ?, ?)",
                              (name, json.dumps(spec, sort_keys=True, default=float), time.time()))

    def gamma(self, design_id: str) -> list[float] | None:
        """The Γ stored for a design id, or None."""
        row = self.conn.execute("SELECT gamma FROM gammas WHERE design_id = ?", (design_id,)).fetchone()
        return json.loads(row[0]) if row else None

    def write_gamma(self, design_id: str, gamma: list[float], characterization: dict[str, Any]) -> None:
        """Store the Γ of a design id (one transaction)."""
        with self._tx():
            self.conn.execute("INSERT OR REPLACE INTO gammas VALUES (?, ?, ?, ?)",
                              (design_id, json.dumps(gamma), json.dumps(characterization, default=float),
                               time.time()))

    def rows(self, sweep: str | None = None) -> list[dict[str, Any]]:
        """Every run's row (spec, metrics or error) as dicts."""
        q = f"SELECT {', '.join(COLUMNS)} FROM runs" + (" WHERE sweep = ?" if sweep else "") + " ORDER BY id"
        out = []
        for r in self.conn.execute(q, (sweep,) if sweep else ()).fetchall():
            d = dict(zip(COLUMNS, r, strict=True))
            for c in ("params", "config", "metrics"):
                d[c] = json.loads(d[c]) if d[c] else None
            out.append(d)
        return out

    def count(self) -> dict[str, int]:
        """The number of runs recorded per status (``ok``, ``failed``, …)."""
        rows = self.conn.execute("SELECT status, COUNT(*) FROM runs GROUP BY status").fetchall()
        return {s: n for s, n in rows}
