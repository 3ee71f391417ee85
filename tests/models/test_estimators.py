"""The classifiers are scikit-learn estimators: estimator checks, clone, grid search, calibration,
labels; the split inside ``fit`` reproduces the old explicit split; files of the old API load.

scikit-learn's estimator checks (``parametrize_with_checks``, scikit-learn 1.9):

- ``TorchMLPClassifier``: every check runs and passes (fast tier, about 3 s), except
  ``check_array_api_input``, which scikit-learn itself skips unless ``SCIPY_ARRAY_API=1`` (the
  network takes numpy input only).
- the baselines (scikit-learn's own ``Pipeline`` and ``GradientBoostingClassifier``, slow tier,
  about 10 s): all checks, with the failures scikit-learn's own test suite expects of these classes
  (``sklearn/utils/_test_common/instance_generator.py``) marked xfail (strict): the ``Pipeline``
  fits its ``steps`` in place (``check_dont_overwrite_parameters``,
  ``check_estimators_overwrite_params``); gradient boosting's ``sample_weight`` is not exactly
  equivalent to repeating rows (``check_sample_weight_equivalence_on_dense_data`` /
  ``_on_sparse_data``: non-strict, met within tolerance on some CPUs; the pipeline never passes
  sample weights).
"""

from pathlib import Path

import numpy as np
import pytest
import torch
from sklearn.base import clone
from sklearn.calibration import CalibratedClassifierCV
from sklearn.model_selection import GridSearchCV
from sklearn.utils.estimator_checks import parametrize_with_checks

from safeinit import models

OLD_MODELS = Path(__file__).parents[1] / "data" / "old_models"


def small_network(**params):
    return models.TorchMLPClassifier(**{"hidden_units": 4, "epochs": 5, "learning_rate": 0.1,
                                        "batch_size": 32, **params})


def all_kinds():
    """One small unfitted model of each kind, as make_model builds them."""
    return {"mlp": small_network(), "logistic": models.logistic_baseline(),
            "gbm": models.gradient_boosting_baseline(n_estimators=5, max_depth=2)}


def tiny_data(n=160, seed=0):
    rng = np.random.default_rng(seed)
    X = rng.normal(size=(n, 4)) * np.array([1.0, 2.0, 0.5, 3.0])
    y = (X[:, 0] + 0.5 * X[:, 1] + rng.normal(scale=0.3, size=n) > 0).astype(np.int64)
    return X, y


@parametrize_with_checks([small_network()])
def test_network_passes_the_estimator_checks(estimator, check):
    check(estimator)


BASELINE_EXPECTED_FAILURES = {
    "Pipeline": {
        "check_dont_overwrite_parameters": "Pipeline fits its steps in place (scikit-learn xfails "
                                           "this for Pipeline)",
        "check_estimators_overwrite_params": "Pipeline fits its steps in place (scikit-learn "
                                             "xfails this for Pipeline)"},
}
# scikit-learn xfails these for gradient boosting: sample_weight is not exactly equivalent to
# repeating rows. Whether the check's tolerance is met comes down to rounding: it failed on the
# AVX-512 machine the committed tables were made on and passes on an AMD EPYC (AVX2), so it is
# an expected failure that may pass (the pipeline never passes sample weights)
MAY_PASS = {("GradientBoostingClassifier", "check_sample_weight_equivalence_on_dense_data"),
            ("GradientBoostingClassifier", "check_sample_weight_equivalence_on_sparse_data")}


@pytest.mark.slow  # about 10 s: scikit-learn's own classes in our configuration
@parametrize_with_checks([all_kinds()["logistic"], all_kinds()["gbm"]],
                         expected_failed_checks=lambda est: BASELINE_EXPECTED_FAILURES.get(
                             type(est).__name__, {}), xfail_strict=True)
def test_baselines_pass_the_estimator_checks(estimator, check, request):
    name = getattr(check, "func", check).__name__
    if (type(estimator).__name__, name) in MAY_PASS:
        request.node.add_marker(pytest.mark.xfail(
            reason="sample_weight is not exactly equivalent to repeating rows (scikit-learn "
                   "xfails it); met on some CPUs", strict=False))
    check(estimator)


def test_init_only_stores_and_fit_validates():
    odd = models.TorchMLPClassifier(hidden_units="wide", validation_fraction=2.0, random_state=None)
    assert odd.get_params()["hidden_units"] == "wide"  # stored as given
    X, y = tiny_data()
    with pytest.raises(ValueError, match="hidden_units"):
        odd.fit(X, y)
    with pytest.raises(ValueError, match="validation_fraction"):
        small_network(validation_fraction=1.0).fit(X, y)
    with pytest.raises(ValueError, match="random_state"):
        small_network(random_state=None).fit(X, y)
    with pytest.raises(ValueError, match="Only binary classification"):
        small_network().fit(X, y % 3 + (X[:, 0] > 1))


@pytest.mark.parametrize("kind", models.MODEL_KINDS)
def test_clone_and_params_round_trip(kind):
    model = all_kinds()[kind]
    twin = clone(model)
    assert twin is not model and twin.get_params(deep=False).keys() == \
        model.get_params(deep=False).keys()
    assert repr(twin) == repr(model)
    key = {"mlp": "hidden_units", "logistic": "logistic__C", "gbm": "max_depth"}[kind]
    twin.set_params(**{key: 3})
    assert twin.get_params()[key] == 3 and model.get_params()[key] != 3
    X, y = tiny_data()
    fitted = clone(model).fit(X, y)
    # clone of a fitted model is unfitted, with the same parameters
    assert clone(fitted).get_params(deep=False).keys() == fitted.get_params(deep=False).keys()
    assert not hasattr(clone(fitted), "classes_")
    np.testing.assert_array_equal(clone(model).fit(X, y).predict_proba(X), fitted.predict_proba(X))


@pytest.mark.parametrize("kind", models.MODEL_KINDS)
def test_grid_search_and_calibration_work(kind):
    model = all_kinds()[kind]
    X, y = tiny_data()
    grid = {"mlp": {"hidden_units": [2, 4]}, "logistic": {"logistic__C": [0.1, 1.0]},
            "gbm": {"max_depth": [1, 2]}}[kind]
    search = GridSearchCV(model, grid, cv=2, scoring="roc_auc").fit(X, y)
    assert len(search.cv_results_["params"]) == 2
    assert search.best_estimator_.predict_proba(X).shape == (len(y), 2)
    assert search.best_score_ > 0.7
    calibrated = CalibratedClassifierCV(model, cv=2, method="sigmoid").fit(X, y)
    proba = calibrated.predict_proba(X)
    assert list(calibrated.classes_) == [0, 1] and proba.shape == (len(y), 2)
    np.testing.assert_allclose(proba.sum(axis=1), 1.0)
    assert models.classification_metrics(y, proba)["auc"] > 0.8


def test_network_labels_follow_scikit_learn():
    X, y = tiny_data()
    numeric = small_network().fit(X, y)
    names = np.where(y == 1, "success", "failure")
    named = small_network().fit(X, names)
    assert list(named.classes_) == ["failure", "success"] and list(numeric.classes_) == [0, 1]
    # the same encoding: "success" sorts after "failure" as 1 after 0, so the same network
    np.testing.assert_array_equal(named.predict_proba(X), numeric.predict_proba(X))
    np.testing.assert_array_equal(named.predict(X), np.where(numeric.predict(X) == 1, "success",
                                                             "failure"))
    flipped_labels = np.where(y == 1, "a", "b")  # success is now classes_[0]
    flipped = small_network().fit(X, flipped_labels)
    assert list(flipped.classes_) == ["a", "b"]
    np.testing.assert_array_equal(flipped.predict(X),
                                  np.where(flipped.predict_proba(X)[:, 1] > 0.5, "b", "a"))
    assert flipped.score(X, flipped_labels) > 0.8
    decision = numeric.decision_function(X)
    np.testing.assert_array_equal(numeric.predict(X), (decision > 0).astype(int))
    np.testing.assert_allclose(numeric.predict_proba(X)[:, 1], 1 / (1 + np.exp(-decision)),
                               rtol=1e-5)
    with pytest.raises(ValueError, match="0/1 labels"):
        models.save_model(named, "named.pt")


def test_split_inside_fit_is_the_explicit_split(tmp_path):
    """fit(X, y) with validation_fraction trains on exactly the rows validation_split gives:
    the same weights as a fit on those rows alone, the validation loss on the held-out rows."""
    X, y = tiny_data(200, seed=2)
    inside = small_network(validation_fraction=0.25, random_state=5).fit(X, y)
    train, val = models.validation_split(len(y), 0.25, 5)
    assert len(val) == 50 and len(np.intersect1d(train, val)) == 0
    alone = small_network(random_state=5).fit(X[train], y[train])
    first, second = inside.torch_module().state_dict(), alone.torch_module().state_dict()
    assert all(torch.equal(first[name], second[name]) for name in first)
    assert inside.loss_curve_ == alone.loss_curve_ and alone.validation_loss_curve_ == []
    network = inside.torch_module()
    with torch.no_grad():
        logits = network.logits(network.standardize(torch.as_tensor(X[val], dtype=torch.float32)))
        val_loss = float(torch.nn.BCEWithLogitsLoss()(logits, torch.as_tensor(
            y[val], dtype=torch.float32)))
    assert inside.validation_loss_curve_[-1] == val_loss
    assert models.fit_on_split(small_network(validation_fraction=0.25, random_state=5), X, y,
                               train, val) == models.loss_history(inside)
    with pytest.raises(ValueError, match="other rows"):
        models.fit_on_split(small_network(validation_fraction=0.2, random_state=5), X, y,
                            train, val)


def _old_model_data():
    """The data tests/data/old_models/generate.py trained on (same code)."""
    rng = np.random.default_rng(11)
    X = rng.normal(size=(260, 6)) * np.array([1.0, 3.0, 0.5, 2.0, 1.0, 5.0]) + 1.0
    y = (X[:, 0] - 0.3 * X[:, 1] + rng.normal(scale=0.5, size=260) > 0.8).astype(np.int64)
    return X[:240], y[:240], X[240:]


OLD_SEED = 21


def test_files_of_the_old_api_load_and_predict_as_before():
    expected = np.load(OLD_MODELS / "probe_proba.npz")
    _, _, probe = _old_model_data()
    for kind in models.MODEL_KINDS:
        saved = models.read_model_file(OLD_MODELS / f"{kind}{models.MODEL_FILE_SUFFIXES[kind]}")
        assert saved.kind == kind == models.model_kind(saved.model)
        assert [record["epoch"] for record in saved.history] == (
            list(range(1, 7)) if kind == "mlp" else [1])
        assert all("val_loss" in record for record in saved.history)
        if kind == "logistic":  # numpy's BLAS computes X @ coef
            np.testing.assert_allclose(saved.model.predict_proba(probe), expected[kind],
                                       rtol=1e-12)
        elif kind == "mlp":  # MKL's sums then, safeinit.models.fixed_order's now: float32 rounding
            np.testing.assert_allclose(saved.model.predict_proba(probe), expected[kind],
                                       rtol=1e-6)
        else:
            np.testing.assert_array_equal(saved.model.predict_proba(probe), expected[kind])


def test_retraining_with_the_new_api_rewrites_the_old_files(tmp_path):
    """The old files were trained by the old API (explicit split passed to fit); the new one
    (split inside fit / fit_on_split, history from loss_history) gives the same bytes: same
    rows, same weights, same history, same file layout. The MLP was trained with MKL's sums
    then (safeinit.models.fixed_order's now): its file keeps the layout and the configuration, its
    weights agree to float32 rounding after six epochs (tests/core/test_portable.py holds the
    MLP file of the current training path)."""
    X, y, _ = _old_model_data()
    train, val = models.validation_split(len(y), 0.2, OLD_SEED)
    new = {"mlp": models.TorchMLPClassifier(hidden_units=5, epochs=6, batch_size=32,
                                            validation_fraction=0.2, random_state=OLD_SEED),
           "logistic": models.logistic_baseline(C=0.5, random_state=OLD_SEED),
           "gbm": models.gradient_boosting_baseline(n_estimators=3, max_depth=2,
                                                    random_state=OLD_SEED)}
    for kind, model in new.items():
        history = models.fit_on_split(model, X, y, train, val)
        suffix = models.MODEL_FILE_SUFFIXES[kind]
        path = models.save_model(model, tmp_path / f"{kind}{suffix}", history=history)
        old = models.read_model_file(OLD_MODELS / f"{kind}{suffix}")
        if kind == "logistic":  # lbfgs runs on numpy's BLAS (not pinned): equal here, close anywhere
            np.testing.assert_allclose(model.predict_proba(X), old.model.predict_proba(X),
                                       rtol=1e-10)
            assert models.read_model_file(path).config == old.config
        elif kind == "mlp":
            retrained = models.read_model_file(path)
            assert retrained.config == old.config
            assert [r["epoch"] for r in retrained.history] == [r["epoch"] for r in old.history]
            for name, tensor in model.torch_module().state_dict().items():
                np.testing.assert_allclose(tensor.numpy(),
                                           old.model.torch_module().state_dict()[name].numpy(),
                                           rtol=1e-4, atol=1e-5, err_msg=name)
        else:
            assert path.read_bytes() == (OLD_MODELS / f"{kind}{suffix}").read_bytes(), kind


def test_paper_selector_network_holds_out_the_selector_split():
    """The registry's paper_mlp is make_model's network: fit_selector's split is the one its fit
    draws, and the history it records is the network's loss curves."""
    from safeinit.selection.registry import DEFAULTS, SelectorContext, build_selector
    from safeinit.selection.selectors import fit_selector

    rng = np.random.default_rng(3)
    states = np.concatenate([rng.uniform(-30, 30, size=(120, 3, 2)),
                             rng.uniform(-np.pi, np.pi, size=(120, 3, 1))], axis=2)
    goals = rng.uniform(-30, 30, size=(120, 3, 2))
    labels = (states[:, 0, 0] > 0).astype(int)
    training = {"validation_fraction": 0.25,
                "mlp": {"hidden_units": {"3": 4}, "learning_rate": 0.05, "epochs": 3,
                        "batch_size": 32, "torch_threads": 1}}
    selector = build_selector("paper_mlp", SelectorContext(n=3, random_state=8, training=training,
                                                           selectors=DEFAULTS))
    assert isinstance(selector.model, models.TorchMLPClassifier)
    assert selector.model.validation_fraction == 0.25
    report = fit_selector(selector, states, goals, labels, 0.25, 8)
    assert report["dataset"]["validation_size"] == 30
    assert selector.history == models.loss_history(selector.model)
    assert len(selector.model.validation_loss_curve_) == 3
