"""The online phase as a call (safeinit.selection.online_api, python -m safeinit.cli.choose) and the compiled
histogram-boosting ensemble that scores interaction_gbm online (safeinit.models.tree_scoring)."""

import json

import numpy as np
import pytest

from safeinit.features.interaction import InteractionParams
from safeinit.selection.online_api import (SceneError, TrainingArena, check_scene, choose_starts,
                                          draw_scene_candidates, load_file_selector)
from safeinit.sim.scenarios import ScenarioParams, draw_scenarios
from safeinit.selection.selectors import FeatureModelSelector, fit_selector, interaction_feature_map, save_selector

PARAMS = InteractionParams(speed=6.0, danger_radius=4.0)


def test_compiled_ensemble_is_bit_identical_to_scikit_learn():
    from sklearn.ensemble import HistGradientBoostingClassifier

    from safeinit.models.tree_scoring import compile_ensemble, predict_p1

    rng = np.random.default_rng(3)
    X = rng.normal(size=(600, 7))
    y = (X[:, 0] * X[:, 1] + 0.3 * rng.normal(size=600) > 0).astype(int)
    X[::17, 2] = np.nan  # missing values take the learned side
    model = HistGradientBoostingClassifier(max_iter=40, max_leaf_nodes=9, early_stopping=False,
                                           random_state=0).fit(X, y)
    X_new = rng.normal(size=(300, 7))
    X_new[::5, 2] = np.nan
    ensemble = compile_ensemble(model)
    np.testing.assert_array_equal(predict_p1(ensemble, X_new), model.predict_proba(X_new)[:, 1])
    with pytest.raises(ValueError, match="shape"):
        predict_p1(ensemble, X_new[:, :6])


class _Scores:
    """Scores candidate l by ``weights[l]``."""

    def __init__(self, weights):
        self.weights = np.asarray(weights, dtype=float)

    def score(self, candidates, goals, fixed_mask=None):
        return np.broadcast_to(self.weights, candidates.shape[:2]).copy()


def _scene(n=4, seed=0):
    scen = draw_scenarios(np.random.default_rng(seed), n, 1, ScenarioParams())
    return scen.original_states[0], scen.goals[0]


def test_choose_starts_draws_in_the_box_keeps_fixed_vehicles_and_takes_the_argmax():
    starts, goals = _scene()
    fixed = np.array([False, True, False, False])
    weights = np.zeros(6)
    weights[4] = 1.0
    choice = choose_starts(starts, goals, fixed, _Scores(weights), n_candidates=6, seed=5)
    assert choice.chosen == 4 and choice.candidates.shape == (6, 4, 3)
    np.testing.assert_array_equal(choice.chosen_starts, choice.candidates[4])
    np.testing.assert_array_equal(choice.candidates[:, 1], np.broadcast_to(starts[1], (6, 3)))
    assert (np.abs(choice.candidates[:, ~fixed, :2] - starts[~fixed, :2]) <= 3.0).all()
    assert not np.allclose(choice.candidates[0, 0], choice.candidates[1, 0])
    assert choice.online_ms >= 0.0
    # seeded: the same seed draws the same candidates, another seed others
    np.testing.assert_array_equal(draw_scene_candidates(starts, fixed, 6, seed=5), choice.candidates)
    assert not np.allclose(draw_scene_candidates(starts, fixed, 6, seed=6), choice.candidates)
    # ties go to the lowest index
    assert choose_starts(starts, goals, fixed, _Scores(np.ones(6)), n_candidates=6).chosen == 0


def test_bad_scenes_are_refused_with_a_clear_error():
    starts, goals = _scene()
    with pytest.raises(SceneError, match=r"starts must have shape \[N, 3\]"):
        check_scene(starts[:, :2], goals, None)
    with pytest.raises(SceneError, match=r"goals must have shape \[4, 2\]"):
        check_scene(starts, goals[:3], None)
    with pytest.raises(SceneError, match="fixed must be 4 booleans"):
        check_scene(starts, goals, [True, False])
    with pytest.raises(SceneError, match="finite"):
        check_scene(np.where(np.eye(4, 3) > 0, np.nan, starts), goals, None)
    with pytest.raises(SceneError, match="N = 4 vehicles, the selector was trained for N = 5"):
        check_scene(starts, goals, None, n_vehicles=5)


class _FixedHeading:
    """Scores a candidate by the heading of vehicle 1 as the candidates carry it."""

    def score(self, candidates, goals, fixed_mask=None):
        return np.asarray(candidates)[..., 1, 2].copy()


def test_headings_are_wrapped_before_any_feature():
    starts, goals = _scene()
    fixed = np.array([False, True, False, False])
    turned = starts.copy()
    turned[1, 2] += 14.0 * np.pi  # the same physical heading
    turned[2, 2] -= 6.0 * np.pi
    same = choose_starts(starts, goals, fixed, _FixedHeading(), n_candidates=5, seed=2)
    wrapped = choose_starts(turned, goals, fixed, _FixedHeading(), n_candidates=5, seed=2)
    np.testing.assert_allclose(wrapped.scores, same.scores, atol=1e-12)
    np.testing.assert_allclose(wrapped.candidates, same.candidates, atol=1e-12)
    assert (np.abs(wrapped.candidates[..., 2]) <= np.pi).all()
    # a heading already in [-pi, pi) is kept bit for bit (a fixed vehicle's start is its own)
    checked, _, _ = check_scene(starts, goals, None)
    np.testing.assert_array_equal(checked, starts)


def test_the_training_arena_follows_the_scenario_geometry():
    assert TrainingArena.of(4).radius == pytest.approx(10.0 + 2.0 * 1 + 2 * 3.0)
    wide = TrainingArena.of(6, {"base_radius": 20.0, "box_xy": 1.0, "unknown": 3}, 4.0)
    assert wide.radius == pytest.approx(20.0 + 2.0 * 3 + 2.0) and wide.danger_radius == 4.0
    scen = draw_scenarios(np.random.default_rng(1), 4, 500, ScenarioParams())
    assert np.hypot(*scen.original_states[..., :2].transpose(2, 0, 1)).max() <= TrainingArena.of(4).radius


def test_scenes_the_selector_cannot_judge_are_refused():
    starts, goals = _scene()
    arena = TrainingArena.of(4, danger_radius=4.0)
    check_scene(starts, goals, None, arena=arena)  # a training-like scene passes
    far = starts.copy()
    far[2, :2] = 1e5
    with pytest.raises(SceneError, match=r"start of vehicle 2 lies 1\.414e\+05 m from the origin, "
                                         r"outside the training arena \(radius 18 m\)"):
        check_scene(far, goals, None, arena=arena)
    with pytest.raises(SceneError, match="goal of vehicle 0 .* outside the training arena"):
        check_scene(starts, np.where(np.arange(4)[:, None] == 0, 1e6, goals), None, arena=arena)
    stacked = np.broadcast_to(starts[:1], (4, 3))  # four vehicles on one point
    with pytest.raises(SceneError, match="vehicles 0 and 1 start 0 m apart, closer than the danger "
                                         "radius 4 m"):
        check_scene(stacked, goals, None, arena=arena)
    with pytest.raises(SceneError, match="outside the training arena"):
        choose_starts(far, goals, None, _WithArena(arena), n_candidates=3)


class _WithArena:
    """A loaded selector (the shape of online_api.LoadedSelector) of one arena."""

    def __init__(self, arena):
        self.selector, self.n_vehicles, self.arena = _Scores(np.ones(3)), 4, arena


@pytest.fixture(scope="module")
def interaction_files(small_value_grid, tmp_path_factory):
    """A small interaction_gbm (histogram boosting) of N = 4 with its report and value grid."""
    from safeinit.models import hist_gradient_boosting_baseline
    from safeinit.reach.value_grid import save_value_grid

    root = tmp_path_factory.mktemp("selector")
    scen = draw_scenarios(np.random.default_rng(9), 4, 200, ScenarioParams())
    selector = FeatureModelSelector("interaction_gbm",
                                    hist_gradient_boosting_baseline(20, 0.1, 7, 0.0, 0),
                                    interaction_feature_map(PARAMS), grid=small_value_grid)
    labels = (np.arange(200) % 3 == 0).astype(int)
    labels[selector.features(scen.original_states, scen.goals)[:, 0] < 1.0] = 0
    report = fit_selector(selector, scen.original_states, scen.goals, labels, 0.25, 0)
    report.update(setting="v6_r4", n_vehicles=4)
    save_selector(selector, root / "interaction_gbm.skops", report, root / "interaction_gbm.json")
    save_value_grid(root / "grid.npz", small_value_grid)
    return {"root": root, "selector": selector}


def test_a_file_selector_chooses_the_highest_scoring_candidate(interaction_files, small_value_grid):
    root = interaction_files["root"]
    loaded = load_file_selector(root / "interaction_gbm.skops", root / "interaction_gbm.json",
                                grid=root / "grid.npz")
    assert loaded.n_vehicles == 4
    starts, goals = _scene(seed=2)
    choice = choose_starts(starts, goals, None, loaded, n_candidates=8, seed=1)
    expected = interaction_files["selector"].score(choice.candidates[None], goals[None])[0]
    np.testing.assert_array_equal(choice.scores, expected)
    assert choice.chosen == int(np.argmax(expected))
    with pytest.raises(FileNotFoundError, match="value grid"):
        load_file_selector(root / "interaction_gbm.skops", root / "interaction_gbm.json",
                           grid=root / "missing.npz")


def test_the_command_prints_json_and_names_bad_input(interaction_files, tmp_path, capsys):
    from safeinit.cli.choose import main

    root = interaction_files["root"]
    starts, goals = _scene(seed=4)
    scene = tmp_path / "scene.json"
    scene.write_text(json.dumps({"starts": starts.tolist(), "goals": goals.tolist(),
                                 "fixed": [False, False, True, False]}))
    files = ["--model-file", str(root / "interaction_gbm.skops"),
             "--report", str(root / "interaction_gbm.json"), "--grid", str(root / "grid.npz")]
    assert main(["--scene", str(scene), *files, "--candidates", "5", "--seed", "3"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert len(out["scores"]) == 5 and out["chosen"] == int(np.argmax(out["scores"]))
    assert out["chosen_starts"][2] == starts[2].tolist()  # the fixed vehicle stays
    scene.write_text(json.dumps({"starts": starts[:3].tolist(), "goals": goals[:3].tolist()}))
    assert main(["--scene", str(scene), *files]) == 2
    assert "N = 3 vehicles, the selector was trained for N = 4" in capsys.readouterr().err
    far = starts.copy()
    far[0, :2] = 1e5
    scene.write_text(json.dumps({"starts": far.tolist(), "goals": goals.tolist()}))
    assert main(["--scene", str(scene), *files]) == 2
    err = capsys.readouterr().err
    assert "outside the training arena" in err and len(err.strip().splitlines()) == 1


def test_the_online_call_from_files_imports_no_torch_sklearn_skops_or_mlflow(tmp_path):
    """What makes the call start in about a second: a paper_mlp selector from its files is read
    and scored with numpy (and numba) alone."""
    import subprocess
    import sys

    from safeinit.models.mlp import TorchMLPClassifier
    from safeinit.selection.selectors import paper_feature_map

    scen = draw_scenarios(np.random.default_rng(3), 4, 150, ScenarioParams())
    selector = FeatureModelSelector("paper_mlp", TorchMLPClassifier(hidden_units=5, epochs=2,
                                                                    validation_fraction=0.2),
                                    paper_feature_map({"reference": "twelve_oclock",
                                                       "heading_encoding": "raw"}))
    report = fit_selector(selector, scen.original_states, scen.goals,
                          (np.arange(150) % 2).astype(int), 0.2, 0)
    report.update(setting="v6_r4", n_vehicles=4)
    save_selector(selector, tmp_path / "paper_mlp.pt", report, tmp_path / "paper_mlp.json")
    starts, goals = _scene(seed=5)
    (tmp_path / "scene.json").write_text(json.dumps({"starts": starts.tolist(),
                                                     "goals": goals.tolist()}))
    probe = ("import json, sys; from safeinit.cli.choose import main; "
             "rc = main(['--scene', 'scene.json', '--model-file', 'paper_mlp.pt', '--report', "
             "'paper_mlp.json', '--danger-radius', '4']); "
             "print(json.dumps([rc, sorted(m for m in ('torch', 'sklearn', 'skops', 'mlflow') "
             "if m in sys.modules)]))")
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                          cwd=tmp_path, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    out, loaded = done.stdout.strip().splitlines()[-2:]
    assert json.loads(loaded) == [0, []]
    expected = selector.score(np.asarray(json.loads(out)["candidates"])[None], goals[None])[0]
    np.testing.assert_allclose(json.loads(out)["scores"], expected, rtol=0, atol=1.2e-7)
