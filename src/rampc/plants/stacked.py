"""Plants of single axes as one plant of all of them: the stacked state and the stacked command.

The controllers of a :class:`~rampc.design.ControllerDesign` of several axes take the stacked state (axis 0's
states, then axis 1's, ...) and give one command entry per axis. A system whose axes are decoupled plants, like
the paper's setting of one plant (1) per axis, is flown by :func:`~rampc.closed_loop.simulate` and characterised
by :func:`~rampc.bounds.characterize` as one :class:`StackedPlant` of those plants.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from rampc._inputs import integer, real_array, real_number
from rampc.errors import ConfigurationError, check_finite


class StackedPlant:
    """Several plants as one :class:`~rampc.plants.Plant`: ``reset`` splits the state among them, ``step`` the
    command, and both return the parts' measurements concatenated.

    Parameters
    ----------
    plants : sequence of Plant
        The parts, in the order of the stacked state (one or more; each with ``dt``, ``reset`` and ``step``, all
        at the same ``dt``).
    states : sequence of int or None
        How many entries of the stacked state each part takes at ``reset``. None: each part's ``n`` (e.g.
        :class:`~rampc.plants.PaperPlant`'s), which every part must then have.
    inputs : sequence of int or None
        How many command entries each part takes at ``step`` (default: one per part, an axis each).

    Raises
    ------
    ConfigurationError
        No parts, a part that is not a plant, sizes that are not positive integers, a part without ``n`` when
        ``states`` is None, or parts at different sample times.

    Notes
    -----
    ``reset(state, rng)`` passes ``rng`` to every part in turn (they draw from one stream, in the parts' order;
    None: each part's own default). ``step`` checks the whole command (real, finite, the right size) before any
    part is stepped, so a refused command changes nothing. A part that refuses its own command after earlier parts
    were stepped (say, a :class:`~rampc.plants.PaperPlant` whose θ(k) left its box) leaves the parts out of step
    with each other: the error is raised and every later ``step`` is refused until the next ``reset``.
    ``true_state`` is the parts' true states concatenated when every part has one (otherwise the attribute does
    not exist, and :func:`~rampc.closed_loop.simulate` records the measurements).

    Examples
    --------
    >>> import numpy as np
    >>> from rampc.plants import PaperPlant, StackedPlant
    >>> A, b = np.array([[1.0, 0.1], [0.0, 1.0]]), np.array([0.005, 0.1])
    >>> plant = StackedPlant([PaperPlant(A, b, [0.0, 0.0], 0.5, dt=0.1), PaperPlant(A, b, [0.0, 0.0], 0.0, dt=0.1)])
    >>> plant.reset(np.zeros(4)).tolist()
    [0.0, 0.0, 0.0, 0.0]
    >>> plant.step([1.0, 0.0]).tolist()   # axis 0 pushed by u + ξ = 1.5, axis 1 at rest
    [0.0075, 0.15000000000000002, 0.0, 0.0]
    """

    def __init__(self, plants: Sequence[Any], states: Sequence[int] | None = None,
                 inputs: Sequence[int] | None = None) -> None:
        if isinstance(plants, (str, bytes)) or not isinstance(plants, Sequence):
            raise ConfigurationError(f"StackedPlant: plants must be a list of plants; got {type(plants).__name__}")
        parts = list(plants)
        if not parts:
            raise ConfigurationError("StackedPlant: needs at least one plant")
        for i, p in enumerate(parts):
            if not (callable(getattr(p, "reset", None)) and callable(getattr(p, "step", None))
                    and hasattr(p, "dt")):
                raise ConfigurationError(f"StackedPlant: part {i} ({type(p).__name__}) is not a plant: it needs dt, "
                                         "reset(state, rng) and step(command) (the rampc.plants.Plant protocol)")
        dts = [real_number(p.dt, f"StackedPlant: part {i}'s dt") for i, p in enumerate(parts)]
        dt = dts[0]
        if not (math.isfinite(dt) and dt > 0):
            raise ConfigurationError(f"StackedPlant: part 0's dt must be a finite number > 0 s; got {dt}")
        for i, d in enumerate(dts):
            if not abs(d - dt) <= 1e-9 * dt:
                raise ConfigurationError(f"StackedPlant: part {i} steps every {d:.6g} s but part 0 every {dt:.6g} s; "
                                         "the parts of one plant share one sample time")
        if states is None:
            missing = [i for i, p in enumerate(parts) if not hasattr(p, "n")]
            if missing:
                raise ConfigurationError(f"StackedPlant: part {missing[0]} ({type(parts[missing[0]]).__name__}) has "
                                         "no n; pass states=[...] (each part's number of state entries)")
            states = [p.n for p in parts]
        self._states = self._sizes(states, len(parts), "states")
        self._inputs = self._sizes([1] * len(parts) if inputs is None else inputs, len(parts), "inputs")
        self._parts = parts
        self.dt = dt
        self._broken: str | None = None

    @staticmethod
    def _sizes(sizes: Any, count: int, what: str) -> list[int]:
        if isinstance(sizes, np.ndarray) and sizes.ndim == 1:
            sizes = list(sizes)
        if isinstance(sizes, (str, bytes)) or not isinstance(sizes, Sequence):
            raise ConfigurationError(f"StackedPlant: {what} must be a list of {count} positive integers; "
                                     f"got {type(sizes).__name__}")
        if len(sizes) != count:
            raise ConfigurationError(f"StackedPlant: {what} has {len(sizes)} entries for {count} plants")
        return [integer(s, f"StackedPlant: {what}[{i}]", minimum=1) for i, s in enumerate(sizes)]

    @property
    def plants(self) -> tuple[Any, ...]:
        """The parts, in the stacked order."""
        return tuple(self._parts)

    @property
    def n(self) -> int:
        """The stacked state's size (the parts' ``states`` summed)."""
        return sum(self._states)

    @property
    def m(self) -> int:
        """The stacked command's size (the parts' ``inputs`` summed)."""
        return sum(self._inputs)

    def _split(self, v: np.ndarray, sizes: list[int]) -> list[np.ndarray]:
        return np.split(v, np.cumsum(sizes)[:-1])

    def reset(self, state: ArrayLike, rng: np.random.Generator | None = None) -> np.ndarray:
        """Reset each part to its slice of ``state`` (``rng`` passed to each in turn); return the stacked
        measurement."""
        x = real_array(state, "StackedPlant.reset state").ravel()
        if x.size != self.n:
            raise ConfigurationError(f"StackedPlant.reset: state must have {self.n} entries ({self._states} by "
                                     f"part); got {x.size}")
        check_finite("StackedPlant.reset state", x)
        self._broken = "reset did not complete"
        out = [np.asarray(p.reset(xi) if rng is None else p.reset(xi, rng), dtype=float).ravel()
               for p, xi in zip(self._parts, self._split(x, self._states), strict=True)]
        self._broken = None
        return np.concatenate(out)

    def step(self, command: ArrayLike) -> np.ndarray:
        """Apply each part's slice of ``command`` for one period; return the stacked measurement."""
        if self._broken is not None:
            raise ConfigurationError(f"StackedPlant.step: the parts are out of step ({self._broken}); reset the "
                                     "plant first")
        u = real_array(command, "StackedPlant.step command").ravel()
        if u.size != self.m:
            raise ConfigurationError(f"StackedPlant.step: command must have {self.m} entries ({self._inputs} by "
                                     f"part); got {u.size}")
        check_finite("StackedPlant.step command", u)
        out = []
        for i, (p, ui) in enumerate(zip(self._parts, self._split(u, self._inputs), strict=True)):
            try:
                out.append(np.asarray(p.step(ui), dtype=float).ravel())
            except BaseException:
                if i > 0:
                    self._broken = f"part {i} refused its command after parts 0–{i - 1} had stepped"
                raise
        return np.concatenate(out)

    @property
    def true_state(self) -> np.ndarray:
        """The parts' ``true_state`` concatenated (AttributeError when a part has none)."""
        missing = [i for i, p in enumerate(self._parts) if not hasattr(p, "true_state")]
        if missing:
            raise AttributeError(f"StackedPlant: part {missing[0]} has no true_state")
        return np.concatenate([np.asarray(p.true_state, dtype=float).ravel() for p in self._parts])
