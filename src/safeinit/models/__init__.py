"""Classifiers of run success and their files: the scikit-learn baselines and metrics
(:mod:`~safeinit.models.base`), the paper's MLP (:mod:`~safeinit.models.mlp`), the set network
(:mod:`~safeinit.models.set_network`, its compiled scorer :mod:`~safeinit.models.set_scoring`),
compiled tree ensembles (:mod:`~safeinit.models.tree_scoring`), and building, saving and loading
by kind (:mod:`~safeinit.models.kinds`).

Imports: ``core``, ``reach``, ``datasets``, ``features`` (see ``docs/ARCHITECTURE.md``).
"""

from safeinit.models.base import (MODEL_KINDS, MODEL_FILE_SUFFIXES, MLP_FILE_FORMAT,
                                  SKLEARN_FILE_FORMAT, SKOPS_CHECKSUM_PREFIX, SKOPS_TRUSTED_TYPES,
                                  LOGISTIC_STEPS, ModelFileError, train_val_split,
                                  validation_split, classification_metrics, MLP_FILE_PARAMS,
                                  logistic_baseline, gradient_boosting_baseline,
                                  hist_gradient_boosting_baseline, model_kind, loss_history,
                                  fit_on_split, SavedModel, model_file_config, deterministic_skops)
from safeinit.models.kinds import (make_model, save_model, read_model_file, load_model)

__all__ = ['MODEL_KINDS', 'MODEL_FILE_SUFFIXES', 'MLP_FILE_FORMAT', 'SKLEARN_FILE_FORMAT',
           'SKOPS_CHECKSUM_PREFIX', 'SKOPS_TRUSTED_TYPES', 'LOGISTIC_STEPS', 'ModelFileError',
           'train_val_split', 'validation_split', 'classification_metrics', 'MLP_FILE_PARAMS',
           'logistic_baseline', 'gradient_boosting_baseline', 'hist_gradient_boosting_baseline',
           'model_kind', 'loss_history', 'fit_on_split', 'SavedModel', 'model_file_config',
           'deterministic_skops', 'make_model', 'save_model', 'read_model_file', 'load_model',
           'TorchMLPClassifier', 'StandardizedNetwork', 'torch_determinism',
           'predict_with_network', 'mlp_checksum', 'save_mlp', 'load_mlp']

# The torch network lives in safeinit.models.mlp, imported on first use, so that a process that
# touches no network (the baselines' training, the tables) does not pay for importing torch.
# Its names stay importable from here (an older safeinit logged StandardizedNetwork to MLflow as
# safeinit.models.StandardizedNetwork; pickles look it up by that name).
_TORCH_NAMES = ("TorchMLPClassifier", "StandardizedNetwork", "torch_determinism",
                "predict_with_network", "mlp_checksum", "save_mlp", "load_mlp")


def __getattr__(name):
    if name in _TORCH_NAMES:
        from safeinit.models import mlp  # lazy: torch

        return getattr(mlp, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
