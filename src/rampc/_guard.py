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

A copy (``copy.deepcopy``, ``copy.copy``, ``pickle``) is taken under the guard too (:func:`guarded_copies`), so that
it is the state between two calls, never half of one: a copy waits up to :data:`COPY_WAIT_S` for a call in another
thread to end, and a call from another thread waits for a copy in progress instead of being refused. Without it,
copies taken by a second thread while the loop stepped came out torn (their next steps matched no state the
original was ever in): 5 of 1068 deep copies and 83 of 3037 pickles (``tests/test_threads.py``). The readable
state (the ℓ1 estimates, the Γ monitor's counts, ``fallbacks``) is read the same way (:func:`read_guarded`).
"""

from __future__ import annotations

import _thread
import copy
import functools
import threading
import weakref
from collections.abc import Callable
from typing import Any, TypeVar

from rampc.errors import ConcurrentUseError

COPY_WAIT_S = 10.0
"""How long a copy or a read waits for a call in another thread to end, and a call for a copy or read [s]."""
_COUNT = _thread.allocate_lock()  # for CallGuard.copying (two threads may copy or read one object at once)


class CallGuard(_thread.RLock):  # type: ignore[misc]
    """A re-entrant lock that pickles and copies as a fresh, unheld one (objects that share one guard share one
    fresh guard in their copy: pickle's and deepcopy's memo). ``copying`` counts the copies waiting for it or
    holding it (:meth:`wait_for_copy`)."""

    __slots__ = ("copying",)

    def __init__(self) -> None:
        self.copying = 0

    def __reduce__(self) -> tuple[Any, tuple[()]]:
        return (type(self), ())

    def wait_for_copy(self) -> bool:
        """After a refused ``acquire(False)``: when a copy or a read holds or awaits the guard, wait for it (at
        most :data:`COPY_WAIT_S`) and hold the guard (True); otherwise False, and the call is refused. Off the hot
        path: only a call that found the guard taken comes here."""
        return bool(self.copying) and self.acquire(True, COPY_WAIT_S)

    def take_waiting(self, what: str) -> None:
        """Hold the guard for a copy or a read from another thread: wait for the call in progress (at most
        :data:`COPY_WAIT_S`, else :class:`~rampc.ConcurrentUseError`), counted in ``copying`` until
        :meth:`release_waiting`, so that a call arriving meanwhile waits instead of being refused."""
        with _COUNT:
            self.copying += 1
        if not self.acquire(True, COPY_WAIT_S):
            with _COUNT:
                self.copying -= 1
            raise busy(f"{what} (waited {COPY_WAIT_S:g} s for the call in progress)")

    def release_waiting(self) -> None:
        """The end of :meth:`take_waiting` (released first: a call arriving in between takes the free guard)."""
        self.release()
        with _COUNT:
            self.copying -= 1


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
        if not g.acquire(False) and not g.wait_for_copy():
            raise busy(f"{type(self).__name__}.{name}")
        try:
            return method(self, *args, **kwargs)
        finally:
            g.release()

    return call  # type: ignore[return-value]


G = TypeVar("G", bound=Callable[[Any], Any])


def read_guarded(getter: G) -> G:
    """A read of run-time state (a property's getter) under the object's guard: never half of a call in another
    thread. Free or held by this thread (a callback inside the object's call): read at once. Held by another
    thread: wait for its call to end. Either way the read is counted (:meth:`CallGuard.take_waiting`), so that a
    call arriving during it waits instead of being refused. Two reads are two moments: a step may fall between
    them (the step's :class:`~rampc.closed_loop.Command` carries its estimates together)."""

    @functools.wraps(getter)
    def read(self: Any) -> Any:
        g = self._guard
        # always counted (even when the guard is free): a call arriving during the read waits for it
        g.take_waiting(f"reading {type(self).__name__}.{getter.__name__}")
        try:
            return getter(self)
        finally:
            g.release_waiting()

    return read  # type: ignore[return-value]


# The private copies that a pickle serialises (GuardedCopy.__reduce_ex__): taken under the guard, reachable from
# nothing else, so that their own parts are pickled as they are, without another copy
_SNAPSHOTS: weakref.WeakSet[Any] = weakref.WeakSet()
_COPYING = threading.local()  # per thread: the guards it holds for a copy (GuardedCopy._take_for_copy)


class GuardedCopy:
    """Copies under the object's guard (``self._guard``): ``copy.deepcopy``, ``copy.copy`` and ``pickle`` give the
    state between two calls, never half of one. Given to a class by :func:`guarded_copies` (its methods copied into
    the class, not inherited: a base class lengthens every attribute lookup's path through the MRO).

    - A copy from another thread waits for the call in progress (at most :data:`COPY_WAIT_S`, then
      :class:`~rampc.ConcurrentUseError`); a call from another thread waits for the copy in progress.
    - A copy inside one of the object's own calls (a callback on the stepping thread) is refused: it would be
      half a step.
    - ``copy.copy`` is a deep copy: a shallow one would be a second controller stepping on the first one's state
      arrays.
    - A pickle serialises a deep copy taken under the guard. The object and its parts come out as one, with the
      sharing among them kept; a part pickled again beside its owner (``pickle.dumps((ctrl, ctrl.mpc))``) comes
      out as a copy of its own.
    """

    __slots__ = ()
    _guard: CallGuard

    def _take_for_copy(self, what: str) -> CallGuard:
        g = self._guard
        mine = _COPYING.__dict__.setdefault("guards", {})  # this thread's copies in progress: id(guard) → depth
        if g._is_owned():  # type: ignore[attr-defined]  # (_thread.RLock's, unannotated)
            if id(g) not in mine:
                raise ConcurrentUseError(
                    f"{what}: called inside a call on this object (or on the controller it belongs to), e.g. from "
                    "a reference or obstacle callback during a step; a copy there would hold half a step. Copy it "
                    "between calls; nothing changed.")
            g.acquire()  # (a part of the object this thread is copying: re-entrant)
            mine[id(g)] += 1
            return g
        g.take_waiting(what)
        mine[id(g)] = 1
        return g

    @staticmethod
    def _release_copy(g: CallGuard) -> None:
        mine = _COPYING.guards
        mine[id(g)] -= 1
        if mine[id(g)]:
            g.release()
        else:
            del mine[id(g)]
            g.release_waiting()

    def __deepcopy__(self, memo: dict[int, Any]) -> Any:
        g = self._take_for_copy(f"copying a {type(self).__name__}")
        try:
            cls = type(self)
            new = cls.__new__(cls)
            memo[id(self)] = new
            state: Any = copy.deepcopy(self.__getstate__(), memo)
            setstate = getattr(new, "__setstate__", None)
            if setstate is not None:
                setstate(state)
            else:
                new.__dict__.update(state)
            return new
        finally:
            self._release_copy(g)

    def __copy__(self) -> Any:
        return self.__deepcopy__({})

    def __reduce_ex__(self, protocol: Any) -> Any:
        if self in _SNAPSHOTS:
            return object.__reduce_ex__(self, protocol)
        memo: dict[int, Any] = {}
        snap = copy.deepcopy(self, memo)  # under the guard (__deepcopy__)
        for obj in memo.values():
            if getattr(type(obj), "_guarded_copies", False):
                _SNAPSHOTS.add(obj)
        return object.__reduce_ex__(snap, protocol)


T = TypeVar("T", bound=type)


def guarded_copies(cls: T) -> T:
    """``cls`` with :class:`GuardedCopy`'s copies (its methods set on the class)."""
    for name in ("_take_for_copy", "_release_copy", "__deepcopy__", "__copy__", "__reduce_ex__"):
        setattr(cls, name, GuardedCopy.__dict__[name])
    cls._guarded_copies = True  # type: ignore[attr-defined]
    return cls
