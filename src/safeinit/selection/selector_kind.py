"""What a learned selector is to the registry (:mod:`safeinit.selection.registry`): its
:class:`SelectorKind`, and the :class:`SelectorContext` it is built from."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Mapping

#: what a selector's fitted state is made from
DATA_KINDS = ("runs", "scenes", "model", "none")


@dataclass(frozen=True)
class SelectorContext:
    """What building one selector of one (setting, N) may need: ``training``, ``selectors``
    (every default filled in, :func:`selector_config`) and ``features`` are config sections;
    ``setting`` is ``{speed (m/s), danger_radius (m)}``; ``conflict_level`` (m) is the largest
    safety threshold (the interaction features' conflict level)."""

    n: int
    random_state: int
    training: Mapping[str, Any]
    selectors: Mapping[str, Any]
    features: Mapping[str, Any] | None = None
    grid: Any = None
    setting: Mapping[str, float] | None = None
    conflict_level: float | None = None
    torch_threads: int = 1


@dataclass(frozen=True)
class SelectorKind:
    """One learned selector (module docstring). ``build(context)`` returns it unfitted (a
    ``"none"`` selector: ready to score); ``fit(selector, train, held_out)`` trains a ``"scenes"``
    selector on scene dicts (``"runs"`` selectors are fitted by
    :func:`safeinit.selection.selectors.fit_selector`). ``seed_index`` names its seed stream
    (:func:`selector_seed`) and is never reused; ``sections`` are the ``selectors.<section>``
    keys that shape it (``uses_training_mlp``: also ``training.mlp``, the width of its N), their
    keys and defaults stated in the config schema; ``priority`` orders its training job."""

    name: str
    data: str
    seed_index: int
    build: Callable
    suffix: str | None = None
    sections: tuple = ()
    fit: Callable | None = None
    uses_training_mlp: bool = False
    priority: int = 10
    summary: str = ""

    def __post_init__(self):
        if self.data not in DATA_KINDS:
            raise ValueError(f"selector {self.name}: data must be one of {DATA_KINDS}")
        if (self.suffix is not None) != self.trained:
            raise ValueError(f"selector {self.name}: a trained selector has a file suffix, "
                             "another none")

    @property
    def trained(self) -> bool:
        """Whether the rule ``train_selector_<name>`` fits it."""
        return self.data in ("runs", "scenes")

    def trains_on_runs(self, selectors: Mapping[str, Any]) -> bool:
        """Whether its training reads the training shards (``data.runs``): a ``"runs"`` selector
        always, a ``"scenes"`` one when its section ``selectors.<name>.training_runs`` is on."""
        if self.data == "runs":
            return True
        return self.data == "scenes" and bool((selectors.get(self.name) or {})
                                              .get("training_runs", False))
