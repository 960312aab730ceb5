"""Validation helpers of the configuration and design objects (one message style everywhere)."""

from __future__ import annotations

import numpy as np

from rampc._inputs import is_real_number
from rampc.errors import ConfigurationError


def _positive(where: str, **values: float) -> None:
    for k, v in values.items():
        name = f"{where}.{k}" if where else k
        if not (is_real_number(v) and np.isfinite(v) and v > 0):
            raise ConfigurationError(f"{name} must be a finite number > 0; got {v!r}")


def _allow_large() -> bool:
    import os

    return bool(os.environ.get("RAMPC_ALLOW_LARGE"))


def _at_most(name: str, value: float, limit: float, what: str) -> None:
    """Refuse a value that sizes memory or time beyond ``limit`` (``--allow-large`` lifts it)."""
    if not is_real_number(value):
        raise ConfigurationError(f"{name} must be a number; got {value!r}")
    if value > limit and not _allow_large():
        raise ConfigurationError(f"{name} = {value} is above the limit {limit} ({what}); lower it, or pass "
                                 "--allow-large (RAMPC_ALLOW_LARGE=1 for the library)")


MAX_HORIZON = 500
MAX_SUBSTEPS = 1000
MAX_DURATION_S = 3600.0
MAX_RATE_HZ = 10_000.0
