"""Shared pytest fixtures and constants (the repository root ``REPO``, the ``SNAKEMAKE`` runner).

``small_value_grid``: a real, converged pairwise value grid of the (v=6, R_c=4) setting on a
41 x 41 x 41 grid over [-25, 25]^2 x [-pi, pi).  It is solved once and kept in pytest's cache
directory (``.pytest_cache``, git-ignored), keyed by the solver parameters and the sources of
``hj_solver.py`` and ``pair_system.py``, so a change of the solver re-solves it; ``pytest --cache-clear`` does too.
Coarse, but it gives the same qualitative simulator results as 101^3 (see test_simulator.py).

``saved_figures``: the matplotlib figures a test's code saves, to check what they show (the
helpers of ``tests/_figures.py`` read axes, labels, arrows, circles, lines and legends).
"""

import hashlib
import json
import sys
from dataclasses import asdict
from pathlib import Path

import safeinit  # noqa: F401  first: it pins the CPU kernels before numpy and torch load

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from safeinit.core.specs import SolverOptions  # noqa: E402

#: The repository's root (tests import it: ``from conftest import REPO``).
REPO = Path(__file__).resolve().parents[1]
#: The Snakemake of the environment that runs the tests (beside its python), for workflow tests.
SNAKEMAKE = Path(sys.executable).with_name("snakemake")

#: ``solve_value_grid``'s arguments of ``small_value_grid`` (the solver's other options default)
SMALL_GRID = dict(speed=6.0, danger_radius=4.0, max_turn_rate=1.0,
                  options=SolverOptions(n_points=(41, 41, 41)))


@pytest.fixture(scope="session")
def small_value_grid(request):
    from safeinit.reach import hj_solver
    from safeinit.reach import pair_system
    from safeinit.reach.value_grid import load_value_grid, save_value_grid

    source = Path(hj_solver.__file__).read_bytes() + Path(pair_system.__file__).read_bytes()
    key = hashlib.sha256(source + json.dumps(SMALL_GRID, sort_keys=True, default=asdict).encode()).hexdigest()[:16]
    path = Path(request.config.cache.mkdir("safeinit_value_grids")) / f"grid_{key}.npz"
    if path.exists():
        try:
            return load_value_grid(path)
        except Exception:  # a damaged cache file is simply solved again
            path.unlink()
    grid = hj_solver.solve_value_grid(**SMALL_GRID, threads=2)
    save_value_grid(path, grid)
    return grid


def states_in_band(grid, n, low, high, rng):
    """``n`` uniform random relative states on ``grid``'s x/y extent (any heading) with
    ``low < V < high``, drawn 5000 at a time from ``rng``."""
    found = []
    while sum(len(f) for f in found) < n:
        cand = np.column_stack([rng.uniform(grid.x[0], grid.x[-1], 5000),
                                rng.uniform(grid.y[0], grid.y[-1], 5000),
                                rng.uniform(-np.pi, np.pi, 5000)])
        v, _ = grid.lookup(cand)
        found.append(cand[(v > low) & (v < high)])
    return np.concatenate(found)[:n]


@pytest.fixture(scope="session")
def small_grid_v6(small_value_grid):
    """Alias of ``small_value_grid`` (v=6, R_c=4, 41^3 on [-25, 25]^2): the same solve, shared."""
    return small_value_grid


@pytest.fixture
def saved_figures(monkeypatch):
    """The matplotlib figures that the code under test saves, in order of saving.

    ``Figure.savefig`` still writes the file; it only keeps a reference to the figure first, so a
    test can read what the figure shows (axes, labels, artists) after the function has closed it
    (``plt.close`` forgets the figure in pyplot; its artists stay readable)."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    saved = []
    savefig = Figure.savefig

    def keeping(self, *args, **kwargs):
        saved.append(self)
        return savefig(self, *args, **kwargs)

    monkeypatch.setattr(Figure, "savefig", keeping)
    return saved
