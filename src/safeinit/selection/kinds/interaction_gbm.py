"""``interaction_gbm``: histogram gradient boosting (``selectors.interaction_gbm``) on the
interaction features of :mod:`safeinit.features.interaction`, trained on the training shards;
scored online by the compiled ensemble of :mod:`safeinit.models.tree_scoring`."""

from safeinit.features.interaction import InteractionParams
from safeinit.models.base import hist_gradient_boosting_baseline
from safeinit.selection.selector_kind import SelectorKind
from safeinit.selection.selectors import FeatureModelSelector, interaction_feature_map


def build(context):
    gbm = context.selectors["interaction_gbm"]
    model = hist_gradient_boosting_baseline(max_iter=int(gbm["max_iter"]),
                                            learning_rate=float(gbm["learning_rate"]),
                                            max_leaf_nodes=int(gbm["max_leaf_nodes"]),
                                            l2_regularization=float(gbm["l2_regularization"]),
                                            random_state=context.random_state)
    params = InteractionParams.from_config(context.selectors["interaction"],
                                           context.setting["speed"],
                                           context.setting["danger_radius"],
                                           context.conflict_level)
    return FeatureModelSelector("interaction_gbm", model, interaction_feature_map(params),
                                grid=context.grid)


KINDS = (SelectorKind(
    name="interaction_gbm", data="runs", seed_index=4, build=build, suffix=".skops",
    sections=("interaction", "interaction_gbm"),
    summary="gradient boosting on the interaction features"),)
