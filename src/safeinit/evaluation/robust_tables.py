"""Selectors judged under model mismatch, and the robust grid against the nominal one.

docs/method.md ("Selectors under uncertainty"). Every selector chooses among the candidates of a
robust cell (``evaluation.robust_cells``) and is judged on the cell's **scoring draw**, which no
selector has seen:

- a learned selector (``safeinit.selection.selectors``): argmax of its scores; the same kinds
  trained on data simulated under the level (``<name>``) and on nominal data (``<name>_nominal``);
- ``random``: the cell's stored random choice;
- ``nominal_rollout``: a successful candidate in the nominal model (the nominal cell's outcomes,
  today's ``rollout``; exact only in the nominal world);
- ``mc_rollout_<m>``: the candidate with the most successes in ``m`` fresh draws (fewest mean
  violations, then lowest index, break ties): the expensive reference, the top of the gap;
- ``hybrid_<k>``: the ``k`` best candidates of the base learned selector, rolled out nominally.

Per (level, setting, cell) a row per selector (:func:`safeinit.evaluation.selector_tables.selector_rows`
with the Monte Carlo rollout as the top of the gap and McNemar against ``nominal_rollout``),
pooled rows per (level, setting). Online time per cell (s): measured for a learned selector,
estimated for the rollouts as candidates x draws x the measured simulation time of one candidate
(one thread: the nominal model for ``nominal_rollout`` and ``hybrid_k``, the level's for
``mc_rollout``), 0 for ``random``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np
import pandas as pd

from safeinit.evaluation.robust_cells import read_robust_cell
from safeinit.evaluation.selector_tables import (cell_scores, hybrid_choice, selector_rows,
                                                 selectors_table, simulation_seconds_per_candidate)
from safeinit.selection.choice import oracle_choice

#: the selector every other is tested against (McNemar) in the robust tables
ROBUST_REFERENCE = "nominal_rollout"
#: the suffix of a learned selector trained on nominal data
NOMINAL_SUFFIX = "_nominal"
#: the columns of the rows of :func:`score_level`, in table order (a score file's JSON sorts them)
ROW_COLUMNS = ("level", "setting", "selector", "n_vehicles", "n_fixed", "n_runs", "n_success",
               "p_s", "p_s_low", "p_s_high", "violations_per_run", "expected_random_p_s",
               "oracle_p_s", "top_p_s", "gap_closed", "mcnemar_b", "mcnemar_c", "mcnemar_p")
TIME_COLUMNS = ("level", "setting", "n_vehicles", "n_fixed", "selector", "online_time_s", "how")
GRID_COLUMNS = ("level", "setting", "n_vehicles", "n_fixed", "grid", "candidate_runs",
                "successes", "violations", "timeouts", "arrived", "arrival_time_sum")


def mc_rollout_name(mc_draws: int) -> str:
    """``mc_rollout_<m>``: the name of the Monte Carlo rollout of ``m`` draws."""
    return f"mc_rollout_{int(mc_draws)}"


def most_successful_choice(successes, mean_violations) -> np.ndarray:
    """Per run, the candidate with the most successes (``successes[R, L]``, counts over draws),
    ties to the fewest mean violations, then the lowest index."""
    s = np.asarray(successes, dtype=float)
    v = np.asarray(mean_violations, dtype=float)
    if s.ndim != 2 or v.shape != s.shape:
        raise ValueError(f"successes and mean_violations must be [R, L] alike, got {s.shape} "
                         f"and {v.shape}")
    # lexsort: the last key is the primary one; stable, so equal keys keep index order
    order = np.stack([np.lexsort((v[r], -s[r])) for r in range(s.shape[0])])
    return order[:, 0].astype(np.int64)


def robust_choices(cell: Mapping[str, np.ndarray], learned_scores: Mapping[str, np.ndarray],
                   mc_draws: int, hybrid_base: str | None,
                   hybrid_k: Sequence[int]) -> dict[str, np.ndarray]:
    """Choices ``[R]`` of every selector on one robust cell: the learned ones from their scores,
    then ``random``, ``nominal_rollout``, ``mc_rollout_<m>`` and ``hybrid_<k>`` (on the scores of
    ``hybrid_base`` when it is among the learned)."""
    choices = {name: np.argmax(np.asarray(s, dtype=float), axis=1).astype(np.int64)
               for name, s in learned_scores.items()}
    choices["random"] = np.asarray(cell["random_choice"], dtype=np.int64)
    choices[ROBUST_REFERENCE] = oracle_choice(cell["nominal_success"], cell["nominal_violations"])
    choices[mc_rollout_name(mc_draws)] = most_successful_choice(cell["mc_successes"],
                                                                cell["mc_violations"])
    if hybrid_base in learned_scores:
        for k in hybrid_k:
            choices[f"hybrid_{int(k)}"] = hybrid_choice(learned_scores[hybrid_base],
                                                        cell["nominal_success"],
                                                        cell["nominal_violations"], k)
    return choices


def robust_time_rows(keys: Mapping, learned_seconds: Mapping[str, float], shape: tuple,
                     nominal_seconds: float, level_seconds: float, mc_draws: int,
                     hybrid_base: str | None, hybrid_k: Sequence[int]) -> list[dict]:
    """Online time of every selector of one cell (``keys``: level, setting, n_vehicles,
    n_fixed) of ``shape`` = ``(R, L)``, with how it was obtained (s)."""
    n_runs, n_cand = shape
    rows = [{**keys, "selector": name, "online_time_s": float(t), "how": "measured"}
            for name, t in learned_seconds.items()]
    rows.append({**keys, "selector": "random", "online_time_s": 0.0, "how": "none"})
    rows.append({**keys, "selector": ROBUST_REFERENCE,
                 "online_time_s": n_runs * n_cand * nominal_seconds,
                 "how": "estimated: R x L x measured nominal simulation time per candidate"})
    rows.append({**keys, "selector": mc_rollout_name(mc_draws),
                 "online_time_s": n_runs * n_cand * int(mc_draws) * level_seconds,
                 "how": "estimated: R x L x m x measured simulation time per candidate under "
                        "the level"})
    if hybrid_base in learned_seconds:
        for k in hybrid_k:
            rows.append({**keys, "selector": f"hybrid_{int(k)}",
                         "online_time_s": learned_seconds[hybrid_base]
                         + n_runs * min(int(k), n_cand) * nominal_seconds,
                         "how": f"estimated: {hybrid_base} measured + R x k x measured nominal "
                                "simulation time per candidate"})
    return rows


def grid_rows(keys: Mapping, cell: Mapping[str, np.ndarray]) -> list[dict]:
    """The controller alone on one cell, nominal against robust value grid, over every candidate
    of every run (the expected-random basis): runs, successes, violations, timeouts, arrived
    vehicles and their summed arrival time (s), for pooling."""
    rows = []
    for grid, prefix in (("nominal", ""), ("robust", "robust_")):
        rows.append({**keys, "grid": grid,
                     "candidate_runs": int(np.size(cell[f"{prefix}success"])),
                     "successes": int(np.sum(cell[f"{prefix}success"])),
                     "violations": float(np.sum(cell[f"{prefix}violations"])),
                     "timeouts": int(np.sum(cell[f"{prefix}timeout"])),
                     "arrived": int(np.sum(cell[f"{prefix}arrived"])),
                     "arrival_time_sum": float(np.sum(cell[f"{prefix}arrival_time_sum"]))})
    return rows


def grid_table(rows: Sequence[dict]) -> pd.DataFrame:
    """Rows of :func:`grid_rows` pooled per (level, setting, N) and per (level, setting) (``N =
    all``): success share (%), violations per run, timeouts per run, mean arrival time of the
    arrived vehicles (s), and per robust row the ratios to the nominal grid's."""
    df = pd.DataFrame(list(rows))
    df["n_vehicles"] = df["n_vehicles"].astype(str)
    out = []
    for by_n in (True, False):
        keys = ["level", "setting", "n_vehicles", "grid"] if by_n else ["level", "setting", "grid"]
        summed = df.groupby(keys, sort=False)[["candidate_runs", "successes", "violations",
                                              "timeouts", "arrived", "arrival_time_sum"]].sum()
        summed = summed.reset_index()
        if not by_n:
            summed.insert(2, "n_vehicles", "all")
        out.append(summed)
    table = pd.concat(out, ignore_index=True)
    table["p_s"] = 100.0 * table["successes"] / table["candidate_runs"]
    table["violations_per_run"] = table["violations"] / table["candidate_runs"]
    table["timeouts_per_run"] = table["timeouts"] / table["candidate_runs"]
    table["mean_arrival_time_s"] = table["arrival_time_sum"] / table["arrived"]
    nominal = table[table["grid"] == "nominal"].set_index(["level", "setting", "n_vehicles"])
    index = pd.MultiIndex.from_frame(table[["level", "setting", "n_vehicles"]])
    table["violations_ratio"] = (table["violations_per_run"].to_numpy()
                                 / nominal["violations_per_run"].reindex(index).to_numpy())
    table["arrival_time_ratio"] = (table["mean_arrival_time_s"].to_numpy()
                                   / nominal["mean_arrival_time_s"].reindex(index).to_numpy())
    table = table.drop(columns=["arrival_time_sum"])
    return table.round(6)


@dataclass(frozen=True)
class RobustWorld:
    """What scoring one (level, setting) needs besides its cells and selectors: the ``level``
    and ``setting`` names, the setting's nominal value ``grid``, and the simulation parameters
    of the nominal world (``nominal_sim``) and of the level (``level_sim``), which time the
    rollouts."""

    level: str
    setting: str
    grid: object
    nominal_sim: object
    level_sim: object


def score_level(world: RobustWorld, cell_paths: Mapping[tuple, str],
                selectors: Mapping[int, Mapping], robust_config, confidence: float,
                progress=None):
    """Score every selector on every robust cell of one (level, setting).

    ``cell_paths``: ``{(n, n_fixed): path}``; ``selectors``: ``{n: {name: fitted selector}}``;
    ``robust_config``: the validated ``robust`` section. Returns ``(rows, time_rows,
    grid_rows)``: lists of dicts (:func:`combine_scores` pools them)."""
    m = int(robust_config["mc_draws"])
    base, ks = robust_config["hybrid_base"], robust_config["hybrid_k"]
    runs = int(robust_config["timing_runs"])
    rows, times, grids = [], [], []
    for (n, n_fixed), path in sorted(cell_paths.items()):
        cell = read_robust_cell(path)
        scores, seconds = cell_scores(selectors[n], cell)
        choices = robust_choices(cell, scores, m, base, ks)
        rows += [{"level": world.level, **row} for row in selector_rows(
            world.setting, n, n_fixed, cell, choices, confidence, reference=ROBUST_REFERENCE,
            gap_top=mc_rollout_name(m))]
        cell_keys = {"level": world.level, "setting": world.setting, "n_vehicles": n,
                     "n_fixed": n_fixed}
        times += robust_time_rows(
            cell_keys, seconds, cell["success"].shape,
            simulation_seconds_per_candidate(cell, world.grid, world.nominal_sim, runs),
            simulation_seconds_per_candidate(cell, world.grid, world.level_sim, runs), m, base, ks)
        grids += grid_rows(cell_keys, cell)
        if progress is not None:
            progress(f"{world.level} {world.setting} N={n} N_fixed={n_fixed}: " + ", ".join(
                f"{r['selector']} {r['p_s']:.1f}" for r in rows[-len(choices):]))
    return rows, times, grids


def robust_table(rows: Sequence[dict], confidence: float) -> pd.DataFrame:
    """The per-cell rows and the pooled rows per (level, setting) of every selector."""
    return selectors_table(rows, confidence, keys=("level", "setting"))


def combine_scores(scores: Sequence[Mapping], levels: Sequence[str], confidence: float):
    """The tables of every (level, setting) score record (``rows``, ``times``, ``grids`` of
    :func:`score_level`): ``(selectors, timing, grid)`` DataFrames, rows in the order of
    ``levels`` (then as scored)."""
    order = {level: k for k, level in enumerate(levels)}

    def ordered(key, columns):
        rows = [{c: row[c] for c in columns} for record in scores for row in record[key]]
        unknown = sorted({row["level"] for row in rows} - set(order))
        if unknown:
            raise ValueError(f"score records of levels {unknown} not in robust.levels {list(levels)}")
        return sorted(rows, key=lambda row: order[row["level"]])  # stable: scored order kept

    table = robust_table(ordered("rows", ROW_COLUMNS), confidence)
    timing = pd.DataFrame(ordered("times", TIME_COLUMNS)).round(6)
    return table, timing, grid_table(ordered("grids", GRID_COLUMNS))
