"""Batch simulator: exact arcs, bookkeeping, kernel against reference path, and the controller's
safety claims (docs/method.md sections 1 and 3) on the small session grid."""

from pathlib import Path

import numpy as np
import pytest
import yaml

from safeinit.reach.dynamics import dubins_step, relative_states
from safeinit.sim.simulator import SimulationParams, SimulationResult, simulate, simulate_reference

V, R_C = 6.0, 4.0
CONFIG = Path(__file__).resolve().parents[2] / "config.yaml"


# --------------------------------------------------------------------------------------------
# Scenario helpers (docs/method.md section 4; kept local so these tests depend on nothing but the simulator)
# --------------------------------------------------------------------------------------------
def circle_runs(rng, n, runs, box=True, antipodal_own=False):
    """Starts on the circle of radius ``10 + 2 (N - 3)`` heading to the centre, the origin jitter
    (+-1 m, +-pi/10), optionally a uniform draw in the box (+-3 m, +-pi/5); goals antipodal,
    by a random permutation that never sends a vehicle to its own start, or each vehicle to its
    own antipode (``antipodal_own``)."""
    radius = 10.0 + 2.0 * (n - 3)
    angle = 2.0 * np.pi * np.arange(n) / n
    nominal = np.column_stack([radius * np.cos(angle), radius * np.sin(angle), angle + np.pi])
    goal_points = -nominal[:, :2]
    states = np.repeat(nominal[None], runs, axis=0)
    states[:, :, :2] += rng.uniform(-1.0, 1.0, (runs, n, 2))
    states[:, :, 2] += rng.uniform(-np.pi / 10, np.pi / 10, (runs, n))
    if box:
        states[:, :, :2] += rng.uniform(-3.0, 3.0, (runs, n, 2))
        states[:, :, 2] += rng.uniform(-np.pi / 5, np.pi / 5, (runs, n))
    states[:, :, 2] = (states[:, :, 2] + np.pi) % (2 * np.pi) - np.pi
    goals = np.empty((runs, n, 2))
    for r in range(runs):
        if antipodal_own:
            goals[r] = goal_points
            continue
        while True:
            perm = rng.permutation(n)
            if not np.any(np.all(np.isclose(goal_points[perm], nominal[:, :2]), axis=1)):
                break
        goals[r] = goal_points[perm]
    return states, goals


def initial_min_value(grid, states):
    """Smallest pairwise value ``min_{i != j} V_ij`` of every run at t = 0."""
    rel = relative_states(states[:, :, None, :], states[:, None, :, :])
    values, _ = grid.lookup(rel)
    n = states.shape[1]
    values[:, np.arange(n), np.arange(n)] = np.inf
    return values.min(axis=(1, 2))


def assert_same_results(a: SimulationResult, b: SimulationResult):
    for name in ("success", "violations", "arrived", "timeout", "steps", "vehicle_steps"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    np.testing.assert_array_equal(a.arrival_time, b.arrival_time)
    np.testing.assert_array_equal(a.min_distance, b.min_distance)


# --------------------------------------------------------------------------------------------
# Exact arcs
# --------------------------------------------------------------------------------------------
def rk4_step(state, w, speed, dt, substeps=2000):
    def f(s):
        return np.array([speed * np.cos(s[2]), speed * np.sin(s[2]), w])

    s = np.array(state, dtype=float)
    h = dt / substeps
    for _ in range(substeps):
        k1 = f(s)
        k2 = f(s + 0.5 * h * k1)
        k3 = f(s + 0.5 * h * k2)
        k4 = f(s + h * k3)
        s = s + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    return s


@pytest.mark.parametrize("w", [1.0, -1.0, 0.37, -0.05, 1e-6])
def test_exact_arc_matches_fine_rk4(w):
    start = (1.5, -2.0, 2.9)
    exact = np.array(dubins_step(*start, w, V, 0.1))
    reference = rk4_step(start, w, V, 0.1)
    np.testing.assert_allclose(exact[:2], reference[:2], atol=1e-9)
    assert abs((exact[2] - reference[2] + np.pi) % (2 * np.pi) - np.pi) < 1e-9


def test_zero_turn_rate_moves_straight():
    x, y, th = dubins_step(1.0, 2.0, np.pi / 6, 0.0, V, 0.5)
    assert (x, y) == pytest.approx((1.0 + 3.0 * np.cos(np.pi / 6), 2.0 + 3.0 * np.sin(np.pi / 6)))
    assert th == pytest.approx(np.pi / 6)


# --------------------------------------------------------------------------------------------
# Bookkeeping on hand-made runs
# --------------------------------------------------------------------------------------------
def goal_only(**changes):
    return SimulationParams(V, R_C, controller="goal_only", **changes)


def test_violations_are_counted_per_pair_and_step_until_arrival():
    """Two cars side by side 3 m apart fly straight to goals 12 m ahead: the pair is inside
    R_c = 4 at t = 0 and after steps 1..18; both arrive at step 19 (x = 11.4 m)."""
    states = np.array([[[0.0, 0.0, 0.0], [0.0, 3.0, 0.0]]])
    goals = np.array([[[12.0, 0.0], [12.0, 3.0]]])
    res = simulate(states, goals, None, goal_only(), record=True)
    assert res.violations[0] == 19
    assert res.steps[0] == 19 and res.vehicle_steps[0] == 38
    np.testing.assert_allclose(res.arrival_time[0], [1.9, 1.9])
    assert res.min_distance[0] == pytest.approx(3.0)
    assert not res.success[0] and not res.timeout[0] and res.arrived[0].all()
    # record: positions advance 0.6 m a step, then stay put; nobody flies after the end
    np.testing.assert_allclose(res.states[0, 19, :, 0], 11.4)
    np.testing.assert_allclose(res.states[0, -1], res.states[0, 19])
    assert res.flying[0, :19].all() and not res.flying[0, 19:].any()
    assert np.all(res.controls[0] == 0.0) and np.all(res.partners[0] == -1)
    np.testing.assert_array_equal(res.states[0, 0], states[0])


def test_arrived_vehicles_leave_and_timeouts_are_reported():
    # vehicle 0 starts on its goal: it arrives at t = 0 and its closeness to 1 never counts
    states = np.array([[[0.0, 0.0, 0.0], [0.0, 2.0, 0.0]]])
    goals = np.array([[[0.5, 0.0], [30.0, 2.0]]])
    res = simulate(states, goals, None, goal_only(t_max=2.0))
    assert res.arrival_time[0, 0] == 0.0 and res.violations[0] == 0
    assert np.isnan(res.arrival_time[0, 1]) and res.timeout[0] and not res.success[0]
    assert res.steps[0] == 20 and res.min_distance[0] == np.inf


def test_single_vehicle_has_no_pairs():
    res = simulate(np.zeros((1, 1, 3)), np.array([[[10.3, 0.0]]]), None, goal_only())
    assert res.success[0] and res.min_distance[0] == np.inf
    assert res.arrival_time[0, 0] == pytest.approx(1.6)  # x = 9.6 m after 16 steps


# --------------------------------------------------------------------------------------------
# Kernel against reference path; independence of batch and threads
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("n, runs, controller, options", [
    (3, 150, "assignment", {}),
    (4, 100, "assignment", dict(prefer_positive_avoider=True, thresholds=(1.5, 3.0))),
    (4, 30, "lowest_value", {}),
    (5, 20, "goal_only", {}),
])
def test_kernel_agrees_with_reference_run_by_run(small_value_grid, n, runs, controller, options):
    states, goals = circle_runs(np.random.default_rng(31 + n), n, runs)
    params = SimulationParams(V, R_C, controller=controller, **options)
    kernel = simulate(states, goals, small_value_grid, params)
    reference = simulate_reference(states, goals, small_value_grid, params)
    assert_same_results(kernel, reference)


def test_recorded_trajectories_agree_with_reference(small_value_grid):
    states, goals = circle_runs(np.random.default_rng(32), 4, 12)
    params = SimulationParams(V, R_C)
    kernel = simulate(states, goals, small_value_grid, params, record=True)
    reference = simulate_reference(states, goals, small_value_grid, params, record=True)
    assert_same_results(kernel, reference)
    for name in ("states", "controls", "partners", "flying"):
        np.testing.assert_array_equal(getattr(kernel, name), getattr(reference, name), err_msg=name)
    assert kernel.states.shape == (12, params.n_steps + 1, 4, 3)
    assert kernel.partners.shape == (12, params.n_steps, 4)
    # the record and the summary agree: vehicles flying at the start of each step
    assert np.array_equal(kernel.flying[:, :-1].sum(axis=(1, 2)), kernel.vehicle_steps)


def test_results_do_not_depend_on_batch_composition_or_threads(small_value_grid):
    states, goals = circle_runs(np.random.default_rng(33), 5, 40)
    params = SimulationParams(V, R_C)
    full = simulate(states, goals, small_value_grid, params, threads=2)
    single = simulate(states, goals, small_value_grid, params, threads=1)
    assert_same_results(full, single)
    pick = np.array([29, 3, 17, 3, 0])  # reordered, repeated, a smaller batch
    part = simulate(states[pick], goals[pick], small_value_grid, params, threads=2)
    assert_same_results(full.select(pick), part)
    other_states, other_goals = circle_runs(np.random.default_rng(34), 5, 7)
    mixed = simulate(np.concatenate([other_states, states[:5]]),
                     np.concatenate([other_goals, goals[:5]]), small_value_grid, params)
    assert_same_results(full.select(slice(0, 5)), mixed.select(slice(7, 12)))


# --------------------------------------------------------------------------------------------
# What the controller buys (docs/method.md section 3)
# --------------------------------------------------------------------------------------------
def test_keep_first_order_resolves_two_vehicle_crossings_and_value_first_does_not(small_value_grid):
    """Two cars crossing at random angles, starting with V > threshold both ways."""
    rng = np.random.default_rng(35)
    runs = 300
    angle = rng.uniform(-0.8 * np.pi, 0.8 * np.pi, runs)  # vehicle 1's start angle on the circle
    states = np.zeros((runs, 2, 3))
    states[:, 0] = [-10.0, 0.0, 0.0]
    states[:, 1] = np.column_stack([10 * np.cos(angle), 10 * np.sin(angle), angle + np.pi])
    states[:, :, :2] += rng.uniform(-1, 1, (runs, 2, 2))
    states[:, :, 2] = (states[:, :, 2] + rng.uniform(-0.3, 0.3, (runs, 2)) + np.pi) % (2 * np.pi) - np.pi
    goals = np.stack([np.tile([10.0, 0.0], (runs, 1)), -states[:, 1, :2]], axis=1)
    start_safe = initial_min_value(small_value_grid, states) > 1.5
    assert start_safe.sum() > 150
    keep = simulate(states, goals, small_value_grid, SimulationParams(V, R_C))
    swap = simulate(states, goals, small_value_grid,
                    SimulationParams(V, R_C, objective_order="value_first"))
    assert np.count_nonzero(keep.violations[start_safe]) == 0
    assert np.mean(swap.violations[start_safe] > 0) > 0.5


def test_three_vehicle_guarantee_and_its_residue(small_value_grid):
    """METHOD 3.5 on 1500 hard three-vehicle runs (own antipodal goals, jitter, box draw).

    Runs that start with some pair at ``V <= 0`` are counted apart; on the runs that start with
    every pairwise value above the threshold 1.5 the default controller keeps a small residue.
    Its causes: (1) when the conflict graph becomes a triangle, the directed 3-cycle can hand a
    pair to the avoider whose own value is already <= 0 (``prefer_positive_avoider`` addresses
    this); (2) a conflict released just above 1.5 lets the goal controller drop the value by
    more than 1 m in one 0.1 s step, leaving an avoider at V ~ 0 that grid error then leaks
    below zero (a second level at 3.0, or dt = 0.05, addresses this).  Measured on 10,000 runs
    (runs with a violation / runs that start above the threshold):

    ========================  ==============  ==============  ==============  ==============
    option                    41^3 v6_r4      61^3 v6_r4      101^3 v6_r4     101^3 v5_r5
    ========================  ==============  ==============  ==============  ==============
    default                   152 / 3926      88 / 3642       68 / 3506       54 / 3876
    prefer_positive           99 / 3926       44 / 3642       18 / 3506       4 / 3876
    levels (1.5, 3.0)         16 / 3926       13 / 3642       13 / 3506       18 / 3876
    levels + prefer_positive  1 / 3926        0 / 3642        0 / 3506        0 / 3876
    dt 0.05 + prefer_pos.     0 / 3926        0 / 3642        0 / 3506        0 / 3876
    ========================  ==============  ==============  ==============  ==============

    This test asserts the same picture on the session's 41^3 grid.
    """
    states, goals = circle_runs(np.random.default_rng(36), 3, 1500, antipodal_own=True)
    min_value = initial_min_value(small_value_grid, states)
    unsafe_start = min_value <= 0.0
    safe_start = min_value > 1.5
    assert 0.15 < unsafe_start.mean() < 0.45  # "about a third" (fewer on a coarse grid)
    assert safe_start.sum() >= 400

    def runs_with_violations(**options):
        res = simulate(states, goals, small_value_grid, SimulationParams(V, R_C, **options))
        assert not res.timeout[safe_start].any()
        return int(np.count_nonzero(res.violations[safe_start]))

    default = runs_with_violations()
    positive = runs_with_violations(prefer_positive_avoider=True)
    levels = runs_with_violations(prefer_positive_avoider=True, thresholds=(1.5, 3.0))
    fine_steps = runs_with_violations(prefer_positive_avoider=True, dt=0.05)
    # upper bounds only: a better controller lowers these counts and must not fail the test.
    # Measured on this draw (41^3 grid): default 15 / 588, prefer_positive 10, levels 1, dt 0.05
    # 0; on 10,000 runs the residue is 152 / 3926 (3.9%, table above), so 6% leaves room.
    assert default <= 0.06 * safe_start.sum()
    assert positive <= default  # prefer_positive_avoider never adds violations here
    assert levels <= 0.0025 * safe_start.sum()  # measured 1 in 3926 on 41^3, none on 61^3, 101^3
    assert fine_steps == 0


def test_assignment_beats_both_baselines_for_five_vehicles(small_value_grid):
    states, goals = circle_runs(np.random.default_rng(37), 5, 300)
    rate = {c: simulate(states, goals, small_value_grid, SimulationParams(V, R_C, controller=c))
            .success.mean() for c in ("assignment", "lowest_value", "goal_only")}
    assert rate["assignment"] > rate["lowest_value"] + 0.15
    assert rate["goal_only"] < 0.5 * rate["lowest_value"] and rate["goal_only"] < 0.15


# --------------------------------------------------------------------------------------------
# Parameters and validation
# --------------------------------------------------------------------------------------------
def test_params_from_config():
    config = yaml.safe_load(CONFIG.read_text())
    params = SimulationParams.from_config(config, "v5_r5")
    assert (params.speed, params.danger_radius) == (5.0, 5.0)
    assert params.dt == config["simulation"]["dt"] and params.n_steps == 400
    assert params.thresholds == tuple(config["safety"]["threshold"])
    assert params.heading_gain == config["vehicle"]["heading_gain"]
    assert params.controller == config["safety"]["controller"]
    assert SimulationParams.from_config(config, "v6_r4", controller="goal_only").controller == "goal_only"
    with pytest.raises(ValueError, match="no_such"):
        SimulationParams.from_config(config, "no_such")


def test_invalid_params_are_rejected():
    with pytest.raises(ValueError, match="controller"):
        SimulationParams(V, R_C, controller="random")
    with pytest.raises(ValueError, match="dt"):
        SimulationParams(V, R_C, dt=0.0)
    with pytest.raises(ValueError, match="objective_order"):
        SimulationParams(V, R_C, objective_order="other")
    with pytest.raises(ValueError, match="thresholds"):
        SimulationParams(V, R_C, thresholds=(np.nan,))


def test_invalid_inputs_are_rejected(small_value_grid):
    params = SimulationParams(V, R_C)
    states, goals = np.zeros((2, 3, 3)), np.ones((2, 3, 2))
    with pytest.raises(ValueError, match="initial_states"):
        simulate(np.zeros((2, 3)), goals, small_value_grid, params)
    with pytest.raises(ValueError, match="goals"):
        simulate(states, np.ones((2, 4, 2)), small_value_grid, params)
    bad = states.copy()
    bad[0, 0, 0] = np.nan
    with pytest.raises(ValueError, match="finite"):
        simulate(bad, goals, small_value_grid, params)
    with pytest.raises(ValueError, match="ValueGrid"):
        simulate(states, goals, None, params)
    with pytest.raises(ValueError, match="speed"):
        simulate(states, goals, small_value_grid, SimulationParams(5.0, R_C))
    with pytest.raises(ValueError, match="threads"):
        simulate(states, goals, small_value_grid, params, threads=0)


def test_compiled_caches_live_in_the_folder_named_by_the_sources_they_call_into():
    """numba's own cache check sees only the function's file; the cache folder's name adds the
    sources of every kernel module (safeinit.core.codedeps.numba_cache_dir).

    The callees are found from the compiled functions themselves (the numba functions each one
    names, transitively), not from the import graph the folder's key is taken from: every file a
    cached function calls into must be among the key's modules, and every cached function of
    the package (any module that compiles, found by its source) must keep its cache in the folder.
    """
    import importlib
    import types

    from numba.core.registry import CPUDispatcher

    from safeinit.core import codedeps

    def named_globals(function):
        code_objects, names = [function.__code__], set()
        while code_objects:
            code = code_objects.pop()
            names.update(code.co_names)
            code_objects += [c for c in code.co_consts if isinstance(c, types.CodeType)]
        found = []
        for name in names:
            value = function.__globals__.get(name)
            if isinstance(value, types.ModuleType):  # module.function
                found += [getattr(value, n) for n in names if isinstance(getattr(value, n, None), CPUDispatcher)]
            elif isinstance(value, CPUDispatcher):
                found.append(value)
        return found

    def callee_files(dispatcher):
        seen, todo, files = set(), [dispatcher], set()
        while todo:
            current = todo.pop()
            if id(current) in seen:
                continue
            seen.add(id(current))
            files.add(Path(current.py_func.__code__.co_filename).resolve())
            todo += named_globals(current.py_func)
        return files

    package = codedeps.module_files()
    keyed = {package[name].resolve() for name in codedeps.kernel_modules()}
    folder = codedeps.numba_cache_dir().resolve()
    checked, calling_out = 0, 0
    for name, path in package.items():
        if "jit(" not in path.read_text():
            continue
        module = importlib.import_module(name)
        for dispatcher in vars(module).values():
            if not isinstance(dispatcher, CPUDispatcher) or dispatcher.__module__ != module.__name__:
                continue
            if dispatcher.stats.cache_path is None:
                continue  # not cached
            assert Path(dispatcher.stats.cache_path).resolve().is_relative_to(folder), \
                f"{name}.{dispatcher.__name__} caches in {dispatcher.stats.cache_path}, not {folder}"
            files = callee_files(dispatcher)
            assert files <= keyed, f"{name}.{dispatcher.__name__} calls into {files - keyed}"
            checked += 1
            calling_out += len(files) > 1
    assert calling_out >= 3  # the simulator's two kernels and the controller's compiled functions
    assert checked >= 10
