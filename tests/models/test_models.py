"""Classifiers: learning a known rule, bit-identical retrain, safe save/load, baselines.

scikit-learn conformance (clone, grid search, calibration, estimator checks) and the old files:
tests/models/test_estimators.py."""

from pathlib import Path

import numpy as np
import pytest
import torch
import yaml

from safeinit import models

CONFIG = yaml.safe_load((Path(__file__).parents[2] / "config.yaml").read_text())


def known_rule_data(n_rows=1500, n_features=20, seed=0):
    """Features on different scales and offsets; success iff a fixed linear rule is positive."""
    rng = np.random.default_rng(seed)
    X = rng.normal(size=(n_rows, n_features)) * np.linspace(0.5, 10, n_features) + 3.0
    z = (X[:, 0] - 3.0) / 0.5 - (X[:, 5] - 3.0) / 2.5 + 0.5 * (X[:, 10] - 3.0) / 5.5
    y = (z > 0).astype(int)
    return X, y


SEED = 3


@pytest.fixture(scope="module")
def data():
    """All rows and the split that ``validation_fraction=0.2, random_state=SEED`` holds out:
    ``(X, y, X_train, y_train, X_val, y_val)``."""
    X, y = known_rule_data()
    train, val = models.validation_split(len(y), 0.2, SEED)
    return X, y, X[train], y[train], X[val], y[val]


def mlp(**params):
    return models.TorchMLPClassifier(**{"hidden_units": 10, "epochs": 25,
                                        "validation_fraction": 0.2, "random_state": SEED,
                                        **params})


@pytest.fixture(scope="module")
def fitted_mlp(data):
    X, y = data[:2]
    return mlp().fit(X, y)


def test_mlp_learns_known_rule(fitted_mlp, data):
    X_val, y_val = data[4:]
    proba = fitted_mlp.predict_proba(X_val)
    assert proba.shape == (len(y_val), 2)
    np.testing.assert_allclose(proba.sum(axis=1), 1.0)
    metrics = models.classification_metrics(y_val, proba)
    assert metrics["auc"] > 0.95
    history = models.loss_history(fitted_mlp)
    assert [record["epoch"] for record in history] == list(range(1, 26))
    assert fitted_mlp.n_iter_ == 25 and len(fitted_mlp.validation_loss_curve_) == 25
    assert history[-1]["train_loss"] < history[0]["train_loss"]
    # the validation loss is measured on exactly the held-out rows
    assert history[-1]["val_loss"] == pytest.approx(metrics["log_loss"], rel=1e-4)


def test_retrain_is_bit_identical_and_seed_matters(fitted_mlp, data):
    X, y = data[:2]
    again = mlp().fit(X, y)
    other = mlp(random_state=4).fit(X, y)
    first, second = fitted_mlp.torch_module().state_dict(), again.torch_module().state_dict()
    assert all(torch.equal(first[name], second[name]) for name in first)
    assert not torch.equal(first["hidden.weight"], other.torch_module().state_dict()["hidden.weight"])
    assert again.loss_curve_ == fitted_mlp.loss_curve_
    assert again.validation_loss_curve_ == fitted_mlp.validation_loss_curve_


def test_fit_leaves_torch_global_state_alone(data):
    X, y = data[:2]
    rng_state, threads = torch.random.get_rng_state(), torch.get_num_threads()
    deterministic = torch.are_deterministic_algorithms_enabled()
    models.TorchMLPClassifier(hidden_units=4, epochs=1, torch_threads=1, random_state=0).fit(X, y)
    assert torch.equal(rng_state, torch.random.get_rng_state())
    assert torch.get_num_threads() == threads
    assert torch.are_deterministic_algorithms_enabled() == deterministic


def test_mlp_save_load_round_trip(fitted_mlp, data, tmp_path):
    X_val = data[4]
    path = models.save_model(fitted_mlp, tmp_path / "sub" / "mlp.pt")
    assert sorted(p.name for p in path.parent.iterdir()) == ["mlp.pt"]  # no temp file left
    saved = models.read_model_file(path)
    loaded = saved.model
    assert saved.kind == "mlp" and saved.history == models.loss_history(fitted_mlp)
    np.testing.assert_array_equal(loaded.predict_proba(X_val), fitted_mlp.predict_proba(X_val))
    np.testing.assert_array_equal(loaded.predict(X_val), fitted_mlp.predict(X_val))
    # the file keeps every hyper-parameter but the training-only validation_fraction
    assert loaded.get_params() == dict(fitted_mlp.get_params(), validation_fraction=0.0)
    assert loaded.loss_curve_ == fitted_mlp.loss_curve_
    assert loaded.validation_loss_curve_ == fitted_mlp.validation_loss_curve_
    assert loaded.n_features_in_ == X_val.shape[1] and list(loaded.classes_) == [0, 1]
    with pytest.raises(ValueError, match="differs from the network's loss curves"):
        models.save_model(fitted_mlp, tmp_path / "other.pt", history=[{"epoch": 1}])
    # the file is plain tensors and builtins: the safe loader reads it as it is
    payload = torch.load(path, weights_only=True)
    assert set(payload) >= {"state_dict", "scaler_mean", "scaler_std", "config"}
    assert payload["config"]["n_features"] == X_val.shape[1]
    assert payload["scaler_mean"].shape == (X_val.shape[1],)


class NotATensor:
    """Anything that torch.load(weights_only=True) must refuse to unpickle."""


def test_bad_mlp_files_raise_naming_the_file(fitted_mlp, tmp_path):
    missing = tmp_path / "missing.pt"
    with pytest.raises(models.ModelFileError, match="missing.pt"):
        models.load_model(missing)

    garbage = tmp_path / "garbage.pt"
    garbage.write_bytes(b"this is not a torch file")
    with pytest.raises(models.ModelFileError, match="garbage.pt"):
        models.load_model(garbage)

    good = models.save_model(fitted_mlp, tmp_path / "good.pt")
    truncated = tmp_path / "truncated.pt"
    truncated.write_bytes(good.read_bytes()[:200])
    with pytest.raises(models.ModelFileError, match="truncated.pt"):
        models.load_model(truncated)

    payload = torch.load(good, weights_only=True)
    payload["state_dict"]["hidden.weight"] = torch.zeros(3, 3)
    payload["checksum_sha256"] = models.mlp_checksum(payload)  # a consistent but wrong file
    torch.save(payload, tmp_path / "shapes.pt")
    with pytest.raises(models.ModelFileError, match=r"shapes\.pt.*hidden\.weight"):
        models.load_model(tmp_path / "shapes.pt")

    payload = torch.load(good, weights_only=True)
    payload["config"]["evil"] = NotATensor()
    torch.save(payload, tmp_path / "pickle.pt")
    with pytest.raises(models.ModelFileError, match="pickle.pt"):
        models.load_model(tmp_path / "pickle.pt")


@pytest.mark.parametrize("kind", ["logistic", "gbm"])
def test_baselines_share_the_interface(kind, data, tmp_path):
    X, y, X_train, y_train, X_val, y_val = data
    training = dict(CONFIG["training"], gbm=dict(CONFIG["training"]["gbm"], n_estimators=40))
    model = models.make_model(kind, 4, training, random_state=0)
    train, val = models.validation_split(len(y), 0.2, SEED)
    history = models.fit_on_split(model, X, y, train, val)  # fitted on the training rows only
    assert model.n_features_in_ == X.shape[1] and list(model.classes_) == [0, 1]
    proba = model.predict_proba(X_val)
    assert proba.shape == (len(y_val), 2)
    np.testing.assert_allclose(proba.sum(axis=1), 1.0)
    assert models.classification_metrics(y_val, proba)["auc"] > 0.9
    assert len(history) == 1 and set(history[0]) == {"epoch", "train_loss", "val_loss"}
    assert history[0]["val_loss"] == pytest.approx(
        models.classification_metrics(y_val, proba)["log_loss"], rel=1e-12)
    again = models.make_model(kind, 4, training, random_state=0).fit(X_train, y_train)
    np.testing.assert_array_equal(again.predict_proba(X_val), proba)
    path = models.save_model(model, tmp_path / f"{kind}.skops", history=history)
    saved = models.read_model_file(path)
    loaded = saved.model
    assert type(loaded) is type(model) and saved.kind == kind == models.model_kind(loaded)
    assert saved.config == models.model_file_config(model) and saved.history == history
    assert loaded.get_params().keys() == model.get_params().keys()
    np.testing.assert_array_equal(loaded.predict_proba(X_val), proba)
    broken = tmp_path / f"broken-{kind}.skops"
    broken.write_bytes(path.read_bytes()[:100])
    with pytest.raises(models.ModelFileError, match=f"broken-{kind}.skops"):
        models.load_model(broken)


def test_make_model_reads_config():
    from sklearn.ensemble import GradientBoostingClassifier
    from sklearn.pipeline import Pipeline

    network = models.make_model("mlp", 5, CONFIG["training"], random_state=9)
    assert isinstance(network, models.TorchMLPClassifier)
    assert (network.hidden_units, network.epochs, network.batch_size, network.random_state,
            network.validation_fraction) == (15, 60, 128, 9, CONFIG["training"]["validation_fraction"])
    logistic = models.make_model("logistic", 4, CONFIG["training"], 0)
    assert type(logistic) is Pipeline and models.model_kind(logistic) == "logistic"
    assert logistic.get_params()["logistic__C"] == CONFIG["training"]["logistic"]["C"]
    gbm = models.make_model("gbm", 6, CONFIG["training"], 0)
    assert type(gbm) is GradientBoostingClassifier and models.model_kind(gbm) == "gbm"
    assert gbm.n_estimators == CONFIG["training"]["gbm"]["n_estimators"]
    with pytest.raises(ValueError):
        models.make_model("svm", 4, CONFIG["training"], 0)
    with pytest.raises(ValueError, match="'.pt'"):
        models.save_model(models.TorchMLPClassifier(4), "model.skops")
    with pytest.raises(TypeError, match="not a safeinit model"):
        models.save_model(object(), "model.skops")


def test_classification_metrics_known_values():
    y = np.array([0, 0, 1, 1])
    p = np.array([0.1, 0.6, 0.4, 0.9])
    metrics = models.classification_metrics(y, p)
    assert metrics["auc"] == pytest.approx(0.75)
    assert metrics["accuracy"] == pytest.approx(0.5)
    assert metrics["brier"] == pytest.approx((0.01 + 0.36 + 0.36 + 0.01) / 4)
    expected_log_loss = -np.mean(np.log([0.9, 0.4, 0.4, 0.9]))
    assert metrics["log_loss"] == pytest.approx(expected_log_loss)
    assert np.isnan(models.classification_metrics([1, 1], [0.2, 0.7])["auc"])


def test_train_val_split_is_deterministic_partition():
    train, val = models.train_val_split(103, 0.2, np.random.default_rng(5))
    again = models.train_val_split(103, 0.2, np.random.default_rng(5))
    np.testing.assert_array_equal(train, again[0])
    np.testing.assert_array_equal(val, again[1])
    assert len(val) == 21 and len(train) == 82
    np.testing.assert_array_equal(np.sort(np.concatenate([train, val])), np.arange(103))


@pytest.mark.parametrize("kind", ["mlp", "logistic", "gbm"])
def test_saving_a_model_again_gives_identical_bytes(kind, fitted_mlp, data, tmp_path):
    """A re-saved model (here: loaded and saved again, so every Python object is new) has the
    same bytes, so a checksum of the file tells a changed model from a re-saved one."""
    X, y = data[2:4]
    history = None
    if kind == "mlp":
        model = fitted_mlp
    else:
        training = dict(CONFIG["training"], gbm=dict(CONFIG["training"]["gbm"], n_estimators=5))
        model = models.make_model(kind, 4, training, random_state=0).fit(X, y)
        history = models.loss_history(model, X, y)
    suffix = models.MODEL_FILE_SUFFIXES[kind]
    first = models.save_model(model, tmp_path / f"first{suffix}", history=history)
    saved = models.read_model_file(first)
    second = models.save_model(saved.model, tmp_path / f"second{suffix}", history=saved.history)
    assert first.read_bytes() == second.read_bytes()
    np.testing.assert_array_equal(models.load_model(second).predict_proba(X),
                                  model.predict_proba(X))
