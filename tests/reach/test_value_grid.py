"""Tests of the pairwise value grid: the HJ solver, the lookup, the avoidance turn, the file format.

Most tests use the session fixture ``small_value_grid`` (tests/conftest.py): the (v=6, R_c=4)
setting solved on 41 x 41 x 41 nodes over [-25, 25]^2 x [-pi, pi) with the defaults (ENO2,
TVD-RK2). The refinement test adds one 31^3 solve (seconds); the convergence-error test a 21^3
solve cut short after 1 s of simulated time.
"""

import json
import math

import numpy as np
import pytest
from numba import njit

from safeinit.reach.dynamics import dubins_step, relative_dynamics, relative_states
from safeinit.core.specs import SolverOptions
from safeinit.reach.hj_solver import ConvergenceError, grid_axes, solve_value_grid
from safeinit.core.io import DataFileError
from safeinit.reach.pair_system import optimal_control, pair_system
from safeinit.reach.value_grid import (ValueGrid, interpolate, interpolate_value, load_value_grid,
                                 save_value_grid)

from conftest import states_in_band

SPEED = 6.0
DANGER_RADIUS = 4.0
W_MAX = 1.0
THRESHOLD = 1.5      # safety.threshold of config.yaml: conflict when V <= 1.5
EDGE = 25.0          # domain [-25, 25]^2


@pytest.fixture(scope="module")
def grid(small_value_grid):
    return small_value_grid


@pytest.fixture(scope="module")
def coarse_grid():
    """The same setting on a 31^3 grid (for the refinement test). One thread: the result does
    not depend on the thread count, and on a busy 2-core machine numba's parallel regions made
    two threads several times slower than one."""
    return solve_value_grid(SPEED, DANGER_RADIUS, max_turn_rate=W_MAX,
                            options=SolverOptions(n_points=(31, 31, 31)), threads=1)


def _target(grid):
    X, Y = np.meshgrid(grid.x, grid.y, indexing="ij")
    return (np.sqrt(X * X + Y * Y) - DANGER_RADIUS)[:, :, None] * np.ones(grid.psi.size)


def _node_states(grid):
    X, Y, P = np.meshgrid(grid.x, grid.y, grid.psi, indexing="ij")
    return np.stack([X, Y, P], axis=-1)


# ----------------------------------------------------------------------------------------------
# the solved value function
# ----------------------------------------------------------------------------------------------

def test_value_below_target(grid):
    """``V <= l`` on every node (the tube only ever lowers ``V``), up to 1e-9 m."""
    assert np.all(np.isfinite(grid.values))
    assert np.max(grid.values - _target(grid)) <= 1e-9


def test_danger_disk_unsafe_for_every_heading(grid):
    """Every node in the danger disk has ``V <= 0`` for every heading; so does the interpolated
    ``V`` at random states at least one cell inside the rim. Right at the rim, where ``V = l``
    (e.g. j straight behind i with the same heading), trilinear interpolation of the convex
    distance overshoots by up to about ``dx^2 / (8 r)``: allow 0.1 m there (measured 0.046 m)."""
    inside = _target(grid) <= 0.0
    assert inside.sum() > 0
    assert np.all(grid.values[inside] <= 0.0)
    rng = np.random.default_rng(11)
    r = DANGER_RADIUS * np.sqrt(rng.uniform(0, 1, 20000))
    a = rng.uniform(-np.pi, np.pi, r.size)
    rel = np.column_stack([r * np.cos(a), r * np.sin(a), rng.uniform(-np.pi, np.pi, r.size)])
    V, _ = grid.lookup(rel)
    dx = grid.x[1] - grid.x[0]
    assert np.all(V[r <= DANGER_RADIUS - dx] <= 0.0)
    assert np.all(V <= 0.1)


def test_unsafe_set_and_band_inside_domain_with_margin(grid):
    """The nodes with ``V <= 1.5`` (unsafe set plus threshold band) keep >= 4 m (>= 3 cells of
    the 41^3 grid, dx = 1.25 m) from the x/y edges; head-on the unsafe set reaches x ~ 18 m."""
    band = (grid.values <= THRESHOLD).any(axis=2)
    X, Y = np.meshgrid(grid.x, grid.y, indexing="ij")
    margin = EDGE - max(np.abs(X[band]).max(), np.abs(Y[band]).max())
    dx = grid.x[1] - grid.x[0]
    assert margin >= 4.0 and margin >= 3 * dx
    # head-on (psi = pi), on the x axis: unsafe up to about 18-19 m (docs/method.md section 2)
    xs = np.linspace(0.0, EDGE, 2001)
    V, _ = grid.lookup(np.column_stack([xs, 0 * xs, np.full_like(xs, np.pi)]))
    reach = xs[V <= 0.0].max()
    assert 17.0 <= reach <= 20.0
    assert np.all(V[xs <= reach] <= 0.0)     # the unsafe head-on segment is one interval


def test_mirror_symmetry(grid):
    """``V(x, y, psi) = V(x, -y, -psi)`` (the game is symmetric under reflection in the x axis),
    and the gradient transforms as ``(p1, -p2, -p3)``. On the grid ``-y_j = y_{n-1-j}`` and
    ``-psi_k = psi_{(n-k) mod n}`` (mod 2 pi) for every n, so the check is node by node; the
    tolerance 1e-3 m is far below the grid error (tenths of a metre) and only allows for ENO
    stencil choices that differ by round-off."""
    n = grid.psi.size
    k_mirror = (-np.arange(n)) % n
    np.testing.assert_allclose(np.cos(grid.psi[k_mirror]), np.cos(-grid.psi), atol=1e-12)
    np.testing.assert_allclose(grid.y[::-1], -grid.y, atol=1e-12)
    mirror_v = grid.values[:, ::-1, :][:, :, k_mirror]
    assert np.max(np.abs(mirror_v - grid.values)) < 1e-3
    mirror_g = grid.gradient[:, ::-1, :][:, :, k_mirror] * np.array([1.0, -1.0, -1.0])
    assert np.max(np.abs(mirror_g - grid.gradient)) < 1e-2
    # and off the nodes, through the interpolation
    rng = np.random.default_rng(3)
    rel = np.column_stack([rng.uniform(-24, 24, 2000), rng.uniform(-24, 24, 2000),
                           rng.uniform(-np.pi, np.pi, 2000)])
    V, _ = grid.lookup(rel)
    Vm, _ = grid.lookup(rel * np.array([1.0, -1.0, -1.0]))
    assert np.max(np.abs(V - Vm)) < 1e-3


def test_grid_refinement_unsafe_set_agrees(grid, coarse_grid):
    """31^3 against 41^3: on the coarse nodes near the danger set (coarse ``|V| < 5``) the unsafe
    membership ``V <= 0`` of the coarse grid and of the fine grid's interpolation agree on
    >= 98% of the nodes (measured: 99.3%), and the unsafe node fractions differ by <= 10%
    relative (measured: 0.0400 vs 0.0411)."""
    fine_v, _ = grid.lookup(_node_states(coarse_grid))
    coarse_unsafe = coarse_grid.values <= 0.0
    fine_unsafe = fine_v <= 0.0
    near = np.abs(coarse_grid.values) < 5.0
    agreement = np.mean((coarse_unsafe == fine_unsafe)[near])
    assert agreement >= 0.98, agreement
    f_coarse, f_fine = coarse_grid.unsafe_fraction(), grid.unsafe_fraction()
    assert abs(f_coarse - f_fine) <= 0.10 * f_fine, (f_coarse, f_fine)


# ----------------------------------------------------------------------------------------------
# closed loop: the avoidance turn keeps a pair with V > threshold out of the danger zone
# ----------------------------------------------------------------------------------------------

@njit(cache=True)
def _advance_pairs(states, turns, speed, dt, substeps):
    """Advance every pair (``states[R, 2, 3]``) by ``dt`` with exact Dubins arcs (turn rates held)
    and return each pair's smallest distance at ``substeps`` points along the step."""
    h = dt / substeps
    closest = np.empty(states.shape[0])
    for r in range(states.shape[0]):
        xi, yi, ti = states[r, 0, 0], states[r, 0, 1], states[r, 0, 2]
        xj, yj, tj = states[r, 1, 0], states[r, 1, 1], states[r, 1, 2]
        best = np.inf
        for _ in range(substeps):
            xi, yi, ti = dubins_step(xi, yi, ti, turns[r, 0], speed, h)
            xj, yj, tj = dubins_step(xj, yj, tj, turns[r, 1], speed, h)
            best = min(best, math.hypot(xj - xi, yj - yi))
        states[r, 0, 0], states[r, 0, 1], states[r, 0, 2] = xi, yi, ti
        states[r, 1, 0], states[r, 1, 1], states[r, 1, 2] = xj, yj, tj
        closest[r] = best
    return closest


def _closed_loop(grid, rel0, disturbance, rng, t_max=15.0, dt=0.1, substeps=10):
    """Car i at the origin heading 0, car j at ``rel0``; i applies ``grid.avoidance_turn`` each
    step, j the ``disturbance``. Returns each run's smallest distance and smallest ``V``."""
    n = rel0.shape[0]
    states = np.zeros((n, 2, 3))
    states[:, 1] = rel0
    closest = np.full(n, np.inf)
    lowest_v = np.full(n, np.inf)
    for _ in range(int(round(t_max / dt))):
        rel = relative_states(states[:, 0], states[:, 1])
        v, grad = grid.lookup(rel)
        lowest_v = np.minimum(lowest_v, v)
        w_i = grid.avoidance_turn(rel, W_MAX)
        if disturbance == "adversarial":
            # j minimises H's term w_j p3: w_j = -w_max sign(p3)
            w_j = np.where(grad[:, 2] > 0.0, -W_MAX, W_MAX)
        else:
            w_j = rng.uniform(-W_MAX, W_MAX, n)
        closest = np.minimum(closest, _advance_pairs(states, np.column_stack([w_i, w_j]),
                                                     SPEED, dt, substeps))
    return closest, lowest_v


@pytest.mark.parametrize("disturbance", ["adversarial", "random"])
def test_closed_loop_safety(grid, disturbance):
    """From 300 random relative states with ``1.5 < V < 5`` (the threshold band's edge, where it
    matters; farther states are easier), 15 s of exact Dubins arcs with dt = 0.1 s, both cars at
    6 m/s, i applying the grid's avoidance turn and j the worst-case turn ``-w_max sign(p3)`` or
    a random one: no run comes within R_c = 4 m, checked at 10 points per step, and ``V`` never
    drops to 0 (it does fall, by grid error: up to 0.87 m measured on 41^3 over 3000
    adversarial runs, 0.6 m on 61^3).

    Measured on this 41^3 grid (seeds 1-2, 1000 states each): closest approach 4.87 m
    (adversarial), 5.51 m (random). From ``0.05 < V < 0.5`` the same loop does collide (about
    12% of runs adversarially, 0.5% randomly; 4-5% adversarially on 61^3): the 1.5 m threshold
    is what absorbs the grid error.
    """
    rng = np.random.default_rng(2021 if disturbance == "adversarial" else 2022)
    rel0 = states_in_band(grid, 300, THRESHOLD, 5.0, rng)
    closest, lowest_v = _closed_loop(grid, rel0, disturbance, rng)
    violations = int(np.sum(closest <= DANGER_RADIUS))
    assert violations == 0, (violations, closest.min())
    assert lowest_v.min() > 0.0, lowest_v.min()


def test_avoidance_turn_maximises_the_hamiltonian_term(grid):
    """At every sampled state the chosen ``w_i`` maximises ``p . f`` over ``w_i = +-w_max``."""
    rng = np.random.default_rng(5)
    rel = states_in_band(grid, 500, -2.0, 3.0, rng)
    _, grad = grid.lookup(rel)
    w_i = grid.avoidance_turn(rel, W_MAX)
    w_j = np.zeros(rel.shape[0])
    chosen = np.sum(grad * relative_dynamics(rel, w_i, w_j, SPEED), axis=-1)
    other = np.sum(grad * relative_dynamics(rel, -w_i, w_j, SPEED), axis=-1)
    assert np.all(chosen >= other - 1e-12)


# ----------------------------------------------------------------------------------------------
# lookup
# ----------------------------------------------------------------------------------------------

def test_interpolation_exact_at_nodes(grid):
    """``lookup`` at every node, the x/y edge nodes included, returns that node's V and
    gradient (to round-off)."""
    V, G = grid.lookup(_node_states(grid))
    np.testing.assert_allclose(V, grid.values, rtol=0, atol=1e-10)
    np.testing.assert_allclose(G, grid.gradient, rtol=0, atol=1e-9)


@pytest.mark.parametrize("n", [8, 31, 61, 151])
def test_edge_nodes_on_grid_for_awkward_sizes(n):
    """With these sizes ``(x[-1] - x[0]) / (x[1] - x[0])`` is a few ulps above ``n - 1``; the
    last node must still be on the grid (a regression test: it used to return ``+inf``)."""
    xs, ys, psis = grid_axes((-25.0, 25.0), (-30.0, 30.0), (n, n, 4))
    values = np.add.outer(np.add.outer(xs, 2 * ys), np.zeros(4))
    g = ValueGrid(xs, ys, psis, values, np.zeros(values.shape + (3,)))
    corners = np.array([[xs[-1], ys[-1], 0.0], [xs[0], ys[-1], 0.0], [xs[-1], ys[0], 0.0],
                        [xs[0], ys[0], 0.0]])
    V, _ = g.lookup(corners)
    np.testing.assert_allclose(V, corners[:, 0] + 2 * corners[:, 1], atol=1e-9)
    V, _ = g.lookup([[xs[-1] + 1e-6, 0.0, 0.0], [0.0, ys[0] - 1e-6, 0.0]])
    assert np.all(np.isinf(V))


def test_numba_interpolate_matches_lookup(grid):
    rng = np.random.default_rng(8)
    rel = np.column_stack([rng.uniform(-25, 25, 50), rng.uniform(-25, 25, 50),
                           rng.uniform(-4, 4, 50)])
    V, G = grid.lookup(rel)
    table, spec = grid.table, grid.axes_spec
    assert table.flags.c_contiguous and table.shape == grid.shape + (4,)
    for k in range(rel.shape[0]):
        out = interpolate(table, spec, rel[k, 0], rel[k, 1], rel[k, 2])
        np.testing.assert_allclose(out, (V[k], *G[k]), rtol=0, atol=1e-12)


def test_value_only_interpolation_gives_the_same_bits(grid):
    """``interpolate_value`` (V alone, from ``values``) equals ``interpolate(...)[0]`` bit for
    bit, on and off the grid, at the edges and for headings far outside [-pi, pi)."""
    rng = np.random.default_rng(18)
    rel = np.column_stack([rng.uniform(-27, 27, 400), rng.uniform(-27, 27, 400),
                           rng.uniform(-12, 12, 400)])
    rel[:4, :2] = [[grid.x[-1], grid.y[-1]], [grid.x[0], grid.y[0]], [grid.x[-1], 0.0],
                   [0.0, grid.y[0]]]
    values = np.ascontiguousarray(grid.values)
    got = np.array([interpolate_value(values, grid.axes_spec, *r) for r in rel])
    want = np.array([interpolate(grid.table, grid.axes_spec, *r)[0] for r in rel])
    assert np.array_equal(got, want)
    assert np.isinf(got).any() and np.isfinite(got).sum() > 200   # both kinds were tried


def test_interpolation_continuous_across_heading_seam(grid):
    """``psi`` just below pi and just above -pi give the same V and gradient, and psi and
    psi + 2 pi k the same values (periodic lookup)."""
    rng = np.random.default_rng(9)
    xy = rng.uniform(-20, 20, (200, 2))
    eps = 1e-9
    below = np.column_stack([xy, np.full(200, np.pi - eps)])
    above = np.column_stack([xy, np.full(200, -np.pi + eps)])
    at_pi = np.column_stack([xy, np.full(200, np.pi)])
    Vb, Gb = grid.lookup(below)
    Va, Ga = grid.lookup(above)
    Vp, Gp = grid.lookup(at_pi)
    # the largest V slope along psi is of order 10 m/rad, so 2 eps of psi moves V by < 1e-7
    np.testing.assert_allclose(Vb, Va, atol=1e-6)
    np.testing.assert_allclose(Gb, Ga, atol=1e-5)
    np.testing.assert_allclose(Vp, Va, atol=1e-6)
    # periodicity: a heading and its 2 pi shifts
    psi = rng.uniform(-np.pi, np.pi, 200)
    V0, _ = grid.lookup(np.column_stack([xy, psi]))
    for shift in (-4 * np.pi, 2 * np.pi, 6 * np.pi):
        V1, _ = grid.lookup(np.column_stack([xy, psi + shift]))
        np.testing.assert_allclose(V1, V0, atol=1e-8)
    # in the last cell (between psi[-1] and pi) V is interpolated between psi[-1] and psi[0]
    mid = np.column_stack([xy, np.full(200, grid.psi[-1] + 0.5 * (grid.psi[1] - grid.psi[0]))])
    Vm, _ = grid.lookup(mid)
    Vlast, _ = grid.lookup(np.column_stack([xy, np.full(200, grid.psi[-1])]))
    Vfirst, _ = grid.lookup(np.column_stack([xy, np.full(200, grid.psi[0])]))
    np.testing.assert_allclose(Vm, 0.5 * (Vlast + Vfirst), atol=1e-9)


def test_off_grid_is_far_away(grid):
    rel = np.array([[25.5, 0.0, 0.0], [0.0, -26.0, 1.0], [-100.0, 100.0, -2.0], [25.0, 25.0001, 0]])
    V, G = grid.lookup(rel)
    assert np.all(np.isposinf(V))
    assert np.all(G == 0.0)
    out = interpolate(grid.table, grid.axes_spec, 30.0, 0.0, 0.0)
    assert out == (np.inf, 0.0, 0.0, 0.0)
    # lookup keeps the leading shape
    V, G = grid.lookup(np.zeros((2, 3, 3)))
    assert V.shape == (2, 3) and G.shape == (2, 3, 3)
    with pytest.raises(ValueError):
        grid.lookup(np.zeros((4, 2)))


def test_avoidance_turn_sign_rule():
    """``+w_max`` iff ``p1 y - p2 x - p3 >= 0``, with a constant-gradient grid; off the grid the
    gradient is 0, so the switch is 0 and the turn ``+w_max``."""
    xs, ys, psis = grid_axes((-10, 10), (-10, 10), (5, 5, 4))
    shape = (5, 5, 4)
    cases = [((1.0, 0.0, 0.0), (0.0, 2.0, 0.0), 2.5),      # p1 y = 2 > 0
             ((1.0, 0.0, 0.0), (0.0, -2.0, 0.0), -2.5),    # p1 y = -2 < 0
             ((0.0, 1.0, 0.0), (3.0, 0.0, 0.0), -2.5),     # -p2 x = -3
             ((0.0, 0.0, 1.0), (1.0, 1.0, 0.5), -2.5),     # -p3 = -1
             ((0.0, 0.0, -1.0), (1.0, 1.0, 0.5), 2.5),     # -p3 = +1
             ((1.0, 1.0, 0.0), (2.0, 2.0, 0.0), 2.5)]      # switch exactly 0 -> +w_max
    for p, rel, expected in cases:
        grad = np.broadcast_to(np.array(p), shape + (3,))
        g = ValueGrid(xs, ys, psis, np.zeros(shape), grad)
        assert g.avoidance_turn(np.array(rel), max_turn_rate=2.5) == expected
        assert optimal_control(pair_system(SPEED, 2.5), rel[0], rel[1], *p) == expected
    g = ValueGrid(xs, ys, psis, np.zeros(shape), np.broadcast_to(np.array([0, 0, 1.0]),
                                                                   shape + (3,)))
    assert g.avoidance_turn(np.array([50.0, 0.0, 0.0]), 1.0) == 1.0
    turns = g.avoidance_turn(np.zeros((3, 4, 3)), 1.0)
    assert turns.shape == (3, 4) and np.all(turns == -1.0)


# ----------------------------------------------------------------------------------------------
# save / load
# ----------------------------------------------------------------------------------------------

def test_save_load_round_trip(grid, tmp_path):
    path = tmp_path / "grid.npz"
    checksum = save_value_grid(path, grid)
    assert isinstance(checksum, str) and len(checksum) == 64
    loaded = load_value_grid(path, expected={"speed": SPEED, "danger_radius": DANGER_RADIUS,
                                             "n_points": (41, 41, 41)})
    for name in ("x", "y", "psi", "values", "gradient"):
        a, b = getattr(grid, name), getattr(loaded, name)
        assert a.dtype == b.dtype and a.shape == b.shape
        assert np.array_equal(a, b)
    assert np.array_equal(loaded.table, grid.table)
    assert loaded.axes_spec == grid.axes_spec
    for key, value in grid.metadata.items():
        assert loaded.metadata[key] == value, key
    assert loaded.metadata["format_version"] == 1
    assert "checksum_sha256" not in loaded.metadata
    assert not list(tmp_path.glob("*.tmp*"))             # the atomic write left no temp file
    # saving again gives the same checksum
    assert save_value_grid(tmp_path / "again.npz", loaded) == checksum


def _small_grid():
    xs, ys, psis = grid_axes((-5, 5), (-4, 4), (11, 9, 8))
    rng = np.random.default_rng(1)
    return ValueGrid(xs, ys, psis, rng.normal(size=(11, 9, 8)), rng.normal(size=(11, 9, 8, 3)),
                     {"speed": 6.0, "danger_radius": 4.0, "n_points": [11, 9, 8]})


def test_corrupted_array_bytes_raise(tmp_path):
    grid = _small_grid()
    path = tmp_path / "grid.npz"
    save_value_grid(path, grid)
    raw = bytearray(path.read_bytes())
    start = bytes(raw).find(grid.values.tobytes())      # np.savez stores the arrays uncompressed
    assert start > 0
    for offset in (0, 100, grid.values.nbytes - 1):
        bad = bytearray(raw)
        bad[start + offset] ^= 0xFF
        bad_path = tmp_path / f"flipped_{offset}.npz"
        bad_path.write_bytes(bytes(bad))
        with pytest.raises(DataFileError, match=str(bad_path)):
            load_value_grid(bad_path)


def test_truncated_file_raises(tmp_path):
    path = tmp_path / "grid.npz"
    save_value_grid(path, _small_grid())
    raw = path.read_bytes()
    for keep in (0, 10, len(raw) // 2, len(raw) - 1):
        cut = tmp_path / f"cut_{keep}.npz"
        cut.write_bytes(raw[:keep])
        with pytest.raises(DataFileError, match=str(cut)):
            load_value_grid(cut)
    with pytest.raises(DataFileError, match="not found"):
        load_value_grid(tmp_path / "missing.npz")


def test_checksum_catches_rewritten_arrays(tmp_path):
    """A well-formed npz whose arrays changed after the checksum was recorded is rejected."""
    path = tmp_path / "grid.npz"
    save_value_grid(path, _small_grid())
    with np.load(path) as data:
        contents = {k: data[k] for k in data.files}
    contents["values"] = contents["values"].copy()
    contents["values"][3, 2, 1] += 1e-9
    forged = tmp_path / "forged.npz"
    np.savez(forged, **contents)
    with pytest.raises(DataFileError, match="checksum"):
        load_value_grid(forged)
    # metadata that is not JSON
    contents["metadata"] = np.array("{not json")
    np.savez(forged, **contents)
    with pytest.raises(DataFileError, match=str(forged)):
        load_value_grid(forged)


def test_metadata_mismatch_raises(tmp_path):
    path = tmp_path / "grid.npz"
    save_value_grid(path, _small_grid())
    with pytest.raises(DataFileError, match=r"speed.*5\.0"):
        load_value_grid(path, expected={"speed": 5.0})
    with pytest.raises(DataFileError, match="n_points"):
        load_value_grid(path, expected={"n_points": (11, 9, 9)})
    with pytest.raises(DataFileError, match="spatial_scheme"):
        load_value_grid(path, expected={"spatial_scheme": "eno2"})     # key absent
    grid = load_value_grid(path, expected={"speed": 6.0, "n_points": (11, 9, 8)})
    assert json.loads(json.dumps(grid.metadata))["speed"] == 6.0


def test_non_finite_values_rejected(tmp_path):
    grid = _small_grid()
    grid.values[0, 0, 0] = np.nan
    path = tmp_path / "nan.npz"
    save_value_grid(path, grid)
    with pytest.raises(DataFileError, match="non-finite"):
        load_value_grid(path)


# ----------------------------------------------------------------------------------------------
# solver
# ----------------------------------------------------------------------------------------------

@pytest.mark.parametrize("which", ["fixture_41", "fresh_31"])
def test_solver_metadata(which, grid, coarse_grid):
    """The solve records its steps, simulated time, final residual (< tolerance) and wall time.
    ``fixture_41`` may come from the session cache; ``fresh_31`` is solved in this session."""
    grid, n = (grid, 41) if which == "fixture_41" else (coarse_grid, 31)
    m = grid.metadata
    assert m["speed"] == SPEED and m["danger_radius"] == DANGER_RADIUS
    assert m["n_points"] == [n, n, n]
    assert m["spatial_scheme"] == "eno2" and m["time_scheme"] == "tvd_rk2"
    assert m["time_steps"] > 0 and isinstance(m["time_steps"], int)
    assert m["simulated_time"] > 0
    assert m["simulated_time"] == pytest.approx(m["time_steps"] * m["dt"], rel=1e-9)
    assert m["final_residual"] < m["tolerance"] == 1e-3
    assert m["residual_history"][-1] == m["final_residual"]
    assert all(r >= m["tolerance"] for r in m["residual_history"][:-1])
    assert m["wall_time_s"] > 0
    assert m["unsafe_fraction"] == grid.unsafe_fraction()
    assert 0.0 < grid.unsafe_fraction() < 0.2
    json.dumps(m)                                     # the metadata is JSON-serialisable


def test_convergence_error_when_time_limit_too_small():
    lines = []
    with pytest.raises(ConvergenceError, match="not converged"):
        solve_value_grid(SPEED, DANGER_RADIUS,
                         options=SolverOptions(n_points=(21, 21, 21), time_limit=1.0),
                         threads=1, progress=lines.append)
    assert len(lines) == 1 and "residual" in lines[0]


@pytest.mark.parametrize("kwargs", [{"spatial_scheme": "eno3"}, {"time_scheme": "euler"},
                                    {"n_points": (2, 21, 21)}])
def test_solver_rejects_bad_options(kwargs):
    with pytest.raises(ValueError):
        solve_value_grid(SPEED, DANGER_RADIUS,
                         options=SolverOptions(**{"n_points": (5, 5, 5), **kwargs}))
