"""The safe .pt files read without torch (safeinit.models.numpy_weights), and the scorers the
online call loads through safeinit.models.kinds.load_scoring_model: the same scores as the torch
models (the set network's bit for bit, the MLP's logits bit for bit and its probabilities within
one float32 ulp), and a file with anything but weights refused before any of it runs."""

import subprocess
import sys
import textwrap
import numpy as np
import pytest

from safeinit.features.set_features import SetFeatureParams
from safeinit.models import numpy_weights
from safeinit.models.base import ModelFileError
from safeinit.models.kinds import load_model, load_scoring_model, loaded_kind, save_model
from safeinit.sim.scenarios import ScenarioParams, draw_scenarios

PARAMS = SetFeatureParams(speed=6.0, danger_radius=4.0)


@pytest.fixture(scope="module")
def mlp_file(tmp_path_factory):
    from safeinit.models.mlp import TorchMLPClassifier

    rng = np.random.default_rng(0)
    X = rng.normal(size=(300, 12))
    y = (X[:, 0] - X[:, 3] > 0).astype(int)
    model = TorchMLPClassifier(hidden_units=6, epochs=3, random_state=0).fit(X, y)
    return save_model(model, tmp_path_factory.mktemp("mlp") / "mlp.pt")


def test_the_mlp_scorer_gives_the_networks_scores_without_torch(mlp_file):
    scorer = load_scoring_model(mlp_file)
    assert isinstance(scorer, numpy_weights.MLPScorer) and loaded_kind(scorer) == "mlp"
    torch_model = load_model(mlp_file)
    X = np.random.default_rng(1).normal(size=(2000, 12)) * 3
    # the logits are the same bits; p differs only by the float32 logistic function's rounding
    np.testing.assert_array_equal(scorer.decision_function(X), torch_model.decision_function(X))
    np.testing.assert_allclose(scorer.predict_proba(X)[:, 1], torch_model.predict_proba(X)[:, 1],
                               rtol=0, atol=1.2e-7)
    with pytest.raises(ValueError, match=r"shape \[n, 12\]"):
        scorer.predict_proba(X[:, :5])


def test_the_set_network_scorer_gives_the_same_bits(small_value_grid, tmp_path):
    from safeinit.features.set_features import set_feature_matrix
    from safeinit.models.set_network import SetNetworkRanker, save_set_network
    from safeinit.sim.scenarios import training_runs

    states, goals = training_runs(np.random.default_rng(0), 4, 80, ScenarioParams())
    X = set_feature_matrix(states, goals, small_value_grid, PARAMS)
    y = (np.arange(80) % 3 == 0).astype(int)
    model = SetNetworkRanker(hidden_units=5, epochs=1, batch_groups=8, random_state=2)
    model.fit(X, y, np.repeat(np.arange(20), 4))
    path = save_set_network(model, tmp_path / "set_net.pt")
    scorer = load_scoring_model(path)
    assert isinstance(scorer, numpy_weights.SetNetworkScorer) and loaded_kind(scorer) == "set_net"
    np.testing.assert_array_equal(
        scorer.scene_probability(states[:20], goals[:20], small_value_grid, PARAMS),
        model.predict_proba(X[:20])[:, 1])
    with pytest.raises(ValueError, match="N = 3 vehicles"):
        scorer.scene_decision_function(states[:, :3], goals[:, :3], small_value_grid, PARAMS)


def test_an_edited_or_foreign_pt_file_is_refused(mlp_file, tmp_path):
    import zipfile

    # one weight changed, the archive rewritten consistently (its CRCs right): the checksum
    # inside the payload catches it
    edited = tmp_path / "edited.pt"
    with zipfile.ZipFile(mlp_file) as source, zipfile.ZipFile(edited, "w") as target:
        storages = sorted(n for n in source.namelist() if "/data/" in n)
        for info in source.infolist():
            data = bytearray(source.read(info.filename))
            if info.filename == storages[0]:
                data[0] ^= 0x01
            target.writestr(info.filename, bytes(data))
    with pytest.raises(ModelFileError, match="does not match its checksum"):
        numpy_weights.read_mlp(edited)
    (tmp_path / "junk.pt").write_bytes(b"not a zip")
    with pytest.raises(ModelFileError, match="cannot be read as a safe weights file"):
        numpy_weights.read_mlp(tmp_path / "junk.pt")
    assert numpy_weights.read_format(tmp_path / "junk.pt") is None
    with pytest.raises(ModelFileError, match="is not a safeinit-setnet/1 file"):
        numpy_weights.read_set_network(mlp_file)


def test_a_pickled_payload_in_a_pt_file_never_runs(tmp_path):
    marker = tmp_path / "payload-ran"
    planted = tmp_path / "planted.pt"
    # a torch file whose pickle calls a function of its own (in a child: this process has no torch)
    subprocess.run([sys.executable, "-c", textwrap.dedent(f"""
        import torch
        class Payload:
            def __reduce__(self):
                return (open, ({str(marker)!r}, "w"))
        torch.save({{"format": "safeinit-mlp/2", "x": Payload()}}, {str(planted)!r})
    """)], check=True, timeout=300)
    assert not marker.exists()
    with pytest.raises(ModelFileError, match="UnpicklingError"):
        numpy_weights.read_mlp(planted)
    assert numpy_weights.read_format(planted) is None
    assert not marker.exists()
