"""Build-time pages and checks of the rampc documentation (a local Sphinx extension).

Generated when the build starts, from the code itself (never written by hand):

* ``reference/api/*.rst`` — one page per public package, listing its ``__all__``;
* ``reference/cli.md`` — every command and option of the argparse parsers;
* ``reference/config.md`` — every configuration key of :class:`rampc.experiments.config.ScenarioConfig` with its
  type, unit, default and the valid range found by probing the config's own validation;
* ``reference/summary_schema.md`` — the documented schema of ``summary.json``.

Checked (a warning, hence an error under ``-W``): a public name without a docstring; in ``theory.md`` every
``rampc.…`` (or documented short) name is turned into a cross-reference to its API entry, a name that is not in
the reference and an equation row without any such link are warnings.
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib
import inspect
import math
import re
import types
import typing
from pathlib import Path
from typing import Any

from sphinx.application import Sphinx
from sphinx.util import logging

LOG = logging.getLogger(__name__)

PACKAGES = [
    ("rampc", "Top level: errors and the main classes"),
    ("rampc.adaptive", "The ℓ1 adaptive controller (3)–(7)"),
    ("rampc.linear", "LTI tools, the certified ℓ1 norm, filters C(z)"),
    ("rampc.sets", "Polytopes, zonotopes, the mRPI set Z, the invariant set for tracking"),
    ("rampc.mpc", "Tube and nominal MPC on the verified QP core"),
    ("rampc.bounds", "The bounds (12), (13), (16) and the characterisation of Γ"),
    ("rampc.design", "Controller designs and the one builder"),
    ("rampc.closed_loop", "Composed controllers, obstacles, the Γ monitor, simulation"),
    ("rampc.plants", "Plants: the paper's plant (1), the quadrotor, actuators, rotorpy"),
    ("rampc.trajectories", "Trajectories and references"),
    ("rampc.campaigns", "Monte-Carlo sweeps on Dask"),
]


# ---------------------------------------------------------------------------------------------- API pages
def _canonical_order() -> list[str]:
    """Subpackages first: a name re-exported by ``rampc`` is documented where it lives."""
    return [p for p, _ in PACKAGES if p != "rampc"] + ["rampc"]


def documented_names() -> dict[int, str]:
    """``id(object) → canonical documented name`` for every public name (and public method of a class)."""
    out: dict[int, str] = {}
    for pkg in _canonical_order():
        mod = importlib.import_module(pkg)
        for name in getattr(mod, "__all__", []):
            obj = getattr(mod, name)
            if not (inspect.isclass(obj) or inspect.isfunction(obj)):
                continue
            out.setdefault(id(obj), f"{pkg}.{name}")
            if inspect.isclass(obj):
                for mname, m in vars(obj).items():
                    if not mname.startswith("_") and (inspect.isfunction(m) or isinstance(m, property | classmethod
                                                                                         | staticmethod)):
                        f = m.__func__ if isinstance(m, classmethod | staticmethod) else m
                        out.setdefault(id(f), f"{out[id(obj)]}.{mname}")
    return out


def _write_api(root: Path) -> None:
    api = root / "reference" / "api"
    api.mkdir(parents=True, exist_ok=True)
    idx = ["# API reference", "", "Every public name of the packages below (their `__all__`).", "",
           "```{toctree}", ":maxdepth: 1", ""]
    known = documented_names()
    for pkg, title in PACKAGES:
        mod = importlib.import_module(pkg)
        names = [n for n in getattr(mod, "__all__", []) if not n.startswith("__")]
        for n in names:
            obj = getattr(mod, n)
            if (inspect.isclass(obj) or inspect.isfunction(obj)) and not (inspect.getdoc(obj) or "").strip():
                LOG.warning(f"rampc docs: the public name {pkg}.{n} has no docstring")
        own = [n for n in names if known.get(id(getattr(mod, n))) == f"{pkg}.{n}"]
        elsewhere = [(n, known[id(getattr(mod, n))]) for n in names if id(getattr(mod, n)) in known and n not in own]
        lines = [f"{pkg}", "=" * len(pkg), "", title + ".", "", f".. automodule:: {pkg}", "   :no-members:", "",
                 f".. currentmodule:: {pkg}", ""]
        if own:
            lines += [".. autosummary::", "   :toctree: generated", "   :nosignatures:", "", *[f"   {n}" for n in own],
                      ""]
        if elsewhere:
            lines += ["Also exported here:", ""]
            lines += [f"* ``{pkg}.{n}``: :py:obj:`{target}`" for n, target in elsewhere]
            lines += [""]
        _write(api / f"{pkg}.rst", "\n".join(lines) + "\n")
        idx.append(pkg)
    idx += ["```", ""]
    _write(api / "index.md", "\n".join(idx))


def _write(path: Path, text: str) -> None:
    """Write only when the content changes (keeps Sphinx's incremental build quiet)."""
    if not path.exists() or path.read_text() != text:
        path.write_text(text)


# ---------------------------------------------------------------------------------------------- CLI
def _cli_page() -> str:
    from rampc.cli.main import build_parser

    parser = build_parser()
    out = ["# Command-line reference", "",
           "Generated from the argparse parsers of `rampc` (`rampc.cli.main.build_parser`). Exit codes: 0 success, "
           "1 a check found a violation, 2 bad input or configuration.", "", "```text", parser.format_usage().strip(),
           "```", ""]
    out += _options_table(parser)
    subs = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    for sp in subs:
        helps = {c.dest: c.help for c in sp._choices_actions}
        for name, p in sp.choices.items():
            out += [f"## `rampc {name}`", "", (helps.get(name) or "").strip() + ".", "", "```text",
                    p.format_usage().strip(), "```", ""]
            out += _options_table(p)
    return "\n".join(out) + "\n"


def _options_table(p: argparse.ArgumentParser) -> list[str]:
    rows = ["| option | default | choices | what |", "|---|---|---|---|"]
    n = 0
    for a in p._actions:
        if isinstance(a, argparse._HelpAction | argparse._SubParsersAction):
            continue
        flag = ", ".join(a.option_strings) if a.option_strings else a.dest
        default = "" if a.default in (None, False, argparse.SUPPRESS) else f"`{a.default}`"
        choices = ", ".join(f"`{c}`" for c in a.choices) if a.choices else ""
        what = (a.help or "").replace("|", "\\|").replace("%%", "%")
        rows.append(f"| `{flag}` | {default} | {choices} | {what} |")
        n += 1
    return [*rows, ""] if n else []


# ---------------------------------------------------------------------------------------------- config
UNITS = [("_N_s2_m2", "N·s²/m²"), ("_N_s_m", "N·s/m"), ("_kg_m2", "kg·m²"), ("_rad_s", "rad/s"), ("_m_s2", "m/s²"),
         ("_m_s", "m/s"), ("_1_s", "1/s"), ("_hz", "Hz"), ("_deg", "deg"), ("_kg", "kg"), ("_s", "s"),
         ("_m", "m"), ("_N", "N")]


def _unit(name: str) -> str:
    for suffix, unit in UNITS:
        if name.endswith(suffix):
            return unit
    return ""


def _accepts(path: list[str], value: Any) -> bool:
    from rampc.config import from_dict
    from rampc.errors import ConfigurationError
    from rampc.experiments.config import ScenarioConfig

    d: dict[str, Any] = {}
    cur = d
    for p in path[:-1]:
        cur = cur.setdefault(p, {})
    cur[path[-1]] = value
    try:
        from_dict(ScenarioConfig, d)
    except (ConfigurationError, TypeError, ValueError):
        return False
    return True


def _boundary(path: list[str], good: float, bad: float, integer: bool) -> float:
    for _ in range(60 if not integer else 64):
        mid = (good + bad) / 2
        if integer:
            mid = math.floor(mid) if good < bad else math.ceil(mid)
            if mid in (good, bad):
                break
        if _accepts(path, int(mid) if integer else mid):
            good = mid
        else:
            bad = mid
        if not integer and abs(good - bad) <= 1e-9 * max(1.0, abs(good)):
            break
    return good


def _nice(v: float) -> str:
    r = round(v, 6)
    return f"{int(r)}" if r == int(r) else f"{r:g}"


def valid_range(path: list[str], default: Any) -> str:
    """The accepted interval of a numeric key, found by probing the config's validation (bisection on the
    boundaries; closed or open by testing the boundary)."""
    integer = isinstance(default, int) and not isinstance(default, bool)
    probes = [-1e9, -1e3, -1.0, 0.0, 1e-6, 0.5, 1.0, 2.0, 10.0, 1e3, 1e9]
    if integer:
        probes = [-10**9, -1000, -1, 0, 1, 2, 10, 1000, 10**9, 10**12]
    base = default
    if not _accepts(path, base):
        return "see the validation message"
    acc = {p: _accepts(path, int(p) if integer else p) for p in probes}
    lower_bad = [p for p in probes if p < base and not acc[p]]
    upper_bad = [p for p in probes if p > base and not acc[p]]
    lo = _boundary(path, base, max(lower_bad), integer) if lower_bad else None
    hi = _boundary(path, base, min(upper_bad), integer) if upper_bad else None
    if lo is None and hi is None:
        return "any number" if not integer else "any integer"
    parts = []
    if lo is not None:
        lo_r = round(lo, 6)
        closed = _accepts(path, int(lo_r) if integer else lo_r)
        parts.append(("≥ " if closed else "> ") + _nice(lo_r))
    if hi is not None:
        hi_r = round(hi, 6)
        closed = _accepts(path, int(hi_r) if integer else hi_r)
        parts.append(("≤ " if closed else "< ") + _nice(hi_r))
    return ", ".join(parts)


def _type_name(tp: Any) -> str:
    origin = typing.get_origin(tp)
    if origin is typing.Literal:
        return " \\| ".join(f'`"{a}"`' if isinstance(a, str) else f"`{a}`" for a in typing.get_args(tp))
    if origin is tuple:
        args = typing.get_args(tp)
        inner = _type_name(args[0]) if args else "value"
        return f"array of {inner}" + ("" if args and args[-1] is Ellipsis else f" ({len(args)})")
    if origin in (typing.Union, types.UnionType):
        return " or ".join(_type_name(a) for a in typing.get_args(tp) if a is not type(None))
    if tp in (float, int, bool, str):
        return {float: "number", int: "integer", bool: "true \\| false", str: "string"}[tp]
    return getattr(tp, "__name__", str(tp))


def _config_rows(cls: Any, path: list[str], out: list[str], sections: list[tuple[str, Any]]) -> None:
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        if not f.init:
            continue
        default = (f.default_factory() if f.default_factory is not dataclasses.MISSING  # type: ignore[misc]
                   else f.default)
        if dataclasses.is_dataclass(default):
            sections.append((".".join([*path, f.name]), default))
            continue
        tp = hints[f.name]
        key = ".".join([*path, f.name])
        if isinstance(default, bool):
            rng = "true or false"
        elif isinstance(default, int | float):
            rng = valid_range([*path, f.name], default)
        elif typing.get_origin(tp) in (typing.Union, types.UnionType) and float in typing.get_args(tp):
            rng = "a number: " + valid_range([*path, f.name], 0.0)  # (the numeric alternative's range)
        elif typing.get_origin(tp) is typing.Literal:
            rng = "one of the choices"
        elif isinstance(default, tuple):
            rng = "checked per entry (see the validation message)"
        else:
            rng = ""
        d = f"`{list(default)}`" if isinstance(default, tuple) else f"`{default}`"
        out.append(f"| `{key}` | {_type_name(tp)} | {_unit(f.name)} | {d} | {rng} |")


def _config_page() -> str:
    from rampc.experiments.config import ScenarioConfig

    out = ["# Configuration reference", "",
           "Every key of the TOML configuration (`--config FILE.toml`), generated from the config dataclasses "
           "(`rampc.experiments.config.ScenarioConfig`). Units come from the key's suffix; the valid range was "
           "found by probing the configuration's own validation when these pages were built (keys that are "
           "checked together, such as a minimum below its maximum, say so in their error message).", ""]
    sections: list[tuple[str, Any]] = []
    head = ["| key | type | unit | default | valid |", "|---|---|---|---|---|"]
    top: list[str] = []
    _config_rows(ScenarioConfig, [], top, sections)
    out += ["## Top level", "", *head, *top, ""]
    while sections:
        name, obj = sections.pop(0)
        rows: list[str] = []
        sub: list[tuple[str, Any]] = []
        _config_rows(type(obj), name.split("."), rows, sub)
        sections[0:0] = sub
        doc = (inspect.getdoc(type(obj)) or "").split("\n\n")[0].replace("\n", " ")
        out += [f"## `[{name}]`", "", doc, "", *head, *rows, ""]
    return "\n".join(out) + "\n"


# ---------------------------------------------------------------------------------------------- summary.json
def _schema_rows(node: dict[str, Any], path: str, out: list[str], required: bool) -> None:
    t = node.get("type", "")
    t = " \\| ".join(t) if isinstance(t, list) else t
    if "enum" in node:
        t += " (" + ", ".join(f"`{e}`" for e in node["enum"]) + ")"
    if path:
        out.append(f"| `{path}` | {t} | {'yes' if required else ''} |")
    req = set(node.get("required", []))
    for k, sub in node.get("properties", {}).items():
        _schema_rows(sub, f"{path}.{k}" if path else k, out, k in req)
    if isinstance(node.get("additionalProperties"), dict):
        _schema_rows(node["additionalProperties"], f"{path}.<name>", out, False)
    if isinstance(node.get("items"), dict) and node["items"].get("properties"):
        _schema_rows(node["items"], f"{path}[]", out, False)


def _schema_page() -> str:
    from rampc.experiments.schema import SUMMARY_SCHEMA

    out = ["# `summary.json` schema", "",
           "What `rampc reproduce` writes, generated from `rampc.experiments.schema.SUMMARY_SCHEMA` (the schema the "
           "tests validate every summary against). Keys are stable; new keys may be added.", "",
           "| key | type | required |", "|---|---|---|"]
    _schema_rows(SUMMARY_SCHEMA, "", out, True)
    return "\n".join(out) + "\n"


# ---------------------------------------------------------------------------------------------- theory.md
CODE = re.compile(r"(?<!`)`([^`\n]+)`(?!`)")
NAME = re.compile(r"^[A-Za-z_][\w.]*$")


def _resolve(text: str, known: dict[int, str], short: dict[str, str]) -> str | None:
    """The documented name ``text`` refers to (a dotted ``rampc.…`` path, or a documented short name such as
    ``L1AdaptiveController.step``), or None."""
    t = text.strip().removesuffix("()")
    t = t.split("(")[0]
    if not NAME.match(t):
        return None
    if t in short:
        return short[t]
    if not t.startswith("rampc."):
        return None
    parts = t.split(".")
    obj: Any = importlib.import_module("rampc")
    for i, p in enumerate(parts[1:], start=1):
        if inspect.isclass(obj):
            try:
                obj = inspect.getattr_static(obj, p)
            except AttributeError:
                return None
            continue
        if hasattr(obj, p):
            obj = getattr(obj, p)
            continue
        try:
            obj = importlib.import_module(".".join(parts[: i + 1]))
        except ImportError:
            return None
    if isinstance(obj, classmethod | staticmethod):
        obj = obj.__func__
    if isinstance(obj, property):
        obj = obj.fget
    if inspect.ismodule(obj):
        return t if t in {p for p, _ in PACKAGES} else None
    return known.get(id(obj))


def _theory(app: Sphinx, docname: str, source: list[str]) -> None:
    if docname != "theory":
        return
    known = documented_names()
    short: dict[str, str] = {}
    for full in known.values():
        tail = full.split(".")
        for k in range(1, 3):
            short.setdefault(".".join(tail[-k:]), full)
    text = source[0]
    lines = text.split("\n")
    out = []
    in_table = False
    for line in lines:
        is_row = line.startswith("| ") and not line.startswith("| eq.") and not line.startswith("|---")
        linked = [0]
        unknown: list[str] = []

        def repl(m: re.Match[str], linked: list[int] = linked, unknown: list[str] = unknown) -> str:
            raw = m.group(1)
            target = _resolve(raw, known, short)
            if target is None:
                if raw.startswith("rampc.") and NAME.match(raw.split("(")[0].removesuffix("()")):
                    unknown.append(raw)
                return m.group(0)
            linked[0] += 1
            return f"{{py:obj}}`{raw} <{target}>`"

        new = CODE.sub(repl, line)
        for u in unknown:
            LOG.warning(f"rampc docs: theory.md names `{u}`, which is not in the API reference", location="theory")
        if line.startswith("| eq."):
            in_table = True
        elif in_table and not line.startswith("|"):
            in_table = False
        if in_table and is_row and linked[0] == 0:
            LOG.warning(f"rampc docs: theory.md row without a link to the API: {line[:80]}", location="theory")
        out.append(new)
    source[0] = "\n".join(out)


def _generate(app: Sphinx, config: Any = None) -> None:
    root = Path(app.srcdir)
    (root / "reference").mkdir(exist_ok=True)
    _write_api(root)
    _write(root / "reference" / "cli.md", _cli_page())
    _write(root / "reference" / "config.md", _config_page())
    _write(root / "reference" / "summary_schema.md", _schema_page())


def setup(app: Sphinx) -> dict[str, Any]:
    app.connect("config-inited", _generate)  # before the sources are found and autosummary reads the API pages
    app.connect("source-read", _theory)
    return {"version": "1", "parallel_read_safe": True, "parallel_write_safe": True}
