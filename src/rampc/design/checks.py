"""Validation helpers of the configuration and design objects (one message style everywhere)."""

from __future__ import annotations

import numpy as np

from rampc.errors import ConfigurationError


def _positive(where: str, **values: float) -> None:
    for k, v in values.items():
        if not (np.isfinite(v) and v > 0):
            name = f"{where}.{k}" if where else k
            raise ConfigurationError(f"{name} must be a finite number > 0; got {v}")


def _allow_large() -> bool:
    import os

    return bool(os.environ.get("RAMPC_ALLOW_LARGE"))


def _at_most(name: str, value: float, limit: float, what: str) -> None:
    """Refuse a value that sizes memory or time beyond ``limit`` (``--allow-large`` lifts it)."""
    if value > limit and not _allow_large():
        raise ConfigurationError(f"{name} = {value} is above the limit {limit} ({what}); lower it or pass "
                                 "--allow-large")


MAX_HORIZON = 500
MAX_SUBSTEPS = 1000
MAX_DURATION_S = 3600.0
MAX_RATE_HZ = 10_000.0
