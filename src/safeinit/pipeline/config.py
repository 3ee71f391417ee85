"""Pipeline configuration: load ``config.yaml``, validate it, and say which key is wrong.

Validation has two layers: the JSON schema in ``workflow/schemas/config.schema.yaml`` (types,
ranges, unknown keys) and :func:`_check_consistency` (relations between keys the schema cannot
express). Both raise :class:`ConfigError` whose message starts with the dotted key.
"""

import copy
import math
import os
from pathlib import Path

import yaml
from safeinit.core.mismatch import disturbance_from_config
from safeinit.core.specs import ANY_N_MAX_FACTOR
from safeinit.core.schema import SCHEMA_PATH, read_schema, schema_node, with_defaults
from safeinit.selection.registry import (LEARNED_SELECTORS, MODEL_SELECTORS, TRAINED_SELECTORS,
                                        selector_config)
from safeinit.sim.scenarios import ScenarioParams

# The workflow folder: the Snakefile, config.yaml and config/ (this package lives in its src/).
WORKFLOW_ROOT = Path(__file__).resolve().parents[3]
DEFAULT_CONFIG_FILE = "config.yaml"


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


def _check_dotted_keys(config):
    """Snakemake's ``--config a.b=v`` sets a top-level key literally named ``a.b``."""
    for key in config:
        if isinstance(key, str) and "." in key:
            head, _, rest = key.partition(".")
            raise ConfigError(
                f"config key '{key}': a key with a dot; Snakemake's --config does not nest keys "
                f"(--config {key}=... sets a key literally named '{key}'). Write "
                f"--config '{head}={{{rest}: VALUE}}' (a YAML mapping inside the quotes) or put the "
                f"value in a config file")


def validate_config(config, schema_path=SCHEMA_PATH):
    """Validate and normalise a configuration dict; return the normalised copy, with the schema's
    default of every key it leaves out (:func:`safeinit.core.schema.with_defaults`).

    Raises :class:`ConfigError` naming the first offending key.
    """
    import jsonschema

    if not isinstance(config, dict):
        raise ConfigError("config: the top level must be a mapping of keys to values")
    _check_dotted_keys(config)
    config = _normalise(config)
    schema = read_schema(schema_path)
    validator = jsonschema.Draft202012Validator(schema)
    errors = sorted(validator.iter_errors(config), key=lambda e: (len(e.absolute_path), str(e.absolute_path)))
    if errors:
        best = jsonschema.exceptions.best_match(errors) if len(errors) > 1 else errors[0]
        # best_match prefers shallow errors; an error with a longer path names the key better
        deepest = max(errors, key=lambda e: len(e.absolute_path))
        chosen = deepest if len(deepest.absolute_path) > len(best.absolute_path) else best
        raise ConfigError(_schema_error_message(chosen))
    config = with_defaults(config, schema, schema)  # the schema's defaults, stated nowhere else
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
    turn_disturbance = config["value_grid"]["disturbance"]["turn_rate"]
    if turn_disturbance >= config["vehicle"]["max_turn_rate"]:
        raise ConfigError(
            f"config key 'value_grid.disturbance.turn_rate': {turn_disturbance} must be below "
            f"vehicle.max_turn_rate {config['vehicle']['max_turn_rate']} (a disturbance as large "
            f"as the turn rate leaves the avoiding car no control authority)")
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
    _check_seed(config["seed"])
    _check_time_steps(sim)
    _check_disturbance(config)
    _check_geometry(config)
    _check_splits(config)
    _check_output_dir(config["output_dir"])
    _check_selectors(config)
    _check_robust(config)
    _check_any_n(config)


def _check_selectors(config):
    """The selectors section (when on): its model selectors are models trained here, the
    hybrid's base is one of the learned selectors scored, and every N has its scene count."""
    if config.get("selectors") is None:
        return  # off (null): nothing of it is built

    selectors = selector_config(config)
    unknown = [s for s in selectors["learned"] if s not in LEARNED_SELECTORS]
    if unknown:
        raise ConfigError(f"config key 'selectors.learned': {unknown} are not registered selectors "
                          f"(safeinit.selection.kinds has {list(LEARNED_SELECTORS)})")
    models = config["training"]["models"]
    missing = [s for s in selectors["learned"] if s in MODEL_SELECTORS and s not in models]
    if missing:
        raise ConfigError(f"config key 'selectors.learned': {missing} must also be in "
                          f"training.models {models} (they are its trained models)")
    if selectors["hybrid_base"] not in selectors["learned"]:
        raise ConfigError(f"config key 'selectors.hybrid_base': {selectors['hybrid_base']!r} is "
                          f"not in selectors.learned {selectors['learned']}")
    no_scenes = [n for n in config["n_vehicles"] if str(n) not in selectors["scenes"]["runs"]]
    if no_scenes:
        raise ConfigError(f"config key 'selectors.scenes.runs' has no entry for N = {no_scenes} "
                          f"(one per n_vehicles)")


def _check_robust(config):
    """The robust section (when on): a nominal world to start from, the nominal experiment's
    selectors to compare with, its selectors trained here, a grid level with a turn bound."""
    robust = config.get("robust")
    if robust is None:
        return
    if config["simulation"].get("disturbance") is not None:
        raise ConfigError("config key 'simulation.disturbance': must be null (left out) with "
                          "`robust` on, whose levels set the disturbance of each world (the "
                          "nominal experiment is its reference)")
    if config["value_grid"]["disturbance"]["turn_rate"] != 0:
        raise ConfigError("config key 'value_grid.disturbance.turn_rate': must be 0 with `robust` "
                          "on (the robust grid's bound is robust.grid_level's; the nominal grid "
                          "is the reference)")
    if config.get("selectors") is None:
        raise ConfigError("config key 'robust': needs the `selectors` section on (its nominal "
                          "rollout and nominally trained selectors are the reference)")
    learned = selector_config(config)["learned"]
    wrong = [s for s in robust["learned"] if s not in TRAINED_SELECTORS or s not in learned]
    if wrong:
        raise ConfigError(f"config key 'robust.learned': {wrong} must be selectors trained by "
                          f"train_selector ({list(TRAINED_SELECTORS)}) and in selectors.learned "
                          f"{learned}")
    if robust["hybrid_base"] not in robust["learned"]:
        raise ConfigError(f"config key 'robust.hybrid_base': {robust['hybrid_base']!r} is not in "
                          f"robust.learned {robust['learned']}")
    w_max, sim = config["vehicle"]["max_turn_rate"], config["simulation"]
    steps = round(sim["t_max"] / sim["dt"])
    for level in robust["levels"]:
        disturbance = disturbance_from_config({"level": level}, w_max)
        if disturbance.delay_steps >= steps:
            raise ConfigError(f"config key 'robust.levels': level {level!r} delays commands "
                              f"{disturbance.delay_steps} steps, not below the {steps} steps of "
                              f"simulation.t_max")


def _check_any_n(config):
    """The any_n section (when on): per-N selectors that are trained here, zero-shot N that no
    training set holds, and no N beyond what set_net_any scores."""
    any_n = config.get("any_n")
    if any_n is None:
        return
    learned = selector_config(config)["learned"] if config.get("selectors") is not None else []
    models = [m for m in config["training"]["models"] if m in MODEL_SELECTORS]
    wrong = [s for s in any_n["compare"] if s not in learned and s not in models]
    if wrong:
        raise ConfigError(f"config key 'any_n.compare': {wrong} are neither in selectors.learned "
                          f"{learned} nor models of training.models {models} (only selectors "
                          f"trained here can be compared)")
    overlap = sorted(set(any_n["zero_shot_n"]) & set(any_n["train_n"]))
    if overlap:
        raise ConfigError(f"config key 'any_n.zero_shot_n': N = {overlap} are also in "
                          f"any_n.train_n; a zero-shot N is one no training set holds")
    evaluated = sorted(set(any_n["zero_shot_n"]) & set(config["n_vehicles"]))
    if evaluated:
        raise ConfigError(f"config key 'any_n.zero_shot_n': N = {evaluated} are in n_vehicles "
                          f"(their cells are evaluated, and their per-N selectors trained)")
    limit = ANY_N_MAX_FACTOR * max(any_n["train_n"])
    beyond = [n for n in list(any_n["zero_shot_n"]) + list(config["n_vehicles"]) if n > limit]
    if beyond:
        raise ConfigError(f"config key 'any_n.train_n': set_net_any scores N <= {ANY_N_MAX_FACTOR} x its largest "
                          f"training N = {limit}; N = {beyond} would be beyond it")


def _check_seed(seed):
    """Integer seeds only: ``7.0`` passes the schema (JSON integers include 7.0) but is a
    different value to Snakemake's params, so a later ``seed: 7`` would rerun every job."""
    if isinstance(seed, bool) or not isinstance(seed, int):
        raise ConfigError(f"config key 'seed': {seed!r} must be a whole number written without a "
                          f"decimal point (e.g. 7, not 7.0; on the command line --config seed=7)")


def _check_disturbance(config):
    """The model mismatch (``simulation.disturbance``) expands to valid numbers, leaves the
    controller some turn authority (``d_max < w_max``) and delays commands by less than a run."""
    sim, w_max = config["simulation"], config["vehicle"]["max_turn_rate"]
    try:
        disturbance = disturbance_from_config(sim.get("disturbance"), w_max)
    except ValueError as exc:
        raise ConfigError(f"config key {exc}") from exc
    if disturbance.d_max >= w_max:
        raise ConfigError(
            f"config key 'simulation.disturbance.turn_rate.d_max': {disturbance.d_max} rad/s must "
            f"be below vehicle.max_turn_rate = {w_max} rad/s (no control authority would be left)")
    steps = round(sim["t_max"] / sim["dt"])
    if disturbance.delay_steps >= steps:
        raise ConfigError(
            f"config key 'simulation.disturbance.delay_steps': {disturbance.delay_steps} steps is "
            f"not below the {steps} steps of simulation.t_max")


def _check_time_steps(sim):
    """The simulator runs ``t_max / dt`` steps; a remainder would be rounded away silently."""
    steps = sim["t_max"] / sim["dt"]
    if abs(steps - round(steps)) > 1e-9 * max(1.0, steps):
        raise ConfigError(
            f"config keys 'simulation.t_max' and 'simulation.dt': t_max = {sim['t_max']} s is not "
            f"a whole number of steps dt = {sim['dt']} s ({steps:.6g} steps); the simulator "
            f"would round it to {round(steps)} steps. Choose t_max = k * dt")


def _check_geometry(config):
    """Start geometry that cannot mislead.

    Vehicle k's nominal start is slot k on the circle of radius ``R = base_radius +
    radius_per_vehicle * (N - 3)`` (angles ``2 pi k / N``); its start lies in the square of
    half-width ``h`` around the slot (``ScenarioParams.start_half_width_xy``: ``h = b`` with
    ``b = candidates.box_xy`` under protocol ``region``, ``b + j`` with ``j =
    scenario.origin_jitter_xy`` under ``jittered``, ``2 b`` under ``box_jitter``), so at most
    ``sqrt(2) h`` from the slot; ``sqrt(2) (b + j)`` below stands for ``sqrt(2) h``. Goals lie on
    the same circle.

    - ``vehicle.goal_radius < min_N R - sqrt(2) (b + j)``: a sanity bound. It keeps every start
      farther than ``goal_radius`` from the centre of the circle, through whose neighbourhood
      the crossing paths run, so a goal radius of the circle's size (found: 100 % success, the
      vehicles "arrive" without crossing) is refused. It does not promise a minimum flight.
    - ``sqrt(2) (b + j) < chord / 2`` at the largest N, with ``chord = 2 R sin(pi / N)`` the
      distance of neighbouring slots: the regions where two neighbours can start do not overlap,
      so no two vehicles can start at the same point or swap sides. The stronger demand that no
      pair starts inside the danger radius (``chord - 2 sqrt(2) (b + j) > R_c``) is not made:
      the paper's own v5_r5 setting (chord 16.5 m at N = 5, reach 5.7 m, R_c = 5 m) violates
      it in the worst corner of the boxes, and such pairs are the conflicts under study.
    """
    scenario, box = config["scenario"], config["candidates"]["box_xy"]
    # the largest |dx| (= |dy|) of a start from its slot under the configured protocol: the box
    # for region, jitter + box for jittered, two boxes for box_jitter
    reach = math.sqrt(2.0) * ScenarioParams.from_config(config).start_half_width_xy()

    def radius(n):
        return scenario["base_radius"] + scenario["radius_per_vehicle"] * (n - 3)

    smallest = min(config["n_vehicles"], key=radius)
    goal_radius = config["vehicle"]["goal_radius"]
    if goal_radius >= radius(smallest) - reach:
        raise ConfigError(
            f"config key 'vehicle.goal_radius': {goal_radius} m must be below the nominal start "
            f"radius minus the reach of a start from its slot (candidates.box_xy, "
            f"scenario.protocol), {radius(smallest):g} - {reach:.3g} = "
            f"{radius(smallest) - reach:.3g} m at N = {smallest} "
            f"(scenario.base_radius, scenario.radius_per_vehicle): a goal radius of the start "
            f"circle's size lets vehicles arrive without crossing it (100 % success)")
    for n in sorted(config["n_vehicles"]):
        half_chord = radius(n) * math.sin(math.pi / n)
        if reach >= half_chord:
            raise ConfigError(
                f"config key 'candidates.box_xy': the reach of a start from its slot ({reach:.3g} m "
                f"with box_xy {box} under scenario.protocol {scenario.get('protocol', 'region')!r}) must "
                f"be below half the distance of neighbouring start slots at N = {n} "
                f"({half_chord:.3g} m, on the circle of radius {radius(n):g} m): otherwise "
                f"neighbours can start at the same point")


def _check_splits(config):
    """Each (N) data set splits into training and validation parts that can hold both classes:
    at least 2 rows each (the split is ``round(validation_fraction * runs)`` rows)."""
    fraction = config["training"]["validation_fraction"]
    for n in config["n_vehicles"]:
        runs = config["data"]["runs"][str(n)]
        n_val = int(round(fraction * runs))
        if n_val < 2 or runs - n_val < 2:
            raise ConfigError(
                f"config keys 'data.runs' and 'training.validation_fraction': {runs} runs at N = "
                f"{n} with validation_fraction {fraction} give {runs - n_val} training and "
                f"{n_val} validation rows; each needs at least 2 (both classes), so raise "
                f"data.runs[{n}] or change validation_fraction")


def _check_output_dir(output_dir):
    """``output_dir`` relative inside the working directory, or absolute by choice; never ``/``."""
    path = Path(output_dir)
    if path.is_absolute():
        if Path(os.path.abspath(path)) == Path(path.anchor):
            raise ConfigError(f"config key 'output_dir': {output_dir!r} is the filesystem root; "
                              f"choose a folder such as results")
        return
    normal = os.path.normpath(output_dir)
    if normal == ".." or normal.startswith(".." + os.sep):
        raise ConfigError(f"config key 'output_dir': {output_dir!r} leaves the working directory; "
                          f"write a path inside it (e.g. results) or an explicit absolute path")


def _merge(base, override, schema=None, _node=None):
    """``base`` updated by ``override``, guided by the config schema.

    A mapping whose keys the schema fixes (``properties``: ``vehicle``, ``value_grid``, ...) is a
    record and merges key by key; any other value replaces, including a mapping whose keys are
    free (``settings``, the per-N tables ``data.runs`` and ``training.mlp.hidden_units``): a
    variant that lists one setting or N = 3, 4 must not keep the base's other settings or N.
    """
    if schema is None:
        schema = read_schema()
    node = schema_node(schema, schema if _node is None else _node)
    fields = node.get("properties", {})
    merged = dict(base)
    for key, value in override.items():
        if isinstance(value, dict) and isinstance(merged.get(key), dict) and key in fields \
                and "properties" in schema_node(schema, fields[key]):
            merged[key] = _merge(merged[key], value, schema, fields[key])
        else:
            merged[key] = value
    return merged


class _UniqueKeyLoader(yaml.SafeLoader):
    """``yaml.SafeLoader`` that refuses a key given twice in one mapping (PyYAML keeps the last
    silently)."""


def _construct_unique_mapping(loader, node, deep=False):
    seen = {}
    for key_node, _ in node.value:
        key = loader.construct_object(key_node, deep=deep)
        try:
            hash(key)
        except TypeError:
            continue  # the base constructor reports unhashable keys
        if key in seen:
            raise ConfigError(f"config key '{key}' is given twice in one mapping (lines "
                              f"{seen[key] + 1} and {key_node.start_mark.line + 1}); PyYAML "
                              f"would keep the last silently: delete one")
        seen[key] = key_node.start_mark.line
    return loader.construct_mapping(node, deep=deep)


_UniqueKeyLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG,
                                 _construct_unique_mapping)


def load_yaml_text(text, origin):
    """Parse config YAML ``text`` (``origin``: the file, for messages) with duplicate keys
    refused; raise :class:`ConfigError` naming the file, the line and the remedy."""
    try:
        return yaml.load(text, Loader=_UniqueKeyLoader)  # noqa: S506 - a SafeLoader subclass
    except ConfigError as exc:
        raise ConfigError(f"{origin}: {exc}") from None
    except yaml.YAMLError as exc:
        hint = ""
        if "\t" in str(exc) or "\t" in text:
            hint = "; YAML does not allow tabs for indentation: indent with spaces"
        raise ConfigError(f"{origin}: not valid YAML ({exc}){hint}") from None


def _over_base(given, root, origin, seen):
    """``given`` (a config mapping that came from ``origin``) merged over the file its ``base:``
    names, ``config.yaml`` when it names none, ``base: null`` for none at all."""
    given = dict(given)
    base = given.pop("base", DEFAULT_CONFIG_FILE)
    if base is None:
        return given
    if not isinstance(base, str) or not base:
        raise ConfigError(f"{origin}: config key 'base' must be a path to a config file, got {base!r}")
    path = (Path(root) / base).resolve()
    if not path.exists():
        raise ConfigError(f"{origin}: config key 'base': {path} not found; a base is a path "
                          f"relative to the workflow folder {Path(root).resolve()} (for example "
                          f"'base: config.yaml' or 'base: config/studies.yaml') or an absolute path")
    return _merge(read_config_file(path, root, seen), given)


def _read_mapping(path):
    """The top-level mapping of the YAML config file ``path``; errors name the file."""
    if not path.exists():
        raise ConfigError(f"{path}: config file not found")
    raw = load_yaml_text(path.read_text(), path)
    if raw is None:
        raise ConfigError(f"{path}: the config file is empty; it must hold a mapping of keys to "
                          f"values (see config.yaml), or name a base with 'base: config.yaml'")
    if not isinstance(raw, dict):
        raise ConfigError(f"{path}: the top level must be a mapping of keys to values")
    return raw


def read_config_file(path, root=WORKFLOW_ROOT, _seen=()):
    """Read one YAML config file over the files its ``base:`` keys chain to.

    ``base: config/studies.yaml`` (a path relative to ``root``, the workflow folder, or an
    absolute path) makes the file a variant: the base is read first and this file's keys are
    merged over it (records key by key; any other value, a free mapping such as ``settings``
    included, replaces: see :func:`_merge`).  Without ``base:`` the base is ``config.yaml``, the
    one complete file (``base: null`` makes another file complete).
    """
    path = Path(path).resolve()
    if path in _seen:
        raise ConfigError(f"{path}: config key 'base' makes a cycle of config files")
    raw = _read_mapping(path)
    if path == (Path(root) / DEFAULT_CONFIG_FILE).resolve():
        raw.setdefault("base", None)
    return _over_base(raw, root, path, _seen + (path,))


def run_config(given, root=WORKFLOW_ROOT):
    """The configuration of a run, before validation, from the mapping Snakemake hands the workflow.

    ``given`` is Snakemake's ``config`` as it documents it: the ``--configfile`` files merged in
    order, then the ``--config key=value`` entries (the Snakefile declares no ``configfile:``, so
    nothing else is in it).  It is merged over the file its ``base:`` names, ``config.yaml`` when
    it names none (:func:`read_config_file`): a run without ``--configfile`` is ``config.yaml``, a
    file with ``base: config/studies.yaml`` changes only the keys it gives.  Every job Snakemake
    spawns (cluster jobs included) gets the same files and entries, so the same configuration.
    """
    return _over_base(given or {}, root, "the run's configuration", ())


def load_config(path, root=WORKFLOW_ROOT):
    """The validated configuration of ``snakemake --configfile path`` (:func:`read_config_file`);
    errors name the file and key."""
    path = Path(path).resolve()
    config = read_config_file(path, root)
    try:
        return validate_config(config)
    except ConfigError as exc:
        raise ConfigError(f"{path}: {exc}") from None


# canonical (a param value in a form independent of dict key order) lives in safeinit.core.specs, which
# must not import this module (its cross-checks reach the selectors and the scenarios: a rule
# that reads a spec would otherwise depend on their code, safeinit.core.codedeps); re-exported here.
from safeinit.core.specs import canonical  # noqa: E402

