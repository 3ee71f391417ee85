"""The assignment integer program: exact search against scipy's MILP, and its structural claims."""

import itertools

import numpy as np
import pytest

from safeinit.sim.assignment import (
    NONE,
    assign_avoiders,
    assign_avoiders_milp,
    assign_avoiders_into,
    assign_avoiders_nb,
    assignment_work,
    is_feasible,
    objective_tuple,
)

THRESHOLD = 1.5


def random_previous(rng, n):
    """A random last-step assignment (partner or none per vehicle, never itself)."""
    previous = rng.integers(-1, n, size=n)
    previous[previous == np.arange(n)] = NONE
    return previous


def random_instance(rng, n):
    """Values, levels and a previous assignment with a random conflict pattern."""
    values = rng.uniform(-3.0, 6.0, size=(n, n))
    values[rng.random((n, n)) < 0.15] = np.inf  # far pairs
    levels = (THRESHOLD,) if rng.random() < 0.6 else (THRESHOLD, 3.0)
    return values, levels, random_previous(rng, n)


def conflict_values(n, pairs, rng):
    """Values with exactly the unordered ``pairs`` in conflict (both directions random)."""
    values = np.full((n, n), 10.0)
    for i, j in pairs:
        values[i, j], values[j, i] = rng.uniform(-1.0, 1.4, size=2)
    return values


@pytest.mark.slow  # 2000 MILP solves: 16 s on a quiet machine (the fast tier keeps the 120 below)
@pytest.mark.parametrize("order", ["keep_first", "value_first"])
@pytest.mark.parametrize("prefer_positive", [False, True])
def test_exact_objective_equals_milp_on_random_instances(order, prefer_positive):
    """Thousands of instances in all: the exact search attains the MILP's lexicographic optimum."""
    rng = np.random.default_rng([11, order == "keep_first", prefer_positive])
    for _ in range(500):
        n = int(rng.integers(2, 8))
        values, levels, previous = random_instance(rng, n)
        exact = assign_avoiders(values, levels, previous, order, prefer_positive)
        reference = assign_avoiders_milp(values, levels, previous, order, prefer_positive,
                                         method="weighted")
        assert is_feasible(values, exact, levels)
        assert is_feasible(values, reference, levels)
        assert objective_tuple(values, exact, levels, previous, order, prefer_positive) == \
            objective_tuple(values, reference, levels, previous, order, prefer_positive)


def test_exact_partner_vector_equals_sequential_milp_with_tie_break():
    """With the tie-break (d) solved level by level too, the whole partner vector agrees."""
    rng = np.random.default_rng(12)
    for k in range(120):
        n = int(rng.integers(2, 7))
        values, levels, previous = random_instance(rng, n)
        order = ("keep_first", "value_first")[k % 2]
        prefer_positive = bool(k % 3 == 0)
        exact = assign_avoiders(values, levels, previous, order, prefer_positive)
        reference = assign_avoiders_milp(values, levels, previous, order, prefer_positive)
        np.testing.assert_array_equal(exact, reference)


def test_every_three_vehicle_conflict_pattern_is_fully_covered():
    rng = np.random.default_rng(13)
    all_pairs = [(0, 1), (0, 2), (1, 2)]
    for size in range(4):
        for pairs in itertools.combinations(all_pairs, size):
            for _ in range(20):
                values = conflict_values(3, pairs, rng)
                partner = assign_avoiders(values, (THRESHOLD,), random_previous(rng, 3))
                covered = {frozenset((i, j)) for i, j in enumerate(partner) if j != NONE}
                assert covered == {frozenset(p) for p in pairs}


def test_triangle_becomes_a_directed_cycle():
    values = conflict_values(3, [(0, 1), (0, 2), (1, 2)], np.random.default_rng(14))
    partner = assign_avoiders(values)
    assert sorted(partner) == [0, 1, 2]  # every vehicle avoids one other, all pairs covered


def test_four_vehicles_all_in_conflict_cover_exactly_four_of_six_pairs():
    rng = np.random.default_rng(15)
    pairs = list(itertools.combinations(range(4), 2))
    for _ in range(50):
        partner = assign_avoiders(conflict_values(4, pairs, rng))
        assert np.all(partner != NONE)
        assert len({frozenset((i, j)) for i, j in enumerate(partner)}) == 4


def test_no_non_conflict_pair_is_ever_assigned():
    rng = np.random.default_rng(16)
    for _ in range(2000):
        n = int(rng.integers(2, 8))
        values, levels, previous = random_instance(rng, n)
        partner = assign_avoiders(values, levels, previous)
        for i, j in enumerate(partner):
            if j != NONE:
                assert min(values[i, j], values[j, i]) <= max(levels)
                assert partner[j] != i


def test_objective_order_changes_the_result():
    """Vehicle 0 avoided 1 last step, but now 1 has the lower value: the two orders disagree."""
    values = np.array([[np.inf, 1.0], [0.5, np.inf]])
    previous = np.array([1, NONE])
    np.testing.assert_array_equal(assign_avoiders(values, previous=previous), [1, NONE])
    np.testing.assert_array_equal(
        assign_avoiders(values, previous=previous, objective_order="value_first"), [NONE, 0])


def test_prefer_positive_avoider_changes_the_result():
    """A triangle: coverage alone is indifferent between the two directed cycles."""
    # cycle 0->1->2->0 has avoiders' values (V01, V12, V20); the other cycle (V02, V21, V10)
    values = np.array([[np.inf, -0.5, 1.0],
                       [1.2, np.inf, -0.2],
                       [1.3, 1.1, np.inf]])
    # lower-value directions 0->1, 1->2, 0->2: the cycle 0->1->2->0 scores 2+2+1, the other
    # 2+1+1, so without the option the first cycle wins although two of its avoiders are unsafe
    plain = assign_avoiders(values)
    positive = assign_avoiders(values, prefer_positive_avoider=True)
    assert objective_tuple(values, positive, prefer_positive_avoider=True)[1] == 3
    assert sum(values[i, j] > 0 for i, j in enumerate(plain)) < 3
    np.testing.assert_array_equal(positive, [2, 0, 1])


def test_ties_pick_the_lexicographically_smallest_partner_vector():
    values = np.full((3, 3), 0.5)  # every pair in conflict, all values equal
    np.testing.assert_array_equal(assign_avoiders(values), [1, 2, 0])
    np.testing.assert_array_equal(assign_avoiders(np.full((2, 2), 0.5)), [1, NONE])


def test_danger_levels_weigh_the_more_dangerous_pair():
    """Path 0-1-2: vehicle 1 takes the lower-value direction of the deeper conflict."""
    values = np.full((3, 3), 10.0)
    values[1, 0], values[0, 1] = 1.0, 1.1  # pair {0,1}: below both levels, 1->0 lower
    values[1, 2], values[2, 1] = 2.5, 2.6  # pair {1,2}: below 3.0 only, 1->2 lower
    # two levels: 1->0 (2*2) + 2->1 (1) = 5 beats 1->2 (2*1) + 0->1 (2) = 4
    np.testing.assert_array_equal(assign_avoiders(values, (1.5, 3.0)), [NONE, 0, 1])
    # one level: 3 against 3, the tie goes to the smallest partner vector
    np.testing.assert_array_equal(assign_avoiders(values, (3.0,)), [1, 2, NONE])


def test_large_team_is_exact_and_numba_callable():
    """Any N works; the numba entry point takes arrays directly."""
    rng = np.random.default_rng(17)
    values = rng.uniform(-1.0, 1.0, size=(12, 12))
    partner = assign_avoiders_nb(values, np.array([THRESHOLD]), np.full(12, NONE, np.int64),
                                 True, False)
    assert np.all(partner != NONE) and is_feasible(values, partner)


@pytest.mark.parametrize("n", [2, 5, 9])
def test_one_workspace_serves_every_step_with_the_fresh_answer(n):
    """The simulator keeps one AssignmentWork per run: reused over instances of every kind
    (conflicts, none, one component or several, either objective order), it must give what a
    fresh call gives, so every array it reads is reset."""
    rng = np.random.default_rng(n)
    work = assignment_work(n)
    for k in range(300):
        values, levels, previous = random_instance(rng, n)
        if k % 7 == 0:
            values[:] = np.inf                       # a step without conflicts
        levels = np.asarray(levels)
        keep_first, prefer_positive = bool(k % 2), bool(k % 3 == 0)
        assign_avoiders_into(values, levels, previous, keep_first, prefer_positive, work)
        want = assign_avoiders_nb(values, levels, previous, keep_first, prefer_positive)
        np.testing.assert_array_equal(work.partner, want)


def test_invalid_inputs_are_rejected():
    with pytest.raises(ValueError, match="square"):
        assign_avoiders(np.zeros((2, 3)))
    with pytest.raises(ValueError, match="NaN"):
        assign_avoiders(np.full((2, 2), np.nan))
    with pytest.raises(ValueError, match="objective_order"):
        assign_avoiders(np.zeros((2, 2)), objective_order="bogus")
    with pytest.raises(ValueError, match="previous"):
        assign_avoiders(np.zeros((2, 2)), previous=[5, 0])
