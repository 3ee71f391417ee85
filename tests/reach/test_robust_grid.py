"""The robust value grid (docs/method.md section 2a, "Robust grid"): the pair system with a
bounded turn-rate disturbance ``|d| <= d_max`` on both cars, solved by the same solver.

* a zero disturbance is the nominal solve, bit for bit, and keeps the params and metadata as
  they were (no ``disturbance`` key);
* a disturbance that leaves the avoider no authority, or a negative one, is refused (the
  config's check: tests/pipeline/test_config.py; the robust Hamiltonian against the brute-force
  max-min and its dissipation bounds: tests/reach/test_pair_system.py);
* the robust unsafe set contains the nominal one and grows with ``d_max``; the solve meets
  its stopping rule;
* a grid file records its disturbance and is refused for another one;
* closed loop: from robust ``V`` above the threshold, the evader's optimal turn keeps the pair
  apart against the worst-case pursuer and both worst-case disturbances.

Grids: (v = 6, R_c = 4) on 31^3 (about 1-2 s a solve) and one 41^3 for the closed loop.
"""

import dataclasses
import math

import numpy as np
import pytest

from safeinit.core.io import DataFileError
from safeinit.core.specs import GridDisturbance, GridSpec, SolverOptions
from safeinit.pipeline.config import load_config
from safeinit.reach import pair_system as ps
from safeinit.reach.dynamics import dubins_step, relative_states
from safeinit.reach.hj_solver import solve_value_grid
from safeinit.reach.value_grid import load_value_grid, save_value_grid

from conftest import REPO, states_in_band

SPEED, DANGER_RADIUS, W_MAX = 6.0, 4.0, 1.0
COARSE = SolverOptions(n_points=(31, 31, 31))
THRESHOLD = 1.5      # safety.threshold of config.yaml


def _solve(d_max, options=COARSE):
    # one thread: the grid does not depend on it, and the 2-core test machine is shared
    return solve_value_grid(SPEED, DANGER_RADIUS, max_turn_rate=W_MAX, options=options,
                            disturbance=None if d_max is None else {"turn_rate": d_max},
                            threads=1)


@pytest.fixture(scope="module")
def grids():
    """31^3 grids of the nominal pair and of d_max = 0.15 and 0.3 rad/s."""
    return {d: _solve(d) for d in (0.0, 0.15, 0.3)}


# ----------------------------------------------------------------------------------------------
# zero disturbance: today's solve, params and metadata
# ----------------------------------------------------------------------------------------------
def test_zero_disturbance_is_the_nominal_solve_bit_for_bit():
    """The solve without the argument (today's call) is the reference: ``disturbance=None``,
    ``{turn_rate: 0.0}`` and a zero :class:`GridDisturbance` give the same bits and the same metadata
    (no ``disturbance`` key), and the record is the nominal :class:`PairSystem`."""
    options = SolverOptions(n_points=(21, 21, 21))
    reference = solve_value_grid(SPEED, DANGER_RADIUS, max_turn_rate=W_MAX, options=options,
                                 threads=1)
    for disturbance in (None, {"turn_rate": 0.0}, GridDisturbance(0.0), GridDisturbance(-0.0)):
        grid = solve_value_grid(SPEED, DANGER_RADIUS, max_turn_rate=W_MAX, options=options,
                                disturbance=disturbance, threads=1)
        assert grid.values.tobytes() == reference.values.tobytes()
        assert grid.gradient.tobytes() == reference.gradient.tobytes()
        assert "disturbance" not in grid.metadata
        assert {k: v for k, v in grid.metadata.items() if k != "wall_time_s"} == \
            {k: v for k, v in reference.metadata.items() if k != "wall_time_s"}
    assert type(ps.pair_system(SPEED, W_MAX, {"turn_rate": 0.0})) is ps.PairSystem


def test_params_of_a_config_without_a_disturbance_have_no_disturbance_key():
    """``config.yaml`` (no disturbance): the rule's params are the ones of before the key existed;
    with a disturbance they carry it, and both round-trip through ``from_params``."""
    config = load_config(REPO / "config.yaml")
    assert config["value_grid"]["disturbance"] == {"turn_rate": 0.0}   # the schema's default
    for setting in config["settings"]:
        spec = GridSpec.from_config(config, setting)
        params = spec.to_params()
        assert "disturbance" not in params
        assert GridSpec.from_params(params) == spec
        assert "disturbance" not in spec.recorded()
    config["value_grid"]["disturbance"] = {"turn_rate": 0.2}
    robust = GridSpec.from_config(config, "v6_r4")
    params = robust.to_params()
    assert params["disturbance"] == {"turn_rate": 0.2}
    assert GridSpec.from_params(params) == robust
    assert robust.solve_kwargs()["disturbance"] == GridDisturbance(0.2)


# ----------------------------------------------------------------------------------------------
# the robust pair system (its Hamiltonian, optimal inputs, bounds: tests/reach/test_pair_system.py)
# ----------------------------------------------------------------------------------------------
def test_a_disturbance_that_leaves_no_authority_is_refused():
    with pytest.raises(ValueError, match="must be below the max turn rate"):
        ps.pair_system(SPEED, W_MAX, {"turn_rate": W_MAX})
    with pytest.raises(ValueError, match="turn_rate must be >= 0"):
        ps.pair_system(SPEED, W_MAX, {"turn_rate": -0.1})


# ----------------------------------------------------------------------------------------------
# the robust grid
# ----------------------------------------------------------------------------------------------
def test_robust_unsafe_set_contains_the_nominal_one_and_grows(grids):
    """On the same 31^3 nodes: ``{V <= 0}`` of d_max = 0 within that of 0.15 within that of
    0.3 (no node out of order), each a few per cent of the nodes larger (measured unsafe
    fractions 0.0400, 0.0458, 0.0563); and ``V`` falls with ``d_max`` up to the schemes'
    difference (the larger dissipation and smaller step of a robust solve: measured at most
    +0.03 m)."""
    fractions = []
    for low, high in ((0.0, 0.15), (0.15, 0.3)):
        a, b = grids[low], grids[high]
        assert not np.any((a.values <= 0.0) & (b.values > 0.0))
        assert np.max(b.values - a.values) < 0.05
        fractions.append((a.unsafe_fraction(), b.unsafe_fraction()))
        assert b.unsafe_fraction() > 1.05 * a.unsafe_fraction()
    assert grids[0.3].unsafe_fraction() > 1.3 * grids[0.0].unsafe_fraction(), fractions


def test_robust_solve_meets_its_stopping_rule(grids):
    """Converged: the last window's change is below the tolerance (every earlier one above it),
    before the time limit; one more window of steps changes no node by more than the tolerance."""
    for d_max in (0.15, 0.3):
        m = grids[d_max].metadata
        assert m["disturbance"] == {"turn_rate": d_max}
        assert m["final_residual"] < m["tolerance"] == COARSE.tolerance
        assert all(r >= m["tolerance"] for r in m["residual_history"][:-1])
        assert m["simulated_time"] < COARSE.time_limit
    # the same solve run one window longer (a tolerance only the next window can meet)
    m = grids[0.15].metadata
    longer = _solve(0.15, dataclasses.replace(COARSE, tolerance=m["final_residual"] * 0.999))
    assert longer.metadata["simulated_time"] == m["simulated_time"] + COARSE.residual_window
    assert np.max(np.abs(longer.values - grids[0.15].values)) < COARSE.tolerance


def test_grid_file_records_its_disturbance_and_is_refused_for_another(tmp_path, grids):
    """A robust grid file records its disturbance; ``load_value_grid`` against a spec of another
    disturbance, or of none, names the file and the field; a nominal file is refused for a
    robust spec."""
    base = dict(speed=SPEED, danger_radius=DANGER_RADIUS, max_turn_rate=W_MAX,
                **dataclasses.asdict(COARSE))
    nominal, robust = GridSpec(**base), GridSpec(**base, disturbance={"turn_rate": 0.15})
    robust_path, nominal_path = tmp_path / "robust.npz", tmp_path / "nominal.npz"
    save_value_grid(robust_path, grids[0.15])
    save_value_grid(nominal_path, grids[0.0])
    assert load_value_grid(robust_path, expected=robust).metadata["disturbance"] == \
        {"turn_rate": 0.15}
    assert load_value_grid(nominal_path, expected=nominal) is not None
    with pytest.raises(DataFileError, match=r"robust.npz: value grid does not match its spec "
                                            r"\(disturbance: file has \{'turn_rate': 0.15\}, "
                                            r"spec has None\)"):
        load_value_grid(robust_path, expected=nominal)
    with pytest.raises(DataFileError, match=r"robust.npz: .*disturbance: file has "
                                            r"\{'turn_rate': 0.15\}, spec has \{'turn_rate': 0.3\}"):
        load_value_grid(robust_path, expected=robust.replace(disturbance=GridDisturbance(0.3)))
    with pytest.raises(DataFileError, match=r"nominal.npz: .*disturbance: file has None, spec "
                                            r"has \{'turn_rate': 0.15\}"):
        load_value_grid(nominal_path, expected=robust)


# ----------------------------------------------------------------------------------------------
# closed loop: the robust guarantee against the worst-case disturbances
# ----------------------------------------------------------------------------------------------
def _adversarial_closed_loop(grid, system, rel0, t_max=15.0, dt=0.1, substeps=10):
    """Car i at the origin heading 0, car j at ``rel0``; each step i turns at its optimal
    control plus the worst-case ``d_i``, j at its worst-case turn plus the worst-case ``d_j``
    (:mod:`safeinit.reach.pair_system`, from the grid's interpolated gradient), held for ``dt``
    (exact arcs). Returns each run's smallest distance (``substeps`` points a step) and ``V``."""
    n = rel0.shape[0]
    states = np.zeros((n, 2, 3))
    states[:, 1] = rel0
    closest, lowest_v = np.full(n, np.inf), np.full(n, np.inf)
    h = dt / substeps
    for _ in range(int(round(t_max / dt))):
        rel = relative_states(states[:, 0], states[:, 1])
        values, grad = grid.lookup(rel)
        lowest_v = np.minimum(lowest_v, values)
        for r in range(n):
            (x, y, _), p = rel[r], grad[r]
            d_i, d_j = ps.optimal_disturbance(system, x, y, *p)
            u_i = ps.optimal_control(system, x, y, *p) + d_i
            u_j = ps.optimal_pursuer_turn(system, p[2]) + d_j
            (qxi, qyi, thi), (qxj, qyj, thj) = states[r]
            for _ in range(substeps):
                qxi, qyi, thi = dubins_step(qxi, qyi, thi, u_i, SPEED, h)
                qxj, qyj, thj = dubins_step(qxj, qyj, thj, u_j, SPEED, h)
                closest[r] = min(closest[r], math.hypot(qxj - qxi, qyj - qyi))
            states[r] = ((qxi, qyi, thi), (qxj, qyj, thj))
    return closest, lowest_v


@pytest.mark.slow
def test_robust_grid_keeps_the_pair_apart_against_worst_case_disturbances(small_value_grid):
    """41^3, d_max = 0.2: from 300 states with ``1.5 < V < 5`` (the threshold absorbs the grid
    error, as for the nominal grid: test_value_grid.py::test_closed_loop_safety), 15 s with the
    evader's optimal turn against the worst-case pursuer and both worst-case disturbances: no
    run comes within R_c and V stays above 0 (measured: closest 4.69 m, lowest V 0.70 m). The
    nominal 41^3 grid (``small_value_grid``) from its own band under the same disturbances
    does collide (measured: 9 of 300 runs, closest 3.56 m): the guarantee is the robust grid's.
    """
    d_max = 0.2
    grid = _solve(d_max, SolverOptions(n_points=(41, 41, 41)))
    system = ps.pair_system(SPEED, W_MAX, {"turn_rate": d_max})
    closest, lowest_v = _adversarial_closed_loop(
        grid, system, states_in_band(grid, 300, THRESHOLD, 5.0, np.random.default_rng(2024)))
    assert np.all(closest > DANGER_RADIUS), closest.min()
    assert lowest_v.min() > 0.0, lowest_v.min()
    closest, _ = _adversarial_closed_loop(
        small_value_grid, system,
        states_in_band(small_value_grid, 300, THRESHOLD, 5.0, np.random.default_rng(2024)))
    assert np.sum(closest <= DANGER_RADIUS) >= 1, closest.min()
