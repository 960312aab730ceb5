"""A host's reference, in whatever form it has, turned into the controller's horizon windows.

:class:`Reference` accepts

* a callable ``t ↦ p``, ``t ↦ (p, v)`` or ``t ↦ (p, v, a)`` (one time in seconds → arrays of one entry per
  axis; velocity by a central difference of ``p`` when not given);
* arrays sampled at the control rate from ``t0``: positions ``(T, n)``, a tuple ``(p, v[, a])`` or a mapping
  ``{"p": …, "v": …, "a": …}`` (velocity by ``numpy.gradient`` when not given); a time takes the nearest
  sample, the later one midway between two;
* a :class:`~rampc.trajectories.library.Trajectory`.

A finite reference (arrays, a trajectory, a callable with ``end_s``) holds its end position with zero
velocity and acceleration afterwards. A window has ``N + 1`` rows at ``t + i dt``; each row stacks, per axis,
``[p, v, a][:n_a]`` for an axis with ``n_a`` states (position and its derivatives: the states of every
axis model of the library).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from rampc._inputs import real_array, real_number
from rampc.errors import ConfigurationError, NonFiniteInputError
from rampc.linear.lti import Array
from rampc.trajectories.library import Trajectory

_FD_STEP_S = 1e-4


def _as_block(name: str, value: Any, n: int | None, where: str) -> Array:
    a = real_array(value, f"reference: {name} {where}")
    if a.ndim == 0:
        a = a.reshape(1)
    if n is not None and a.shape[-1] != n:
        raise ConfigurationError(f"reference: {name} {where} has {a.shape[-1]} entries per sample; the controller "
                                 f"has {n} axes")
    if not np.all(np.isfinite(a)):
        bad = np.flatnonzero(~np.isfinite(a.ravel()))[:5].tolist()
        raise NonFiniteInputError(f"reference: {name} {where} is not finite at flat index {bad}; a reference must "
                                  "be finite everywhere it is sampled (check the trajectory generator)")
    return a



def _grid_times(t: float, dt: float, first: int, count: int) -> Array:
    """The times of a window's rows ``first … first + count − 1`` at ``t``: ``(k + i) dt`` when ``t`` is ``k dt`` to
    1e-9 dt (:meth:`Reference.window`), else ``t + i dt``."""
    i = np.arange(first, first + count, dtype=np.float64)  # (exact: integers below 2**53)
    q = t / dt
    if abs(q) < 2.0**52:  # (k exact in a float; NaN and ±inf are not, and sample() refuses them)
        k = round(q)
        if abs(t - k * dt) <= 1e-9 * dt:
            return (k + i) * dt
    return t + i * dt

class Reference:
    """Position, velocity and acceleration of a reference at any time; see the module docstring.

    Parameters
    ----------
    source
        callable, arrays, mapping or :class:`Trajectory`.
    dt
        the sample time of array sources (required for them).
    n_axes
        expected number of axes (checked; inferred from the source when None).
    t0
        time of the first array sample [s].
    end_s
        for a callable, the time after which the end is held (None: the callable is sampled everywhere).
    """

    def __init__(self, source: Any, dt: float | None = None, n_axes: int | None = None, *, t0: float = 0.0,
                 end_s: float | None = None) -> None:
        self.source = source
        self.n = n_axes
        self.t0 = float(t0)
        self.end_s: float | None
        self._arrays: tuple[Array, Array, Array] | None = None
        self._fn: Callable[[float], Any] | None = None
        self.has_velocity = True
        self.has_acceleration = True
        self._last_window: tuple[tuple[int, float, tuple[int, ...]], float, Array] | None = None
        # a Trajectory's rows (a pure function of t): (time of row 0, N, dt, orders, rows), see window
        self._table: tuple[float, int, float, tuple[int, ...], Array] | None = None
        if isinstance(source, Trajectory):
            self.kind = "trajectory"
            self.end_s = source.duration_s
            self.n = self.n or 3
            if self.n != 3:
                raise ConfigurationError(f"reference: a Trajectory has 3 axes; the controller has {self.n}")
        elif callable(source):
            self.kind = "callable"
            self._fn = source
            self.end_s = None if end_s is None else float(end_s)
            p, v, a = self._call(self.t0)  # validates the shape once, and learns n
            self.has_velocity, self.has_acceleration = v is not None, a is not None
        else:
            self.kind = "arrays"
            if dt is None or not (np.isfinite(dt) and dt > 0):
                raise ConfigurationError(f"reference: arrays need the sample time dt > 0; got {dt}")
            self._dt = float(dt)
            if isinstance(source, Mapping):
                unknown = set(source) - {"p", "v", "a"}
                if unknown or "p" not in source:
                    raise ConfigurationError(f"reference: a mapping needs key 'p' and may have 'v', 'a'; got "
                                             f"{sorted(source)}")
                parts = [source["p"], source.get("v"), source.get("a")]
            elif isinstance(source, tuple | list) and 1 <= len(source) <= 3 and np.ndim(source[0]) == 2:
                parts = [*source, None, None][:3]
            else:
                parts = [source, None, None]
            p = _as_block("positions", parts[0], self.n, "(arrays)")
            if p.ndim != 2 or p.shape[0] < 1:
                raise ConfigurationError(f"reference: positions must be an array (T, n_axes); got shape {p.shape}")
            self.n = p.shape[1]
            self.has_velocity, self.has_acceleration = parts[1] is not None, parts[2] is not None
            v = (_as_block("velocities", parts[1], self.n, "(arrays)") if parts[1] is not None else
                 (np.gradient(p, self._dt, axis=0) if p.shape[0] > 1 else np.zeros_like(p)))
            a = (_as_block("accelerations", parts[2], self.n, "(arrays)") if parts[2] is not None else
                 (np.gradient(v, self._dt, axis=0) if p.shape[0] > 1 else np.zeros_like(p)))
            for nm, arr in (("velocities", v), ("accelerations", a)):
                if arr.shape != p.shape:
                    raise ConfigurationError(f"reference: {nm} must have the positions' shape {p.shape}; got "
                                             f"{arr.shape}")
            self._arrays = (p, v, a)
            self.end_s = self.t0 + (p.shape[0] - 1) * self._dt
        if self.end_s is not None and not np.isfinite(self.end_s):
            raise ConfigurationError(f"reference: end_s must be finite; got {self.end_s}")

    @classmethod
    def sampled(cls, trajectory: Trajectory, dt: float) -> Reference:
        """``trajectory`` sampled once at ``k dt`` up to its end (one vectorised evaluation): the same windows
        at the control instants as the trajectory itself (up to rounding in its finite differences), at the
        cost of an index per step."""
        T = int(round(trajectory.duration_s / dt))
        p, v, a = trajectory.sample(np.arange(T + 1) * dt)
        return cls((p, v, a), dt)

    @classmethod
    def of(cls, source: Any, dt: float | None = None, n_axes: int | None = None) -> Reference:
        """``source`` itself if it is a :class:`Reference` (checked against ``n_axes``), else a new one."""
        if isinstance(source, Reference):
            if n_axes is not None and source.n != n_axes:
                raise ConfigurationError(f"reference has {source.n} axes; the controller has {n_axes}")
            return source
        return cls(source, dt, n_axes)

    # ------------------------------------------------------------------
    def _call(self, t: float) -> tuple[Array, Array | None, Array | None]:
        assert self._fn is not None
        where = f"at t = {t:.6g} s"
        try:
            out = self._fn(t)
        except ConfigurationError:
            raise
        except Exception as e:  # the host's code: say where it failed
            raise ConfigurationError(f"reference: the callable raised {type(e).__name__}: {e} {where}") from e
        if isinstance(out, tuple | list) and len(out) in (1, 2, 3) and np.ndim(out[0]) >= 1:
            parts = list(out)
        else:
            parts = [out]
        p = _as_block("position", parts[0], self.n, where)
        if p.ndim != 1:
            raise ConfigurationError(f"reference: the callable must return p (n,) or (p, v[, a]) {where}; got an "
                                     f"array of shape {p.shape}")
        self.n = p.shape[0]
        v = _as_block("velocity", parts[1], self.n, where) if len(parts) > 1 else None
        a = _as_block("acceleration", parts[2], self.n, where) if len(parts) > 2 else None
        for nm, arr in (("velocity", v), ("acceleration", a)):
            if arr is not None and arr.shape != p.shape:
                raise ConfigurationError(f"reference: {nm} {where} must have shape {p.shape}; got {arr.shape}")
        return p, v, a

    def sample(self, t: float | Sequence[float] | Array, order: int = 3) -> tuple[Array, Array, Array]:
        """``(p, v, a)`` at the times ``t``, each ``(T, n_axes)``; after ``end_s`` the end is held at rest.

        ``order`` < 3 lets a callable skip the finite differences of what is not needed (returned as 0)."""
        tt = np.atleast_1d(np.asarray(t, dtype=float))
        if not np.all(np.isfinite(tt)):
            raise NonFiniteInputError(f"reference: sample times must be finite; got {tt[~np.isfinite(tt)][:3]}")
        # after the end (a nanosecond of slack: a sample time that is the end up to rounding is the end)
        after = np.zeros(tt.shape, dtype=bool) if self.end_s is None else tt > self.end_s + 1e-9
        tq = tt if self.end_s is None else np.minimum(tt, self.end_s)
        if self.kind == "trajectory":
            p, v, a = self.source.sample(tq)
        elif self.kind == "arrays":
            assert self._arrays is not None
            P, V, A = self._arrays
            # nearest sample (the host samples at the control rate); before t0 the first sample. A time midway
            # between two samples (to 1e-9 of a sample, so that rounding cannot flip it) takes the later one: a
            # host offset by half a period gets consecutive samples (np.rint rounds half to even: windows
            # k, k, k + 2, k + 2, …)
            q = (tq - self.t0) / self._dt
            h = np.rint(2.0 * q)
            q = np.where(np.abs(2.0 * q - h) <= 2e-9, 0.5 * h, q)
            k = np.clip(np.floor(q + 0.5), 0, P.shape[0] - 1).astype(int)
            p, v, a = P[k].copy(), V[k].copy(), A[k].copy()
        else:
            n = self.n or 1
            p, v, a = np.empty((tt.size, n)), np.zeros((tt.size, n)), np.zeros((tt.size, n))
            for i, ti in enumerate(tq):
                pi, vi, ai = self._call(float(ti))
                p[i] = pi
                if order < 2:
                    continue
                if vi is None:
                    pp, pm = self._call(float(ti) + _FD_STEP_S)[0], self._call(float(ti) - _FD_STEP_S)[0]
                    v[i] = (pp - pm) / (2 * _FD_STEP_S)
                    a[i] = (pp - 2 * pi + pm) / _FD_STEP_S**2 if ai is None else ai
                else:
                    v[i] = vi
                    if ai is None and order >= 3:
                        vp = self._call(float(ti) + _FD_STEP_S)[1]
                        vm = self._call(float(ti) - _FD_STEP_S)[1]
                        a[i] = (vp - vm) / (2 * _FD_STEP_S)  # type: ignore[operator]
                    elif ai is not None:
                        a[i] = ai
        if np.any(after):
            v[after] = 0.0
            a[after] = 0.0
        return p, v, a

    def window(self, t: float, N: int, dt: float, orders: Sequence[int]) -> Array:
        """Rows at ``t + i dt`` (i = 0 … N), per axis ``[p, v, a][:n_a]`` with ``n_a = orders[axis]``.

        A :class:`~rampc.trajectories.library.Trajectory` is a pure function of time: its rows are sampled
        :attr:`AHEAD_ROWS` beyond a window at a time (one vectorised call), and a window on that table's time grid
        is a copy of ``N + 1`` of its rows. Other sources: consecutive windows (``t`` one ``dt`` after the previous
        call's, same ``N``, ``dt``, ``orders``) reuse the ``N`` overlapping rows and sample only the new last one; a
        callable is called at each step, never ahead of time (it may be live input).

        On the grid ``t = k dt`` (to 1e-9 dt) a row's time is ``(k + i) dt``: a function of its index alone, not of
        when it was sampled (a table sampled again, a copied controller's first window, a reset mid-run), so
        that those give the same floats; off the grid, ``t + i dt``."""
        if type(t) is not float:
            t = real_number(t, "window time t")
        if type(N) is not int and not (isinstance(N, np.integer) and not isinstance(N, bool)):
            raise ConfigurationError(f"a window's horizon N must be an integer; got {N!r}")
        tab = self._table
        if tab is not None and tab[1] == N and tab[2] == dt and (tab[3] is orders or tab[3] == tuple(orders)):
            d = (t - tab[0]) / dt  # the window's first row in the table (NaN and ±inf: not in it)
            if 0.0 <= d <= tab[4].shape[0] - N - 1:
                j = round(d)
                if abs(t - (tab[0] + j * dt)) <= 1e-9 * dt:
                    return tab[4][j : j + N + 1].copy()
        key = (int(N), float(dt), tuple(orders))
        if not (key[0] >= 0 and math.isfinite(key[1]) and key[1] > 0):
            raise ConfigurationError(f"a window needs N ≥ 0 and a sample time dt > 0; got N = {N}, dt = {dt}")
        if len(orders) != self.n:
            raise ConfigurationError(f"reference has {self.n} axes; the controller has {len(orders)}")
        for j, na in enumerate(orders):
            if not 1 <= na <= 3:
                raise ConfigurationError(f"axis {j} has {na} states; a reference gives position, velocity and "
                                         "acceleration (1 to 3 states per axis)")
        if self.kind == "trajectory":
            rows = self._rows(_grid_times(t, dt, 0, N + 1 + self.AHEAD_ROWS), orders)
            self._table = (float(t), key[0], key[1], key[2], rows)
            return rows[: N + 1].copy()
        last = self._last_window
        if last is not None and last[0] == key and t == last[1]:  # the same window again
            return last[2].copy()
        if last is not None and last[0] == key and abs(t - (last[1] + dt)) <= 1e-9 * dt:
            out = np.empty_like(last[2])
            out[:-1] = last[2][1:]
            out[-1] = self._rows(_grid_times(t, dt, N, 1), orders)[0]
        else:
            out = self._rows(_grid_times(t, dt, 0, N + 1), orders)
        self._last_window = (key, float(t), out)
        return out.copy()

    #: rows a Trajectory's table holds beyond one window (:meth:`window`): a vectorised sample costs ≈ 0.1 ms
    #: warm and up to ≈ 0.5 ms after other work, for a few rows or a thousand; a table of 1024 pays it once per
    #: 1024 steps (20 s at 50 Hz) for 1045 × 6 floats (50 kB)
    AHEAD_ROWS = 1024

    def _rows(self, ts: Array, orders: Sequence[int]) -> Array:
        p, v, a = self.sample(np.asarray(ts, dtype=float), order=max(orders, default=1))
        cols = []
        for j, na in enumerate(orders):
            cols.extend([p[:, j], v[:, j], a[:, j]][:na])
        return np.column_stack(cols)
