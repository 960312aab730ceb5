"""The one conversion of a host's numeric input (a state, a reference window, half-planes) to a float64 array.

numpy converts more than a controller should accept: ``np.array(z, dtype=float)`` drops the imaginary part of a
complex array (with a warning), reads booleans as 0 and 1 and strings of digits as numbers, and turns a masked
array's masked entries into whatever its data holds. A complex, boolean, text or masked state is a bug in the
host, so :func:`real_array` refuses it with a :class:`~rampc.ConfigurationError` naming the input and the type,
before anything is updated. Integers and floats of any width are converted (a ``longdouble`` beyond float64's
range becomes ±inf, refused later as not finite).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from rampc.errors import ConfigurationError

_F8 = np.dtype(np.float64)


def _kind(value: Any) -> str:
    """What ``value`` is, for a message."""
    if isinstance(value, np.ndarray):
        return f"an array of dtype {value.dtype}"
    return f"a {type(value).__name__}"


def read_only(*arrays: np.ndarray) -> None:
    """Mark arrays this library made read-only: a result's data, or a design's fixed at construction.

    A result (:class:`~rampc.mpc.MPCSolution`, :class:`~rampc.closed_loop.Command`, ...) is the record the
    controller itself reads on its next step (its plan, the reference the Γ monitor compares with), and a
    design's matrices are packed for the compiled step at construction: writing into either would change, or
    desynchronise, what the controller does next. Only for arrays the library allocated (never a caller's)."""
    for a in arrays:
        a.setflags(write=False)


def read_only_view(a: np.ndarray) -> np.ndarray:
    """A read-only view of ``a`` (``a`` stays writeable: the library's own buffer behind a result's field)."""
    v = a.view()
    v.setflags(write=False)
    return v


def freeze_fields(obj: Any, *names: str) -> None:
    """A frozen dataclass's array fields as read-only copies (a caller's arrays are copied, never marked)."""
    for name in names:
        v = getattr(obj, name)
        if isinstance(v, np.ndarray):
            c = v.copy()
            c.setflags(write=False)
            object.__setattr__(obj, name, c)


class ReadOnlyRecord:
    """Base of the frozen dataclasses whose arrays are read-only: results (a step's solution, command, Γ check)
    and designs fixed at construction. Built by its constructor, a record holds read-only copies of the arrays
    it was given (:func:`freeze_fields`; a caller's arrays are never marked); the library's fast paths build
    them from arrays of their own, marked in place (:func:`read_only`). A copy (pickle, ``copy.deepcopy``) gets
    writeable arrays from numpy, and holds read-only views of them instead."""

    __slots__ = ()

    def __post_init__(self) -> None:
        freeze_fields(self, *(f.name for f in dataclasses.fields(self)))  # type: ignore[arg-type]

    def __setstate__(self, state: dict[str, Any]) -> None:
        for k, v in state.items():
            if isinstance(v, np.ndarray) and v.flags.writeable:
                state[k] = read_only_view(v)
        self.__dict__.update(state)


def real_array(value: Any, what: str, *, copy: bool = False) -> np.ndarray:
    """``value`` as a C-contiguous, writeable float64 array (itself when it already is one and ``copy`` is
    False).

    Parameters
    ----------
    value : array_like
        Real numbers: a float or integer array, a nested sequence of Python numbers, or a number.
    what : str
        The input's name and place for the message (``"state at step k=3"``).
    copy : bool
        Always return a new array.

    Raises
    ------
    ConfigurationError
        ``value`` is complex, boolean, text, bytes, masked, or not an array of numbers (``None``, a dict, a
        generator, ragged sequences).
    """
    if type(value) is np.ndarray and (value.dtype is _F8 or value.dtype == _F8):
        f = value.flags
        if f.c_contiguous and f.writeable and not copy:
            return value
        return np.array(value, dtype=float, order="C")
    if np.ma.isMaskedArray(value) and np.ma.is_masked(value):
        raise ConfigurationError(f"{what} has masked entries ({int(np.ma.count_masked(value))} of {value.size}); "
                                 "pass the values to use (np.ma.filled) or drop the sample")
    try:
        a = np.asarray(value)
    except (TypeError, ValueError) as e:  # ragged sequences
        raise ConfigurationError(f"{what} must be an array of real numbers; got {_kind(value)} ({e})") from None
    k = a.dtype.kind
    if k in "fiu":
        return np.array(a, dtype=float, order="C")
    if k == "O":
        try:
            out = np.array(a, dtype=float, order="C")
        except (TypeError, ValueError):
            out = None
        # an object array converts when its elements are real numbers (an array of None, dicts or generators
        # does not; a complex element raises TypeError above)
        if out is not None:
            return out
        first = next((e for e in a.ravel() if not isinstance(e, int | float | np.integer | np.floating)), None)
        raise ConfigurationError(f"{what} must be an array of real numbers; got {_kind(value)} holding "
                                 f"{type(first).__name__ if first is not None else 'objects'}") from None
    name = {"c": "complex", "b": "boolean", "U": "text", "S": "bytes", "M": "datetime", "m": "timedelta",
            "V": "structured"}.get(k, str(a.dtype))
    hint = {"c": "pass the real part if that is what you mean (np.real(v)); a complex value has no meaning here",
            "b": "pass 0.0 and 1.0 if that is what you mean (v.astype(float))",
            "U": "parse the text first (np.asarray(v, dtype=float))",
            "S": "parse the bytes first"}.get(k, "convert them to float64 first")
    raise ConfigurationError(f"{what} must be real numbers; got {name} values ({_kind(value)}); {hint}")


def is_real_number(value: Any) -> bool:
    """Whether ``value`` is a real number: an int, a float or a numpy integer or floating scalar (not a bool)."""
    return isinstance(value, int | float | np.integer | np.floating) and not isinstance(value, bool | np.bool_)


def real_number(value: Any, what: str) -> float:
    """``value`` as a Python float: a real number (int, float, a numpy scalar or 0-d array; not bool, complex or
    text). Raises :class:`~rampc.ConfigurationError` naming ``what``."""
    if type(value) is float:
        return value
    if isinstance(value, bool | np.bool_) or isinstance(value, str | bytes) or np.ma.isMaskedArray(value):
        raise ConfigurationError(f"{what} must be a real number; got {value!r}")
    if is_real_number(value) or (isinstance(value, np.ndarray) and value.ndim == 0 and value.dtype.kind in "fiu"):
        return float(value)
    raise ConfigurationError(f"{what} must be a real number; got {_kind(value)} {value!r:.60}")


def integer(value: Any, what: str, *, minimum: int | None = None) -> int:
    """``value`` as a Python int: an int or a numpy integer (not a bool, and not a float, even a whole one), at
    least ``minimum`` when given. Raises :class:`~rampc.ConfigurationError` naming ``what``."""
    if not isinstance(value, int | np.integer) or isinstance(value, bool):
        raise ConfigurationError(f"{what} must be an integer; got {_kind(value)} {value!r:.60}")
    if minimum is not None and value < minimum:
        raise ConfigurationError(f"{what} must be an integer ≥ {minimum}; got {value}")
    return int(value)


def option(value: Any, what: str, options: tuple[str, ...]) -> str:
    """``value`` when it is one of the strings ``options``; else a :class:`~rampc.ConfigurationError` that lists
    them (an array or any other object is refused by its type, before any comparison)."""
    if isinstance(value, str) and value in options:
        return value
    valid = ", ".join(repr(o) for o in options)
    shown = repr(value) if isinstance(value, str) else f"{_kind(value)} {value!r:.60}"
    raise ConfigurationError(f"{what} must be one of {valid}; got {shown}")


def tolerance(value: Any, what: str) -> float:
    """A tolerance: a finite real number ≥ 0 (a Python float passes at the cost of one test)."""
    if type(value) is not float:
        value = real_number(value, what)
    if not 0.0 <= value < float("inf"):
        raise ConfigurationError(f"{what} must be a finite number ≥ 0; got {value}")
    return value


def point(value: Any, n: int, what: str) -> np.ndarray:
    """A point of R^n: a finite real vector of ``n`` entries (:func:`real_array`, then the shape and finiteness)."""
    x = real_array(value, what).reshape(-1)
    if x.size != n:
        raise ConfigurationError(f"{what} must have {n} entries; got {x.size}")
    if not np.isfinite(x).all():
        raise ConfigurationError(f"{what} must be finite; got {x.tolist()}")
    return x
