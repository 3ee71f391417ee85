"""Shared pytest fixtures.

``small_value_grid``: a real, converged pairwise value grid of the (v=6, R_c=4) setting on a
41 x 41 x 41 grid over [-25, 25]^2 x [-pi, pi), solved once per test session (seconds).  It is
coarse but gives the same qualitative simulator results as 101^3 (see tests/test_simulator.py).
"""

import pytest


@pytest.fixture(scope="session")
def small_value_grid():
    from safeinit.hj_solver import solve_value_grid

    return solve_value_grid(6.0, 4.0, max_turn_rate=1.0, n_points=(41, 41, 41), threads=2)


@pytest.fixture(scope="session")
def small_grid_v6(small_value_grid):
    """Alias of ``small_value_grid`` (v=6, R_c=4, 41^3 on [-25, 25]^2): the same solve, shared."""
    return small_value_grid
