"""Arguments checked against their type hints: one rule for every public function and dataclass of the design
side (plants, sets, linear tools, the ℓ1 design, the bounds).

:func:`checked` wraps a function (or an ``__init__``) so that each argument is converted by its annotation
before the body runs, and :func:`check_fields` does the same for a dataclass's fields in ``__post_init__``. What
an annotation asks for:

- ``float``: a real number (int, float, numpy scalar, 0-d array; not bool, complex or text), not NaN, finite
  unless the parameter is listed in ``allow_inf``; stored as a Python float.
- ``int``, ``bool``, ``str``, a ``Literal``: as in a config file (:func:`rampc.config.from_dict`).
- ``Array`` (``NDArray[float64]``) or ``ArrayLike``: :func:`~rampc._inputs.real_array` (no complex, boolean,
  text or masked values), NaN refused, finite unless in ``allow_inf``; passed on as a float64 array.
- ``tuple[...]``, ``list[...]``, ``Sequence[...]``: a list or tuple (or a 1-D array), each entry by its hint.
- a class: an instance of it (a dataclass is not built from a dict here: that is the config files' job).
- ``X | None``: None, or X; a union: the first alternative that accepts the value.
- anything else (``Any``, callables, mappings): passed on unchecked.

A refused value is a :class:`~rampc.ConfigurationError` naming the function, the parameter and the value,
raised before the body runs. Shapes are declared with :func:`checked`'s ``shapes`` (sizes named by letters that
must agree across the call); ranges stay the functions' own checks. Not for the per-step path: the checks cost
about a microsecond per argument.
"""

from __future__ import annotations

import collections.abc
import dataclasses
import functools
import inspect
import math
import types
import typing
from collections.abc import Callable
from typing import Any, TypeVar

import numpy as np
import numpy.typing as npt

from rampc._inputs import real_array, real_number
from rampc.config import _convert, _hints, either_refused
from rampc.errors import ConfigurationError

F = TypeVar("F", bound=Callable[..., Any])

_ARRAY_LIKE = frozenset(typing.get_args(npt.ArrayLike))
_SEQUENCES = (tuple, list, collections.abc.Sequence)


def _is_array_hint(hint: Any) -> bool:
    return hint == npt.ArrayLike or typing.get_origin(hint) is np.ndarray


def _finite_float(value: Any, where: str, inf_ok: bool) -> float:
    v = real_number(value, where)
    if v != v:
        raise ConfigurationError(f"{where} must be a number, not NaN")
    if not inf_ok and math.isinf(v):
        raise ConfigurationError(f"{where} must be a finite number; got {v}")
    return v


def _finite_array(value: Any, where: str, inf_ok: bool) -> np.ndarray:
    a = real_array(value, where)
    if a.size and not np.isfinite(a).all():
        if np.isnan(a).any():
            raise ConfigurationError(f"{where} must not contain NaN; got {np.array2string(a, threshold=8)}")
        if not inf_ok:
            raise ConfigurationError(f"{where} must be finite; got {np.array2string(a, threshold=8)}")
    return a


Converter = Callable[[Any, str, bool], Any]
_CONVERTERS: dict[Any, Converter] = {}


def convert(value: Any, hint: Any, where: str, inf_ok: bool = False) -> Any:
    """``value`` checked against ``hint`` (the module docstring's rules) and normalised."""
    return converter(hint)(value, where, inf_ok)


def converter(hint: Any) -> Converter:
    """The check of ``hint`` as a function ``(value, where, inf_ok) → value``, built once per hint."""
    try:
        return _CONVERTERS[hint]
    except KeyError:
        pass
    except TypeError:  # an unhashable hint: built each time
        return _build(hint)
    c = _CONVERTERS[hint] = _build(hint)
    return c


def _passed(value: Any, where: str, inf_ok: bool) -> Any:
    return value


def _build(hint: Any) -> Converter:
    if hint is Any or hint is object:
        return _passed
    if _is_array_hint(hint):
        return _finite_array
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        return _union(args)
    if hint is float:
        return _finite_float
    if hint in (int, bool, str) or origin is typing.Literal:
        return lambda value, where, inf_ok: _convert(value, hint, where)
    if origin in _SEQUENCES:
        return _sequence(origin, args)
    if isinstance(hint, type) and origin is None:
        return _instance(hint)
    return _passed


def _union(args: tuple[Any, ...]) -> Converter:
    none_ok = type(None) in args
    rest = [a for a in args if a is not type(None)]
    if _ARRAY_LIKE <= set(rest):  # ArrayLike | X: the union is flattened into ArrayLike's members
        rest = [npt.ArrayLike] + [a for a in rest if a not in _ARRAY_LIKE]
    alternatives = [converter(a) for a in rest]

    def check(value: Any, where: str, inf_ok: bool) -> Any:
        if value is None and none_ok:
            return None
        errors = []
        for c in alternatives:
            try:
                return c(value, where, inf_ok)
            except ConfigurationError as exc:
                errors.append(str(exc))
        raise either_refused(errors, where)

    return check


def _sequence(origin: Any, args: tuple[Any, ...]) -> Converter:
    fixed = origin is tuple and bool(args) and not (len(args) == 2 and args[1] is Ellipsis)
    items = [converter(a) for a in args] if fixed else [converter(args[0] if args else Any)]

    def check(value: Any, where: str, inf_ok: bool) -> Any:
        if isinstance(value, np.ndarray) and value.ndim == 1:
            value = list(value)
        if not isinstance(value, list | tuple):
            raise ConfigurationError(f"{where} must be a list or tuple; got {type(value).__name__} {value!r:.60}")
        if fixed:
            if len(value) != len(items):
                raise ConfigurationError(f"{where} must have {len(items)} entries; got {len(value)}: {value!r:.60}")
            out = [c(v, f"{where}[{i}]", inf_ok) for i, (v, c) in enumerate(zip(value, items, strict=True))]
        else:
            out = [items[0](v, f"{where}[{i}]", inf_ok) for i, v in enumerate(value)]
        return tuple(out) if origin is tuple or isinstance(value, tuple) else out

    return check


def _instance(cls: type) -> Converter:
    def check(value: Any, where: str, inf_ok: bool) -> Any:
        if not isinstance(value, cls):
            raise ConfigurationError(f"{where} must be a {cls.__module__}.{cls.__qualname__}; got "
                                     f"{type(value).__name__} {value!r:.60}")
        return value

    return check


def _plan(func: Callable[..., Any], allow_inf: tuple[str, ...], skip: tuple[str, ...]
          ) -> list[tuple[str, Converter, str, bool]]:
    hints = typing.get_type_hints(func)
    owner = func.__qualname__.removesuffix(".__init__")
    out = []
    for name, p in inspect.signature(func).parameters.items():
        if name in ("self", "cls") or name in skip or name not in hints:
            continue
        if p.kind in (p.VAR_POSITIONAL, p.VAR_KEYWORD):
            continue
        out.append((name, converter(hints[name]), f"{owner}: {name}", name in allow_inf))
    unknown = set(allow_inf) - {n for n, *_ in out}
    if unknown:
        raise TypeError(f"checked({func.__qualname__}): allow_inf names no checked parameter: {sorted(unknown)}")
    return out


def _check_shape(a: Any, spec: tuple[str | int, ...], dims: dict[str, int], where: str) -> None:
    """``a``'s shape against ``spec`` (sizes: an int, a letter bound at its first use and equal wherever it recurs
    in the same call, ``"..."`` as the last entry for any trailing dimensions)."""
    if not isinstance(a, np.ndarray):
        return  # None, or a value another alternative of the hint accepted
    fixed = spec[:-1] if spec and spec[-1] == "..." else spec
    ok = a.ndim == len(fixed) if len(fixed) == len(spec) else a.ndim >= len(fixed)
    for d, size in zip(fixed, a.shape, strict=False):
        if not ok:
            break
        want = d if isinstance(d, int) else dims.setdefault(d, size)
        ok = size == want
    if not ok:
        shown = ", ".join(str(d if isinstance(d, int) or d == "..." else (f"{d}={dims[d]}" if d in dims else d))
                          for d in spec)
        raise ConfigurationError(f"{where} must have shape ({shown}); got {a.shape}")


def checked(*, allow_inf: tuple[str, ...] = (), skip: tuple[str, ...] = (),
            shapes: dict[str, str] | None = None) -> Callable[[F], F]:
    """Check a function's arguments against its type hints before it runs (the module docstring's rules).
    ``allow_inf``: parameters that may hold ±inf (bounds); ``skip``: parameters left unchecked; ``shapes``: the
    arrays' shapes, as space-separated sizes (``{"A": "n n", "B": "n m", "b": "n ..."}``: a letter is the same
    size wherever it recurs in one call, ``...`` any further dimensions)."""
    spec = {k: tuple(int(t) if t.isdigit() else t for t in v.split()) for k, v in (shapes or {}).items()}

    def decorate(func: F) -> F:
        params = inspect.signature(func).parameters
        unknown = set(spec) - set(params)
        if unknown:
            raise TypeError(f"checked({func.__qualname__}): shapes names no parameter: {sorted(unknown)}")
        kinds = (inspect.Parameter.POSITIONAL_ONLY, inspect.Parameter.POSITIONAL_OR_KEYWORD)
        position = {name: i for i, (name, p) in enumerate(params.items()) if p.kind in kinds}
        plan: list[tuple[str, Converter, str, bool, int, tuple[str | int, ...] | None]] | None = None

        @functools.wraps(func)
        def wrapper(*args: Any, **kwargs: Any) -> Any:
            nonlocal plan
            if plan is None:  # the hints resolved at the first call (forward references)
                plan = [(name, c, where, inf_ok, position.get(name, -1), spec.get(name))
                        for name, c, where, inf_ok in _plan(func, allow_inf, skip)]
            given = list(args)
            dims: dict[str, int] = {}
            for name, check, where, inf_ok, i, shape in plan:  # (a wrong call is Python's TypeError, as without)
                if name in kwargs:
                    v = kwargs[name] = check(kwargs[name], where, inf_ok)
                elif 0 <= i < len(given):
                    v = given[i] = check(given[i], where, inf_ok)
                else:
                    continue  # the default
                if shape is not None:
                    _check_shape(v, shape, dims, where)
            return func(*given, **kwargs)

        return typing.cast(F, wrapper)

    return decorate


def check_fields(obj: Any, allow_inf: tuple[str, ...] = ()) -> None:
    """:func:`checked` for the fields of dataclass instance ``obj`` (call first in ``__post_init__``): each field
    converted by its hint and stored back (frozen dataclasses too)."""
    cls = type(obj)
    key = (cls, allow_inf)
    plan = _FIELD_PLANS.get(key)
    if plan is None:
        hints = _hints(cls)
        fields = [f for f in dataclasses.fields(obj) if f.init and f.name in hints]
        plan = _FIELD_PLANS[key] = [(f.name, converter(hints[f.name]), f"{cls.__qualname__}: {f.name}",
                                     f.name in allow_inf) for f in fields]
    for name, check, where, inf_ok in plan:
        v = getattr(obj, name)
        new = check(v, where, inf_ok)
        if new is not v:
            object.__setattr__(obj, name, new)


_FIELD_PLANS: dict[tuple[type, tuple[str, ...]], list[tuple[str, Converter, str, bool]]] = {}
