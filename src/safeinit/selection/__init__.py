"""Choosing a start set among candidates: the choice rules (``choice``), the configured selectors
and their training (``selectors``, ``scene_training``) and the online API (``online_api``).

Imports: ``core``, ``reach``, ``sim``, ``datasets``, ``features``, ``models``, ``tracking``.
"""

from safeinit.core.lazy import lazy_exports

__getattr__, __dir__, __all__ = lazy_exports(__name__, {
    "choose_learned": "choice", "oracle_choice": "choice",
    "REGISTRY": "registry", "SelectorSpec": "registry", "kind": "registry",
    "build_selector": "registry", "fitted_selector": "registry", "selector_config": "registry",
    "selector_seed": "registry",
    "SelectorKind": "selector_kind", "SelectorContext": "selector_kind",
    "FeatureModelSelector": "selectors", "fit_selector": "selectors", "load_selector": "selectors",
    "save_selector": "selectors", "choose": "selectors",
    "fit_set_selector": "scene_training", "split_scenes": "scene_training",
    "within_scene_report": "scene_training", "fit_any_n_selector": "scene_training",
    "make_any_n_selector": "scene_training",
    "choose_starts": "online_api", "load_file_selector": "online_api",
    "load_registered_selector": "online_api", "SceneError": "online_api",
    "SelectorNotFound": "online_api",
})
