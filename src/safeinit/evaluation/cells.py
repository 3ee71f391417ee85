"""The online phase and its evaluation: score candidate start sets, choose, simulate, measure.

One evaluation cell is (setting, N, N_fixed). Run ``r`` of a cell draws its slots, goals and
proposed starts from the generator keyed ``(seed, STAGE_EVALUATION, setting, N, r)`` -- the same
for every N_fixed, so the columns of a table share their scenarios -- and its fixed vehicles,
``L`` candidates and the random choice from the generator keyed ``(..., r, N_fixed)``. The
protocol (``ScenarioParams.protocol``, ``docs/method.md`` "Evaluation protocol") changes where
the proposed starts and candidates lie, never the generators or the order of the draws. Every candidate
is simulated: the learned and the random choice are two of them (a paired design), and all of
them together give the oracle and the exact expectation of random choice.
"""

import time
from dataclasses import dataclass

import numpy as np

from safeinit.evaluation.statistics import Intervals, cell_metrics
from safeinit.selection.choice import choose_learned
from safeinit.features.paper_map import DEFAULT_REFERENCE, feature_vector
from safeinit.sim.scenarios import ScenarioParams, draw_candidates, draw_scenarios
from safeinit.core.seeding import STAGE_EVALUATION, run_generator
from safeinit.reach.value_grid import ValueGrid
from safeinit.sim.simulator import SimulationParams, disturbance_run_seeds, simulate


@dataclass(frozen=True, eq=False)
class Cell:
    """One cell: its identity and what drawing and simulating its runs needs.

    ``setting`` (the setting's id, e.g. ``"v6_r4"``), ``n`` (vehicles N), ``n_fixed`` (fixed
    vehicles N_fixed, ``0 <= n_fixed < n``), ``seed`` (the config's seed, the root of every
    generator of the cell, :mod:`safeinit.core.seeding`); ``scenario_params`` (how the runs are
    drawn, protocol included), ``grid`` (the setting's value grid), ``sim_params`` (the
    simulator's parameters); ``threads``: numba threads of the simulation (``None``: numba's
    default), which never changes a result. The evaluation (:func:`evaluate_cell`), the L sweep
    (``studies.candidate_sweep.sweep_cell``) and the protocol study
    (``studies.protocol.study_cell``) each take one.
    """

    setting: str
    n: int
    n_fixed: int
    seed: int
    scenario_params: ScenarioParams
    grid: ValueGrid
    sim_params: SimulationParams
    threads: int | None = 1

    def draw(self, n_runs, n_candidates):
        """:func:`draw_cell` of this cell: ``n_runs`` runs of ``n_candidates`` candidates."""
        return draw_cell(self.seed, self.setting, self.n, self.n_fixed, n_runs, n_candidates,
                         self.scenario_params)

    def simulate_candidates(self, goals, candidates, draw=0):
        """Simulate every candidate ``candidates[R, L, N, 3]`` towards its run's ``goals[R, N, 2]``;
        the :class:`~safeinit.sim.simulator.SimulationResult` of the ``R L`` runs, run-major.
        The runs are the cell's first ``R``; under a disturbance every candidate of run ``r``
        gets run ``r``'s disturbance seed of draw ``draw`` (the same for every N_fixed: paired;
        draw 0 is the one a cell is scored on, ``core.seeding.disturbance_seeds``)."""
        n_runs, n_candidates, n = candidates.shape[:3]
        rep_goals = np.broadcast_to(goals[:, None], (n_runs, n_candidates, n, 2)).reshape(-1, n, 2)
        seeds = disturbance_run_seeds(self.sim_params, self.seed, STAGE_EVALUATION, self.setting,
                                      self.n, np.arange(n_runs), per_run=n_candidates, draw=draw)
        return simulate(candidates.reshape(-1, n, 3), np.ascontiguousarray(rep_goals), self.grid,
                        self.sim_params, threads=self.threads, run_seeds=seeds)


def draw_cell(seed, setting, n, n_fixed, n_runs, n_candidates, scenario_params):
    """Original (proposed) states ``[R, N, 3]``, goals ``[R, N, 2]``, candidates
    ``[R, L, N, 3]``, fixed masks ``[R, N]`` and random choices ``[R]`` of one cell, each run from
    its own generators, under the protocol ``scenario_params.protocol``."""
    original = np.empty((n_runs, n, 3))
    goals = np.empty((n_runs, n, 2))
    candidates = np.empty((n_runs, n_candidates, n, 3))
    fixed = np.empty((n_runs, n), dtype=bool)
    random_choice = np.empty(n_runs, dtype=np.int64)
    for r in range(n_runs):
        scenario = draw_scenarios(run_generator(seed, STAGE_EVALUATION, setting, n, r), n, 1,
                                  scenario_params)
        original[r], goals[r] = scenario.original_states[0], scenario.goals[0]
        rng = run_generator(seed, STAGE_EVALUATION, setting, n, r, n_fixed)
        cand, mask = draw_candidates(rng, original[r:r + 1], n_candidates, n_fixed, scenario_params,
                                     slot_states=scenario.slot_states)
        candidates[r], fixed[r] = cand[0], mask[0]
        random_choice[r] = rng.integers(n_candidates)
    return original, goals, candidates, fixed, random_choice


def score_candidates(model, candidates, goals, heading_encoding, reference=DEFAULT_REFERENCE):
    """Predicted success probability ``[R, L]`` of every candidate start set (feature map
    ``heading_encoding`` and ``reference``, :func:`safeinit.features.feature_vector`)."""
    runs, n_cand, n = candidates.shape[:3]
    rep_goals = np.broadcast_to(goals[:, None], (runs, n_cand, n, 2))
    X = feature_vector(candidates.reshape(-1, n, 3), rep_goals.reshape(-1, n, 2), heading_encoding,
                       reference)
    return model.predict_proba(X)[:, 1].reshape(runs, n_cand)


def evaluate_cell(cell: Cell, model, evaluation_config, heading_encoding, *, progress=None,
                  reference=DEFAULT_REFERENCE):
    """Evaluate learned against random choice on one cell; return ``(metrics, timing, runs)``.

    ``evaluation_config``: ``n_runs``, ``n_candidates`` (L), ``confidence``, ``n_bootstrap``
    (``core.specs.EvaluationSpec.evaluation_config``); ``heading_encoding`` and ``reference``:
    the feature map ``model`` was trained on; ``progress``, if given, is called with a line of
    text once the candidates are scored.

    ``metrics`` is the flat dict of :func:`safeinit.evaluation.cell_metrics` plus the cell keys
    (deterministic); ``timing`` holds ``online_time_s``, the wall time of scoring and choosing
    among all candidates of all runs (s), kept apart because it varies run to run; ``runs`` holds the per-run arrays (states, candidates, probabilities, outcomes, choices).
    """
    ev = evaluation_config
    setting, n, n_fixed, seed = cell.setting, cell.n, cell.n_fixed, cell.seed
    n_runs, n_cand = int(ev["n_runs"]), int(ev["n_candidates"])
    original, goals, candidates, fixed, random_choice = cell.draw(n_runs, n_cand)
    # one untimed call first: the first torch forward pays one-off set-up costs
    score_candidates(model, candidates[:1], goals[:1], heading_encoding, reference)
    started = time.perf_counter()
    probabilities = score_candidates(model, candidates, goals, heading_encoding, reference)
    learned_choice = choose_learned(probabilities)
    online_time = time.perf_counter() - started
    if progress is not None:
        progress(f"scored {n_runs * n_cand} candidates in {online_time:.3f} s; simulating them")
    result = cell.simulate_candidates(goals, candidates)
    success = result.success.reshape(n_runs, n_cand)
    violations = result.violations.reshape(n_runs, n_cand)
    # the bootstrap's generator, keyed past every run index so that it is no run's generator
    metric_rng = run_generator(seed, STAGE_EVALUATION, setting, n, n_runs + 1_000_000, n_fixed)
    timeout = result.timeout.reshape(n_runs, n_cand)
    metrics = cell_metrics(success, violations, learned_choice, random_choice, n,
                           Intervals(ev["confidence"], ev["n_bootstrap"], metric_rng),
                           timeout=timeout)
    metrics = {"setting": setting, "n_vehicles": n, "n_fixed": n_fixed, **metrics}
    runs = {"original_states": original, "goals": goals, "candidates": candidates,
            "fixed_mask": fixed, "probabilities": probabilities, "success": success,
            "violations": violations, "timeout": timeout, "learned_choice": learned_choice,
            "random_choice": random_choice}
    return metrics, {"online_time_s": online_time}, runs
