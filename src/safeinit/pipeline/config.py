"""Pipeline configuration: load ``config.yaml``, validate it, and say which key is wrong.

Validation has two layers: the JSON schema in ``workflow/schemas/config.schema.yaml`` (types,
ranges, unknown keys) and :func:`_check_consistency` (relations between keys the schema cannot
express). Both raise :class:`ConfigError` whose message starts with the dotted key.
"""

import copy
import math
import os
import sys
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
        message += _text_number_hint(error.instance)
    if error.validator == "required":
        return f"config key '{key}': {message}"
    return f"config key '{key}': {message}"


def _text_number_hint(text):
    """Why a number arrived as text ``text``, and the remedy (empty if it is no number)."""
    try:
        number = float(text)
    except ValueError:
        return ""
    if not math.isfinite(number):
        return " (not a finite number: write a finite value)"
    if isinstance(yaml.safe_load(text), str):  # 1e-3: YAML 1.1 wants a dot in the mantissa
        return f" (YAML reads {text} as text: write it with a decimal point, e.g. 1.0e-3)"
    return f" (a number in quotes: write {text} without quotes)"


def _check_finite(node, path=()):
    """NaN and infinity pass every ``minimum`` of the schema (each comparison with NaN is false)
    and reach numpy deep inside a job: refuse them by key first."""
    if isinstance(node, dict):
        for key, value in node.items():
            _check_finite(value, path + (key,))
    elif isinstance(node, list):
        for index, value in enumerate(node):
            _check_finite(value, path + (index,))
    elif isinstance(node, float) and not math.isfinite(node):
        raise ConfigError(f"config key '{_key_path(path)}': {node} is not a finite number; write "
                          f"a finite value (YAML's .nan and .inf, --config's nan and inf are refused)")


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
    _check_finite(config)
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


#: the tables keyed by N (as text), one entry per N of ``n_vehicles``; the selectors' only while
#: that section is on
N_KEYED_TABLES = (("data", "runs"), ("training", "mlp", "hidden_units"),
                  ("selectors", "scenes", "runs"))


def _table_at(config, keys):
    """The value at the key path ``keys`` of ``config``; None where a section on it is off."""
    node = config
    for key in keys:
        node = node.get(key) if isinstance(node, dict) else None
    return node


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
    _check_grid_spacing(config)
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
        for keys in N_KEYED_TABLES[:2]:  # the selectors' table: _check_selectors, when it is on
            if str(n) not in _table_at(config, keys):
                raise ConfigError(f"config key '{'.'.join(keys)}': no entry for N = {n} (listed "
                                  f"in n_vehicles); add one, or write the variant with "
                                  f"`python -m safeinit.pipeline.config --n-vehicles ...`")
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


#: the danger radius must span at least this many grid spacings (docs/method.md, section 2,
#: "Grid spacing"): ENO2's one-sided stencil reaches two nodes from the node it differentiates
GRID_SPACINGS_PER_DANGER_RADIUS = 2


def _check_grid_spacing(config):
    """The value grid resolves every setting's danger disk: spacing ``<= R_c / 2`` in x and y."""
    grid = config["value_grid"]
    spacings = [(hi - lo) / (n - 1) for (lo, hi), n in
                zip((grid["x_range"], grid["y_range"]), grid["n_points"][:2])]
    name, setting = min(config["settings"].items(), key=lambda item: item[1]["danger_radius"])
    radius = setting["danger_radius"]
    bound = radius / GRID_SPACINGS_PER_DANGER_RADIUS
    if max(spacings) > bound:
        width = max(hi - lo for lo, hi in (grid["x_range"], grid["y_range"]))
        needed = math.ceil(width / bound) + 1
        raise ConfigError(
            f"config key 'value_grid.n_points': {grid['n_points']} over value_grid.x_range "
            f"{grid['x_range']} and y_range {grid['y_range']} gives a spacing of "
            f"{max(spacings):.3g} m, above danger_radius / {GRID_SPACINGS_PER_DANGER_RADIUS} = "
            f"{bound:.3g} m of setting {name} (danger_radius {radius:g} m): the grid cannot "
            f"resolve the danger disk (docs/method.md, section 2). Use at least {needed} points "
            f"in x and y (e.g. [{needed}, {needed}, {grid['n_points'][2]}]) or a smaller domain")


def _check_hybrid_k(ks, key, n_candidates):
    """``hybrid_k`` rolls out the top ``k`` of the ``L`` candidates: ``k >= L`` is rollout."""
    wide = [k for k in ks if k >= n_candidates]
    if wide:
        raise ConfigError(
            f"config key '{key}': {wide} not below evaluation.n_candidates = {n_candidates}; "
            f"hybrid_k rolls out the top k of the L candidates, so k >= L is rollout itself (a row "
            f"equal to rollout's): use values from 1 to {n_candidates - 1}")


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
    _check_hybrid_k(selectors["hybrid_k"], "selectors.hybrid_k", config["evaluation"]["n_candidates"])
    no_scenes = [n for n in config["n_vehicles"] if str(n) not in selectors["scenes"]["runs"]]
    if no_scenes:
        raise ConfigError(f"config key 'selectors.scenes.runs' has no entry for N = {no_scenes} "
                          f"(one per n_vehicles); add one, or write the variant with "
                          f"`python -m safeinit.pipeline.config --n-vehicles ...`")
    set_net = selectors["set_net"]
    if set_net["training_runs"] and set_net["loss"] != "pointwise":
        raise ConfigError(f"config key 'selectors.set_net.training_runs': the training shards' "
                          f"runs are single candidates with no scene to rank in, so they need "
                          f"selectors.set_net.loss: pointwise (it is {set_net['loss']!r}); set "
                          f"selectors.set_net.training_runs: false")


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
    _check_hybrid_k(robust["hybrid_k"], "robust.hybrid_k", config["evaluation"]["n_candidates"])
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
    loss = selector_config(config)["set_net"]["loss"]
    if any_n["training_runs"] and loss != "pointwise":
        raise ConfigError(f"config key 'any_n.training_runs': the training shards' runs are single "
                          f"candidates with no scene to rank in, so they need "
                          f"selectors.set_net.loss: pointwise (it is {loss!r}); set "
                          f"any_n.training_runs: false")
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


#: folders of the workflow folder that hold its sources (an output there would mix with them)
SOURCE_FOLDERS = ("src", "workflow", "tests", "docs", "config", "benchmarks", "tools", "profiles",
                  "experiments", ".git")


def _environment_of(path, workflow):
    """The Python environment folder ``path`` lies in (this interpreter's ``sys.prefix``, or a
    folder with a ``pyvenv.cfg`` or ``conda-meta``), else None. An environment that holds the
    workflow folder ``workflow`` itself (a checkout under a system prefix such as /usr) does not
    count: its outputs are the workflow's."""
    prefixes = {Path(os.path.realpath(p)) for p in (sys.prefix, sys.base_prefix,
                                                    os.environ.get("VIRTUAL_ENV")) if p}
    for folder in (path, *path.parents):
        if folder == workflow or folder in workflow.parents:
            return None
        if folder in prefixes or (folder / "pyvenv.cfg").is_file() or (folder / "conda-meta").is_dir():
            return folder
    return None


def _check_output_dir(output_dir, root=WORKFLOW_ROOT):
    """``output_dir`` relative inside the working directory, or absolute by choice; never ``/``,
    the workflow folder ``root`` itself or one of its source folders, a Python environment, or a
    path through an existing file (relative paths are read from the working directory, which
    Snakemake's ``--directory`` sets)."""
    path = Path(output_dir)
    if path.is_absolute():
        if Path(os.path.abspath(path)) == Path(path.anchor):
            raise ConfigError(f"config key 'output_dir': {output_dir!r} is the filesystem root; "
                              f"choose a folder such as results")
    else:
        normal = os.path.normpath(output_dir)
        if normal == ".." or normal.startswith(".." + os.sep):
            raise ConfigError(f"config key 'output_dir': {output_dir!r} leaves the working "
                              f"directory; write a path inside it (e.g. results) or an explicit "
                              f"absolute path")
    resolved, workflow = Path(os.path.realpath(path)), Path(os.path.realpath(root))
    remedy = "choose a folder of its own, such as results or results/<name>"
    if resolved == workflow:
        raise ConfigError(f"config key 'output_dir': {output_dir!r} is the workflow folder "
                          f"{workflow} itself, whose sources `verify --delete` would judge; "
                          f"{remedy}")
    for folder in SOURCE_FOLDERS:
        if resolved == workflow / folder or workflow / folder in resolved.parents:
            raise ConfigError(f"config key 'output_dir': {output_dir!r} lies in the workflow's "
                              f"source folder {folder}/ ({workflow / folder}); {remedy}")
    environment = _environment_of(resolved, workflow)
    if environment is not None:
        raise ConfigError(f"config key 'output_dir': {output_dir!r} lies in the Python "
                          f"environment {environment}; {remedy}")
    for folder in (resolved, *resolved.parents):
        if folder.exists() and not folder.is_dir():
            raise ConfigError(f"config key 'output_dir': {output_dir!r} goes through the existing "
                              f"file {folder}, not a folder; {remedy}")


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
        elif isinstance(exc, yaml.constructor.ConstructorError) and "tag" in str(exc):
            hint = ("; a config file is plain YAML: tags such as !!python/... (which would run "
                    "code) are refused, write the value itself")
        mark = getattr(exc, "problem_mark", None)
        where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark is not None else ""
        problem = getattr(exc, "problem", None) or str(exc)
        if isinstance(exc, yaml.reader.ReaderError):  # a control character: no line mark
            code = exc.character if isinstance(exc.character, int) else ord(exc.character)
            where, problem = (f"character {exc.position + 1}: ",
                              f"unacceptable character #x{code:04x}: {exc.reason}")
        raise ConfigError(f"{origin}: not valid YAML ({where}{problem}){hint}") from None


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
    if not path.is_file():
        raise ConfigError(f"{path}: not a file; name a YAML config file")
    try:
        text = path.read_bytes().decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{path}: not a text file (byte {exc.start} is not UTF-8); a config file "
                          f"is YAML text such as config.yaml") from None
    raw = load_yaml_text(text, path)
    if raw is None:
        raise ConfigError(f"{path}: the config file is empty; it must hold a mapping of keys to "
                          f"values (see config.yaml), or name a base with 'base: config.yaml'")
    if not isinstance(raw, dict):
        raise ConfigError(f"{path}: the top level must be a mapping of keys to values")
    return raw


def check_config_files(paths):
    """Read each of ``paths`` (the run's ``--configfile`` files) as a config file must be: a key
    given twice in one mapping, which Snakemake's own parser of ``--configfile`` keeps the last of
    silently, raises :class:`ConfigError` naming the file and both lines (:func:`_read_mapping`)."""
    for path in paths:
        _read_mapping(Path(path))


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


def _schema_types(node, schema):
    """The JSON types the schema ``node`` admits (those of its alternatives, its enum's values)."""
    node = schema_node(schema, node)
    kinds = node.get("type", [])
    kinds = set([kinds] if isinstance(kinds, str) else kinds)
    for value in node.get("enum", ()):
        kinds.add("string" if isinstance(value, str) else "other")
    for alternative in node.get("oneOf", []) + node.get("anyOf", []):
        kinds |= _schema_types(alternative, schema)
    return kinds


def _typed_text(value, node, schema):
    """``value`` with every text scalar where ``node`` (the schema) admits no text read as YAML
    reads it in a file (``"3"`` -> 3, ``"null"`` -> None); other values unchanged.

    Snakemake's ``--config key=VALUE`` types a top-level number or boolean but reads a list or
    mapping with YAML's BaseLoader, which keeps every scalar inside as text: ``n_vehicles=[3,4]``
    arrives as ``["3", "4"]``, ``protocol_study=null`` as ``"null"``.
    """
    node = schema_node(schema, node)
    for alternative in node.get("oneOf", []) + node.get("anyOf", []):
        alternative = schema_node(schema, alternative)
        if ("items" in alternative and isinstance(value, list)) or \
                ("properties" in alternative and isinstance(value, dict)):
            node = alternative  # the alternative of the value's shape says what is inside
    if isinstance(value, dict):
        fields, others = node.get("properties", {}), node.get("additionalProperties")
        return {key: _typed_text(item, fields.get(key, others if isinstance(others, dict) else {}),
                                 schema) for key, item in value.items()}
    if isinstance(value, list):
        items = node.get("items")
        return [_typed_text(item, items if isinstance(items, dict) else {}, schema) for item in value]
    kinds = _schema_types(node, schema)
    if isinstance(value, str) and kinds and "string" not in kinds:
        try:
            parsed = yaml.safe_load(value)
        except yaml.YAMLError:
            return value
        if parsed is None or isinstance(parsed, (bool, int, float)):
            return parsed
    return value


def run_config(given, root=WORKFLOW_ROOT):
    """The configuration of a run, before validation, from the mapping Snakemake hands the workflow.

    ``given`` is Snakemake's ``config`` as it documents it: the ``--configfile`` files merged in
    order, then the ``--config key=value`` entries (the Snakefile declares no ``configfile:``, so
    nothing else is in it).  It is merged over the file its ``base:`` names, ``config.yaml`` when
    it names none (:func:`read_config_file`): a run without ``--configfile`` is ``config.yaml``, a
    file with ``base: config/studies.yaml`` changes only the keys it gives.  Every job Snakemake
    spawns (cluster jobs included) gets the same files and entries, so the same configuration.
    A value that ``--config`` hands over as text where the schema wants no text (a list such as
    ``n_vehicles=[3,4]``, ``protocol_study=null``) is read as a config file would give it
    (:func:`_typed_text`).
    """
    schema = read_schema()
    return _over_base(_typed_text(given or {}, schema, schema), root, "the run's configuration", ())


def load_config(path, root=WORKFLOW_ROOT):
    """The validated configuration of ``snakemake --configfile path`` (:func:`read_config_file`);
    errors name the file and key."""
    path = Path(path).resolve()
    config = read_config_file(path, root)
    try:
        return validate_config(config)
    except ConfigError as exc:
        raise ConfigError(f"{path}: {exc}") from None


def _nearest_entry(table, n):
    """The entry of ``table`` (keyed by N as text) for ``n``: its own, else that of the largest
    listed N below it, else that of the smallest listed N."""
    listed = sorted(int(key) for key in table)
    below = [m for m in listed if m <= n]
    return table[str(below[-1] if below else listed[0])]


def n_vehicles_variant(config_file, n_vehicles, root=WORKFLOW_ROOT, output_dir=None):
    """The text of a variant config file: ``config_file`` (its path as ``base:``) for the N of
    ``n_vehicles``, every table of :data:`N_KEYED_TABLES` given one entry per N (a new N takes
    the entry of the largest listed N below it, else of the smallest: edit them as you like);
    with ``output_dir`` also the output folder and an MLflow store inside it. The variant is
    validated first: an N the configuration cannot take (its start geometry, the schema's
    range) raises :class:`ConfigError`."""
    n_vehicles = sorted({int(n) for n in n_vehicles})
    base = load_config(config_file, root)  # its tables with the schema's defaults filled in
    overrides = {"n_vehicles": n_vehicles}
    for keys in N_KEYED_TABLES:
        table = _table_at(base, keys)
        if not table:
            continue  # a section that is off (selectors: null) has no table to extend
        target = overrides
        for key in keys[:-1]:
            target = target.setdefault(key, {})
        target[keys[-1]] = {str(n): _nearest_entry(table, n) for n in n_vehicles}
    any_n = base.get("any_n")
    if any_n is not None and set(any_n["zero_shot_n"]) & set(n_vehicles):
        # an N now evaluated (and its selectors trained) is no longer zero-shot
        overrides["any_n"] = {"zero_shot_n": [n for n in any_n["zero_shot_n"]
                                              if n not in n_vehicles]}
    if output_dir is not None:
        overrides["output_dir"] = str(output_dir)
        overrides["mlflow"] = {"tracking_uri": f"sqlite:///{output_dir}/mlflow/mlflow.db"}
    given = Path(config_file)
    base_name = os.path.relpath(given.resolve(), Path(root).resolve()) \
        if Path(root).resolve() in given.resolve().parents else str(given.resolve())
    variant = {"base": base_name, **overrides}
    validate_config(run_config(copy.deepcopy(variant), root))
    header = (f"# {base_name} for N = {', '.join(map(str, n_vehicles))}: every table keyed by N "
              f"has one entry per N\n# (a new N took the entry of the largest listed N below "
              f"it; edit as you like). Written by\n#   python -m safeinit.pipeline.config "
              f"{config_file} --n-vehicles {' '.join(map(str, n_vehicles))}\n")
    return header + yaml.safe_dump(variant, sort_keys=False, default_flow_style=None, width=100)


def main(argv=None):
    """``python -m safeinit.pipeline.config FILE``: check a config file as the workflow does
    (exit 1 with the message naming the file and key); with ``--n-vehicles N ...``: print the
    variant of FILE for those N (:func:`n_vehicles_variant`)."""
    import argparse

    parser = argparse.ArgumentParser(
        prog="python -m safeinit.pipeline.config",
        description="Check a config file as the workflow does, or print its variant for other N.")
    parser.add_argument("config_file", nargs="?", default=DEFAULT_CONFIG_FILE,
                        help="the config file (default: %(default)s)")
    parser.add_argument("--n-vehicles", type=int, nargs="+", metavar="N",
                        help="print a variant config file of CONFIG_FILE for these N (every "
                             "per-N table extended) instead of checking it")
    parser.add_argument("--output-dir", help="with --n-vehicles: the variant's output_dir (and "
                                             "its MLflow store inside it); default: the base's")
    args = parser.parse_args(argv)
    try:
        if args.n_vehicles:
            sys.stdout.write(n_vehicles_variant(args.config_file, args.n_vehicles,
                                                output_dir=args.output_dir))
            return 0
        config = load_config(args.config_file)
    except ConfigError as exc:
        print(f"Invalid configuration: {exc}", file=sys.stderr)
        return 1
    print(f"{args.config_file}: valid (output_dir {config['output_dir']}, settings "
          f"{', '.join(sorted(config['settings']))}, N = {config['n_vehicles']})")
    return 0


# canonical (a param value in a form independent of dict key order) lives in safeinit.core.specs, which
# must not import this module (its cross-checks reach the selectors and the scenarios: a rule
# that reads a spec would otherwise depend on their code, safeinit.core.codedeps); re-exported here.
from safeinit.core.specs import canonical  # noqa: E402



if __name__ == "__main__":
    sys.exit(main())
