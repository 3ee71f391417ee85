"""Selectors: the interface, the interaction features' invariances, the tables' statistics."""

import numpy as np
import pandas as pd
import pytest

from safeinit.evaluation.statistics import gap_closed, mcnemar_exact, oracle_choice
from safeinit.features.interaction import (InteractionParams, interaction_feature_names,
                                  interaction_features, n_interaction_features)
from safeinit.sim.scenarios import ScenarioParams, draw_scenarios
from safeinit.evaluation.selector_tables import (cell_choices, hybrid_choice, pooled_rows, readme_table,
                                      selector_rows, selectors_table)
from safeinit.selection.selectors import (ConstantSelector, FeatureModelSelector, OutcomeSelector, choose,
                                fit_selector, interaction_feature_map, load_selector,
                                save_selector, timed_choice)

PARAMS = InteractionParams(speed=6.0, danger_radius=4.0)


def _cell(rng, runs=40, n_cand=6, n=4):
    candidates = rng.uniform(-10, 10, size=(runs, n_cand, n, 3))
    goals = rng.uniform(-10, 10, size=(runs, n, 2))
    fixed = np.zeros((runs, n), dtype=bool)
    success = rng.random((runs, n_cand)) < 0.4
    violations = np.where(success, 0, rng.integers(1, 4, size=(runs, n_cand)))
    return {"candidates": candidates, "goals": goals, "fixed_mask": fixed, "success": success,
            "violations": violations, "random_choice": rng.integers(0, n_cand, size=runs)}


def _scenes(n, count, seed=0):
    scen = draw_scenarios(np.random.default_rng(seed), n, count, ScenarioParams())
    return scen.original_states, scen.goals


def test_constant_scores_choose_like_a_fixed_index():
    cell = _cell(np.random.default_rng(1))
    scores = np.zeros(6)
    scores[3] = 1.0
    choice, s, seconds = timed_choice(ConstantSelector(scores), cell["candidates"], cell["goals"],
                                      cell["fixed_mask"])
    assert (choice == 3).all() and s.shape == (40, 6) and seconds >= 0.0
    # all scores equal: ties go to the lowest index
    assert (choose(ConstantSelector(np.ones(6)).score(cell["candidates"], cell["goals"])) == 0).all()


def test_selector_handed_the_outcomes_chooses_like_the_oracle():
    rng = np.random.default_rng(2)
    cell = _cell(rng)
    cell["success"][:5] = False  # runs without any success: fewest violations
    selector = OutcomeSelector(cell["success"], cell["violations"])
    choice = choose(selector.score(cell["candidates"], cell["goals"], cell["fixed_mask"]))
    np.testing.assert_array_equal(choice, oracle_choice(cell["success"], cell["violations"]))
    # and the table's rollout is that choice
    choices = cell_choices(cell, {}, None, [])
    np.testing.assert_array_equal(choices["rollout"], choice)


def test_hybrid_with_all_candidates_is_rollout_and_with_one_is_the_argmax():
    rng = np.random.default_rng(3)
    cell = _cell(rng)
    scores = rng.random(cell["success"].shape)
    # k = L is rollout: the same outcome as the oracle in every run (among equally good
    # candidates the hybrid keeps the higher-scored one, the oracle the lowest index)
    rows = np.arange(40)
    full = hybrid_choice(scores, cell["success"], cell["violations"], 6)
    oracle = oracle_choice(cell["success"], cell["violations"])
    np.testing.assert_array_equal(cell["success"][rows, full], cell["success"][rows, oracle])
    np.testing.assert_array_equal(cell["violations"][rows, full], cell["violations"][rows, oracle])
    np.testing.assert_array_equal(hybrid_choice(scores, cell["success"], cell["violations"], 1),
                                  np.argmax(scores, axis=1))
    k2 = hybrid_choice(scores, cell["success"], cell["violations"], 2)
    top2 = np.argsort(-scores, axis=1)[:, :2]
    assert all(k2[r] in top2[r] for r in range(len(k2)))
    # a success in the top two is found whenever there is one
    has = cell["success"][rows[:, None], top2].any(axis=1)
    assert (cell["success"][rows, k2] == has).all()


@pytest.mark.parametrize("n", [4, 5, 6])
def test_interaction_features_invariant_to_relabelling(small_value_grid, n):
    states, goals = _scenes(n, 30)
    base = interaction_features(states, goals, small_value_grid, PARAMS)
    assert base.shape == (30, n_interaction_features(n)) == (30, len(interaction_feature_names(n)))
    assert np.isfinite(base).all()
    perm = np.random.default_rng(n).permutation(n)
    np.testing.assert_array_equal(
        interaction_features(states[:, perm], goals[:, perm], small_value_grid, PARAMS), base)


@pytest.mark.parametrize("n", [4, 5, 6])
def test_interaction_features_invariant_to_rotation_by_the_slot_spacing(small_value_grid, n):
    states, goals = _scenes(n, 30, seed=10 + n)
    base = interaction_features(states, goals, small_value_grid, PARAMS)
    for k in (1, 2):
        a = 2.0 * np.pi * k / n
        rot = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
        r_states = states.copy()
        r_states[..., :2] = states[..., :2] @ rot.T
        r_states[..., 2] = (states[..., 2] + a + np.pi) % (2 * np.pi) - np.pi
        np.testing.assert_allclose(
            interaction_features(r_states, goals @ rot.T, small_value_grid, PARAMS), base,
            rtol=1e-7, atol=1e-7)
    # and the features do see the scene: moving one vehicle changes them
    moved = states.copy()
    moved[:, 0, :2] += 2.0
    assert not np.allclose(interaction_features(moved, goals, small_value_grid, PARAMS), base)


@pytest.mark.parametrize("n", [2, 4, 6])
def test_interaction_kernel_gives_the_bits_of_the_numpy_formulation(small_value_grid, n):
    from safeinit.features.interaction import interaction_features_numpy

    states, goals = _scenes(n, 200, seed=11 + n)
    states[:5, 0, :2] += 40.0  # some pairs off the grid (V = +inf, clipped)
    states[5, 1] = states[5, 0]  # coincident vehicles (zero relative velocity)
    goals[6] = states[6, :, :2]  # at the goal (zero range)
    fast = interaction_features(states, goals, small_value_grid, PARAMS)
    np.testing.assert_array_equal(fast, interaction_features_numpy(states, goals,
                                                                   small_value_grid, PARAMS))
    bad = states.copy()
    bad[0, 0, 0] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        interaction_features(bad, goals, small_value_grid, PARAMS)


def test_interaction_selector_fits_saves_and_loads(small_value_grid, tmp_path):
    from safeinit.models import hist_gradient_boosting_baseline

    states, goals = _scenes(4, 120, seed=5)
    first = interaction_features(states, goals, small_value_grid, PARAMS)[:, 0]
    labels = (first > np.median(first)).astype(int)
    selector = FeatureModelSelector("interaction_gbm",
                                    hist_gradient_boosting_baseline(20, 0.1, 7, 0.0, 0),
                                    interaction_feature_map(PARAMS), grid=small_value_grid)
    report = fit_selector(selector, states, goals, labels, 0.25, 0)
    assert report["validation"]["auc"] > 0.9
    save_selector(selector, tmp_path / "s.skops", report, tmp_path / "s.json")
    loaded = load_selector("interaction_gbm", tmp_path / "s.skops", report_path=tmp_path / "s.json",
                           grid=small_value_grid)
    cand = np.stack([states[:20], states[20:40]], axis=1)
    np.testing.assert_array_equal(loaded.score(cand, goals[:20]), selector.score(cand, goals[:20]))
    # the compiled ensemble scores with the bits of scikit-learn's predict_proba
    X = loaded.features(cand.reshape(-1, 4, 3), np.repeat(goals[:20], 2, axis=0))
    assert loaded._compiled is not None
    np.testing.assert_array_equal(loaded.predict_p1(X), loaded.model.predict_proba(X)[:, 1])


def test_ccw_selector_scores_like_the_evaluation():
    from safeinit.models import logistic_baseline
    from safeinit.evaluation.cells import score_candidates

    rng = np.random.default_rng(4)
    states, goals = _scenes(5, 200, seed=6)
    from safeinit.features.paper_map import feature_vector
    model = logistic_baseline().fit(feature_vector(states, goals), rng.integers(0, 2, 200))
    selector = FeatureModelSelector("logistic", model, {"map": "ccw", "reference": "midway",
                                                        "heading_encoding": "cos_sin"})
    cand = np.stack([states[:100], states[100:]], axis=1)
    np.testing.assert_allclose(selector.score(cand, goals[:100]),
                               score_candidates(model, cand, goals[:100], "cos_sin", "midway"))


def test_rows_gap_and_mcnemar_against_paper_mlp_per_cell_and_pooled():
    rng = np.random.default_rng(7)
    rows = []
    for f in range(3):
        cell = _cell(rng)
        scores = {"paper_mlp": rng.random((40, 6)), "other": rng.random((40, 6))}
        choices = cell_choices(cell, scores, "other", [2])
        assert set(choices) == {"paper_mlp", "other", "random", "rollout", "hybrid_2"}
        rows += selector_rows("s", 4, f, cell, choices, 0.95)
        mine = {r["selector"]: r for r in rows[-5:]}
        runs = np.arange(40)
        ok = cell["success"][runs, choices["other"]]
        ref = cell["success"][runs, choices["paper_mlp"]]
        assert mine["other"]["mcnemar_b"] == np.count_nonzero(ok & ~ref)
        assert mine["paper_mlp"]["mcnemar_b"] == mine["paper_mlp"]["mcnemar_c"] == 0
        assert mine["other"]["gap_closed"] == pytest.approx(gap_closed(
            100 * ok.mean(), 100 * cell["success"].mean(), mine["rollout"]["p_s"]))
        assert mine["rollout"]["gap_closed"] == pytest.approx(1.0)
    df = pd.DataFrame(rows)
    pooled = {r["selector"]: r for r in pooled_rows(df, 0.95)}
    other = df[df["selector"] == "other"]
    b, c = int(other["mcnemar_b"].sum()), int(other["mcnemar_c"].sum())
    assert pooled["other"]["mcnemar_p"] == pytest.approx(mcnemar_exact(b, c))
    assert pooled["other"]["gap_closed"] == pytest.approx(other["gap_closed"].mean())
    assert pooled["other"]["n_runs"] == 120
    table = selectors_table(rows, 0.95)
    assert len(table) == 15 + 5 and (table["n_vehicles"] == "all").sum() == 5
    timing = pd.DataFrame([{"selector": s, "online_time_s": 0.001, "how": "measured"}
                           for s in pooled])
    text = readme_table([table], [timing])
    assert text.count("\n") == 1 + 5 and "| other |" in text


def test_cell_file_problems_name_the_file(tmp_path):
    from safeinit.core.io import DataFileError, write_npz_atomic
    from safeinit.evaluation.selector_tables import read_cell

    with pytest.raises(DataFileError, match="fixed0.npz: file not found"):
        read_cell(tmp_path / "fixed0.npz")
    path = tmp_path / "fixed1.npz"
    write_npz_atomic(path, {"success": np.ones((2, 3), dtype=bool)})
    with pytest.raises(DataFileError, match=r"fixed1.npz: evaluation cell lacks arrays \['candidates'"):
        read_cell(path)
    bad = tmp_path / "fixed2.npz"
    bad.write_bytes(b"not a zip")
    with pytest.raises(DataFileError, match="fixed2.npz: not a readable .npz file"):
        read_cell(bad)
    unchecked = tmp_path / "fixed3.npz"
    np.savez(unchecked, success=np.ones((2, 3), dtype=bool))
    with pytest.raises(DataFileError, match="fixed3.npz: has no checksum"):
        read_cell(unchecked)


def test_selector_config_fills_defaults_key_by_key():
    from safeinit.selection.registry import DEFAULTS, selector_config

    out = selector_config({"selectors": {"interaction_gbm": {"max_iter": 5}, "hybrid_k": [4]}})
    assert out["interaction_gbm"] == {**DEFAULTS["interaction_gbm"], "max_iter": 5}
    assert out["hybrid_k"] == [4] and out["learned"] == DEFAULTS["learned"]
    assert selector_config({}) == DEFAULTS


def test_the_selector_defaults_are_the_schemas_and_config_yaml_states_them():
    import dataclasses
    from pathlib import Path

    import yaml

    from safeinit.selection.registry import DEFAULTS
    from safeinit.selection.selector_kind import SelectorKind

    root = Path(__file__).resolve().parents[2]
    schema = yaml.safe_load((root / "workflow/schemas/config.schema.yaml").read_text())
    props = schema["properties"]["selectors"]["properties"]
    assert DEFAULTS["set_net"]["hidden_units"] == props["set_net"]["properties"]["hidden_units"]["default"]
    assert DEFAULTS["interaction"]["meet_window"] == props["interaction"]["properties"]["meet_window"]["default"]
    assert set(DEFAULTS) == set(props)  # every key of the section has a default
    # no selector module restates a default: a kind names its sections, the schema their keys
    assert "defaults" not in {f.name for f in dataclasses.fields(SelectorKind)}
    assert yaml.safe_load((root / "config.yaml").read_text())["selectors"] == DEFAULTS
