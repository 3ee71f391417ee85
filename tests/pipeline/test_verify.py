"""Every artefact is checked on read (issue 14.2): checksums of JSON, .npz and model files, the
range check of evaluation cells, and ``python -m safeinit.pipeline.verify``."""

import json
import sqlite3

import numpy as np
import pytest
import torch

from safeinit import models
from safeinit.evaluation import checks
from safeinit.core import io
from safeinit.pipeline import verify
from safeinit.reach.value_grid import ValueGrid, save_value_grid

CELL = {"setting": "v6_r4", "n_vehicles": 4, "n_fixed": 0, "n_runs": 20, "n_candidates": 4,
        "confidence": 0.95, "n_bootstrap": 200,
        "learned_n_success": 13, "learned_p_s": 65.0, "learned_p_s_low": 43.3,
        "learned_p_s_high": 81.9, "learned_N_col": 1.16, "learned_N_col_low": 0.36,
        "learned_N_col_high": 2.16, "learned_violations_per_run": 4.65,
        "learned_violations_per_run_low": 1.45, "learned_violations_per_run_high": 8.66,
        "random_n_success": 14, "random_p_s": 70.0, "random_p_s_low": 48.1,
        "random_p_s_high": 85.5, "expected_random_n_success": 12.75,
        "expected_random_p_s": 63.75, "expected_random_p_s_low": 47.5,
        "expected_random_p_s_high": 77.5, "oracle_n_success": 19, "oracle_p_s": 95.0,
        "oracle_p_s_low": 76.4, "oracle_p_s_high": 99.1, "mcnemar_b": 2, "mcnemar_c": 3,
        "mcnemar_p": 1.0, "diff_p_s": -5.0, "same_choice_runs": 7}


def test_json_checksum_round_trip_and_edit_is_caught(tmp_path):
    path = tmp_path / "fixed0.json"
    io.write_json_atomic(path, {"b": np.float64(1.5), 4: np.int64(2), "a": [1, 2]})
    assert io.read_json(path) == {"b": 1.5, "4": 2, "a": [1, 2]}
    before = path.read_bytes()
    io.write_json_atomic(path, io.read_json(path))
    assert path.read_bytes() == before  # byte-stable
    edited = json.loads(path.read_text())
    edited["b"] = 970
    path.write_text(json.dumps(edited))
    with pytest.raises(io.DataFileError, match=r"fixed0\.json.*checksum.*safeinit\.pipeline\.verify"):
        io.read_json(path)
    path.write_text('{"b": 1.5}')
    with pytest.raises(io.DataFileError, match=r"fixed0\.json.*no checksum"):
        io.read_json(path)
    assert io.read_json(path, checked=False) == {"b": 1.5}


def test_npz_checksum_round_trip_and_flipped_byte_is_caught(tmp_path):
    path = tmp_path / "fixed0.npz"
    runs = {"success": np.array([[True, False], [True, True]]), "choice": np.arange(2)}
    io.write_npz_atomic(path, runs)
    back = io.read_npz(path)
    assert set(back) == set(runs) and all(np.array_equal(back[k], runs[k]) for k in runs)
    data = bytearray(path.read_bytes())
    changed = dict(runs, choice=np.array([0, 0]))
    with np.load(path) as original:
        assert "_sha256" in original.files
    np.savez(path, **changed, _sha256=np.array(io.sha256_arrays(runs)))  # edited, old checksum
    with pytest.raises(io.DataFileError, match=r"fixed0\.npz.*checksum"):
        io.read_npz(path)
    path.write_bytes(bytes(data[: len(data) // 2]))
    with pytest.raises(io.DataFileError, match=r"fixed0\.npz"):
        io.read_npz(path)


def _small_models():
    rng = np.random.default_rng(0)
    X = rng.normal(size=(200, 4))
    y = (X[:, 0] > 0).astype(int)
    return X, {"pt": models.TorchMLPClassifier(hidden_units=3, epochs=2, random_state=0).fit(X, y),
               "skops": models.logistic_baseline().fit(X, y)}


@pytest.mark.slow  # about 20 s (.pt) and 10 s (.skops)
@pytest.mark.parametrize("suffix,stride", [("pt", 1), ("skops", 23)])
def test_no_flipped_byte_of_a_model_file_changes_predictions_silently(suffix, stride, tmp_path):
    """Flip one byte at a time (every byte of the .pt, every 23rd of the larger .skops): the
    loader either refuses the file naming it, or the model predicts exactly as before."""
    X, fitted = _small_models()
    good = models.save_model(fitted[suffix], tmp_path / f"model.{suffix}")
    reference = fitted[suffix].predict_proba(X)
    data = good.read_bytes()
    bad = tmp_path / f"flipped.{suffix}"
    silent = []
    for position in range(0, len(data), stride):
        flipped = bytearray(data)
        flipped[position] ^= 0x10
        bad.write_bytes(bytes(flipped))
        try:
            loaded = models.load_model(bad)
        except models.ModelFileError as error:
            assert "flipped" in str(error) and "weights_only" not in str(error)
            continue
        if not np.array_equal(loaded.predict_proba(X), reference):
            silent.append(position)
    assert silent == []


def test_torch_advice_to_unpickle_never_reaches_the_user(tmp_path):
    path = tmp_path / "hostile.pt"
    torch.save({"format": models.MLP_FILE_FORMAT, "payload": np.random.default_rng(0)}, path)
    with pytest.raises(models.ModelFileError) as caught:
        models.load_model(path)
    message = str(caught.value)
    assert "hostile.pt" in message and "damaged or not a safeinit model" in message
    assert "weights_only" not in message and "safeinit.pipeline.verify" in message


def test_check_cells_accepts_a_real_cell_and_names_the_file_of_a_bad_one():
    checks.check_cells([CELL], ["a.json"])
    bad_cells = [dict(CELL, learned_p_s=970), dict(CELL, learned_p_s_low=70.0),
                 dict(CELL, oracle_n_success=21), dict(CELL, learned_n_success=12),
                 dict(CELL, mcnemar_b=-1), dict(CELL, random_p_s=float("nan")),
                 dict(CELL, diff_p_s=5.0), dict(CELL, learned_N_col_low=3.0),
                 dict(CELL, oracle_n_success=12, oracle_p_s=60.0, oracle_p_s_low=40.0)]
    for bad in bad_cells:
        with pytest.raises(io.DataFileError, match=r"^evaluation/v6_r4/N4/fixed0\.json: "):
            checks.check_cells([CELL, bad], ["ok.json", "evaluation/v6_r4/N4/fixed0.json"])


def _output_dir(root):
    X, fitted = _small_models()
    axis = np.linspace(-5.0, 5.0, 3)
    psi = np.linspace(-np.pi, np.pi, 4, endpoint=False)
    grid = ValueGrid(axis, axis, psi, np.ones((3, 3, 4)), np.zeros((3, 3, 4, 3)), {"speed": 6.0})
    save_value_grid(root / "value_grids" / "v6_r4.npz", grid)
    models.save_model(fitted["pt"], root / "models/v6_r4/N4/mlp.pt")
    models.save_model(fitted["skops"], root / "models/v6_r4/N4/logistic.skops")
    io.write_json_atomic(root / "evaluation/v6_r4/N4/fixed0.json", CELL)
    io.write_npz_atomic(root / "evaluation/v6_r4/N4/fixed0.npz", {"a": np.arange(3)})
    io.write_json_atomic(root / "mlflow/store.json", {"tracking_uri": "sqlite:///x"})
    with sqlite3.connect(root / "mlflow/mlflow.db") as connection:
        connection.execute("create table t (x)")
        connection.executemany("insert into t values (?)", [(i,) for i in range(2000)])
    (root / "mlflow/artifacts").mkdir()
    (root / "mlflow/artifacts/MLmodel.json").write_text("{}")  # MLflow's own: not checked
    return root


def test_verify_without_a_manifest_lists_exactly_the_damaged_artefacts_and_deletes_none(
        tmp_path, capsys):
    """A folder of an older version (no manifest): the pipeline's readers find the damage by
    file name; ``--repair`` deletes nothing (what is the pipeline's is not known)."""
    root = _output_dir(tmp_path / "results")
    assert verify.main([str(root)]) == 0
    damaged = {
        "value_grids/v6_r4.npz": lambda b: b[:-200],
        "models/v6_r4/N4/mlp.pt": lambda b: b.replace(b"scaler_std", b"scaler_sTd"),
        "models/v6_r4/N4/logistic.skops": lambda b: b[:40] + bytes([b[40] ^ 1]) + b[41:],
        "evaluation/v6_r4/N4/fixed0.json": lambda b: b.replace(b'"learned_p_s": 65.0',
                                                               b'"learned_p_s": 970'),
        "evaluation/v6_r4/N4/fixed0.npz": lambda b: b[:-30],
        "mlflow/mlflow.db": lambda b: b[:len(b) // 3],
    }
    for name, damage in damaged.items():
        path = root / name
        path.write_bytes(damage(path.read_bytes()))
    (root / "tables").mkdir()
    (root / "tables" / ".v6_r4_cells.csv.ab12_x.tmp.csv").write_text("half")
    capsys.readouterr()
    assert verify.main([str(root)]) == 1
    out = capsys.readouterr().out
    listed = {line.split()[1].rstrip(":") for line in out.splitlines() if line.startswith("DAMAGED")}
    expected = {str(root / name) for name in damaged} | {
        str(root / "tables" / ".v6_r4_cells.csv.ab12_x.tmp.csv")}
    assert listed == expected
    assert verify.main([str(root), "--delete"]) == 2
    assert all((root / name).exists() for name in damaged)
    assert (root / "mlflow/store.json").exists()


def test_truncated_mlflow_store_is_named_with_its_marker_and_the_remedy(tmp_path):
    from safeinit import tracking

    database = tmp_path / "mlflow" / "mlflow.db"
    database.parent.mkdir()
    with sqlite3.connect(database) as connection:
        connection.execute("create table runs (x)")
        connection.executemany("insert into runs values (?)", [(i,) for i in range(3000)])
    database.write_bytes(database.read_bytes()[: database.stat().st_size // 3])
    with pytest.raises(io.DataFileError) as caught:
        tracking._client(f"sqlite:///{database}")
    message = str(caught.value)
    assert str(database) in message and str(database.parent / "store.json") in message
    assert "malformed" in message and "delete" in message
