"""The selector registry: every selector is one module of safeinit.selection.kinds; the rules'
names, suffixes, seeds and shaping config come from it; a new module is a new selector."""

import sys
import textwrap

import numpy as np
import pytest

from safeinit.core.seeding import STAGE_TRAINING, integer_seed
from safeinit.core.specs import SpecError
from safeinit.pipeline.config import ConfigError, load_config, validate_config
from safeinit.selection import kinds, registry
from safeinit.selection.choice import choose_learned
from safeinit.selection.registry import SelectorContext

from conftest import REPO


def test_the_registered_selectors_keep_their_seeds_and_files():
    assert registry.LEARNED_SELECTORS == ("paper_mlp", "mlp", "logistic", "gbm",
                                          "interaction_gbm", "set_net", "nearest")
    assert registry.TRAINED_SELECTORS == ("paper_mlp", "interaction_gbm", "set_net")
    assert registry.MODEL_SELECTORS == ("mlp", "logistic", "gbm")
    assert registry.SCENE_SELECTORS == ("set_net",)
    assert registry.SELECTOR_SUFFIX == {"paper_mlp": ".pt", "interaction_gbm": ".skops",
                                        "set_net": ".pt"}
    # the seed streams of the flat selector list: 100 + the position in it, never renumbered
    for index, name in enumerate(registry.LEARNED_SELECTORS):
        assert registry.selector_seed(7, "v6_r4", 4, name) == \
            integer_seed(7, STAGE_TRAINING, "v6_r4", 4, 100 + index)
    with pytest.raises(SpecError, match="no selector 'bogus'; registered"):
        registry.kind("bogus")


def test_a_selector_spec_holds_only_what_shapes_the_selector():
    config = load_config(REPO / "config.yaml")
    selectors = registry.selector_config(config)
    paper = registry.SelectorSpec.from_config("paper_mlp", config, 5).to_params()
    assert paper["selectors"] == {"paper_mlp": selectors["paper_mlp"]}
    assert paper["training"]["mlp"]["hidden_units"] == \
        {"5": config["training"]["mlp"]["hidden_units"]["5"]}
    assert registry.SelectorSpec.from_config("set_net", config, 5).to_params() == {
        "training": {"validation_fraction": config["training"]["validation_fraction"]},
        "selectors": {"interaction": selectors["interaction"], "set_net": selectors["set_net"]}}
    spec = registry.SelectorSpec.from_config("interaction_gbm", config, 4)
    assert set(spec.selectors) == {"interaction", "interaction_gbm"}
    # the rule's params and what its script rebuilds from them agree
    assert registry.SelectorSpec.from_params(spec.to_params()).to_params() == spec.to_params()
    with pytest.raises(SpecError, match="SelectorSpec: params lack key"):
        registry.SelectorSpec.from_params({"training": {}})


def test_the_default_learned_list_is_every_trained_or_model_selector():
    assert registry.DEFAULTS["learned"] == [n for n in registry.LEARNED_SELECTORS
                                            if n != "nearest"]


def test_nearest_chooses_the_candidate_closest_to_the_proposed_starts():
    rng = np.random.default_rng(0)
    proposed = rng.uniform(-20, 20, size=(3, 4, 3))
    offsets = rng.uniform(-2, 2, size=(3, 5, 4, 3))
    offsets -= offsets.mean(axis=1, keepdims=True)      # the box is centred on the proposed starts
    candidates = proposed[:, None] + offsets
    selector = registry.build_selector("nearest", SelectorContext(n=4, random_state=0,
                                                                  training={}, selectors={}))
    scores = selector.score(candidates, np.zeros((3, 4, 2)))
    nearest = np.argmin((offsets[..., :2] ** 2).sum(axis=(2, 3)), axis=1)
    assert np.array_equal(choose_learned(scores), nearest)
    fitted = registry.fitted_selector("nearest", SelectorContext(n=4, random_state=0,
                                                                 training={}, selectors={}))
    assert np.array_equal(fitted.score(candidates, None), scores)  # nothing to load


def test_a_new_module_in_kinds_is_a_new_selector(tmp_path, monkeypatch):
    (tmp_path / "farthest.py").write_text(textwrap.dedent('''
        from safeinit.selection.kinds.nearest import NearestSelector
        from safeinit.selection.selector_kind import SelectorKind

        class Farthest(NearestSelector):
            name = "farthest"
            def score(self, candidates, goals, fixed_mask=None):
                return -super().score(candidates, goals, fixed_mask)

        KINDS = (SelectorKind(name="farthest", data="none", seed_index=99,
                              build=lambda context: Farthest()),)
    '''))
    monkeypatch.setattr(kinds, "__path__", list(kinds.__path__) + [str(tmp_path)])
    try:
        found = registry._discover()
        assert list(found)[-1] == "farthest" and found["farthest"].data == "none"
        assert not found["farthest"].trained
    finally:
        sys.modules.pop("safeinit.selection.kinds.farthest", None)


def test_two_selectors_of_one_seed_are_refused(tmp_path, monkeypatch):
    (tmp_path / "clash.py").write_text(
        "from safeinit.selection.kinds.nearest import build\n"
        "from safeinit.selection.selector_kind import SelectorKind\n"
        "KINDS = (SelectorKind(name='clash', data='none', seed_index=6, build=build),)\n")
    monkeypatch.setattr(kinds, "__path__", list(kinds.__path__) + [str(tmp_path)])
    try:
        with pytest.raises(ValueError, match="share a seed index"):
            registry._discover()
    finally:
        sys.modules.pop("safeinit.selection.kinds.clash", None)


def test_a_trained_selector_without_a_file_suffix_is_refused():
    from safeinit.selection.selector_kind import SelectorKind

    with pytest.raises(ValueError, match="suffix"):
        SelectorKind(name="x", data="runs", seed_index=50, build=lambda c: None)


def test_the_config_names_only_registered_selectors():
    config = load_config(REPO / "config.yaml")
    config["selectors"]["learned"] = ["paper_mlp", "nearest"]
    config["selectors"]["hybrid_base"] = "paper_mlp"
    config["any_n"]["compare"] = ["paper_mlp"]  # set_net_any is compared with learned ones only
    validate_config(config)  # nearest is registered: nothing else to configure
    config["selectors"]["learned"] = ["paper_mlp", "bogus"]
    with pytest.raises(ConfigError, match=r"'selectors\.learned'.*bogus"):
        validate_config(config)


def test_no_rule_or_script_names_a_selector():
    """The workflow loops over the registry: no selector's name appears in a rule file or a
    script (comments aside)."""
    names = [n for n in registry.LEARNED_SELECTORS if n not in ("mlp", "logistic", "gbm")]
    found = []
    for path in sorted((REPO / "workflow").rglob("*")):
        if path.suffix not in (".smk", ".py"):
            continue
        for number, line in enumerate(path.read_text().splitlines(), start=1):
            code = line.split("#", 1)[0]
            found += [f"{path.relative_to(REPO)}:{number}: {name}" for name in names
                      if f'"{name}"' in code or f"'{name}'" in code]
    assert not found, "\n".join(found)
