"""Typed stage specs: what each pipeline stage is given, built once from the validated config.

Each stage of the workflow (value grid, simulation, scenario, training, evaluation) is described
by one frozen dataclass below. The workflow builds it in one place from the validated config
(``<Spec>.from_config(config, ...)``, called by ``workflow/rules/common.smk``), hands it to the
rule as ``params`` in its canonical, JSON-able form (:meth:`StageSpec.to_params`), and the rule's
script rebuilds it with :meth:`StageSpec.from_params`, which names any missing, unknown or bad
key. Nothing in between reshapes it: the params of a rule are exactly the fields of its spec.

The specs import nothing heavy (no numba, no torch): ``common.smk`` builds them at parse time.
:meth:`SimulationSpec.simulation_params` and :meth:`ScenarioSpec.scenario_params` build the
validated parameter objects the kernels take; their fields are one to one.

Also here, because scripts decided them before: the training seed of a model or selector
(:func:`training_seed`; a selector's: :func:`safeinit.selection.selectors.selector_seed`) and the registered MLflow model name
(:func:`registered_model_name`).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, fields, replace
from typing import Any, Mapping, Sequence
from safeinit.core.mismatch import Disturbance, disturbance_from_config
from safeinit.core.seeding import STAGE_TRAINING, integer_seed


def canonical(value):
    """A param value Snakemake compares by ``repr`` in a form independent of dict key order."""
    return json.loads(json.dumps(value, sort_keys=True))


class SpecError(ValueError):
    """A rule's params do not describe a valid spec (a missing, unknown or bad key)."""


def _frozen(value):
    """Lists (from JSON) as tuples, so a spec stays hashable and compares by value."""
    if isinstance(value, list):
        return tuple(_frozen(v) for v in value)
    if isinstance(value, Mapping):
        return {k: _frozen(v) for k, v in value.items()}
    return value


def _plain(value):
    if isinstance(value, GridDisturbance):
        return value.as_dict()
    if isinstance(value, Disturbance):
        return value.to_params()
    if isinstance(value, tuple):
        return [_plain(v) for v in value]
    if isinstance(value, Mapping):
        return {str(k): _plain(v) for k, v in value.items()}
    return value


class StageSpec:
    """Mix-in of the stage specs: canonical params out, checked params in.

    A field named in ``OMITTED_AT_DEFAULT`` (one added after results existed) is left out of
    the params while it holds its default, and may be absent from them (it takes its default),
    so the params of every earlier config, and every job's, stay byte for byte as they were.
    """

    OMITTED_AT_DEFAULT: tuple = ()

    def _omitted(self, name) -> bool:
        return name in self.OMITTED_AT_DEFAULT and getattr(self, name) == _default(type(self), name)

    def to_params(self) -> dict:
        """The spec as a plain JSON-able dict with sorted keys (a rule's ``params`` value)."""
        return canonical({f.name: _plain(getattr(self, f.name)) for f in fields(self)
                          if not self._omitted(f.name)})

    @classmethod
    def from_params(cls, params: Mapping[str, Any]):
        """The spec from :meth:`to_params`' dict; :class:`SpecError` names a missing or
        unknown key, or the field whose value the spec refuses."""
        if not isinstance(params, Mapping):
            raise SpecError(f"{cls.__name__}: params must be a mapping, got {type(params).__name__}")
        names = [f.name for f in fields(cls)]
        missing = [n for n in names if n not in params and n not in cls.OMITTED_AT_DEFAULT]
        unknown = sorted(str(k) for k in params if k not in names)
        if missing:
            raise SpecError(f"{cls.__name__}: params lack key(s) {missing}")
        if unknown:
            raise SpecError(f"{cls.__name__}: params have unknown key(s) {unknown}")
        try:
            return cls(**{n: _frozen(params[n]) for n in names if n in params})
        except (TypeError, ValueError) as exc:
            raise SpecError(f"{cls.__name__}: {exc}") from exc

    def replace(self, **changes):
        """A copy with some fields changed."""
        return replace(self, **changes)


def _default(cls, name):
    return next(f.default for f in fields(cls) if f.name == name)


def _number(spec, name, positive=True):
    value = getattr(spec, name)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) \
            or (positive and value <= 0):
        raise SpecError(f"{type(spec).__name__}.{name} must be a {'positive ' if positive else ''}"
                        f"finite number, got {value!r}")
    object.__setattr__(spec, name, float(value))


# ----------------------------------------------------------------------------------------------
# Value grid
# ----------------------------------------------------------------------------------------------
#: the evaluation protocol when ``scenario.protocol`` is absent, and always the training data's
#: (docs/method.md, "Training data"); safeinit.sim.scenarios re-exports it
DEFAULT_PROTOCOL = "region"


@dataclass(frozen=True)
class SolverOptions:
    """How :func:`safeinit.reach.hj_solver.solve_value_grid` discretises and solves: the domain
    ``x_range``, ``y_range`` (m, ``(low, high)``) of the relative position, ``n_points`` (nodes in
    x, y, psi), ``spatial_scheme`` (``"eno2"`` or ``"weno5"``), ``time_scheme`` (``"tvd_rk2"``,
    ``"tvd_rk3"``, ...), ``cfl`` (Courant number of the step), ``tolerance`` (m: converged when the
    largest change of V over ``residual_window`` s of simulated time is below it), ``time_limit``
    (s of simulated time before :class:`~safeinit.reach.hj_solver.ConvergenceError`). The
    defaults are the solver's; :meth:`GridSpec.solver_options` gives a setting's. The values are
    kept as given (the solver checks them).
    """

    x_range: tuple = (-25.0, 25.0)
    y_range: tuple = (-25.0, 25.0)
    n_points: tuple = (101, 101, 101)
    spatial_scheme: str = "eno2"
    time_scheme: str = "tvd_rk2"
    cfl: float = 0.8
    tolerance: float = 1e-3
    residual_window: float = 1.0
    time_limit: float = 40.0


@dataclass(frozen=True)
class GridDisturbance:
    """Bounded disturbance on both cars of the pair (docs/method.md, "Robust grid"):
    ``turn_rate`` d_max (rad/s) bounds ``|d|`` added to each car's turn rate. 0 (the default):
    no disturbance, the nominal pair. [``value_grid.disturbance.turn_rate``]

    No speed mismatch: with one car up to ``e`` faster than the other the pursuer catches the
    evader from anywhere, given time, so the tube never converges (docs/method.md)."""

    turn_rate: float = 0.0

    def __post_init__(self):
        _number(self, "turn_rate", positive=False)
        if self.turn_rate < 0.0:
            raise SpecError(f"GridDisturbance.turn_rate must be >= 0, got {self.turn_rate!r}")

    @classmethod
    def of(cls, value) -> "GridDisturbance":
        """``value`` as a :class:`GridDisturbance`: one already, ``None`` (none), or a mapping
        ``{turn_rate: d_max}`` (the key optional)."""
        if value is None:
            return cls()
        if isinstance(value, cls):
            return value
        if not isinstance(value, Mapping):
            raise SpecError(f"a disturbance must be a mapping {{turn_rate: d_max}}, got {value!r}")
        unknown = sorted(set(value) - {"turn_rate"})
        if unknown:
            raise SpecError(f"GridDisturbance: unknown key(s) {unknown}")
        return cls(**value)

    def as_dict(self) -> dict:
        """``{"turn_rate": d_max}``: the form of a rule's params and of a grid file's metadata."""
        return {"turn_rate": self.turn_rate}

    @property
    def is_zero(self) -> bool:
        """No disturbance: the nominal pair (and today's solver path)."""
        return self.turn_rate == 0.0


#: the nominal pair: no disturbance
NO_DISTURBANCE = GridDisturbance()


@dataclass(frozen=True)
class GridSpec(StageSpec):
    """The value grid of one setting: the pair's parameters and the solver's.

    speed (m/s), danger_radius R_c (m), max_turn_rate w_max (rad/s) [``settings.<s>``,
    ``vehicle.max_turn_rate``]; x_range, y_range (m), n_points (nodes in x, y, psi),
    spatial_scheme, time_scheme, cfl, tolerance (m), residual_window (s), time_limit (s of
    simulated time) [``value_grid.*`` but ``threads``, which never changes the grid];
    disturbance, a :class:`GridDisturbance` [``value_grid.disturbance``]: left out of the params
    and the file's metadata while it is zero, so a nominal grid's params are the ones they were
    before the field existed.

    A grid file's metadata records every field but ``time_limit`` (a bound on the solve that a
    converged grid does not depend on): :meth:`mismatches` compares them.
    """

    speed: float
    danger_radius: float
    max_turn_rate: float
    x_range: tuple
    y_range: tuple
    n_points: tuple
    spatial_scheme: str
    time_scheme: str
    cfl: float
    tolerance: float
    residual_window: float
    time_limit: float
    disturbance: GridDisturbance = NO_DISTURBANCE

    NOT_RECORDED = ("time_limit",)
    OMITTED_AT_DEFAULT = ("disturbance",)

    def __post_init__(self):
        for name in ("speed", "danger_radius", "max_turn_rate", "cfl", "tolerance",
                     "residual_window", "time_limit"):
            _number(self, name)
        for name in ("x_range", "y_range"):
            value = tuple(float(v) for v in getattr(self, name))
            if len(value) != 2 or not value[0] < value[1]:
                raise SpecError(f"GridSpec.{name} must be [low, high] with low < high, got {value}")
            object.__setattr__(self, name, value)
        points = tuple(int(v) for v in self.n_points)
        if len(points) != 3:
            raise SpecError(f"GridSpec.n_points must be three node counts, got {points}")
        object.__setattr__(self, "n_points", points)
        object.__setattr__(self, "disturbance", GridDisturbance.of(self.disturbance))

    @classmethod
    def from_config(cls, config: Mapping[str, Any], setting: str) -> "GridSpec":
        """The grid of setting ``settings.<setting>`` of a validated config."""
        s, grid = _setting(config, setting), config["value_grid"]
        return cls(speed=s["speed"], danger_radius=s["danger_radius"],
                   max_turn_rate=config["vehicle"]["max_turn_rate"],
                   **{f.name: grid[f.name] for f in fields(cls)
                      if f.name not in ("speed", "danger_radius", "max_turn_rate")
                      and (f.name in grid or f.name not in cls.OMITTED_AT_DEFAULT)})

    def solver_options(self) -> SolverOptions:
        """The solver's fields (all but the pair's ``speed``, ``danger_radius``,
        ``max_turn_rate``, ``disturbance``) as :class:`SolverOptions`."""
        return SolverOptions(**{f.name: getattr(self, f.name) for f in fields(SolverOptions)})

    def solve_kwargs(self) -> dict:
        """Keyword arguments of :func:`safeinit.reach.hj_solver.solve_value_grid` (``speed``,
        ``danger_radius``, ``max_turn_rate``, ``disturbance`` and ``options``,
        :meth:`solver_options`)."""
        return {"speed": self.speed, "danger_radius": self.danger_radius,
                "max_turn_rate": self.max_turn_rate, "disturbance": self.disturbance,
                "options": self.solver_options()}

    def recorded(self) -> dict:
        """The fields a grid file's metadata records (plain JSON values)."""
        return {k: v for k, v in self.to_params().items() if k not in self.NOT_RECORDED}

    def mismatches(self, metadata: Mapping[str, Any]) -> list[str]:
        """``"key: file has A, spec has B"`` for every recorded field that differs; a field the
        spec leaves out at its default (``disturbance``) must be absent from the file too (a
        robust grid is not a nominal one)."""
        out = []
        recorded = self.recorded()
        wanted = {**{k: None for k in self.OMITTED_AT_DEFAULT if k not in recorded}, **recorded}
        for key, want in wanted.items():
            have = metadata.get(key)
            if have != want:
                out.append(f"{key}: file has {have!r}, spec has {want!r}")
        return out


# ----------------------------------------------------------------------------------------------
# Simulation and scenario
# ----------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class SimulationSpec(StageSpec):
    """Everything a simulation takes besides states, goals and the grid; the fields of
    :class:`safeinit.sim.simulator.SimulationParams` one to one (see there for units).

    [``settings.<s>.speed/danger_radius``, ``vehicle.*``, ``simulation.dt/t_max``,
    ``safety.threshold`` (as ``thresholds``, sorted), ``safety.controller/objective_order/
    prefer_positive_avoider``, ``simulation.disturbance`` (a
    :class:`~safeinit.core.mismatch.Disturbance`, None when nothing is disturbed)]

    A rule's params leave ``disturbance`` out when it is None, so a config without model mismatch
    gives the params it gave before the key existed (no result reruns).
    """

    speed: float
    danger_radius: float
    max_turn_rate: float
    goal_radius: float
    heading_gain: float
    dt: float
    t_max: float
    thresholds: tuple
    controller: str
    objective_order: str
    prefer_positive_avoider: bool
    disturbance: Disturbance | None = None

    OMITTED_AT_DEFAULT = ("disturbance",)

    def __post_init__(self):
        for name in ("speed", "danger_radius", "max_turn_rate", "goal_radius", "heading_gain",
                     "dt", "t_max"):
            _number(self, name)
        disturbance = self.disturbance
        if isinstance(disturbance, Mapping):
            disturbance = Disturbance.from_params(disturbance)
        if disturbance is not None and not isinstance(disturbance, Disturbance):
            raise SpecError(f"SimulationSpec.disturbance must be a Disturbance or None, "
                            f"got {disturbance!r}")
        object.__setattr__(self, "disturbance",
                           None if disturbance is None or disturbance.is_none else disturbance)
        levels = self.thresholds
        levels = (levels,) if isinstance(levels, (int, float)) else tuple(levels)
        if not levels:
            raise SpecError("SimulationSpec.thresholds must hold one or more levels")
        object.__setattr__(self, "thresholds", tuple(sorted(float(v) for v in levels)))
        object.__setattr__(self, "prefer_positive_avoider", bool(self.prefer_positive_avoider))

    @classmethod
    def from_config(cls, config: Mapping[str, Any], setting: str) -> "SimulationSpec":
        """The simulation of setting ``settings.<setting>`` of a validated config."""
        try:
            s, vehicle = _setting(config, setting), config["vehicle"]
            sim, safety = config["simulation"], config["safety"]
            return cls(speed=s["speed"], danger_radius=s["danger_radius"],
                       max_turn_rate=vehicle["max_turn_rate"], goal_radius=vehicle["goal_radius"],
                       heading_gain=vehicle["heading_gain"], dt=sim["dt"], t_max=sim["t_max"],
                       thresholds=safety["threshold"], controller=safety["controller"],
                       objective_order=safety["objective_order"],
                       prefer_positive_avoider=safety["prefer_positive_avoider"],
                       disturbance=disturbance_from_config(sim.get("disturbance"),
                                                           vehicle["max_turn_rate"]))
        except KeyError as exc:
            raise SpecError(f"config lacks key {exc.args[0]!r} needed for the simulation of "
                            f"setting {setting!r}") from exc

    def with_variant(self, variant: Mapping[str, Any]) -> "SimulationSpec":
        """A copy with a variant's ``safety.*`` and ``simulation.dt`` / ``t_max`` overrides
        (``three_vehicle_check.variants``; other keys of the variant ignored)."""
        safety, sim = dict(variant.get("safety", {})), dict(variant.get("simulation", {}))
        changes = {k: sim[k] for k in ("dt", "t_max") if k in sim}
        if "threshold" in safety:
            changes["thresholds"] = safety.pop("threshold")
        changes.update(safety)
        return replace(self, **changes)

    # SimulationParams.from_spec(spec) builds the kernel's parameters: the specs import no
    # simulation module, so a rule that only reads a spec does not depend on the simulator's code
    # (safeinit.core.codedeps follows imports).


@dataclass(frozen=True)
class ScenarioSpec(StageSpec):
    """Scenario geometry and the candidates' box: the fields of
    :class:`safeinit.sim.scenarios.ScenarioParams` one to one (see there for units).

    [``scenario.*``, ``candidates.box_xy/box_heading``]
    """

    base_radius: float
    radius_per_vehicle: float
    origin_jitter_xy: float
    origin_jitter_heading: float
    box_xy: float
    box_heading: float
    protocol: str

    def __post_init__(self):
        for name in ("base_radius", "origin_jitter_xy", "origin_jitter_heading", "box_xy",
                     "box_heading"):
            _number(self, name, positive=False)
        _number(self, "radius_per_vehicle", positive=False)

    @classmethod
    def from_config(cls, config: Mapping[str, Any]) -> "ScenarioSpec":
        """The scenarios of a validated config (every key present: the schema's defaults)."""
        scenario, candidates = config["scenario"], config["candidates"]
        return cls(base_radius=scenario["base_radius"],
                   radius_per_vehicle=scenario["radius_per_vehicle"],
                   origin_jitter_xy=scenario["origin_jitter_xy"],
                   origin_jitter_heading=scenario["origin_jitter_heading"],
                   box_xy=candidates["box_xy"], box_heading=candidates["box_heading"],
                   protocol=str(scenario["protocol"]))

    def for_training(self) -> "ScenarioSpec":
        """The spec of the training data: region draws whatever the evaluation protocol
        (docs/method.md, "Training data"), so a protocol change reruns no simulation."""
        return replace(self, protocol=DEFAULT_PROTOCOL)

    # ScenarioParams.from_spec(spec) builds the scenario parameters (see SimulationSpec).


# ----------------------------------------------------------------------------------------------
# Training and evaluation
# ----------------------------------------------------------------------------------------------
# The seed key of each model kind (position in safeinit.models.MODEL_KINDS when it was fixed):
# part of every trained model's bytes, so it never changes.
MODEL_SEED_KEYS = {"mlp": 0, "logistic": 1, "gbm": 2}
# selectors are keyed past the models' keys, so no selector shares a model's seed
SELECTOR_SEED_OFFSET = 100
#: an any-N set network (``any_n``) scores scenes of at most this many times the largest N it was
#: trained on: beyond, its features lie far outside what it saw
ANY_N_MAX_FACTOR = 2


def check_team_size(n: int, train_n: Sequence[int], source: str) -> None:
    """``ValueError`` naming ``source`` when an any-N model trained on ``train_n`` is asked to score
    a scene of ``n`` vehicles beyond :data:`ANY_N_MAX_FACTOR` x its largest training N (or below 2)."""
    limit = ANY_N_MAX_FACTOR * max(int(k) for k in train_n)
    if not 2 <= int(n) <= limit:
        raise ValueError(f"{source}: a scene of N = {n} vehicles; this any-N model was trained on "
                         f"N = {sorted(int(k) for k in train_n)} and scores 2 <= N <= {limit} "
                         f"({ANY_N_MAX_FACTOR} x its largest training N)")


def training_seed(seed: int, setting: str, n: int, kind: str) -> int:
    """The integer seed of model ``kind`` of (setting, N): initialisation and data split."""
    if kind not in MODEL_SEED_KEYS:
        raise SpecError(f"no training seed for model kind {kind!r}: one of {sorted(MODEL_SEED_KEYS)}")
    return integer_seed(seed, STAGE_TRAINING, setting, int(n), MODEL_SEED_KEYS[kind])




def registered_model_name(setting: str, n: int, kind: str) -> str:
    """The MLflow registered-model name of model ``kind`` of (setting, N)."""
    return f"safeinit-{setting}-N{int(n)}-{kind}"


@dataclass(frozen=True)
class FeatureSpec(StageSpec):
    """The feature map of the classifiers [``features.heading_encoding``, ``features.reference``]."""

    heading_encoding: str
    reference: str

    @classmethod
    def from_config(cls, config: Mapping[str, Any]) -> "FeatureSpec":
        features = config["features"]
        return cls(heading_encoding=features["heading_encoding"],
                   reference=features["reference"])


@dataclass(frozen=True)
class TrainingSpec(StageSpec):
    """One classifier of one N: its kind, the config seed, the validation fraction, its
    hyper-parameters (``training.<kind>``, the ``hidden_units`` of this N only, so another N's
    width reruns nothing) and the feature map."""

    kind: str
    seed: int
    validation_fraction: float
    hyperparameters: dict
    heading_encoding: str
    reference: str

    def __post_init__(self):
        if self.kind not in MODEL_SEED_KEYS:
            raise SpecError(f"TrainingSpec.kind must be one of {sorted(MODEL_SEED_KEYS)}, "
                            f"got {self.kind!r}")
        if not 0.0 < float(self.validation_fraction) < 1.0:
            raise SpecError(f"TrainingSpec.validation_fraction must be in (0, 1), got "
                            f"{self.validation_fraction!r}")

    def __hash__(self):
        return hash(repr(self.to_params()))

    @classmethod
    def from_config(cls, config: Mapping[str, Any], kind: str, n: int) -> "TrainingSpec":
        tr = config["training"]
        section = dict(tr[kind])
        if kind == "mlp":
            section["hidden_units"] = {str(n): section["hidden_units"][str(n)]}
        features = FeatureSpec.from_config(config)
        return cls(kind=kind, seed=int(config["seed"]),
                   validation_fraction=tr["validation_fraction"],
                   hyperparameters=canonical(section),
                   heading_encoding=features.heading_encoding, reference=features.reference)

    def training_config(self) -> dict:
        """The ``training_config`` of :func:`safeinit.models.training.train_classifier`."""
        return {"validation_fraction": self.validation_fraction,
                self.kind: _plain(self.hyperparameters)}

    def model_seed(self, setting: str, n: int) -> int:
        """:func:`training_seed` of this model of (setting, N)."""
        return training_seed(self.seed, setting, n, self.kind)


@dataclass(frozen=True)
class EvaluationSpec(StageSpec):
    """The evaluation of learned against random choice [``evaluation.*``, ``seed``, the feature
    map]: the chooser ``model``, ``n_runs`` runs of ``n_candidates`` candidates per cell,
    ``n_bootstrap`` resamples and the ``confidence`` of the intervals."""

    seed: int
    model: str
    n_runs: int
    n_candidates: int
    n_bootstrap: int
    confidence: float
    heading_encoding: str
    reference: str

    def __post_init__(self):
        for name in ("n_runs", "n_candidates", "n_bootstrap"):
            value = getattr(self, name)
            if isinstance(value, bool) or int(value) != value or value < 1:
                raise SpecError(f"EvaluationSpec.{name} must be a positive integer, got {value!r}")
            object.__setattr__(self, name, int(value))
        if not 0.0 < float(self.confidence) < 1.0:
            raise SpecError(f"EvaluationSpec.confidence must be in (0, 1), got {self.confidence!r}")

    @classmethod
    def from_config(cls, config: Mapping[str, Any]) -> "EvaluationSpec":
        ev, features = config["evaluation"], FeatureSpec.from_config(config)
        return cls(seed=int(config["seed"]), model=ev["model"], n_runs=ev["n_runs"],
                   n_candidates=ev["n_candidates"], n_bootstrap=ev["n_bootstrap"],
                   confidence=ev["confidence"], heading_encoding=features.heading_encoding,
                   reference=features.reference)

    def evaluation_config(self) -> dict:
        """The ``evaluation_config`` of :func:`safeinit.evaluation.cells.evaluate_cell`."""
        return {"model": self.model, "n_runs": self.n_runs, "n_candidates": self.n_candidates,
                "n_bootstrap": self.n_bootstrap, "confidence": self.confidence}


# ----------------------------------------------------------------------------------------------
# Studies and selectors
# ----------------------------------------------------------------------------------------------
def _study_section(config, key):
    section = config.get(key)
    if not isinstance(section, Mapping):
        raise SpecError(f"config key {key!r} is {section!r}: the study is off (give the section, "
                        f"for example with --configfile config/studies.yaml)")
    return section


def _positive_int(spec, name):
    value = getattr(spec, name)
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise SpecError(f"{type(spec).__name__}.{name} must be a positive integer, got {value!r}")


@dataclass(frozen=True)
class ThreeVehicleCheckSpec(StageSpec):
    """The three-vehicle check [``three_vehicle_check.*``]: ``runs`` hard three-vehicle runs per
    setting, those whose every pairwise start value is above ``start_value_above`` (m) eligible,
    one row per entry of ``variants`` (name: its ``safety.*`` and ``simulation.dt``/``t_max``
    overrides, :meth:`SimulationSpec.with_variant`), upper bounds at ``confidence``. Values are
    kept as the config gives them, so the params are the section itself."""

    runs: int
    start_value_above: float
    confidence: float
    variants: Mapping

    def __post_init__(self):
        _positive_int(self, "runs")
        if not 0.0 < float(self.confidence) < 1.0:
            raise SpecError(f"ThreeVehicleCheckSpec.confidence must be in (0, 1), got {self.confidence!r}")
        if not isinstance(self.variants, Mapping) or not self.variants:
            raise SpecError("ThreeVehicleCheckSpec.variants must name at least one variant")

    @classmethod
    def from_config(cls, config: Mapping[str, Any]) -> "ThreeVehicleCheckSpec":
        section = _study_section(config, "three_vehicle_check")
        return cls(runs=section["runs"], start_value_above=section["start_value_above"],
                   confidence=section["confidence"], variants=_frozen(section["variants"]))


@dataclass(frozen=True)
class CandidateSweepSpec(StageSpec):
    """The L sweep [``l_sweep.*``]: success of random, learned and oracle choice on prefixes of
    ``sizes`` candidates (the largest simulated once) over ``n_runs`` runs per cell."""

    sizes: tuple
    n_runs: int

    def __post_init__(self):
        _positive_int(self, "n_runs")
        sizes = tuple(self.sizes)
        if not sizes or any(isinstance(v, bool) or not isinstance(v, int) or v < 1 for v in sizes):
            raise SpecError(f"CandidateSweepSpec.sizes must be positive integers, got {self.sizes!r}")
        object.__setattr__(self, "sizes", sizes)

    @classmethod
    def from_config(cls, config: Mapping[str, Any]) -> "CandidateSweepSpec":
        section = _study_section(config, "l_sweep")
        return cls(sizes=tuple(section["sizes"]), n_runs=section["n_runs"])


def _setting(config, setting):
    try:
        return config["settings"][setting]
    except KeyError:
        raise SpecError(f"config key 'settings' has no setting {setting!r}") from None
