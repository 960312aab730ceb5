"""One call at a time per object: the guard of the stateful run-time objects (see :class:`CallGuard`).

A composed controller, an MPC (with its QP core), an ℓ1 controller and a Γ monitor each hold one loop's state: the
warm start and the previous plan, the adaptive estimates and the filter, the counts. Their compiled steps release
the GIL (``_kernel``: ``nogil``), so two threads calling one object at once would run its step twice at the same
time on the same arrays; without a guard an MPC solved from two threads returned a wrong answer in 11–26 % of its
solves, most of them a wrong plan reported "optimal" (``tests/test_threads.py``). Each public call that reads or
writes that state takes the object's guard without waiting and raises :class:`~rampc.ConcurrentUseError` when
another thread holds it, before anything changes. A composed controller shares one guard with its parts, so that a
call on a part (``controller.mpc.solve``) is refused too while the controller steps in another thread. The guard is
re-entrant: a call on the same thread (the controller's step calling its MPC, a reference callable calling back)
goes on. Independent objects run in parallel threads, bit for bit as alone.
"""

from __future__ import annotations

import _thread
import functools
from collections.abc import Callable
from typing import Any, TypeVar

from rampc.errors import ConcurrentUseError


class CallGuard(_thread.RLock):  # type: ignore[misc]
    """A re-entrant lock that pickles and copies as a fresh, unheld one (objects that share one guard share one
    fresh guard in their copy: pickle's and deepcopy's memo)."""

    __slots__ = ()

    def __reduce__(self) -> tuple[Any, tuple[()]]:
        return (type(self), ())


def busy(what: str) -> ConcurrentUseError:
    """The error of a call refused because another thread is inside a call on the same object."""
    return ConcurrentUseError(
        f"{what}: another thread is inside a call on this object (or on the controller it belongs to). It holds one "
        "control loop's state (warm start, plan, ℓ1 estimates) and runs one call at a time; this call was refused "
        "and nothing changed. Give each thread its own: copy.deepcopy(obj), or build another from the design.")


F = TypeVar("F", bound=Callable[..., Any])


def guarded(method: F) -> F:
    """``method`` under the object's guard (``self._guard``): refused with :class:`~rampc.ConcurrentUseError`
    while another thread holds it. For the calls off the hot path; the steps take their guard inline."""
    name = method.__name__

    @functools.wraps(method)
    def call(self: Any, *args: Any, **kwargs: Any) -> Any:
        g = self._guard
        if not g.acquire(False):
            raise busy(f"{type(self).__name__}.{name}")
        try:
            return method(self, *args, **kwargs)
        finally:
            g.release()

    return call  # type: ignore[return-value]
