"""The documented schema of ``summary.json`` (a JSON-Schema subset) and a small validator for it.

Keys are stable; new keys may be added (``additionalProperties`` is allowed everywhere).
"""

from __future__ import annotations

from typing import Any

from rampc.errors import ConfigurationError

NUM = {"type": "number"}
NUM_OR_NULL = {"type": ["number", "null"]}
INT = {"type": "integer"}
CONTROLLER_NAMES = ["rampc", "ampc", "l1_only", "mpc_no_l1"]

TRACKING_METRICS = {
    "type": "object",
    "required": ["mean_position_error_m", "rmse_m", "max_error_m", "constraint_violations", "solve_ms_median",
                 "solve_ms_p99", "fallbacks", "seeds", "std_position_error_m", "per_seed"],
    "properties": {
        # mean_position_error_m: the mean over seeds of e (the single run's e when seeds = 1)
        "mean_position_error_m": NUM, "rmse_m": NUM, "max_error_m": NUM, "constraint_violations": INT,
        "solve_ms_median": NUM_OR_NULL, "solve_ms_p99": NUM_OR_NULL, "fallbacks": INT,
        "seeds": INT, "std_position_error_m": NUM, "per_seed": {"type": "array", "items": NUM},
    },
}
CLAIM = {"type": "object", "required": ["statement", "measured", "verdict", "reason"],
         "properties": {"statement": {"type": "string"}, "measured": {"type": "object"},
                        "verdict": {"type": "string", "enum": ["reproduced", "partly", "not reproduced"]},
                        "reason": {"type": "string"}}}
DEPARTURE = {"type": "object", "required": ["what", "paper", "ours"],
             "properties": {k: {"type": "string"} for k in ("what", "paper", "ours")}}
VARIANT = {"type": "object", "required": ["gamma_method", "gamma", "tracking", "obstacle"],
           "properties": {"gamma_method": {"type": "string"}, "tracking": {"type": "object"},
                          "obstacle": {"type": "object"}}}
AXIS_BOX = {"type": "object", "required": ["position_m", "velocity_m_s"],
            "properties": {"position_m": NUM, "velocity_m_s": NUM}}
PER_AXIS = {"type": "object", "required": ["x", "y", "z"], "properties": {a: AXIS_BOX for a in "xyz"}}
OBSTACLE_METRICS = {
    "type": "object",
    "required": ["seeds", "collision_rate", "min_clearance_m", "mean_position_error_m"],
    "properties": {"seeds": INT, "collision_rate": NUM, "min_clearance_m": NUM, "mean_position_error_m": NUM,
                   "collisions": INT, "fallbacks": INT},
}

SUMMARY_SCHEMA: dict[str, Any] = {
    "type": "object",
    "required": ["version", "seed", "gamma", "z_extent", "tracking", "obstacle", "claims", "departures", "variant",
                 "variants"],
    "properties": {
        "version": {"type": "string"},
        "seed": INT,
        "gamma": PER_AXIS,
        "z_extent": PER_AXIS,
        "tracking": {
            "type": "object",
            "minProperties": 1,
            "additionalProperties": {"type": "object", "required": CONTROLLER_NAMES,
                                     "properties": dict.fromkeys(CONTROLLER_NAMES, TRACKING_METRICS)},
        },
        "obstacle": {"type": "object", "required": CONTROLLER_NAMES,
                     "properties": dict.fromkeys(CONTROLLER_NAMES, OBSTACLE_METRICS)},
        "claims": {"type": "object", "required": ["rampc_better_count", "tracking_claim_reproduced",
                                                  "obstacle_claim_reproduced", "P1", "P2", "P3", "P4", "P5"],
                   "properties": {k: CLAIM for k in ("P1", "P2", "P3", "P4", "P5")}},
        "departures": {"type": "array", "items": DEPARTURE},
        "variant": {"type": "string", "enum": ["ours", "paper"]},
        "variants": {"type": "object", "additionalProperties": VARIANT},
    },
}

_TYPES = {"object": dict, "string": str, "boolean": bool, "array": list, "null": type(None)}


def _is(value: Any, t: str) -> bool:
    if t == "number":
        return isinstance(value, int | float) and not isinstance(value, bool)
    if t == "integer":
        return isinstance(value, int) and not isinstance(value, bool)
    return isinstance(value, _TYPES[t])


def validate(value: Any, schema: dict[str, Any], where: str = "$") -> None:
    """Raise :class:`ConfigurationError` naming the first path that does not match ``schema``."""
    t = schema.get("type")
    if t is not None:
        types = t if isinstance(t, list) else [t]
        if not any(_is(value, tt) for tt in types):
            raise ConfigurationError(f"{where}: expected {t}, got {type(value).__name__} {value!r}")
    if "enum" in schema and value not in schema["enum"]:
        raise ConfigurationError(f"{where}: {value!r} is not one of {schema['enum']}")
    if isinstance(value, list) and isinstance(schema.get("items"), dict):
        for i, v in enumerate(value):
            validate(v, schema["items"], f"{where}[{i}]")
    if isinstance(value, dict):
        for k in schema.get("required", []):
            if k not in value:
                raise ConfigurationError(f"{where}: missing key {k!r}")
        if len(value) < schema.get("minProperties", 0):
            raise ConfigurationError(f"{where}: needs at least {schema['minProperties']} entries")
        props = schema.get("properties", {})
        extra = schema.get("additionalProperties")
        for k, v in value.items():
            if k in props:
                validate(v, props[k], f"{where}.{k}")
            elif isinstance(extra, dict):
                validate(v, extra, f"{where}.{k}")


def validate_summary(summary: dict[str, Any]) -> None:
    validate(summary, SUMMARY_SCHEMA)
