"""Model mismatch of the simulator (docs/method.md, "Model mismatch"): the nominal path unchanged,
the disturbed kernel against the reference path, paired per-run draws, each model doing what it
says, the levels, and the config keys."""

import hashlib
from pathlib import Path

import numpy as np
import pytest

from safeinit.core.mismatch import (DISTURBANCE_LEVELS, Disturbance, disturbance_from_config,
                                    level_disturbance)
from safeinit.core.schema import section_node
from safeinit.core.seeding import STAGE_EVALUATION, disturbance_seeds
from safeinit.core.specs import SimulationSpec
from safeinit.pipeline.config import ConfigError, load_config, validate_config
from safeinit.sim import mismatch
from safeinit.sim.controller import goal_turn
from safeinit.sim.simulator import SimulationParams, simulate, simulate_reference
from test_simulator import assert_same_results, circle_runs

V, R_C = 6.0, 4.0
REPO = Path(__file__).resolve().parents[2]
NOMINAL = SimulationParams(V, R_C)


def disturbed(**fields):
    return NOMINAL.replace(disturbance=Disturbance(**fields))


def level(name):
    return NOMINAL.replace(disturbance=Disturbance(**level_disturbance(name, 1.0)))


def seeds_of(runs, offset=0):
    return disturbance_seeds(2021, STAGE_EVALUATION, "v6_r4", 5, np.arange(offset, offset + runs))


def result_digest(results):
    h = hashlib.sha256()
    for res in results:
        for name in ("success", "violations", "arrived", "arrival_time", "timeout",
                     "min_distance", "steps", "vehicle_steps", "states", "controls", "partners",
                     "flying"):
            h.update(np.ascontiguousarray(getattr(res, name)).tobytes())
    return h.hexdigest()


# --------------------------------------------------------------------------------------------
# none: the nominal simulation, bit for bit
# --------------------------------------------------------------------------------------------
def test_no_disturbance_gives_the_bits_of_the_code_before_it(small_value_grid):
    states, goals = circle_runs(np.random.default_rng(11), 5, 40)
    results = [simulate(states, goals, small_value_grid,
                        SimulationParams(V, R_C, controller=c, disturbance=Disturbance()),
                        record=True, threads=2, run_seeds=np.arange(40))
               for c in ("assignment", "lowest_value")]
    # the same digest, computed by tests/sim/test_disturbance.py's result_digest on the simulate
    # of commit 7c88dfa (before the disturbance existed)
    assert result_digest(results) == \
        "6bc38121329028bcc86f09b76f217071f7abc7ec7dbcb4ed513751bf0bce276d"
    assert SimulationParams(V, R_C, disturbance=Disturbance()).disturbance is None
    assert level("none").disturbance is None


def test_the_params_of_the_committed_config_are_unchanged():
    config = load_config(REPO / "config.yaml")
    # SimulationSpec.from_config(config, "v6_r4").to_params() at commit 7c88dfa
    # (PYTHONPATH=/work/main/src python -c ...): the rules' params, so no result reruns
    expected = {"controller": "assignment", "danger_radius": 4.0, "dt": 0.1, "goal_radius": 1.0,
                "heading_gain": 5.0, "max_turn_rate": 1.0, "objective_order": "keep_first",
                "prefer_positive_avoider": False, "speed": 6.0, "t_max": 40.0,
                "thresholds": [1.5]}
    assert SimulationSpec.from_config(config, "v6_r4").to_params() == expected
    for setting in config["settings"]:
        assert "disturbance" not in SimulationSpec.from_config(config, setting).to_params()
    assert config["simulation"]["disturbance"] is None  # the schema's default: off


def test_a_disturbance_travels_through_the_params():
    config = load_config(REPO / "config.yaml")
    config["simulation"]["disturbance"] = {"level": "medium", "delay_steps": 2,
                                           "sensing": {"sigma_xy": 0.5}}
    config = validate_config(config)
    spec = SimulationSpec.from_config(config, "v6_r4")
    assert spec.disturbance == Disturbance("ou", 0.25, 1.0, 0.05, 0.5, 0.03, 2, False)
    assert SimulationSpec.from_params(spec.to_params()) == spec
    assert SimulationParams.from_spec(spec).disturbance == spec.disturbance


# --------------------------------------------------------------------------------------------
# The disturbed kernel: reference path, threads, batches, paired draws
# --------------------------------------------------------------------------------------------
CASES = {
    "uniform": dict(turn_model="uniform", d_max=0.3),
    "ou": dict(turn_model="ou", d_max=0.3, correlation_time=1.5),
    "speed": dict(e_max=0.1),
    "sensing": dict(sigma_xy=0.8, sigma_heading=0.1),
    "delay2": dict(delay_steps=2),
    "adversarial": dict(d_max=0.3, adversarial=True),
    "high": level_disturbance("high", 1.0),
}


@pytest.mark.parametrize("case", CASES)
def test_kernel_agrees_with_reference_run_by_run(small_value_grid, case):
    states, goals = circle_runs(np.random.default_rng(3), 4, 5)
    params = disturbed(**CASES[case])
    kernel = simulate(states, goals, small_value_grid, params, record=True, run_seeds=seeds_of(5))
    reference = simulate_reference(states, goals, small_value_grid, params, record=True,
                                   run_seeds=seeds_of(5))
    assert_same_results(kernel, reference)
    for name in ("states", "controls", "partners", "flying"):
        np.testing.assert_array_equal(getattr(kernel, name), getattr(reference, name), err_msg=name)


def test_draws_depend_on_the_run_seed_alone(small_value_grid):
    states, goals = circle_runs(np.random.default_rng(5), 5, 30)
    params, seeds = level("high"), seeds_of(30)
    full = simulate(states, goals, small_value_grid, params, threads=2, run_seeds=seeds)
    assert_same_results(full, simulate(states, goals, small_value_grid, params, threads=1,
                                       run_seeds=seeds))
    pick = np.array([4, 17, 29])
    alone = simulate(states[pick], goals[pick], small_value_grid, params, run_seeds=seeds[pick])
    assert_same_results(full.select(pick), alone)
    # one run's seed for every candidate: the turn disturbance is the same sequence whatever the
    # start (paired): with turn disturbance only and goal_only, the applied turns minus the goal
    # controller's are the same draws in every candidate
    only_turn = NOMINAL.replace(controller="goal_only",
                                disturbance=Disturbance(turn_model="uniform", d_max=0.2))
    same_seed = np.full(3, seeds[0])
    rec = simulate(states[:3], goals[:3], None, only_turn, record=True, run_seeds=same_seed)
    noise = np.empty((3, 5, 5))
    for r in range(3):
        for step in range(5):
            for i in range(5):
                s = rec.states[r, step, i]
                noise[r, step, i] = rec.controls[r, step, i] - goal_turn(
                    s[0], s[1], s[2], goals[r, i, 0], goals[r, i, 1], V, 1.0, 5.0)
    np.testing.assert_allclose(noise, noise[:1].repeat(3, axis=0), atol=1e-12)
    assert np.abs(noise).max() <= 0.2 and np.abs(noise).max() > 0.05
    other = simulate(states[:3], goals[:3], None, only_turn, record=True, run_seeds=seeds[:3])
    assert not np.array_equal(other.controls, rec.controls)


def test_a_disturbance_needs_run_seeds(small_value_grid):
    states, goals = circle_runs(np.random.default_rng(0), 3, 2)
    with pytest.raises(ValueError, match="run_seeds"):
        simulate(states, goals, small_value_grid, level("low"))
    with pytest.raises(ValueError, match="run_seeds"):
        simulate(states, goals, small_value_grid, level("low"), run_seeds=[1, 2, 3])


def test_the_draws_are_uniform_and_gaussian():
    seed = np.uint64(12345)
    u = np.array([mismatch.uniform(seed, mismatch.TURN, s, i) for s in range(400) for i in range(10)])
    assert 0 < u.min() and u.max() < 1 and abs(u.mean() - 0.5) < 0.02
    z = np.array([mismatch.normal(seed, mismatch.OU, s, i) for s in range(400) for i in range(10)])
    assert abs(z.mean()) < 0.06 and abs(z.std() - 1.0) < 0.05
    with np.errstate(over="ignore"):
        assert mismatch.uniform.py_func(seed, 3, 7, 2) == mismatch.uniform(seed, 3, 7, 2)
        assert mismatch.normal.py_func(seed, 3, 7, 2) == mismatch.normal(seed, 3, 7, 2)


def test_ou_disturbance_is_correlated_and_bounded():
    dist = mismatch.disturbance_params(Disturbance("ou", 0.4, 2.0), 0.1, np.array([7], np.uint64))
    n, steps = 200, 300
    latent, out = np.zeros(n), np.zeros(n)
    mismatch.start_ou(dist.seeds[0], dist, latent)
    series = np.empty((steps, n))
    flying = np.ones(n, dtype=np.bool_)
    with np.errstate(over="ignore"):  # the Python body: no controller record needed
        for s in range(steps):
            mismatch.turn_disturbance.py_func(dist.seeds[0], dist, None, s, np.zeros((n, 3)),
                                              flying, latent, out)
            series[s] = out
    assert np.abs(series).max() <= 0.4
    lag1 = np.corrcoef(series[:-1].ravel(), series[1:].ravel())[0, 1]
    assert lag1 > 0.9  # exp(-0.1 / 2) = 0.95 before clipping
    assert abs(series.std() - 0.2) < 0.03


# --------------------------------------------------------------------------------------------
# Each model does what it says
# --------------------------------------------------------------------------------------------
def lone_vehicles(runs=20):
    """One vehicle per run, 30 m from its goal, heading at it: no pair, no conflict."""
    rng = np.random.default_rng(2)
    angle = rng.uniform(-np.pi, np.pi, runs)
    states = np.stack([30 * np.cos(angle), 30 * np.sin(angle), angle + np.pi], axis=1)[:, None]
    states[..., 2] = (states[..., 2] + np.pi) % (2 * np.pi) - np.pi
    return states, np.zeros((runs, 1, 2))


def test_speed_mismatch_changes_arrival_time_the_right_way():
    states, goals = lone_vehicles()
    seeds = seeds_of(len(states))
    params = disturbed(e_max=0.2).replace(controller="goal_only")
    nominal = simulate(states, goals, None, NOMINAL.replace(controller="goal_only"))
    faster = simulate(states, goals, None, params, run_seeds=seeds)
    dist = mismatch.disturbance_params(params.disturbance, 0.1, seeds)
    e = np.array([mismatch.uniform(s, mismatch.SPEED, 0, 0) * 2 - 1 for s in dist.seeds]) * 0.2
    delta = faster.arrival_time[:, 0] - nominal.arrival_time[:, 0]
    assert np.all(np.sign(delta[np.abs(e) > 0.02]) == -np.sign(e[np.abs(e) > 0.02]))
    np.testing.assert_allclose(faster.arrival_time[:, 0], 29.0 / (V * (1 + e)), atol=0.15)


def test_sensing_noise_leaves_trajectories_without_conflict_unchanged(small_value_grid):
    # two vehicles far apart, flying parallel: no conflict, noisy views change nothing
    states = np.array([[[-40.0, 0.0, 0.0], [-40.0, 30.0, 0.0]]])
    goals = np.array([[[40.0, 0.0], [40.0, 30.0]]])
    nominal = simulate(states, goals, small_value_grid, NOMINAL, record=True)
    noisy = simulate(states, goals, small_value_grid, disturbed(sigma_xy=0.5, sigma_heading=0.05),
                     record=True, run_seeds=seeds_of(1))
    np.testing.assert_array_equal(noisy.states, nominal.states)
    # on a conflicting batch it changes the decisions
    states, goals = circle_runs(np.random.default_rng(4), 5, 10)
    a = simulate(states, goals, small_value_grid, NOMINAL, record=True)
    b = simulate(states, goals, small_value_grid, disturbed(sigma_xy=0.5), record=True,
                 run_seeds=seeds_of(10))
    assert not np.array_equal(a.partners, b.partners)


@pytest.mark.parametrize("k", [1, 2])
def test_delay_shifts_the_commands(k):
    states, goals = lone_vehicles(5)
    states[..., 2] += 0.8  # a turn to make
    params = disturbed(delay_steps=k).replace(controller="goal_only")
    rec = simulate(states, goals, None, params, record=True, run_seeds=seeds_of(5))
    for r in range(5):
        flown = rec.flying[r, :-1, 0]
        commanded = np.array([goal_turn(s[0], s[1], s[2], 0.0, 0.0, V, 1.0, 5.0)
                              for s in rec.states[r, :-1, 0]])
        applied = rec.controls[r, :, 0]
        assert np.all(applied[:k] == 0.0)  # zero turn until the first command arrives
        last = int(flown.sum())
        np.testing.assert_array_equal(applied[k:last], commanded[:last - k])


def test_adversary_and_levels_make_more_violations(small_value_grid):
    states, goals = circle_runs(np.random.default_rng(8), 5, 60)
    seeds = seeds_of(60)
    count = {"none": simulate(states, goals, small_value_grid, NOMINAL).violations.sum()}
    for name in ("low", "medium", "high"):
        count[name] = simulate(states, goals, small_value_grid, level(name),
                               run_seeds=seeds).violations.sum()
    adversary = simulate(states, goals, small_value_grid, disturbed(d_max=0.1, adversarial=True),
                         run_seeds=seeds).violations.sum()
    random = simulate(states, goals, small_value_grid,
                      disturbed(turn_model="uniform", d_max=0.1), run_seeds=seeds).violations.sum()
    assert adversary > max(count["none"], random)
    assert count["low"] < count["medium"] < count["high"]
    assert count["high"] > 2 * count["none"]  # high breaks the nominal controller


# --------------------------------------------------------------------------------------------
# Levels and config keys
# --------------------------------------------------------------------------------------------
def test_levels_are_one_table_of_growing_numbers():
    assert section_node("simulation", "disturbance", "level")["enum"] == list(DISTURBANCE_LEVELS)
    names = list(DISTURBANCE_LEVELS)
    for key in ("d_max_fraction", "e_max", "sigma_xy", "sigma_heading", "delay_steps"):
        values = [DISTURBANCE_LEVELS[n][key] for n in names]
        assert values == sorted(values) and values[0] == 0, key
    assert DISTURBANCE_LEVELS["low"]["d_max_fraction"] <= 0.1
    assert not any(level_disturbance(n, 1.0)["adversarial"] for n in names)
    method = (REPO / "docs" / "method.md").read_text()
    assert "## 14. Model mismatch" in method
    for n in names:
        assert f"`{n}`" in method


def test_explicit_keys_override_the_level():
    d = disturbance_from_config({"level": "low", "turn_rate": {"model": "ou", "correlation_time": 3.0},
                                 "adversarial": True}, max_turn_rate=2.0)
    assert (d.turn_model, d.d_max, d.correlation_time, d.adversarial) == ("ou", 0.2, 3.0, True)
    assert disturbance_from_config(None, 1.0).is_none
    assert disturbance_from_config({"level": "none"}, 1.0).is_none


@pytest.mark.parametrize("section, key", [
    ({"level": "extreme"}, "simulation.disturbance.level"),
    ({"turn_rate": {"model": "uniform", "d_max": -0.1}}, "simulation.disturbance.turn_rate.d_max"),
    ({"turn_rate": {"model": "uniform", "d_max": 1.0}}, "simulation.disturbance.turn_rate.d_max"),
    ({"turn_rate": {"d_max": 0.2}}, "simulation.disturbance.turn_rate.model"),
    ({"turn_rate": {"model": "ou", "d_max": 0.2}}, "simulation.disturbance.turn_rate.correlation_time"),
    ({"speed": {"e_max": -0.1}}, "simulation.disturbance.speed.e_max"),
    ({"sensing": {"sigma_xy": -1}}, "simulation.disturbance.sensing.sigma_xy"),
    ({"delay_steps": 3}, "simulation.disturbance.delay_steps"),
    ({"adversarial": True}, "simulation.disturbance.turn_rate.d_max"),
])
def test_bad_disturbance_is_refused_naming_the_key(section, key):
    config = load_config(REPO / "config.yaml")
    config["simulation"]["disturbance"] = section
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        validate_config(config)


def test_delay_beyond_the_horizon_is_refused():
    config = load_config(REPO / "config.yaml")
    config["simulation"].update(t_max=0.2, disturbance={"delay_steps": 2})
    with pytest.raises(ConfigError, match=r"simulation\.disturbance\.delay_steps"):
        validate_config(config)


def test_every_candidate_of_a_cell_run_meets_the_same_disturbance(small_value_grid):
    from safeinit.evaluation.cells import Cell
    from safeinit.sim.scenarios import ScenarioParams

    cell = Cell("v6_r4", 4, 0, 2021, ScenarioParams(), small_value_grid, level("high"))
    states, goals = circle_runs(np.random.default_rng(6), 4, 3)
    candidates = np.repeat(states[:, None], 3, axis=1)  # three equal candidates per run
    result = cell.simulate_candidates(goals, candidates)
    for name in ("violations", "min_distance", "steps"):
        values = getattr(result, name).reshape(3, 3)
        assert (values == values[:, :1]).all(), name
    alone = simulate(states, goals, small_value_grid, level("high"),
                     run_seeds=disturbance_seeds(2021, STAGE_EVALUATION, "v6_r4", 4, range(3)))
    np.testing.assert_array_equal(result.min_distance.reshape(3, 3)[:, 0], alone.min_distance)
