"""Model mismatch of the simulator (docs/method.md, "Model mismatch"): the named levels and the
:class:`Disturbance` record a simulation takes.

Config key ``simulation.disturbance`` (schema ``workflow/schemas/config.schema.yaml``): a named
``level`` (:data:`DISTURBANCE_LEVELS`, the one place of the levels' numbers) expanded to explicit
numbers, over which explicit keys win::

    simulation:
      disturbance:
        level: low                 # none | low | medium | high (default none)
        turn_rate: {model: ou, d_max: 0.2, correlation_time: 1.0}   # rad/s, s
        speed: {e_max: 0.05}       # relative speed error, fixed per run and vehicle
        sensing: {sigma_xy: 0.3, sigma_heading: 0.02}            # m, rad
        delay_steps: 1             # commands act this many steps late
        adversarial: false         # worst-case turn disturbance instead of random

At ``none`` (every number 0, no adversary) a simulation is exactly the nominal one, and
:class:`safeinit.core.specs.SimulationSpec` leaves the key out of a rule's params. Imports
nothing heavy (``common.smk`` builds the specs at parse time).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields
from typing import Any, Mapping

#: turn-rate disturbance models: none, i.i.d. uniform per step, clipped Ornstein-Uhlenbeck
TURN_MODELS = ("none", "uniform", "ou")
#: the most steps of actuation delay
MAX_DELAY_STEPS = 2

#: The named levels, the one place of their numbers (docs/method.md and docs/configuration.md
#: print this table). ``d_max_fraction``: the turn-rate bound as a fraction of ``w_max``
#: (``vehicle.max_turn_rate``); ``correlation_time`` (s) of the OU model; ``e_max`` the
#: relative speed error; ``sigma_xy`` (m), ``sigma_heading`` (rad) the sensing noise;
#: ``delay_steps`` the actuation delay. No level is adversarial (``adversarial: true`` is a
#: test of the guarantee, not a realistic model).
DISTURBANCE_LEVELS: dict[str, dict[str, Any]] = {
    "none": dict(turn_model="none", d_max_fraction=0.0, correlation_time=0.0, e_max=0.0,
                 sigma_xy=0.0, sigma_heading=0.0, delay_steps=0),
    "low": dict(turn_model="uniform", d_max_fraction=0.1, correlation_time=0.0, e_max=0.02,
                sigma_xy=0.1, sigma_heading=0.01, delay_steps=0),
    "medium": dict(turn_model="ou", d_max_fraction=0.25, correlation_time=1.0, e_max=0.05,
                   sigma_xy=0.3, sigma_heading=0.03, delay_steps=1),
    "high": dict(turn_model="ou", d_max_fraction=0.5, correlation_time=2.0, e_max=0.1,
                 sigma_xy=1.0, sigma_heading=0.1, delay_steps=2),
}


@dataclass(frozen=True)
class Disturbance:
    """One simulation's model mismatch, in explicit numbers.

    ``turn_model`` (:data:`TURN_MODELS`), ``d_max`` (rad/s, ``|d| <= d_max``),
    ``correlation_time`` (s, the OU model's), ``e_max`` (each vehicle flies at
    ``v (1 + e_i)``, ``|e_i| <= e_max``), ``sigma_xy`` (m) and ``sigma_heading`` (rad) of the
    controller's view of the other vehicles, ``delay_steps`` (commands act that many steps late),
    ``adversarial`` (the turn disturbance is the worst case of size ``d_max`` against each
    vehicle's most dangerous pair instead of ``turn_model``'s draw).
    """

    turn_model: str = "none"
    d_max: float = 0.0
    correlation_time: float = 0.0
    e_max: float = 0.0
    sigma_xy: float = 0.0
    sigma_heading: float = 0.0
    delay_steps: int = 0
    adversarial: bool = False

    def __post_init__(self):
        if self.turn_model not in TURN_MODELS:
            raise ValueError(f"Disturbance.turn_model must be one of {TURN_MODELS}, "
                             f"got {self.turn_model!r}")
        for name in ("d_max", "correlation_time", "e_max", "sigma_xy", "sigma_heading"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) \
                    or not math.isfinite(value) or value < 0:
                raise ValueError(f"Disturbance.{name} must be a finite number >= 0, got {value!r}")
            object.__setattr__(self, name, float(value))
        if self.e_max >= 1.0:
            raise ValueError(f"Disturbance.e_max must be below 1 (a vehicle would stand still or "
                             f"fly backwards), got {self.e_max}")
        delay = self.delay_steps
        if isinstance(delay, bool) or int(delay) != delay or not 0 <= delay <= MAX_DELAY_STEPS:
            raise ValueError(f"Disturbance.delay_steps must be an integer in 0..{MAX_DELAY_STEPS}, "
                             f"got {delay!r}")
        object.__setattr__(self, "delay_steps", int(delay))
        object.__setattr__(self, "adversarial", bool(self.adversarial))
        if self.turn_model == "ou" and self.d_max > 0 and self.correlation_time <= 0:
            raise ValueError("Disturbance.correlation_time must be positive for the ou model")
        if self.adversarial and self.d_max <= 0:
            raise ValueError("Disturbance.adversarial needs a turn-rate bound d_max > 0")

    @property
    def turn_active(self) -> bool:
        """Whether the turn rate is disturbed (a random model or the adversary, ``d_max > 0``)."""
        return self.d_max > 0 and (self.adversarial or self.turn_model != "none")

    @property
    def is_none(self) -> bool:
        """Whether nothing is disturbed: the simulation is the nominal one."""
        return not (self.turn_active or self.e_max > 0 or self.sigma_xy > 0
                    or self.sigma_heading > 0 or self.delay_steps > 0)

    def to_params(self) -> dict:
        """The record as a plain dict (sorted keys when JSON-dumped)."""
        return asdict(self)

    @classmethod
    def from_params(cls, params: Mapping[str, Any]) -> "Disturbance":
        """The record from :meth:`to_params`' dict; unknown keys are refused."""
        names = {f.name for f in fields(cls)}
        unknown = sorted(set(params) - names)
        if unknown:
            raise ValueError(f"Disturbance: unknown key(s) {unknown}")
        return cls(**params)


def level_disturbance(level: str, max_turn_rate: float) -> dict[str, Any]:
    """The explicit numbers of a named level for vehicles of turn rate ``max_turn_rate`` (rad/s):
    the :class:`Disturbance` fields as a dict."""
    if level not in DISTURBANCE_LEVELS:
        raise ValueError(f"unknown disturbance level {level!r}; one of {tuple(DISTURBANCE_LEVELS)}")
    numbers = dict(DISTURBANCE_LEVELS[level])
    numbers["d_max"] = numbers.pop("d_max_fraction") * float(max_turn_rate)
    return dict(numbers, adversarial=False)


def disturbance_from_config(section: Mapping[str, Any] | None, max_turn_rate: float) -> Disturbance:
    """The :class:`Disturbance` of a validated ``simulation.disturbance`` section (None or a
    left-out level: ``none``): the level's numbers, then the section's explicit keys over them.
    :class:`ValueError` names the key of a bad value."""
    section = dict(section or {})
    numbers = level_disturbance(section.get("level", "none"), max_turn_rate)
    turn = dict(section.get("turn_rate") or {})
    for key, name in (("model", "turn_model"), ("d_max", "d_max"),
                      ("correlation_time", "correlation_time")):
        if key in turn:
            numbers[name] = turn[key]
    for group, keys in (("speed", ("e_max",)), ("sensing", ("sigma_xy", "sigma_heading"))):
        for key in keys:
            if key in (section.get(group) or {}):
                numbers[key] = section[group][key]
    for key in ("delay_steps", "adversarial"):
        if key in section:
            numbers[key] = section[key]
    where = "simulation.disturbance"
    if numbers["turn_model"] == "none" and numbers["d_max"] > 0 and not numbers["adversarial"]:
        raise ValueError(f"{where}.turn_rate.model: a turn-rate bound d_max needs a model "
                         f"(uniform or ou; the level gives none)")
    if numbers["turn_model"] == "ou" and numbers["d_max"] > 0 and numbers["correlation_time"] <= 0:
        raise ValueError(f"{where}.turn_rate.correlation_time: the ou model needs a positive "
                         f"correlation time [s]")
    if numbers["adversarial"] and numbers["d_max"] <= 0:
        raise ValueError(f"{where}.turn_rate.d_max: adversarial needs a turn-rate bound d_max > 0 "
                         f"(give it or a level)")
    try:
        return Disturbance(**numbers)
    except ValueError as exc:
        raise ValueError(f"{where}: {exc}") from exc


def levels_table() -> list[str]:
    """:data:`DISTURBANCE_LEVELS` as the lines of a Markdown table (for the generated docs)."""
    head = ["level", "turn model", "d_max / w_max", "correlation time [s]", "e_max",
            "sigma_xy [m]", "sigma_heading [rad]", "delay steps"]
    lines = ["| " + " | ".join(head) + " |", "|" + " --- |" * len(head)]
    for name, n in DISTURBANCE_LEVELS.items():
        cells = [f"`{name}`", n["turn_model"], n["d_max_fraction"], n["correlation_time"],
                 n["e_max"], n["sigma_xy"], n["sigma_heading"], n["delay_steps"]]
        lines.append("| " + " | ".join(str(c) for c in cells) + " |")
    return lines
