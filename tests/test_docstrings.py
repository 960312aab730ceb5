"""A meta-test of the public API's docstrings (as python-control does): every public function and class — the
names in the packages' ``__all__`` — has a NumPy-style docstring with a Parameters section naming exactly the
parameters of its signature (for a class: of its constructor) and, for a function that returns something, a
Returns section."""

from __future__ import annotations

import importlib
import inspect
import typing

import pytest
from numpydoc.docscrape import FunctionDoc

PACKAGES = ["rampc", "rampc.adaptive", "rampc.linear", "rampc.sets", "rampc.mpc", "rampc.bounds", "rampc.design",
            "rampc.closed_loop", "rampc.plants", "rampc.trajectories", "rampc.campaigns"]


def _public() -> list[tuple[str, object]]:
    seen: dict[int, tuple[str, object]] = {}
    for pkg in PACKAGES:
        mod = importlib.import_module(pkg)
        for name in getattr(mod, "__all__", []):
            obj = getattr(mod, name)
            if (inspect.isclass(obj) or inspect.isfunction(obj)) and id(obj) not in seen:
                seen[id(obj)] = (f"{pkg}.{name}", obj)
    return sorted(seen.values(), key=lambda t: t[0])


PUBLIC = _public()


def _signature_params(obj: object) -> list[str]:
    target = obj
    if inspect.isclass(obj):
        if issubclass(obj, BaseException) or issubclass(obj, typing.Protocol) or _is_enum(obj):  # type: ignore[arg-type]
            return []
        # a named tuple's fields are the arguments of its __new__ (the class's own signature)
        target = obj if issubclass(obj, tuple) and hasattr(obj, "_fields") else obj.__init__  # type: ignore[misc]
    try:
        sig = inspect.signature(target)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return []
    return [p.name for p in sig.parameters.values()
            if p.name not in ("self", "cls") and not p.name.startswith("_")
            and p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD)]


def _is_enum(obj: type) -> bool:
    import enum

    return issubclass(obj, enum.Enum)


def _documented(doc: FunctionDoc, section: str) -> list[str]:
    names: list[str] = []
    for p in doc[section]:
        for n in p.name.replace("*", "").split(","):
            if n.strip():
                names.append(n.strip())
    return names


@pytest.mark.parametrize(("name", "obj"), PUBLIC, ids=[n for n, _ in PUBLIC])
def test_public_docstring(name: str, obj: object) -> None:
    text = inspect.getdoc(obj) or ""
    assert text.strip(), f"{name} has no docstring"
    doc = FunctionDoc(obj, doc=text) if not inspect.isclass(obj) else FunctionDoc(obj, doc=text, role="class")
    params = _signature_params(obj)
    documented = _documented(doc, "Parameters") + _documented(doc, "Other Parameters")
    if params:
        assert documented, f"{name}: no Parameters section (signature: {params})"
    target = obj.__init__ if inspect.isclass(obj) else obj  # type: ignore[misc]
    try:
        var = [p.name for p in inspect.signature(target).parameters.values()  # type: ignore[arg-type]
               if p.kind in (p.VAR_POSITIONAL, p.VAR_KEYWORD)]
    except (TypeError, ValueError):
        var = []
    missing = [p for p in params if p not in documented]
    extra = [p for p in documented if p not in params and p not in var]
    assert not missing, f"{name}: parameters not documented: {missing}"
    assert not extra, f"{name}: documented parameters not in the signature: {extra}"
    if inspect.isfunction(obj):
        ret = inspect.signature(obj).return_annotation
        returns_something = ret not in (None, "None", inspect.Signature.empty)
        if returns_something:
            assert doc["Returns"] or doc["Yields"], f"{name}: no Returns section"


def test_the_public_api_is_not_empty() -> None:
    assert len(PUBLIC) > 80
