"""Classifiers of run success and their files: the scikit-learn baselines and metrics
(:mod:`~safeinit.models.base`), the paper's MLP (:mod:`~safeinit.models.mlp`), the set network
(:mod:`~safeinit.models.set_network`, its compiled scorer :mod:`~safeinit.models.set_scoring`),
compiled tree ensembles (:mod:`~safeinit.models.tree_scoring`), and building, saving and loading
by kind (:mod:`~safeinit.models.kinds`).

Imports: ``core``, ``reach``, ``datasets``, ``features`` (see ``docs/ARCHITECTURE.md``).
"""

from safeinit.core.lazy import lazy_exports

# Every name is read from its module on first use (safeinit.core.lazy): a process that
# touches no network does not import torch. The names stay importable from here (an older
# safeinit logged StandardizedNetwork to MLflow as safeinit.models.StandardizedNetwork;
# pickles look it up by that name).
__getattr__, __dir__, __all__ = lazy_exports(__name__, {
    "MODEL_KINDS": "base", "MODEL_FILE_SUFFIXES": "base", "MLP_FILE_FORMAT": "base",
    "SKLEARN_FILE_FORMAT": "base", "SKOPS_CHECKSUM_PREFIX": "base", "SKOPS_TRUSTED_TYPES": "base",
    "LOGISTIC_STEPS": "base", "ModelFileError": "base", "train_val_split": "base",
    "validation_split": "base", "classification_metrics": "base", "MLP_FILE_PARAMS": "base",
    "logistic_baseline": "base", "gradient_boosting_baseline": "base",
    "hist_gradient_boosting_baseline": "base", "model_kind": "base", "loss_history": "base",
    "fit_on_split": "base", "SavedModel": "base", "model_file_config": "base",
    "deterministic_skops": "base",
    "make_model": "kinds", "save_model": "kinds", "read_model_file": "kinds",
    "load_model": "kinds",
    "TorchMLPClassifier": "mlp", "StandardizedNetwork": "mlp", "predict_with_network": "mlp",
    "mlp_checksum": "mlp", "save_mlp": "mlp", "load_mlp": "mlp",
    "torch_determinism": "torch_common",
    "SetNetworkRanker": "set_network",
    "train_classifier": "training",
})
