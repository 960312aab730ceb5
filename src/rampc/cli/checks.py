"""Validation of every user-supplied command-line value, before any computation.

Each check raises :class:`~rampc.errors.ConfigurationError` (or ``argparse.ArgumentTypeError`` inside
argparse) with one line that names the parameter, its value and what is valid; the CLI turns it into exit 2.
"""

from __future__ import annotations

import argparse
import os
import re
import tempfile
from pathlib import Path

from rampc.errors import ConfigurationError

MAX_COUNT = 10_000_000
"""Upper limit of ``--runs``, ``--steps``, ``--seeds`` (a typo guard; ``--allow-large`` lifts it)."""
MAX_WORKERS = 256
SQLITE_MAGIC = b"SQLite format 3\x00"
_SCHEDULER = re.compile(r"^(tcp|tls|ucx|inproc)://[A-Za-z0-9_.\-\[\]:]+:\d{1,5}$")


def count(name: str, limit: int = MAX_COUNT):
    """An argparse type: an integer ≥ 1 (and ≤ ``limit``)."""

    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be an integer ≥ 1; got {text!r}") from None
        if v < 1:
            raise argparse.ArgumentTypeError(f"{name} must be an integer ≥ 1; got {v}")
        if v > limit and not os.environ.get("RAMPC_ALLOW_LARGE"):
            raise argparse.ArgumentTypeError(
                f"{name} = {v} is above the limit {limit}; pass --allow-large to run it anyway"
            )
        return v

    parse.__name__ = name
    return parse


def real_in(name: str, lo: float, hi: float):
    """An argparse type: a finite number in ``[lo, hi]``."""

    def parse(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a number in [{lo:g}, {hi:g}]; got {text!r}") from None
        if not lo <= v <= hi:
            raise argparse.ArgumentTypeError(f"{name} must be a number in [{lo:g}, {hi:g}]; got {v:g}")
        return v

    parse.__name__ = name
    return parse


def seed(text: str) -> int:
    """An argparse type: a seed, an integer in [0, 2³²)."""
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--seed must be an integer ≥ 0; got {text!r}") from None
    if not 0 <= v < 2**32:
        raise argparse.ArgumentTypeError(f"--seed must be an integer in [0, 2^32); got {v}")
    return v


def readable_file(name: str, path: str | None) -> None:
    """``path`` (if given) is an existing, readable regular file."""
    if path is None:
        return
    p = Path(path)
    if not p.exists():
        raise ConfigurationError(f"{name} {path!r}: no such file")
    if not p.is_file():
        what = "a directory" if p.is_dir() else "not a regular file (a device, a pipe or a socket)"
        raise ConfigurationError(f"{name} {path!r} is {what}; give a .toml file")
    if not os.access(p, os.R_OK):
        raise ConfigurationError(f"{name} {path!r} is not readable (permissions)")


def writable_dir(name: str, path: str | None) -> None:
    """``path`` (if given) is an existing writable directory or can be created as one (nothing is left behind
    if it did not exist)."""
    if path is None:
        return
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise ConfigurationError(f"{name} {path!r} is an existing file; give a directory (it would be overwritten)")
    probe = p
    while not probe.exists():
        probe = probe.parent
    if not probe.is_dir():
        raise ConfigurationError(f"{name} {path!r}: {str(probe)!r} is a file, so the directory cannot be created")
    # a real write in the folder or its nearest existing parent (probe), not os.access: root passes every permission
    # test, also where nothing can be created
    try:
        os.rmdir(tempfile.mkdtemp(dir=probe, prefix=".rampc-write-test-"))
    except OSError as e:
        where = "" if probe == p else f": nothing can be created in {str(probe)!r}"
        raise ConfigurationError(f"{name} {path!r} is not writable{where} ({e.__class__.__name__}: "
                                 f"{e.strerror or e}); choose a folder you can write to") from None


def sqlite_file(name: str, path: str, must_exist: bool) -> None:
    """``path`` is an SQLite database (or, when ``must_exist`` is false, absent/empty and creatable)."""
    p = Path(path)
    if not p.exists():
        if must_exist:
            raise ConfigurationError(f"{name} {path!r}: no such database")
        writable_dir(f"{name}'s folder", str(p.parent if str(p.parent) else "."))
        return
    if p.is_dir():
        raise ConfigurationError(f"{name} {path!r} is a directory, not an SQLite file")
    if p.stat().st_size == 0:
        if must_exist:
            raise ConfigurationError(f"{name} {path!r} is an empty file, not an SQLite database")
        return
    with p.open("rb") as fh:
        head = fh.read(16)
    if head != SQLITE_MAGIC:
        raise ConfigurationError(f"{name} {path!r} is not an SQLite database (its header is {head[:8]!r}); "
                                 "give a new path or a database written by `rampc sweep`")


def scheduler_address(text: str | None) -> None:
    if text is None:
        return
    if not _SCHEDULER.match(text):
        raise ConfigurationError(
            f"--scheduler {text!r} is not a Dask scheduler address; expected e.g. tcp://host:8786"
        )
    port = int(text.rsplit(":", 1)[1])
    if not 0 < port < 65536:
        raise ConfigurationError(f"--scheduler {text!r}: port {port} is not in 1..65535")


def results_dir(path: str, force: bool) -> None:
    """``rampc reproduce --out``: a new or empty folder, or one of an earlier run (cleared with ``--force``)."""
    writable_dir("--out", path)
    p = Path(path)
    if not p.exists() or not any(p.iterdir()):
        return
    if (p / "summary.json").exists() or (p / "runs").exists():
        if not force:
            raise ConfigurationError(
                f"--out {path!r} holds the results of an earlier run; pass --force to replace them, or give a new "
                "folder"
            )
        return
    raise ConfigurationError(f"--out {path!r} is a non-empty folder that is not a rampc results folder; give a new "
                             "or empty folder")
