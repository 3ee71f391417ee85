"""``mlp``, ``logistic``, ``gbm``: the models of ``training.models`` on the configured feature map
(``features``), the very files the rules ``train_<model>`` write: nothing is retrained."""

from functools import partial

from safeinit.models.kinds import make_model
from safeinit.selection.selector_kind import SelectorKind
from safeinit.selection.selectors import FeatureModelSelector


def feature_map(features) -> dict:
    """The ``ccw`` feature map of the config's ``features`` section."""
    return {"map": "ccw", "reference": features["reference"],
            "heading_encoding": features["heading_encoding"]}


def build(name, context, model=None):
    """Unfitted (``make_model``), or around the fitted ``model`` of the rule ``train_<model>``."""
    if model is None:
        model = make_model(name, context.n, context.training, context.random_state)
    return FeatureModelSelector(name, model, feature_map(context.features))


KINDS = tuple(SelectorKind(name=name, data="model", seed_index=index, build=partial(build, name),
                           summary=f"the {name} of training.models")
              for index, name in ((1, "mlp"), (2, "logistic"), (3, "gbm")))
