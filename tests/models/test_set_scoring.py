"""The set network's numba online phase (safeinit.models.set_scoring) against its references.

The pair-feature kernel against the numpy formulation (bit for bit), the fused scene scorer
against the row scorer (bit for bit) and against torch's forward pass (float32 rounding), for
every architecture option, chunk remainders and widths that are not multiples of the 4 x 4
blocks, and the same bits on any number of threads.
"""

import math

import numpy as np
import pytest
import torch

from safeinit.features.set_features import (SetFeatureParams, set_feature_matrix, set_features,
                                            set_features_numpy)
from safeinit.models.set_network import SetNetworkRanker
from safeinit.models.set_scoring import CHUNK_SCENES, compile_set_network, row_scores, scene_scores

PARAMS = SetFeatureParams(speed=6.0, danger_radius=4.0)


def _scenes(n, count, seed=0, spread=1.0):
    from safeinit.sim.scenarios import ScenarioParams, training_runs

    states, goals = training_runs(np.random.default_rng(seed), n, count, ScenarioParams())
    return states * np.array([spread, spread, 1.0]), goals * spread


def _random_network(n, hidden, edge_units=None, edge_layers=2, seed=0, X=None):
    """A SetNetworkRanker with seeded initial weights (no training), standardised on ``X``."""
    model = SetNetworkRanker(hidden_units=hidden, edge_units=edge_units, edge_layers=edge_layers)
    X = np.random.default_rng(seed).normal(size=(20, n * 6 + n * n * 13)) if X is None else X
    vehicle, pair, _ = model._tensors(X)
    net = model._initial_network([(vehicle, pair)], torch.Generator().manual_seed(seed))
    model.network_ = net.eval()
    model.n_vehicles_ = n
    model.classes_ = np.array([0, 1])
    return model


@pytest.mark.parametrize("n", [2, 3, 5, 7])
def test_pair_kernel_matches_the_numpy_reference_bit_for_bit(small_value_grid, n):
    # spread 1.6: some pairs leave the 41^3 grid's extent (V clipped to value_clip)
    states, goals = _scenes(n, 40, seed=n, spread=1.6)
    v_kernel, p_kernel = set_features(states, goals, small_value_grid, PARAMS)
    v_numpy, p_numpy = set_features_numpy(states, goals, small_value_grid, PARAMS)
    assert np.array_equal(v_kernel, v_numpy)
    assert np.array_equal(p_kernel, p_numpy)
    off = ~np.eye(n, dtype=bool)
    values = p_kernel[:, off, 0]
    assert (values == PARAMS.value_clip).any() and (values < PARAMS.value_clip).any()
    assert np.all(p_kernel[:, np.arange(n), np.arange(n)] == 0.0)


@pytest.mark.parametrize("hidden, edge_units, edge_layers", [(8, None, 2), (6, 3, 2), (5, None, 1),
                                                             (9, 7, 1)])
def test_scene_scores_equal_row_scores_and_follow_torch(small_value_grid, hidden, edge_units,
                                                        edge_layers):
    n = 4
    count = 2 * CHUNK_SCENES + 7          # two full chunks and a remainder
    states, goals = _scenes(n, count, seed=hidden)
    X = set_feature_matrix(states, goals, small_value_grid, PARAMS)
    model = _random_network(n, hidden, edge_units, edge_layers, seed=hidden, X=X)
    net = compile_set_network(model)
    by_rows = row_scores(net, X, n)
    by_scenes = scene_scores(net, states, goals, small_value_grid, PARAMS)
    assert np.array_equal(by_rows, by_scenes)
    assert np.array_equal(model.decision_function(X), by_rows)
    assert np.array_equal(model.scene_decision_function(states, goals, small_value_grid, PARAMS),
                          by_rows)
    torch_scores = model.torch_decision_function(X)
    assert np.ptp(torch_scores) > 0.01                 # the scores are not all alike
    np.testing.assert_allclose(by_rows, torch_scores, rtol=0, atol=2e-5)


def test_the_bits_do_not_depend_on_threads_or_chunks(small_value_grid):
    n = 3
    states, goals = _scenes(n, 3 * CHUNK_SCENES + 5, seed=11)
    net = compile_set_network(_random_network(n, 12, seed=2))
    one = scene_scores(net, states, goals, small_value_grid, PARAMS, threads=1)
    two = scene_scores(net, states, goals, small_value_grid, PARAMS, threads=2)
    assert np.array_equal(one, two)
    # a scene's score does not depend on the scenes scored with it
    alone = np.concatenate([scene_scores(net, states[k:k + 1], goals[k:k + 1], small_value_grid,
                                         PARAMS) for k in (0, 17, CHUNK_SCENES + 3)])
    assert np.array_equal(alone, one[[0, 17, CHUNK_SCENES + 3]])


def test_bad_scenes_are_refused_with_a_clear_error(small_value_grid):
    model = _random_network(4, 8)
    states, goals = _scenes(4, 3)
    with pytest.raises(ValueError, match="N = 3.*fitted on N = 4"):
        model.scene_decision_function(states[:, :3], goals[:, :3], small_value_grid, PARAMS)
    bad = states.copy()
    bad[0, 1, 0] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        model.scene_decision_function(bad, goals, small_value_grid, PARAMS)
    with pytest.raises(ValueError, match="finite"):
        X = set_feature_matrix(states, goals, small_value_grid, PARAMS)
        X[0, 0] = np.inf
        model.decision_function(X)
