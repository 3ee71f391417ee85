"""Fast online scoring of a fitted ``HistGradientBoostingClassifier`` (the selector ``interaction_gbm``).

scikit-learn predicts a histogram-boosting ensemble tree by tree from Python (one compiled call
and one OpenMP region per tree): 16.6 ms for 200 trees of 15 leaves on a cell of 2000 candidates
here, against 11.3 ms for the kernel below (``python benchmarks/run.py selector_online``). :func:`compile_ensemble` copies the trees' node arrays once into flat arrays and
:func:`predict_p1` walks all trees of all rows in one numba kernel with exactly scikit-learn's
arithmetic: the raw score starts at the baseline and adds each tree's leaf value in tree order
(a NaN feature goes to the side ``missing_go_to_left`` says, otherwise left when ``x <=
num_threshold``), then ``p = expit(raw)`` (``scipy.special.expit``, as scikit-learn's binomial
loss). The probabilities are therefore bit-identical to ``predict_proba(X)[:, 1]``
(``tests/selection/test_online_api.py::test_compiled_ensemble_is_bit_identical_to_scikit_learn``).
Numerical splits only (the selector's features are all numerical): a categorical split is refused.
"""

from __future__ import annotations

import io
import json
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numba import njit

from safeinit.models.base import SKLEARN_FILE_FORMAT, ModelFileError, _check_skops_checksum


@dataclass(frozen=True)
class CompiledEnsemble:
    """Flat node arrays of every tree: tree ``t`` owns nodes ``offsets[t]:offsets[t + 1]``, its
    root first (child indices absolute), plus the baseline raw score and the input width."""

    feature: np.ndarray      # int32[nodes]
    threshold: np.ndarray    # float64[nodes]
    left: np.ndarray         # int32[nodes]
    right: np.ndarray        # int32[nodes]
    missing_left: np.ndarray  # bool[nodes]
    is_leaf: np.ndarray      # bool[nodes]
    value: np.ndarray        # float64[nodes]
    offsets: np.ndarray      # int64[trees + 1]
    baseline: float
    n_features: int


def compile_ensemble(estimator) -> CompiledEnsemble:
    """Flatten a fitted binary ``HistGradientBoostingClassifier``'s trees."""
    predictors = [tree for iteration in estimator._predictors for tree in iteration]
    if getattr(estimator, "n_trees_per_iteration_", 1) != 1:
        raise ValueError("only a binary classifier (one tree per iteration) can be compiled")
    return ensemble_of_nodes([p.nodes for p in predictors], estimator._baseline_prediction,
                             estimator.n_features_in_)


def ensemble_of_nodes(nodes, baseline, n_features: int) -> CompiledEnsemble:
    """The :class:`CompiledEnsemble` of the trees' node arrays ``nodes`` (scikit-learn's
    ``TreePredictor.nodes``, in tree order), the baseline raw score and the input width."""
    if any(bool(n["is_categorical"].any()) for n in nodes):
        raise ValueError("categorical splits are not supported by the compiled ensemble")
    sizes = np.array([len(n) for n in nodes], dtype=np.int64)
    offsets = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
    allnodes = np.concatenate(nodes) if nodes else np.zeros(0, dtype=np.float64)
    baseline = np.asarray(baseline, dtype=np.float64).reshape(-1)
    tree_of_node = np.repeat(offsets[:-1], sizes)  # children become absolute node indices
    return CompiledEnsemble(
        feature=np.ascontiguousarray(allnodes["feature_idx"], dtype=np.int32),
        threshold=np.ascontiguousarray(allnodes["num_threshold"], dtype=np.float64),
        left=np.ascontiguousarray(allnodes["left"].astype(np.int64) + tree_of_node, dtype=np.int32),
        right=np.ascontiguousarray(allnodes["right"].astype(np.int64) + tree_of_node, dtype=np.int32),
        missing_left=np.ascontiguousarray(allnodes["missing_go_to_left"], dtype=np.bool_),
        is_leaf=np.ascontiguousarray(allnodes["is_leaf"], dtype=np.bool_),
        value=np.ascontiguousarray(allnodes["value"], dtype=np.float64),
        offsets=offsets, baseline=float(baseline[0]),
        n_features=int(n_features))


class CompiledClassifier:
    """A binary histogram-boosting classifier as its :class:`CompiledEnsemble` only: what
    scoring needs, read from its ``.skops`` file without scikit-learn or skops
    (:func:`read_ensemble_file`). ``predict_proba`` gives the bits of the estimator's."""

    classes_ = np.array([0, 1])

    def __init__(self, ensemble: CompiledEnsemble):
        self.ensemble = ensemble
        self.n_features_in_ = ensemble.n_features

    def predict_proba(self, X) -> np.ndarray:
        p1 = predict_p1(self.ensemble, X)
        return np.stack([1.0 - p1, p1], axis=1)


#: the estimator a .skops file must hold for :func:`read_ensemble_file`, and its trees' class
_HGB = ("sklearn.ensemble._hist_gradient_boosting.gradient_boosting",
        "HistGradientBoostingClassifier")
_TREE = ("sklearn.ensemble._hist_gradient_boosting.predictor", "TreePredictor")


def read_ensemble_file(path) -> CompiledClassifier | None:
    """The :class:`CompiledClassifier` of a ``.skops`` model file (``safeinit.models.save_model``)
    that holds a binary ``HistGradientBoostingClassifier``, read from the file's JSON schema and
    ``.npy`` members with numpy alone (no pickle, no scikit-learn: an online call does not pay
    seconds for importing them); None for a file of another estimator. The file's checksum is
    verified first; ``ModelFileError`` (naming the file) for a damaged or inconsistent one."""
    path = Path(path)
    _check_skops_checksum(path)

    def node_content(node, expected_class=None):
        if expected_class and (node["__module__"], node["__class__"]) != expected_class:
            raise TypeError(f"{node['__module__']}.{node['__class__']} where "
                            f"{'.'.join(expected_class)} was expected")
        return node["content"]

    try:
        with zipfile.ZipFile(path) as archive:
            def array(node):
                if node["__loader__"] != "NdArrayNode" or node.get("type") != "numpy":
                    raise TypeError(f"{node['__class__']} is not a numpy array")
                return np.load(io.BytesIO(archive.read(node["file"])), allow_pickle=False)

            def value(node):
                if node["__loader__"] != "JsonNode":
                    raise TypeError(f"{node['__class__']} is not a plain value")
                return json.loads(node["content"])

            payload = node_content(json.loads(archive.read("schema.json")),
                                   ("builtins", "dict"))
            if value(payload["format"]) != SKLEARN_FILE_FORMAT:
                raise ValueError(f"not a {SKLEARN_FILE_FORMAT} model file")
            estimator = payload["estimator"]
            if (estimator["__module__"], estimator["__class__"]) != _HGB:
                return None
            state = node_content(node_content(estimator), ("builtins", "dict"))
            if value(state["n_trees_per_iteration_"]) != 1 or \
                    array(state["classes_"]).tolist() != [0, 1]:
                raise ValueError("not a binary classifier of 0/1 labels")
            nodes = [array(node_content(node_content(tree, _TREE), ("builtins", "dict"))["nodes"])
                     for iteration in node_content(state["_predictors"], ("builtins", "list"))
                     for tree in node_content(iteration, ("builtins", "list"))]
            ensemble = ensemble_of_nodes(nodes, array(state["_baseline_prediction"]),
                                         value(state["n_features_in_"]))
    except ModelFileError:
        raise
    except (KeyError, TypeError, ValueError, AttributeError, IndexError, OSError,
            zipfile.BadZipFile) as error:
        raise ModelFileError(path, f"inconsistent content ({type(error).__name__}: {error})") \
            from None
    return CompiledClassifier(ensemble)


@njit(cache=True)
def _raw_scores(X, nodes, baseline, out):
    # nodes: the CompiledEnsemble's node arrays (feature, threshold, left, right, missing_left,
    # is_leaf, value) and tree offsets, as one tuple
    feature, threshold, left, right, missing_left, is_leaf, value, offsets = nodes
    # tree by tree (its nodes stay in cache), adding to every row's sum in tree order as
    # scikit-learn does; child indices are absolute (compile_ensemble)
    n_trees = offsets.shape[0] - 1
    for r in range(X.shape[0]):
        out[r] = 0.0
        out[r] += baseline
    for t in range(n_trees):
        root = offsets[t]
        for r in range(X.shape[0]):
            k = root
            while not is_leaf[k]:
                x = X[r, feature[k]]
                if np.isnan(x):
                    go_left = missing_left[k]
                else:
                    go_left = x <= threshold[k]
                k = left[k] if go_left else right[k]
            out[r] += value[k]


def predict_p1(ensemble: CompiledEnsemble, X) -> np.ndarray:
    """Predicted probability of class 1, ``p[n]``, of feature rows ``X[n, d]``."""
    from scipy.special import expit

    X = np.ascontiguousarray(X, dtype=np.float64)
    if X.ndim != 2 or X.shape[1] != ensemble.n_features:
        raise ValueError(f"X must have shape [n, {ensemble.n_features}], got {X.shape}")
    raw = np.empty(X.shape[0])
    e = ensemble
    _raw_scores(X, (e.feature, e.threshold, e.left, e.right, e.missing_left, e.is_leaf, e.value,
                    e.offsets), e.baseline, raw)
    return expit(raw)
