"""SQLite result store: one row per run, written in its own transaction as the run finishes."""

from __future__ import annotations

import json
import sqlite3
import time
from pathlib import Path
from typing import Any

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
CREATE TABLE IF NOT EXISTS sweeps (
    name TEXT PRIMARY KEY,
    spec TEXT NOT NULL,
    updated_at REAL NOT NULL
);
"""

COLUMNS = ("id", "sweep", "task", "controller", "seed", "params", "design_id", "config", "status", "metrics",
           "error", "started_at", "finished_at", "duration_s", "worker", "version")


class ResultStore:
    """The database of a sweep. Every write is one transaction: a killed process leaves no half row."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.conn = sqlite3.connect(self.path, timeout=30.0)
        self.conn.execute("PRAGMA journal_mode=WAL")
        self.conn.execute("PRAGMA synchronous=NORMAL")
        with self.conn:
            self.conn.executescript(SCHEMA)

    def close(self) -> None:
        self.conn.close()

    def __enter__(self) -> ResultStore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def finished_ids(self, sweep: str | None = None, include_failed: bool = True) -> set[str]:
        q = "SELECT id FROM runs" + (" WHERE sweep = ?" if sweep else "")
        rows = self.conn.execute(q, (sweep,) if sweep else ()).fetchall()
        ids = {r[0] for r in rows}
        if not include_failed:
            failed = {r[0] for r in self.conn.execute("SELECT id FROM runs WHERE status = 'failed'").fetchall()}
            ids -= failed
        return ids

    def write_run(self, rec: dict[str, Any]) -> None:
        vals = [rec.get(c) for c in COLUMNS]
        for i, c in enumerate(COLUMNS):
            if c in ("params", "config", "metrics") and vals[i] is not None and not isinstance(vals[i], str):
                vals[i] = json.dumps(vals[i], sort_keys=True, default=float)
        with self.conn:
            self.conn.execute(
                f"INSERT OR REPLACE INTO runs ({', '.join(COLUMNS)}) VALUES ({', '.join('?' * len(COLUMNS))})", vals
            )

    def write_sweep(self, name: str, spec: dict[str, Any]) -> None:
        with self.conn:
            self.conn.execute("INSERT OR REPLACE INTO sweeps (name, spec, updated_at) VALUES (?, ?, ?)",
                              (name, json.dumps(spec, sort_keys=True, default=float), time.time()))

    def gamma(self, design_id: str) -> list[float] | None:
        row = self.conn.execute("SELECT gamma FROM gammas WHERE design_id = ?", (design_id,)).fetchone()
        return json.loads(row[0]) if row else None

    def write_gamma(self, design_id: str, gamma: list[float], characterization: dict[str, Any]) -> None:
        with self.conn:
            self.conn.execute("INSERT OR REPLACE INTO gammas VALUES (?, ?, ?, ?)",
                              (design_id, json.dumps(gamma), json.dumps(characterization, default=float),
                               time.time()))

    def rows(self, sweep: str | None = None) -> list[dict[str, Any]]:
        q = f"SELECT {', '.join(COLUMNS)} FROM runs" + (" WHERE sweep = ?" if sweep else "") + " ORDER BY id"
        out = []
        for r in self.conn.execute(q, (sweep,) if sweep else ()).fetchall():
            d = dict(zip(COLUMNS, r, strict=True))
            for c in ("params", "config", "metrics"):
                d[c] = json.loads(d[c]) if d[c] else None
            out.append(d)
        return out

    def count(self) -> dict[str, int]:
        rows = self.conn.execute("SELECT status, COUNT(*) FROM runs GROUP BY status").fetchall()
        return {s: n for s, n in rows}
