"""The selector registry: every learned selector is one module of :mod:`safeinit.selection.kinds`
that describes itself with a :class:`SelectorKind`, plus its name in the config's
``selectors.learned``.

A kind says what its fitted state is made from (``data``: the training shards ``"runs"``, the
scene shards ``"scenes"``, a model file of the rules ``train_<model>`` ``"model"``, or nothing
``"none"``), the suffix of the file the rule ``train_selector_<name>`` writes, the config
sections that shape it, its seed stream and how to build it unfitted from a
:class:`SelectorContext`. The rules (``workflow/rules/selectors.smk``), their scripts and the
learning curves loop over the registry and name no selector; ``docs/selectors.md`` ("Adding a
selector") shows the steps.
"""

from __future__ import annotations

import importlib
import pkgutil
from dataclasses import dataclass
from typing import Any, Mapping

from safeinit.core.schema import read_schema, section_node, with_defaults
from safeinit.core.seeding import STAGE_TRAINING, integer_seed
from safeinit.core.specs import SELECTOR_SEED_OFFSET, SpecError, StageSpec
from safeinit.models.kinds import load_model
from safeinit.selection import kinds as _kinds_package
from safeinit.selection.selector_kind import SelectorContext, SelectorKind
from safeinit.selection.selectors import load_selector

def _discover() -> dict[str, SelectorKind]:
    """Every ``KINDS`` of the modules of :mod:`safeinit.selection.kinds`, by name."""
    found = {}
    for info in sorted(pkgutil.iter_modules(_kinds_package.__path__), key=lambda m: m.name):
        module = importlib.import_module(f"{_kinds_package.__name__}.{info.name}")
        for entry in getattr(module, "KINDS", ()):
            if entry.name in found:
                raise ValueError(f"selector {entry.name} is registered twice")
            found[entry.name] = entry
    indices = [k.seed_index for k in found.values()]
    if len(set(indices)) != len(indices):
        raise ValueError(f"two selectors share a seed index: {sorted(indices)}")
    return dict(sorted(found.items(), key=lambda item: item[1].seed_index))


REGISTRY = _discover()
#: every registered selector, in seed-index order
LEARNED_SELECTORS = tuple(REGISTRY)
#: selectors that are the files of the rules train_<model> (training.models)
MODEL_SELECTORS = tuple(k.name for k in REGISTRY.values() if k.data == "model")
#: selectors trained by the rules train_selector_<name>
TRAINED_SELECTORS = tuple(k.name for k in REGISTRY.values() if k.trained)
SELECTOR_SUFFIX = {k.name: k.suffix for k in REGISTRY.values() if k.trained}
#: selectors trained on the scene-grouped data (rule scene_shard) rather than the training shards
SCENE_SELECTORS = tuple(k.name for k in REGISTRY.values() if k.data == "scenes")

#: the selector the selector tables test every other against (McNemar)
REFERENCE_SELECTOR = "paper_mlp"

_SCHEMA = read_schema()
_SELECTORS_NODE = section_node("selectors", schema=_SCHEMA)
#: the ``selectors`` section of a config that gives none of its keys: the schema's defaults
DEFAULTS = with_defaults({}, _SELECTORS_NODE, _SCHEMA)


def kind(name: str) -> SelectorKind:
    """The registered selector ``name``; ``SpecError`` listing the registered ones otherwise."""
    try:
        return REGISTRY[name]
    except KeyError:
        raise SpecError(f"no selector {name!r}; registered: {list(REGISTRY)}") from None


def selector_config(config: Mapping[str, Any]) -> dict:
    """The ``selectors`` section of a config with every default of the schema filled in (all of
    them for a section that is null or left out)."""
    return with_defaults(dict(config.get("selectors", {}) or {}), _SELECTORS_NODE, _SCHEMA)


def selector_seed(seed: int, setting: str, n: int, name: str) -> int:
    """The integer seed of selector ``name`` of (setting, N): ``(seed, training stage, setting,
    N, 100 + its seed index)``."""
    return integer_seed(seed, STAGE_TRAINING, setting, int(n),
                        SELECTOR_SEED_OFFSET + kind(name).seed_index)


@dataclass(frozen=True)
class SelectorSpec(StageSpec):
    """What shapes one selector of one N (the params ``config`` of its rule
    ``train_selector_<name>``): ``training`` (the validation fraction, and ``training.mlp`` with
    the width of this N where the selector uses it) and ``selectors`` (its sections, every
    default of the schema filled in)."""

    training: Mapping
    selectors: Mapping

    @classmethod
    def from_config(cls, name: str, config: Mapping[str, Any], n: int) -> "SelectorSpec":
        entry, selectors = kind(name), selector_config(config)
        training = {"validation_fraction": config["training"]["validation_fraction"]}
        if entry.uses_training_mlp:
            mlp = dict(config["training"]["mlp"])
            mlp["hidden_units"] = {str(n): mlp["hidden_units"][str(n)]}
            training["mlp"] = mlp
        return cls(training=training, selectors={k: selectors[k] for k in entry.sections})


def build_selector(name: str, context: SelectorContext):
    """Selector ``name`` built by its kind (unfitted, or ready to score for ``"none"``)."""
    return kind(name).build(context)


def fitted_selector(name: str, context: SelectorContext, model_path=None, report_path=None):
    """Selector ``name`` ready to score: a trained one from its model file and report
    (:func:`safeinit.selection.selectors.load_selector`), a ``"model"`` one from the file of the
    rule ``train_<model>``, a ``"none"`` one built."""
    entry = kind(name)
    if entry.trained:
        return load_selector(name, model_path, report_path=report_path, grid=context.grid)
    if entry.data == "model":
        return entry.build(context, model=load_model(model_path))
    return entry.build(context)
