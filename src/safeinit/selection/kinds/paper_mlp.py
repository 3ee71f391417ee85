"""``paper_mlp``: the paper's network (``training.mlp``, the width of its N) on the paper-literal
feature map (``selectors.paper_mlp``: twelve o'clock reference, raw heading), trained on the
training shards."""

from safeinit.models.kinds import make_model
from safeinit.selection.selector_kind import SelectorKind
from safeinit.selection.selectors import FeatureModelSelector, paper_feature_map


def build(context):
    # the network of training.mlp (width per N, validation_fraction of training)
    model = make_model("mlp", context.n, context.training, context.random_state)
    return FeatureModelSelector("paper_mlp", model, paper_feature_map(context.selectors["paper_mlp"]))


KINDS = (SelectorKind(
    name="paper_mlp", data="runs", seed_index=0, build=build, suffix=".pt",
    sections=("paper_mlp",), uses_training_mlp=True,
    summary="the paper's network on the paper-literal feature map"),)
