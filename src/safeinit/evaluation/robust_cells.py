"""Evaluation cells under model mismatch (docs/method.md, "Selectors under uncertainty").

A robust cell is an evaluation cell (setting, N, N_fixed) of the nominal experiment -- the same
runs and candidates, drawn by :meth:`safeinit.evaluation.cells.Cell.draw` -- simulated again in a
world of one disturbance level (``core.mismatch.DISTURBANCE_LEVELS``):

* the **scoring draw** (draw 0 of each run's disturbance seed, ``core.seeding.disturbance_seeds``):
  every candidate simulated once on the nominal value grid; what happens to the vehicles, the
  outcome every selector is judged on;
* the **Monte Carlo draws** 1..m: every candidate simulated ``m`` more times with fresh draws, the
  outcomes ``mc_rollout_m`` chooses by (it never sees draw 0);
* the **robust grid**: the scoring draw again with the controller reading the robust value grid
  (``value_grid.disturbance``), which says what the robust grid buys the controller alone;
* the **nominal view**: the nominal cell's stored outcomes (rule ``evaluate_cells``), what a
  rollout in the nominal model predicts (``nominal_rollout``).

All candidates of a run see the same disturbance in every draw (paired). In the nominal world
(no disturbance) every draw is the nominal simulation, so the Monte Carlo draws are not simulated
again. Arrays (``R`` runs, ``L`` candidates): :data:`ROBUST_ARRAYS`.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Mapping

import numpy as np

from safeinit.core.io import DataFileError, read_npz, write_npz_atomic
from safeinit.evaluation.cell_files import read_cell_runs
from safeinit.evaluation.cells import Cell

#: the nominal cell's arrays a robust cell copies: the runs, candidates and the nominal view
NOMINAL_ARRAYS = ("candidates", "goals", "fixed_mask", "random_choice", "success", "violations")
#: a robust cell's arrays, each ``[R, L]`` but the copied run arrays: ``success``,
#: ``violations``, ``timeout`` (scoring draw, nominal grid), ``arrived`` (vehicles arrived),
#: ``arrival_time_sum`` (s, summed over the arrived vehicles); ``robust_*`` the same on the
#: robust grid; ``mc_successes`` (successes in the ``m`` Monte Carlo draws), ``mc_violations``
#: (their mean violations); ``nominal_success``, ``nominal_violations`` (the nominal cell)
ROBUST_ARRAYS = ("candidates", "goals", "fixed_mask", "random_choice", "success", "violations",
                 "timeout", "arrived", "arrival_time_sum", "robust_success", "robust_violations",
                 "robust_timeout", "robust_arrived", "robust_arrival_time_sum", "mc_successes",
                 "mc_violations", "nominal_success", "nominal_violations")


def _outcomes(result, shape, prefix=""):
    arrival = np.where(result.arrived, result.arrival_time, 0.0)
    return {f"{prefix}success": result.success.reshape(shape),
            f"{prefix}violations": result.violations.reshape(shape),
            f"{prefix}timeout": result.timeout.reshape(shape),
            f"{prefix}arrived": result.arrived.sum(axis=1).reshape(shape).astype(np.int64),
            f"{prefix}arrival_time_sum": arrival.sum(axis=1).reshape(shape)}


def simulate_robust_cell(cell: Cell, nominal_runs: Mapping[str, np.ndarray], robust_grid,
                         mc_draws: int, progress=None) -> dict:
    """The arrays :data:`ROBUST_ARRAYS` of one robust cell.

    ``cell``: the cell in the level's world (its ``sim_params`` carry the level's disturbance,
    its ``grid`` the nominal value grid); ``nominal_runs``: the nominal cell's arrays
    (:data:`NOMINAL_ARRAYS`), whose candidates must be the ones ``cell`` draws;
    ``robust_grid``: the robust value grid; ``mc_draws``: ``m`` of ``mc_rollout_m``.
    """
    mc_draws = int(mc_draws)
    if mc_draws < 1:
        raise ValueError(f"mc_draws must be a positive integer, got {mc_draws}")
    success = np.asarray(nominal_runs["success"])
    n_runs, n_cand = success.shape
    _, goals, candidates, fixed, random_choice = cell.draw(n_runs, n_cand)
    if not (np.array_equal(candidates, nominal_runs["candidates"])
            and np.array_equal(goals, nominal_runs["goals"])):
        raise ValueError(f"the nominal cell of {cell.setting} N={cell.n} N_fixed={cell.n_fixed} "
                         "holds other candidates than this configuration draws (another seed, "
                         "scenario or evaluation section?)")
    shape = (n_runs, n_cand)
    arrays = {"candidates": candidates, "goals": goals, "fixed_mask": fixed,
              "random_choice": random_choice,
              "nominal_success": success,
              "nominal_violations": np.asarray(nominal_runs["violations"])}
    scored = cell.simulate_candidates(goals, candidates)
    arrays.update(_outcomes(scored, shape))
    arrays.update(_outcomes(replace(cell, grid=robust_grid).simulate_candidates(goals, candidates),
                            shape, "robust_"))
    if cell.sim_params.disturbance is None:  # nominal world: every draw is the scoring draw
        arrays["mc_successes"] = mc_draws * arrays["success"].astype(np.int64)
        arrays["mc_violations"] = arrays["violations"].astype(float)
    else:
        successes, violations = np.zeros(shape, np.int64), np.zeros(shape)
        for draw in range(1, mc_draws + 1):
            result = cell.simulate_candidates(goals, candidates, draw=draw)
            successes += result.success.reshape(shape)
            violations += result.violations.reshape(shape)
            if progress is not None and draw % 4 == 0:
                progress(f"Monte Carlo draw {draw} of {mc_draws} simulated")
        arrays["mc_successes"], arrays["mc_violations"] = successes, violations / mc_draws
    return {k: np.asarray(arrays[k]) for k in ROBUST_ARRAYS}


def read_nominal_cell(path) -> dict:
    """The arrays :data:`NOMINAL_ARRAYS` of a nominal evaluation cell's ``.npz``, checked."""
    return read_cell_runs(path, NOMINAL_ARRAYS)


def write_robust_cell(path, arrays: Mapping[str, np.ndarray]) -> None:
    """Write a robust cell's arrays atomically, with their checksum."""
    check_robust_cell(arrays, path)
    write_npz_atomic(path, {k: np.asarray(arrays[k]) for k in ROBUST_ARRAYS})


def check_robust_cell(arrays: Mapping[str, np.ndarray], source="robust cell") -> None:
    """:class:`DataFileError` naming ``source`` unless ``arrays`` holds every array of
    :data:`ROBUST_ARRAYS`, all with the same runs and the per-candidate ones the same candidates."""
    missing = [k for k in ROBUST_ARRAYS if k not in arrays]
    if missing:
        raise DataFileError(f"{source}: robust cell lacks arrays {missing}")
    shape = np.shape(arrays["success"])
    per_candidate = [k for k in ROBUST_ARRAYS if k not in ("goals", "fixed_mask", "random_choice")]
    bad = {k: np.shape(arrays[k])[:2] for k in per_candidate if np.shape(arrays[k])[:2] != shape}
    bad.update({k: np.shape(arrays[k])[:1] for k in ("goals", "fixed_mask", "random_choice")
                if np.shape(arrays[k])[:1] != shape[:1]})
    if len(shape) != 2 or bad:
        raise DataFileError(f"{source}: robust cell arrays disagree with success {shape}: {bad}")


def read_robust_cell(path) -> dict:
    """The arrays of a robust cell's ``.npz``, checksum verified; :class:`DataFileError` naming
    the file when it is damaged or not a robust cell."""
    stored = read_npz(path)
    check_robust_cell(stored, path)
    return {k: stored[k] for k in ROBUST_ARRAYS}
