"""The README's configuration key table, printed from the config schema.

``python -m safeinit.pipeline.config_doc`` prints one Markdown row per configuration key: its dotted name,
its default (the schema's ``default``, which a test keeps equal to ``config.yaml``; the keys of a
section that is off by default, such as ``protocol_study``, give the values that turn it on in
``config/studies.yaml``) and its ``description``. ``tests/pipeline/test_config.py`` checks that the
README holds exactly this table.
"""

import json

from safeinit.core.schema import SCHEMA_PATH, read_schema, schema_node

HEADER = "| key | default | meaning |\n| --- | --- | --- |"


def schema_keys(schema=None):
    """``(dotted key, schema node)`` of every key, depth first in schema order.

    A group of keys (``vehicle``) is followed by its keys; the items of a mapping with free names
    whose values are groups (``settings``) appear as ``settings.<name>.speed``.
    """
    schema = read_schema(SCHEMA_PATH) if schema is None else schema

    def walk(node, prefix):
        for key, child in schema_node(schema, node).get("properties", {}).items():
            yield prefix + key, child
            resolved = schema_node(schema, child)
            if "properties" in resolved:
                yield from walk(resolved, f"{prefix}{key}.")
            items = resolved.get("additionalProperties")
            if isinstance(items, dict) and "properties" in schema_node(schema, items):
                yield from walk(items, f"{prefix}{key}.<name>.")

    yield from walk(schema, "")


def is_group(schema, node):
    """Whether ``node`` is a group of named keys (its default is that of its keys)."""
    return "properties" in schema_node(schema, node)


def _format_default(value):
    return value if isinstance(value, str) else json.dumps(value)


def key_table(schema=None):
    """The Markdown table: one row per key that has a value of its own (groups are left out, but
    for a section that is off by default, ``default: null``, whose row says so)."""
    schema = read_schema(SCHEMA_PATH) if schema is None else schema
    rows = [HEADER]
    for key, node in schema_keys(schema):
        if is_group(schema, node) and "default" not in node:
            continue
        if "default" in node:
            default = f"`{_format_default(node['default'])}`"
        else:  # a key whose value comes from elsewhere says where (x-default), else a setting's
            default = node.get("x-default", "per setting")
        meaning = node.get("description", "").replace("|", r"\|")
        rows.append(f"| `{key}` | {default} | {meaning} |")
    return "\n".join(rows)


if __name__ == "__main__":
    print(key_table())
