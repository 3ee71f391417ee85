"""The configuration schema, ``workflow/schemas/config.schema.yaml``: the one place that states
every config key's type, range, meaning and default.

:func:`with_defaults` fills a config (or one of its sections) with the schema's defaults, so that
no module restates a default: ``safeinit.pipeline.config.validate_config`` returns a config with
every defaulted key present, and the selector registry and the learning curves take their
sections' defaults from here. ``docs/configuration.md`` is generated from the same file.
"""

from __future__ import annotations

import copy
import functools
from pathlib import Path
from typing import Any, Mapping

import yaml

#: the schema file of the workflow (this package lives in the workflow folder's ``src/``)
SCHEMA_PATH = Path(__file__).resolve().parents[3] / "workflow" / "schemas" / "config.schema.yaml"


@functools.lru_cache(maxsize=4)
def _parsed(path: str) -> dict:
    return yaml.safe_load(Path(path).read_text())


def read_schema(schema_path=SCHEMA_PATH) -> dict:
    """The parsed schema (a private copy: callers may change it)."""
    return copy.deepcopy(_parsed(str(Path(schema_path).resolve())))


def schema_node(schema: Mapping[str, Any], node) -> dict:
    """``node`` with a ``$ref`` into ``schema["$defs"]`` resolved (one level); the node's own
    keys beside the ``$ref`` (``default``, ``description``) win over the definition's."""
    ref = node.get("$ref", "") if isinstance(node, dict) else ""
    if ref.startswith("#/$defs/"):
        own = {key: value for key, value in node.items() if key != "$ref"}
        return {**schema["$defs"][ref[len("#/$defs/"):]], **own}
    return node if isinstance(node, dict) else {}


def section_node(*keys: str, schema: Mapping[str, Any] | None = None) -> dict:
    """The schema node of the config key ``keys`` (``"selectors"``, ``"learning_curve"``)."""
    schema = read_schema() if schema is None else schema
    node = schema
    for key in keys:
        node = schema_node(schema, schema_node(schema, node).get("properties", {}).get(key))
        if not node:
            raise KeyError(f"the config schema has no key {'.'.join(keys)!r}")
    return node


def _fillable(schema, node) -> bool:
    """Whether a left-out record can be built from defaults alone: an ``object`` (not nullable:
    a nullable section left out stays off) whose every required key has a default or is such a
    record."""
    node = schema_node(schema, node)
    if node.get("type") != "object" or "properties" not in node:
        return False
    props = node["properties"]
    return all(key in props and ("default" in schema_node(schema, props[key])
                                 or _fillable(schema, props[key]))
               for key in node.get("required", ()))


def with_defaults(value, node=None, schema: Mapping[str, Any] | None = None):
    """A copy of ``value`` (a config, or the section of schema ``node``) with every key the
    schema gives a default filled in where left out, recursively into records; other values
    unchanged. Run after validation (a wrong type is not this function's to report)."""
    schema = read_schema() if schema is None else schema
    node = schema_node(schema, schema if node is None else node)
    if not isinstance(value, dict) or "properties" not in node:
        return copy.deepcopy(value)
    out = copy.deepcopy(value)
    for key, child in node["properties"].items():
        child_node = schema_node(schema, child)
        if key not in out:
            if "default" in child_node:
                out[key] = copy.deepcopy(child_node["default"])
            elif _fillable(schema, child_node):
                out[key] = {}
            else:
                continue
        out[key] = with_defaults(out[key], child_node, schema)
    return out


def section_defaults(*keys: str) -> dict:
    """The section ``keys`` of a config that gives none of its keys: every default filled in."""
    schema = read_schema()
    return with_defaults({}, section_node(*keys, schema=schema), schema)
