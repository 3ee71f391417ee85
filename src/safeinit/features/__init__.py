"""Features of a start set: the paper's map (``paper_map``), the pairwise interaction features
from the value grid (``interaction``) and the set network's per-vehicle and per-pair features
(``set_features``).

Imports: ``core``, ``reach``, ``sim``.
"""

from safeinit.core.lazy import lazy_exports

__getattr__, __dir__, __all__ = lazy_exports(__name__, {
    "feature_names": "paper_map", "feature_vector": "paper_map",
    "InteractionParams": "interaction", "interaction_features": "interaction",
    "interaction_feature_names": "interaction",
    "SetFeatureParams": "set_features", "set_features": "set_features",
    "set_feature_matrix": "set_features", "set_feature_names": "set_features",
})
