"""One selector for any team size (safeinit.evaluation.any_n): the scale-free set features, one
network fitted on several N, its files, its table and the checks of what it may score."""

import numpy as np
import pandas as pd
import pytest

from safeinit.core.specs import check_team_size
from safeinit.evaluation.any_n import (AnyNModelError, any_n_cell_rows, any_n_table,
                                       closure_by_n, load_any_n_selector)
from safeinit.features.set_features import (PAIR_FEATURES, VEHICLE_FEATURES, SetFeatureParams,
                                            set_feature_matrix, set_features, set_features_numpy)
from safeinit.models.set_network import SetNetworkRanker, load_set_network, save_set_network
from safeinit.models.set_scoring import compile_set_network, row_scores, scene_scores

ABSOLUTE = SetFeatureParams(speed=6.0, danger_radius=4.0)
SCALE_FREE = SetFeatureParams(speed=6.0, danger_radius=4.0, scene_scale=True)


def _scenes(n, count, seed=0):
    from safeinit.sim.scenarios import ScenarioParams, training_runs

    return training_runs(np.random.default_rng(seed), n, count, ScenarioParams())


# --------------------------------------------------------------------------------------------
# features
# --------------------------------------------------------------------------------------------
def test_scale_free_features_divide_the_growing_ones_by_the_scene_scale(small_value_grid):
    states, goals = _scenes(5, 20, seed=1)
    vehicle, pair = set_features(states, goals, small_value_grid, ABSOLUTE)
    v_free, p_free = set_features(states, goals, small_value_grid, SCALE_FREE)
    rho = np.maximum(np.linalg.norm(states[..., :2], axis=-1).mean(axis=1), 1.0)
    for name in ("goal_range", "centre_range"):
        f = VEHICLE_FEATURES.index(name)
        assert np.allclose(v_free[..., f], vehicle[..., f] / rho[:, None], rtol=1e-12)
    for name in ("goal_x", "goal_y"):
        f = PAIR_FEATURES.index(name)
        assert np.allclose(p_free[..., f], pair[..., f] / rho[:, None, None], rtol=1e-12)
    f = PAIR_FEATURES.index("goal_path_time")
    assert np.allclose(p_free[..., f], pair[..., f] * 6.0 / rho[:, None, None], rtol=1e-12)
    # the interactions stay in metres: values, relative states, distances, approaches
    kept = [PAIR_FEATURES.index(k) for k in ("value_ij", "value_ji", "rel_x", "rel_y", "distance",
                                             "goal_path_distance", "heading_path_distance")]
    assert np.array_equal(p_free[..., kept], pair[..., kept])
    # the numpy reference gives the same bits, and the scaled ones do not grow with the circle
    ref_v, ref_p = set_features_numpy(states, goals, small_value_grid, SCALE_FREE)
    assert np.array_equal(ref_v, v_free) and np.array_equal(ref_p, p_free)
    scale = np.array([1.5, 1.5, 1.0])
    big_v, _ = set_features(states * scale, goals * 1.5, small_value_grid, SCALE_FREE)
    f = VEHICLE_FEATURES.index("goal_range")
    assert np.allclose(big_v[..., f], v_free[..., f], rtol=1e-12)
    assert not np.allclose(set_features(states * scale, goals * 1.5, small_value_grid,
                                        ABSOLUTE)[0][..., f], vehicle[..., f])


# --------------------------------------------------------------------------------------------
# one network for several N
# --------------------------------------------------------------------------------------------
def _block(grid, n, scenes, cand=4, seed=0):
    states, goals = _scenes(n, scenes * cand, seed=seed)
    X = set_feature_matrix(states, goals, grid, SCALE_FREE)
    gap = np.linalg.norm(states[:, :, None, :2] - states[:, None, :, :2], axis=-1)
    gap = np.where(np.eye(n, dtype=bool), np.inf, gap).min(axis=(1, 2)).reshape(scenes, cand)
    y = (gap == gap.max(axis=1, keepdims=True)).reshape(-1).astype(int)
    return X, y, np.repeat(np.arange(scenes), cand), (states, goals)


def _model(**kw):
    return SetNetworkRanker(hidden_units=8, edge_units=8, epochs=kw.pop("epochs", 3),
                            batch_groups=8, loss="pointwise", bce_weight=1.0, random_state=3, **kw)


def test_one_block_fits_exactly_as_fit(small_value_grid):
    X, y, groups, _ = _block(small_value_grid, 3, 30)
    one = _model().fit(X, y, groups)
    blocks = _model().fit_blocks([(X, y, groups)])
    assert np.array_equal(one.decision_function(X), blocks.decision_function(X))
    assert one.n_vehicles_ == 3 and blocks.n_vehicles_ is None and blocks.train_n_ == [3]


def test_fit_blocks_scores_any_n_is_bit_identical_on_refit_and_round_trips(small_value_grid,
                                                                           tmp_path):
    b3, b4 = _block(small_value_grid, 3, 30, seed=1), _block(small_value_grid, 4, 30, seed=2)
    model = _model().fit_blocks([b3[:3], b4[:3]], [b3[:3]])
    assert model.train_n_ == [3, 4] and len(model.history_) == 3
    assert "val_within_scene_auc" in model.history_[-1]
    again = _model().fit_blocks([b3[:3], b4[:3]], [b3[:3]])
    X5, _, _, (states5, goals5) = _block(small_value_grid, 5, 5, seed=3)
    assert np.array_equal(model.decision_function(X5), again.decision_function(X5))
    # the fused scene scorer and the rows agree at an N it never saw
    fused = scene_scores(compile_set_network(model), states5, goals5, small_value_grid, SCALE_FREE)
    assert np.array_equal(fused, row_scores(compile_set_network(model), X5, 5))
    path = save_set_network(model, tmp_path / "any.pt")
    loaded = load_set_network(path)
    assert loaded.n_vehicles_ is None and loaded.train_n_ == [3, 4]
    assert np.array_equal(loaded.decision_function(X5), model.decision_function(X5))
    assert save_set_network(loaded, tmp_path / "again.pt").read_bytes() == path.read_bytes()
    with pytest.raises(ValueError, match="one block per N"):
        _model().fit_blocks([b3[:3], b3[:3]])
    # a per-N network still refuses another N
    per_n = _model().fit(*b3[:3])
    with pytest.raises(ValueError, match="fitted on N = 3"):
        per_n.decision_function(X5)


def test_the_team_size_check_names_the_source_and_the_limit():
    check_team_size(16, [3, 8], "scene.json")
    with pytest.raises(ValueError, match=r"scene.json.*N = 17.*N <= 16"):
        check_team_size(17, [3, 8], "scene.json")
    with pytest.raises(ValueError, match="N = 1"):
        check_team_size(1, [3, 8], "scene.json")


def test_the_loader_refuses_a_per_n_model_another_setting_and_another_grid(small_value_grid,
                                                                           tmp_path):
    from safeinit.selection.scene_training import fit_any_n_selector, make_any_n_selector
    from safeinit.selection.selectors import save_selector

    section = {"hidden_units": 8, "edge_units": 8, "edge_layers": 2, "loss": "pointwise",
               "bce_weight": 1.0, "learning_rate": 0.003, "weight_decay": 0.0, "epochs": 1,
               "batch_scenes": 8}
    selector = make_any_n_selector({"set_net": section, "interaction": {"value_clip": 30.0,
                                                                        "heading_horizon": 3.0}},
                                   1, {"speed": 6.0, "danger_radius": 4.0}, small_value_grid, 0)
    assert selector.feature_map["scene_scale"] is True and selector.name == "set_net_any"
    scenes = {}
    for n in (3, 4):
        states, goals = _scenes(n, 40, seed=n)
        cand = states.reshape(10, 4, n, 3)
        success = np.random.default_rng(n).random((10, 4)) < 0.5
        scenes[n] = {"candidates": cand, "goals": goals.reshape(10, 4, n, 2)[:, 0],
                     "success": success, "fixed_mask": np.zeros((10, n), bool),
                     "scene_index": np.arange(10)}
    report = fit_any_n_selector(selector, scenes, scenes)
    assert report["train_n"] == [3, 4] and report["n_vehicles"] is None
    assert set(report["per_n"]) == {"3", "4"}
    report["setting"] = "v6_r4"
    save_selector(selector, tmp_path / "any.pt", report, tmp_path / "any.json")
    loaded = load_any_n_selector(tmp_path / "any.pt", tmp_path / "any.json", small_value_grid,
                                 "v6_r4")
    cand = _scenes(6, 8, seed=7)[0].reshape(2, 4, 6, 3)
    goals = _scenes(6, 2, seed=8)[1]
    assert loaded.score(cand, goals).shape == (2, 4)
    with pytest.raises(AnyNModelError, match=r"any.json.*setting 'v6_r4', asked for setting 'v5_r5'"):
        load_any_n_selector(tmp_path / "any.pt", tmp_path / "any.json", small_value_grid, "v5_r5")
    other_grid = type(small_value_grid)(small_value_grid.x, small_value_grid.y,
                                        small_value_grid.psi, small_value_grid.values,
                                        small_value_grid.gradient,
                                        {**small_value_grid.metadata, "speed": 5.0})
    with pytest.raises(AnyNModelError, match="speed"):
        load_any_n_selector(tmp_path / "any.pt", tmp_path / "any.json", other_grid)
    per_n = dict(report, n_vehicles=4, train_n=None)
    from safeinit.core.io import write_json_atomic

    write_json_atomic(tmp_path / "per_n.json", per_n)
    with pytest.raises(AnyNModelError, match="per_n.json: not an any-N selector"):
        load_any_n_selector(tmp_path / "any.pt", tmp_path / "per_n.json", small_value_grid)


def _scene_dict(n, count, cand, seed):
    states, goals = _scenes(n, count * cand, seed=seed)
    return {"candidates": states.reshape(count, cand, n, 3),
            "goals": goals.reshape(count, cand, n, 2)[:, 0],
            "success": np.random.default_rng(seed).random((count, cand)) < 0.5,
            "fixed_mask": np.zeros((count, n), bool), "scene_index": 10 + np.arange(count)}


def test_training_rows_are_the_scene_candidates_then_the_runs_then_their_mirror_images():
    from safeinit.datasets.augmentation import mirror
    from safeinit.datasets.scene_shards import scene_rows
    from safeinit.selection.scene_training import set_training_rows

    scenes = _scene_dict(4, 3, 5, seed=2)
    r_states, r_goals = _scenes(4, 12, seed=3)
    r_labels = np.arange(12) % 2
    states, goals, y, groups = set_training_rows(scenes, (r_states, r_goals, r_labels),
                                                   ["mirror"])
    s_states, s_goals, s_y, s_groups = scene_rows(scenes)
    rows = 15 + 12
    assert len(y) == len(groups) == 2 * rows
    np.testing.assert_array_equal(states[:15], s_states)
    np.testing.assert_array_equal(states[15:rows], r_states)
    np.testing.assert_array_equal(goals[15:rows], r_goals)
    np.testing.assert_array_equal(y[:rows], np.concatenate([s_y, r_labels]))
    m_states, m_goals = mirror(states[:rows], goals[:rows])
    np.testing.assert_array_equal(states[rows:], m_states)
    np.testing.assert_array_equal(goals[rows:], m_goals)
    np.testing.assert_array_equal(y[rows:], y[:rows])
    # the scenes keep their groups; the runs form pseudo-scenes of L = 5 after them; every image
    # of a group is a group of its own
    np.testing.assert_array_equal(groups[:15], s_groups)
    np.testing.assert_array_equal(groups[15:rows], 13 + np.arange(12) // 5)
    assert set(groups[rows:]).isdisjoint(groups[:rows])
    assert len(np.unique(groups)) == 2 * len(np.unique(groups[:rows]))
    # nothing added: the scene rows as they are
    plain = set_training_rows(scenes)
    for got, want in zip(plain, (s_states, s_goals, s_y, s_groups)):
        np.testing.assert_array_equal(got, want)


def test_training_runs_need_the_pointwise_loss_and_scenes_of_their_n(small_value_grid, tmp_path):
    from safeinit.selection.scene_training import (fit_any_n_selector, make_any_n_selector,
                                                   train_any_n_selector)

    section = {"hidden_units": 8, "edge_units": 8, "edge_layers": 2, "loss": "listwise",
               "bce_weight": 1.0, "learning_rate": 0.003, "weight_decay": 0.0, "epochs": 1,
               "batch_scenes": 8}
    interaction = {"value_clip": 30.0, "heading_horizon": 3.0}
    selector = make_any_n_selector({"set_net": section, "interaction": interaction}, 1,
                                   {"speed": 6.0, "danger_radius": 4.0}, small_value_grid, 0)
    scenes = {3: _scene_dict(3, 4, 4, seed=1)}
    runs = {3: (*_scenes(3, 8, seed=4), np.ones(8, int))}
    with pytest.raises(ValueError, match="pointwise loss, not 'listwise'"):
        fit_any_n_selector(selector, scenes, scenes, runs)
    with pytest.raises(ValueError, match=r"training runs of N = 5, which has no scenes"):
        train_any_n_selector({}, selector, 0.2, 0, "v6_r4", run_paths={5: [tmp_path / "x"]})


# --------------------------------------------------------------------------------------------
# the table
# --------------------------------------------------------------------------------------------
def _cell(rng, runs=40, cand=4):
    success = rng.random((runs, cand)) < 0.5
    return {"success": success, "violations": (~success).astype(float),
            "random_choice": rng.integers(cand, size=runs)}


def test_the_table_pools_per_n_over_the_evaluated_n_and_over_the_zero_shot_n():
    rng = np.random.default_rng(0)
    rows = []
    for n, zero_shot in ((3, False), (4, False), (6, True)):
        for f in range(n):
            cell = _cell(rng)
            # set_net_any scores the successful candidates higher in most runs
            good = cell["success"] + 0.3 * rng.random(cell["success"].shape)
            scores = {"set_net_any": good}
            if not zero_shot:
                scores["set_net"] = rng.random(cell["success"].shape)
            rows += any_n_cell_rows("v6_r4", n, f, cell, scores, [3, 4], zero_shot, 0.95)
    table = any_n_table(rows, 0.95)
    assert list(table.columns[:6]) == ["setting", "selector", "n_vehicles", "n_fixed",
                                       "in_training", "zero_shot"]
    pooled = table[table["n_fixed"] == "all"]
    assert set(pooled["n_vehicles"]) == {"3", "4", "6", "evaluated", "zero_shot"}
    zero = table[table["zero_shot"]]
    assert set(zero["selector"]) == {"set_net_any", "random", "rollout"}
    assert zero["mcnemar_p"].isna().all()  # no per-N set_net there
    cells6 = table[(table["n_vehicles"] == "6") & (table["n_fixed"] != "all")
                   & (table["selector"] == "set_net_any")]
    pooled6 = pooled[(pooled["n_vehicles"] == "6") & (pooled["selector"] == "set_net_any")]
    assert float(pooled6["gap_closed"].iloc[0]) == pytest.approx(cells6["gap_closed"].mean(),
                                                                 abs=1e-6)
    evaluated = pooled[(pooled["n_vehicles"] == "evaluated") & (pooled["selector"] == "set_net")]
    assert int(evaluated["n_runs"].iloc[0]) == 40 * (3 + 4)
    closure = closure_by_n(table)
    assert list(closure.columns) == ["3", "4", "6"]
    assert closure.loc["rollout"].tolist() == pytest.approx([1.0, 1.0, 1.0])
    assert closure.loc["set_net_any", "6"] > 0.5 > abs(closure.loc["set_net", "3"])
    assert pd.isna(closure.loc["set_net", "6"])


def test_the_per_n_set_net_learns_from_the_runs_and_images_only_when_asked(small_value_grid):
    """``fit_set_selector``: with the training runs and the mirror its report counts the rows it
    learned from; without them it is the scene-only network, report and weights unchanged by the
    new keys; runs with a ranking loss are refused."""
    import torch

    from safeinit.features.set_features import SetFeatureParams
    from safeinit.selection.scene_training import fit_set_selector, make_set_selector

    section = {"hidden_units": 8, "edge_units": 8, "edge_layers": 2, "loss": "pointwise",
               "bce_weight": 1.0, "learning_rate": 0.003, "weight_decay": 0.0, "epochs": 1,
               "batch_scenes": 8}
    features = SetFeatureParams.from_config({"value_clip": 30.0, "heading_horizon": 3.0}, 6.0, 4.0)

    def fitted(**kwargs):
        selector = make_set_selector(section, features, small_value_grid, 3)
        return selector, fit_set_selector(selector, train, val, **kwargs)

    train, val = _scene_dict(3, 6, 4, seed=5), _scene_dict(3, 3, 4, seed=6)
    runs = (*_scenes(3, 10, seed=7), np.arange(10) % 2)
    plain, plain_report = fitted()
    assert "training_runs" not in plain_report["dataset"] and "augment" not in plain_report
    again, _ = fitted(runs=None, augment=())
    for a, b in zip(plain.model.network_.state_dict().values(),
                    again.model.network_.state_dict().values()):
        assert torch.equal(a, b)
    more, report = fitted(runs=runs, augment=["mirror"])
    assert report["dataset"]["training_runs"] == 10
    assert report["dataset"]["train_rows"] == 2 * (6 * 4 + 10)
    assert report["augment"] == ["mirror"]
    assert not all(torch.equal(a, b) for a, b in zip(plain.model.network_.state_dict().values(),
                                                     more.model.network_.state_dict().values()))
    section["loss"] = "pairwise"
    with pytest.raises(ValueError, match="set_net: training runs .* pointwise loss, not 'pairwise'"):
        fitted(runs=runs)
