"""``set_net``: the permutation-invariant network of :mod:`safeinit.models.set_network`
(``selectors.set_net``) on per-vehicle and per-pair features, trained with a ranking loss on the
scene-grouped data of :mod:`safeinit.datasets.scene_shards` (``selectors.scenes``)."""

from safeinit.selection.scene_training import fit_set_selector, make_set_selector
from safeinit.selection.selector_kind import SelectorKind


def build(context):
    from safeinit.features.set_features import SetFeatureParams  # lazy: numba

    features = SetFeatureParams.from_config(context.selectors["interaction"],
                                            context.setting["speed"],
                                            context.setting["danger_radius"])
    return make_set_selector(context.selectors["set_net"], features, context.grid,
                             context.random_state, torch_threads=context.torch_threads)


KINDS = (SelectorKind(
    name="set_net", data="scenes", seed_index=5, build=build, suffix=".pt",
    sections=("interaction", "set_net"), fit=fit_set_selector, priority=15,
    summary="the permutation-invariant network trained on the scene data"),)
