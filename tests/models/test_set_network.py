"""The set network (safeinit.models.set_network), its ranking losses and the scene data (scene_data)."""

import math

import numpy as np
import pytest
import torch

from safeinit.features.set_features import SetFeatureParams, set_feature_matrix, set_features
from safeinit.models.set_network import (SetNetworkRanker, listwise_loss, load_set_network,
                                         pairwise_loss, save_set_network)

PARAMS = SetFeatureParams(speed=6.0, danger_radius=4.0)


def _scenes(n, count, seed=0):
    from safeinit.sim.scenarios import ScenarioParams, training_runs

    return training_runs(np.random.default_rng(seed), n, count, ScenarioParams())


# --------------------------------------------------------------------------------------------
# the losses on a hand-made example
# --------------------------------------------------------------------------------------------
def _two_scenes():
    """Scene A: scores (0, ln 3, 0), candidate 0 succeeds; scene B: scores (1, 2), both fail
    (no ranking signal); B is padded with a third, invalid entry."""
    scores = torch.tensor([[0.0, math.log(3.0), 0.0], [1.0, 2.0, 0.0]], requires_grad=True)
    labels = torch.tensor([[1.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
    valid = torch.tensor([[True, True, True], [True, True, False]])
    return scores, labels, valid


def test_listwise_loss_value_and_gradient_by_hand():
    scores, labels, valid = _two_scenes()
    loss = listwise_loss(scores, labels, valid)
    # softmax of A = (1, 3, 1) / 5: loss -log(1/5); B has no success: left out of the mean
    assert float(loss.detach()) == pytest.approx(math.log(5.0), rel=1e-6)
    loss.backward()
    # d/ds of -log softmax_0 = softmax - onehot(0) = (1/5 - 1, 3/5, 1/5); scene B gets none
    expected = [[-0.8, 0.6, 0.2], [0.0, 0.0, 0.0]]
    assert scores.grad.numpy() == pytest.approx(np.array(expected), abs=1e-6)


def test_pairwise_loss_value_and_gradient_by_hand():
    scores, labels, valid = _two_scenes()
    loss = pairwise_loss(scores, labels, valid)
    # pairs of A: (0 vs 1): softplus(ln 3) = ln 4, (0 vs 2): softplus(0) = ln 2; mean ln(8)/2
    assert float(loss.detach()) == pytest.approx(0.5 * math.log(8.0), rel=1e-6)
    loss.backward()
    # d softplus(-(s0 - sb)) / d s0 = -sigmoid(sb - s0): sb - s0 = ln 3 -> 3/4, 0 -> 1/2
    g0 = -0.5 * (0.75 + 0.5)
    expected = [[g0, 0.5 * 0.75, 0.5 * 0.5], [0.0, 0.0, 0.0]]
    assert scores.grad.numpy() == pytest.approx(np.array(expected), abs=1e-6)


@pytest.mark.parametrize("loss_function", [listwise_loss, pairwise_loss])
def test_minimising_the_ranking_loss_ranks_the_successful_candidate_first(loss_function):
    scores, labels, valid = _two_scenes()
    params = torch.nn.Parameter(scores.detach().clone())
    optimizer = torch.optim.SGD([params], lr=0.5)
    for _ in range(200):
        optimizer.zero_grad()
        loss_function(params, labels, valid).backward()
        optimizer.step()
    assert int(torch.argmax(params[0])) == 0          # the successful candidate of scene A
    assert params[1].detach().numpy() == pytest.approx([1.0, 2.0, 0.0])  # B untouched


def test_a_scene_without_both_outcomes_gives_zero_loss():
    scores = torch.zeros((1, 3), requires_grad=True)
    valid = torch.ones((1, 3), dtype=torch.bool)
    for f in (listwise_loss, pairwise_loss):
        assert float(f(scores, torch.ones((1, 3)), valid).detach()) == 0.0


# --------------------------------------------------------------------------------------------
# invariances
# --------------------------------------------------------------------------------------------
def _fitted(small_value_grid, n=4, count=120, **kwargs):
    states, goals = _scenes(n, count)
    X = set_feature_matrix(states, goals, small_value_grid, PARAMS)
    rng = np.random.default_rng(1)
    y = rng.integers(0, 2, count)
    groups = np.repeat(np.arange(count // 4), 4)
    model = SetNetworkRanker(hidden_units=8, epochs=2, batch_groups=8, random_state=5, **kwargs)
    return model.fit(X, y, groups), states, goals, X, y, groups


def test_features_follow_a_relabelling_and_ignore_a_rotation(small_value_grid):
    states, goals = _scenes(4, 6, seed=3)
    vehicle, pair = set_features(states, goals, small_value_grid, PARAMS)
    perm = np.array([2, 0, 3, 1])
    v_p, p_p = set_features(states[:, perm], goals[:, perm], small_value_grid, PARAMS)
    assert v_p == pytest.approx(vehicle[:, perm])
    assert p_p == pytest.approx(pair[:, perm][:, :, perm])
    # rotation by the slot spacing 2 pi / N about the origin, goals with it
    a = 2.0 * np.pi / 4
    rot = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    rs = states.copy()
    rs[..., :2] = states[..., :2] @ rot.T
    rs[..., 2] = (states[..., 2] + a + np.pi) % (2 * np.pi) - np.pi
    v_r, p_r = set_features(rs, goals @ rot.T, small_value_grid, PARAMS)
    assert v_r == pytest.approx(vehicle, abs=1e-9)
    # the value grid is interpolated at the same relative states: equal up to rounding
    assert p_r == pytest.approx(pair, abs=1e-6)


def test_scores_are_invariant_under_relabelling_of_the_vehicles(small_value_grid):
    model, states, goals, X, _, _ = _fitted(small_value_grid)
    scores = model.decision_function(X)
    for perm in ([1, 0, 2, 3], [3, 2, 1, 0], [2, 3, 0, 1]):
        Xp = set_feature_matrix(states[:, perm], goals[:, perm], small_value_grid, PARAMS)
        assert model.decision_function(Xp) == pytest.approx(scores, abs=1e-5)
    assert np.ptp(scores) > 1e-3   # not a constant that is trivially invariant


# --------------------------------------------------------------------------------------------
# estimator convention, determinism and files
# --------------------------------------------------------------------------------------------
def test_init_only_stores_and_clone_works():
    from sklearn.base import clone

    model = SetNetworkRanker(hidden_units=7, loss="pairwise", random_state=3)
    assert model.get_params()["hidden_units"] == 7
    copy = clone(model)
    assert copy.get_params() == model.get_params() and not hasattr(copy, "network_")
    with pytest.raises(ValueError, match="loss"):
        SetNetworkRanker(loss="bogus").fit(np.zeros((2, 4 * 6 + 16 * 13)), [0, 1])


def test_retrain_is_bit_identical_and_file_round_trips(small_value_grid, tmp_path):
    from safeinit.models import ModelFileError

    model, _, _, X, y, groups = _fitted(small_value_grid)
    again = SetNetworkRanker(**model.get_params()).fit(X, y, groups)
    assert np.array_equal(model.decision_function(X), again.decision_function(X))
    path = save_set_network(model, tmp_path / "set_net.pt")
    loaded = load_set_network(path)
    assert np.array_equal(loaded.decision_function(X), model.decision_function(X))
    assert save_set_network(loaded, tmp_path / "again.pt").read_bytes() == path.read_bytes()
    p = loaded.predict_proba(X)
    assert p.shape == (len(X), 2) and np.allclose(p.sum(axis=1), 1.0)
    # a flipped weight is refused by the checksum, the file named
    payload = torch.load(path, weights_only=True)
    payload["state_dict"]["out2.bias"] += 1.0
    torch.save(payload, tmp_path / "edited.pt")
    with pytest.raises(ModelFileError, match="edited.pt.*checksum"):
        load_set_network(tmp_path / "edited.pt")


def test_registry_view_feature_names_and_the_generic_loader(small_value_grid, tmp_path):
    """What MLflow registration needs: a name per input column, and models.load_model (the
    pyfunc's loader) reading a set network as it reads the other model files."""
    from safeinit.models import load_model
    from safeinit.selection.selectors import selector_feature_names
    from safeinit.features.set_features import set_feature_names
    from safeinit.models.set_network import is_set_network_file

    model, _, _, X, _, _ = _fitted(small_value_grid)
    names = set_feature_names(4)
    assert len(names) == X.shape[1] == model.n_features_in_ and len(set(names)) == len(names)
    assert selector_feature_names({"map": "set"}, 4) == names
    path = save_set_network(model, tmp_path / "set_net.pt")
    assert is_set_network_file(path) and not is_set_network_file(tmp_path / "missing.pt")
    assert np.array_equal(load_model(path).decision_function(X), model.decision_function(X))


@pytest.mark.parametrize("loss", ["listwise", "pairwise"])
def test_training_with_the_ranking_loss_learns_a_planted_rule(small_value_grid, loss):
    """Candidates whose closest pair is farther apart succeed: the trained network ranks the
    successful candidate of held-out scenes first far more often than chance."""
    n, scenes, cand = 3, 120, 4
    states, goals = _scenes(n, scenes * cand, seed=9)
    X = set_feature_matrix(states, goals, small_value_grid, PARAMS)
    gap = np.linalg.norm(states[:, :, None, :2] - states[:, None, :, :2], axis=-1)
    gap = np.where(np.eye(n, dtype=bool), np.inf, gap).min(axis=(1, 2)).reshape(scenes, cand)
    y = (gap == gap.max(axis=1, keepdims=True)).reshape(-1).astype(int)  # one success per scene
    groups = np.repeat(np.arange(scenes), cand)
    train = groups < 90
    model = SetNetworkRanker(hidden_units=16, epochs=40, batch_groups=16, bce_weight=0.0, loss=loss,
                             learning_rate=0.01, random_state=2)
    model.fit(X[train], y[train], groups[train])
    s = model.decision_function(X[~train]).reshape(-1, cand)
    top1 = y[~train].reshape(-1, cand)[np.arange(len(s)), s.argmax(axis=1)].mean()
    assert top1 > 0.6   # chance: 1 / 4


# --------------------------------------------------------------------------------------------
# scene data
# --------------------------------------------------------------------------------------------
def test_scenes_do_not_depend_on_the_shard_boundaries():
    from safeinit.sim.scenarios import ScenarioParams
    from safeinit.datasets.scene_shards import draw_scenes

    params = ScenarioParams()
    whole = draw_scenes(7, "v6_r4", 4, 0, 6, 5, params)
    parts = [draw_scenes(7, "v6_r4", 4, a, b, 5, params) for a, b in ((0, 2), (2, 6))]
    for k, arr in enumerate(whole):
        assert np.array_equal(arr, np.concatenate([p[k] for p in parts]))
    n_fixed, _, fixed, cand = whole
    assert np.array_equal(fixed.sum(axis=1), n_fixed) and n_fixed.max() <= 3
    # fixed vehicles keep one start in every candidate
    assert np.all(np.ptp(cand, axis=1)[fixed] == 0.0)


def test_within_scene_metrics_by_hand():
    from safeinit.datasets.scene_shards import within_scene_metrics

    scores = np.array([[0.9, 0.1, 0.5], [0.2, 0.3, 0.1], [1.0, 1.0, 0.0]])
    success = np.array([[True, False, False], [True, False, True], [False, False, False]])
    m = within_scene_metrics(scores, success)
    assert m["top1_success"] == pytest.approx(1 / 3)      # scene 0 only
    # AUC: scene 0 1.0; scene 1: (0.2 vs 0.3) 0, (0.1 vs 0.3) 0 -> 0
    assert m["within_scene_auc"] == pytest.approx(0.5)
    assert m["expected_random_success"] == pytest.approx(3 / 9)
    assert m["oracle_success"] == pytest.approx(2 / 3)
    assert m["mixed_scenes"] == 2


def test_scene_shard_round_trip_and_damage(small_value_grid, tmp_path):
    from safeinit.core.io import DataFileError
    from safeinit.sim.scenarios import ScenarioParams
    from safeinit.datasets.scene_shards import (generate_scene_shard, read_scene_shard, read_scenes,
                                     write_scene_shard)
    from safeinit.datasets.run_shards import ShardTask
    from safeinit.sim.simulator import SimulationParams

    sim = SimulationParams(speed=6.0, danger_radius=4.0)
    task = ShardTask("v6_r4", 3, 0, 4, 7, ScenarioParams(), sim, small_value_grid)
    arrays = generate_scene_shard(task, 3)
    assert arrays["success"].shape == (4, 3) and arrays["candidates"].shape == (4, 3, 3, 3)
    write_scene_shard(tmp_path / "a.npz", arrays, {"setting": "v6_r4", "n_vehicles": 3})
    back, meta = read_scene_shard(tmp_path / "a.npz")
    assert meta["scenes"] == 4 and all(np.array_equal(back[k], arrays[k]) for k in arrays)
    with pytest.raises(DataFileError, match="a.npz.*overlap|overlap"):
        read_scenes([tmp_path / "a.npz", tmp_path / "a.npz"], 3)
    with pytest.raises(DataFileError, match="n_vehicles"):
        read_scenes([tmp_path / "a.npz"], 4)


def test_architecture_options_round_trip_and_bad_values_are_refused(small_value_grid, tmp_path):
    model, _, _, X, y, groups = _fitted(small_value_grid, edge_units=5, edge_layers=1)
    assert model.network_.edge1.out_features == 5 and not hasattr(model.network_, "edge2")
    loaded = load_set_network(save_set_network(model, tmp_path / "set_net.pt"))
    assert loaded.get_params() == model.get_params()
    assert np.array_equal(loaded.decision_function(X), model.decision_function(X))
    for bad in ({"edge_layers": 3}, {"edge_units": 0}):
        with pytest.raises(ValueError, match=next(iter(bad))):
            SetNetworkRanker(**bad).fit(X, y, groups)
