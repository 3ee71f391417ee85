"""Pipeline configuration: load ``config.yaml``, validate it, and say which key is wrong.

Validation has two layers: the JSON schema in ``workflow/schemas/config.schema.yaml`` (types,
ranges, unknown keys) and :func:`_check_consistency` (relations between keys the schema cannot
express). Both raise :class:`ConfigError` whose message starts with the dotted key.
"""

import copy
import json
from pathlib import Path

import yaml

SCHEMA_PATH = Path(__file__).resolve().parents[2] / "workflow" / "schemas" / "config.schema.yaml"


class ConfigError(ValueError):
    """The configuration is invalid; the message names the key and what is wrong."""


def _key_path(parts):
    text = ""
    for part in parts:
        text += f"[{part}]" if isinstance(part, int) else (f".{part}" if text else str(part))
    return text or "<top level>"


def _normalise(config):
    """Copy of ``config`` with integer mapping keys as strings and a scalar threshold as a list.

    YAML reads ``4: 5000`` with an integer key; per-N mappings are keyed by strings here.
    """
    config = copy.deepcopy(config)

    def fix(node):
        if isinstance(node, dict):
            return {str(k) if isinstance(k, int) else k: fix(v) for k, v in node.items()}
        if isinstance(node, list):
            return [fix(v) for v in node]
        return node

    config = fix(config)
    safety = config.get("safety")
    if isinstance(safety, dict) and isinstance(safety.get("threshold"), (int, float)) \
            and not isinstance(safety.get("threshold"), bool):
        safety["threshold"] = [safety["threshold"]]
    return config


def _schema_error_message(error):
    if error.validator in ("oneOf", "anyOf") and error.context:
        # "not valid under any of the given schemas" says little; the alternative that got
        # furthest says what is wrong
        error = max(error.context, key=lambda e: len(e.absolute_path))
    key = _key_path(list(error.absolute_path))
    if error.validator == "additionalProperties":
        known = sorted(error.schema.get("properties", {}))
        hint = f" (known keys: {', '.join(known)})" if known else ""
        return f"config key '{key}': {error.message}{hint}"
    message = error.message
    if error.validator == "type" and isinstance(error.instance, str):
        try:
            float(error.instance)
            message += " (YAML reads 1e-3 as text: write 1.0e-3)"
        except ValueError:
            pass
    if error.validator == "required":
        return f"config key '{key}': {message}"
    return f"config key '{key}': {message}"


def validate_config(config, schema_path=SCHEMA_PATH):
    """Validate and normalise a configuration dict; return the normalised copy.

    Raises :class:`ConfigError` naming the first offending key.
    """
    import jsonschema

    if not isinstance(config, dict):
        raise ConfigError("config: the top level must be a mapping of keys to values")
    config = _normalise(config)
    schema = _read_schema(schema_path)
    validator = jsonschema.Draft202012Validator(schema)
    errors = sorted(validator.iter_errors(config), key=lambda e: (len(e.absolute_path), str(e.absolute_path)))
    if errors:
        best = jsonschema.exceptions.best_match(errors) if len(errors) > 1 else errors[0]
        # best_match prefers shallow errors; an error with a longer path names the key better
        deepest = max(errors, key=lambda e: len(e.absolute_path))
        chosen = deepest if len(deepest.absolute_path) > len(best.absolute_path) else best
        raise ConfigError(_schema_error_message(chosen))
    _check_consistency(config)
    return config


def _check_consistency(config):
    for axis in ("x_range", "y_range"):
        lo, hi = config["value_grid"][axis]
        if not lo < hi:
            raise ConfigError(f"config key 'value_grid.{axis}': lower bound {lo} must be below upper bound {hi}")
    largest_radius = max(s["danger_radius"] for s in config["settings"].values())
    for axis in ("x_range", "y_range"):
        lo, hi = config["value_grid"][axis]
        if lo > -largest_radius or hi < largest_radius:
            raise ConfigError(
                f"config key 'value_grid.{axis}': {[lo, hi]} does not contain the danger disk "
                f"(radius {largest_radius})")
    sim = config["simulation"]
    if sim["dt"] >= sim["t_max"]:
        raise ConfigError(f"config key 'simulation.dt': {sim['dt']} must be below simulation.t_max")
    for n in config["n_vehicles"]:
        for key, mapping in (("data.runs", config["data"]["runs"]),
                             ("training.mlp.hidden_units", config["training"]["mlp"]["hidden_units"])):
            if str(n) not in mapping:
                raise ConfigError(f"config key '{key}': no entry for N = {n} (listed in n_vehicles)")
    model = config["evaluation"]["model"]
    if model not in config["training"]["models"]:
        raise ConfigError(f"config key 'evaluation.model': {model!r} is not in training.models "
                          f"{config['training']['models']}")


def _schema_node(schema, node):
    """``node`` with a ``$ref`` into ``schema["$defs"]`` resolved (one level)."""
    ref = node.get("$ref", "") if isinstance(node, dict) else ""
    if ref.startswith("#/$defs/"):
        return schema["$defs"][ref[len("#/$defs/"):]]
    return node if isinstance(node, dict) else {}


def _merge(base, override, schema=None, _node=None):
    """``base`` updated by ``override``, guided by the config schema.

    A mapping whose keys the schema fixes (``properties``: ``vehicle``, ``value_grid``, ...) is a
    record and merges key by key; any other value replaces, including a mapping whose keys are
    free (``settings``, the per-N tables ``data.runs`` and ``training.mlp.hidden_units``): a
    variant that lists one setting or N = 3, 4 must not keep the base's other settings or N.
    """
    if schema is None:
        schema = _read_schema()
    node = _schema_node(schema, schema if _node is None else _node)
    fields = node.get("properties", {})
    merged = dict(base)
    for key, value in override.items():
        if isinstance(value, dict) and isinstance(merged.get(key), dict) and key in fields \
                and "properties" in _schema_node(schema, fields[key]):
            merged[key] = _merge(merged[key], value, schema, fields[key])
        else:
            merged[key] = value
    return merged


def _read_schema(schema_path=SCHEMA_PATH):
    return yaml.safe_load(Path(schema_path).read_text())


def read_config_file(path, _seen=()):
    """Read one YAML config file, resolving its optional ``base:`` key.

    ``base: ../config.yaml`` (relative to the file) makes the file a variant: the base is read
    first and this file's keys are merged over it (records key by key, any other value, a free
    mapping such as ``settings`` included, replaces: see :func:`_merge`).
    """
    path = Path(path).resolve()
    if not path.exists():
        raise ConfigError(f"{path}: config file not found")
    if path in _seen:
        raise ConfigError(f"{path}: config key 'base' makes a cycle of config files")
    try:
        raw = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path}: not valid YAML ({exc})") from exc
    if not isinstance(raw, dict):
        raise ConfigError(f"{path}: the top level must be a mapping of keys to values")
    base = raw.pop("base", None)
    if base is None:
        return raw
    if not isinstance(base, str):
        raise ConfigError(f"{path}: config key 'base' must be a path to a config file, got {base!r}")
    return _merge(read_config_file(path.parent / base, _seen + (path,)), raw)


def run_config(configfiles, overrides, default):
    """The configuration a Snakemake run uses, before validation.

    ``--configfile`` files *replace* the workflow's ``default`` file (``config.yaml``); several
    are merged in order (:func:`_merge`), each after its ``base:``; the ``--config key=value``
    ``overrides`` are merged last.  Without ``--configfile`` the ``default`` file is used.

    Why this is not left to Snakemake (checked against the pinned Snakemake 9.27.1): Snakemake
    merges ``--configfile`` into the Snakefile's ``configfile:`` key by key, so a small file
    would keep, say, config.yaml's second setting.  Its ``--replace-workflow-config`` flag does
    replace, but it is not handed on to the jobs Snakemake spawns (cluster jobs, ``run:`` jobs:
    they parse the workflow again with ``--configfiles`` and ``--config`` only, and would see the
    merged config), it has to be typed on every command, and a file's ``base:`` is relative to
    that file, whose path Snakemake's merged ``config`` dict no longer has.  ``common.smk``
    therefore calls this with ``workflow.overwrite_configfiles`` and
    ``workflow.config_settings.config`` (the parsed ``--config``), which spawned jobs receive too.
    """
    chosen = {}
    for path in (configfiles or [default]):
        chosen = _merge(chosen, read_config_file(path))
    return _merge(chosen, dict(overrides or {}))


def load_config(path):
    """Read a YAML config file (and its ``base``) and validate it; errors name the file and key."""
    raw = read_config_file(path)
    try:
        return validate_config(raw)
    except ConfigError as exc:
        raise ConfigError(f"{path}: {exc}") from None


def canonical(value):
    """A param value Snakemake compares by ``repr`` in a form independent of dict key order."""
    return json.loads(json.dumps(value, sort_keys=True))

