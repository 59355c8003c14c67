"""Adapter configs as the trainer sends them, for tests that make adapters directly.

The trainer sends an adapter the serde form of its Rust config with every default written out;
the adapters have no defaults of their own. Tests that build an adapter from a few settings fill
in the rest from the committed JSON Schema (`scenarios/scenario.schema.json`, generated from the
Rust configs and checked current by `cli/tests/scenario_schema.rs`), so the defaults come from
the one place that defines them.
"""

from __future__ import annotations

import copy
import json
import os
from functools import cache
from typing import Any

ROOT = os.path.normpath(os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", ".."))
SCHEMA = os.path.join(ROOT, "scenarios", "scenario.schema.json")

# The Rust config type of each env table.
TABLES = {"sumo": "SumoConfig", "highway": "HighwayConfig", "pettingzoo": "PettingZooConfig"}


@cache
def _definitions() -> dict[str, Any]:
    with open(SCHEMA) as f:
        schema = json.load(f)
    defs: dict[str, Any] = schema["$defs"]
    return defs


def _object_def(schema: dict[str, Any]) -> dict[str, Any] | None:
    """The object definition a property's schema refers to (through `$ref`, or an `anyOf` of
    one `$ref` and null as serde writes an `Option`), or None."""
    ref = schema.get("$ref")
    if ref is None:
        for option in schema.get("anyOf", []):
            if "$ref" in option:
                ref = option["$ref"]
                break
    if ref is None:
        return None
    definition: dict[str, Any] = _definitions()[ref.rsplit("/", 1)[-1]]
    return definition if definition.get("type") == "object" and "properties" in definition else None


def _fill(definition: dict[str, Any], given: dict[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for name, prop in definition["properties"].items():
        if name in given:
            out[name] = _complete(prop, given[name])
        elif "default" in prop:
            out[name] = copy.deepcopy(prop["default"])
    unknown = set(given) - set(definition["properties"])
    if unknown:
        raise KeyError(f"fields {sorted(unknown)} are not in the schema's {sorted(definition['properties'])}")
    return out


def _complete(prop: dict[str, Any], value: Any) -> Any:
    if isinstance(value, dict):
        definition = _object_def(prop)
        if definition is not None:
            return _fill(definition, value)
        extra = prop.get("additionalProperties")
        if isinstance(extra, dict):
            return {k: _complete(extra, v) for k, v in value.items()}
    if isinstance(value, list) and isinstance(prop.get("items"), dict):
        return [_complete(prop["items"], v) for v in value]
    return value


def resolved(table: str, given: dict[str, Any] | None = None) -> dict[str, Any]:
    """The config of `[env.<table>]` with `given`'s settings (nested dicts: only some fields of
    a section) and the Rust defaults for everything else."""
    return _fill(_definitions()[TABLES[table]], given or {})
