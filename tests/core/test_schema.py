import pytest

from safeinit.core.schema import read_schema, schema_node, section_defaults, section_node, with_defaults

SCHEMA = {
    "$defs": {"positive": {"type": "number", "exclusiveMinimum": 0}},
    "type": "object",
    "properties": {
        "record": {"type": "object", "required": ["a"], "properties": {
            "a": {"$ref": "#/$defs/positive", "default": 1.5},
            "b": {"type": "integer", "default": 2},
            "free": {"type": "object", "default": {"x": 1}},
            "inner": {"type": "object", "required": ["c"],
                      "properties": {"c": {"type": "integer", "default": 3}}}}},
        "study": {"type": ["object", "null"], "properties": {"d": {"type": "integer", "default": 4}}},
        "off": {"type": ["object", "null"], "default": None},
        "needs": {"type": "object", "required": ["e"], "properties": {"e": {"type": "integer"}}},
        "plain": {"type": "integer"},
    },
}


def test_with_defaults_fills_left_out_keys_recursively_and_keeps_given_ones():
    out = with_defaults({"record": {"b": 5, "free": {"y": 2}}, "plain": 7}, schema=SCHEMA)
    # a default beside a $ref counts; a given free mapping is kept whole, not merged
    assert out["record"] == {"a": 1.5, "b": 5, "free": {"y": 2}, "inner": {"c": 3}}
    assert out["plain"] == 7
    assert out["off"] is None  # an explicit default null
    # a nullable section left out stays out (off); a record whose required key has no default
    # is not invented
    assert "study" not in out and "needs" not in out
    # a section that is given gets its defaults
    assert with_defaults({"study": {}}, schema=SCHEMA)["study"] == {"d": 4}
    assert with_defaults({"study": None}, schema=SCHEMA)["study"] is None


def test_with_defaults_does_not_share_state_with_the_schema_or_the_input():
    given = {"record": {}}
    out = with_defaults(given, schema=SCHEMA)
    out["record"]["free"]["x"] = 99
    assert given == {"record": {}}
    assert with_defaults({}, schema=SCHEMA)["record"]["free"] == {"x": 1}


def test_schema_node_resolves_a_ref_and_keeps_its_own_keys():
    node = schema_node(SCHEMA, SCHEMA["properties"]["record"]["properties"]["a"])
    assert node == {"type": "number", "exclusiveMinimum": 0, "default": 1.5}


def test_the_workflow_schema_states_every_default_of_its_sections():
    schema = read_schema()
    features = section_node("features", schema=schema)
    assert set(features["properties"]) == {"heading_encoding", "reference"}
    assert section_defaults("features") == {
        key: features["properties"][key]["default"] for key in features["properties"]}
    assert section_defaults("learning_curve").keys() >= {"selectors", "multiples", "n_vehicles"}
    with pytest.raises(KeyError, match="no key 'nonsense'"):
        section_node("nonsense")
