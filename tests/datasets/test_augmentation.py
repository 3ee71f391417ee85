"""Symmetry augmentation: the maps, the group they generate, the invariances of the interaction
features, and the simulator's symmetry on the shared 41^3 test grid."""

import numpy as np
import pytest

from safeinit.datasets.augmentation import (augment, exact_rotations, group_elements, mirror, rotate)
from safeinit.features.paper_map import feature_vector
from safeinit.features.interaction import InteractionParams, interaction_features
from safeinit.sim.scenarios import ScenarioParams, nominal_goals, nominal_starts, training_runs
from safeinit.sim.simulator import SimulationParams
from safeinit.studies.symmetry import outcome_agreement

PARAMS = InteractionParams(speed=6.0, danger_radius=4.0)


def _scenes(n, count, seed=0):
    return training_runs(np.random.default_rng(seed), n, count, ScenarioParams())


def _same_rows(a, b, atol=1e-9):
    """Every row of a has a row of b within atol (sets of points, order free)."""
    d = np.abs(a[:, None, :] - b[None, :, :])
    if a.shape[-1] == 3:  # headings compared on the circle
        d[..., 2] = np.abs((d[..., 2] + np.pi) % (2 * np.pi) - np.pi)
    return bool((d.max(axis=-1).min(axis=1) < atol).all())


@pytest.mark.parametrize("n", [3, 4, 5, 6, 7, 8])
def test_slot_rotation_and_mirror_map_slots_and_goals_to_themselves(n):
    slots, goals = nominal_starts(n), nominal_goals(n)
    for k in range(n):
        s, g = rotate(slots, goals, k)
        assert _same_rows(s, slots) and _same_rows(g, goals)
        # slot s goes to slot s + k, its goal (the antipode) with it
        np.testing.assert_allclose(s[:, :2], np.roll(slots, -k, axis=0)[:, :2], atol=1e-9)
    s, g = mirror(slots, goals)
    assert _same_rows(s, slots) and _same_rows(g, goals)
    np.testing.assert_allclose(s[:, :2], slots[(-np.arange(n)) % n, :2], atol=1e-9)


def test_mirror_twice_and_n_rotations_are_the_identity():
    states, goals = _scenes(5, 50)
    s, g = mirror(*mirror(states, goals))
    np.testing.assert_allclose(s, states, atol=1e-12)
    np.testing.assert_allclose(g, goals, atol=1e-12)
    s, g = states, goals
    for _ in range(5):
        s, g = rotate(s, g, 1)
    np.testing.assert_allclose(s[..., :2], states[..., :2], atol=1e-9)
    np.testing.assert_allclose(np.cos(s[..., 2] - states[..., 2]), 1.0, atol=1e-12)
    np.testing.assert_allclose(g, goals, atol=1e-9)
    assert (s[..., 2] >= -np.pi).all() and (s[..., 2] < np.pi).all()


def test_mirror_reflects_positions_and_headings():
    s, g = mirror(np.array([[1.0, 2.0, 0.5], [0.0, -1.0, -np.pi / 2]]), np.array([[3.0, 4.0],
                                                                                 [0.0, 1.0]]))
    np.testing.assert_allclose(s, [[1.0, -2.0, -0.5], [0.0, 1.0, np.pi / 2]])
    np.testing.assert_allclose(g, [[3.0, -4.0], [0.0, -1.0]])


def test_group_elements_and_the_exact_rotations():
    assert group_elements(5, []) == [(False, 0)]
    assert len(group_elements(5, ["rotate"])) == 5
    assert len(group_elements(5, ["rotate", "mirror"])) == 10
    assert group_elements(5, ["mirror"]) == [(False, 0), (True, 0)]
    assert exact_rotations(4) == [0, 1, 2, 3]
    assert exact_rotations(5) == [0]
    assert exact_rotations(6) == [0, 3]
    assert exact_rotations(8) == [0, 2, 4, 6]
    with pytest.raises(ValueError, match="unknown augmentation"):
        group_elements(4, ["flip"])


@pytest.mark.parametrize("n", [4, 5, 6])
def test_exact_maps_keep_each_vehicle_in_the_box_of_its_new_slot(n):
    """The region of a slot is an axis-aligned box: the mirror and the quarter-turn rotations keep
    a region draw inside the box of the image slot; a rotation by 2 pi / N for N = 5 or 6 does not
    (the augmented positions then come from rotated boxes)."""
    box = ScenarioParams().box_xy
    slots = nominal_starts(n)
    states, goals = _scenes(n, 400)

    def inside(s):
        # each vehicle within the box of its nearest slot
        d = np.abs(s[:, :, None, :2] - slots[None, None, :, :2]).max(axis=-1).min(axis=-1)
        return bool((d <= box + 1e-9).all())

    assert inside(states)
    assert inside(mirror(states, goals)[0])
    for k in exact_rotations(n):
        assert inside(rotate(states, goals, k)[0])
    if n in (5, 6):
        assert not inside(rotate(states, goals, 1)[0])


def test_augment_stacks_images_with_their_labels():
    states, goals = _scenes(4, 7)
    labels = np.arange(7) % 2
    s, g, y = augment(states, goals, labels, ["rotate", "mirror"])
    assert s.shape == (56, 4, 3) and g.shape == (56, 4, 2) and y.shape == (56,)
    np.testing.assert_array_equal(s[:7], states)
    np.testing.assert_array_equal(y, np.tile(labels, 8))
    s0, g0, y0 = augment(states, goals, labels, [])
    np.testing.assert_array_equal(s0, states)
    with pytest.raises(ValueError, match="labels"):
        augment(states, goals, labels[:3], ["mirror"])


def test_interaction_features_are_invariant_under_the_maps(small_value_grid):
    """Rotation: exact up to rounding (only relative quantities enter). Mirror: V_ij of the
    mirrored pair is V at (x, -y, -psi), equal up to the grid's mirror asymmetry and the
    interpolation at mirrored points (same cell, mirrored weights); every other column exactly."""
    states, goals = _scenes(5, 60, seed=3)
    base = interaction_features(states, goals, small_value_grid, PARAMS)
    for k in range(1, 5):
        np.testing.assert_allclose(interaction_features(*rotate(states, goals, k),
                                                        small_value_grid, PARAMS), base,
                                   atol=1e-6)
    mirrored = interaction_features(*mirror(states, goals), small_value_grid, PARAMS)
    np.testing.assert_allclose(mirrored, base, atol=1e-3)


def test_the_paper_feature_map_is_not_invariant():
    """What augmentation can add: the ordered-state map changes under the maps."""
    states, goals = _scenes(5, 60, seed=4)
    base = feature_vector(states, goals)
    assert np.abs(feature_vector(*rotate(states, goals, 1)) - base).max() > 0.1
    assert np.abs(feature_vector(*mirror(states, goals)) - base).max() > 0.1


@pytest.mark.parametrize("n", [4, 5])
def test_the_simulator_respects_rotation_and_mirror(small_value_grid, n):
    """Outcomes (success, violations, arrival times) of scenes and their images. Measured on this
    41^3 fixture (and on both committed 101^3 grids, docs/symmetry_check.csv): every one of 1000
    runs per N in 4..6 agrees under rotate-by-one, rotate-by-N//2 and mirror; the bound 0.99
    leaves room for a rare index tie-break flipped by a later solver or controller change."""
    params = SimulationParams(speed=6.0, danger_radius=4.0)
    states, goals = _scenes(n, 300, seed=10 + n)
    for mirrored, k in ((False, 1), (False, n // 2), (True, 0)):
        r = outcome_agreement(states, goals, small_value_grid, params, mirrored, k, threads=2)
        assert r["success"] >= 0.99 and r["violations"] >= 0.99 and r["arrival"] >= 0.99
        assert abs(r["success_rate_original"] - r["success_rate_image"]) <= 0.01
