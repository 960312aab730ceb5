"""Construction-time linear algebra on one BLAS thread.

The matrices rampc builds (the condensed QP, the mRPI recursion, the invariant sets) are small: tens to a few
hundred rows. For these a multi-threaded BLAS (OpenBLAS by default with numpy's wheels) spends more time waking
and joining its threads than computing; on a loaded 2-core machine the tube MPC's construction took 15–25 ms with
two BLAS threads and 11–13 ms with one (``benchmarks/bench_mpc.py``, construction). The constructors therefore run
under :func:`one_blas_thread`, which limits the BLAS thread pool (``threadpoolctl``) while they run and restores it
afterwards. The limit is process-wide for that time: another Python thread using BLAS concurrently runs on one
thread until the constructor returns (constructors in several threads share one limit, restored when the last
one returns).

``RAMPC_BLAS_THREADS`` sets the limit (default 1); ``RAMPC_BLAS_THREADS=0`` leaves the thread pool alone (for
very long horizons, where the products become large enough to gain from threads).
"""

from __future__ import annotations

import functools
import os
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any, TypeVar

from rampc.errors import ConfigurationError

F = TypeVar("F", bound=Callable[..., Any])

_state: dict[str, Any] = {}


def _limit() -> int:
    raw = os.environ.get("RAMPC_BLAS_THREADS", "1")
    try:
        n = int(raw)
    except ValueError:
        n = -1
    if n < 0:
        raise ConfigurationError(
            f"RAMPC_BLAS_THREADS must be an integer ≥ 0 (the BLAS threads of rampc's constructors; 0 leaves BLAS "
            f"alone); got {raw!r}. Unset it for the default (1)."
        )
    return n


def check_environment() -> None:
    """Refuse a ``RAMPC_BLAS_THREADS`` that is not an integer ≥ 0 (:class:`~rampc.ConfigurationError`): the
    command line calls it before it starts any work, the constructors on each call."""
    _limit()


def _controller() -> Any:
    if "c" not in _state:
        try:
            from threadpoolctl import ThreadpoolController

            _state["c"] = ThreadpoolController()
        except Exception:  # no threadpoolctl or an unknown BLAS: leave the thread pool as it is
            _state["c"] = None
    return _state["c"]


_lock = threading.Lock()


def _release_control() -> None:
    """Let any thread set OpenBLAS's pool again.

    threadpoolctl (≥ 3.7) lets only one thread, the first to set a limit, change a process-wide (pthreads)
    OpenBLAS pool; the calls of any other thread are silently ignored. Constructors in several threads enter and
    leave the limit in different threads (the first one in sets it, the last one out restores it), so without
    this the restore of a thread that did not set the limit did nothing, and the pool stayed at one thread
    after every constructor had returned. We hold :data:`_lock` around every change, so no other rampc thread
    is between a limit and its restore here."""
    try:
        from threadpoolctl import OpenBLASController
    except ImportError:  # threadpoolctl < 3.7 has no controlling thread
        return
    clear = getattr(OpenBLASController, "clear_controlling_thread", None)
    if clear is not None:
        clear(force=True)


def _set_threads(libs: list[tuple[Any, int]]) -> None:
    _release_control()
    try:
        for lib, n in libs:
            lib.set_num_threads(n)
    finally:
        _release_control()  # and leave no thread of ours in control (a later limit by the caller must work)


@contextmanager
def blas_threads_limited() -> Iterator[None]:
    """The BLAS thread pool limited to ``RAMPC_BLAS_THREADS`` (default 1) inside the block.

    Safe for constructors running in several threads at once: the first one in sets the limit and the last one
    out restores the pool (a count under a lock), so that no interleaving leaves the limit in place. The limit
    is set on the BLAS libraries directly, not by a threadpoolctl limiter, whose restore must come from the
    thread that set it."""
    n = _limit()
    if n <= 0:
        yield
        return
    with _lock:  # the controller too is made under the lock (two threads' first calls made two)
        c = _controller()
        if c is not None:
            if _state.get("depth", 0) == 0:
                libs = [lib for lib in c.lib_controllers if lib.user_api == "blas"]
                before = [(lib, k) for lib in libs if (k := lib.get_num_threads()) is not None]
                _set_threads([(lib, n) for lib, _ in before])
                _state["before"] = before
            _state["depth"] = _state.get("depth", 0) + 1
    if c is None:
        yield
        return
    try:
        yield
    finally:
        with _lock:
            _state["depth"] -= 1
            if _state["depth"] == 0:
                _set_threads(_state.pop("before"))


def one_blas_thread(f: F) -> F:
    """Decorator: ``f`` runs inside :func:`blas_threads_limited`."""

    @functools.wraps(f)
    def wrapped(*args: Any, **kwargs: Any) -> Any:
        with blas_threads_limited():
            return f(*args, **kwargs)

    return wrapped  # type: ignore[return-value]
